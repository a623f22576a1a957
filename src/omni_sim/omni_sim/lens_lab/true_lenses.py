"""
True lenses for rendering, written independently of omni_calib's camera models.

``ScaramuzzaLens`` is the omnidirectional polynomial of Scaramuzza et al. (OCamCalib, 2006): a
pixel at distance rho from the centre (after an affine stretch) looks along the ray
``(x, y, a0 + a1 rho + a2 rho^2 + ... )``; neither the odd polynomial on the incidence angle nor
the double sphere has this form, so fitting it tests a model against a lens it cannot copy.
Projection inverts the polynomial per point (vectorised bisection plus Newton).
"""
import math

import numpy as np


class ScaramuzzaLens:
    """
    Pixel <-> ray of an OCamCalib polynomial lens (optical frame: z along the axis).

    ``poly`` = (a0, a1, a2, ...) with the ray z = poly(rho) (a0 < 0 is OCamCalib's sign; here
    rays with z > 0 look forward, so a0 > 0 and z falls through 0 past 90 degrees incidence).
    ``stretch`` = (c, d, e): pixel offset = [[c, d], [e, 1]] @ (x, y).
    """

    def __init__(self, poly, cx, cy, width, height, max_incidence_deg, stretch=(1.0, 0.0, 0.0)):
        self.poly = np.asarray(poly, dtype=float)
        self.cx, self.cy = float(cx), float(cy)
        self.width, self.height = int(width), int(height)
        self.max_incidence = math.radians(max_incidence_deg)
        c, d, e = stretch
        self.affine = np.array([[c, d], [e, 1.0]])
        self.inverse_affine = np.linalg.inv(self.affine)
        rho = np.linspace(0.0, 4 * max(width, height), 20000)
        angle = np.arctan2(rho, np.polyval(self.poly[::-1], rho))
        beyond = np.nonzero(angle >= self.max_incidence)[0]
        if len(beyond) == 0 or np.any(np.diff(angle[:beyond[0] + 1]) <= 0):
            raise ValueError('lens polynomial does not reach max incidence monotonically')
        self.max_rho = float(rho[beyond[0]])
        # Tabulated incidence -> rho, refined per point by Newton in ray_to_pixel.
        self._table_rho = rho[:beyond[0] + 1]
        self._table_angle = angle[:beyond[0] + 1]

    def _z(self, rho):
        return np.polyval(self.poly[::-1], rho)

    def _dz(self, rho):
        derivative = self.poly[1:] * np.arange(1, len(self.poly))
        return np.polyval(derivative[::-1], rho)

    def pixel_to_ray(self, pixels):
        """(..., 2) pixels -> (..., 3) unit rays."""
        pixels = np.asarray(pixels, dtype=float)
        offset = np.stack([pixels[..., 0] - self.cx, pixels[..., 1] - self.cy], -1)
        xy = offset @ self.inverse_affine.T
        rho = np.hypot(xy[..., 0], xy[..., 1])
        rays = np.concatenate([xy, self._z(rho)[..., None]], -1)
        return rays / np.linalg.norm(rays, axis=-1, keepdims=True)

    def ray_to_pixel(self, rays):
        """(..., 3) rays -> (..., 2) pixels."""
        rays = np.asarray(rays, dtype=float)
        lateral = np.hypot(rays[..., 0], rays[..., 1])
        angle = np.arctan2(lateral, rays[..., 2])
        rho = np.interp(angle, self._table_angle, self._table_rho)
        tan_term = np.cos(angle)
        sin_term = np.sin(angle)
        for _ in range(4):
            # Solve rho cos(angle) - z(rho) sin(angle) = 0 (ray (rho, z) parallel to the target).
            value = rho * tan_term - self._z(rho) * sin_term
            slope = tan_term - self._dz(rho) * sin_term
            rho = rho - value / np.where(np.abs(slope) > 1e-12, slope, 1e-12)
        safe = np.where(lateral > 0, lateral, 1.0)
        xy = np.stack([rays[..., 0], rays[..., 1]], -1) * (rho / safe)[..., None]
        offset = xy @ self.affine.T
        return np.stack([offset[..., 0] + self.cx, offset[..., 1] + self.cy], -1)

    def in_field(self, pixels):
        """Pixels whose ray lies within max_incidence."""
        rays = self.pixel_to_ray(pixels)
        return rays[..., 2] >= math.cos(self.max_incidence)

    def to_dict(self):
        """Plain description (truth files)."""
        return {'model': 'scaramuzza', 'poly': self.poly.tolist(), 'cx': self.cx, 'cy': self.cy,
                'width': self.width, 'height': self.height,
                'max_incidence_deg': math.degrees(self.max_incidence),
                'stretch': [self.affine[0, 0], self.affine[0, 1], self.affine[1, 0]]}


def equisolid_like(f, cx, cy, width, height, max_incidence_deg, degree=5):
    """Make a ScaramuzzaLens whose polynomial fits an equisolid lens r = 2 f sin(w / 2)."""
    omega = np.linspace(0.0, math.radians(max_incidence_deg + 3.0), 400)
    rho = 2.0 * f * np.sin(omega / 2.0)
    # The ray (rho, z) at incidence omega: z = rho / tan(omega); least squares in rho powers.
    z = np.where(omega > 1e-6, rho * np.cos(omega) / np.maximum(np.sin(omega), 1e-9), f)
    design = np.stack([rho ** p for p in range(degree + 1)], -1)
    design = np.delete(design, 1, axis=1)          # OCamCalib: no linear term
    coefficients, *_ = np.linalg.lstsq(design, z, rcond=None)
    poly = np.insert(coefficients, 1, 0.0)
    return ScaramuzzaLens(poly, cx, cy, width, height, max_incidence_deg)
