"""Checkerboard calibration on rendered views (past 90 degrees, partial, JPEG, missed boards)."""
import numpy as np
import pytest

from omni_calib.checkerboard import calibrate_checkerboard, detect_board, rodrigues_batch
from omni_calib.lens_centre import CalibrationInputError
from omni_calib.model_fit import angle_errors_deg


@pytest.fixture(scope='module')
def views(true_lens):
    from omni_sim.calibration_scenes import render_checkerboard_views
    return render_checkerboard_views(true_lens, board=(9, 6), square=0.04, n_views=20, seed=0)


def test_calibration_meets_the_reprojection_target(views, true_lens):
    images = [image for image, _ in views]
    blank = np.full((800, 800, 3), 120, np.uint8)          # a frame where the board is missed
    result = calibrate_checkerboard(images + [blank, np.zeros((0, 0), np.uint8)], (9, 6), 0.04)
    assert result.rms_px <= 0.15
    assert len(result.used) >= 14
    assert result.views[-2].status == 'board not found'
    assert result.views[-1].status == 'unreadable or empty image'
    summary = result.summary()
    assert summary['rms_px'] == result.rms_px and len(summary['per_view']) == 22
    # Partly visible boards (cut by the image circle) contribute their visible grid.
    used_partial = [i for i in result.used if views[i][1]['visible_fraction'] < 1.0]
    assert used_partial
    model = result.camera_model
    assert np.hypot(model.cx - true_lens.cx, model.cy - true_lens.cy) < 1.0
    errors, incidence = angle_errors_deg(model, true_lens, n=5000)
    assert np.percentile(errors[incidence < 85], 95) < 0.5
    # Recovered board poses agree with the truth for the full views.
    for i in result.used:
        truth = views[i][1]
        rows, cols = result.views[i].grid
        if rows * cols != 54:
            continue
        rvec, tvec = result.poses[result.views[i].name]
        # The detected grid's own centre (its labelling may be transposed or mirrored).
        centre_fit = (rodrigues_batch(np.array([rvec]))[0]
                      @ np.array([(cols - 1) * 0.02, (rows - 1) * 0.02, 0]) + tvec)
        centre_true = (rodrigues_batch(np.array([truth['rvec']]))[0] @ np.array([0.16, 0.1, 0])
                       + truth['tvec'])
        assert np.linalg.norm(np.array(centre_fit) - centre_true) < 0.01


def test_jpeg_views_still_calibrate(true_lens):
    from omni_sim.calibration_scenes import render_checkerboard_views
    views = render_checkerboard_views(true_lens, n_views=12, seed=3,
                                      supersample=2, jpeg_quality=85)
    result = calibrate_checkerboard([v[0] for v in views], (9, 6), 0.04)
    assert result.rms_px < 0.25


def test_too_few_boards_is_a_clear_error():
    blank = np.full((800, 800, 3), 120, np.uint8)
    with pytest.raises(CalibrationInputError, match='found in 0 of 2 images'):
        calibrate_checkerboard([blank, blank], (9, 6), 0.04)
    view = detect_board(blank, (9, 6), 0.04, 'x')
    assert view.status == 'board not found' and view.image_points is None
