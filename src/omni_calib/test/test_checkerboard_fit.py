"""
Checkerboard fitting on synthetic projected corners (no images).

Model families, model choice by hold-out error, focal-free initialisation past 90 degrees, view
rejection, standard deviations; the double-sphere model itself; corner detection on a drawn
board (indices, order, partial).
"""
import math

import cv2
import numpy as np
import pytest

from omni_calib.board_corners import BoardView, detect_board, lattice_errors
from omni_calib.calibration_file import CalibrationFileError, load_camera_model, save_calibration
from omni_calib.checkerboard import calibrate_views, rodrigues_batch
from omni_calib.double_sphere import DoubleSphereModel
from omni_calib.fisheye_model import FisheyeModel

BOARD, SQUARE = (8, 6), 0.03
DOUBLE_SPHERE_TRUTH = DoubleSphereModel(190.0, 190.4, 372.0, 243.0, -0.18, 0.59, 748, 480,
                                        math.radians(100.0))
POLYNOMIAL_TRUTH = FisheyeModel(160.0, 376.0, 238.0, k=(-0.03, 0.004), width=748, height=480,
                                max_incidence=math.radians(100.0))


def _views(lens, n_views=12, noise=0.05, seed=0, max_centre_deg=80.0):
    """Boards all around the lens, corners projected by ``lens`` plus seeded noise."""
    rng = np.random.default_rng(seed)
    cols, rows = BOARD
    c, r = np.meshgrid(np.arange(cols), np.arange(rows))
    objects = np.stack([c.ravel() * SQUARE, r.ravel() * SQUARE, np.zeros(c.size)], -1)
    views, truths = [], []
    while len(views) < n_views:
        omega = math.radians(rng.uniform(0, max_centre_deg))
        phi = rng.uniform(-math.pi, math.pi)
        direction = np.array([math.sin(omega) * math.cos(phi), math.sin(omega) * math.sin(phi),
                              math.cos(omega)])
        rvec = rng.normal(size=3) * 0.3
        rotation = rodrigues_batch(rvec[None])[0]
        # Face the board to the lens (its normal opposite the viewing direction), then tilt.
        turn = _align(rotation[:, 2], -direction)
        rotation = turn @ rotation
        centre = direction * rng.uniform(0.25, 0.45)
        tvec = centre - rotation @ objects.mean(axis=0)
        cam = objects @ rotation.T + tvec
        incidence = np.arctan2(np.hypot(cam[:, 0], cam[:, 1]), cam[:, 2])
        pixels = lens.ray_to_pixel(cam)
        inside = (incidence < math.radians(97.0)) & (pixels[:, 0] > 1) & \
            (pixels[:, 1] > 1) & (pixels[:, 0] < lens.width - 2) & (pixels[:, 1] < lens.height - 2)
        if inside.sum() < 20:
            continue
        view = BoardView('view_%02d' % len(views), status='detected')
        view.object_points = objects[inside]
        view.image_points = pixels[inside] + rng.normal(0, noise, (inside.sum(), 2))
        views.append(view)
        truths.append((pixels[inside], incidence[inside]))
    return views, truths


def _align(a, b):
    """Rotation turning unit vector a onto unit vector b."""
    v = np.cross(a, b)
    c = float(a @ b)
    skew = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + skew + skew @ skew / (1 + c)


def _ray_error_px(model, truth, views, max_deg=90.0):
    """
    Compute the RMS pixel error of the fitted lens on true rays the boards covered.

    Rays up to max_deg within 2 squares of a corner: the calibration cannot know the lens where
    no board was.
    """
    omega, phi = np.meshgrid(np.radians(np.linspace(1, max_deg, 60)), np.linspace(0, 6.28, 90))
    rays = np.stack([np.sin(omega) * np.cos(phi), np.sin(omega) * np.sin(phi), np.cos(omega)],
                    -1).reshape(-1, 3)
    pixels = truth.ray_to_pixel(rays)
    corners = np.concatenate([v.image_points for v in views])
    nearest = np.min(np.linalg.norm(pixels[:, None] - corners[None], axis=-1), axis=1)
    covered = nearest < 2 * 40.0
    errors = model.ray_to_pixel(rays[covered]) - pixels[covered]
    return float(np.sqrt(np.mean(np.sum(errors ** 2, axis=1))))


