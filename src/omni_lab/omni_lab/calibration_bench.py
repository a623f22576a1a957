"""
``bench_calibration``: our checkerboard calibration vs ``cv2.fisheye.calibrate``, same images.

    bench_calibration [--sets small_748x480,large_1032x778] [--views 15] [--json FILE]

On each rendered hard set (``omni_sim.lens_lab.hard_checkerboards``; true lens of another family
than the ones we fit) both calibrations see the same images; per method:

- ``rms_px``: reprojection RMS over the views it used (in-sample);
- ``holdout_rms_px``: leave-views-out (5 folds, view k in fold k mod 5, for both): lens
  from the other views, the held-out board's pose alone fitted, RMS of its corners;
- ``holdout_common_rms_px``: the same, over the views both methods used (OpenCV cannot take
  partial boards or views past 90 degrees, and such views have the largest hold-out errors);
- ``corner_truth_rms_px``: the fitted board corners (lens + pose) against the true corners;
- ``ray_truth_rms_px``: the fitted lens against the true lens: true rays up to 85 degrees
  incidence projected by both (both methods' domain; ours also past 90);
- ``detected_truth_rms_px``: the detected corners themselves against the truth; time.

OpenCV gets its usual pipeline at its best: corners from findChessboardCorners + cornerSubPix
(windows 3, 5, 7, 11 px) or findChessboardCornersSB, several focal guesses (and its default
initialisation), views it calls ill-conditioned dropped (and, when it names none, the view
reaching farthest from the image centre, until it calibrates), with and without its condition
check; of the candidates that converged (RMS < 1 px) the one keeping the most views, then with
the lowest in-sample RMS, is reported (what a user would pick).
"""
import argparse
import itertools
import json
import math
import sys
import time

import cv2
import numpy as np
from scipy.optimize import least_squares

FOLDS = 5
SUBPIX_WINDOWS = (3, 5, 7, 11)
FOCAL_FRACTIONS = (None, 0.2, 0.3, 0.45)     # focal guess as a fraction of the image width
TRUTH_INCIDENCE_DEG = 85.0
MAX_CONVERGED_RMS_PX = 1.0


def _match_truth(points, truth_pixels, tolerance=3.0):
    """Index of the true corner nearest to each point (-1 when none within tolerance)."""
    distance = np.linalg.norm(points[:, None] - truth_pixels[None], axis=-1)
    distance = np.where(np.isnan(distance), np.inf, distance)
    index = distance.argmin(axis=1)
    return np.where(distance.min(axis=1) <= tolerance, index, -1)


def _rms(values):
    values = np.concatenate([np.ravel(v) for v in values]) if len(values) else np.array([])
    return float(np.sqrt(np.mean(values ** 2))) if values.size else float('nan')


# ------------------------------------------------------------------------------ OpenCV
def opencv_corners(gray, board, window):
    """(1, n, 2) float64 corners of OpenCV's pipeline (the layout cv2.fisheye takes), or None."""
    if window == 'sb':
        ok, corners = cv2.findChessboardCornersSB(gray, board, flags=cv2.CALIB_CB_EXHAUSTIVE |
                                                  cv2.CALIB_CB_ACCURACY)
        return corners.reshape(1, -1, 2).astype(np.float64) if ok else None
    ok, corners = cv2.findChessboardCorners(gray, board, flags=cv2.CALIB_CB_ADAPTIVE_THRESH |
                                            cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not ok:
        return None
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    refined = cv2.cornerSubPix(gray, corners, (window, window), (-1, -1), criteria)
    return refined.reshape(1, -1, 2).astype(np.float64)


def _fisheye_calibrate(objects, points, size, focal, check=True):
    """Run cv2.fisheye.calibrate, dropping views it cannot take: (rms, K, D, keep, rvecs, t)."""
    keep = list(range(len(objects)))
    flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW | \
        (cv2.fisheye.CALIB_CHECK_COND if check else 0)
    while len(keep) >= 3:
        camera = np.eye(3)
        if focal is not None:
            camera = np.array([[focal, 0, size[0] / 2], [0, focal, size[1] / 2], [0, 0, 1.0]])
            flags |= cv2.fisheye.CALIB_USE_INTRINSIC_GUESS
        try:
            rms, camera, distortion, rvecs, tvecs = cv2.fisheye.calibrate(
                [objects[i] for i in keep], [points[i] for i in keep], size, camera,
                np.zeros(4), flags=flags,
                criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-9))
            return rms, camera, distortion, keep, rvecs, tvecs
        except cv2.error as exc:
            text = str(exc)
            marker = 'input array '
            named = text.split(marker)[1].split()[0].rstrip('.:') if marker in text else ''
            if named.isdigit() and int(named) < len(keep):
                keep.pop(int(named))
            else:
                # No view named (e.g. points past 90 degrees it cannot undistort for the initial
                # pose): drop the view reaching farthest from the image centre, as a user would.
                reach = [np.max(np.hypot(points[i][..., 0] - size[0] / 2,
                                         points[i][..., 1] - size[1] / 2)) for i in keep]
                keep.pop(int(np.argmax(reach)))
    return None


