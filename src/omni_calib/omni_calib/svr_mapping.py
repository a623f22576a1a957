"""
SVR mapping between fisheye pixels and undistorted (ideal equidistant) pixels (paper §3.2).

The paper regresses undistorted (x, y) from fisheye (u, v) with a support-vector machine. We fit
scikit-learn's epsilon-SVR with an RBF kernel, one per output coordinate, on top of a *base* map:

- with a base lens model (what the calibration pipeline does): the SVR learns the **residual** of
  the fitted radial model (``FisheyeModel``), output = base(input) + SVR(input). The radial model
  carries the large, polynomial-like part of the distortion (up to ~12 px, growing like r^3), which
  an RBF kernel with bounded dual coefficients can only follow with a bias of ~0.015 px; the SVR
  then learns what the radial form cannot express (decentring, non-radial terms, the detector's
  systematic position-dependent bias). CV picks a strong regularisation when the residual is only
  noise, so the mapping degrades gracefully to the radial model rather than fitting the noise.
- without one (the original form, still loadable): the SVR learns the displacement
  (output - input) directly.

Inputs are centred on the lens centre and scaled by the image-circle radius. C and gamma are chosen
by k-fold cross-validation on the training points. The inverse direction (undistorted -> fisheye),
needed to build rectification maps, is a second pair of SVRs fitted the same way.

A fitted mapping is plain arrays (support vectors, dual coefficients, intercepts, gamma, scaler and
the base model's parameters), evaluated here with numpy, so the calibration file never stores a
pickled estimator.
"""
from dataclasses import dataclass

import numpy as np

# Displacement form: the whole distortion field (px) has to come from the kernel, so C is large.
DEFAULT_GRID = {'C': [10.0, 100.0, 300.0], 'gamma': [0.5, 1.0, 2.0]}
DEFAULT_EPSILON = 0.02
# Residual form: the residual is ~0.05 px (mostly detection noise), so C is small; epsilon sits
# below the detection noise (~0.05 px per axis) so that CV, not the tube, decides what is fitted.
RESIDUAL_GRID = {'C': [0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0], 'gamma': [0.25, 0.5, 1.0, 2.0]}
RESIDUAL_EPSILON = 0.01


@dataclass
class SvrDirection:
    """
    Regressor: output = base + sum_i alpha_i exp(-gamma |s(input) - sv_i|^2) + b.

    Here base is the base model's map of the input (SvrMapping supplies it) or the input itself.
    """

    support_vectors: list   # per output coordinate: (n_i, 2) scaled support vectors
    dual_coef: list         # per output coordinate: (n_i,)
    intercept: np.ndarray   # (2,)
    gamma: np.ndarray       # (2,)
    offset: np.ndarray      # (2,) input centre
    scale: float            # input scale (px)
    hyper: dict = None      # chosen C, gamma, epsilon, cv score

    def predict(self, points, base=None, chunk=8192):
        points = np.asarray(points, dtype=float)
        flat = points.reshape(-1, 2)
        scaled = (flat - self.offset) / self.scale
        out = flat.copy() if base is None else np.array(base, dtype=float).reshape(-1, 2)
        for start in range(0, len(flat), chunk):
            block = scaled[start:start + chunk]
            for dim in range(2):
                sv = self.support_vectors[dim]
                sq = (np.sum(block ** 2, axis=1)[:, None] + np.sum(sv ** 2, axis=1)[None, :]
                      - 2.0 * block @ sv.T)
                kernel = np.exp(-self.gamma[dim] * np.maximum(sq, 0.0))
                out[start:start + chunk, dim] += kernel @ self.dual_coef[dim] + self.intercept[dim]
        return out.reshape(points.shape)

    def to_arrays(self, prefix):
        arrays = {prefix + 'intercept': self.intercept, prefix + 'gamma': self.gamma,
                  prefix + 'offset': self.offset, prefix + 'scale': np.array([self.scale])}
        for dim, name in enumerate('xy'):
            arrays[prefix + 'support_vectors_' + name] = self.support_vectors[dim]
            arrays[prefix + 'dual_coef_' + name] = self.dual_coef[dim]
        return arrays

    @classmethod
    def from_arrays(cls, arrays, prefix):
        return cls(support_vectors=[np.asarray(arrays[prefix + 'support_vectors_' + n], float)
                                    for n in 'xy'],
                   dual_coef=[np.asarray(arrays[prefix + 'dual_coef_' + n], float).ravel()
                              for n in 'xy'],
                   intercept=np.asarray(arrays[prefix + 'intercept'], float).ravel(),
                   gamma=np.asarray(arrays[prefix + 'gamma'], float).ravel(),
                   offset=np.asarray(arrays[prefix + 'offset'], float).ravel(),
                   scale=float(np.asarray(arrays[prefix + 'scale'], float).ravel()[0]))


