"""The renderer against its own ground truth: beacon pixels, frames, determinism, sensor noise."""
import copy
import math

import numpy as np
import pytest

from omni_sim.renderer import Renderer
from omni_sim.scene import Scene, SceneError, load_scene

BEACON_A, BEACON_B = 0, 1


@pytest.fixture(scope='module')
def scene():
    return load_scene()


@pytest.fixture(scope='module')
def renderer(scene):
    return Renderer(scene)


def _colour_excess(image, colour):
    """Per-pixel strength of a beacon colour: its dominant channel above the mean of the others."""
    channel = int(np.argmax(colour))
    others = [c for c in range(3) if c != channel]
    pixels = image.astype(float)
    return pixels[..., channel] - pixels[..., others].mean(axis=-1)


def measured_centroid(image, colour, guess, half=22):
    """Coverage-weighted centroid of a beacon blob near ``guess`` (local background removed)."""
    u0, v0 = int(round(guess[0])) - half, int(round(guess[1])) - half
    patch = _colour_excess(image[v0:v0 + 2 * half + 1, u0:u0 + 2 * half + 1], colour)
    border = np.concatenate([patch[0], patch[-1], patch[:, 0], patch[:, -1]])
    weight = np.clip(patch - np.median(border), 0.0, None)
    weight[weight < 0.02 * weight.max()] = 0.0
    v, u = np.mgrid[0:patch.shape[0], 0:patch.shape[1]]
    total = weight.sum()
    return np.array([u0 + (u * weight).sum() / total, v0 + (v * weight).sum() / total]), weight


POSES = [(0.8, 1.2, 0.0), (0.8, 1.2, 1.1), (1.31, 1.35, math.radians(45)), (2.3, 0.9, -2.4),
         (-0.6, 0.7, 2.9), (0.8, -1.2, 0.0), (0.8, -1.2, -1.1), (1.31, -1.35, math.radians(-45)),
         (2.3, -0.9, 2.4), (-0.6, -0.7, -2.9), (0.4, 0.3, 0.5)]


@pytest.mark.parametrize('pose', POSES)
def test_beacons_appear_at_the_pixel_the_forward_model_predicts(renderer, scene, pose):
    image = renderer.render(*pose, t=0.0, noise=False)
    truth = renderer.beacon_truth(*pose)
    for index in (BEACON_A, BEACON_B):
        assert truth[index, 2] == 1.0
        centroid, _ = measured_centroid(image, scene.beacons[index].colour, truth[index, :2])
        assert np.linalg.norm(centroid - truth[index, :2]) < 0.25, (pose, index, centroid, truth)


def test_truth_pixel_is_the_model_projection_of_the_sphere_centre(renderer, scene):
    # Independent re-derivation with the frame contract: optical x = base +y, y = base -x.
    x, y, yaw = 1.1, -0.7, 0.8
    beacon = scene.beacons[BEACON_B].position
    dx, dy, dz = beacon[0] - x, beacon[1] - y, beacon[2] - scene.lens_height
    forward = math.cos(yaw) * dx + math.sin(yaw) * dy
    left = -math.sin(yaw) * dx + math.cos(yaw) * dy
    expected = scene.model.ray_to_pixel(np.array([[left, -forward, dz]]))[0]
    assert np.allclose(renderer.beacon_truth(x, y, yaw)[BEACON_B, :2], expected, atol=1e-9)


def test_image_top_is_robot_forward_and_image_right_is_robot_left(renderer, scene):
    model = scene.model
    # Facing +X from between the beacons but off to y<0: B is ahead-left, A behind-left.
    truth = renderer.beacon_truth(1.2, -0.8, 0.0)
    (ua, va), (ub, vb) = truth[BEACON_A, :2], truth[BEACON_B, :2]
    assert vb < model.cy < va          # ahead = up, behind = down
    assert ua > model.cx and ub > model.cx   # left = image right
    # And the rendered colours are really there.
    image = renderer.render(1.2, -0.8, 0.0, noise=False)
    for index, (u, v) in ((BEACON_A, (ua, va)), (BEACON_B, (ub, vb))):
        pixel = image[int(round(v)), int(round(u))].astype(float)
        assert np.abs(pixel - scene.beacons[index].colour).max() < 45


