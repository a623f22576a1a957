"""
True lenses of other families than the product's FisheyeModel, for rendering only.

The localizer inverts omni_calib's ``FisheyeModel`` (odd polynomial on an equidistant
projection). Bags rendered through that same model would test the code against itself, so the
simulator can also render through a lens of another family, ray-traced from the scene geometry;
the product then only knows what ``calibrate`` learns from checkerboard views of that lens.

``DoubleSphereLens`` is the double sphere model (Usenko, Demmel and Cremers, 2018) with one
focal length: a ray is projected onto two unit spheres displaced by ``xi`` along the axis, then
through a pinhole shifted by ``alpha / (1 - alpha)``. It has the duck-typed interface the
renderer and the calibration scenes use (``ray_to_pixel``, ``pixel_to_ray``,
``radius_from_incidence``, ``incidence_from_radius``, ``in_field``, ``max_radius``, ``f``,
``cx``, ``cy``, ``width``, ``height``, ``max_incidence``, ``to_dict``).

``lens_from_dict`` picks the family from the ``model`` key of a camera mapping; the product's
family (or no key) builds omni_calib's ``FisheyeModel`` exactly as before. No rclpy here.
"""
import math

import numpy as np

from omni_calib.fisheye_model import MAX_INCIDENCE_RAD, FisheyeModel

PRODUCT_FAMILY = 'odd_polynomial_equidistant'
DOUBLE_SPHERE = 'double_sphere'
# A 185-degree double sphere lens of about the nominal lens's image circle (r(92.5 deg) = 390 px)
# whose principal point differs from the nominal one: what the stress bags are rendered through.
STRESS_LENS = dict(model=DOUBLE_SPHERE, f=198.0, cx=401.3, cy=398.6, xi=-0.2, alpha=0.59,
                   width=800, height=800, max_incidence_deg=92.5)


