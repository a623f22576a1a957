"""
Calibration scenes rendered through the true lens: cylinder (§2), strip/grid box (§3), boards.

Every image is ray traced: each pixel is split into ``supersample`` x ``supersample`` sub-pixels,
each sub-pixel's ray comes from ``FisheyeModel.pixel_to_ray``, is intersected analytically with
the scene, shaded, and the sub-pixels are averaged (anti-aliasing). A slight Gaussian blur stands
in for the lens's point-spread function and seeded sensor noise is added; ``jpeg_quality``
optionally round-trips the image through JPEG like a real photo. Pixels past the lens's
``max_incidence`` are black, as on a real 185-degree image circle.

Truth values are plain lists / floats (YAML-safe). All geometry is in the camera optical frame
(z up along the optical axis, x = image right, y = image down), metres.

Scenes
- ``render_cylinder``: the camera sits on the axis of a cylinder whose inner wall carries dark
  straight lines parallel to the axis; they image as radial lines through the principal point.
- ``render_grid_target``: the paper's Fig. 2 strip target generalised to cover the whole 185-degree
  field: a box (ceiling plus four walls reaching below the lens) whose faces carry alternating
  dark/light strips in two directions, i.e. a checker pattern. The strip-edge crossings are the
  calibration points (X-junctions, located to sub-pixel precision). ``GRID_TARGET`` describes the
  rig; the calibration detector uses the same description.
  ``ideal_points`` are the *undistorted* coordinates the SVR maps to: the ideal equidistant image
  of the same ray, ``c + f * omega * (cos phi, sin phi)`` with the true lens's f and (cx, cy). An
  equidistant (not pinhole) reference is used because it stays finite over the whole 185 degrees.
- ``render_checkerboard_views``: a planar checkerboard at random poses all around the lens (some
  past 90 degrees incidence, so partly outside the image circle).
"""
import math

import cv2
import numpy as np

from omni_calib.fisheye_model import NOMINAL_LENS
from omni_calib.targets import (GRID_TARGET, board_object_points, grid_target_points,
                                ideal_equidistant)

# The simulator's true lens (the scene YAML renders the same one); FisheyeModel(**TRUE_LENS).
TRUE_LENS = NOMINAL_LENS


# Cylinder rig: radius, top and bottom of the wall (m) relative to the lens, line count and width.
CYLINDER = dict(radius=0.25, top=0.9, bottom=-0.2, n_lines=24, line_width=0.012)

_DARK, _LIGHT = 35.0, 215.0
_ray_cache = {}


def _model_key(model):
    # any lens family (omni_sim.lens_families): its plain description identifies it
    return tuple(sorted((key, tuple(value) if isinstance(value, list) else value)
                        for key, value in model.to_dict().items()))


def supersampled_rays(model, supersample=3):
    """Get (H, W, S*S, 3) float32 sub-pixel unit rays and the (H, W, S*S) in-field mask, cached."""
    key = _model_key(model) + (supersample,)
    if key not in _ray_cache:
        offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
        du, dv = np.meshgrid(offsets, offsets)
        u = np.arange(model.width, dtype=float)[None, :, None] + du.ravel()[None, None, :]
        v = np.arange(model.height, dtype=float)[:, None, None] + dv.ravel()[None, None, :]
        u, v = np.broadcast_arrays(u, v)
        pixels = np.stack([u, v], axis=-1)
        inside = model.in_field(pixels)
        rays = model.pixel_to_ray(pixels).astype(np.float32)
        _ray_cache.clear()  # one model at a time: the arrays are large
        _ray_cache[key] = (rays, inside)
    return _ray_cache[key]


