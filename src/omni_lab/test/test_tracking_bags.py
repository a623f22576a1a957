"""
Detector and trackers on the simulator's bags, against /ground_truth/beacon_pixels.

The committed short bags are read from the workspace's bags/; the full runs come from
omni_sim.bag_library.ensure_bag (rendered once into bags/generated/<hash>/, then cached). The
pipeline is driven offline (omni_tracker.pipeline: what the nodes do, without DDS), so the
figures are deterministic. Each bag is tracked once per session (module-scoped cache).
"""
import math

import numpy as np
import pytest

from omni_common.ground_truth import bag_frames
from omni_lab.tracking_evaluation import evaluate_bag
from omni_tracker.beacon_geometry import paper_consistency
from omni_lab.compare_trackers import APPEARANCES
from omni_testing.bags import committed_bag
from omni_tracker.detector import BeaconDetector

committed = committed_bag


def generated(name):
    bag_library = pytest.importorskip('omni_sim.bag_library')
    return bag_library.ensure_bag(name, progress=False)


@pytest.fixture(scope='module')
def scores():
    cache = {}

    def get(name, path=None):
        if name not in cache:
            cache[name] = evaluate_bag(path or generated(name), APPEARANCES)
        return cache[name]
    return get


def assert_clean(result, bag):
    for name, s in result.items():
        assert s.visible_frames > 0, (bag, name)
        assert s.lost == 0, (bag, name, s.states)
        assert s.swaps == 0, (bag, name, s.states)


def test_detector_on_experiment_waypoint_frames_is_subpixel():
    frames = bag_frames(committed('experiment1_waypoints'))
    detector = BeaconDetector(APPEARANCES, geometry=paper_consistency())
    errors = []
    for image, _, truth in frames:
        # Waypoint frames are seconds apart: each is a cold start (no prior), like the first frame.
        detections = detector.detect(image)
        for name, (u, v, visible) in truth.items():
            if math.isfinite(u) and visible > 0.9:
                assert name in detections
                errors.append(math.hypot(detections[name].u - u, detections[name].v - v))
    assert len(errors) >= 12
    assert float(np.sqrt(np.mean(np.square(errors)))) <= 0.5, errors


@pytest.mark.parametrize('bag', ['experiment1', 'experiment2', 'experiment1_mirrored'])
def test_experiment_bags_subpixel_no_loss_no_swap(scores, bag):
    result = scores(bag)
    assert_clean(result, bag)
    for name, s in result.items():
        assert s.rms <= 0.5, (bag, name, s.rms)


def occlusion_checks(result, bag, occluded='a'):
    s = result[occluded]
    assert s.occlusions, (bag, s.states)
    for to_lost, to_reacquired in s.occlusions:
        assert to_lost is not None and to_lost < 3, (bag, s.occlusions, s.states)
        assert to_reacquired is not None and to_reacquired < 5, (bag, s.occlusions, s.states)
    assert s.swaps == 0
    # Partly hidden frames shift the visible blob's centroid off the sphere's centre; the
    # fully visible ones are sub-pixel.
    other = result['b' if occluded == 'a' else 'a']
    assert other.lost == 0 and other.swaps == 0 and other.rms <= 0.5 and not other.occlusions


def test_occlusion_bag_lost_within_3_and_reacquired_within_5(scores):
    occlusion_checks(scores('stress_occlusion'), 'stress_occlusion')


def test_committed_short_occlusion_bag(scores):
    result = scores('stress_occlusion_short', committed('stress_occlusion_short'))
    occlusion_checks(result, 'stress_occlusion_short')
    assert result['a'].rms <= 0.5


@pytest.mark.parametrize('bag', ['stress_decoy', 'stress_fast_blur', 'stress_lighting',
                                 'stress_dropped_frames'])
def test_stress_bags_no_loss_no_swap(scores, bag):
    result = scores(bag)
    assert_clean(result, bag)
    for name, s in result.items():
        assert s.rms <= 0.5, (bag, name, s.rms)


def test_first_frame_decoy_is_rejected_by_the_beacon_map():
    """
    Cold starts (no prior) on the decoy bag: the beacon-spacing check beats the decoy.

    Colour alone takes the decoy for beacon A; the beacon-spacing check through the camera model
    takes the real one on every frame.
    """
    plain = BeaconDetector(APPEARANCES)
    geometric = BeaconDetector(APPEARANCES, geometry=paper_consistency())
    plain_wrong = checked = 0
    for k, (image, _, truth) in enumerate(bag_frames(generated('stress_decoy'))):
        if k % 8:
            continue
        checked += 1
        det = geometric.detect(image)
        for name in 'ab':
            assert name in det, (k, name)
            assert math.hypot(det[name].u - truth[name][0],
                              det[name].v - truth[name][1]) < 0.5, (k, name)
        naive = plain.detect(image)
        plain_wrong += ('a' in naive
                        and math.hypot(naive['a'].u - truth['a'][0],
                                       naive['a'].v - truth['a'][1]) > 5)
    assert checked >= 10
    assert plain_wrong >= checked // 2, \
        'the decoy should fool colour alone, or the test proves nothing'