class DoubleSphereLens:
    """
    Double sphere projection, one focal length.

    ``f`` (px), principal point (cx, cy) (px), sphere offset ``xi`` and pinhole shift ``alpha``
    in [0, 1).
    """

    family = DOUBLE_SPHERE

    def __init__(self, f, cx, cy, xi, alpha, width=800, height=800,
                 max_incidence=MAX_INCIDENCE_RAD):
        self.f, self.cx, self.cy = float(f), float(cx), float(cy)
        self.xi, self.alpha = float(xi), float(alpha)
        self.width, self.height = int(width), int(height)
        self.max_incidence = float(max_incidence)
        values = (self.f, self.cx, self.cy, self.xi, self.alpha, self.max_incidence)
        if not all(math.isfinite(v) for v in values) or self.f <= 0:
            raise ValueError('double sphere lens needs finite values and f > 0')
        if not (0.0 <= self.alpha < 1.0 and -1.0 < self.xi < 1.0):
            raise ValueError('double sphere lens needs 0 <= alpha < 1 and -1 < xi < 1')
        if not 0 < self.max_incidence < math.pi:
            raise ValueError('max_incidence must lie in (0, pi)')
        omegas = np.linspace(0.0, self.max_incidence, 1024)
        radii = self.radius_from_incidence(omegas)
        if not (np.all(np.isfinite(radii)) and np.all(np.diff(radii) > 0)):
            raise ValueError('double sphere lens is not one-to-one over its field')
        self.max_radius = float(radii[-1])

    def _denominator(self, x, y, z):
        d1 = np.sqrt(x * x + y * y + z * z)
        shifted = self.xi * d1 + z
        d2 = np.sqrt(x * x + y * y + shifted * shifted)
        return self.alpha * d2 + (1.0 - self.alpha) * shifted

    def radius_from_incidence(self, omega):
        """Pixel radius for incidence angle(s) omega (rad)."""
        omega = np.asarray(omega, dtype=float)
        rho, z = np.sin(omega), np.cos(omega)
        return self.f * rho / self._denominator(rho, 0.0 * rho, z)

    def incidence_from_radius(self, radius):
        """Incidence angle(s) (rad) for pixel radius(es), by the closed-form unprojection."""
        radius = np.asarray(radius, dtype=float)
        ray = self._unproject(radius / self.f, 0.0 * radius)
        return np.arctan2(np.hypot(ray[..., 0], ray[..., 1]), ray[..., 2])

    def ray_to_pixel(self, rays):
        """(N, 3) optical-frame rays (any length) -> (N, 2) pixels (u, v)."""
        rays = np.asarray(rays, dtype=float)
        x, y, z = rays[..., 0], rays[..., 1], rays[..., 2]
        scale = self.f / self._denominator(x, y, z)
        return np.stack([self.cx + scale * x, self.cy + scale * y], axis=-1)

    def _unproject(self, mx, my):
        alpha, xi = self.alpha, self.xi
        r2 = mx * mx + my * my
        with np.errstate(invalid='ignore'):
            mz = (1.0 - alpha * alpha * r2) / (
                alpha * np.sqrt(np.maximum(1.0 - (2.0 * alpha - 1.0) * r2, 0.0)) + 1.0 - alpha)
            scale = (mz * xi + np.sqrt(mz * mz + (1.0 - xi * xi) * r2)) / (mz * mz + r2)
        ray = np.stack([scale * mx, scale * my, scale * mz - xi], axis=-1)
        return ray / np.linalg.norm(ray, axis=-1, keepdims=True)

    def pixel_to_ray(self, pixels):
        """(N, 2) pixels (u, v) -> (N, 3) unit rays in the optical frame."""
        pixels = np.asarray(pixels, dtype=float)
        return self._unproject((pixels[..., 0] - self.cx) / self.f,
                               (pixels[..., 1] - self.cy) / self.f)

    def in_field(self, pixels):
        """Boolean mask: pixel lies inside the lens's image circle."""
        pixels = np.asarray(pixels, dtype=float)
        return np.hypot(pixels[..., 0] - self.cx, pixels[..., 1] - self.cy) <= self.max_radius

    def to_dict(self):
        """Plain mapping (YAML-safe) that ``lens_from_dict`` turns back into this lens."""
        return {'model': DOUBLE_SPHERE, 'f': self.f, 'cx': self.cx, 'cy': self.cy,
                'xi': self.xi, 'alpha': self.alpha, 'width': self.width, 'height': self.height,
                'max_incidence_deg': math.degrees(self.max_incidence)}

    def __repr__(self):
        """Short description for logs."""
        return 'DoubleSphereLens(f=%.3f, cx=%.3f, cy=%.3f, xi=%.4f, alpha=%.4f, %dx%d)' % (
            self.f, self.cx, self.cy, self.xi, self.alpha, self.width, self.height)


def lens_from_dict(data):
    """Camera mapping -> lens of the family its ``model`` key names; raises ValueError."""
    if not isinstance(data, dict):
        raise ValueError('camera model must be a mapping, got %s' % type(data).__name__)
    family = data.get('model', PRODUCT_FAMILY)
    if family == PRODUCT_FAMILY:
        return FisheyeModel.from_dict(data)
    if family != DOUBLE_SPHERE:
        raise ValueError('unknown camera model %r (known: %s, %s)'
                         % (family, PRODUCT_FAMILY, DOUBLE_SPHERE))
    try:
        return DoubleSphereLens(
            f=float(data['f']), cx=float(data['cx']), cy=float(data['cy']),
            xi=float(data['xi']), alpha=float(data['alpha']),
            width=int(data.get('width', 800)), height=int(data.get('height', 800)),
            max_incidence=math.radians(float(data.get('max_incidence_deg', 92.5))))
    except KeyError as exc:
        raise ValueError('camera model lacks required field %s' % exc) from None
    except (TypeError, ValueError) as exc:
        raise ValueError('camera model has a malformed field: %s' % exc) from None