def _finish(intensity, inside, seed, blur_sigma=0.6, noise_sigma=2.0,
            jpeg_quality=None, tint=None):
    """Average sub-pixels, blur, add seeded noise, quantise to a BGR uint8 image."""
    intensity = np.where(inside, intensity, 0.0).mean(axis=-1)
    if blur_sigma > 0:
        intensity = cv2.GaussianBlur(intensity, (0, 0), blur_sigma)
    rng = np.random.default_rng(seed)
    channels = np.stack([intensity] * 3, axis=-1)
    if tint is not None:
        channels = channels * np.asarray(tint, dtype=float)
    channels = channels + rng.normal(0.0, noise_sigma, channels.shape)
    image = np.clip(np.rint(channels), 0, 255).astype(np.uint8)
    if jpeg_quality is not None:
        ok, encoded = cv2.imencode('.jpg', image, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
        image = cv2.imdecode(encoded, cv2.IMREAD_COLOR)
    return image


def _checker(a, b, square):
    """1 where the checker cell (floor(a/s) + floor(b/s)) is even, else 0."""
    return ((np.floor(a / square) + np.floor(b / square)) % 2 == 0).astype(np.float32)


def render_cylinder(model, seed=0, supersample=3, rig=None, jpeg_quality=None):
    """Camera on the axis of a lined cylinder (paper §2, Fig. 1). Returns (bgr image, truth)."""
    rig = dict(CYLINDER, **(rig or {}))
    rng = np.random.default_rng(seed)
    n = int(rig['n_lines'])
    azimuths = (np.arange(n) * 2 * math.pi / n + rng.uniform(-0.3, 0.3, n) * math.pi / n
                + rng.uniform(0, 2 * math.pi)) % (2 * math.pi)
    rays, inside = supersampled_rays(model, supersample)
    x, y, z = rays[..., 0], rays[..., 1], rays[..., 2]
    rho = np.hypot(x, y)
    # Height where the ray meets the wall; rays steeper than the top edge see the lit ceiling.
    with np.errstate(divide='ignore', invalid='ignore'):
        wall_z = rig['radius'] * z / rho
    on_wall = (rho > 0) & (wall_z <= rig['top']) & (wall_z >= rig['bottom'])
    phi = np.arctan2(y, x)
    half_angle = 0.5 * rig['line_width'] / rig['radius']
    # Angular distance to the nearest line: its neighbours in the sorted, wrapped azimuth list.
    ordered = np.sort(azimuths)
    ordered = np.concatenate([ordered[-1:] - 2 * np.pi, ordered,
                              ordered[:1] + 2 * np.pi]).astype(np.float32)
    phi_wrapped = phi % np.float32(2 * np.pi)
    index = np.searchsorted(ordered, phi_wrapped)
    gap = np.minimum(phi_wrapped - ordered[index - 1],
                     ordered[np.minimum(index, len(ordered) - 1)] - phi_wrapped)
    on_line = gap < half_angle
    intensity = np.where(on_wall, np.where(on_line, _DARK, _LIGHT - 25.0 * np.abs(wall_z)), 240.0)
    image = _finish(intensity.astype(np.float32), inside, seed, jpeg_quality=jpeg_quality)
    truth = {'principal_point': [model.cx, model.cy],
             'line_azimuths_rad': [float(a) for a in azimuths],
             'cylinder': {k: float(v) for k, v in rig.items()},
             'camera_model': model.to_dict()}
    return image, truth


def render_grid_target(model, seed=0, supersample=3, rig=None, jpeg_quality=None):
    """Render the strip/grid box around the lens (paper §3, Fig. 2); return (bgr image, truth)."""
    rig = dict(GRID_TARGET, **(rig or {}))
    rays, inside = supersampled_rays(model, supersample)
    x, y, z = rays[..., 0], rays[..., 1], rays[..., 2]
    w, s = rig['half_width'], rig['square']
    with np.errstate(divide='ignore', invalid='ignore'):
        t_wall = w / np.maximum(np.abs(x), np.abs(y))
        t_ceiling = np.where(z > 0, rig['ceiling'] / z, np.inf)
    t = np.minimum(t_wall, t_ceiling)
    px, py, pz = x * t, y * t, z * t
    hit_ceiling = t_ceiling <= t_wall
    hit_x_wall = np.abs(x) >= np.abs(y)
    # Checker coordinates per face: ceiling (x, y); x-walls (y, z); y-walls (x, z).
    a = np.where(hit_ceiling, px, np.where(hit_x_wall, py, px))
    b = np.where(hit_ceiling, py, pz - rig['wall_origin'])
    pattern = _checker(a, b, s)
    intensity = np.where(pattern > 0, _LIGHT, _DARK)
    intensity = np.where(~hit_ceiling & (pz < rig['floor']), 90.0, intensity)
    image = _finish(intensity.astype(np.float32), inside, seed, jpeg_quality=jpeg_quality)

    points, faces = grid_target_points(rig)
    rays_true = points / np.linalg.norm(points, axis=-1, keepdims=True)
    omega = np.arccos(np.clip(rays_true[:, 2], -1, 1))
    pixels = model.ray_to_pixel(points)
    # Keep junctions comfortably inside the image circle (their 2-px neighbourhood is imaged).
    keep = omega <= model.max_incidence - 2.0 / model.f
    truth = {'image_points': pixels[keep].tolist(),
             'target_points': points[keep].tolist(),
             'ideal_points': ideal_equidistant(points[keep], model.f, (model.cx, model.cy))
             .tolist(),
             'face_ids': faces[keep].tolist(),
             'incidence_deg': np.degrees(omega[keep]).tolist(),
             'ideal_reference': {'kind': 'equidistant', 'f': model.f,
                                 'cx': model.cx, 'cy': model.cy},
             'target': {k: float(v) for k, v in rig.items()},
             'camera_model': model.to_dict()}
    return image, truth


def _random_board_pose(rng, board, square, model):
    """Draw a board pose in the optical frame: centre direction anywhere up to 88 deg incidence."""
    cols, rows = board
    if rng.random() > 0.15:
        omega = math.radians(rng.uniform(0.0, 88.0))
    else:
        omega = math.radians(rng.uniform(0, 25))
    phi = rng.uniform(-math.pi, math.pi)
    direction = np.array([math.sin(omega) * math.cos(phi),
                          math.sin(omega) * math.sin(phi), math.cos(omega)])
    distance = rng.uniform(0.3, 0.55)
    centre = direction * distance
    # Board normal faces the camera, tilted randomly by up to 35 degrees.
    normal = -direction
    tilt_axis = np.cross(normal, rng.normal(size=3))
    tilt_axis /= np.linalg.norm(tilt_axis)
    tilt, _ = cv2.Rodrigues(tilt_axis * math.radians(rng.uniform(0, 35)))
    normal = tilt @ normal
    helper = np.array([0.0, 0.0, 1.0]) if abs(normal[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    ex = np.cross(helper, normal)
    ex /= np.linalg.norm(ex)
    spin, _ = cv2.Rodrigues(normal * rng.uniform(-math.pi, math.pi))
    ex = spin @ ex
    ey = np.cross(normal, ex)
    # Board z axis = ex x ey = normal (points toward the camera side? keep right-handed).
    rotation = np.stack([ex, ey, np.cross(ex, ey)], axis=1)
    origin = centre - rotation @ np.array([(cols - 1) * square / 2, (rows - 1) * square / 2, 0.0])
    return rotation, origin


def render_checkerboard_views(model, board=(9, 6), square=0.04, n_views=20, seed=0, supersample=3,
                              jpeg_quality=None):
    """
    Checkerboard views at random poses all around the lens. Returns [(bgr image, truth), ...].

    ``board`` counts inner corners (cols, rows); the printed board has one more square each way
    plus a one-square white margin. ``corners_px`` are NaN where a corner is outside the image
    circle; ``rvec``/``tvec`` map board coordinates into the optical frame (X_cam = R X + t).
    """
    rng = np.random.default_rng(seed)
    rays, inside = supersampled_rays(model, supersample)
    cols, rows = board
    objects = board_object_points(board, square)
    views = []
    for index in range(n_views):
        rotation, origin = _random_board_pose(rng, board, square, model)
        normal = rotation[:, 2]
        denominator = rays @ normal.astype(np.float32)
        with np.errstate(divide='ignore', invalid='ignore'):
            t = np.float32(origin @ normal) / denominator
        hit = (t > 0) & np.isfinite(t)
        local = (rays * t[..., None] - origin.astype(np.float32)) @ rotation.astype(np.float32)
        a, b = local[..., 0], local[..., 1]
        on_squares = (hit & (a >= -square) & (a <= cols * square)
                      & (b >= -square) & (b <= rows * square))
        on_board = (hit & (a >= -2 * square) & (a <= (cols + 1) * square)
                    & (b >= -2 * square) & (b <= (rows + 1) * square))
        pattern = _checker(a, b, square)
        background = 110.0 + 30.0 * rays[..., 2]
        intensity = np.where(on_squares, np.where(pattern > 0, _DARK, _LIGHT),
                             np.where(on_board, _LIGHT, background))
        image = _finish(intensity.astype(np.float32), inside, seed + 1000 + index,
                        jpeg_quality=jpeg_quality)
        corners_cam = objects @ rotation.T + origin
        pixels = model.ray_to_pixel(corners_cam)
        omega = np.arctan2(np.hypot(corners_cam[:, 0], corners_cam[:, 1]), corners_cam[:, 2])
        pixels[omega > model.max_incidence - 1.0 / model.f] = np.nan
        rvec, _ = cv2.Rodrigues(rotation)
        views.append((image, {'corners_px': pixels.tolist(),
                              'rvec': rvec.ravel().tolist(), 'tvec': origin.tolist(),
                              'board': [int(cols), int(rows)], 'square': float(square),
                              'max_corner_incidence_deg': float(np.degrees(omega.max())),
                              'visible_fraction': float(np.mean(np.isfinite(pixels[:, 0]))),
                              'camera_model': model.to_dict()}))
    return views
