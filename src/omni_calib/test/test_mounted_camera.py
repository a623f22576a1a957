"""A lens seen through its mounting: rays in the levelled optical frame (MountedCamera)."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from omni_calib.fisheye_model import base_to_optical, optical_to_base
from omni_calib.mounted_camera import bare_lens, mounted, MountedCamera
from omni_common.mounting import Mounting

TILTED = Mounting(lens_offset_x=0.05, lens_roll_deg=1.5, lens_pitch_deg=-2.0,
                  image_yaw_deg=12.0)


def _base_from_lens(mounting):
    # built apart from omni_common.mounting: extrinsic z (image yaw), x (roll), y (pitch)
    return Rotation.from_euler('zxy', [mounting.image_yaw_deg, mounting.lens_roll_deg,
                                       mounting.lens_pitch_deg], degrees=True).as_matrix()


def test_a_direction_on_the_robot_lands_where_the_tilted_lens_sees_it(true_lens):
    camera = MountedCamera(true_lens, TILTED)
    rng = np.random.default_rng(4)
    azimuth, incidence = rng.uniform(-np.pi, np.pi, 200), rng.uniform(0.0, 1.4, 200)
    in_base = np.stack([np.sin(incidence) * np.cos(azimuth), np.sin(incidence) * np.sin(azimuth),
                        np.cos(incidence)], axis=-1)
    in_lens = in_base @ _base_from_lens(TILTED)                # lens_from_base, row-wise
    expected = true_lens.ray_to_pixel(base_to_optical(in_lens))
    assert camera.ray_to_pixel(base_to_optical(in_base)) == pytest.approx(expected, abs=1e-9)
    rays = optical_to_base(camera.pixel_to_ray(expected))
    assert rays == pytest.approx(in_base, abs=1e-9)


def test_the_zenith_moves_off_the_principal_point_by_the_tilt(true_lens):
    camera = MountedCamera(true_lens, Mounting(lens_pitch_deg=2.0))
    zenith = camera.ray_to_pixel(np.array([0.0, 0.0, 1.0]))
    # leaning forward (base +x = image up), straight up is seen behind the axis: image down
    shift = zenith[1] - true_lens.cy
    assert shift == pytest.approx(true_lens.f * np.radians(2.0), rel=0.05)
    assert abs(zenith[0] - true_lens.cx) < 1e-6


def test_the_lens_properties_stay_the_lens_and_an_untilted_mounting_is_the_bare_lens(true_lens):
    camera = mounted(true_lens, TILTED)
    assert isinstance(camera, MountedCamera)
    assert (camera.cx, camera.cy, camera.width) == (true_lens.cx, true_lens.cy, true_lens.width)
    assert bare_lens(camera) is true_lens and bare_lens(true_lens) is true_lens
    assert mounted(true_lens, Mounting(lens_offset_x=0.1)) is true_lens
    assert mounted(true_lens, None) is true_lens
