"""
Rectification maps from any camera model with ``ray_to_pixel`` (FisheyeModel or SvrMapping).

Maps are built once (vectorised over all output pixels); each frame is then one ``cv2.remap``.
- Perspective: a virtual pinhole looking up the optical axis, image axes = optical x (right) and
  y (down), focal length from the horizontal field of view.
- Panorama (cylindrical unwrap): columns are the azimuth around the robot, robot forward in the
  middle and robot left to the left (as seen from inside the ring); rows are elevation above the
  lens's horizontal plane, top = highest, spaced by tan(elevation) (a true cylinder projection).
Output pixels whose ray falls outside the lens's field map to -1 and come out black.
"""
import math

import cv2
import numpy as np

from omni_calib.fisheye_model import base_to_optical


def _rays_to_maps(model, rays, shape):
    pixels = model.ray_to_pixel(rays.reshape(-1, 3))
    incidence = np.arctan2(np.hypot(rays[..., 0], rays[..., 1]), rays[..., 2]).reshape(-1)
    outside = incidence > getattr(model, 'max_incidence', math.pi)
    pixels[outside] = -1.0
    pixels = pixels.reshape(shape + (2,)).astype(np.float32)
    return np.ascontiguousarray(pixels[..., 0]), np.ascontiguousarray(pixels[..., 1])


def perspective_focal(width, fov_deg):
    return (width / 2.0) / math.tan(math.radians(fov_deg) / 2.0)


def perspective_rays(width, height, fov_deg):
    focal = perspective_focal(width, fov_deg)
    u, v = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    return np.stack([(u - (width - 1) / 2.0) / focal, (v - (height - 1) / 2.0) / focal,
                     np.ones_like(u)], axis=-1)


def perspective_maps(model, width=640, height=640, fov_deg=120.0):
    return _rays_to_maps(model, perspective_rays(width, height, fov_deg), (height, width))


def panorama_rays(width, height, min_elevation_deg=-2.5, max_elevation_deg=60.0):
    columns = (np.arange(width) + 0.5) / width
    azimuth = math.pi - 2.0 * math.pi * columns                  # base_link yaw, CCW, left first
    top = math.tan(math.radians(max_elevation_deg))
    bottom = math.tan(math.radians(min_elevation_deg))
    rows = (np.arange(height) + 0.5) / height
    elevation = np.arctan(top + (bottom - top) * rows)
    az, el = np.meshgrid(azimuth, elevation)
    base = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)
    return base_to_optical(base)


def panorama_maps(model, width=1440, height=360, min_elevation_deg=-2.5, max_elevation_deg=60.0):
    return _rays_to_maps(model, panorama_rays(width, height, min_elevation_deg, max_elevation_deg),
                         (height, width))


def remap(image, maps):
    return cv2.remap(image, maps[0], maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)


def camera_info_fields(model):
    """
    sensor_msgs/CameraInfo fields for the raw fisheye image.

    ``equidistant`` is ROS's (and OpenCV's) Kannala-Brandt model theta_d = theta (1 + k1 theta^2
    + ... + k4 theta^8), the same polynomial as ours, so D = our k1..k4 (padded with zeros). It is
    an approximation in two ways: ROS consumers compute theta from a pinhole ray, so they cannot
    use incidence >= 90 degrees, and coefficients past k4 are dropped. A double-sphere lens has
    no ROS distortion model: ``double_sphere`` with D = [xi, alpha] (Usenko et al. 2018).
    """
    if getattr(model, 'model_name', '') == 'double_sphere':
        fx, fy, distortion_model, d = model.fx, model.fy, 'double_sphere', [model.xi, model.alpha]
    else:
        fx = fy = model.f
        distortion_model = 'equidistant'
        d = list(model.k[:4]) + [0.0] * max(0, 4 - len(model.k))
    cx, cy = model.cx, model.cy
    return {'width': model.width, 'height': model.height, 'distortion_model': distortion_model,
            'd': [float(c) for c in d],
            'k': [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
            'r': [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            'p': [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]}


def perspective_camera_info_fields(width, height, fov_deg):
    """
    sensor_msgs/CameraInfo fields of the perspective view (perspective_maps): a pinhole.

    No distortion (``plumb_bob``, D = 0), focal length from the horizontal field of view,
    principal point in the middle (pixel centres at integer u, v), as perspective_rays builds it.
    """
    f = perspective_focal(width, fov_deg)
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    return {'width': int(width), 'height': int(height), 'distortion_model': 'plumb_bob',
            'd': [0.0] * 5, 'k': [f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0],
            'r': [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            'p': [f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0]}
