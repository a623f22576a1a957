"""
Checkerboard sets made to be hard, rendered through a true lens of another family.

Like real photos of a small >180-degree lens: about 750 x 480 px (and a 1032 x 778 px one),
squares of 10-25 px, defocus blur (a disk, not a Gaussian), JPEG quality 75, vignetting, strong
sensor noise, boards reaching 95 degrees incidence and boards cut by the image border or the
image circle. Ray traced with supersampling like ``calibration_scenes``; the lens is any object
with ``pixel_to_ray`` / ``ray_to_pixel`` / ``in_field`` (here a ``ScaramuzzaLens``).

``render_set(name)`` returns (images, truths, lens); a truth holds the true corner pixels (NaN
outside the image or the image circle), the board pose and the board geometry.
"""
import math

import cv2
import numpy as np

from omni_calib.targets import board_object_points
from omni_sim.calibration_scenes import _checker
from omni_sim.lens_lab.true_lenses import ScaramuzzaLens, equisolid_like

DARK, LIGHT = 40.0, 210.0


def _small_lens():
    return equisolid_like(165.0, 375.3, 241.6, 748, 480, 98.0)


def _large_lens():
    # A stronger rim compression than equisolid, slightly stretched pixels, off-centre.
    lens = equisolid_like(228.0, 521.4, 386.9, 1032, 778, 97.0)
    poly = lens.poly.copy()
    poly[2] *= 1.06
    return ScaramuzzaLens(poly, lens.cx, lens.cy, lens.width, lens.height, 97.0,
                          stretch=(1.0004, 0.0, 0.0))


# name -> lens factory, board (inner cols, rows), square (m), distances (m), degradations.
HARD_SETS = {
    'small_748x480': dict(lens=_small_lens, board=(8, 6), square=0.02, distance=(0.13, 0.3),
                          defocus_px=1.2, noise=6.0, vignetting=0.55, jpeg_quality=75,
                          n_views=15, seed=11),
    'large_1032x778': dict(lens=_large_lens, board=(8, 6), square=0.02, distance=(0.18, 0.42),
                           defocus_px=1.6, noise=5.0, vignetting=0.5, jpeg_quality=75,
                           n_views=15, seed=12),
}


def _pixel_rays(lens, supersample):
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    du, dv = np.meshgrid(offsets, offsets)
    u = np.arange(lens.width, dtype=float)[None, :, None] + du.ravel()[None, None, :]
    v = np.arange(lens.height, dtype=float)[:, None, None] + dv.ravel()[None, None, :]
    u, v = np.broadcast_arrays(u, v)
    pixels = np.stack([u, v], axis=-1)
    return lens.pixel_to_ray(pixels).astype(np.float32), lens.in_field(pixels)


def _disk_kernel(radius):
    size = int(math.ceil(radius)) * 2 + 1
    y, x = np.mgrid[:size, :size] - size // 2
    # Area-weighted disk edge (sub-pixel radius).
    kernel = np.clip(radius + 0.5 - np.hypot(x, y), 0.0, 1.0).astype(np.float32)
    return kernel / kernel.sum()


