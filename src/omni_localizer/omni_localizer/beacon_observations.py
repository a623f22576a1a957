"""
Beacon pixels -> incidence angle and azimuth in base_link, with covariance (no rclpy).

The solver works on angles, not pixels: omega (incidence from the upward optical axis) fixes the
horizontal range, rho = (h - v) * tan(omega), and the azimuth alpha (CCW from base_link +x) is the
beacon's bearing in the robot frame. Only the camera model's ``pixel_to_ray`` is used, so the
ideal FisheyeModel and a calibrated model with the same API are interchangeable; the Jacobian
d(omega, alpha)/d(u, v) comes from central differences through it, in one vectorised call.
"""
import math
from dataclasses import dataclass

import numpy as np

from omni_calib.fisheye_model import optical_to_base
from omni_common.angles import wrap_angle

# Central-difference step in px: far above Newton's 1e-15 inversion error, far below any noise.
_PIXEL_STEP = 1e-3
_OFFSETS = np.array([[0.0, 0.0], [_PIXEL_STEP, 0.0], [-_PIXEL_STEP, 0.0],
                     [0.0, _PIXEL_STEP], [0.0, -_PIXEL_STEP]])


@dataclass
class BeaconObservations:
    """
    What P frames x N beacons show.

    Arrays: omega, alpha (P, N); cov (P, N, 2, 2) over (omega, alpha) in rad^2; valid (P, N)
    False where the input was missing or malformed.

    tangent (P, N, 2) = (ray_x, ray_y) / ray_z in base_link, the beacon's horizontal offset per
    metre of height above the lens, with tangent_cov (P, N, 2, 2). Unlike (omega, alpha) it is
    smooth through the zenith, so the solver uses it for beacons almost straight overhead.
    Optional: when None the solver derives it from the angles to first order.

    jacobian (P, N, 2, 2): d(omega, alpha) / d(u, v), what carries pixel errors the beacons
    share into angles; optional.
    """

    omega: np.ndarray
    alpha: np.ndarray
    cov: np.ndarray
    valid: np.ndarray
    tangent: np.ndarray = None
    tangent_cov: np.ndarray = None
    jacobian: np.ndarray = None


def rays_to_angles(rays_base):
    """(..., 3) rays in base_link -> (omega, alpha) arrays."""
    rays_base = np.asarray(rays_base, dtype=float)
    horizontal = np.hypot(rays_base[..., 0], rays_base[..., 1])
    return (np.arctan2(horizontal, rays_base[..., 2]),
            np.arctan2(rays_base[..., 1], rays_base[..., 0]))


