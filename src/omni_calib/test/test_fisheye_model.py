import math

import numpy as np
import pytest

from omni_calib.fisheye_model import (FisheyeModel, MAX_INCIDENCE_RAD, base_to_optical,
                                      optical_to_base)

LENS = dict(f=236.0, cx=403.7, cy=396.2, k=[0.018, -0.0021])


def full_field_rays(n=200000, seed=0):
    rng = np.random.default_rng(seed)
    omega = rng.uniform(0, MAX_INCIDENCE_RAD, n)
    phi = rng.uniform(-math.pi, math.pi, n)
    return np.stack([np.sin(omega) * np.cos(phi), np.sin(omega) * np.sin(phi), np.cos(omega)], -1)


def test_round_trip_over_the_whole_field():
    model = FisheyeModel(**LENS)
    rays = full_field_rays()
    back = model.pixel_to_ray(model.ray_to_pixel(rays))
    assert np.max(np.abs(back - rays)) < 1e-9
    pixels = model.ray_to_pixel(rays)
    assert np.max(np.abs(model.ray_to_pixel(model.pixel_to_ray(pixels)) - pixels)) < 1e-9


def test_axis_and_equidistant_radius():
    model = FisheyeModel(f=250.0, cx=400.0, cy=400.0)
    np.testing.assert_allclose(model.ray_to_pixel([[0, 0, 1.0]]), [[400.0, 400.0]])
    np.testing.assert_allclose(model.pixel_to_ray([[400.0, 400.0]]), [[0, 0, 1.0]])
    # 90 degrees off axis toward image right is r = f * pi/2
    np.testing.assert_allclose(model.ray_to_pixel([[1.0, 0, 0]]), [[400 + 250 * math.pi / 2, 400]])


def test_contract_axes_image_top_is_forward_and_right_is_left():
    model = FisheyeModel(f=250.0, cx=400.0, cy=400.0)
    forward_up = base_to_optical([[1.0, 0.0, 1.0]])   # ahead of the robot, above it
    left_up = base_to_optical([[0.0, 1.0, 1.0]])
    (uf, vf), = model.ray_to_pixel(forward_up)
    (ul, vl), = model.ray_to_pixel(left_up)
    assert vf < 400 and abs(uf - 400) < 1e-9       # forward -> image top
    assert ul > 400 and abs(vl - 400) < 1e-9       # robot left -> image right
    np.testing.assert_allclose(optical_to_base(base_to_optical([[1, 2, 3]])), [[1, 2, 3]])


def test_non_monotonic_lens_is_refused():
    with pytest.raises(ValueError, match='non-monotonic'):
        FisheyeModel(f=200, cx=400, cy=400, k=[-0.5])


def test_dict_round_trip_and_validation():
    model = FisheyeModel(**LENS)
    again = FisheyeModel.from_dict(model.to_dict())
    assert again.to_dict() == model.to_dict()
    with pytest.raises(ValueError, match="lacks required field 'f'"):
        FisheyeModel.from_dict({'cx': 1, 'cy': 2})
    with pytest.raises(ValueError, match='malformed'):
        FisheyeModel.from_dict({'f': 'abc', 'cx': 1, 'cy': 2})
