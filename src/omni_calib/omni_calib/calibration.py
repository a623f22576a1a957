"""
The cylinder + grid calibration pipeline (paper §2-§3 and the angle model of §4.3), no ROS.

From the cylinder image: the lens centre. From the grid-box image: the crossings, split into a
training and a hold-out set (seeded), then on the same training points
- our radius->incidence model (FisheyeModel with fitted f, centre, k1..k4; holds past 90 degrees),
- the SVR mapping fisheye <-> undistorted (both directions), learning the radial model's residual,
- OpenCV's cv2.fisheye model (only points below 90 degrees incidence can be used),
- the plain equidistant model r = f * omega,
and all four are scored on the hold-out points in the undistorted (ideal equidistant) image.

The hold-out inputs are *detected* crossings (~0.05 px noise per axis), which sets a floor of
~0.07 px under every model's score. Given the simulator's truth (exact projections and exact ideal
points of the same crossings), each model is also scored on the exact inputs against the exact
ideal points: the mapping's own error, without the detector's.
"""
import math
from dataclasses import dataclass, field

import numpy as np

from omni_calib.calibration_uncertainty import family_of, parameter_covariance
from omni_calib.fisheye_model import MAX_INCIDENCE_RAD
from omni_calib.grid_points import detect_grid_points
from omni_calib.lens_centre import estimate_lens_centre
from omni_calib.model_fit import (fit_equidistant, fit_fisheye_model, fit_opencv_fisheye,
                                  project_radial)
from omni_calib.svr_mapping import fit_svr_mapping
from omni_calib.targets import ideal_equidistant, incidence, rays_from_ideal


def rms(values):
    values = np.asarray(values, dtype=float)
    return float(np.sqrt(np.mean(values ** 2))) if values.size else float('nan')


@dataclass
class GridCalibration:
    camera_model: object            # FisheyeModel: the radius->incidence model
    svr: object                     # SvrMapping
    opencv: object                  # OpenCvFisheye
    equidistant: object             # FisheyeModel with k = 0
    lens_centre: object = None      # LensCentre or None
    points: dict = field(default_factory=dict)
    comparison: dict = field(default_factory=dict)
    parameter_covariance: object = None   # (7, 7) over camera_model's (f, cx, cy, k1..k4)


def _progress(progress, message):
    if progress is not None:
        progress(message)


def match_truth(target_points, truth, tolerance=1e-6):
    """
    Match detected target points to the rows of a grid truth.

    The truth has ``target_points``, ``image_points``, ``ideal_points``, ``ideal_reference`` as in
    the simulator's truth.yaml. Returns (exact pixels, exact ideal points, found mask, (f, cx, cy)
    of the truth's ideal reference).
    """
    from scipy.spatial import cKDTree
    truth_targets = np.asarray(truth['target_points'], dtype=float)
    distance, index = cKDTree(truth_targets).query(np.asarray(target_points, dtype=float))
    found = distance < tolerance
    index = np.where(found, index, 0)
    reference = truth['ideal_reference']
    return (np.asarray(truth['image_points'], float)[index],
            np.asarray(truth['ideal_points'], float)[index],
            found, (float(reference['f']), float(reference['cx']), float(reference['cy'])))


