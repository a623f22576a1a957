"""The cylinder + grid calibration pipeline (paper §2-§3 and the angle model of §4.3), no ROS.

From the cylinder image: the lens centre. From the grid-box image: the crossings, split into a
training and a hold-out set (seeded), then on the same training points
- our radius->incidence model (FisheyeModel with fitted f, centre, k1..k4; holds past 90 degrees),
- the SVR mapping fisheye <-> undistorted (both directions),
- OpenCV's cv2.fisheye model (only points below 90 degrees incidence can be used),
- the plain equidistant model r = f * omega,
and all four are scored on the hold-out points in the undistorted (ideal equidistant) image.
"""
import math
from dataclasses import dataclass, field

import numpy as np

from omni_calib.fisheye_model import MAX_INCIDENCE_RAD
from omni_calib.grid_points import detect_grid_points
from omni_calib.lens_centre import estimate_lens_centre
from omni_calib.model_fit import fit_equidistant, fit_fisheye_model, fit_opencv_fisheye
from omni_calib.svr_mapping import fit_svr_mapping
from omni_calib.targets import ideal_equidistant, incidence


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


def _progress(progress, message):
    if progress is not None:
        progress(message)


def calibrate_grid(grid_image, cylinder_image=None, rig=None, holdout_fraction=0.2, seed=0,
                   svr_grid=None, progress=None):
    """Run the whole cylinder + grid calibration; ``progress(message)`` is called per step."""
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
    centre = lens_centre.centre if lens_centre is not None else np.array([camera_model.cx, camera_model.cy])
    f_ideal = camera_model.f
    ideal = ideal_equidistant(rays, f_ideal, centre)

    _progress(progress, 'SVR mapping (cross-validated)')
    svr = fit_svr_mapping(pixels[train], ideal[train], f_ideal, centre,
                          scale=float(detection['circle'][2]), grid=svr_grid, seed=seed)
    _progress(progress, 'OpenCV fisheye and equidistant fits')
    opencv, _ = fit_opencv_fisheye(pixels[train], rays[train], f_ideal, centre)
    equidistant, _ = fit_equidistant(pixels[train], rays[train], width=width, height=height,
                                     initial=[f_ideal, centre[0], centre[1]])

    # Hold-out scores, in the undistorted image.
    omega_test = incidence(rays[test])
    below_90 = omega_test < math.radians(89.0)
    truth = ideal[test]
    errors = {
        'svr': np.linalg.norm(svr.to_ideal(pixels[test]) - truth, axis=1),
        'radial_polynomial': np.linalg.norm(
            ideal_equidistant(camera_model.pixel_to_ray(pixels[test]), f_ideal, centre) - truth, axis=1),
        'equidistant': np.linalg.norm(
            ideal_equidistant(equidistant.pixel_to_ray(pixels[test]), f_ideal, centre) - truth, axis=1),
    }
    opencv_errors = np.full(len(test), np.nan)
    opencv_errors[below_90] = np.linalg.norm(
        ideal_equidistant(opencv.pixel_to_ray(pixels[test][below_90]), f_ideal, centre) - truth[below_90], axis=1)
    errors['opencv_fisheye'] = opencv_errors
    inverse_errors = np.linalg.norm(svr.to_fisheye(truth) - pixels[test], axis=1)
    comparison = {}
    for name, err in errors.items():
        valid = np.isfinite(err)
        comparison[name] = {
            'holdout_rms_px': rms(err[valid]) if valid.all() else float('nan'),
            'holdout_rms_below_89deg_px': rms(err[below_90 & valid]),
            'holdout_max_px': float(np.nanmax(err)),
            'coverage': float(valid.mean()),
        }
    comparison['svr']['inverse_holdout_rms_px'] = rms(inverse_errors)
    comparison['n_points'] = int(len(pixels))
    comparison['n_holdout'] = int(len(test))
    comparison['max_incidence_deg'] = float(np.degrees(incidence(rays).max()))
    points = {'image_points': pixels, 'target_points': targets, 'train': train, 'test': test,
              'holdout_errors': errors}
    return GridCalibration(camera_model, svr, opencv, equidistant, lens_centre, points, comparison)


def comparison_table(comparison):
    """The side-by-side hold-out table, as text."""
    lines = ['%-20s %12s %14s %10s %9s' % ('model', 'holdout RMS', 'RMS (<89 deg)', 'max', 'coverage'),
             '-' * 69]
    for name in ('svr', 'opencv_fisheye', 'equidistant', 'radial_polynomial'):
        row = comparison[name]
        lines.append('%-20s %9.4f px %11.4f px %7.3f px %8.0f%%' % (
            name, row['holdout_rms_px'], row['holdout_rms_below_89deg_px'], row['holdout_max_px'],
            100 * row['coverage']))
    lines.append('(%d crossings up to %.1f deg incidence, %d held out; OpenCV cannot map >= 90 deg)' % (
        comparison['n_points'], comparison['max_incidence_deg'], comparison['n_holdout']))
    return '\n'.join(lines)
