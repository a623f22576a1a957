"""
Checkerboard calibration on a hard rendered set, side by side with cv2.fisheye.calibrate.

The set (omni_sim.lens_lab): 748x480 px, squares of 10-25 px, defocus blur, JPEG 75,
vignetting, strong noise, boards past 90 degrees and cut by the border, rendered through a
Scaramuzza polynomial lens (a family we do not fit). Ten views keep it short; the full sets run
in ``make bench-calib``.
"""
import numpy as np
import pytest

from omni_lab.calibration_bench import compare


@pytest.fixture(scope='module')
def hard_set():
    from omni_sim.lens_lab.hard_checkerboards import HARD_SETS, render_set
    images, truths, lens = render_set('small_748x480', n_views=10, supersample=2)
    spec = HARD_SETS['small_748x480']
    return images, truths, lens, spec['board'], spec['square']


def test_true_lens_is_another_family(hard_set):
    _, truths, lens, _, _ = hard_set
    assert lens.to_dict()['model'] == 'scaramuzza'
    assert max(max(t['corner_incidence_deg']) for t in truths) > 95.0
    assert any(0 < t['visible_fraction'] < 1 for t in truths)


def test_ours_at_least_as_good_as_opencv_and_close_to_truth(hard_set):
    images, truths, lens, board, square = hard_set
    # OpenCV's best of fewer candidates here (the benchmark tries them all).
    entry = compare('small_748x480', images, board, square, truths, lens, windows=(5, 7, 'sb'),
                    focal_fractions=(None, 0.3))
    ours, opencv = entry['ours'], entry['opencv']
    assert ours['corner_truth_rms_px'] <= 0.1
    assert not opencv.get('failed') and entry['common_views'] >= 6
    # On the views both could use (ours also takes partial boards and boards past 90 degrees).
    assert ours['holdout_common_rms_px'] <= opencv['holdout_common_rms_px']
    assert ours['views_used'] >= opencv['views_used']
    # Every dropped view has its reason.
    assert all(isinstance(r, str) and r for r in ours['dropped_views'].values())
    assert np.isfinite(ours['ray_truth_rms_px'])


def test_a_views_corners_do_not_depend_on_what_ran_before(hard_set):
    # OpenCV's SB detector draws from its process-wide RNG (seen: a partial board's corners
    # changed after other detections in the same process); a view's corners must not
    import cv2
    from omni_calib.board_corners import detect_board
    images, _, _, board, square = hard_set
    for image in images:
        first = detect_board(image, board, square)
        for seed in (1, 12345):
            cv2.setRNGSeed(seed)
            again = detect_board(image, board, square)
            assert (again.status, again.grid) == (first.status, first.grid)
            if first.indices is not None:
                np.testing.assert_array_equal(again.indices, first.indices)
                np.testing.assert_array_equal(again.saddle_points, first.saddle_points)
