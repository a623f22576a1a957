"""SVR mapping, OpenCV / equidistant comparison and the radius->angle model against exact truth."""
import math

import numpy as np

from omni_calib.grid_points import detect_grid_points
from omni_calib.model_fit import angle_errors_deg
from omni_calib.targets import ideal_equidistant


def test_grid_crossings_found_accurately(grid_image, true_lens):
    image, truth = grid_image
    detection = detect_grid_points(image)
    assert len(detection['ids']) > 0.95 * len(truth['image_points'])
    error = np.linalg.norm(true_lens.ray_to_pixel(detection['target_points'])
                           - detection['image_points'], axis=1)
    assert np.sqrt(np.mean(error ** 2)) < 0.12 and error.max() < 0.6


def test_lens_centre_in_pipeline(grid_calibration):
    centre = grid_calibration.lens_centre.centre
    assert np.linalg.norm(centre - [403.7, 396.2]) < 0.3
    model = grid_calibration.camera_model
    assert np.hypot(model.cx - 403.7, model.cy - 396.2) < 0.3


def test_svr_holdout_meets_target_and_matches_opencv(grid_calibration):
    table = grid_calibration.comparison
    svr, opencv, equidistant = table['svr'], table['opencv_fisheye'], table['equidistant']
    assert svr['holdout_rms_px'] <= 0.2
    assert svr['inverse_holdout_rms_px'] <= 0.2
    assert svr['coverage'] == 1.0
    # OpenCV's model cannot map the crossings at or past 90 degrees; on the ones it can map the
    # SVR is no worse (both sit at the corner detector's noise floor).
    assert opencv['coverage'] < 1.0 and math.isnan(opencv['holdout_rms_px'])
    assert svr['holdout_rms_below_89deg_px'] <= opencv['holdout_rms_below_89deg_px']
    assert equidistant['holdout_rms_px'] > 5 * svr['holdout_rms_px']
    assert table['max_incidence_deg'] > 90.0


def test_holdout_against_the_exact_truth(grid_calibration):
    """
    Exact projections in, the truth's exact ideal points out: the mappings' own error.

    The detected hold-out (0.07 px noise floor) cannot resolve it.
    """
    table = grid_calibration.comparison
    svr, opencv, radial = table['svr'], table['opencv_fisheye'], table['radial_polynomial']
    assert svr['exact_rms_px'] <= 0.02 and svr['exact_rms_below_89deg_px'] <= 0.02
    assert radial['exact_rms_px'] <= 0.02
    assert math.isnan(opencv['exact_rms_px']) and opencv['exact_rms_below_89deg_px'] <= 0.02
    assert table['equidistant']['exact_rms_px'] > 1.0
    # The SVR learns the radial model's residual and stays close to it on exact inputs.
    assert abs(svr['exact_rms_px'] - radial['exact_rms_px']) <= 0.005
    assert np.isfinite(grid_calibration.points['exact_errors']['svr']).all()


def test_svr_against_exact_truth_over_the_field(grid_calibration, true_lens):
    svr = grid_calibration.svr
    rng = np.random.default_rng(1)
    omega = np.radians(rng.uniform(0, 90.5, 3000))
    phi = rng.uniform(-math.pi, math.pi, 3000)
    rays = np.stack([np.sin(omega) * np.cos(phi), np.sin(omega) * np.sin(phi), np.cos(omega)], -1)
    pixels = true_lens.ray_to_pixel(rays)
    ideal = ideal_equidistant(rays, svr.f_ideal, svr.centre)
    forward = np.linalg.norm(svr.to_ideal(pixels) - ideal, axis=1)
    inverse = np.linalg.norm(svr.to_fisheye(ideal) - pixels, axis=1)
    assert np.sqrt(np.mean(forward ** 2)) < 0.1 and np.sqrt(np.mean(inverse ** 2)) < 0.1


def test_angle_model_error_across_the_full_field(grid_calibration, true_lens):
    errors, incidence = angle_errors_deg(grid_calibration.camera_model, true_lens, n=20000)
    assert incidence.max() > 92.0                       # the whole 185 degrees was checked
    assert errors.max() <= 0.05
    # Past 90 degrees the model still holds (OpenCV's cannot be evaluated there at all).
    assert errors[incidence > 90].max() <= 0.05