def test_beacon_looks_like_a_uniform_disc_with_a_soft_edge(renderer, scene):
    pose = (0.9, 0.8, 0.3)
    image = renderer.render(*pose, noise=False)
    u, v = renderer.beacon_truth(*pose)[BEACON_A, :2]
    _, weight = measured_centroid(image, scene.beacons[BEACON_A].colour, (u, v))
    full = weight.max()
    interior = weight > 0.98 * full
    edge = (weight > 0.05 * full) & (weight < 0.95 * full)
    assert interior.sum() > 3 * edge.sum() / 4   # a filled disc, not a ring
    assert edge.sum() > 0                        # anti-aliased, not a hard binary edge
    # Fully covered pixels are uniform: vignetting only, well under one grey level across.
    assert np.ptp(weight[interior]) < 3.0


def test_same_pose_and_time_give_the_same_bytes_and_noise_is_seeded(renderer):
    first = renderer.render(0.5, 1.0, 0.2, t=1.3)
    again = renderer.render(0.5, 1.0, 0.2, t=1.3)
    later = renderer.render(0.5, 1.0, 0.2, t=1.4)
    assert first.dtype == np.uint8 and first.shape == (800, 800, 3)
    assert first.tobytes() == again.tobytes()
    difference = first.astype(float) - later.astype(float)
    field = renderer.field
    # Only noise differs; per channel sigma 2 -> difference sigma 2*sqrt(2).
    assert 2.0 < difference[field].std() < 3.6
    assert np.all(first[~field] == 0)


def test_noise_level_matches_the_scene(renderer, scene):
    clean = renderer.render(0.5, 1.0, 0.2, t=0.0, noise=False).astype(float)
    noisy = renderer.render(0.5, 1.0, 0.2, t=0.0).astype(float)
    inside = renderer.field & (clean.min(axis=-1) > 20) & (clean.max(axis=-1) < 235)
    assert abs((noisy - clean)[inside].std() - scene.noise_sigma) < 0.15


def _variant(scene, **sensor):
    data = scene.to_dict()
    data['sensor'].update(sensor)
    return Renderer(Scene(data))


def test_exposure_gain_and_vignetting(scene):
    renderer = _variant(scene, exposure_gain=[[0.0, 1.0], [1.0, 1.0], [1.2, 0.5]], noise_sigma=0.0)
    bright = renderer.render(0.5, 1.0, 0.0, t=0.5).astype(float)
    dim = renderer.render(0.5, 1.0, 0.0, t=2.0).astype(float)
    field = renderer.field
    assert abs(dim[field].sum() / bright[field].sum() - 0.5) < 0.01
    # Vignetting: the same wall colour is darker at the rim than nearer the centre.
    model = scene.model
    v, u = np.mgrid[0:model.height, 0:model.width]
    radius = np.hypot(u - model.cx, v - model.cy)
    rim = field & (radius > 0.95 * model.max_radius)
    assert bright[rim].mean() < 0.8 * np.median(bright[field & (radius < 0.5 * model.max_radius)])


def test_motion_blur_smears_a_beacon_along_the_motion(scene):
    renderer = _variant(scene, exposure_time=0.04, noise_sigma=0.0)
    pose = (0.9, 0.8, 0.3)
    still = renderer.render(*pose, noise=False)
    assert renderer.blur_subframes((0.0, 0.0, 0.0)) == 1
    assert renderer.blur_subframes((0.0, 0.0, 3.0)) > 4
    spun = renderer.render(*pose, velocity=(0.0, 0.0, 3.0), noise=False)
    truth = renderer.beacon_truth(*pose)[BEACON_A, :2]
    colour = scene.beacons[BEACON_A].colour
    centroid_still, weight_still = measured_centroid(still, colour, truth, half=30)
    centroid_spun, weight_spun = measured_centroid(spun, colour, truth, half=30)
    # Blur keeps the centre (symmetric exposure) but spreads the blob tangentially.
    assert np.linalg.norm(centroid_spun - centroid_still) < 0.5
    tangent = np.array([-(truth[1] - scene.model.cy), truth[0] - scene.model.cx])
    tangent /= np.linalg.norm(tangent)

    def spread(weight):
        v, u = np.mgrid[0:weight.shape[0], 0:weight.shape[1]]
        along = u * tangent[0] + v * tangent[1]
        mean = (along * weight).sum() / weight.sum()
        return math.sqrt(((along - mean) ** 2 * weight).sum() / weight.sum())
    assert spread(weight_spun) > 1.5 * spread(weight_still)


