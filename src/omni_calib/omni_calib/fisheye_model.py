"""
Upward fisheye camera model: odd-polynomial radial distortion on an equidistant projection.

    r = f * theta_d(omega),   theta_d = omega * (1 + k1*omega^2 + k2*omega^4 + ...)

omega is the incidence angle from the optical axis and r the pixel distance from the principal
point (cx, cy). With all k = 0 this is the ideal equidistant lens (r = f*omega) of the paper's
§4.3; the polynomial is the Kannala-Brandt form, but it is evaluated (and inverted) over the whole
185-degree field, past the 90 degrees where OpenCV's cv2.fisheye stops.

Frames (developers' guide contract): the optical frame has z up along the optical axis, x to image
right (= base_link +y) and y to image down (= base_link -x). Rays are unit vectors in that frame.
No rclpy here: this module is shared by the simulator, the calibration, the tracker and the solver.
"""
import math

import numpy as np

FULL_FIELD_DEG = 185.0
MAX_INCIDENCE_RAD = math.radians(FULL_FIELD_DEG / 2.0)
# The simulator's true lens, and every node's default lens until a calibration file is given.
NOMINAL_LENS = dict(f=236.0, cx=403.7, cy=396.2, k=(0.018, -0.0021), width=800, height=800)

# base_link -> optical: x_opt = y_base, y_opt = -x_base, z_opt = z_base (a rotation, det +1).
OPTICAL_FROM_BASE = np.array([[0.0, 1.0, 0.0],
                              [-1.0, 0.0, 0.0],
                              [0.0, 0.0, 1.0]])
BASE_FROM_OPTICAL = OPTICAL_FROM_BASE.T


def base_to_optical(vectors):
    """(..., 3) vectors in base_link axes -> optical axes."""
    return np.asarray(vectors, dtype=float) @ OPTICAL_FROM_BASE.T


def optical_to_base(vectors):
    """(..., 3) vectors in optical axes -> base_link axes."""
    return np.asarray(vectors, dtype=float) @ BASE_FROM_OPTICAL.T


def model_from_mapping(data, build):
    """
    Return ``build()``, a camera model read from the plain mapping ``data``.

    One ValueError wording for every model family: not a mapping, a missing or malformed field.
    """
    if not isinstance(data, dict):
        raise ValueError('camera model must be a mapping, got %s' % type(data).__name__)
    try:
        return build()
    except KeyError as exc:
        raise ValueError('camera model lacks required field %s' % exc) from None
    except (TypeError, ValueError) as exc:
        raise ValueError('camera model has a malformed field: %s' % exc) from None


