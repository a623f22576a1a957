"""
Checkerboard calibration for lenses beyond 180 degrees (the usual field workflow), no ROS.

Model: our FisheyeModel, r = f * omega * (1 + k1 w^2 + ... + k4 w^8) with omega = atan2(rho, z)
-- a generic radial polynomial in the incidence angle (Kannala-Brandt / OCamCalib style) that,
unlike cv2.fisheye, stays valid past 90 degrees because omega comes from atan2, not atan(r).

Steps
1. Corners: ``cv2.findChessboardCornersSB`` for the whole board; failing that,
   ``cv2.findChessboardCornersSBWithMeta`` with CALIB_CB_LARGER on a small sub-pattern, so boards
   cut by the image circle still give their visible inner-corner grid (any visible
   sub-grid of a checkerboard is itself a planar grid of known spacing; its offset on the board
   does not matter for calibration). Views where no board is found are recorded and skipped.
2. Initial lens: equidistant, filling the image circle. Initial board poses: corners unprojected
   to rays, turned so their mean ray is the z axis, then planar PnP (IPPE) on those pinhole
   coordinates.
3. Joint non-linear least squares over lens + all board poses (robust loss first), reject views
   whose RMS is far above the rest or whose pose failed, refit with a plain quadratic loss.
"""
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.optimize import least_squares

from omni_calib.fisheye_model import MAX_INCIDENCE_RAD, FisheyeModel
from omni_calib.lens_centre import CalibrationInputError, estimate_image_circle, to_gray
from omni_calib.model_fit import project_radial

DETECT_FLAGS = cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY | cv2.CALIB_CB_LARGER


@dataclass
class BoardView:
    name: str
    image_points: np.ndarray = None   # (n, 2) px
    object_points: np.ndarray = None  # (n, 3) m on the board plane
    grid: tuple = None                # detected inner-corner grid (rows, cols)
    status: str = 'not detected'


def detect_board(image, board, square, name='', min_pattern=(4, 3)):
    """Detect the visible inner-corner grid of a (cols, rows) board (a BoardView, or why not)."""
    view = BoardView(name)
    try:
        gray = to_gray(image)
    except CalibrationInputError as exc:
        view.status = str(exc)
        return view
    if gray.size == 0 or min(gray.shape[:2]) < 16:
        view.status = 'unreadable or empty image'
        return view
    try:
        # The whole board first (most reliable labelling); the visible sub-grid only if that fails.
        ok, corners = cv2.findChessboardCornersSB(gray, tuple(board),
                                                  flags=DETECT_FLAGS & ~cv2.CALIB_CB_LARGER)
        if ok and corners is not None:
            rows, cols = board[1], board[0]
        else:
            ok, corners, meta = cv2.findChessboardCornersSBWithMeta(
                gray, tuple(min_pattern), flags=DETECT_FLAGS)
            if not ok or corners is None or meta is None:
                view.status = 'board not found'
                return view
            rows, cols = meta.shape[:2]
    except cv2.error as exc:
        view.status = 'corner detector failed: %s' % str(exc).strip().splitlines()[-1][:80]
        return view
    if rows * cols != len(corners):
        view.status = 'inconsistent detection'
        return view
    # The visible grid can be transposed relative to the board; it must fit on the board.
    if max(rows, cols) > max(board) or min(rows, cols) > min(board):
        view.status = 'detected a %dx%d grid, larger than the %dx%d board' % (
            cols, rows, board[0], board[1])
        return view
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing='ij')
    view.object_points = np.stack(
        [c.ravel() * square, r.ravel() * square, np.zeros(rows * cols)], -1)
    view.image_points = corners.reshape(-1, 2).astype(float)
    view.grid = (int(rows), int(cols))
    view.status = 'detected'
    return view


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
    small = theta <= 1e-12
    rotation[small] = np.eye(3)
    return rotation


def _rotation_to_z(direction):
    """Rotation matrix R with R @ direction = +z."""
    z = direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z])


