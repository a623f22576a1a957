"""
Double-sphere camera model (Usenko, Demmel, Cremers 2018), made for lenses past 180 degrees.

A ray is projected onto two unit spheres whose centres are ``xi`` apart, then onto a pinhole
image plane shifted by ``alpha / (1 - alpha)``::

    d1 = |X|,  d2 = |(x, y, xi d1 + z)|,  m = alpha d2 + (1 - alpha)(xi d1 + z)
    u = fx x / m + cx,  v = fy y / m + cy

Projection and unprojection are closed form (no iteration) and valid past 90 degrees incidence.
The class has the interface of ``FisheyeModel`` (``ray_to_pixel``, ``pixel_to_ray``,
``in_field``, ``radius_from_incidence``, ``incidence_from_radius``, ``to_dict`` /
``from_dict``, ``f``, ``cx``, ``cy``, ``width``, ``height``, ``max_incidence``), so every node
that reads a calibration file handles it. Frames as in ``fisheye_model`` (optical z along the
axis, x image right, y image down).
"""
import math

import numpy as np

from omni_calib.fisheye_model import MAX_INCIDENCE_RAD, model_from_mapping

MODEL_NAME = 'double_sphere'


def project_double_sphere(params, points):
    """(N, 3) points in the optical frame -> (N, 2) pixels; params (fx, fy, cx, cy, xi, alpha)."""
    fx, fy, cx, cy, xi, alpha = params
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    d1 = np.sqrt(x * x + y * y + z * z)
    shifted = xi * d1 + z
    d2 = np.sqrt(x * x + y * y + shifted * shifted)
    denominator = alpha * d2 + (1.0 - alpha) * shifted
    safe = np.where(np.abs(denominator) > 1e-12, denominator, 1e-12)
    return np.stack([fx * x / safe + cx, fy * y / safe + cy], axis=-1)


def unproject_double_sphere(params, pixels):
    """(N, 2) pixels -> (N, 3) unit rays; NaN where the pixel is outside the model's domain."""
    fx, fy, cx, cy, xi, alpha = params
    mx = (pixels[..., 0] - cx) / fx
    my = (pixels[..., 1] - cy) / fy
    r2 = mx * mx + my * my
    inner = 1.0 - (2.0 * alpha - 1.0) * r2
    with np.errstate(invalid='ignore', divide='ignore'):
        mz = (1.0 - alpha * alpha * r2) / (alpha * np.sqrt(inner) + 1.0 - alpha)
        scale = (mz * xi + np.sqrt(mz * mz + (1.0 - xi * xi) * r2)) / (mz * mz + r2)
        rays = np.stack([scale * mx, scale * my, scale * mz - xi], axis=-1)
        rays = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    return rays


