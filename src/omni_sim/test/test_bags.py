"""The bag library: committed bags reproduce (by content), read back, and carry exact truth."""
import math
import os

import numpy as np
import pytest
import yaml

from omni_sim import bag_library, generate_bags
from omni_sim.bag_fingerprint import compare_bags, compare_images
from omni_sim.bag_library import (BEACON_PIXELS_TOPIC, COMMITTED, IMAGE_TOPIC, WAYPOINT_TOPIC,
                                  LibraryError)
from omni_sim.renderer import Renderer
from omni_sim.scene import Scene
from omni_sim.trajectories import EXPERIMENT_1, Trajectory

BAGS = bag_library.bags_root()


def _committed(name):
    path = BAGS / name
    if not (path / 'metadata.yaml').is_file():
        pytest.fail('committed bag %s is missing: run `generate_bags --set committed --out bags`'
                    % path)
    return path


def _decoded(path, topics=None):
    from omni_common.bag_io import BagReader
    with BagReader(path) as reader:
        return list(reader.decoded(topics))


def test_committed_bags_match_their_manifest_and_stay_small():
    # MANIFEST.sha256 guards the committed files (a broken checkout or LFS pointer), not the
    # generator: a re-render on another CPU may differ in the last bits of floats.
    manifest = bag_library.read_manifest(BAGS)
    assert sorted({rel.split('/')[0] for rel in manifest}) == sorted(COMMITTED)
    assert bag_library.bag_hashes(BAGS, COMMITTED) == manifest
    total = sum(os.path.getsize(BAGS / rel) for rel in manifest)
    assert total <= 30e6


@pytest.mark.parametrize('name', COMMITTED)
def test_committed_bag_reads_back_completely(name):
    summary = bag_library.verify_bag(_committed(name))
    assert summary['bytes'] > 0


