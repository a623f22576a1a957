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


def _shaded_disc(cx, cy, radius, slope, noise_sigma, rng, size=48):
    """Draw a beacon-red disc (area coverage, 8x8 supersampled) on grey, brightness ramping."""
    fine = (np.arange(size * 8) + 0.5) / 8.0 - 0.5        # pixel i is centred at i
    inside = ((fine[None, :] - cx) ** 2 + (fine[:, None] - cy) ** 2) <= radius ** 2
    coverage = inside.reshape(size, 8, size, 8).mean(axis=(1, 3))
    grey = np.full(3, 90.0)
    gain = 1.0 + slope * (np.arange(size)[None, :] - cx)      # brighter to the left
    colour = np.asarray(BEACON_A_BGR, float)
    image = grey + coverage[..., None] * (gain[..., None] * colour - grey)
    image = image + rng.normal(0.0, noise_sigma, image.shape)
    return np.clip(np.round(image), 0, 255).astype(np.uint8)


def test_measure_centre_is_unbiased_under_vignetting_and_states_its_noise():
    # Vignetting makes a blob brighter on its side nearer the image centre; a centroid weighted
    # by brightness moves there. The measured centre must not, and its stated covariance must
    # be the scatter the image noise causes (truth: the disc's geometric centre).
    rng = np.random.default_rng(7)
    errors, stated = [], []
    for _ in range(200):
        cx, cy = 24.0 + rng.uniform(-0.5, 0.5), 24.0 + rng.uniform(-0.5, 0.5)
        image = _shaded_disc(cx, cy, 8.0, -0.01, 2.0, rng)
        m = measure_centre(image, APPEARANCES[0], cx + 1.0, cy - 1.0, 14)
        errors.append((m.u - cx, m.v - cy))
        stated.append(np.sqrt(np.diag(m.covariance)))
    errors, stated = np.array(errors), np.median(stated, axis=0)
    scatter = errors.std(axis=0)
    # a 1 %/px brightness ramp moved the old peak-relative centroid by 0.16 px
    assert np.all(np.abs(errors.mean(axis=0)) < 0.01), errors.mean(axis=0)
    assert np.all(stated > 0.6 * scatter) and np.all(stated < 1.6 * scatter), (stated, scatter)
