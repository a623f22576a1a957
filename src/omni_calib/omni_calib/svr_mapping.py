"""SVR mapping between fisheye pixels and undistorted (ideal equidistant) pixels (paper §3.2).

The paper regresses undistorted (x, y) from fisheye (u, v) with a support-vector machine. We fit
scikit-learn's epsilon-SVR with an RBF kernel, one per output coordinate, on the *displacement*
(x - u, y - v): the distortion is a small smooth field, so the kernel only has to model the
distortion rather than the whole coordinate. Inputs are centred on the lens centre and scaled by
the image-circle radius. C and gamma are chosen by k-fold cross-validation on the training points.
The inverse direction (undistorted -> fisheye), needed to build rectification maps, is a second
pair of SVRs fitted the same way.

A fitted mapping is plain arrays (support vectors, dual coefficients, intercepts, gamma, scaler),
evaluated here with numpy, so the calibration file never stores a pickled estimator.
"""
from dataclasses import dataclass

import numpy as np

DEFAULT_GRID = {'C': [10.0, 100.0, 300.0], 'gamma': [0.5, 1.0, 2.0]}
DEFAULT_EPSILON = 0.02


@dataclass
class SvrDirection:
    """Displacement regressor: output = input + sum_i alpha_i exp(-gamma |s(input) - sv_i|^2) + b."""
    support_vectors: list   # per output coordinate: (n_i, 2) scaled support vectors
    dual_coef: list         # per output coordinate: (n_i,)
    intercept: np.ndarray   # (2,)
    gamma: np.ndarray       # (2,)
    offset: np.ndarray      # (2,) input centre
    scale: float            # input scale (px)
    hyper: dict = None      # chosen C, gamma, epsilon, cv score

    def predict(self, points, chunk=8192):
        points = np.asarray(points, dtype=float)
        flat = points.reshape(-1, 2)
        scaled = (flat - self.offset) / self.scale
        out = flat.copy()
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
        return cls(support_vectors=[np.asarray(arrays[prefix + 'support_vectors_' + n], float) for n in 'xy'],
                   dual_coef=[np.asarray(arrays[prefix + 'dual_coef_' + n], float).ravel() for n in 'xy'],
                   intercept=np.asarray(arrays[prefix + 'intercept'], float).ravel(),
                   gamma=np.asarray(arrays[prefix + 'gamma'], float).ravel(),
                   offset=np.asarray(arrays[prefix + 'offset'], float).ravel(),
                   scale=float(np.asarray(arrays[prefix + 'scale'], float).ravel()[0]))


def fit_svr_direction(inputs, outputs, offset, scale, grid=None, epsilon=DEFAULT_EPSILON, folds=3,
                      seed=0, n_jobs=1):
    """Fit the displacement regressor inputs -> outputs; hyper-parameters by k-fold CV."""
    from sklearn.model_selection import GridSearchCV, KFold
    from sklearn.svm import SVR

    inputs = np.asarray(inputs, dtype=float)
    outputs = np.asarray(outputs, dtype=float)
    scaled = (inputs - offset) / scale
    displacement = outputs - inputs
    grid = grid or DEFAULT_GRID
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
        hyper[name] = {'C': float(best.C), 'gamma': float(best.gamma), 'epsilon': float(epsilon),
                       'cv_rms_px': float(-search.best_score_), 'n_support': int(len(best.support_))}
    return SvrDirection(svs, duals, np.array(intercepts), np.array(gammas),
                        np.asarray(offset, float), float(scale), hyper)


@dataclass
class SvrMapping:
    """Fisheye px <-> undistorted equidistant px, with the reference that defines 'undistorted'."""
    forward: SvrDirection     # fisheye (u, v) -> ideal (x, y)
    inverse: SvrDirection     # ideal (x, y) -> fisheye (u, v)
    f_ideal: float
    centre: np.ndarray        # (2,) centre of the ideal image

    def to_ideal(self, pixels):
        return self.forward.predict(pixels)

    def to_fisheye(self, ideal):
        return self.inverse.predict(ideal)

    def pixel_to_ray(self, pixels):
        from omni_calib.targets import rays_from_ideal
        return rays_from_ideal(self.to_ideal(pixels), self.f_ideal, self.centre)

    def ray_to_pixel(self, rays):
        from omni_calib.targets import ideal_equidistant
        return self.to_fisheye(ideal_equidistant(rays, self.f_ideal, self.centre))

    def tabulated(self, extent_px=None, step=4.0):
        """A TabulatedInverse: the inverse SVR sampled once on a grid, for fast map building."""
        return TabulatedInverse(self, extent_px, step)

    def to_arrays(self):
        arrays = dict(self.forward.to_arrays('forward_'))
        arrays.update(self.inverse.to_arrays('inverse_'))
        arrays['f_ideal'] = np.array([self.f_ideal])
        arrays['ideal_centre'] = np.asarray(self.centre, float)
        return arrays

    @classmethod
    def from_arrays(cls, arrays):
        return cls(SvrDirection.from_arrays(arrays, 'forward_'), SvrDirection.from_arrays(arrays, 'inverse_'),
                   float(np.asarray(arrays['f_ideal']).ravel()[0]),
                   np.asarray(arrays['ideal_centre'], float).ravel())


def fit_svr_mapping(pixels, ideal, f_ideal, centre, scale, **kwargs):
    """Both directions between fisheye ``pixels`` and their ``ideal`` coordinates."""
    forward = fit_svr_direction(pixels, ideal, centre, scale, **kwargs)
    inverse = fit_svr_direction(ideal, pixels, centre, scale, **kwargs)
    return SvrMapping(forward, inverse, float(f_ideal), np.asarray(centre, float))


class TabulatedInverse:
    """ray_to_pixel through the inverse SVR's displacement sampled every ``step`` px of the ideal
    image and interpolated bicubically: the displacement is smooth, so this matches the SVR to a
    few thousandths of a pixel while building a full rectification map in a fraction of the time.
    """

    def __init__(self, svr, extent_px=None, step=4.0, max_incidence=None):
        import math
        self.svr = svr
        self.step = float(step)
        self.max_incidence = max_incidence if max_incidence is not None else math.radians(92.5)
        extent = extent_px if extent_px is not None else svr.f_ideal * self.max_incidence + 4 * step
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