def _fisheye_pose_errors(camera, distortion, objects, points, start):
    """
    Fit one board's pose with the lens fixed (PnP, then least squares); corner errors px.

    ``start`` (rvec, tvec) is used when OpenCV's PnP fails on the view.
    """
    try:
        ok, rvec, tvec = cv2.fisheye.solvePnP(objects, points, camera, distortion)
    except cv2.error:
        ok = False
    if not ok:
        rvec, tvec = (np.asarray(v, float) for v in start)

    def residual(pose):
        projected, _ = cv2.fisheye.projectPoints(objects, pose[:3], pose[3:], camera, distortion)
        return (projected.reshape(-1, 2) - points.reshape(-1, 2)).ravel()
    fit = least_squares(residual, np.concatenate([rvec.ravel(), tvec.ravel()]), method='lm')
    return np.linalg.norm(fit.fun.reshape(-1, 2), axis=1)


def opencv_run(images, board, square, truths, lens, folds, windows=SUBPIX_WINDOWS + ('sb',),
               focal_fractions=FOCAL_FRACTIONS):
    """Best OpenCV candidate on these images, with its figures (dict)."""
    cols, rows = board
    grid = np.zeros((1, rows * cols, 3))
    grid[0, :, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square
    grays = [cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) for image in images]
    size = (grays[0].shape[1], grays[0].shape[0])
    best = None
    started = time.perf_counter()
    for window in windows:
        found = [(i, opencv_corners(g, board, window)) for i, g in enumerate(grays)]
        found = [(i, c) for i, c in found if c is not None]
        if len(found) < 3:
            continue
        indices = [i for i, _ in found]
        points = [c for _, c in found]
        objects = [grid] * len(points)
        for fraction, check in itertools.product(focal_fractions, (True, False)):
            focal = None if fraction is None else fraction * size[0]
            calibrated = _fisheye_calibrate(objects, points, size, focal, check)
            if calibrated is None:
                continue
            rms, camera, distortion, keep, rvecs, tvecs = calibrated
            # A fit above 1 px RMS has diverged; of the others the most views first (a fit of
            # three views is not a better calibration), then the lowest RMS.
            if not rms < MAX_CONVERGED_RMS_PX:
                continue
            if best is None or (-len(keep), rms) < (-len(best['views']), best['rms_px']):
                best = dict(rms_px=float(rms), camera=camera, distortion=distortion,
                            views=[indices[k] for k in keep],
                            points=[points[k] for k in keep], rvecs=rvecs, tvecs=tvecs,
                            window=window, focal_guess=focal, check=check)
    if best is None:
        return {'method': 'cv2.fisheye', 'failed': True}
    elapsed = time.perf_counter() - started
    views, points = best['views'], best['points']
    # Hold-out folds as ours: fold k holds out the used views k, k + 5, ...
    holdout, holdout_per_view = [], {}
    for fold in range(folds):
        held = [k for k in range(len(views)) if k % folds == fold]
        train = [k for k in range(len(views)) if k % folds != fold]
        if not held or len(train) < 3:
            continue
        calibrated = _fisheye_calibrate([grid] * len(train), [points[k] for k in train], size,
                                        best['focal_guess'], best['check'])
        if calibrated is None:
            continue
        for k in held:
            errors = _fisheye_pose_errors(calibrated[1], calibrated[2], grid, points[k],
                                          (best['rvecs'][k], best['tvecs'][k]))
            holdout.append(errors)
            holdout_per_view[views[k]] = errors
    corner_truth, detected_truth = [], []
    for k, i in enumerate(views):
        truth = np.array(truths[i]['corners_px'])
        match = _match_truth(points[k].reshape(-1, 2), truth)
        fitted, _ = cv2.fisheye.projectPoints(grid, best['rvecs'][k], best['tvecs'][k],
                                              best['camera'], best['distortion'])
        ok = match >= 0
        corner_truth.append(np.linalg.norm(fitted.reshape(-1, 2)[ok] - truth[match[ok]], axis=1))
        detected_truth.append(np.linalg.norm(points[k].reshape(-1, 2)[ok] - truth[match[ok]],
                                             axis=1))
    rays = _truth_rays(TRUTH_INCIDENCE_DEG)
    projected, _ = cv2.fisheye.projectPoints(rays[:, None, :].astype(np.float64), np.zeros(3),
                                             np.zeros(3), best['camera'], best['distortion'])
    ray_errors = np.linalg.norm(projected.reshape(-1, 2) - lens.ray_to_pixel(rays), axis=1)
    return {'method': 'cv2.fisheye', 'views_used': len(views), 'rms_px': best['rms_px'],
            'holdout_rms_px': _rms(holdout), 'corner_truth_rms_px': _rms(corner_truth),
            'ray_truth_rms_px': _rms([ray_errors]),
            'detected_truth_rms_px': _rms(detected_truth), 'seconds': elapsed,
            'corners': 'cornerSubPix %s' % best['window'] if best['window'] != 'sb'
            else 'findChessboardCornersSB',
            'focal_guess': best['focal_guess'], 'holdout_per_view': holdout_per_view}