def fit_svr_direction(inputs, outputs, offset, scale, grid=None, epsilon=None, folds=3,
                      seed=0, n_jobs=1, base=None):
    """
    Fit the regressor inputs -> outputs on top of ``base``; hyper-parameters by k-fold CV.

    ``base`` holds the base model's outputs for the inputs; None = the inputs, i.e. the
    displacement form.
    """
    from sklearn.model_selection import GridSearchCV, KFold
    from sklearn.svm import SVR

    inputs = np.asarray(inputs, dtype=float)
    outputs = np.asarray(outputs, dtype=float)
    scaled = (inputs - offset) / scale
    displacement = outputs - (inputs if base is None else np.asarray(base, dtype=float))
    grid = grid or (DEFAULT_GRID if base is None else RESIDUAL_GRID)
    if epsilon is None:
        epsilon = DEFAULT_EPSILON if base is None else RESIDUAL_EPSILON
    svs, duals, intercepts, gammas, hyper = [], [], [], [], {}
    for dim, name in enumerate('xy'):
        search = GridSearchCV(SVR(kernel='rbf', epsilon=epsilon, cache_size=500),
                              {'C': list(grid['C']), 'gamma': list(grid['gamma'])},
                              cv=KFold(folds, shuffle=True, random_state=seed),
                              scoring='neg_root_mean_squared_error', n_jobs=n_jobs)
        search.fit(scaled, displacement[:, dim])
        best = search.best_estimator_
        svs.append(np.asarray(best.support_vectors_, float))
        duals.append(np.asarray(best.dual_coef_, float).ravel())
        intercepts.append(float(best.intercept_[0]))
        gammas.append(float(best.gamma))
        hyper[name] = {'form': 'displacement' if base is None else 'residual of the radial model',
                       'C': float(best.C), 'gamma': float(best.gamma), 'epsilon': float(epsilon),
                       'cv_rms_px': float(-search.best_score_),
                       'n_support': int(len(best.support_))}
    return SvrDirection(svs, duals, np.array(intercepts), np.array(gammas),
                        np.asarray(offset, float), float(scale), hyper)


@dataclass
class SvrMapping:
    """Fisheye px <-> undistorted equidistant px, with the reference that defines 'undistorted'."""

    forward: SvrDirection     # fisheye (u, v) -> ideal (x, y)
    inverse: SvrDirection     # ideal (x, y) -> fisheye (u, v)
    f_ideal: float
    centre: np.ndarray        # (2,) centre of the ideal image
    # FisheyeModel whose residual the SVRs learned, or None (displacement form)
    base: object = None

    def base_to_ideal(self, pixels):
        from omni_calib.targets import ideal_equidistant
        return ideal_equidistant(self.base.pixel_to_ray(pixels), self.f_ideal, self.centre)

    def base_to_fisheye(self, ideal):
        from omni_calib.targets import rays_from_ideal
        return self.base.ray_to_pixel(rays_from_ideal(ideal, self.f_ideal, self.centre))

    def to_ideal(self, pixels):
        base = None
        if self.base is not None:
            base = self.base_to_ideal(np.asarray(pixels, float).reshape(-1, 2))
        return self.forward.predict(pixels, base)

    def to_fisheye(self, ideal):
        base = None
        if self.base is not None:
            base = self.base_to_fisheye(np.asarray(ideal, float).reshape(-1, 2))
        return self.inverse.predict(ideal, base)

    def pixel_to_ray(self, pixels):
        from omni_calib.targets import rays_from_ideal
        return rays_from_ideal(self.to_ideal(pixels), self.f_ideal, self.centre)

    def ray_to_pixel(self, rays):
        from omni_calib.targets import ideal_equidistant
        return self.to_fisheye(ideal_equidistant(rays, self.f_ideal, self.centre))

    def tabulated(self, extent_px=None, step=4.0):
        """Return a TabulatedInverse: the inverse SVR sampled once on a grid (fast maps)."""
        return TabulatedInverse(self, extent_px, step)

    def to_arrays(self):
        arrays = dict(self.forward.to_arrays('forward_'))
        arrays.update(self.inverse.to_arrays('inverse_'))
        arrays['f_ideal'] = np.array([self.f_ideal])
        arrays['ideal_centre'] = np.asarray(self.centre, float)
        if self.base is not None:
            # [f, cx, cy, max_incidence, k1..kn]; absent in displacement-form files.
            arrays['base_model'] = np.array([self.base.f, self.base.cx, self.base.cy,
                                             self.base.max_incidence, *self.base.k], float)
        return arrays

    @classmethod
    def from_arrays(cls, arrays):
        """Rebuild a mapping from its arrays; ValueError (with the reason) for a bad base_model."""
        base = None
        if 'base_model' in arrays:
            from omni_calib.fisheye_model import FisheyeModel
            params = np.asarray(arrays['base_model'], float).ravel()
            if not (4 <= params.size <= 12 and np.all(np.isfinite(params)) and params[0] > 0):
                raise ValueError('base_model must be [f > 0, cx, cy, max_incidence, k1..kn] '
                                 '(n <= 8), got %d numbers' % params.size)
            base = FisheyeModel(params[0], params[1], params[2], k=params[4:],
                                max_incidence=params[3])
        return cls(SvrDirection.from_arrays(arrays, 'forward_'),
                   SvrDirection.from_arrays(arrays, 'inverse_'),
                   float(np.asarray(arrays['f_ideal']).ravel()[0]),
                   np.asarray(arrays['ideal_centre'], float).ravel(), base)


