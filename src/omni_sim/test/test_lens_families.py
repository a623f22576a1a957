"""The double sphere lens renders the scene as its own closed-form projection says."""
import math

import numpy as np
import pytest

from omni_calib.fisheye_model import FisheyeModel
from omni_sim.lens_families import STRESS_LENS, DoubleSphereLens, lens_from_dict
from omni_sim.scene import Scene, SceneError, load_scene


def _unit_rays(count, seed=3):
    rng = np.random.default_rng(seed)
    omega = rng.uniform(0.0, math.radians(92.5), count)
    phi = rng.uniform(-math.pi, math.pi, count)
    return np.stack([np.sin(omega) * np.cos(phi), np.sin(omega) * np.sin(phi),
                     np.cos(omega)], axis=-1), omega


def test_round_trip_over_the_whole_field():
    lens = lens_from_dict(STRESS_LENS)
    rays, omega = _unit_rays(2000)
    pixels = lens.ray_to_pixel(rays)
    assert np.max(np.abs(lens.pixel_to_ray(pixels) - rays)) < 1e-12
    radius = np.hypot(pixels[:, 0] - lens.cx, pixels[:, 1] - lens.cy)
    assert np.allclose(radius, lens.radius_from_incidence(omega), atol=1e-9)
    assert np.allclose(lens.incidence_from_radius(radius), omega, atol=1e-12)
    assert lens.max_radius < 400.0 and np.all(lens.in_field(pixels))


def test_double_sphere_formula_by_hand():
    # one ray worked out from the published model: d1 = 1, d2 = |(x, y, xi + z)|
    lens = DoubleSphereLens(f=200.0, cx=400.0, cy=390.0, xi=-0.2, alpha=0.6)
    x, y, z = 0.6, 0.0, 0.8
    d2 = math.sqrt(x * x + (-0.2 + z) ** 2)
    u = 400.0 + 200.0 * x / (0.6 * d2 + 0.4 * (-0.2 + z))
    assert lens.ray_to_pixel(np.array([[x, y, z]]))[0] == pytest.approx([u, 390.0])


def test_family_dispatch_keeps_the_product_lens():
    scene = load_scene()
    assert type(scene.model) is FisheyeModel
    data = scene.to_dict()
    data['camera'] = dict(STRESS_LENS)
    assert isinstance(Scene(data).model, DoubleSphereLens)
    data['camera'] = dict(STRESS_LENS, model='pinhole')
    with pytest.raises(SceneError, match='unknown camera model'):
        Scene(data)
    with pytest.raises(ValueError, match='lacks required field'):
        lens_from_dict({'model': 'double_sphere', 'f': 200.0})
