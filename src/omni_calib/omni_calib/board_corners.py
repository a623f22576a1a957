"""
Checkerboard inner corners that hold on real fisheye photos (no ROS).

1. Find the grid: ``cv2.findChessboardCornersSB`` for the whole board; failing that, the visible
   sub-grid (``findChessboardCornersSBWithMeta`` with CALIB_CB_LARGER), for boards cut by the
   image circle or the image border. A sub-grid's corners are indexed by their lattice position
   in the visible grid (its offset on the printed board is unknown without markers and does not
   matter: every view has its own pose).
2. A consistent order across views: the grid is turned so the first inner square is dark; on a
   board whose squares make both orientations look alike, so the first corner is the one nearer
   the image's top left.
3. Saddle-point refinement: a weighted quadratic fit to the smoothed image around each corner,
   re-centred until it converges, in a window that follows the local square size (squares shrink
   to a few pixels near a fisheye's rim). Each corner gets a quality score, the saddle's
   contrast over the fit residual; corners where the saddle fit fails keep the detector's
   position with quality 0 and are dropped (no X-junction there, e.g. a corner the detector
   extrapolated past the image circle). The calibration keeps whichever corner set fits better.
4. Check the indexing: every corner must sit where its lattice neighbours put it (a local
   homography of its neighbours predicts it within a fraction of the local square size). A grid
   that fails is dropped with the reason, never kept with a wrong index.
"""
from dataclasses import dataclass

import cv2
import numpy as np

from omni_calib.lens_centre import CalibrationInputError, to_gray

DETECT_FLAGS = cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY | cv2.CALIB_CB_LARGER
# A corner may sit this far (in local square sizes) from where its neighbours put it.
LATTICE_TOLERANCE = 0.2
MIN_WINDOW, MAX_WINDOW = 2, 12      # saddle-fit half window, px
WINDOW_PER_SQUARE = 0.35            # half window as a fraction of the local square size
SMOOTHING_SIGMA = 0.8               # px, before the quadratic fit
MIN_CORNERS = 8                     # fewer corners cannot pin a board pose


@dataclass
class BoardView:
    """One image's board: corners (px), board coordinates (m), lattice indices and scores."""

    name: str
    image_points: np.ndarray = None     # (n, 2) px, the set the calibration uses
    object_points: np.ndarray = None    # (n, 3) m on the board plane
    grid: tuple = None                  # detected inner-corner grid (rows, cols)
    status: str = 'not detected'
    indices: np.ndarray = None          # (n, 2) lattice (row, col) of each corner
    detector_points: np.ndarray = None  # (n, 2) px from findChessboardCornersSB
    saddle_points: np.ndarray = None    # (n, 2) px after saddle-point refinement
    quality: np.ndarray = None          # (n,) saddle contrast / fit residual; 0 = fit failed
    partial: bool = False               # True: a visible sub-grid of the board

    def use_corners(self, which):
        """Select 'detector' or 'saddle' corners as ``image_points`` (kept if there are none)."""
        points = self.saddle_points if which == 'saddle' else self.detector_points
        if points is not None:
            self.image_points = points


def _find_grid(gray, board, min_pattern):
    """(corners (rows*cols, 2), rows, cols, partial) or a status string."""
    # findChessboardCornersSB draws from OpenCV's process-wide RNG: without a reset a view's
    # corners depended on every detection run before it in the process (seed 0 is the RNG's
    # start state, so the first detection of a process is unchanged).
    cv2.setRNGSeed(0)
    try:
        # The quick search first, the exhaustive one when it fails.
        for flags in (cv2.CALIB_CB_ACCURACY, DETECT_FLAGS & ~cv2.CALIB_CB_LARGER):
            ok, corners = cv2.findChessboardCornersSB(gray, tuple(board), flags=flags)
            if ok and corners is not None:
                return corners.reshape(-1, 2).astype(float), board[1], board[0], False
        ok, corners, meta = cv2.findChessboardCornersSBWithMeta(gray, tuple(min_pattern),
                                                                flags=DETECT_FLAGS)
    except cv2.error as exc:
        return 'corner detector failed: %s' % str(exc).strip().splitlines()[-1][:80]
    if not ok or corners is None or meta is None:
        return 'board not found'
    rows, cols = meta.shape[:2]
    if rows * cols != len(corners):
        return 'inconsistent detection'
    if max(rows, cols) > max(board) or min(rows, cols) > min(board):
        return 'detected a %dx%d grid, larger than the %dx%d board' % (cols, rows, *board)
    partial = (rows, cols) != (board[1], board[0])
    return corners.reshape(-1, 2).astype(float), rows, cols, partial


