"""
Checkerboard calibration for lenses beyond 180 degrees (the usual field workflow), no ROS.

Corners come from ``board_corners`` (grid, index check, consistent order, saddle refinement,
quality per corner). Then:

1. Initialisation without a focal guess: the principal point from the image circle (the image
   centre when there is none); the focal length by a 1-D search over equidistant lenses: the
   right one unprojects every board onto rays that a plane explains (a homography of the board
   fits the rays turned to the view's mean direction, so points past 90 degrees are fine).
   Board poses by planar PnP (IPPE) on those turned rays.
2. Joint fit of lens + all board poses with a robust per-corner loss (pseudo-Huber, scipy's
   ``soft_l1``, scale from the residuals' MAD), for every lens family of ``lens_families``; the
   odd polynomial first, the
   double sphere started from it.
3. Leave-views-out cross-validation (K folds over the views): the lens is fitted without the
   fold, each held-out board's pose alone is fitted with that lens, and its corners' residuals
   are the hold-out error. Views whose hold-out RMS is an outlier among the views (above the
   median plus 5 robust sigmas of the views, and above 3 times the median), and whose RMS when
   included is one too, are dropped with the reason, and the fit is redone. The family
   with the lowest hold-out RMS is the calibration; the file records which (``model``).
4. Parameter standard deviations from the Gauss-Newton covariance of the final fit.
"""
import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.optimize import least_squares

from omni_calib.board_corners import BoardView, detect_board  # noqa: F401 (re-exported)
from omni_calib.fisheye_model import MAX_INCIDENCE_RAD
from omni_calib.lens_centre import CalibrationInputError, estimate_image_circle, to_gray
from omni_calib.lens_families import FAMILIES, OddPolynomialFamily

HOLDOUT_FOLDS = 5
OUTLIER_SIGMAS = 5.0        # view rejection: hold-out RMS above median + this many robust sigmas
OUTLIER_RATIO = 3.0         # ... and above this multiple of the median hold-out RMS
ROBUST_SCALE_SIGMAS = 2.0   # robust-loss scale in robust sigmas of the corner residuals
MIN_ROBUST_SCALE = 0.05     # px: below this the loss is all but L1 and converges slowly
MODEL_MARGIN = 0.01         # another family must beat the odd polynomial by 1% hold-out RMS
# (the nodes' fast scalar path and the ROS CameraInfo know the polynomial)


def rodrigues_batch(rvecs):
    """(V, 3) rotation vectors -> (V, 3, 3) matrices, vectorised."""
    rvecs = np.asarray(rvecs, dtype=float)
    theta = np.linalg.norm(rvecs, axis=1)
    safe = np.where(theta > 1e-12, theta, 1.0)
    axis = rvecs / safe[:, None]
    kx, ky, kz = axis.T
    zero = np.zeros_like(kx)
    skew = np.stack([np.stack([zero, -kz, ky], -1), np.stack([kz, zero, -kx], -1),
                     np.stack([-ky, kx, zero], -1)], -2)
    s = np.sin(theta)[:, None, None]
    c = (1 - np.cos(theta))[:, None, None]
    rotation = np.eye(3)[None] + s * skew + c * (skew @ skew)
    rotation[theta <= 1e-12] = np.eye(3)
    return rotation


def _rotation_to_z(direction):
    """Rotation matrix R with R @ direction = +z."""
    z = direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z])


def _turned(rays):
    """Rays turned so their mean is +z, and the turn; None if they span a half space."""
    turn = _rotation_to_z(rays.mean(axis=0))
    turned = rays @ turn.T
    if np.any(turned[:, 2] <= 0.05):
        return None, turn
    return turned[:, :2] / turned[:, 2:3], turn


