"""Rectification maps: perspective and panorama geometry, CameraInfo fields."""
import math

import numpy as np

from omni_calib.fisheye_model import FisheyeModel, base_to_optical
from omni_calib.rectify import (camera_info_fields, panorama_maps, panorama_rays,
                                perspective_focal,
                                perspective_maps, perspective_rays)

LENS = FisheyeModel(f=236.0, cx=403.7, cy=396.2, k=[0.018, -0.0021])


def test_perspective_map_is_a_pinhole_view_up_the_axis():
    map_x, map_y = perspective_maps(LENS, 101, 81, 90.0)
    assert map_x.shape == (81, 101) and map_x.dtype == np.float32
    # Centre pixel looks straight up: the principal point.
    assert abs(map_x[40, 50] - LENS.cx) < 1e-3 and abs(map_y[40, 50] - LENS.cy) < 1e-3
    # A pixel at the right edge sees 45 degrees off axis toward optical +x.
    focal = perspective_focal(101, 90.0)
    ray = perspective_rays(101, 81, 90.0)[40, 100]
    assert abs(math.degrees(math.atan(ray[0])) - math.degrees(math.atan(50 / focal))) < 1e-9
    expected = LENS.ray_to_pixel(ray[None])[0]
    np.testing.assert_allclose([map_x[40, 100], map_y[40, 100]], expected, atol=1e-3)


def test_panorama_layout_forward_in_the_middle_left_to_the_left():
    rays = panorama_rays(360, 90, -2.5, 60.0)
    middle = rays[45, 180]
    forward = base_to_optical([1.0, 0.0, 0.0])
    left = base_to_optical([0.0, 1.0, 0.0])
    assert middle @ forward > 0.95 * np.linalg.norm(middle[:2])
    assert rays[45, 90] @ left > 0.95 * np.linalg.norm(rays[45, 90][:2])
    # Rows: top high elevation, bottom just below the horizon, spaced by tan(elevation).
    elevation = np.degrees(np.arcsin(rays[:, 0, 2]))
    assert elevation[0] > elevation[-1] and elevation[0] < 60 and elevation[-1] > -2.5
    np.testing.assert_allclose(np.diff(np.tan(np.radians(elevation))),
                               np.diff(np.tan(np.radians(elevation)))[0])
    map_x, map_y = panorama_maps(LENS, 360, 90, -10.0, 60.0)
    assert np.all(map_x[-1] == -1)              # 10 deg below the horizon is outside 185 deg
    assert np.all(map_x[0] >= 0)


def test_camera_info_fields_match_the_model():
    fields = camera_info_fields(LENS)
    assert fields['distortion_model'] == 'equidistant'
    assert fields['d'] == [0.018, -0.0021, 0.0, 0.0]
    assert fields['k'] == [236.0, 0.0, 403.7, 0.0, 236.0, 396.2, 0.0, 0.0, 1.0]
    assert (fields['width'], fields['height']) == (800, 800)
    # OpenCV's fisheye with these K, D reproduces our model below 90 degrees.
    import cv2
    rays = np.array([[0.3, -0.2, 1.0], [1.0, 0.5, 0.4], [-0.7, 0.1, 0.2]])
    k = np.array(fields['k']).reshape(3, 3)
    ours = LENS.ray_to_pixel(rays)
    theirs, _ = cv2.fisheye.projectPoints(rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), k,
                                          np.array(fields['d']).reshape(4, 1))
    np.testing.assert_allclose(theirs.reshape(-1, 2), ours, atol=1e-6)