class DoubleSphereModel:
    """
    Vectorised ray <-> pixel mapping of the double-sphere model.

    Parameters: focal lengths ``fx``, ``fy`` (px), principal point ``(cx, cy)`` (px), ``xi``
    (sphere offset) and ``alpha`` in (0, 1), image size and the largest incidence angle imaged.
    """

    model_name = MODEL_NAME

    def __init__(self, fx, fy, cx, cy, xi, alpha, width=800, height=800,
                 max_incidence=MAX_INCIDENCE_RAD):
        self.fx, self.fy, self.cx, self.cy = float(fx), float(fy), float(cx), float(cy)
        self.xi, self.alpha = float(xi), float(alpha)
        self.width, self.height = int(width), int(height)
        self.max_incidence = float(max_incidence)
        values = (self.fx, self.fy, self.cx, self.cy, self.xi, self.alpha)
        if not all(math.isfinite(v) for v in values):
            raise ValueError('double-sphere parameters must be finite')
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError('focal lengths fx, fy must be positive')
        if not (0.0 < self.alpha < 1.0) or not (-1.0 < self.xi < 3.0):
            raise ValueError('double sphere needs 0 < alpha < 1 and -1 < xi < 3, got %g, %g'
                             % (self.alpha, self.xi))
        if not (0 < self.max_incidence < math.pi):
            raise ValueError('max_incidence must lie in (0, pi), got %r' % max_incidence)
        # The mapping must be one to one out to max_incidence: radius strictly increasing.
        omegas = np.linspace(0.0, self.max_incidence, 512)
        radii = self.radius_from_incidence(omegas)
        if not np.all(np.isfinite(radii)) or np.any(np.diff(radii) <= 0):
            raise ValueError('double-sphere parameters do not image the field one to one '
                             'up to %.1f deg' % math.degrees(self.max_incidence))
        self.max_radius = float(radii[-1])

    @property
    def params(self):
        """(fx, fy, cx, cy, xi, alpha) as an array."""
        return np.array([self.fx, self.fy, self.cx, self.cy, self.xi, self.alpha])

    @property
    def f(self):
        """Geometric mean focal length (px/rad near the axis), for code that wants one f."""
        return math.sqrt(self.fx * self.fy)

    def radius_from_incidence(self, omega):
        """Pixel radius at incidence ``omega`` (rad) for the mean focal length f."""
        omega = np.asarray(omega, dtype=float)
        rays = np.stack([np.sin(omega), np.zeros_like(omega), np.cos(omega)], axis=-1)
        params = (self.f, self.f, 0.0, 0.0, self.xi, self.alpha)
        return project_double_sphere(params, rays)[..., 0]

    def incidence_from_radius(self, radius):
        """Incidence angle (rad) at pixel radius r for the mean focal length f (closed form)."""
        radius = np.asarray(radius, dtype=float)
        pixels = np.stack([radius, np.zeros_like(radius)], axis=-1)
        rays = unproject_double_sphere((self.f, self.f, 0.0, 0.0, self.xi, self.alpha), pixels)
        return np.arctan2(np.abs(rays[..., 0]), rays[..., 2])

    def ray_to_pixel(self, rays):
        """(N, 3) rays in the optical frame -> (N, 2) pixels (u, v); rays need not be unit."""
        return project_double_sphere(self.params, np.asarray(rays, dtype=float))

    def pixel_to_ray(self, pixels):
        """(N, 2) pixels (u, v) -> (N, 3) unit rays in the optical frame."""
        return unproject_double_sphere(self.params, np.asarray(pixels, dtype=float))

    def in_field(self, pixels):
        """Boolean mask: the pixel unprojects to a ray within ``max_incidence``."""
        rays = self.pixel_to_ray(pixels)
        with np.errstate(invalid='ignore'):
            return np.isfinite(rays[..., 2]) & (rays[..., 2] >= math.cos(self.max_incidence))

    def to_dict(self):
        """Plain mapping for the calibration file (``model: double_sphere``)."""
        return {'model': MODEL_NAME, 'fx': self.fx, 'fy': self.fy, 'cx': self.cx, 'cy': self.cy,
                'xi': self.xi, 'alpha': self.alpha, 'width': self.width, 'height': self.height,
                'max_incidence_deg': math.degrees(self.max_incidence)}

    @classmethod
    def from_dict(cls, data):
        """Build from a plain mapping (as stored in YAML); raises ValueError on bad content."""
        return model_from_mapping(data, lambda: cls(
            float(data['fx']), float(data['fy']), float(data['cx']), float(data['cy']),
            float(data['xi']), float(data['alpha']),
            width=int(data.get('width', 800)), height=int(data.get('height', 800)),
            max_incidence=math.radians(float(
                data.get('max_incidence_deg', math.degrees(MAX_INCIDENCE_RAD))))))

    def __repr__(self):
        """Short parameter listing."""
        return ('DoubleSphereModel(fx=%.4f, fy=%.4f, cx=%.4f, cy=%.4f, xi=%.5f, alpha=%.5f, '
                '%dx%d)' % (self.fx, self.fy, self.cx, self.cy, self.xi, self.alpha,
                            self.width, self.height))
