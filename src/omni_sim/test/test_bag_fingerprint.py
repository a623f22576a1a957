"""
Bag fingerprints: another CPU's last-bit rounding passes, any real generator change fails.

Fast: the changes are made to decoded messages of the committed bags (or to one frame rendered
live), never by re-rendering a whole bag.
"""
import copy
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from omni_sim import bag_fingerprint as bf
from omni_sim import bag_library, generate_bags
from omni_sim.bag_library import BEACON_PIXELS_TOPIC, IMAGE_TOPIC
from omni_sim.renderer import Renderer
from omni_sim.scene import Scene
from omni_sim.trajectories import EXPERIMENTS, Trajectory

BAGS = bag_library.bags_root()


@pytest.fixture(scope='module')
def occlusion():
    """Return the committed occlusion bag as (decoded messages, truth)."""
    path = BAGS / 'stress_occlusion_short'
    return bf._decoded(path), bag_library.load_truth(path)


def _changed(messages, topic, index, change):
    """Copy of ``messages`` with ``change(msg)`` applied to the topic's index-th message."""
    out, seen = [], 0
    for name, stamp, msg in messages:
        if name == topic:
            if seen == index:
                msg = copy.deepcopy(msg)
                change(msg)
            seen += 1
        out.append((name, stamp, msg))
    return out


def _change_pixels(change):
    def apply(msg):
        from omni_common.image_codec import bgr_to_image, image_to_bgr
        image = image_to_bgr(msg).astype(np.int16)
        change(image)
        msg.data = bgr_to_image(np.clip(image, 0, 255).astype(np.uint8)).data
    return apply


def _verdicts(messages, changed, truth, changed_truth=None):
    """(fingerprint differences, pixel-level differences) of a change."""
    before = bf.fingerprint_messages(messages, truth)
    after = bf.fingerprint_messages(changed, truth if changed_truth is None else changed_truth)
    pixel_level = bf.compare_message_lists(messages, changed)
    if changed_truth is not None:
        pixel_level = bf.compare_plain(truth, changed_truth, 'truth.yaml') + pixel_level
    return bf.compare_fingerprints(before, after), pixel_level


def _one_cpu_rounding(image):
    # what the calibration bag showed on another CPU: 17 pixel-channels of one image, up to 5
    # grey levels, at anti-aliased edges close together
    rows = np.arange(17) % 6 + 400
    cols = np.arange(17) * 2 + 380
    image[rows, cols, np.arange(17) % 3] += np.array([5, -5, 3, -2, 1] * 3 + [4, -4])


def test_another_cpus_rounding_passes(occlusion):
    messages, truth = occlusion
    changed = _changed(messages, IMAGE_TOPIC, 4, _change_pixels(_one_cpu_rounding))

    def last_bit(msg):
        msg.poses[0].position.x = math.nextafter(msg.poses[0].position.x, math.inf)
    changed = _changed(changed, BEACON_PIXELS_TOPIC, 2, last_bit)
    other_truth = copy.deepcopy(truth)
    other_truth['camera']['cx'] += 1e-14 * other_truth['camera']['cx']
    assert _verdicts(messages, changed, truth, other_truth) == ([], [])


def test_a_tenth_of_a_pixel_on_a_beacon_fails(occlusion):
    messages, truth = occlusion

    def shift(msg):
        msg.poses[1].position.x += 0.1
    for differences in _verdicts(messages, _changed(messages, BEACON_PIXELS_TOPIC, 5, shift),
                                 truth):
        assert len(differences) == 1
        assert differences[0].startswith(BEACON_PIXELS_TOPIC + ' message 5 ')


def test_one_changed_image_region_fails(occlusion):
    messages, truth = occlusion

    def patch(image):
        image[300:320, 500:520] += 8   # 20x20 px, 8 grey levels: a faint spot
    fingerprint, pixel_level = _verdicts(
        messages, _changed(messages, IMAGE_TOPIC, 7, _change_pixels(patch)), truth)
    assert len(fingerprint) == 1 and 'image 7' in fingerprint[0] and 'block mean' in fingerprint[0]
    assert len(pixel_level) == 1 and IMAGE_TOPIC in pixel_level[0]
    assert '1200 of 1920000 pixel-channels differ' in pixel_level[0]


def test_reseeded_sensor_noise_fails(occlusion):
    messages, truth = occlusion
    rng = np.random.default_rng(3)

    def renoise(image):
        # another noise draw of the same scene: sigma 2 grey levels again, uncorrelated
        image += np.round(rng.normal(0.0, 2.0 * math.sqrt(2.0), image.shape)).astype(np.int16)
    fingerprint, pixel_level = _verdicts(
        messages, _changed(messages, IMAGE_TOPIC, 0, _change_pixels(renoise)), truth)
    assert len(fingerprint) == 1 and 'image 0' in fingerprint[0]
    assert len(pixel_level) == 1


