"""
What a calibration's parameter uncertainty means at a pixel (issue 11.3, "where known").

A calibration estimates the lens parameters theta with a covariance S (least squares: the
residuals' variance times the inverse normal matrix; for the checkerboard the board poses are
estimated jointly, so the lens block is their marginal). A beacon imaged at pixel p comes along
the ray r = model.pixel_to_ray(p); under parameters off by d theta that ray images at
p + J d theta, J = d project(theta, r) / d theta. So the calibration adds J S J^T to the pixel
covariance of every measurement at p: the pixel-space equivalent of the model's uncertainty,
which the localizer adds to the trackers' (first order; one bias shared by all frames, so it
does not average away).

In the calibration file: ``camera_model_covariance: {parameters: [names], matrix: [[...]]}``,
the parameters of ``camera_model`` in its family's order (``omni_calib.lens_families``).
"""
import math

import numpy as np

SECTION = 'camera_model_covariance'
# relative step of the central differences on the parameters
_RELATIVE_STEP = 1e-6


def family_of(camera_model):
    """Return the lens family whose parameter vector describes ``camera_model``."""
    # imported here: lens_families brings scipy's optimisers, which loading a file never needs
    from omni_calib.lens_families import FAMILIES, OddPolynomialFamily
    name = camera_model.to_dict()['model']
    if name == OddPolynomialFamily.name:
        return OddPolynomialFamily(len(camera_model.k))
    return FAMILIES[name]


def central_differences(function, params):
    """Return d function / d params (function's shape + (n,)) by central differences."""
    params = np.asarray(params, dtype=float)
    steps = _RELATIVE_STEP * np.maximum(1.0, np.abs(params))
    columns = []
    for i, step in enumerate(steps):
        up, down = params.copy(), params.copy()
        up[i] += step
        down[i] -= step
        columns.append((np.asarray(function(up)) - np.asarray(function(down))) / (2.0 * step))
    return np.stack(columns, axis=-1)


def parameter_covariance(residual, params):
    """
    Return the least-squares covariance of ``params``: s^2 (J^T J)^-1 at the solution.

    ``residual(params)`` is the (m,) residual vector; J by central differences; s^2 the
    residuals' variance (m - n degrees of freedom).
    """
    params = np.asarray(params, dtype=float)
    base = residual(params)
    jac = central_differences(residual, params)
    dof = max(len(base) - len(params), 1)
    return np.linalg.pinv(jac.T @ jac) * float(base @ base) / dof


def covariance_section(camera_model, covariance):
    """Return the calibration file's ``camera_model_covariance`` mapping of ``covariance``."""
    covariance = np.asarray(covariance, dtype=float)
    return {'parameters': list(family_of(camera_model).parameter_names),
            'matrix': [[float(c) for c in row] for row in 0.5 * (covariance + covariance.T)]}


class PixelUncertainty:
    """The pixel covariance a calibration's parameter covariance gives at any pixel."""

    def __init__(self, camera_model, covariance):
        """``covariance``: (n, n) over ``family_of(camera_model).parameter_names``."""
        self.model = camera_model
        self.family = family_of(camera_model)
        self.params = np.asarray(self.family.params_from_model(camera_model), dtype=float)
        self.covariance = np.asarray(covariance, dtype=float)
        n = len(self.params)
        if self.covariance.shape != (n, n):
            raise ValueError('covariance must be %dx%d for %s, got %s' % (
                n, n, self.family.name, self.covariance.shape))

    @property
    def parameter_std(self):
        """Return {name: standard deviation}."""
        return dict(zip(self.family.parameter_names,
                        np.sqrt(np.maximum(np.diag(self.covariance), 0.0)).tolist()))

    def jacobian(self, pixels):
        """Return d pixel / d parameters (N, 2, n) along each pixel's ray."""
        pixels = np.asarray(pixels, dtype=float).reshape(-1, 2)
        rays = self.model.pixel_to_ray(pixels)
        return central_differences(lambda params: self.family.project(params, rays), self.params)

    def covariance_at(self, pixels):
        """Return the (N, 2, 2) covariances (px^2) at (N, 2) pixels (zero where no ray)."""
        jac = self.jacobian(pixels)
        cov = jac @ self.covariance @ np.swapaxes(jac, -1, -2)
        return np.where(np.isfinite(cov).all(axis=(-1, -2))[:, None, None], cov, 0.0)