def test_occluder_hides_a_beacon_and_truth_reports_it(scene):
    data = scene.to_dict()
    beacon = scene.beacons[BEACON_A].position
    pose = (0.9, 0.8, 0.3)
    height = 1.9
    lens = np.array([pose[0], pose[1], scene.lens_height])
    sight = lens + (height - lens[2]) / (beacon[2] - lens[2]) * (beacon - lens)
    data['occluders'] = [{'radius': 0.15, 'height': height, 'colour': [60, 60, 60],
                          'keyframes': [[1.0, float(sight[0]), float(sight[1])],
                                        [2.0, float(sight[0]), float(sight[1])]]}]
    renderer = Renderer(Scene(data))
    assert renderer.beacon_truth(*pose, t=0.5)[BEACON_A, 2] == 1.0
    assert renderer.beacon_truth(*pose, t=1.5)[BEACON_A, 2] == 0.0
    assert renderer.beacon_truth(*pose, t=1.5)[BEACON_B, 2] == 1.0
    hidden = renderer.render(*pose, t=1.5, noise=False)
    u, v = renderer.beacon_truth(*pose, t=1.5)[BEACON_A, :2]
    excess = _colour_excess(hidden[int(v) - 15:int(v) + 16, int(u) - 15:int(u) + 16],
                            scene.beacons[BEACON_A].colour)
    assert excess.max() < 20


def test_beacon_outside_the_field_has_nan_pixel(scene):
    data = scene.to_dict()
    data['beacons'][1]['position'] = [2.9, 3.8, 0.2]   # 4.5 deg below the lens horizon
    renderer = Renderer(Scene(data))
    truth = renderer.beacon_truth(-1.4, -3.8, 0.0)
    assert np.all(np.isnan(truth[1, :2])) and truth[1, 2] == 0.0


def test_bad_scene_files_raise_one_clear_error(tmp_path, scene):
    broken = tmp_path / 'broken.yaml'
    broken.write_text('camera: [unclosed\n')
    with pytest.raises(SceneError, match='not valid YAML'):
        load_scene(str(broken))
    with pytest.raises(SceneError, match='cannot read'):
        load_scene(str(tmp_path / 'missing.yaml'))
    data = scene.to_dict()
    data['beacons'][0]['radius'] = -1
    with pytest.raises(SceneError, match=r'beacons\[0\]\.radius'):
        Scene(data)
    data = scene.to_dict()
    data['beacons'][0]['position'] = [0.0, 0.0, 3.5]
    with pytest.raises(SceneError, match='between the floor and the ceiling'):
        Scene(data)
    data = copy.deepcopy(scene.to_dict())
    data['camera']['k'] = [-0.5]
    with pytest.raises(SceneError, match='camera'):
        Scene(data)


def test_misspelt_scene_keys_are_reported(scene):
    data = scene.to_dict()
    data['sensor']['noise_sigam'] = 3.0
    with pytest.raises(SceneError, match='unknown key.*noise_sigam.*sensor'):
        Scene(data)


def test_image_size_comes_from_the_scene(scene):
    data = scene.to_dict()
    data['camera'].update(f=118.0, cx=201.85, cy=198.1, width=400, height=400)
    small = Renderer(Scene(data))
    image = small.render(0.8, 1.2, 0.3, noise=False)
    assert image.shape == (400, 400, 3)
    truth = small.beacon_truth(0.8, 1.2, 0.3)
    centroid, _ = measured_centroid(image, scene.beacons[BEACON_A].colour, truth[BEACON_A, :2],
                                    half=12)
    assert np.linalg.norm(centroid - truth[BEACON_A, :2]) < 0.25


def test_bad_pose_is_rejected(renderer):
    with pytest.raises(ValueError):
        renderer.render(math.nan, 0.0, 0.0)