def test_truth_stamps_and_counts_are_exact(occlusion):
    messages, truth = occlusion
    moved = copy.deepcopy(truth)
    moved['fully_hidden'][0] += 1e-6
    assert _verdicts(messages, messages, truth, moved)[0] == [
        'truth.yaml.fully_hidden[0] is %r, expected %r'
        % (moved['fully_hidden'][0], truth['fully_hidden'][0])]
    late = [(topic, stamp + (topic == BEACON_PIXELS_TOPIC), msg)
            for topic, stamp, msg in messages]
    assert 'stamp' in bf.compare_fingerprints(bf.fingerprint_messages(messages, truth),
                                              bf.fingerprint_messages(late, truth))[0]
    fewer = [m for m in messages if not (m[0] == IMAGE_TOPIC and m[1] == messages[0][1])]
    (difference,) = bf.compare_fingerprints(bf.fingerprint_messages(messages, truth),
                                            bf.fingerprint_messages(fewer, truth))
    assert difference == '%s has 9 messages, expected 10' % IMAGE_TOPIC

    def frame(msg):
        msg.header.frame_id = 'map'
    assert 'strings' in _verdicts(messages, _changed(messages, IMAGE_TOPIC, 1, frame), truth)[0][0]


def test_live_render_with_a_beacon_moved_a_tenth_of_a_pixel_fails():
    """A real generator change, on one frame: beacon A displaced so it projects 0.1 px away."""
    path = BAGS / 'experiment1_waypoints'
    truth = bag_library.load_truth(path)
    messages = bf._decoded(path)
    waypoint = truth['waypoints'][3]
    t = waypoint['frame'] / truth['rate_hz']
    state = Trajectory(EXPERIMENTS['experiment1']).sample(t)
    pose = (state.x[0], state.y[0], state.yaw[0])
    velocity = (state.vx[0], state.vy[0], state.yaw_rate[0])
    scene = copy.deepcopy(truth['scene'])
    before = Renderer(Scene(scene)).beacon_truth(*pose, t)
    scene['beacons'][0]['position'][0] += 0.0016
    renderer = Renderer(Scene(scene))
    after = renderer.beacon_truth(*pose, t)
    assert 0.08 < np.hypot(*(after[0, :2] - before[0, :2])) < 0.15
    from omni_common.image_codec import bgr_to_image

    def live(msg):
        fresh = bgr_to_image(renderer.render(*pose, t, velocity), msg.header.stamp,
                             msg.header.frame_id)
        msg.data = fresh.data

    def pixels(msg):
        msg.poses[0].position.x, msg.poses[0].position.y = after[0, :2]
    changed = _changed(_changed(messages, IMAGE_TOPIC, 3, live), BEACON_PIXELS_TOPIC, 3, pixels)
    fingerprint, pixel_level = _verdicts(messages, changed, truth)
    assert [d.split(':')[0] for d in fingerprint] == [
        '%s message 3 (stamp %d)' % (BEACON_PIXELS_TOPIC, waypoint['stamp_ns'])]
    assert sorted(d.split(':')[0].split(' ')[0] for d in pixel_level) == [
        BEACON_PIXELS_TOPIC, IMAGE_TOPIC]


def test_fingerprint_file_round_trip_and_bad_files(tmp_path):
    path = BAGS / 'stress_occlusion_short'
    fingerprint = bf.bag_fingerprint(path)
    bf.save_fingerprint(tmp_path / 'fp.npz', fingerprint)
    loaded = bf.load_fingerprint(tmp_path / 'fp.npz')
    assert bf.compare_fingerprints(fingerprint, loaded) == []
    assert loaded['truth'] == bag_library.load_truth(path)
    assert sorted(loaded['topics']) == sorted(fingerprint['topics'])
    (tmp_path / 'bad.npz').write_bytes(b'not a zip')
    with pytest.raises(bf.FingerprintError, match='cannot read fingerprint'):
        bf.load_fingerprint(tmp_path / 'bad.npz')
    with open(tmp_path / 'objects.npz', 'wb') as stream:
        np.savez(stream, format=np.asarray(bf.FORMAT), topics=np.asarray([{'a': 1}], object))
    with pytest.raises(bf.FingerprintError):
        bf.load_fingerprint(tmp_path / 'objects.npz')


def _fake_render(changed_truth):
    """Stand-in for generate_bags.generate: copies the committed bags, optionally changed."""
    def generate(names, out, scene=None, overwrite=False, progress=True):
        for name in names:
            shutil.copytree(BAGS / name, Path(out) / name)
            truth = Path(out) / name / bag_library.TRUTH_FILE
            if changed_truth:
                truth.write_text(truth.read_text().replace('lens_height: 0.88',
                                                           'lens_height: 0.8800001'))
    return generate


def test_check_reports_what_differs_in_one_line(tmp_path, monkeypatch, capsys):
    shutil.copytree(BAGS / 'experiment1_waypoints', tmp_path / 'experiment1_waypoints')
    bag_library.write_manifest(tmp_path, bag_library.bag_hashes(tmp_path,
                                                                ['experiment1_waypoints']))
    monkeypatch.setattr(generate_bags, 'generate', _fake_render(False))
    assert generate_bags.main(['--check', '--out', str(tmp_path), '--no-progress']) == 0
    assert 'reproduce' in capsys.readouterr().out
    monkeypatch.setattr(generate_bags, 'generate', _fake_render(True))
    assert generate_bags.main(['--check', '--out', str(tmp_path), '--no-progress']) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert 'experiment1_waypoints: truth.yaml.lens_height is 0.8800001, expected 0.88' in err
    shutil.rmtree(tmp_path / 'experiment1_waypoints')
    assert generate_bags.main(['--check', '--out', str(tmp_path), '--no-progress']) == 2
    assert 'missing' in capsys.readouterr().err
