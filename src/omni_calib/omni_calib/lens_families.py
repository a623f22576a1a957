"""
The lens model families a calibration can choose between, as plain parameter vectors.

Each family maps a parameter vector and (N, 3) points in the optical frame to (N, 2) pixels,
builds its camera-model object, and reads a calibration file's ``camera_model`` mapping:

- ``odd_polynomial_equidistant``: ``FisheyeModel``, r = f w (1 + k1 w^2 + ... + k4 w^8)
  (Kannala-Brandt on the incidence angle, valid past 90 degrees);
- ``double_sphere``: ``DoubleSphereModel`` (fx, fy, cx, cy, xi, alpha), closed form both ways.
"""
import math

import numpy as np
from scipy.optimize import least_squares

from omni_calib.double_sphere import DoubleSphereModel, project_double_sphere
from omni_calib.fisheye_model import FisheyeModel
from omni_calib.model_fit import project_radial


class OddPolynomialFamily:
    """FisheyeModel parameters (f, cx, cy, k1..k_n)."""

    name = 'odd_polynomial_equidistant'

    def __init__(self, n_k=4):
        self.n_k = int(n_k)
        self.parameter_names = ['f', 'cx', 'cy'] + ['k%d' % (i + 1) for i in range(self.n_k)]

    def project(self, params, points):
        """Pixels of (N, 3) optical-frame points."""
        return project_radial(params, points)

    def model(self, params, width, height, max_incidence):
        """Build the FisheyeModel of ``params`` (ValueError if it is not one to one)."""
        return FisheyeModel(params[0], params[1], params[2], k=params[3:], width=width,
                            height=height, max_incidence=max_incidence)

    def params_from_model(self, model):
        """Parameter vector of a FisheyeModel (coefficients padded or cut to n_k)."""
        k = list(model.k[:self.n_k]) + [0.0] * max(0, self.n_k - len(model.k))
        return np.array([model.f, model.cx, model.cy] + k, dtype=float)


class DoubleSphereFamily:
    """DoubleSphereModel parameters (fx, fy, cx, cy, xi, alpha)."""

    name = 'double_sphere'
    parameter_names = ['fx', 'fy', 'cx', 'cy', 'xi', 'alpha']
    lower = np.array([1.0, 1.0, -np.inf, -np.inf, -0.99, 0.01])
    upper = np.array([np.inf, np.inf, np.inf, np.inf, 2.99, 0.99])

    def project(self, params, points):
        """Pixels of (N, 3) optical-frame points."""
        return project_double_sphere(params, points)

    def model(self, params, width, height, max_incidence):
        """Build the DoubleSphereModel of ``params`` (ValueError if it is not one to one)."""
        return DoubleSphereModel(*params, width=width, height=height,
                                 max_incidence=max_incidence)

    def params_from_model(self, model, max_incidence=None):
        """Double-sphere parameters closest to any model's mapping (a fit over its field)."""
        if isinstance(model, DoubleSphereModel):
            return model.params
        limit = max_incidence or model.max_incidence
        omega, phi = np.meshgrid(np.linspace(0.02, limit, 40), np.linspace(0, 2 * math.pi, 24))
        rays = np.stack([np.sin(omega) * np.cos(phi), np.sin(omega) * np.sin(phi),
                         np.cos(omega)], -1).reshape(-1, 3)
        pixels = model.ray_to_pixel(rays)
        start = np.array([model.f, model.f, model.cx, model.cy, 0.0, 0.55])

        def residual(params):
            return (project_double_sphere(params, rays) - pixels).ravel()
        fit = least_squares(residual, start, bounds=(self.lower, self.upper), x_scale='jac')
        return fit.x


FAMILIES = {family.name: family for family in (OddPolynomialFamily(), DoubleSphereFamily())}


def model_from_dict(data):
    """Camera model object of a ``camera_model`` mapping, by its ``model`` field."""
    name = data.get('model') if isinstance(data, dict) else None
    if name == DoubleSphereFamily.name:
        return DoubleSphereModel.from_dict(data)
    if name == OddPolynomialFamily.name:
        return FisheyeModel.from_dict(data)
    raise ValueError('unknown camera model %r (known: %s)' % (name, ', '.join(sorted(FAMILIES))))