def local_square_size(grid_points):
    """(rows, cols, 2) corners -> (rows, cols) median distance to the lattice neighbours, px."""
    distances = []
    for axis in (0, 1):
        step = np.linalg.norm(np.diff(grid_points, axis=axis), axis=-1)
        pad = [(0, 0), (0, 0)]
        pad[axis] = (1, 0)
        before = np.pad(step, pad, constant_values=np.nan)
        pad[axis] = (0, 1)
        after = np.pad(step, pad, constant_values=np.nan)
        distances += [before, after]
    return np.nanmedian(np.stack(distances), axis=0)


def lattice_errors(grid_points):
    """
    Measure how far each corner sits from where its lattice neighbours put it.

    Returns (rows, cols) distances in local square sizes (0 on a perfect lattice): a homography
    of the other eight corners of the 3x3 block around it (shifted inwards at the grid's edge)
    predicts it; perspective is thus allowed for, a corner a square off its place is not.
    """
    rows, cols = grid_points.shape[:2]
    worst = np.zeros((rows, cols))
    if rows < 3 or cols < 3:
        return worst
    size = local_square_size(grid_points)
    block_r, block_c = np.meshgrid(np.arange(3), np.arange(3), indexing='ij')
    for r in range(rows):
        for c in range(cols):
            r0, c0 = min(max(r - 1, 0), rows - 3), min(max(c - 1, 0), cols - 3)
            lattice = np.stack([block_c.ravel() + c0, block_r.ravel() + r0], -1).astype(float)
            others = ~((lattice[:, 0] == c) & (lattice[:, 1] == r))
            pixels = grid_points[r0:r0 + 3, c0:c0 + 3].reshape(-1, 2)
            homography, _ = cv2.findHomography(lattice[others], pixels[others], 0)
            if homography is None:
                worst[r, c] = np.inf
                continue
            predicted = cv2.perspectiveTransform(np.array([[[c, r]]], float), homography)
            worst[r, c] = np.linalg.norm(predicted.ravel() - grid_points[r, c]) / size[r, c]
    return worst


def _first_square_is_dark(gray, grid_points):
    """Mean intensity inside the first inner square vs the one next to it: True if darker."""
    def centre(r, c):
        return grid_points[r:r + 2, c:c + 2].reshape(-1, 2).mean(axis=0)
    patches = [cv2.getRectSubPix(gray, (3, 3), tuple(map(float, centre(r, c)))).mean()
               for r, c in ((0, 0), (0, 1))]
    return patches[0] < patches[1]


def orient_grid(gray, grid_points):
    """
    Turn a (rows, cols, 2) grid so the first inner square is dark, when that decides it.

    A 180-degree turn maps the first square onto the last; it changes the colour there only if
    rows + cols (in squares) is odd, i.e. inner rows + cols is odd. Otherwise nothing on the
    board tells the two orders apart, and the first corner is the one nearer the image's top
    left (u + v smaller), so views of the same board get the same order.
    """
    rows, cols = grid_points.shape[:2]
    if rows >= 2 and cols >= 3 and (rows + cols) % 2 == 1:
        keep = _first_square_is_dark(gray, grid_points)
    else:
        keep = grid_points[0, 0].sum() <= grid_points[-1, -1].sum()
    return grid_points if keep else grid_points[::-1, ::-1]


def _quadratic_design(half):
    offsets = np.arange(-half, half + 1, dtype=float)
    y, x = np.meshgrid(offsets, offsets, indexing='ij')
    x, y = x.ravel(), y.ravel()
    sigma = max(1.0, 0.6 * half)
    weights = np.exp(-0.5 * (x * x + y * y) / sigma ** 2)
    design = np.stack([x * x, x * y, y * y, x, y, np.ones_like(x)], axis=-1)
    return design, weights