def _corner_truth_rms(result, views, truths):
    """Compare the fitted boards (lens + pose) with the noise-free corners, px RMS."""
    errors = []
    for view, (true_pixels, _) in zip(views, truths):
        rvec, tvec = result.poses[view.name]
        cam = view.object_points @ rodrigues_batch(np.array([rvec]))[0].T + np.array(tvec)
        errors.append(result.camera_model.ray_to_pixel(cam) - true_pixels)
    return float(np.sqrt(np.mean(np.sum(np.concatenate(errors) ** 2, axis=1))))


def test_double_sphere_round_trip_past_90_degrees():
    omega = np.radians(np.linspace(0, 100, 50))
    rays = np.stack([np.sin(omega) * 0.6, np.sin(omega) * 0.8, np.cos(omega)], -1)
    back = DOUBLE_SPHERE_TRUTH.pixel_to_ray(DOUBLE_SPHERE_TRUTH.ray_to_pixel(rays))
    assert np.max(np.abs(back - rays)) < 1e-9
    radius = DOUBLE_SPHERE_TRUTH.radius_from_incidence(omega)
    assert np.all(np.diff(radius) > 0)
    assert np.allclose(DOUBLE_SPHERE_TRUTH.incidence_from_radius(radius), omega, atol=1e-9)
    copy = DoubleSphereModel.from_dict(DOUBLE_SPHERE_TRUTH.to_dict())
    assert copy.to_dict() == DOUBLE_SPHERE_TRUTH.to_dict()
    with pytest.raises(ValueError):
        DoubleSphereModel(190, 190, 372, 243, 0.0, 1.5)


def test_calibration_file_holds_either_model(tmp_path):
    for model in (DOUBLE_SPHERE_TRUTH, POLYNOMIAL_TRUTH):
        path = str(tmp_path / ('%s.yaml' % model.to_dict()['model']))
        save_calibration(path, model)
        loaded = load_camera_model(path)
        assert type(loaded) is type(model) and loaded.to_dict() == model.to_dict()
    path = tmp_path / 'double_sphere.yaml'
    path.write_text(path.read_text().replace('alpha: 0.59', 'alpha: 1.4'))
    with pytest.raises(CalibrationFileError, match=r'alpha = 1.4 is outside'):
        load_camera_model(str(path))


@pytest.mark.parametrize('truth, family', [(DOUBLE_SPHERE_TRUTH, 'double_sphere'),
                                           (POLYNOMIAL_TRUTH, 'odd_polynomial_equidistant')])
def test_model_chosen_by_holdout_and_true_lens_recovered(truth, family):
    views, truths = _views(truth, seed=1)
    # Corners reach past 90 degrees: OpenCV's default initialisation cannot take these views.
    result = calibrate_views(views, truth.width, truth.height)
    assert result.model == family
    assert {'double_sphere', 'odd_polynomial_equidistant'} <= set(result.families)
    assert result.holdout_rms_px <= 0.1 and result.rms_px <= 0.08
    assert _corner_truth_rms(result, views, truths) < 0.03
    assert _ray_error_px(result.camera_model, truth, views) < 0.3
    assert all(np.isfinite(list(result.parameter_std.values())))
    assert not result.rejected


def test_initialisation_needs_no_focal_guess_past_90_degrees():
    views, truths = _views(DOUBLE_SPHERE_TRUTH, seed=2, max_centre_deg=88.0)
    assert max(np.degrees(inc).max() for _, inc in truths) > 92.0
    objects = [v.object_points.reshape(1, -1, 3) for v in views]
    points = [v.image_points.reshape(1, -1, 2) for v in views]
    with pytest.raises(cv2.error):
        cv2.fisheye.calibrate(objects, points, (748, 480), np.eye(3), np.zeros(4),
                              flags=cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC |
                              cv2.fisheye.CALIB_CHECK_COND | cv2.fisheye.CALIB_FIX_SKEW)
    result = calibrate_views(views, 748, 480, families=('double_sphere',))
    assert _corner_truth_rms(result, views, truths) < 0.03
    # The standard deviations describe the actual error (within 5 sigma).
    for name, std in result.parameter_std.items():
        error = getattr(result.camera_model, name) - getattr(DOUBLE_SPHERE_TRUTH, name)
        assert abs(error) < 5 * std + 1e-9, name