def _truth_rays(max_deg):
    omega, phi = np.meshgrid(np.radians(np.linspace(1.0, max_deg, 60)),
                             np.linspace(0, 2 * math.pi, 72, endpoint=False))
    return np.stack([np.sin(omega) * np.cos(phi), np.sin(omega) * np.sin(phi),
                     np.cos(omega)], -1).reshape(-1, 3)


# ------------------------------------------------------------------------------ ours
def ours_run(images, board, square, truths, lens, folds):
    """Our calibration on these images, with the same figures."""
    from omni_calib.checkerboard import calibrate_checkerboard, rodrigues_batch
    started = time.perf_counter()
    result = calibrate_checkerboard(images, board, square, folds=folds)
    elapsed = time.perf_counter() - started
    model = result.camera_model
    corner_truth, detected_truth = [], []
    for i in result.used:
        view = result.views[i]
        truth = np.array(truths[i]['corners_px'])
        match = _match_truth(view.image_points, truth)
        rvec, tvec = result.poses[view.name]
        cam = view.object_points @ rodrigues_batch(np.array([rvec]))[0].T + np.array(tvec)
        ok = match >= 0
        corner_truth.append(np.linalg.norm(model.ray_to_pixel(cam)[ok] - truth[match[ok]],
                                           axis=1))
        detected_truth.append(np.linalg.norm(view.image_points[ok] - truth[match[ok]], axis=1))
    rays = _truth_rays(TRUTH_INCIDENCE_DEG)
    ray_errors = np.linalg.norm(model.ray_to_pixel(rays) - lens.ray_to_pixel(rays), axis=1)
    holdout_per_view = {i: np.full(len(result.views[i].image_points),
                                   result.per_view_holdout_rms[result.views[i].name])
                        for i in result.used}
    return {'method': 'ours', 'views_used': len(result.used), 'rms_px': result.rms_px,
            'holdout_per_view': holdout_per_view,
            'holdout_rms_px': result.holdout_rms_px,
            'corner_truth_rms_px': _rms(corner_truth), 'ray_truth_rms_px': _rms([ray_errors]),
            'detected_truth_rms_px': _rms(detected_truth), 'seconds': elapsed,
            'corners': result.corners, 'model': result.model, 'models': result.families,
            'dropped_views': result.rejected}