def validate_covariance_section(data, camera_model, where=SECTION):
    """
    Build the PixelUncertainty of a file's section; ValueError saying what is wrong.

    The names must be the camera model's parameters in order, the matrix square, finite,
    symmetric and positive semi-definite (to rounding).
    """
    family = family_of(camera_model)
    names = list(family.parameter_names)
    if not isinstance(data, dict):
        raise ValueError('%s must be a mapping with parameters and matrix' % where)
    if data.get('parameters') != names:
        raise ValueError('%s.parameters must be %s (the %s parameters), got %r'
                         % (where, names, family.name, data.get('parameters')))
    matrix = data.get('matrix')
    n = len(names)
    if not (isinstance(matrix, list) and len(matrix) == n and all(
            isinstance(row, list) and len(row) == n and all(
                isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c)
                for c in row) for row in matrix)):
        raise ValueError('%s.matrix must be a %dx%d list of finite numbers' % (where, n, n))
    covariance = np.array(matrix, dtype=float)
    scale = max(float(np.max(np.abs(covariance))), 1e-300)
    if np.max(np.abs(covariance - covariance.T)) > 1e-9 * scale:
        raise ValueError('%s.matrix must be symmetric' % where)
    if np.min(np.linalg.eigvalsh(covariance)) < -1e-9 * scale:
        raise ValueError('%s.matrix must be positive semi-definite' % where)
    return PixelUncertainty(camera_model, covariance)


class CovarianceGrid:
    """
    PixelUncertainty's pixel Jacobian tabulated over the image, for one pixel at a time.

    The Jacobian varies smoothly over the image (tens of pixels), so a per-frame node reads it
    bilinearly from a table built once instead of projecting 2n rays per beacon. Tabulating the
    Jacobian rather than the covariance also gives the covariance between two pixels: one
    parameter error moves every beacon's image, so their calibration errors are correlated.
    """

    def __init__(self, uncertainty, width, height, step=8.0):
        """Tabulate ``uncertainty`` every ``step`` px over a ``width`` x ``height`` image."""
        self.step = float(step)
        self.nu = int(math.ceil((width - 1) / self.step)) + 1
        self.nv = int(math.ceil((height - 1) / self.step)) + 1
        u, v = np.meshgrid(np.arange(self.nu) * self.step, np.arange(self.nv) * self.step)
        pixels = np.column_stack([u.ravel(), v.ravel()])
        jac = uncertainty.jacobian(pixels)
        jac = np.where(np.isfinite(jac).all(axis=(-1, -2))[:, None, None], jac, 0.0)
        self.table = jac.reshape(self.nv, self.nu, 2, -1)
        self.covariance = uncertainty.covariance

    def jacobian_at(self, u, v):
        """Return d pixel / d parameters (2, n) at a pixel; zero outside the image or no ray."""
        if not (math.isfinite(u) and math.isfinite(v)):
            return np.zeros(self.table.shape[2:])
        fu, fv = u / self.step, v / self.step
        iu, iv = int(math.floor(fu)), int(math.floor(fv))
        if not (0 <= iu < self.nu - 1 and 0 <= iv < self.nv - 1):
            return np.zeros(self.table.shape[2:])
        a, b = fu - iu, fv - iv
        t = self.table
        return ((1 - a) * (1 - b) * t[iv, iu] + a * (1 - b) * t[iv, iu + 1]
                + (1 - a) * b * t[iv + 1, iu] + a * b * t[iv + 1, iu + 1])

    def at(self, u, v):
        """Return the (2, 2) covariance (px^2) at a pixel; zero outside the image or non-finite."""
        jac = self.jacobian_at(u, v)
        return jac @ self.covariance @ jac.T

    def between(self, first, second):
        """Return the (2, 2) covariance (px^2) of the calibration errors at two pixels."""
        return self.jacobian_at(*first) @ self.covariance @ self.jacobian_at(*second).T