@pytest.mark.parametrize('name', COMMITTED)
def test_committed_bag_is_rosbag2_v9_mcap_with_zstd_chunks_and_valid_crcs(name):
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader
    path = _committed(name)
    metadata = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert metadata['version'] == 9 and metadata['storage_identifier'] == 'mcap'
    (data_file,) = metadata['relative_file_paths']
    with open(path / data_file, 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        assert {c.compression for c in reader.get_summary().chunk_indexes} == {'zstd'}
        count = sum(1 for _ in reader.iter_messages())
    assert count == metadata['message_count']
    # Independent reader: rosbags' own high-level API deserialises everything.
    with AnyReader([path]) as reader:
        decoded = sum(1 for connection, _, raw in reader.messages()
                      if reader.deserialize(raw, connection.msgtype) is not None)
    assert decoded == count


def test_generator_reproduces_the_committed_bags(tmp_path):
    # Same content within omni_sim.bag_fingerprint's tolerances: images pixel by pixel (a few
    # anti-aliased pixels may round another way on another CPU), floats within 1e-9.
    generate_bags.generate(list(COMMITTED), tmp_path, progress=False)
    for name in COMMITTED:
        assert compare_bags(_committed(name), tmp_path / name) == [], name


def test_experiment_waypoint_bag_carries_the_paper_table_and_exact_beacon_pixels():
    path = _committed('experiment1_waypoints')
    truth = bag_library.load_truth(path)
    messages = _decoded(path)
    waypoints = [m for topic, _, m in messages if topic == WAYPOINT_TOPIC]
    images = {(m.header.stamp.sec, m.header.stamp.nanosec): m for topic, _, m in messages
              if topic == IMAGE_TOPIC}
    pixels = [m for topic, _, m in messages if topic == BEACON_PIXELS_TOPIC]
    assert len(waypoints) == 8 and len(images) == 8
    renderer = Renderer(Scene(truth['scene']))
    for (x, y, heading), pose, beacon_pixels in zip(EXPERIMENT_1, waypoints, pixels):
        assert pose.header.frame_id == 'map'
        assert (pose.header.stamp.sec, pose.header.stamp.nanosec) in images
        assert beacon_pixels.header.stamp == pose.header.stamp
        assert math.isclose(pose.pose.position.x, x, abs_tol=1e-9)
        assert math.isclose(pose.pose.position.y, y, abs_tol=1e-9)
        q = pose.pose.orientation
        yaw = 2 * math.atan2(q.z, q.w)
        assert abs(math.remainder(yaw - math.radians(heading), 2 * math.pi)) < 1e-9
        expected = renderer.beacon_truth(x, y, math.radians(heading))
        got = np.array([[p.position.x, p.position.y, p.position.z] for p in beacon_pixels.poses])
        assert np.allclose(got, expected, atol=1e-6)
    image = next(iter(images.values()))
    assert (image.encoding, image.width, image.height, image.header.frame_id) == (
        'bgr8', 800, 800, 'omni_camera_optical_frame')
    assert truth['camera']['cx'] == 403.7 and truth['camera']['k'] == [0.018, -0.0021]


def test_bag_images_are_what_the_live_renderer_draws_for_the_truth_pose():
    from omni_common.image_codec import image_to_bgr
    path = _committed('experiment1_waypoints')
    truth = bag_library.load_truth(path)
    renderer = Renderer(Scene(truth['scene']))
    waypoint = truth['waypoints'][3]
    for topic, stamp, msg in _decoded(path, [IMAGE_TOPIC]):
        if stamp == waypoint['stamp_ns']:
            t = waypoint['frame'] / truth['rate_hz']
            state = Trajectory(EXPERIMENT_1).sample(t)
            assert math.isclose(float(state.x[0]), waypoint['x'], abs_tol=1e-12)
            live = renderer.render(state.x[0], state.y[0], state.yaw[0], t,
                                   (state.vx[0], state.vy[0], state.yaw_rate[0]))
            assert compare_images(image_to_bgr(msg), live) is None
            return
    pytest.fail('waypoint 4 frame not found')


def test_occlusion_bag_truth_shows_beacon_a_hidden_then_back():
    path = _committed('stress_occlusion_short')
    truth = bag_library.load_truth(path)
    start, end = truth['fully_hidden']
    origin = truth['stamp_origin_ns']
    seen = []
    for topic, stamp, msg in _decoded(path, [BEACON_PIXELS_TOPIC]):
        t = (stamp - origin) / 1e9
        visible_a, visible_b = msg.poses[0].position.z, msg.poses[1].position.z
        seen.append(t)
        assert visible_b == 1.0
        if start - 1e-6 <= t <= end + 1e-6:
            assert visible_a == 0.0, t
        elif t < start - 0.15 or t > end + 0.15:
            assert visible_a == 1.0, t
    assert min(seen) < start and max(seen) > end


def test_calibration_bag_has_the_three_targets_and_safe_truth():
    path = _committed('calibration')
    truth = bag_library.load_truth(path)
    counts = bag_library.verify_bag(path)['counts']
    assert counts == {'/calib/cylinder/image_raw': 1, '/calib/grid/image_raw': 1,
                      '/calib/checkerboard/image_raw': len(truth['checkerboard'])}
    assert truth['cylinder']['principal_point'] == [truth['camera']['cx'], truth['camera']['cy']]
    assert len(truth['grid']['image_points']) == len(truth['grid']['target_points']) > 20


def test_ensure_bag_renders_once_into_the_hash_keyed_cache(tmp_path, monkeypatch):
    monkeypatch.setenv('OMNI_BAGS_DIR', str(tmp_path))
    path = bag_library.ensure_bag('experiment1_waypoints', progress=False)
    assert path == str(tmp_path / 'generated' / bag_library.generator_hash()
                       / 'experiment1_waypoints')
    stamp = os.path.getmtime(os.path.join(path, 'metadata.yaml'))
    assert bag_library.ensure_bag('experiment1_waypoints', progress=False) == path
    assert os.path.getmtime(os.path.join(path, 'metadata.yaml')) == stamp
    # Same generator, same content as the committed copy.
    assert compare_bags(_committed('experiment1_waypoints'), path) == []
    with pytest.raises(LibraryError, match='unknown bag'):
        bag_library.ensure_bag('no_such_bag')


def test_generate_bags_refuses_to_overwrite_and_reports_one_line(tmp_path, capsys):
    (tmp_path / 'experiment1_waypoints').mkdir()
    assert generate_bags.main(['--bags', 'experiment1_waypoints', '--out', str(tmp_path),
                               '--no-progress']) == 2
    err = capsys.readouterr().err.strip()
    assert 'not overwriting' in err and len(err.splitlines()) == 1
    (tmp_path / 'experiment1_waypoints' / 'my_notes.txt').write_text('keep me')
    assert generate_bags.main(['--bags', 'experiment1_waypoints', '--out', str(tmp_path),
                               '--overwrite', '--no-progress']) == 2
    assert 'refusing to replace' in capsys.readouterr().err
    assert (tmp_path / 'experiment1_waypoints' / 'my_notes.txt').read_text() == 'keep me'
    assert generate_bags.main(['--bags', 'bogus', '--out', str(tmp_path)]) == 2
    assert 'unknown bag' in capsys.readouterr().err
    assert generate_bags.main(['--out', str(tmp_path / 'missing'), '--set', 'committed']) == 2
    assert 'does not exist' in capsys.readouterr().err
    assert generate_bags.main(['--check', '--out', str(tmp_path)]) == 2
    assert 'MANIFEST' in capsys.readouterr().err


def test_verify_bag_rejects_a_truncated_bag(tmp_path):
    import shutil
    source = _committed('experiment1_waypoints')
    broken = tmp_path / 'broken'
    shutil.copytree(source, broken)
    data = broken / 'experiment1_waypoints_0.mcap'
    data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
    with pytest.raises(LibraryError):
        bag_library.verify_bag(broken)


def test_preview_png_shows_the_path_and_frames(tmp_path):
    from omni_sim.preview import preview_bag
    png = preview_bag(_committed('experiment1_waypoints'), tmp_path / 'preview.png')
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 20000


def test_prune_cache_removes_only_stale_hash_folders(tmp_path, monkeypatch):
    monkeypatch.setenv('OMNI_BAGS_DIR', str(tmp_path))
    generated = tmp_path / 'generated'
    current = generated / bag_library.generator_hash()
    stale = generated / '0123456789abcdef'
    recorded = generated / 'my_recording'
    for folder in (current, stale, recorded):
        folder.mkdir(parents=True)
    assert bag_library.prune_cache() == [str(stale)]
    assert current.is_dir() and recorded.is_dir() and not stale.exists()