def initial_pose(model, view):
    """Board pose (rvec, tvec) from corners unprojected with ``model``; None when it fails."""
    rays = model.pixel_to_ray(view.image_points)
    if not np.all(np.isfinite(rays)):
        return None
    normalised, turn = _turned(rays)
    if normalised is None:
        return None
    ok, rvec, tvec = cv2.solvePnP(view.object_points.reshape(-1, 1, 3),
                                  normalised.reshape(-1, 1, 2), np.eye(3), None,
                                  flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        return None
    rotation = turn.T @ cv2.Rodrigues(rvec)[0]
    translation = turn.T @ tvec.ravel()
    if translation @ rays.mean(axis=0) <= 0:
        return None
    return cv2.Rodrigues(rotation)[0].ravel(), translation


def _planarity_error(model, views):
    """Median over views of the RMS misfit (rad) of a board homography to the turned rays."""
    errors = []
    for view in views:
        rays = model.pixel_to_ray(view.image_points)
        if not np.all(np.isfinite(rays)):
            return np.inf
        normalised, _ = _turned(rays)
        if normalised is None:
            errors.append(1.0)
            continue
        homography, _ = cv2.findHomography(view.object_points[:, :2], normalised, 0)
        if homography is None:
            errors.append(1.0)
            continue
        predicted = cv2.perspectiveTransform(view.object_points[:, None, :2], homography)
        errors.append(np.sqrt(np.mean((predicted[:, 0] - normalised) ** 2)))
    return float(np.median(errors))


def initial_focal_length(views, cx, cy, width, height):
    """
    Equidistant focal length (px/rad) from the boards alone: no guess needed.

    Searched from a half-diagonal field of 0.4 rad to 3.1 rad, then refined around the best.
    """
    family = OddPolynomialFamily(0)
    half_diagonal = 0.5 * math.hypot(width, height)
    candidates = np.geomspace(half_diagonal / 3.1, half_diagonal / 0.4, 36)

    def score(f):
        try:
            model = family.model([f, cx, cy], width, height, MAX_INCIDENCE_RAD)
        except ValueError:
            return np.inf
        return _planarity_error(model, views)
    scores = np.array([score(f) for f in candidates])
    best = int(np.argmin(scores))
    fine = np.geomspace(candidates[max(best - 1, 0)], candidates[min(best + 1, 35)], 15)
    fine_scores = np.array([score(f) for f in fine])
    return float(fine[int(np.argmin(fine_scores))])


def _stack(views):
    counts = [len(v.image_points) for v in views]
    owner = np.repeat(np.arange(len(views)), counts)
    return owner, np.concatenate([v.object_points for v in views]), \
        np.concatenate([v.image_points for v in views])


def _project_views(family, lens, pose_block, owner, objects):
    rotations = rodrigues_batch(pose_block[:, :3])
    cam = np.einsum('nij,nj->ni', rotations[owner], objects) + pose_block[owner, 3:]
    return family.project(lens, cam)


def _robust_scale(residuals):
    """Robust-loss scale (px) from the MAD of the residual components."""
    sigma = 1.4826 * np.median(np.abs(residuals - np.median(residuals)))
    return max(ROBUST_SCALE_SIGMAS * sigma, MIN_ROBUST_SCALE)


@dataclass
class BundleFit:
    """Lens and board poses of one joint fit, with per-corner errors."""

    lens: np.ndarray
    poses: np.ndarray        # (V, 6) rvec, tvec
    errors: np.ndarray       # (n,) px, per corner
    per_view: np.ndarray     # (V,) RMS px
    lens_std: np.ndarray = None
    lens_covariance: np.ndarray = None   # (n_lens, n_lens), the board poses marginalised

    @property
    def rms(self):
        """RMS reprojection error over all corners, px."""
        return float(np.sqrt(np.mean(self.errors ** 2)))


def bundle(family, views, lens, poses, loss='soft_l1', f_scale=None, lens_std=False):
    """Jointly fit ``family`` lens parameters and (V, 6) poses to the views' corners."""
    owner, objects, observed = _stack(views)
    n_lens = len(lens)
    poses = np.asarray(poses, dtype=float).reshape(-1, 6)

    def residual(params):
        return (_project_views(family, params[:n_lens], params[n_lens:].reshape(-1, 6), owner,
                               objects) - observed).ravel()

    x0 = np.concatenate([lens, poses.ravel()])
    if f_scale is None:
        f_scale = _robust_scale(residual(x0))
    # Each residual depends on the lens and on its own view's pose only: the Jacobian is kept
    # compact, (rows, n_lens) for the lens and (rows, 6) for the row's own pose, built by
    # differences on the lens columns and on the six pose columns of all views at once.
    row_view = np.repeat(owner, 2)

    def jacobian(params):
        base = residual(params)
        steps = 1.5e-8 * np.maximum(1.0, np.abs(params))
        lens_jac = np.empty((len(base), n_lens))
        pose_jac = np.empty((len(base), 6))
        for j in range(n_lens):
            shifted = params.copy()
            shifted[j] += steps[j]
            lens_jac[:, j] = (residual(shifted) - base) / steps[j]
        for j in range(6):
            shifted = params.copy()
            shifted[n_lens + j::6] += steps[n_lens + j::6]
            pose_jac[:, j] = (residual(shifted) - base) / steps[n_lens + j::6][row_view]
        return lens_jac, pose_jac
    lower = np.full(len(x0), -np.inf)
    upper = np.full(len(x0), np.inf)
    if hasattr(family, 'lower'):
        lower[:n_lens], upper[:n_lens] = family.lower, family.upper
        x0[:n_lens] = np.clip(x0[:n_lens], lower[:n_lens] + 1e-6, upper[:n_lens] - 1e-6)
    x, fun, normal = robust_levenberg_marquardt(residual, jacobian, row_view, x0, f_scale,
                                                lower, upper, robust=loss != 'linear')
    errors = np.linalg.norm(fun.reshape(-1, 2), axis=1)
    per_view = np.sqrt(np.bincount(owner, errors ** 2, len(views)) / np.bincount(owner))
    fit = BundleFit(x[:n_lens], x[n_lens:].reshape(-1, 6), errors, per_view)
    if lens_std:
        dof = max(len(fun) - len(x0), 1)
        variance = float(np.sum(fun ** 2)) / dof
        covariance = np.linalg.pinv(normal) * variance
        fit.lens_covariance = covariance[:n_lens, :n_lens]
        fit.lens_std = np.sqrt(np.maximum(np.diag(fit.lens_covariance), 0.0))
    return fit


def _normal_equations(lens_jac, pose_jac, row_view, weights, fun):
    """
    Assemble J^T W J and J^T W f of the block-arrow problem (lens + one pose per view).

    einsum and bincount, not BLAS: on a busy machine threaded BLAS on these small matrices
    spends its time waiting for cores.
    """
    n_lens, n_views = lens_jac.shape[1], int(row_view.max()) + 1
    size = n_lens + 6 * n_views
    normal = np.zeros((size, size))
    weighted_fun = weights * fun
    normal[:n_lens, :n_lens] = np.einsum('ri,r,rj->ij', lens_jac, weights, lens_jac)
    cross = np.einsum('ri,r,rj->rij', lens_jac, weights, pose_jac).reshape(len(fun), -1)
    blocks = np.einsum('ri,r,rj->rij', pose_jac, weights, pose_jac).reshape(len(fun), -1)
    gradient = np.zeros(size)
    gradient[:n_lens] = np.einsum('ri,r->i', lens_jac, weighted_fun)
    for v in range(n_views):
        rows = row_view == v
        columns = slice(n_lens + 6 * v, n_lens + 6 * v + 6)
        normal[:n_lens, columns] = cross[rows].sum(axis=0).reshape(n_lens, 6)
        normal[columns, :n_lens] = normal[:n_lens, columns].T
        normal[columns, columns] = blocks[rows].sum(axis=0).reshape(6, 6)
        gradient[columns] = np.einsum('ri,r->i', pose_jac[rows], weighted_fun[rows])
    return normal, gradient


def robust_levenberg_marquardt(residual, jacobian, row_view, x0, scale, lower, upper,
                               robust=True, max_iterations=100):
    """
    Minimise sum rho(|e_i|^2 / scale^2) over corners by Levenberg-Marquardt.

    rho is the pseudo-Huber loss 2 (sqrt(1 + s) - 1) (scipy's soft_l1) when ``robust``, else
    s; each iteration reweights the corners by rho'(s) (iteratively reweighted least squares)
    and solves the damped normal equations of about a hundred unknowns. Returns (x, residuals,
    the weighted normal matrix J^T W J at the solution).
    """
    def corner_s(fun):
        return np.sum(fun.reshape(-1, 2) ** 2, axis=1) / scale ** 2

    def cost(fun):
        s = corner_s(fun)
        return float(np.sum(2.0 * (np.sqrt(1.0 + s) - 1.0) if robust else s))

    x = np.clip(x0, lower, upper)
    fun = residual(x)
    current = cost(fun)
    damping = 1e-3
    normal = None
    for _ in range(max_iterations):
        weights = np.repeat(1.0 / np.sqrt(1.0 + corner_s(fun)) if robust
                            else np.ones(len(fun) // 2), 2)
        normal, gradient = _normal_equations(*jacobian(x), row_view, weights, fun)
        diagonal = np.maximum(np.diag(normal), 1e-12)
        improved = converged = False
        for _ in range(12):
            try:
                step = -np.linalg.solve(normal + damping * np.diag(diagonal), gradient)
            except np.linalg.LinAlgError:
                damping *= 10.0
                continue
            candidate = np.clip(x + step, lower, upper)
            trial = residual(candidate)
            trial_cost = cost(trial) if np.all(np.isfinite(trial)) else np.inf
            if trial_cost < current:
                improved = True
                converged = current - trial_cost <= 1e-10 * max(current, 1e-12) or \
                    np.max(np.abs(candidate - x) / np.maximum(np.abs(x), 1e-3)) < 1e-9
                x, fun, current = candidate, trial, trial_cost
                damping = max(damping / 3.0, 1e-9)
                break
            damping *= 4.0
        if not improved or converged:
            break
    return x, fun, normal


def fit_pose(family, lens, view, pose, f_scale):
    """One board's pose with the lens held fixed. Returns (pose (6,), per-corner errors)."""
    owner = np.zeros(len(view.image_points), dtype=int)

    def residual(p):
        return (_project_views(family, lens, p.reshape(1, 6), owner, view.object_points)
                - view.image_points).ravel()
    result = least_squares(residual, np.asarray(pose, float), loss='soft_l1', f_scale=f_scale,
                           x_scale='jac', method='trf', max_nfev=200)
    return result.x, np.linalg.norm(result.fun.reshape(-1, 2), axis=1)


def _pose_from_model(family, lens, view, width, height):
    try:
        model = family.model(lens, width, height, math.pi * 0.75)
    except ValueError:
        return None
    pose = initial_pose(model, view)
    return None if pose is None else np.concatenate(pose)


def cross_validate(family, views, fit, folds=HOLDOUT_FOLDS):
    """
    Compute per-view hold-out RMS (px) and all held-out corner errors.

    Fold k holds out the views k, k + K, k + 2K, ... (deterministic, the same for every family).
    """
    n = len(views)
    groups = [np.arange(i, n, min(folds, n)) for i in range(min(folds, n))]
    per_view = np.full(n, np.nan)
    errors = [None] * n
    f_scale = _robust_scale(fit.errors)
    for held in groups:
        train = np.setdiff1d(np.arange(n), held)
        trained = bundle(family, [views[i] for i in train], fit.lens, fit.poses[train],
                         f_scale=f_scale)
        for i in held:
            _, corner_errors = fit_pose(family, trained.lens, views[i], fit.poses[i], f_scale)
            per_view[i] = np.sqrt(np.mean(corner_errors ** 2))
            errors[i] = corner_errors
    return per_view, errors


def _outlier_limit(per_view):
    median = float(np.median(per_view))
    sigma = 1.4826 * float(np.median(np.abs(per_view - median)))
    return max(median + OUTLIER_SIGMAS * sigma, OUTLIER_RATIO * median)


@dataclass
class FamilyResult:
    """One lens family fitted to the kept views, with its hold-out figures."""

    family: object
    fit: BundleFit
    holdout_per_view: np.ndarray
    holdout_rms: float


@dataclass
class CheckerboardCalibration:
    """The chosen lens, the views and every figure the calibration measured."""

    camera_model: object
    views: list                        # all BoardViews, in input order
    used: list                         # indices of views in the final fit
    per_view_rms: dict                 # view name -> RMS px (final fit; NaN if rejected)
    rms_px: float
    rejected: dict = field(default_factory=dict)   # view name -> reason (every dropped view)
    poses: dict = field(default_factory=dict)      # view name -> (rvec, tvec)
    model: str = ''
    holdout_rms_px: float = float('nan')
    per_view_holdout_rms: dict = field(default_factory=dict)
    families: dict = field(default_factory=dict)   # family name -> figures
    parameter_std: dict = field(default_factory=dict)
    parameter_covariance: np.ndarray = None         # over the chosen family's parameters
    corners: str = ''                               # which corner set: 'saddle' or 'detector'

    def summary(self):
        """Return the figures as plain data (JSON / YAML)."""
        per_view = []
        for v in self.views:
            per_view.append({
                'name': v.name, 'status': v.status,
                'corners': 0 if v.image_points is None else int(len(v.image_points)),
                'partial': bool(v.partial),
                'rms_px': self.per_view_rms.get(v.name, float('nan')),
                'holdout_rms_px': self.per_view_holdout_rms.get(v.name, float('nan')),
                'median_corner_quality': float(np.median(v.quality))
                if v.quality is not None else float('nan'),
                'rejected': self.rejected.get(v.name, '')})
        return {'rms_px': self.rms_px, 'holdout_rms_px': self.holdout_rms_px,
                'model': self.model, 'corners': self.corners,
                'n_views': len(self.views), 'n_used': len(self.used),
                'dropped_views': dict(self.rejected), 'models': self.families,
                'parameter_std': self.parameter_std, 'per_view': per_view,
                'camera_model': self.camera_model.to_dict()}


def _max_incidence(family, lens, views, used, fit):
    """Largest incidence the lens model must cover: past every fitted corner, at least 92.5 deg."""
    owner, objects, _ = _stack([views[i] for i in used])
    rotations = rodrigues_batch(fit.poses[:, :3])
    cam = np.einsum('nij,nj->ni', rotations[owner], objects) + fit.poses[owner, 3:]
    seen = float(np.max(np.arctan2(np.hypot(cam[:, 0], cam[:, 1]), cam[:, 2])))
    return max(MAX_INCIDENCE_RAD, min(seen + math.radians(1.0), math.radians(170.0)))


def _build_model(family, lens, width, height, limit):
    """Build the family's model, max_incidence lowered until the mapping is one to one."""
    while True:
        try:
            return family.model(lens, width, height, limit)
        except ValueError:
            if limit <= math.radians(60.0):
                raise
            limit -= math.radians(1.0)


def _fit_family(family, views, used, start_lens, start_poses, folds):
    kept = [views[i] for i in used]
    fit = bundle(family, kept, start_lens, start_poses, lens_std=True)
    holdout, _ = cross_validate(family, kept, fit, folds)
    return FamilyResult(family, fit, holdout, float(np.sqrt(np.mean(holdout ** 2))))


def calibrate_checkerboard(images, board, square, names=None, n_k=4, image_circle=None,
                           progress=None, families=('odd_polynomial_equidistant',
                                                    'double_sphere'), folds=HOLDOUT_FOLDS):
    """
    Calibrate from a sequence of images of a (cols, rows) inner-corner board, square metres.

    ``image_circle`` (cx, cy, radius) from elsewhere is used for the principal point start only;
    ``families`` are the lens families to fit and choose between by hold-out RMS over ``folds``
    folds of the views.
    """
    images = list(images)
    names = list(names) if names is not None else ['view_%03d' % i for i in range(len(images))]
    views, circles = [], []
    height = width = None
    iterator = progress(list(zip(images, names))) if progress else zip(images, names)
    for image, name in iterator:
        view = detect_board(image, board, square, name)
        views.append(view)
        if view.status == 'detected':
            height, width = to_gray(image).shape[:2]
            if image_circle is None and len(circles) < 5:
                try:
                    circles.append(estimate_image_circle(image))
                except CalibrationInputError:
                    pass
    rejected = {v.name: v.status for v in views if v.status != 'detected'}
    detected = [i for i, v in enumerate(views) if v.status == 'detected']
    if len(detected) < 3:
        raise CalibrationInputError('the board was found in %d of %d images; need at least 3'
                                    % (len(detected), len(views)))
    if image_circle is not None:
        centre = image_circle[:2]
    elif circles:
        centre = np.median(np.array(circles), axis=0)[:2]
    else:
        centre = None
    return calibrate_views(views, width, height, centre, n_k, families, folds, rejected)


def calibrate_views(views, width, height, centre=None, n_k=4,
                    families=('odd_polynomial_equidistant', 'double_sphere'),
                    folds=HOLDOUT_FOLDS, rejected=None):
    """
    Calibrate from BoardViews whose corners are found (status 'detected').

    ``centre``: principal-point start (default: the image centre); ``rejected``: reasons for
    views already dropped (kept in the result).
    """
    rejected = dict(rejected or {})
    detected = [i for i, v in enumerate(views) if v.status == 'detected']
    cx, cy = centre if centre is not None else ((width - 1) / 2.0, (height - 1) / 2.0)
    f0 = initial_focal_length([views[i] for i in detected], cx, cy, width, height)
    polynomial = OddPolynomialFamily(n_k)
    guess = OddPolynomialFamily(0).model([f0, cx, cy], width, height, math.pi * 0.75)
    used, poses = [], []
    for i in detected:
        pose = initial_pose(guess, views[i])
        if pose is None:
            rejected[views[i].name] = 'initial pose failed (board spans a half space?)'
        else:
            used.append(i)
            poses.append(np.concatenate(pose))
    if len(used) < 3:
        raise CalibrationInputError('only %d views give a board pose; need at least 3' % len(used))
    # Equidistant first (3 lens parameters), then the full polynomial from there.
    coarse = bundle(OddPolynomialFamily(0), [views[i] for i in used], np.array([f0, cx, cy]),
                    poses)
    lens = np.concatenate([coarse.lens, np.zeros(n_k)])
    fits = {}
    choices = ('detector', 'saddle') if all(views[i].saddle_points is not None for i in used) \
        else ('given',)
    for corners in choices:
        for i in used:
            views[i].use_corners(corners)
        fits[corners] = bundle(polynomial, [views[i] for i in used], lens, coarse.poses)
    corners = min(fits, key=lambda name: fits[name].rms)
    for i in used:
        views[i].use_corners(corners)
    fit = fits[corners]
    # Views rejected by their hold-out error, then the survivors refitted (twice at most). A
    # view alone on a part of the field has a high hold-out error and fits well when included:
    # it is kept; a view that is an outlier both held out and included is inconsistent data.
    for _ in range(2):
        holdout, _ = cross_validate(polynomial, [views[i] for i in used], fit, folds)
        holdout_limit = _outlier_limit(holdout)
        fit_limit = _outlier_limit(fit.per_view)
        bad = (holdout > holdout_limit) & (fit.per_view > fit_limit)
        if not np.any(bad) or len(used) - np.sum(bad) < 3:
            break
        for i, value, included in zip(np.array(used)[bad], holdout[bad], fit.per_view[bad]):
            rejected[views[i].name] = (
                'hold-out RMS %.3f px above %.3f px and RMS when included %.3f px above %.3f px '
                '(median + %g robust sigmas of the views, at least %g x the median)'
                % (value, holdout_limit, included, fit_limit, OUTLIER_SIGMAS, OUTLIER_RATIO))
        used = [i for i, b in zip(used, bad) if not b]
        fit = bundle(polynomial, [views[i] for i in used], fit.lens, fit.poses[~bad])
    # Candidates: the odd polynomial with 4, 3 and 2 coefficients (fewer extrapolate better
    # when the views cover little of the rim) and the other families; hold-out RMS decides.
    candidates = []
    for name in families:
        if name == polynomial.name:
            for count in range(n_k, max(n_k - 3, 1), -1):
                label = name if count == n_k else '%s (k1..k%d)' % (name, count)
                candidates.append((label, OddPolynomialFamily(count), fit.lens[:3 + count]))
        else:
            start_model = _build_model(polynomial, fit.lens, width, height,
                                       _max_incidence(polynomial, fit.lens, views, used, fit))
            candidates.append((name, FAMILIES[name],
                               FAMILIES[name].params_from_model(start_model)))
    results = {}
    for label, family, start in candidates:
        try:
            results[label] = _fit_family(family, views, used, start, fit.poses, folds)
        except (ValueError, np.linalg.LinAlgError):
            continue
    ranked = sorted(results, key=lambda n: results[n].holdout_rms *
                    (1.0 if results[n].family.name == polynomial.name else 1.0 + MODEL_MARGIN))
    chosen = None
    for name in ranked:
        result = results[name]
        limit = _max_incidence(result.family, result.fit.lens, views, used, result.fit)
        try:
            chosen = result, _build_model(result.family, result.fit.lens, width, height, limit)
            break
        except ValueError:
            continue
    if chosen is None:
        raise CalibrationInputError('no lens model maps the fitted field one to one')
    result, model = chosen
    names_used = [views[i].name for i in used]
    return CheckerboardCalibration(
        model, views, used, dict(zip(names_used, map(float, result.fit.per_view))),
        result.fit.rms, rejected,
        {n: (p[:3].tolist(), p[3:].tolist()) for n, p in zip(names_used, result.fit.poses)},
        model=result.family.name, holdout_rms_px=result.holdout_rms,
        per_view_holdout_rms=dict(zip(names_used, map(float, result.holdout_per_view))),
        families={n: {'rms_px': r.fit.rms, 'holdout_rms_px': r.holdout_rms}
                  for n, r in results.items()},
        parameter_std=dict(zip(result.family.parameter_names, map(float, result.fit.lens_std))),
        parameter_covariance=result.fit.lens_covariance, corners=corners)