def test_mislabelled_view_dropped_with_its_holdout_reason():
    views, _ = _views(POLYNOMIAL_TRUTH, seed=3)
    bad = views[4]
    # Eight corners 3 px off: the view cannot fit the lens the other views agree on.
    bad.image_points = bad.image_points.copy()
    bad.image_points[:8] += 3.0
    result = calibrate_views(views, 748, 480)
    assert list(result.rejected) == [bad.name]
    assert 'hold-out RMS' in result.rejected[bad.name]
    assert result.rms_px < 0.08


def test_robust_loss_keeps_scattered_bad_corners_from_bending_the_lens():
    """Issue 12.3: one corner per view 2 px off (a glint) neither drops views nor bends the fit."""
    views, truths = _views(POLYNOMIAL_TRUTH, seed=5)
    rng = np.random.default_rng(1)
    for view in views:
        view.image_points = view.image_points.copy()
        view.image_points[rng.integers(len(view.image_points))] += rng.normal(0, 1.5, 2)
    result = calibrate_views(views, 748, 480, families=('odd_polynomial_equidistant',))
    assert not result.rejected
    # 0.019 px (0.018 without the bad corners); plain least squares: 0.068 px
    assert _corner_truth_rms(result, views, truths) < 0.03


def _drawn_board(rotate=False, crop=None, inner=BOARD):
    """Draw a board of (cols, rows) inner corners by a homography; return it and each corner."""
    cols, rows = inner
    squares = np.kron((np.indices((rows + 1, cols + 1)).sum(axis=0) % 2), np.ones((40, 40)))
    board = np.pad(np.where(squares > 0, 230, 30).astype(np.uint8), 40, constant_values=230)
    source = np.float32([[0, 0], [board.shape[1], 0], [board.shape[1], board.shape[0]],
                         [0, board.shape[0]]])
    target = np.float32([[90, 70], [560, 110], [530, 420], [120, 380]])
    homography = cv2.getPerspectiveTransform(source, target)
    image = cv2.warpPerspective(board, homography, (640, 480), flags=cv2.INTER_AREA,
                                borderValue=120)
    image = cv2.GaussianBlur(image, (0, 0), 0.8)
    c, r = np.meshgrid(np.arange(1, cols + 1), np.arange(1, rows + 1))
    # Square edges lie between pixels: pixel centres are integers, so an edge is at k * 40 - 0.5.
    corners = np.stack([c * 40 + 39.5, r * 40 + 39.5], -1).reshape(-1, 1, 2).astype(float)
    truth = cv2.perspectiveTransform(corners, homography).reshape(rows, cols, 2)
    if rotate:
        image = image[::-1, ::-1].copy()
        truth = np.array([639, 479]) - truth
    if crop is not None:
        image[:, crop:] = 120
    return image, truth


def test_corners_indexed_ordered_and_refined_on_a_drawn_board():
    image, truth = _drawn_board()
    view = detect_board(image, BOARD, SQUARE)
    assert view.status == 'detected' and view.grid == (6, 8)
    expected = truth[view.indices[:, 0], view.indices[:, 1]]
    assert np.sqrt(np.mean(np.sum((view.saddle_points - expected) ** 2, axis=1))) < 0.05
    assert np.all(view.quality > 0)
    assert np.max(lattice_errors(truth)) < 0.05
    # A 9x6 board (its colours tell the ends apart) turned by 180 degrees keeps its order: the
    # same index is the same printed corner.
    for turned in (False, True):
        image, truth = _drawn_board(rotate=turned, inner=(9, 6))
        view = detect_board(image, (9, 6), SQUARE)
        assert np.allclose(view.saddle_points, truth[view.indices[:, 0], view.indices[:, 1]],
                           atol=0.1)


def test_partial_board_keeps_lattice_indices():
    image, truth = _drawn_board(crop=400)
    view = detect_board(image, BOARD, SQUARE)
    assert view.status == 'detected' and view.partial
    rows, cols = view.grid
    # Indices are relative to the visible grid: one integer offset maps every corner onto its
    # true board corner (never a corner on another's index).
    # (The visible grid may be transposed or turned relative to the board.)
    candidates = [truth, truth[::-1, ::-1], truth.transpose(1, 0, 2),
                  truth.transpose(1, 0, 2)[::-1, ::-1], truth[::-1], truth[:, ::-1]]
    found = [(k, dr, dc) for k, grid in enumerate(candidates)
             for dr in range(grid.shape[0] - rows + 1) for dc in range(grid.shape[1] - cols + 1)
             if np.allclose(view.saddle_points,
                            grid[view.indices[:, 0] + dr, view.indices[:, 1] + dc], atol=0.2)]
    assert len(found) == 1
