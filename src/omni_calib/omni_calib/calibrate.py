"""
``calibrate``: build the calibration file from cylinder/grid images or checkerboard views.

    calibrate --cylinder cyl.png --grid grid.png --out lens.yaml [--json FILE] [--plots DIR]
    calibrate --bag calib_bag/ --out lens.yaml    # /calib/{cylinder,grid,checkerboard}/image_raw
    calibrate --checkerboard FOLDER_OR_BAG --board 9x6 --square 0.04 --out lens.yaml
    calibrate ... --truth truth.yaml    # simulator truth: adds exact-truth columns (a bag's own
                                        # truth.yaml is used when there is one)

Prints the lens centre, the SVR / OpenCV / equidistant / radial-model hold-out table and the
per-view checkerboard table; writes the YAML (+ .npz), an optional JSON summary and PNG plots.
Bad inputs give one line on stderr and a non-zero exit; an existing --out is kept unless --force.
"""
import argparse
import glob
import json
import math
import os
import sys

import numpy as np

CYLINDER_TOPIC = '/calib/cylinder/image_raw'
GRID_TOPIC = '/calib/grid/image_raw'
CHECKERBOARD_TOPIC = '/calib/checkerboard/image_raw'
# residual form (svr_mapping.RESIDUAL_GRID)
QUICK_SVR_GRID = {'C': [0.003, 0.03], 'gamma': [0.5, 2.0]}
IMAGE_EXTENSIONS = ('.png', '.jpg', '.jpeg', '.bmp', '.tif', '.tiff')


class UsageError(Exception):
    pass


def read_image(path):
    import cv2
    if not os.path.isfile(path):
        raise UsageError('%s: no such image file' % path)
    image = cv2.imread(path, cv2.IMREAD_COLOR)
    if image is None:
        raise UsageError('%s: not a readable image' % path)
    return image


def bag_images(path, topic, limit=None):
    """Decode the BGR frames on ``topic`` of a bag, with names '<topic>#<index>'."""
    from omni_common.bag_io import BagReader
    from omni_common.image_codec import image_to_bgr
    images, names = [], []
    with BagReader(path) as reader:
        if topic not in reader.topics:
            return images, names
        for index, (_, _, msg) in enumerate(reader.decoded([topic])):
            images.append(np.array(image_to_bgr(msg)))
            names.append('%s#%d'
                         % (topic.strip('/').split('/')[1 if topic.count('/') > 2 else 0], index))
            if limit and len(images) >= limit:
                break
    return images, names


def is_bag(path):
    return os.path.isdir(path) and os.path.isfile(os.path.join(path, 'metadata.yaml')) or \
        (os.path.isfile(path) and path.endswith('.mcap'))


def checkerboard_images(path):
    if is_bag(path):
        return bag_images(path, CHECKERBOARD_TOPIC)
    if os.path.isdir(path):
        files = sorted(f for f in glob.glob(os.path.join(path, '*'))
                       if f.lower().endswith(IMAGE_EXTENSIONS))
        if not files:
            raise UsageError('%s: no images (%s) in this folder'
                             % (path, ', '.join(IMAGE_EXTENSIONS)))
        import cv2
        images, names = [], []
        for name in files:
            image = cv2.imread(name, cv2.IMREAD_COLOR)
            images.append(image if image is not None else np.zeros((0, 0), np.uint8))
            names.append(os.path.basename(name))
        return images, names
    raise UsageError('%s: expected a folder of images or a bag' % path)


def parse_board(text):
    try:
        cols, rows = (int(part) for part in text.lower().split('x'))
    except ValueError:
        raise UsageError('--board must look like COLSxROWS (inner corners), e.g. 9x6; got %r'
                         % text) from None
    if cols < 2 or rows < 2:
        raise UsageError('--board needs at least 2x2 inner corners')
    return cols, rows