def bench_set(name, n_views=None, folds=FOLDS):
    """Both methods on one hard set: {'set', 'ours', 'opencv'}."""
    from omni_sim.lens_lab.hard_checkerboards import HARD_SETS, render_set
    images, truths, lens = render_set(name, n_views=n_views)
    board, square = HARD_SETS[name]['board'], HARD_SETS[name]['square']
    return compare(name, images, board, square, truths, lens, folds)


def compare(name, images, board, square, truths, lens, folds=FOLDS, **opencv_options):
    """Both methods on the same images, with the hold-out RMS on the views both used."""
    entry = {'set': name, 'views': len(images), 'size': [lens.width, lens.height],
             'ours': ours_run(images, board, square, truths, lens, folds),
             'opencv': opencv_run(images, board, square, truths, lens, folds, **opencv_options)}
    common = set(entry['ours']['holdout_per_view']) & \
        set(entry['opencv'].get('holdout_per_view', {}))
    for key in ('ours', 'opencv'):
        per_view = entry[key].pop('holdout_per_view', {})
        entry[key]['holdout_common_rms_px'] = _rms([per_view[i] for i in sorted(common)])
    entry['common_views'] = len(common)
    return entry


COLUMNS = ('views_used', 'rms_px', 'holdout_rms_px', 'holdout_common_rms_px',
           'corner_truth_rms_px', 'ray_truth_rms_px', 'detected_truth_rms_px', 'seconds')


def format_table(results):
    """Markdown table of bench results, one row per set and method."""
    lines = ['| set | method | ' + ' | '.join(COLUMNS) + ' | corners / model |',
             '|' + '---|' * (len(COLUMNS) + 3)]
    for entry in results:
        for key in ('ours', 'opencv'):
            row = entry[key]
            if row.get('failed'):
                lines.append('| %s | %s | failed |' % (entry['set'], row['method']))
                continue
            cells = [('%d' % row[c]) if c == 'views_used' else ('%.3f' % row[c]) for c in COLUMNS]
            note = row['corners'] + (' / ' + row['model'] if 'model' in row else '')
            lines.append('| %s | %s | %s | %s |' % (entry['set'], row['method'],
                                                    ' | '.join(cells), note))
    return '\n'.join(lines)


def main(argv=None):
    """Run the benchmark and print the side-by-side table."""
    from omni_sim.lens_lab.hard_checkerboards import HARD_SETS
    parser = argparse.ArgumentParser(prog='bench_calibration', description=__doc__.split('\n')[0])
    parser.add_argument('--sets', default=','.join(HARD_SETS), help='comma-separated set names')
    parser.add_argument('--views', type=int, default=None, help='views per set (default: 15)')
    parser.add_argument('--json', help='write the figures here')
    args = parser.parse_args(argv)
    names = [n for n in args.sets.split(',') if n]
    unknown = [n for n in names if n not in HARD_SETS]
    if unknown or (args.views is not None and args.views < 4):
        print('bench_calibration: error: %s' % (
            'unknown set %s (known: %s)' % (unknown[0], ', '.join(HARD_SETS)) if unknown
            else '--views must be at least 4'), file=sys.stderr)
        return 2
    results = []
    for name in names:
        results.append(bench_set(name, args.views))
        print(format_table(results[-1:]), flush=True)
    print('\n' + format_table(results))
    if args.json:
        with open(args.json, 'w') as stream:
            json.dump(results, stream, indent=2, default=float)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