def observe_pixels(camera_model, pixels, pixel_cov, valid=None, pixel_sigma_floor=0.0):
    """
    Convert beacon pixels to angles with propagated covariance.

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
        tangent_cov=np.where(tangent_ok[..., None, None], tangent_cov, np.nan),
        jacobian=np.where(ok[..., None, None], jac, np.nan))


# ---------------------------------------------------------------- one frame, plain floats
# The localizer node solves one frame at a time; for 2..N beacons numpy's per-call overhead is
# ~20x the arithmetic. This path computes the same quantities as observe_pixels (same central
# differences, same gates) with the math module, so the two agree to rounding.

@dataclass
class FrameObservations:
    """
    One frame's beacons as plain lists (length N).

    omega, alpha (rad); cov as (a, b, c, d) = row-major 2x2 over (omega, alpha); valid bools;
    tangent (tx, ty) and tangent_cov 4-tuples or None per beacon (None for the whole field when
    unknown); jacobian d(omega, alpha) / d(u, v) as (a, b, c, d) per beacon, or None for the
    whole field when unknown. NaN where not valid.
    """

    omega: list
    alpha: list
    cov: list
    valid: list
    tangent: list = None
    tangent_cov: list = None
    jacobian: list = None

    @classmethod
    def from_batch(cls, obs, index=0):
        """Frame ``index`` of BeaconObservations (P, N) - or (N,) arrays - as plain lists."""
        omega = np.asarray(obs.omega, dtype=float)
        squeeze = omega.ndim == 1

        def pick(array, width):
            array = np.asarray(array, dtype=float)
            array = array if squeeze else array[index]
            return [tuple(row) for row in array.reshape(-1, width).tolist()]
        tangent = tangent_cov = None
        if obs.tangent is not None and obs.tangent_cov is not None:
            tangent, tangent_cov = pick(obs.tangent, 2), pick(obs.tangent_cov, 4)
        jacobian = None if obs.jacobian is None else pick(obs.jacobian, 4)
        alpha, valid = np.asarray(obs.alpha, dtype=float), np.asarray(obs.valid, dtype=bool)
        if not squeeze:
            omega, alpha, valid = omega[index], alpha[index], valid[index]
        return cls(omega=omega.tolist(), alpha=alpha.tolist(), cov=pick(obs.cov, 4),
                   valid=valid.tolist(), tangent=tangent, tangent_cov=tangent_cov,
                   jacobian=jacobian)


class ScalarLens:
    """
    FisheyeModel.pixel_to_ray for one pixel at a time (math module, warm-started Newton).

    Only for the plain FisheyeModel, bare or through a MountedCamera (``rotation``:
    base_from_lens, then observe gives way to differences): another model class may map pixels
    differently, and then observe_frame goes through its vectorised pixel_to_ray instead.
    """

    def __init__(self, model, rotation=None):
        self.f, self.cx, self.cy = float(model.f), float(model.cx), float(model.cy)
        self.k = tuple(float(c) for c in model.k)
        self.derivative_k = tuple((2 * i + 1) * c for i, c in enumerate(self.k, start=1))
        self.rotation = None if rotation is None else tuple(
            tuple(float(c) for c in row) for row in np.asarray(rotation, dtype=float))

    @staticmethod
    def for_model(model):
        from omni_calib.fisheye_model import FisheyeModel
        from omni_calib.mounted_camera import MountedCamera
        if type(model) is MountedCamera and type(model.lens) is FisheyeModel:
            return ScalarLens(model.lens, model.mounting.rotation())
        return ScalarLens(model) if type(model) is FisheyeModel else None

    def incidence(self, radius, start=None):
        """Invert one radius as FisheyeModel.incidence_from_radius does (same Newton)."""
        target = radius / self.f
        omega = target if start is None else start
        k, dk = self.k, self.derivative_k
        for _ in range(50):
            w2 = omega * omega
            poly = derivative = power = 1.0
            for c, d in zip(k, dk):
                power *= w2
                poly += c * power
                derivative += d * power
            step = (omega * poly - target) / derivative
            omega -= step
            if abs(step) < 1e-15:
                break
        return omega

    def observe(self, u, v):
        """
        Observe one pixel with the analytic Jacobian (2x2 row-major 4-tuples).

        Returns (omega, alpha, d(omega, alpha)/d(u, v), base-frame ray z, tangent,
        d tangent/d(u, v)); None within ANALYTIC_MIN_RADIUS of the principal point, where
        observe_frame uses differences.
        """
        du, dv = u - self.cx, v - self.cy
        radius = math.hypot(du, dv)
        if not radius >= ANALYTIC_MIN_RADIUS or self.rotation is not None:
            return None
        omega = self.incidence(radius)
        w2 = omega * omega
        derivative = power = 1.0
        for d in self.derivative_k:
            power *= w2
            derivative += d * power
        domega = 1.0 / (self.f * derivative)          # d omega / d radius
        sin_omega, cos_omega = math.sin(omega), math.cos(omega)
        cu, cv = du / radius, dv / radius
        x, y = -sin_omega * cv, sin_omega * cu        # base_link ray (z = cos omega)
        r2 = radius * radius
        angles_jac = (domega * cu, domega * cv, -dv / r2, du / r2)
        tangent = tangent_jac = None
        if cos_omega > 0:
            g = math.tan(omega) / radius              # tangent = g * (-dv, du)
            dg = (domega / (cos_omega * cos_omega) - g) / radius
            tangent = (x / cos_omega, y / cos_omega)
            tangent_jac = (-dg * cu * dv, -dg * cv * dv - g, dg * cu * du + g, dg * cv * du)
        return (math.atan2(math.hypot(x, y), cos_omega), math.atan2(y, x), angles_jac,
                tangent, tangent_jac)

    def base_ray(self, u, v, start=None):
        """Pixel -> (ray x, y, z in base_link, the lens's incidence) for one pixel."""
        du, dv = u - self.cx, v - self.cy
        radius = math.hypot(du, dv)
        omega = self.incidence(radius, start)
        sin_omega = math.sin(omega)
        if radius > 0:
            x_opt, y_opt = sin_omega * (du / radius), sin_omega * (dv / radius)
        else:
            x_opt = y_opt = 0.0
        # optical -> base_link: x_base = -y_opt, y_base = x_opt
        if self.rotation is None:
            return -y_opt, x_opt, math.cos(omega), omega
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = self.rotation
        x, y, z = -y_opt, x_opt, math.cos(omega)
        return (r00 * x + r01 * y + r02 * z, r10 * x + r11 * y + r12 * z,
                r20 * x + r21 * y + r22 * z, omega)


def _angles(ray):
    x, y, z = ray[0], ray[1], ray[2]
    return math.atan2(math.hypot(x, y), z), math.atan2(y, x)


def _sandwich(j, c):
    """J C J^T for 2x2 row-major 4-tuples."""
    j00, j01, j10, j11 = j
    c00, c01, c10, c11 = c
    a00, a01 = j00 * c00 + j01 * c10, j00 * c01 + j01 * c11
    a10, a11 = j10 * c00 + j11 * c10, j10 * c01 + j11 * c11
    return (a00 * j00 + a01 * j01, a00 * j10 + a01 * j11,
            a10 * j00 + a11 * j01, a10 * j10 + a11 * j11)


_NAN4 = (math.nan,) * 4
# From this distance to the principal point on, observe_frame differentiates analytically: the
# batch path's central differences (step 1e-3 px) are then exact to (1e-3 / 60)^2 ~ 3e-10 relative
# or better, and far cheaper. Closer in (beacons near the zenith) it takes the same differences.
ANALYTIC_MIN_RADIUS = 60.0


def observe_frame(camera_model, pixels, pixel_cov, valid=None, pixel_sigma_floor=0.0, lens=None):
    """
    Observe one frame's pixels as observe_pixels does: a FrameObservations.

    pixels (N, 2), pixel_cov (N, 2, 2), valid (N,) optional. ``lens`` =
    ScalarLens.for_model(camera_model), cached by the caller.
    """
    if lens is None:
        lens = ScalarLens.for_model(camera_model)
    if lens is None:
        return FrameObservations.from_batch(
            observe_pixels(camera_model, pixels, pixel_cov, valid, pixel_sigma_floor))
    pixel_rows = np.asarray(pixels, dtype=float).reshape(-1, 2).tolist()
    cov_rows = np.asarray(pixel_cov, dtype=float).reshape(-1, 4).tolist()
    flags = [True] * len(pixel_rows) if valid is None else [bool(v) for v in valid]
    floor2 = pixel_sigma_floor * pixel_sigma_floor
    isfinite = math.isfinite
    omegas, alphas, covs, oks, tangents, tangent_covs = [], [], [], [], [], []
    jacobians = []
    span = 2.0 * _PIXEL_STEP
    for (u, v), (c00, c01, c10, c11), ok in zip(pixel_rows, cov_rows, flags):
        sym = 0.5 * (c01 + c10)
        cov = (c00 + floor2, sym, sym, c11 + floor2)
        ok = ok and isfinite(u) and isfinite(v) and all(isfinite(c) for c in cov) \
            and cov[0] > 0 and cov[0] * cov[3] - sym * sym > 0
        result = None
        analytic = lens.observe(u, v) if ok else None
        if analytic is not None:
            omega, alpha, jac, tangent, tangent_jac = analytic
            angle_cov = _sandwich(jac, cov)
            tangent_cov = _NAN4 if tangent is None else _sandwich(tangent_jac, cov)
            if isfinite(omega) and isfinite(alpha) and all(isfinite(c) for c in angle_cov):
                if not all(isfinite(c) for c in tangent_cov):
                    tangent, tangent_cov = (math.nan, math.nan), _NAN4
                omegas.append(omega), alphas.append(alpha)
                covs.append(angle_cov), oks.append(True), jacobians.append(jac)
                tangents.append(tangent), tangent_covs.append(tangent_cov)
                continue
            ok = False
        if ok:
            centre = lens.base_ray(u, v)
            start = centre[3]
            probes = (centre, lens.base_ray(u + _PIXEL_STEP, v, start),
                      lens.base_ray(u - _PIXEL_STEP, v, start),
                      lens.base_ray(u, v + _PIXEL_STEP, start),
                      lens.base_ray(u, v - _PIXEL_STEP, start))
            angles = [_angles(p) for p in probes]
            if all(isfinite(w) and isfinite(a) for w, a in angles):
                result = centre, probes, angles
        if result is None:
            omegas.append(math.nan), alphas.append(math.nan), covs.append(_NAN4), oks.append(False)
            tangents.append((math.nan, math.nan)), tangent_covs.append(_NAN4)
            jacobians.append(_NAN4)
            continue
        centre, probes, angles = result
        jac = ((angles[1][0] - angles[2][0]) / span, (angles[3][0] - angles[4][0]) / span,
               wrap_angle(angles[1][1] - angles[2][1]) / span,
               wrap_angle(angles[3][1] - angles[4][1]) / span)
        angle_cov = _sandwich(jac, cov)
        if not all(isfinite(c) for c in angle_cov):
            omegas.append(math.nan), alphas.append(math.nan), covs.append(_NAN4), oks.append(False)
            tangents.append((math.nan, math.nan)), tangent_covs.append(_NAN4)
            jacobians.append(_NAN4)
            continue
        omegas.append(angles[0][0]), alphas.append(angles[0][1])
        covs.append(angle_cov), oks.append(True), jacobians.append(jac)
        tangent, tangent_cov = (math.nan, math.nan), _NAN4
        if centre[2] > 0 and all(p[2] != 0 for p in probes):
            t = [(p[0] / p[2], p[1] / p[2]) for p in probes]
            tangent_jac = ((t[1][0] - t[2][0]) / span, (t[3][0] - t[4][0]) / span,
                           (t[1][1] - t[2][1]) / span, (t[3][1] - t[4][1]) / span)
            candidate = _sandwich(tangent_jac, cov)
            if all(isfinite(c) for c in candidate):
                tangent, tangent_cov = t[0], candidate
        tangents.append(tangent), tangent_covs.append(tangent_cov)
    return FrameObservations(omegas, alphas, covs, oks, tangents, tangent_covs, jacobians)
