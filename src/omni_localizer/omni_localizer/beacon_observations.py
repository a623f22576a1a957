"""Beacon pixels -> incidence angle and azimuth in base_link, with covariance (no rclpy).

The solver works on angles, not pixels: omega (incidence from the upward optical axis) fixes the
horizontal range, rho = (h - v) * tan(omega), and the azimuth alpha (CCW from base_link +x) is the
beacon's bearing in the robot frame. Only the camera model's ``pixel_to_ray`` is used, so the
ideal FisheyeModel and a calibrated model with the same API are interchangeable; the Jacobian
d(omega, alpha)/d(u, v) comes from central differences through it, in one vectorised call.
"""
from dataclasses import dataclass

import numpy as np

from omni_calib.fisheye_model import optical_to_base

# Central-difference step in px: far above Newton's 1e-15 inversion error, far below any noise.
_PIXEL_STEP = 1e-3
_OFFSETS = np.array([[0.0, 0.0], [_PIXEL_STEP, 0.0], [-_PIXEL_STEP, 0.0],
                     [0.0, _PIXEL_STEP], [0.0, -_PIXEL_STEP]])


def wrap_angle(angle):
    """Wrap to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass
class BeaconObservations:
    """What P frames x N beacons show. Arrays: omega, alpha (P, N); cov (P, N, 2, 2) over
    (omega, alpha) in rad^2; valid (P, N) False where the input was missing or malformed.

    tangent (P, N, 2) = (ray_x, ray_y) / ray_z in base_link, the beacon's horizontal offset per
    metre of height above the lens, with tangent_cov (P, N, 2, 2). Unlike (omega, alpha) it is
    smooth through the zenith, so the solver uses it for beacons almost straight overhead.
    Optional: when None the solver derives it from the angles to first order."""
    omega: np.ndarray
    alpha: np.ndarray
    cov: np.ndarray
    valid: np.ndarray
    tangent: np.ndarray = None
    tangent_cov: np.ndarray = None


def rays_to_angles(rays_base):
    """(..., 3) rays in base_link -> (omega, alpha) arrays."""
    rays_base = np.asarray(rays_base, dtype=float)
    horizontal = np.hypot(rays_base[..., 0], rays_base[..., 1])
    return (np.arctan2(horizontal, rays_base[..., 2]),
            np.arctan2(rays_base[..., 1], rays_base[..., 0]))


def observe_pixels(camera_model, pixels, pixel_cov, valid=None, pixel_sigma_floor=0.0):
    """Convert beacon pixels to angles with propagated covariance.

    pixels (P, N, 2) or (N, 2); pixel_cov matching (..., 2, 2) in px^2; valid (P, N) optional.
    ``pixel_sigma_floor`` (px) is added in quadrature: a tracker claiming zero noise must not get
    infinite weight. Non-finite or non-positive-definite inputs mark that beacon invalid.
    """
    pixels = np.asarray(pixels, dtype=float)
    pixel_cov = np.asarray(pixel_cov, dtype=float)
    if pixels.ndim == 2:
        pixels, pixel_cov = pixels[None], pixel_cov[None]
        valid = None if valid is None else np.asarray(valid, dtype=bool)[None]
    frames, beacons = pixels.shape[:2]
    ok = np.ones((frames, beacons), dtype=bool) if valid is None else np.array(valid, dtype=bool)
    cov = 0.5 * (pixel_cov + np.swapaxes(pixel_cov, -1, -2))
    cov = cov + (pixel_sigma_floor ** 2) * np.eye(2)
    det = cov[..., 0, 0] * cov[..., 1, 1] - cov[..., 0, 1] * cov[..., 1, 0]
    ok &= np.all(np.isfinite(pixels), axis=-1) & np.all(np.isfinite(cov), axis=(-1, -2))
    ok &= (cov[..., 0, 0] > 0) & (det > 0)
    safe_pixels = np.where(ok[..., None], pixels, 0.0)

    probes = safe_pixels[..., None, :] + _OFFSETS            # (P, N, 5, 2)
    rays = optical_to_base(camera_model.pixel_to_ray(probes))
    omega_all, alpha_all = rays_to_angles(rays)
    ok &= np.all(np.isfinite(omega_all), axis=-1) & np.all(np.isfinite(alpha_all), axis=-1)
    omega, alpha = omega_all[..., 0], alpha_all[..., 0]
    jac = np.empty((frames, beacons, 2, 2))
    jac[..., 0, 0] = omega_all[..., 1] - omega_all[..., 2]
    jac[..., 0, 1] = omega_all[..., 3] - omega_all[..., 4]
    jac[..., 1, 0] = wrap_angle(alpha_all[..., 1] - alpha_all[..., 2])
    jac[..., 1, 1] = wrap_angle(alpha_all[..., 3] - alpha_all[..., 4])
    jac /= 2.0 * _PIXEL_STEP
    with np.errstate(divide='ignore', invalid='ignore'):
        tangent_all = rays[..., :2] / rays[..., 2:3]
    tangent_jac = np.stack([tangent_all[..., 1, :] - tangent_all[..., 2, :],
                            tangent_all[..., 3, :] - tangent_all[..., 4, :]], axis=-1)
    tangent_jac /= 2.0 * _PIXEL_STEP
    safe_cov = np.where(ok[..., None, None], cov, np.eye(2))
    angle_cov = jac @ safe_cov @ np.swapaxes(jac, -1, -2)
    tangent_cov = tangent_jac @ safe_cov @ np.swapaxes(tangent_jac, -1, -2)
    # a beacon at or below the lens horizon has no tangent; only its angles are kept
    ok &= np.all(np.isfinite(angle_cov), axis=(-1, -2))
    tangent_ok = ok & (rays[..., 0, 2] > 0) & np.all(np.isfinite(tangent_cov), axis=(-1, -2))
    return BeaconObservations(
        omega=np.where(ok, omega, np.nan), alpha=np.where(ok, alpha, np.nan),
        cov=np.where(ok[..., None, None], angle_cov, np.nan), valid=ok,
        tangent=np.where(tangent_ok[..., None], tangent_all[..., 0, :], np.nan),
        tangent_cov=np.where(tangent_ok[..., None, None], tangent_cov, np.nan))
