"""Beacon-map consistency (beacon_geometry) and the detector's geometric choice against a decoy."""
import numpy as np
import pytest

from omni_calib.fisheye_model import base_to_optical
from omni_tracker.appearance import BeaconAppearance
from omni_tracker.beacon_geometry import BeaconMap, PairConsistency, nominal_camera_model
from omni_tracker.detector import BeaconDetector
from omni_tracker.synthetic_scene import (BEACON_A_BGR, BEACON_B_BGR, Blob, draw_blob,
                                          textured_background)

BEACONS = {'a': (0.0, 0.0, 2.43), 'b': (1.67, 0.0, 2.46)}
DECOY = (0.55, 0.80, 2.40)          # the simulator's stress_decoy: A's colour, 1 m from A
LENS_HEIGHT = 0.88
APPEARANCES = [BeaconAppearance('a', BEACON_A_BGR), BeaconAppearance('b', BEACON_B_BGR)]


def project(model, pose, point):
    """Pixel of a map point seen from robot pose (x, y, yaw) through the upward lens."""
    x, y, yaw = pose
    d = np.asarray(point, float) - (x, y, LENS_HEIGHT)
    c, s = np.cos(yaw), np.sin(yaw)
    base = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])
    return model.ray_to_pixel(base_to_optical(base[None]))[0]


def poses(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-1.2, 2.8, n), rng.uniform(-3.0, 3.0, n),
                            rng.uniform(-np.pi, np.pi, n)])


@pytest.fixture(scope='module')
def consistency():
    return PairConsistency(nominal_camera_model(), BeaconMap(BEACONS, LENS_HEIGHT))


def test_true_pairs_are_consistent_and_decoy_pairs_mostly_not(consistency):
    model = consistency.model
    true_errors, decoy_errors = [], []
    for pose in poses(200):
        a, b, decoy = (project(model, pose, p) for p in (BEACONS['a'], BEACONS['b'], DECOY))
        # Half a pixel of detection noise on the true pair.
        noise = np.random.default_rng(1).normal(0, 0.5, 4)
        err = consistency.normalised_errors('a', [a + noise[:2], decoy], 'b', [b + noise[2:]])
        true_errors.append(err[0, 0])
        decoy_errors.append(err[1, 0])
    true_errors, decoy_errors = np.array(true_errors), np.array(decoy_errors)
    assert np.all(consistency.consistent(true_errors)), true_errors.max()
    assert np.median(true_errors) < 1.0
    # Poses where the decoy happens to sit on A's range circle around B cannot be told apart.
    assert np.mean(consistency.consistent(decoy_errors)) < 0.2
    assert np.median(decoy_errors) > 4.0


def test_spacing_and_validation():
    beacon_map = BeaconMap(BEACONS, LENS_HEIGHT)
    assert beacon_map.spacing('a', 'b') == pytest.approx(1.67)
    with pytest.raises(ValueError, match='above the lens'):
        BeaconMap({'a': (0, 0, 0.5)}, LENS_HEIGHT)
    with pytest.raises(ValueError, match='three finite'):
        BeaconMap({'a': (0, 0)}, LENS_HEIGHT)
    with pytest.raises(ValueError):
        PairConsistency(nominal_camera_model(), beacon_map, pixel_sigma=0.0)


def test_rays_at_or_beyond_the_horizon_are_never_consistent(consistency):
    model = consistency.model
    rim = (model.cx + model.radius_from_incidence(np.radians(91.0)), model.cy)
    err = consistency.normalised_errors('a', [rim], 'b', [(model.cx, model.cy)])
    assert not consistency.consistent(err).any()


def scene_image(model, pose, seed):
    """
    Draw the beacons and a same-hue decoy at their exact projections.

    A is a little dimmer than the decoy, so colour alone would pick the decoy.
    """
    rng = np.random.default_rng(seed)
    image = textured_background(800, rng, fixtures=0)
    pixels = {}
    for name, point, bgr in (('a', BEACONS['a'], tuple(0.85 * c for c in BEACON_A_BGR)),
                             ('b', BEACONS['b'], BEACON_B_BGR), ('decoy', DECOY, BEACON_A_BGR)):
        u, v = project(model, pose, point)
        pixels[name] = (u, v)
        draw_blob(image, Blob(u, v, 7.0, 7.0, bgr))
    image += rng.normal(0, 2.0, image.shape)
    return np.clip(image + 0.5, 0, 255).astype(np.uint8), pixels


def test_first_frame_detection_picks_the_beacon_not_the_decoy(consistency):
    model = consistency.model
    plain = BeaconDetector(APPEARANCES)
    geometric = BeaconDetector(APPEARANCES, geometry=consistency)
    plain_swaps = 0
    checked = 0
    for k, pose in enumerate(poses(40, seed=3)):
        image, truth = scene_image(model, pose, k)
        if not all(60 < c < 740 for c in np.ravel(list(truth.values()))):
            continue
        if np.hypot(*(np.subtract(truth['a'], truth['decoy']))) < 25:
            continue   # blobs merge: nothing to choose between
        errors = consistency.normalised_errors('a', [truth['decoy']], 'b', [truth['b']])
        if consistency.consistent(errors)[0, 0]:
            continue   # geometrically ambiguous pose (see above)
        checked += 1
        det = geometric.detect(image)
        assert set(det) == {'a', 'b'}
        assert np.hypot(det['a'].u - truth['a'][0], det['a'].v - truth['a'][1]) < 0.5, k
        assert np.isfinite(det['a'].geometry_error)
        naive = plain.detect(image)
        plain_swaps += np.hypot(naive['a'].u - truth['decoy'][0],
                                naive['a'].v - truth['decoy'][1]) < 1.0
    assert checked >= 15
    assert plain_swaps >= checked // 2     # the test is meaningful: colour alone picks the decoy


def test_single_redetection_uses_the_other_beacons_track(consistency):
    model = consistency.model
    geometric = BeaconDetector(APPEARANCES, geometry=consistency)
    pose = (0.9, 1.2, 0.4)
    image, truth = scene_image(model, pose, 0)
    # A re-detected with B tracked: the decoy is rejected even with a prior sitting on it.
    det = geometric.detect(image, priors={'a': truth['decoy']}, names=['a'],
                           anchors={'b': truth['b']})
    assert np.hypot(det['a'].u - truth['a'][0], det['a'].v - truth['a'][1]) < 0.5
    # True A hidden (only the decoy left): nothing rather than the decoy.
    hidden = image.copy()
    u, v = (int(round(c)) for c in truth['a'])
    hidden[v - 12:v + 13, u - 12:u + 13] = 150
    assert geometric.detect(hidden, names=['a'], anchors={'b': truth['b']}) == {}
    assert geometric.geometry_rejections == ['a']
    # Without the other beacon's track, the prior decides.
    det = geometric.detect(image, priors={'a': truth['a']}, names=['a'])
    assert np.hypot(det['a'].u - truth['a'][0], det['a'].v - truth['a'][1]) < 0.5