def saddle_refine(smoothed, points, half_windows, iterations=6):
    """Saddle points of ``smoothed`` (float32) near ``points``. Returns (points, quality)."""
    refined = np.array(points, dtype=float)
    quality = np.zeros(len(refined))
    designs = {}
    for i, (start, half) in enumerate(zip(points, half_windows)):
        half = int(half)
        if half not in designs:
            designs[half] = _quadratic_design(half)
        design, weights = designs[half]
        weighted = design * weights[:, None]
        centre = np.array(start, dtype=float)
        ok = False
        for _ in range(iterations):
            patch = cv2.getRectSubPix(smoothed, (2 * half + 1, 2 * half + 1),
                                      (float(centre[0]), float(centre[1]))).ravel()
            coefficients, *_ = np.linalg.lstsq(weighted, patch * weights, rcond=None)
            a, b, c, d, e, _ = coefficients
            hessian = np.array([[2 * a, b], [b, 2 * c]])
            determinant = np.linalg.det(hessian)
            if determinant >= 0:        # not a saddle: no X-junction here
                ok = False
                break
            step = -np.linalg.solve(hessian, [d, e])
            centre = centre + np.clip(step, -1.0, 1.0)
            ok = True
            if np.hypot(*step) < 0.005:
                break
        if not ok or np.hypot(*(centre - start)) > 0.5 * half:
            continue
        residual = patch - design @ coefficients
        noise = np.sqrt(np.average(residual ** 2, weights=weights)) + 1e-3
        refined[i] = centre
        quality[i] = np.sqrt(-determinant) * half * half / noise
    return refined, quality


def detect_board(image, board, square, name='', min_pattern=(4, 3)):
    """Find the visible inner-corner grid of a (cols, rows) board (a BoardView; status why not)."""
    view = BoardView(name)
    try:
        gray = to_gray(image)
    except CalibrationInputError as exc:
        view.status = str(exc)
        return view
    if gray.size == 0 or min(gray.shape[:2]) < 16:
        view.status = 'unreadable or empty image'
        return view
    found = _find_grid(gray, board, min_pattern)
    if isinstance(found, str):
        view.status = found
        return view
    corners, rows, cols, partial = found
    grid_points = orient_grid(gray, corners.reshape(rows, cols, 2))
    sizes = local_square_size(grid_points).ravel()
    half_windows = np.clip(np.floor(WINDOW_PER_SQUARE * sizes), MIN_WINDOW, MAX_WINDOW)
    smoothed = cv2.GaussianBlur(gray.astype(np.float32), (0, 0), SMOOTHING_SIGMA)
    detector_points = grid_points.reshape(-1, 2)
    saddle_points, quality = saddle_refine(smoothed, detector_points, half_windows)
    worst = float(np.max(lattice_errors(saddle_points.reshape(rows, cols, 2))))
    if not worst <= LATTICE_TOLERANCE:
        view.status = ('corner grid inconsistent (a corner %.2f squares off its lattice place); '
                       'dropped rather than mislabelled' % worst)
        return view
    # No saddle where the detector put a corner (e.g. extrapolated past the image circle): the
    # corner is not in the image; drop it, keep the others with their lattice indices.
    keep = quality > 0
    if np.sum(keep) < MIN_CORNERS:
        view.status = 'only %d of %d corners are X-junctions' % (np.sum(keep), rows * cols)
        return view
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing='ij')
    view.indices = np.stack([r.ravel(), c.ravel()], -1)[keep]
    view.object_points = np.stack([c.ravel() * square, r.ravel() * square,
                                   np.zeros(rows * cols)], -1)[keep]
    view.detector_points = detector_points[keep]
    view.saddle_points = saddle_points[keep]
    view.quality = quality[keep]
    view.image_points = view.detector_points
    view.grid = (int(rows), int(cols))
    view.partial = bool(partial)
    view.status = 'detected'
    return view