def _board_pose(rng, board, square, distance, max_centre_incidence):
    """Draw a board pose (rotation, origin) around the lens, facing it within 40 degrees."""
    cols, rows = board
    omega = math.radians(rng.uniform(0.0, max_centre_incidence) if rng.random() > 0.2
                         else rng.uniform(0.0, 30.0))
    phi = rng.uniform(-math.pi, math.pi)
    direction = np.array([math.sin(omega) * math.cos(phi), math.sin(omega) * math.sin(phi),
                          math.cos(omega)])
    centre = direction * rng.uniform(*distance)
    normal = -direction
    tilt_axis = np.cross(normal, rng.normal(size=3))
    tilt_axis /= np.linalg.norm(tilt_axis)
    normal = cv2.Rodrigues(tilt_axis * math.radians(rng.uniform(0, 40)))[0] @ normal
    helper = np.array([0.0, 0.0, 1.0]) if abs(normal[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    ex = np.cross(helper, normal)
    ex = cv2.Rodrigues(normal * rng.uniform(-math.pi, math.pi))[0] @ (ex / np.linalg.norm(ex))
    ey = np.cross(normal, ex)
    rotation = np.stack([ex, ey, np.cross(ex, ey)], axis=1)
    origin = centre - rotation @ np.array([(cols - 1) * square / 2, (rows - 1) * square / 2, 0])
    return rotation, origin


def render_views(lens, board, square, n_views, seed, distance=(0.15, 0.35), defocus_px=1.2,
                 noise=6.0, vignetting=0.5, jpeg_quality=75, supersample=3,
                 max_centre_incidence=88.0):
    """Render ``n_views`` board views. Returns [(bgr image, truth), ...]."""
    rng = np.random.default_rng(seed)
    rays, inside = _pixel_rays(lens, supersample)
    cols, rows = board
    objects = board_object_points(board, square)
    incidence = np.arccos(np.clip(rays[..., 2].mean(axis=-1), -1, 1))
    shading = 1.0 - vignetting * (incidence / lens.max_incidence) ** 2
    kernel = _disk_kernel(defocus_px) if defocus_px > 0 else None
    views = []
    for index in range(n_views):
        rotation, origin = _board_pose(rng, board, square, distance, max_centre_incidence)
        normal = rotation[:, 2].astype(np.float32)
        with np.errstate(divide='ignore', invalid='ignore'):
            t = np.float32(origin @ rotation[:, 2]) / (rays @ normal)
        hit = (t > 0) & np.isfinite(t)
        local = (rays * t[..., None] - origin.astype(np.float32)) @ rotation.astype(np.float32)
        a, b = local[..., 0], local[..., 1]
        on_squares = hit & (a >= -square) & (a <= cols * square) & (b >= -square) & \
            (b <= rows * square)
        on_board = hit & (a >= -2 * square) & (a <= (cols + 1) * square) & \
            (b >= -2 * square) & (b <= (rows + 1) * square)
        background = 95.0 + 40.0 * np.clip(rays[..., 2], 0, 1)
        intensity = np.where(on_squares, np.where(_checker(a, b, square) > 0, DARK, LIGHT),
                             np.where(on_board, LIGHT, background))
        image = np.where(inside, intensity, 0.0).mean(axis=-1) * shading
        if kernel is not None:
            image = cv2.filter2D(image.astype(np.float32), -1, kernel,
                                 borderType=cv2.BORDER_REPLICATE)
        image = image + np.random.default_rng(seed * 1000 + index).normal(0, noise, image.shape)
        image = np.clip(np.rint(image), 0, 255).astype(np.uint8)
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        if jpeg_quality:
            ok, encoded = cv2.imencode('.jpg', image, [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])
            image = cv2.imdecode(encoded, cv2.IMREAD_COLOR)
        corners_cam = objects @ rotation.T + origin
        pixels = lens.ray_to_pixel(corners_cam)
        omega = np.arctan2(np.hypot(corners_cam[:, 0], corners_cam[:, 1]), corners_cam[:, 2])
        outside = (omega > lens.max_incidence - math.radians(1.0)) | \
            (pixels[:, 0] < 2) | (pixels[:, 1] < 2) | \
            (pixels[:, 0] > lens.width - 3) | (pixels[:, 1] > lens.height - 3)
        pixels[outside] = np.nan
        views.append((image, {
            'corners_px': pixels.tolist(), 'rvec': cv2.Rodrigues(rotation)[0].ravel().tolist(),
            'tvec': origin.tolist(), 'board': [int(cols), int(rows)], 'square': float(square),
            'corner_incidence_deg': np.degrees(omega).tolist(),
            'visible_fraction': float(np.mean(~outside))}))
    return views


def render_set(name, n_views=None, supersample=3):
    """(images, truths, lens) of the named hard set (HARD_SETS)."""
    spec = dict(HARD_SETS[name])
    lens = spec.pop('lens')()
    count = spec.pop('n_views') if n_views is None else n_views
    spec.pop('n_views', None)
    board, square, seed = spec.pop('board'), spec.pop('square'), spec.pop('seed')
    views = render_views(lens, board, square, count, seed, supersample=supersample, **spec)
    return [v[0] for v in views], [v[1] for v in views], lens