def calibrate_grid(grid_image, cylinder_image=None, rig=None, holdout_fraction=0.2, seed=0,
                   svr_grid=None, progress=None, truth=None):
    """
    Run the whole cylinder + grid calibration; ``progress(message)`` is called per step.

    ``truth``: optional grid truth (see ``match_truth``) for the extra exact-truth scores.
    """
    lens_centre = None
    centre_guess = None
    if cylinder_image is not None:
        _progress(progress, 'lens centre from the cylinder image')
        lens_centre = estimate_lens_centre(cylinder_image)
        centre_guess = lens_centre.centre
    _progress(progress, 'grid crossings')
    detection = detect_grid_points(grid_image, rig=rig, centre=centre_guess)
    pixels = detection['image_points']
    targets = detection['target_points']
    rays = targets / np.linalg.norm(targets, axis=1, keepdims=True)
    height, width = np.asarray(grid_image).shape[:2]

    rng = np.random.default_rng(seed)
    order = rng.permutation(len(pixels))
    n_holdout = max(1, int(round(holdout_fraction * len(pixels))))
    test, train = order[:n_holdout], order[n_holdout:]

    _progress(progress, 'radius->angle model')
    camera_model, _ = fit_fisheye_model(pixels[train], rays[train], n_k=4,
                                        initial=detection['guide_params'][:3], width=width,
                                        height=height, max_incidence=MAX_INCIDENCE_RAD)
    covariance = parameter_covariance(
        lambda params: (project_radial(params, rays[train]) - pixels[train]).ravel(),
        family_of(camera_model).params_from_model(camera_model))
    if lens_centre is not None:
        centre = lens_centre.centre
    else:
        centre = np.array([camera_model.cx, camera_model.cy])
    f_ideal = camera_model.f
    ideal = ideal_equidistant(rays, f_ideal, centre)

    _progress(progress, 'SVR mapping (cross-validated)')
    svr = fit_svr_mapping(pixels[train], ideal[train], f_ideal, centre,
                          scale=float(detection['circle'][2]), base=camera_model,
                          grid=svr_grid, seed=seed)
    _progress(progress, 'OpenCV fisheye and equidistant fits')
    opencv, _ = fit_opencv_fisheye(pixels[train], rays[train], f_ideal, centre)
    equidistant, _ = fit_equidistant(pixels[train], rays[train], width=width, height=height,
                                     initial=[f_ideal, centre[0], centre[1]])

    # Hold-out scores, in the undistorted image.
    omega_test = incidence(rays[test])
    below_90 = omega_test < math.radians(89.0)
    truth_ideal = ideal[test]
    to_ideal = {
        'svr': svr.to_ideal,
        'opencv_fisheye': lambda p: ideal_equidistant(opencv.pixel_to_ray(p), f_ideal, centre),
        'equidistant': lambda p: ideal_equidistant(equidistant.pixel_to_ray(p), f_ideal, centre),
        'radial_polynomial': lambda p: ideal_equidistant(camera_model.pixel_to_ray(p),
                                                         f_ideal, centre),
    }
    mappable = {name: np.ones(len(test), bool) for name in to_ideal}
    mappable['opencv_fisheye'] = below_90        # OpenCV's pinhole core: nothing at or past 90 deg

    def mapping_errors(name, inputs, expected, mask):
        err = np.full(len(test), np.nan)
        ok = mappable[name] & mask
        err[ok] = np.linalg.norm(to_ideal[name](inputs[ok]) - expected[ok], axis=1)
        return err
    errors = {name: mapping_errors(name, pixels[test], truth_ideal, np.ones(len(test), bool))
              for name in to_ideal}
    exact_errors = {}
    if truth is not None:
        exact_pixels, exact_ideal, found, (f_true, cx_true, cy_true) = match_truth(
            targets[test], truth)
        # Exact ideal points live in the truth's reference
        # (its f and centre): map through the rays.
        for name in to_ideal:
            err = np.full(len(test), np.nan)
            ok = mappable[name] & found
            predicted_rays = rays_from_ideal(to_ideal[name](exact_pixels[ok]), f_ideal, centre)
            err[ok] = np.linalg.norm(ideal_equidistant(predicted_rays, f_true, (cx_true, cy_true))
                                     - exact_ideal[ok], axis=1)
            exact_errors[name] = err
    inverse_errors = np.linalg.norm(svr.to_fisheye(truth_ideal) - pixels[test], axis=1)
    comparison = {}
    for name, err in errors.items():
        valid = np.isfinite(err)
        comparison[name] = {
            'holdout_rms_px': rms(err[valid]) if valid.all() else float('nan'),
            'holdout_rms_below_89deg_px': rms(err[below_90 & valid]),
            'holdout_max_px': float(np.nanmax(err)),
            'coverage': float(valid.mean()),
        }
        if name in exact_errors:
            exact = exact_errors[name]
            all_finite = np.isfinite(exact).all()
            comparison[name]['exact_rms_px'] = rms(exact) if all_finite else float('nan')
            comparison[name]['exact_rms_below_89deg_px'] = rms(
                exact[below_90 & np.isfinite(exact)])
    comparison['svr']['inverse_holdout_rms_px'] = rms(inverse_errors)
    comparison['n_points'] = int(len(pixels))
    comparison['n_holdout'] = int(len(test))
    comparison['max_incidence_deg'] = float(np.degrees(incidence(rays).max()))
    points = {'image_points': pixels, 'target_points': targets, 'train': train, 'test': test,
              'holdout_errors': errors, 'exact_errors': exact_errors}
    return GridCalibration(camera_model, svr, opencv, equidistant, lens_centre, points, comparison,
                           covariance)


def comparison_table(comparison):
    """Return the side-by-side hold-out table as text (exact-truth columns when scored)."""
    exact = 'exact_rms_px' in comparison['svr']
    header = '%-20s %12s %14s %10s %9s' % ('model', 'holdout RMS', 'RMS (<89 deg)',
                                           'max', 'coverage')
    if exact:
        header += ' %12s %14s' % ('exact RMS', 'exact (<89)')
    lines = [header, '-' * len(header)]
    for name in ('svr', 'opencv_fisheye', 'equidistant', 'radial_polynomial'):
        row = comparison[name]
        line = '%-20s %9.4f px %11.4f px %7.3f px %8.0f%%' % (
            name, row['holdout_rms_px'], row['holdout_rms_below_89deg_px'], row['holdout_max_px'],
            100 * row['coverage'])
        if exact:
            line += ' %9.4f px %11.4f px' % (row['exact_rms_px'], row['exact_rms_below_89deg_px'])
        lines.append(line)
    lines.append('(%d crossings up to %.1f deg incidence, %d held out; OpenCV cannot map >= 90 '
                 'deg)' % (comparison['n_points'], comparison['max_incidence_deg'],
                           comparison['n_holdout']))
    if exact:
        lines.append('(holdout: detected crossings in; exact: the exact projections in, against '
                     "the truth's exact ideal points)")
    return '\n'.join(lines)
