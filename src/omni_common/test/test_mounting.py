"""The mounting's rotation convention, lever arm and parameters (omni_common.mounting)."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from omni_common.mounting import IDEAL_MOUNTING, MOUNTING_NAMES, MOUNTING_PARAMETERS, Mounting


def test_the_tilt_is_told_in_base_link_axes_whatever_the_image_yaw():
    for image_yaw in (0.0, 37.0, -120.0):
        leaning_forward = Mounting(lens_pitch_deg=2.0, image_yaw_deg=image_yaw)
        axis = leaning_forward.rotation() @ [0.0, 0.0, 1.0]
        assert axis[0] == pytest.approx(math.sin(math.radians(2.0)))
        assert axis[1] == pytest.approx(0.0, abs=1e-15)
        leaning_right = Mounting(lens_roll_deg=3.0, image_yaw_deg=image_yaw)
        axis = leaning_right.rotation() @ [0.0, 0.0, 1.0]
        assert axis[1] == pytest.approx(-math.sin(math.radians(3.0)))
        assert axis[0] == pytest.approx(0.0, abs=1e-15)


def test_image_yaw_turns_the_image_up_direction_counter_clockwise():
    turned = Mounting(image_yaw_deg=90.0).rotation() @ [1.0, 0.0, 0.0]
    assert turned == pytest.approx([0.0, 1.0, 0.0], abs=1e-15)


def test_rotation_is_proper_and_ideal_is_identity():
    rotation = Mounting(lens_roll_deg=-1.3, lens_pitch_deg=2.2, image_yaw_deg=15.0).rotation()
    assert rotation @ rotation.T == pytest.approx(np.eye(3), abs=1e-15)
    assert np.linalg.det(rotation) == pytest.approx(1.0)
    assert np.array_equal(IDEAL_MOUNTING.rotation(), np.eye(3))
    assert IDEAL_MOUNTING.ideal and not IDEAL_MOUNTING.tilted
    assert Mounting(lens_offset_x=0.01).tilted is False
    assert Mounting(lens_offset_x=0.01).ideal is False


def test_lens_pose_and_base_pose_undo_each_other_and_rotate_with_the_heading():
    mounting = Mounting(lens_offset_x=0.05, lens_offset_y=-0.03)
    # heading +90 deg: the forward offset points along map +y, the right one along map +x
    lens_x, lens_y, _ = mounting.lens_pose(1.0, 2.0, math.pi / 2)
    assert (lens_x, lens_y) == pytest.approx((1.03, 2.05))
    rng = np.random.default_rng(0)
    x, y, yaw = rng.uniform(-3, 3, 50), rng.uniform(-3, 3, 50), rng.uniform(-4, 4, 50)
    back = mounting.base_pose(*mounting.lens_pose(x, y, yaw))
    assert np.allclose(back, (x, y, yaw), atol=1e-12)


def test_the_lever_arm_jacobian_matches_finite_differences():
    mounting = Mounting(lens_offset_x=0.07, lens_offset_y=0.02)
    lens = np.array([0.4, 1.1, 0.8])
    step = 1e-7
    numeric = np.stack([(np.array(mounting.base_pose(*(lens + step * e)))
                         - np.array(mounting.base_pose(*(lens - step * e)))) / (2 * step)
                        for e in np.eye(3)], axis=1)
    assert mounting.base_from_lens_jacobian(lens[2]) == pytest.approx(numeric, abs=1e-7)


def test_parameters_round_trip_and_are_declared_with_ranges():
    mounting = Mounting(0.01, -0.02, 0.5, -1.5, 3.0)
    assert Mounting.from_parameters(SimpleNamespace(**mounting.to_parameters())) == mounting
    assert Mounting.from_parameters(SimpleNamespace()) == IDEAL_MOUNTING
    assert tuple(spec.name for spec in MOUNTING_PARAMETERS) == MOUNTING_NAMES
    for spec in MOUNTING_PARAMETERS:
        assert spec.description and spec.default == 0.0


def test_a_non_finite_value_is_refused():
    with pytest.raises(ValueError, match='lens_roll_deg'):
        Mounting(lens_roll_deg=float('nan'))