def initial_pose(model, view):
    """Board pose (rvec, tvec) from corners unprojected with ``model``; None when it fails."""
    rays = model.pixel_to_ray(view.image_points)
    turn = _rotation_to_z(rays.mean(axis=0))
    turned = rays @ turn.T
    if np.any(turned[:, 2] <= 0.05):
        return None
    normalised = (turned[:, :2] / turned[:, 2:3]).reshape(-1, 1, 2)
    ok, rvec, tvec = cv2.solvePnP(view.object_points.reshape(-1, 1, 3), normalised, np.eye(3),
                                  None,
                                  flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        return None
    rotation, _ = cv2.Rodrigues(rvec)
    rotation = turn.T @ rotation
    translation = turn.T @ tvec.ravel()
    if translation @ rays.mean(axis=0) <= 0:
        return None
    return cv2.Rodrigues(rotation)[0].ravel(), translation


@dataclass
class CheckerboardCalibration:
    camera_model: FisheyeModel
    views: list                        # all BoardViews, in input order
    used: list                         # indices of views in the final fit
    per_view_rms: dict                 # view name -> RMS px (final fit; NaN if rejected)
    rms_px: float
    rejected: dict = field(default_factory=dict)   # view name -> reason
    poses: dict = field(default_factory=dict)      # view name -> (rvec, tvec)

    def summary(self):
        return {'rms_px': self.rms_px, 'n_views': len(self.views), 'n_used': len(self.used),
                'per_view': [{'name': v.name, 'status': v.status,
                              'corners': 0 if v.image_points is None else int(len(v.image_points)),
                              'rms_px': self.per_view_rms.get(v.name, float('nan')),
                              'rejected': self.rejected.get(v.name, '')} for v in self.views],
                'camera_model': self.camera_model.to_dict()}


def _bundle(views, lens, poses, n_k, loss):
    counts = [len(v.image_points) for v in views]
    owner = np.repeat(np.arange(len(views)), counts)
    objects = np.concatenate([v.object_points for v in views])
    observed = np.concatenate([v.image_points for v in views])
    n_lens = 3 + n_k

    def residual(params):
        rotations = rodrigues_batch(params[n_lens:].reshape(-1, 6)[:, :3])
        translations = params[n_lens:].reshape(-1, 6)[:, 3:]
        cam = np.einsum('nij,nj->ni', rotations[owner], objects) + translations[owner]
        return (project_radial(params[:n_lens], cam) - observed).ravel()

    x0 = np.concatenate([lens, np.concatenate([np.concatenate(p) for p in poses])])
    # Each residual depends on the lens and on its own view's pose only.
    sparsity = np.zeros((2 * len(observed), len(x0)), dtype=np.uint8)
    sparsity[:, :n_lens] = 1
    rows = np.arange(2 * len(observed))
    for j in range(6):
        sparsity[rows, n_lens + 6 * np.repeat(owner, 2) + j] = 1
    result = least_squares(residual, x0, loss=loss, f_scale=0.5, jac_sparsity=sparsity,
                           x_scale='jac',
                           method='trf', max_nfev=200)
    errors = np.linalg.norm(result.fun.reshape(-1, 2), axis=1)
    per_view = np.sqrt(np.bincount(owner, errors ** 2) / np.bincount(owner))
    poses = [(p[:3], p[3:]) for p in result.x[n_lens:].reshape(-1, 6)]
    return result.x[:n_lens], poses, per_view, errors


def calibrate_checkerboard(images, board, square, names=None, n_k=4, image_circle=None,
                           max_view_rms_px=1.0, progress=None):
    """Calibrate from a sequence of images of a (cols, rows) inner-corner board, square metres."""
    images = list(images)
    names = list(names) if names is not None else ['view_%03d' % i for i in range(len(images))]
    views = []
    iterator = progress(list(zip(images, names))) if progress else zip(images, names)
    circles = []
    height = width = None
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
    detected = [i for i, v in enumerate(views) if v.status == 'detected']
    if len(detected) < 3:
        raise CalibrationInputError('the board was found in %d of %d images; need at least 3'
                                    % (len(detected), len(views)))
    if image_circle is None:
        image_circle = np.median(np.array(circles), axis=0)
    cx, cy, radius = image_circle
    lens = np.zeros(3 + n_k)
    lens[:3] = [radius / MAX_INCIDENCE_RAD, cx, cy]
    rejected = {}
    guess = FisheyeModel(lens[0], cx, cy, width=width, height=height)
    used, poses = [], []
    for i in detected:
        pose = initial_pose(guess, views[i])
        if pose is None:
            rejected[views[i].name] = 'initial pose failed'
        else:
            used.append(i)
            poses.append(pose)
    # Robust pass, drop views that do not fit, then a plain least-squares pass.
    lens, poses, per_view, _ = _bundle([views[i] for i in used], lens, poses, n_k, 'soft_l1')
    limit = max(max_view_rms_px, 4.0 * np.median(per_view))
    keep = per_view <= limit
    for i, ok, value in zip(used, keep, per_view):
        if not ok:
            rejected[views[i].name] = 'view RMS %.2f px above %.2f px' % (value, limit)
    used = [i for i, ok in zip(used, keep) if ok]
    poses = [p for p, ok in zip(poses, keep) if ok]
    if len(used) < 3:
        raise CalibrationInputError('only %d views fit consistently; need at least 3' % len(used))
    lens, poses, per_view, errors = _bundle([views[i] for i in used], lens, poses, n_k, 'linear')
    model = FisheyeModel(lens[0], lens[1], lens[2], k=lens[3:], width=width, height=height)
    per_view_rms = {views[i].name: float(r) for i, r in zip(used, per_view)}
    return CheckerboardCalibration(model, views, used, per_view_rms,
                                   float(np.sqrt(np.mean(errors ** 2))),
                                   rejected, {views[i].name: (p[0].tolist(), p[1].tolist())
                                              for i, p in zip(used, poses)})