def _json_safe(value):
    """Turn NaN / inf (e.g. the RMS of a rejected view) into null, so the file is strict JSON."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def read_grid_truth(path):
    """Read and check the 'grid' section of a simulator truth.yaml (UsageError with the reason)."""
    from omni_common.safe_files import SafeFileError, load_yaml_file
    try:
        document = load_yaml_file(path)
    except SafeFileError as exc:
        raise UsageError('truth file %s' % exc) from None
    grid = document.get('grid') if isinstance(document, dict) else None
    if not isinstance(grid, dict):
        raise UsageError(
            '%s: no grid section (target_points, image_points, ideal_points, ideal_reference)'
            % path)
    try:
        arrays = [np.asarray(grid[key], dtype=float)
                  for key in ('target_points', 'image_points', 'ideal_points')]
        reference = [float(grid['ideal_reference'][key]) for key in ('f', 'cx', 'cy')]
    except (KeyError, TypeError, ValueError) as exc:
        raise UsageError('%s: grid truth lacks or mangles %s' % (path, exc)) from None
    n = len(arrays[0])
    shapes_ok = n > 0 and arrays[0].shape == (n, 3) \
        and arrays[1].shape == (n, 2) and arrays[2].shape == (n, 2)
    if not shapes_ok or not all(np.all(np.isfinite(a)) for a in arrays) \
            or not all(map(math.isfinite, reference)) or reference[0] <= 0:
        raise UsageError('%s: grid truth needs finite target_points (n, 3), image_points and '
                         'ideal_points (n, 2) '
                         'and a positive ideal_reference.f' % path)
    return grid


def build_parser():
    parser = argparse.ArgumentParser(prog='calibrate',
                                     description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('--cylinder', help='cylinder image (lens centre, paper §2)')
    parser.add_argument('--grid', help='grid-box target image (SVR mapping and angle model, §3)')
    parser.add_argument('--bag',
                        help='calibration bag with %s, %s and/or %s'
                        % (CYLINDER_TOPIC, GRID_TOPIC, CHECKERBOARD_TOPIC))
    parser.add_argument('--checkerboard', help='folder of checkerboard images, or a bag')
    parser.add_argument('--board', default='9x6',
                        help='checkerboard inner corners COLSxROWS (default 9x6)')
    parser.add_argument('--square', type=float, default=0.04,
                        help='checkerboard square size, metres')
    parser.add_argument('--out', required=True,
                        help='calibration YAML to write (.svr.npz beside it)')
    parser.add_argument('--force', action='store_true', help='replace an existing --out')
    parser.add_argument('--json', help='write a JSON summary here')
    parser.add_argument('--plots', help='folder for PNG plots')
    parser.add_argument('--truth',
                        help="simulator truth.yaml: also score the grid mappings against its "
                        "exact 'ideal_points' (default: the bag's truth.yaml, when --bag has one)")
    parser.add_argument('--seed', type=int, default=0, help='seed of the hold-out split')
    parser.add_argument('--no-progress', action='store_true', help='no progress bars')
    parser.add_argument('--quick', action='store_true',
                        help='smaller SVR cross-validation grid (smoke tests; slightly less '
                        'accurate)')
    return parser


def _plots(folder, grid_result, checker_result, model):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from omni_calib.targets import incidence
    os.makedirs(folder, exist_ok=True)
    written = []
    # Fig. 7 left: radius vs incidence angle.
    omega = np.linspace(0, model.max_incidence, 400)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(np.degrees(omega), model.radius_from_incidence(omega), label='fitted model')
    ax.plot(np.degrees(omega), model.f * omega, '--', label='equidistant r = f w')
    if grid_result is not None:
        pts = grid_result.points
        rays = pts['target_points']
        radius = np.hypot(pts['image_points'][:, 0] - model.cx,
                          pts['image_points'][:, 1] - model.cy)
        ax.plot(np.degrees(incidence(rays)), radius, '.', ms=2, label='grid crossings')
    ax.axvline(90, color='grey', lw=0.5)
    ax.set_xlabel('incidence angle (deg)')
    ax.set_ylabel('radius (px)')
    ax.legend()
    ax.set_title('radius vs incidence angle')
    path = os.path.join(folder, 'radius_vs_angle.png')
    fig.savefig(path, dpi=110, bbox_inches='tight')
    plt.close(fig)
    written.append(path)
    # Fig. 7 right: incidence angle over the image.
    v, u = np.mgrid[0:model.height:4, 0:model.width:4]
    pix = np.stack([u.ravel(), v.ravel()], -1).astype(float)
    angle = np.degrees(incidence(model.pixel_to_ray(pix))).reshape(u.shape)
    angle[~model.in_field(pix).reshape(u.shape)] = np.nan
    fig, ax = plt.subplots(figsize=(5, 5))
    shown = ax.imshow(angle, extent=(0, model.width, model.height, 0), cmap='gray')
    fig.colorbar(shown, label='incidence (deg)')
    ax.set_title('incidence angle over the image')
    path = os.path.join(folder, 'incidence_map.png')
    fig.savefig(path, dpi=110, bbox_inches='tight')
    plt.close(fig)
    written.append(path)
    if grid_result is not None:
        pts = grid_result.points
        test = pts['test']
        fig, axes = plt.subplots(1, 2, figsize=(10, 5))
        for ax, name in zip(axes, ('svr', 'radial_polynomial')):
            err = pts['holdout_errors'][name]
            sc = ax.scatter(pts['image_points'][test, 0], pts['image_points'][test, 1], c=err,
                            s=10, cmap='viridis')
            ax.set_xlim(0, model.width)
            ax.set_ylim(model.height, 0)
            ax.set_aspect('equal')
            ax.set_title('%s hold-out error (px)' % name)
            fig.colorbar(sc, ax=ax)
        path = os.path.join(folder, 'grid_residuals.png')
        fig.savefig(path, dpi=110, bbox_inches='tight')
        plt.close(fig)
        written.append(path)
    if checker_result is not None:
        names = [v.name for v in checker_result.views]
        values = [checker_result.per_view_rms.get(n, np.nan) for n in names]
        fig, ax = plt.subplots(figsize=(8, 3.5))
        ax.bar(range(len(names)), np.nan_to_num(values, nan=0.0))
        ax.set_xticks(range(len(names)))
        ax.set_xticklabels(names, rotation=90, fontsize=6)
        ax.set_ylabel('reprojection RMS (px)')
        ax.set_title('checkerboard per-view RMS (overall %.3f px)' % checker_result.rms_px)
        path = os.path.join(folder, 'checkerboard_views.png')
        fig.savefig(path, dpi=110, bbox_inches='tight')
        plt.close(fig)
        written.append(path)
    return written


def _checkerboard_figures(result):
    """Checkerboard figures the calibration file records (all None without a checkerboard)."""
    return {'checkerboard_rms_px': result.rms_px if result else None,
            'checkerboard_holdout_rms_px': result.holdout_rms_px if result else None,
            'model_selection': result.families if result else None,
            'checkerboard_parameter_std': result.parameter_std if result else None}


def run(args):
    from tqdm import tqdm

    from omni_calib.calibration import calibrate_grid, comparison_table
    from omni_calib.calibration_file import save_calibration
    from omni_calib.checkerboard import calibrate_checkerboard
    from omni_calib.lens_centre import estimate_lens_centre

    if os.path.exists(args.out) and not args.force:
        raise UsageError('%s exists; refusing to overwrite it (use --force)' % args.out)
    if not (args.grid or args.checkerboard or args.bag):
        raise UsageError('give --grid (with optional --cylinder), --checkerboard, or --bag')
    board = parse_board(args.board)
    if not (args.square > 0 and math.isfinite(args.square)):
        raise UsageError('--square must be a positive number of metres')
    show = not args.no_progress

    cylinder = read_image(args.cylinder) if args.cylinder else None
    grid = read_image(args.grid) if args.grid else None
    checker_images, checker_names = [], []
    if args.bag:
        if not is_bag(args.bag):
            raise UsageError('%s: not a rosbag2 bag (no metadata.yaml)' % args.bag)
        if cylinder is None:
            found, _ = bag_images(args.bag, CYLINDER_TOPIC, limit=1)
            cylinder = found[0] if found else None
        if grid is None:
            found, _ = bag_images(args.bag, GRID_TOPIC, limit=1)
            grid = found[0] if found else None
        if not args.checkerboard:
            checker_images, checker_names = bag_images(args.bag, CHECKERBOARD_TOPIC)
        if grid is None and not checker_images and not args.checkerboard:
            raise UsageError('%s has none of %s, %s' % (args.bag, GRID_TOPIC, CHECKERBOARD_TOPIC))
    if args.checkerboard:
        checker_images, checker_names = checkerboard_images(args.checkerboard)
    truth_path = args.truth
    if truth_path is None and args.bag and os.path.isdir(args.bag) and \
            os.path.isfile(os.path.join(args.bag, 'truth.yaml')):
        truth_path = os.path.join(args.bag, 'truth.yaml')
    grid_truth = read_grid_truth(truth_path) if truth_path and grid is not None else None

    summary = {'views': []}
    grid_result = checker_result = None
    if grid is not None:
        steps = tqdm(total=5, desc='grid calibration', disable=not show, file=sys.stderr)

        def step(message):
            steps.set_postfix_str(message)
            steps.update(1)
        grid_result = calibrate_grid(grid, cylinder, seed=args.seed, progress=step,
                                     svr_grid=QUICK_SVR_GRID if args.quick else None,
                                     truth=grid_truth)
        steps.close()
        table = comparison_table(grid_result.comparison)
        print('\n== lens centre')
        if grid_result.lens_centre is not None:
            lc = grid_result.lens_centre
            print('cylinder: (%.3f, %.3f) px +- (%.3f, %.3f), %d lines, worst line residual '
                  '%.3f px'
                  % (lc.centre[0], lc.centre[1], lc.sigma[0], lc.sigma[1], len(lc.line_azimuths),
                     lc.line_residuals.max()))
        print('radial model: (%.3f, %.3f) px'
              % (grid_result.camera_model.cx, grid_result.camera_model.cy))
        print('\n== undistortion mapping, hold-out (undistorted equidistant image)%s'
              % ('' if grid_truth is None else '; exact truth from %s' % truth_path))
        print(table)
        summary['grid'] = grid_result.comparison
        summary['grid']['svr_hyper_parameters'] = {'forward': grid_result.svr.forward.hyper,
                                                   'inverse': grid_result.svr.inverse.hyper}
        radial = grid_result.comparison['radial_polynomial']
        summary['views'].append({'name': 'grid', 'rms_px': radial['holdout_rms_px'],
                                 'points': grid_result.comparison['n_points']})
    elif cylinder is not None:
        summary['lens_centre'] = estimate_lens_centre(cylinder).summary()
    if grid_result is not None and grid_result.lens_centre is not None:
        summary['lens_centre'] = grid_result.lens_centre.summary()

    if checker_images:
        progress = (lambda items: tqdm(items, desc='checkerboard corners',
                                       disable=not show, file=sys.stderr))
        image_circle = None
        if grid_result is not None:
            from omni_calib.lens_centre import estimate_image_circle
            image_circle = estimate_image_circle(grid)
        checker_result = calibrate_checkerboard(checker_images, board, args.square,
                                                names=checker_names,
                                                image_circle=image_circle, progress=progress)
        print('\n== checkerboard %dx%d, %.3f m squares: %d of %d views used' % (
            board[0], board[1], args.square, len(checker_result.used), len(checker_result.views)))
        print('%-28s %-10s %8s %10s %10s  %s' % ('view', 'status', 'corners', 'RMS px',
                                                 'hold-out', 'note'))
        for row in checker_result.summary()['per_view']:
            note = row['rejected'] if row['status'] == 'detected' else row['status']
            print('%-28s %-10s %8d %10.4f %10.4f  %s' % (
                row['name'][-28:], row['status'][:10], row['corners'], row['rms_px'],
                row['holdout_rms_px'], note))
        for name, figures in checker_result.families.items():
            print('model %-28s RMS %.4f px, hold-out RMS %.4f px%s' % (
                name, figures['rms_px'], figures['holdout_rms_px'],
                '  <- chosen' if name == checker_result.model else ''))
        print('overall reprojection RMS: %.4f px, hold-out RMS %.4f px (%s corners)'
              % (checker_result.rms_px, checker_result.holdout_rms_px, checker_result.corners))
        print('parameter standard deviations: %s' % ', '.join(
            '%s %.3g' % item for item in checker_result.parameter_std.items()))
        summary['checkerboard'] = checker_result.summary()
        summary['views'].extend({'name': r['name'], 'rms_px': r['rms_px'],
                                 'holdout_rms_px': r['holdout_rms_px'], 'corners': r['corners'],
                                 'status': r['status'],
                                 'rejected': r['rejected'] or
                                 (r['status'] if r['status'] != 'detected' else '')}
                                for r in summary['checkerboard']['per_view'])

    if grid_result is not None:
        model, svr = grid_result.camera_model, grid_result.svr
        covariance = grid_result.parameter_covariance
        summary['rms_px'] = grid_result.comparison['svr']['holdout_rms_px']
        summary['rms_source'] = 'grid hold-out, SVR'
    else:
        model, svr = checker_result.camera_model, None
        covariance = checker_result.parameter_covariance
        summary['rms_px'] = checker_result.rms_px
        summary['rms_source'] = 'checkerboard reprojection'
    if checker_result is not None:
        summary['holdout_rms_px'] = checker_result.holdout_rms_px
        summary['dropped_views'] = checker_result.rejected
    summary['model'] = model.to_dict()['model']
    summary['camera_model'] = model.to_dict()
    print('\n== radius->angle model: %r' % model)
    if covariance is not None:
        from omni_calib.calibration_uncertainty import PixelUncertainty
        std = PixelUncertainty(model, covariance).parameter_std
        print('its parameter standard deviations (written with their covariance): %s'
              % ', '.join('%s %.3g' % item for item in std.items()))

    from omni_common.plain_data import to_plain
    figures = to_plain({k: v for k, v in summary.items() if k not in ('views',)})
    save_calibration(args.out, model, svr=svr, lens_centre=summary.get('lens_centre'),
                     figures={'rms_px': figures['rms_px'], 'rms_source': figures['rms_source'],
                              'grid': figures.get('grid'), 'model': summary['model'],
                              **_checkerboard_figures(checker_result)},
                     overwrite=args.force, covariance=covariance)
    print('wrote %s' % args.out)
    if args.json:
        with open(args.json, 'w') as stream:
            json.dump(_json_safe(to_plain(summary)), stream, indent=2, allow_nan=False)
        print('wrote %s' % args.json)
    if args.plots:
        for path in _plots(args.plots, grid_result, checker_result, model):
            print('wrote %s' % path)
    return 0


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    from omni_calib.calibration_file import CalibrationFileError
    from omni_calib.lens_centre import CalibrationInputError
    try:
        from omni_common.bag_io import BagError
    except ImportError:  # bag support is optional for image-only runs
        BagError = CalibrationInputError
    from omni_common.image_codec import ImageDecodeError
    import cv2
    try:
        return run(args)
    except (UsageError, CalibrationInputError, CalibrationFileError, BagError, ImageDecodeError,
            FileExistsError) as exc:
        print('calibrate: error: %s' % exc, file=sys.stderr)
        return 2
    except OSError as exc:
        print('calibrate: error: %s' % exc, file=sys.stderr)
        return 1
    except (ValueError, np.linalg.LinAlgError, cv2.error) as exc:
        # An image that passed the checks but cannot be calibrated (e.g. degenerate geometry).
        print('calibrate: error: calibration failed on these inputs: %s'
              % ' '.join(str(exc).split())[:300],
              file=sys.stderr)
        return 3


if __name__ == '__main__':
    raise SystemExit(main())
