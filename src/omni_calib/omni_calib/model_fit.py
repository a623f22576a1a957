"""
Least-squares fits of parametric lens models to pixel <-> ray correspondences.

- ``fit_fisheye_model``: our radius->incidence model (FisheyeModel:
  r = f * omega * (1 + k1 w^2 ...), omega = atan2(rho, z)), valid over the whole 185 degrees;
  the model the localizer uses.
- ``fit_equidistant``: the plain r = f * omega model of the paper's §4.3 (k = 0).
- ``fit_opencv_fisheye``: OpenCV's Kannala-Brandt ``cv2.fisheye`` model (fx, fy, cx, cy, k1..k4)
  with the target's pose fixed; OpenCV computes theta = atan(r_pinhole), so it can only take
  points in front of the lens (incidence < 90 degrees).
All residuals are vectorised over the points; only the small parameter vectors are iterated.
"""
import math

import cv2
import numpy as np
from scipy.optimize import least_squares

from omni_calib.fisheye_model import FisheyeModel, MAX_INCIDENCE_RAD
from omni_calib.targets import ideal_equidistant, incidence


def project_radial(params, rays):
    """Pixels of rays under parameters (f, cx, cy, k1..kn) of the FisheyeModel form."""
    f, cx, cy = params[:3]
    k = params[3:]
    rho = np.hypot(rays[:, 0], rays[:, 1])
    omega = np.arctan2(rho, rays[:, 2])
    w2 = omega * omega
    poly = np.ones_like(omega)
    power = np.ones_like(omega)
    for coefficient in k:
        power = power * w2
        poly = poly + coefficient * power
    radius = f * omega * poly
    safe = np.where(rho > 0, rho, 1.0)
    return np.column_stack([cx + radius * rays[:, 0] / safe, cy + radius * rays[:, 1] / safe])


def initial_radial_params(pixels, rays):
    """Rough (f, cx, cy): centre from the near-axis points, f from radius / incidence."""
    omega = incidence(rays)
    near = omega < 0.2
    centre = np.median(pixels[near], axis=0) if np.sum(near) > 3 else pixels.mean(axis=0)
    radius = np.hypot(*(pixels - centre).T)
    far = omega > 0.1
    return [float(np.median(radius[far] / omega[far])), float(centre[0]), float(centre[1])]


def fit_radial_params(pixels, rays, n_k=4, initial=None, loss='linear'):
    """Fit (f, cx, cy, k1..k_n_k) of the FisheyeModel form by least squares; (params, errors)."""
    pixels = np.asarray(pixels, dtype=float)
    rays = np.asarray(rays, dtype=float)
    if initial is None:
        initial = initial_radial_params(pixels, rays)
    x0 = np.zeros(3 + n_k)
    initial = list(initial)[:3 + n_k]
    x0[:len(initial)] = initial

    def residual(params):
        return (project_radial(params, rays) - pixels).ravel()

    result = least_squares(residual, x0, method='lm' if loss == 'linear' else 'trf', loss=loss,
                           x_scale='jac')
    errors = np.linalg.norm(project_radial(result.x, rays) - pixels, axis=1)
    return result.x, errors


def fit_fisheye_model(pixels, rays, n_k=4, initial=None, width=800, height=800,
                      max_incidence=MAX_INCIDENCE_RAD, loss='linear'):
    """Fit (f, cx, cy, k1..k_n_k) as a FisheyeModel; return (model, per-point errors px)."""
    params, errors = fit_radial_params(pixels, rays, n_k, initial, loss)
    model = FisheyeModel(params[0], params[1], params[2], k=params[3:], width=width, height=height,
                         max_incidence=max_incidence)
    return model, errors


def fit_equidistant(pixels, rays, **kwargs):
    """Fit the plain equidistant lens r = f * omega with a free centre."""
    return fit_fisheye_model(pixels, rays, n_k=0, **kwargs)


class OpenCvFisheye:
    """cv2.fisheye (Kannala-Brandt) intrinsics fitted with the target pose fixed at identity."""

    def __init__(self, camera_matrix, distortion):
        self.camera_matrix = np.asarray(camera_matrix, dtype=float)
        self.distortion = np.asarray(distortion, dtype=float).reshape(4, 1)

    def ray_to_pixel(self, rays):
        rays = np.asarray(rays, dtype=float).reshape(-1, 1, 3)
        pixels, _ = cv2.fisheye.projectPoints(rays, np.zeros(3), np.zeros(3), self.camera_matrix,
                                              self.distortion)
        return pixels.reshape(-1, 2)

    def pixel_to_ray(self, pixels):
        """Return unit rays; only meaningful below 90 degrees incidence (OpenCV's pinhole core)."""
        pixels = np.asarray(pixels, dtype=float).reshape(-1, 1, 2)
        normalised = cv2.fisheye.undistortPoints(
            pixels, self.camera_matrix, self.distortion,
            criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)).reshape(-1, 2)
        rays = np.column_stack([normalised, np.ones(len(normalised))])
        return rays / np.linalg.norm(rays, axis=1, keepdims=True)


def fit_opencv_fisheye(pixels, rays, initial_f, initial_centre, max_incidence_deg=89.0):
    """
    Fit cv2.fisheye to the points with incidence below ``max_incidence_deg``.

    Returns (OpenCvFisheye, mask of the points it could use).
    """
    pixels = np.asarray(pixels, dtype=float)
    rays = np.asarray(rays, dtype=float)
    usable = incidence(rays) < math.radians(max_incidence_deg)
    object_points = rays[usable].reshape(-1, 1, 3)
    target = pixels[usable]

    def unpack(params):
        k = np.array([[params[0], 0, params[2]], [0, params[1], params[3]], [0, 0, 1.0]])
        return k, params[4:8].reshape(4, 1)

    def residual(params):
        k, d = unpack(params)
        projected, _ = cv2.fisheye.projectPoints(object_points, np.zeros(3), np.zeros(3), k, d)
        return (projected.reshape(-1, 2) - target).ravel()

    x0 = np.array([initial_f, initial_f, initial_centre[0], initial_centre[1], 0, 0, 0, 0], float)
    result = least_squares(residual, x0, method='lm', x_scale='jac')
    return OpenCvFisheye(*unpack(result.x)), usable


def mapping_errors(model, pixels, rays, f_ideal, centre):
    """Return the per-point error (px, undistorted equidistant image) of a fisheye -> ideal map."""
    predicted = ideal_equidistant(model.pixel_to_ray(pixels), f_ideal, centre)
    return np.linalg.norm(predicted - ideal_equidistant(rays, f_ideal, centre), axis=1)


def angle_errors_deg(model, reference_model, n=20000, seed=0):
    """Angle (deg) between the rays two models give for the same pixels, sampled over the field."""
    rng = np.random.default_rng(seed)
    radius = reference_model.max_radius * np.sqrt(rng.uniform(0, 1, n))
    azimuth = rng.uniform(-math.pi, math.pi, n)
    pixels = np.column_stack([reference_model.cx + radius * np.cos(azimuth),
                              reference_model.cy + radius * np.sin(azimuth)])
    a = model.pixel_to_ray(pixels)
    b = reference_model.pixel_to_ray(pixels)
    cosine = np.clip(np.sum(a * b, axis=1), -1, 1)
    return np.degrees(np.arccos(cosine)), np.degrees(incidence(b))
