"""Detector and sub-pixel centre on synthetic frames with exact truth."""
import numpy as np
import pytest

from omni_tracker.appearance import BeaconAppearance, measure_centre
from omni_tracker.detector import BeaconDetector, DetectorConfig
from omni_tracker.synthetic_scene import BEACON_A_BGR, BEACON_B_BGR, make_sequence

APPEARANCES = [BeaconAppearance('a', BEACON_A_BGR), BeaconAppearance('b', BEACON_B_BGR)]


def test_appearance_rejects_grey_and_out_of_range_colours():
    with pytest.raises(ValueError, match='too grey'):
        BeaconAppearance('x', (120, 120, 125))
    with pytest.raises(ValueError, match='0..255'):
        BeaconAppearance('x', (300, 0, 0))


def test_membership_is_coverage_on_grey_and_rejects_other_hue():
    a = APPEARANCES[0]
    red = np.array(BEACON_A_BGR, float)
    grey = np.array([150.0, 150.0, 150.0])
    patch = np.array([[red, 0.3 * red + 0.7 * grey, grey, BEACON_B_BGR]], np.float32)
    m = a.membership(patch)[0]
    assert m[0] == pytest.approx(1.0, abs=1e-5)
    assert m[1] == pytest.approx(0.3, abs=1e-5)
    assert m[2] == pytest.approx(0.0, abs=1e-5)
    assert m[3] < 0


@pytest.mark.parametrize('kind', ['experiment', 'rim', 'lighting'])
def test_measure_centre_is_subpixel(kind):
    errors = []
    for frame in make_sequence(kind):
        for appearance in APPEARANCES:
            u, v, _ = frame.truth[appearance.name]
            m = measure_centre(frame.image, appearance, u + 2.5, v - 1.5, 14)
            errors.append((m.u - u, m.v - v))
    errors = np.array(errors)
    assert np.sqrt(np.mean(np.sum(errors ** 2, axis=1))) < 0.15


def test_measure_centre_none_without_a_blob():
    frame = next(make_sequence('experiment'))
    assert measure_centre(frame.image, APPEARANCES[0], 10.0, 10.0, 8) is None
    assert measure_centre(frame.image, APPEARANCES[0], float('nan'), 10.0, 8) is None
    assert measure_centre(frame.image, APPEARANCES[0], -100.0, -100.0, 8) is None


@pytest.mark.parametrize('kind', ['experiment', 'rim', 'lighting'])
def test_detector_finds_both_beacons_with_identity(kind):
    detector = BeaconDetector(APPEARANCES)
    for frame in list(make_sequence(kind))[::10]:
        detections = detector.detect(frame.image)
        assert set(detections) == {'a', 'b'}
        for name, det in detections.items():
            u, v, _ = frame.truth[name]
            assert np.hypot(det.u - u, det.v - v) < 0.3, (kind, frame.index, name)
            assert 0.3 < det.score <= 1.0


def test_detector_prior_picks_beacon_over_same_hue_decoy():
    detector = BeaconDetector(APPEARANCES)
    for frame in list(make_sequence('decoy'))[::6]:
        u, v, _ = frame.truth['a']
        det = detector.detect(frame.image, priors={'a': (u + 3.0, v + 3.0)}, names=['a'])
        assert set(det) == {'a'}
        assert np.hypot(det['a'].u - u, det['a'].v - v) < 0.3


def test_detector_ignores_white_fixtures_and_hidden_beacon():
    detector = BeaconDetector(APPEARANCES)
    frame = list(make_sequence('occlusion'))[20]
    detections = detector.detect(frame.image)
    assert 'a' not in detections and 'b' in detections
    assert all(c.name in ('a', 'b') for c in detector.candidates(frame.image))


def test_detector_config_validation():
    with pytest.raises(ValueError):
        BeaconDetector([])
    with pytest.raises(ValueError):
        BeaconDetector(APPEARANCES, DetectorConfig(min_radius=10, max_radius=5))