def fit_svr_mapping(pixels, ideal, f_ideal, centre, scale, base=None, **kwargs):
    """
    Fit both directions between fisheye ``pixels`` and their ``ideal`` coordinates.

    With a ``base`` FisheyeModel the SVRs learn its residual (see the module docstring).
    """
    mapping = SvrMapping(None, None, float(f_ideal), np.asarray(centre, float), base)
    pixels = np.asarray(pixels, float)
    ideal = np.asarray(ideal, float)
    forward_base = inverse_base = None
    if base is not None:
        forward_base, inverse_base = mapping.base_to_ideal(pixels), mapping.base_to_fisheye(ideal)
    mapping.forward = fit_svr_direction(pixels, ideal, centre, scale, base=forward_base, **kwargs)
    mapping.inverse = fit_svr_direction(ideal, pixels, centre, scale, base=inverse_base, **kwargs)
    return mapping


class TabulatedInverse:
    """
    ray_to_pixel through the inverse SVR's displacement, sampled on a grid.

    Sampled every ``step`` px of the ideal image and interpolated bicubically: the displacement
    is smooth, so this matches the SVR to a
    few thousandths of a pixel while building a full rectification map in a fraction of the time.
    """

    def __init__(self, svr, extent_px=None, step=4.0, max_incidence=None):
        import math
        self.svr = svr
        self.step = float(step)
        self.max_incidence = max_incidence if max_incidence is not None else math.radians(92.5)
        extent = extent_px
        if extent is None:
            extent = svr.f_ideal * self.max_incidence + 4 * step
        self.origin = np.asarray(svr.centre, float) - extent
        count = int(np.ceil(2 * extent / self.step)) + 1
        axis = np.arange(count) * self.step
        gx, gy = np.meshgrid(self.origin[0] + axis, self.origin[1] + axis)
        grid = np.stack([gx, gy], axis=-1)
        self.table = (svr.to_fisheye(grid) - grid).astype(np.float32)

    def ray_to_pixel(self, rays):
        import cv2
        from omni_calib.targets import ideal_equidistant
        rays = np.asarray(rays, dtype=float)
        ideal = ideal_equidistant(rays.reshape(-1, 3), self.svr.f_ideal, self.svr.centre)
        coords = ((ideal - self.origin) / self.step).astype(np.float32)
        # cv2.remap wants 2-D maps under 32767 on a side: lay the points out 1024 to a row.
        n = len(coords)
        padded = np.zeros((-(-n // 1024) * 1024, 2), np.float32)
        padded[:n] = coords
        padded = padded.reshape(-1, 1024, 2)
        displacement = cv2.remap(self.table, padded[..., 0], padded[..., 1], cv2.INTER_CUBIC,
                                 borderMode=cv2.BORDER_REPLICATE).reshape(-1, 2)[:n]
        return (ideal + displacement).reshape(rays.shape[:-1] + (2,))