class FisheyeModel:
    """
    Vectorised ray <-> pixel mapping for an upward fisheye lens.

    Parameters: focal length ``f`` in px/rad, principal point ``(cx, cy)`` in px, radial
    coefficients ``k`` (any length), image size, and the largest incidence angle the lens sees.
    """

    def __init__(self, f, cx, cy, k=(), width=800, height=800, max_incidence=MAX_INCIDENCE_RAD):
        self.f = float(f)
        self.cx = float(cx)
        self.cy = float(cy)
        self.k = np.asarray(k, dtype=float).ravel()
        self.width = int(width)
        self.height = int(height)
        self.max_incidence = float(max_incidence)
        if not (self.f > 0 and math.isfinite(self.f)):
            raise ValueError('focal length f must be a positive finite number, got %r' % f)
        if not (0 < self.max_incidence < math.pi):
            raise ValueError('max_incidence must lie in (0, pi), got %r' % max_incidence)
        if not np.all(np.isfinite(self.k)) \
                or not (math.isfinite(self.cx) and math.isfinite(self.cy)):
            raise ValueError('principal point and distortion coefficients must be finite')
        # The inverse exists only where theta_d is strictly increasing over the field.
        omegas = np.linspace(0.0, self.max_incidence, 512)
        if np.any(self._dtheta_d(omegas) <= 0):
            raise ValueError(
                'distortion coefficients make r(omega) non-monotonic within the field')
        self.max_radius = float(self.f * self._theta_d(self.max_incidence))

    # polynomial and its derivative in omega
    def _theta_d(self, omega):
        omega = np.asarray(omega, dtype=float)
        w2 = omega * omega
        poly = np.ones_like(omega)
        power = np.ones_like(omega)
        for coefficient in self.k:
            power = power * w2
            poly = poly + coefficient * power
        return omega * poly

    def _dtheta_d(self, omega):
        omega = np.asarray(omega, dtype=float)
        w2 = omega * omega
        derivative = np.ones_like(omega)
        power = np.ones_like(omega)
        for i, coefficient in enumerate(self.k, start=1):
            power = power * w2
            derivative = derivative + (2 * i + 1) * coefficient * power
        return derivative

    def radius_from_incidence(self, omega):
        """Pixel radius r for incidence angle(s) omega (rad)."""
        return self.f * self._theta_d(omega)

    def incidence_from_radius(self, radius):
        """Incidence angle(s) omega (rad) for pixel radius r, by Newton's method (vectorised)."""
        target = np.asarray(radius, dtype=float) / self.f
        omega = target.copy()
        for _ in range(50):
            step = (self._theta_d(omega) - target) / self._dtheta_d(omega)
            omega = omega - step
            if np.all(np.abs(step) < 1e-15):
                break
        return omega

    def ray_to_pixel(self, rays):
        """Map (N, 3) rays in the optical frame (any length) to (N, 2) pixels (u, v)."""
        rays = np.asarray(rays, dtype=float)
        x, y, z = rays[..., 0], rays[..., 1], rays[..., 2]
        rho = np.hypot(x, y)
        omega = np.arctan2(rho, z)
        radius = self.radius_from_incidence(omega)
        # On the axis the direction is irrelevant (radius 0); avoid 0/0.
        safe_rho = np.where(rho > 0, rho, 1.0)
        u = self.cx + radius * np.where(rho > 0, x / safe_rho, 0.0)
        v = self.cy + radius * np.where(rho > 0, y / safe_rho, 0.0)
        return np.stack([u, v], axis=-1)

    def pixel_to_ray(self, pixels):
        """(N, 2) pixels (u, v) -> (N, 3) unit rays in the optical frame."""
        pixels = np.asarray(pixels, dtype=float)
        du = pixels[..., 0] - self.cx
        dv = pixels[..., 1] - self.cy
        radius = np.hypot(du, dv)
        omega = self.incidence_from_radius(radius)
        sin_omega = np.sin(omega)
        safe_radius = np.where(radius > 0, radius, 1.0)
        x = sin_omega * np.where(radius > 0, du / safe_radius, 0.0)
        y = sin_omega * np.where(radius > 0, dv / safe_radius, 0.0)
        return np.stack([x, y, np.cos(omega)], axis=-1)

    def in_field(self, pixels):
        """Boolean mask: pixel lies inside the lens's image circle."""
        pixels = np.asarray(pixels, dtype=float)
        return np.hypot(pixels[..., 0] - self.cx, pixels[..., 1] - self.cy) <= self.max_radius

    def to_dict(self):
        return {'model': 'odd_polynomial_equidistant', 'f': self.f, 'cx': self.cx, 'cy': self.cy,
                'k': [float(c) for c in self.k], 'width': self.width, 'height': self.height,
                'max_incidence_deg': math.degrees(self.max_incidence)}

    @classmethod
    def from_dict(cls, data):
        """Build from a plain mapping (as stored in YAML); raises ValueError on bad content."""
        return model_from_mapping(data, lambda: cls(
            f=float(data['f']), cx=float(data['cx']), cy=float(data['cy']),
            k=[float(c) for c in data.get('k', [])],
            width=int(data.get('width', 800)), height=int(data.get('height', 800)),
            max_incidence=math.radians(float(data.get('max_incidence_deg',
                                                      FULL_FIELD_DEG / 2)))))

    def __repr__(self):
        return 'FisheyeModel(f=%.4f, cx=%.4f, cy=%.4f, k=%s, %dx%d)' % (
            self.f, self.cx, self.cy, np.array2string(self.k, precision=6),
            self.width, self.height)
