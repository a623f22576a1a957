"""
calibrate_mounting: the lens's offset, tilt and image yaw from a bag of a short drive.

  calibrate_mounting BAG --out robot.yaml [--params graph.yaml] [--calibration lens.yaml]
                     [--json report.json] [--plot drive.png] [--force] [--quiet]

Record /omni/image_raw while the robot, under the beacons, turns once in place and then drives
two metres straight ahead (stopping in between); no ground truth is needed. The graph's own
cores (omni_bringup.offline_graph, the parameters of --params) track the beacons through the
bag, and omni_localizer.mounting_fit finds the mounting that explains the beacons' apparent
motion by one rigid robot motion. The estimate and its standard deviations are printed, and
--out gets the parameter file of --params (the graph's default when not given) with the five
mounting parameters (and --calibration's file as calibration_file) set in its /** section:
the file the graph runs with
(``ros2 launch omni_bringup omni_graph.launch.py params_file:=robot.yaml``).

With the simulator's truth beside the bag (truth.yaml with a mounting) the error of each
estimate is printed too; with /ground_truth/pose in the bag, the drive's pose error with the
estimated mounting and with the mounting ignored. Bad input gives one line on stderr and a
non-zero exit; an existing --out, --json or --plot is kept unless --force.
"""
import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from omni_common.safe_files import output_problem

PROGRAM = 'calibrate_mounting'
TRUTH_FILE = 'truth.yaml'
# how each parameter is shown: scale from its own unit, shown unit
UNITS = {'lens_offset_x': (1000.0, 'mm'), 'lens_offset_y': (1000.0, 'mm'),
         'lens_roll_deg': (1.0, 'deg'), 'lens_pitch_deg': (1.0, 'deg'),
         'image_yaw_deg': (1.0, 'deg')}


class UsageError(ValueError):
    """The command cannot run as asked; the message is the one line the user sees."""


def parse_args(argv):
    parser = argparse.ArgumentParser(prog=PROGRAM, description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('bag', help='bag folder (with metadata.yaml) of the drive')
    parser.add_argument('--out', required=True,
                        help='parameter file to write: --params with the mounting set')
    parser.add_argument('--params', help="whole-graph parameter file (default: the graph's)")
    parser.add_argument('--calibration', help='camera calibration YAML for every node')
    parser.add_argument('--json', help='write the estimate and the fit here (JSON)')
    parser.add_argument('--plot', help='write the drive and the fit here (PNG)')
    parser.add_argument('--force', action='store_true',
                        help='replace an existing --out, --json or --plot')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    return parser.parse_args(argv)


def _check_output(path, force):
    problem = output_problem(path, force, '--force')
    if problem:
        raise UsageError(problem)


def drive_observations(bag, values, progress=True):
    """
    Track the beacons through the bag with the graph's cores.

    Returns the frames' stamps (F,) ns, their BeaconObservations (F, N) through the bare lens
    (the mounting is what is sought), with the localizer's own blob correction, blur terms and
    calibration error in the covariance, and ``shared(frames, beacons)``: the localizer's
    camera-model error shared between any of those beacon images (mounting_fit's
    ``shared_pixel_cov``).
    """
    from omni_bringup.offline_graph import run_bag
    from omni_localizer.beacon_observations import observe_pixels
    offline = run_bag(bag, values, progress)
    frames = {}
    for result in offline.results:            # a frame solved again: its last word stands
        frames[result.frame.stamp_ns] = result.frame
    if not frames:
        raise UsageError('%s: no camera frame with a tracked beacon' % bag)
    stamps = np.array(sorted(frames), dtype=np.int64)
    measured = [offline.localizer.measurements(frames[int(stamp)]) for stamp in stamps]
    centres = np.stack([m[0] for m in measured])
    pixel_cov = np.stack([m[1] for m in measured])
    usable = np.stack([m[3] for m in measured])
    # the localizer's bare lens (its camera_model): the mounting is what is sought
    observations = observe_pixels(offline.localizer.camera_model, centres, pixel_cov, usable,
                                  values.localizer.pixel_sigma_floor)

    def shared(frame_rows, beacon_rows):
        return offline.localizer.calibration_error.joint(centres[frame_rows, beacon_rows])
    return stamps, observations, shared


def truth_mounting(bag):
    """Return the simulator's Mounting from truth.yaml beside the bag, or None."""
    from omni_common.mounting import MOUNTING_NAMES, Mounting
    from omni_common.safe_files import SafeFileError, load_yaml_file
    path = Path(bag) / TRUTH_FILE
    if not path.is_file():
        return None
    try:
        truth = load_yaml_file(path)
        given = truth.get('mounting') if isinstance(truth, dict) else None
        if not isinstance(given, dict):
            return None
        return Mounting(**{name: float(given.get(name, 0.0)) for name in MOUNTING_NAMES})
    except (SafeFileError, TypeError, ValueError) as exc:
        raise UsageError('%s: unreadable truth: %s' % (path, exc)) from None


def pose_errors(stamps, observations, truth_poses, positions, lens_height, mounting):
    """
    Localize the drive's frames through ``mounting``: their error against the truth.

    Mean and max position error (m) and mean |heading error| (deg), or None without a pose.
    """
    from omni_common.angles import wrap_angle
    from omni_localizer.beacon_observations import BeaconObservations, rays_to_angles
    from omni_localizer.pose_solver import PoseSolver
    rows = [i for i, stamp in enumerate(stamps) if int(stamp) in truth_poses]
    if not rows:
        return None
    # the bare lens's directions levelled through the mounting (to first order the angles'
    # covariance is kept: a rotation of a few degrees barely changes it)
    omega = np.asarray(observations.omega)[rows]
    alpha = np.asarray(observations.alpha)[rows]
    rays = np.stack([np.sin(omega) * np.cos(alpha), np.sin(omega) * np.sin(alpha),
                     np.cos(omega)], axis=-1) @ mounting.rotation().T
    levelled = BeaconObservations(*rays_to_angles(rays), np.asarray(observations.cov)[rows],
                                  np.asarray(observations.valid)[rows])
    batch = PoseSolver(positions, lens_height, lens_offset=mounting.offset).solve_batch(levelled)
    truth = np.array([truth_poses[int(stamps[i])] for i in rows])
    ok = batch.ok
    if not ok.any():
        return None
    error = np.hypot(batch.x[ok] - truth[ok, 0], batch.y[ok] - truth[ok, 1])
    heading = np.degrees(np.abs(wrap_angle(batch.yaw[ok] - truth[ok, 2])))
    return {'frames': int(ok.sum()), 'mean_m': float(error.mean()), 'max_m': float(error.max()),
            'mean_heading_deg': float(heading.mean())}


def write_params(path, params_file, mounting, fit, bag, calibration=None):
    """
    Write ``params_file`` with the mounting set in its /** section.

    The camera calibration the drive was tracked with goes in too (``calibration_file``): the
    mounting was measured through it, so the written file is the one the graph runs with.
    """
    import yaml
    from omni_common.safe_files import SafeFileError, load_yaml_file
    try:
        data = load_yaml_file(params_file) or {}
    except SafeFileError as exc:
        raise UsageError('parameter file %s' % exc) from None
    if not isinstance(data, dict):
        raise UsageError('parameter file %s must map node names to ros__parameters'
                         % params_file)
    section = data.setdefault('/**', {})
    if not isinstance(section, dict):
        raise UsageError("parameter file %s: '/**' must hold a ros__parameters mapping"
                         % params_file)
    parameters = section.setdefault('ros__parameters', {})
    parameters.update(mounting.to_parameters())
    if calibration:
        parameters['calibration_file'] = os.path.abspath(calibration)
    lines = ['# %s from %s on %s (estimate +- std):' % (PROGRAM, params_file, bag)]
    for name, value in mounting.to_parameters().items():
        lines.append('#   %s = %.6g +- %.2g' % (name, value, fit.std[name]))
    text = '\n'.join(lines) + '\n' + yaml.safe_dump(data, sort_keys=False,
                                                    default_flow_style=None, width=100)
    temporary = '%s.%d.tmp' % (path, os.getpid())
    with open(temporary, 'w', encoding='utf-8') as stream:
        stream.write(text)
    os.replace(temporary, path)


def plot_fit(path, fit, positions):
    """Plot the drive from above: ideal-mounting poses, the fitted path, the beacons."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from omni_localizer.mounting_fit import TURN
    figure, axis = plt.subplots(figsize=(7, 6))
    naive = fit.naive_poses
    axis.plot(naive[:, 0], naive[:, 1], '.', color='0.7', markersize=3,
              label='per frame, mounting ignored')
    for segment in fit.segments:
        path_xy = fit.trajectory[segment.frames]
        axis.plot(path_xy[:, 0], path_xy[:, 1], 'o' if segment.kind == TURN else '-',
                  markersize=6, label='%s (%.3g %s)' % (
                      segment.kind, segment.extent, 'deg' if segment.kind == TURN else 'm'))
    axis.plot(positions[:, 0], positions[:, 1], 'k*', markersize=12, label='beacons')
    mounting = fit.mounting
    axis.set_title('mounting: offset (%.1f, %.1f) mm, roll %.3f, pitch %.3f, image yaw %.3f deg'
                   % (1000 * mounting.lens_offset_x, 1000 * mounting.lens_offset_y,
                      mounting.lens_roll_deg, mounting.lens_pitch_deg, mounting.image_yaw_deg),
                   fontsize=9)
    axis.set_xlabel('map x (m)')
    axis.set_ylabel('map y (m)')
    axis.set_aspect('equal')
    axis.grid(True, alpha=0.3)
    axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def _format(name, value):
    scale, shown = UNITS[name]
    return ('%.3f %s' if shown == 'deg' else '%.2f %s') % (value * scale, shown)


def run(args):
    """Calibrate; return the report (a plain dict)."""
    from omni_bringup import graph
    from omni_bringup.offline_graph import graph_setup
    from omni_common.beacon_map import beacon_map_from_parameters
    from omni_common.ground_truth import ground_truth_poses
    from omni_common.mounting import IDEAL_MOUNTING
    from omni_localizer.mounting_fit import errors_against, fit_mounting
    for path in (args.out, args.json, args.plot):
        _check_output(path, args.force)
    params_file = args.params or graph.default_params_file()
    _, _, values = graph_setup(params_file, args.calibration)
    stamps, observations, shared = drive_observations(args.bag, values,
                                                      progress=not args.quiet)
    _, positions = beacon_map_from_parameters(values.localizer)
    lens_height = values.localizer.lens_height
    fit = fit_mounting(stamps * 1e-9, observations, positions, lens_height,
                       shared_pixel_cov=shared)
    report = {'bag': str(args.bag), 'params': params_file, 'out': args.out}
    report.update(fit.summary())
    print('%s: %d frames (%.0f deg turning in place, %.2f m straight), %d beacon directions, '
          'residual %.3f deg rms, chi2/dof %.2f' % (
              PROGRAM, report['frames_used'], report['turn_deg'], report['line_m'],
              report['measurements'], report['rms_deg'], report['chi2_per_dof']))
    truth = truth_mounting(args.bag)
    errors = errors_against(fit.mounting, truth) if truth is not None else None
    for name, value in fit.mounting.to_parameters().items():
        line = '  %-15s %12s +- %s' % (name, _format(name, value), _format(name, fit.std[name]))
        if errors is not None:
            line += '   (error %s)' % _format(name, errors[name])
        print(line)
    if errors is not None:
        report['truth'] = truth.to_parameters()
        report['error'] = errors
    truth_poses = ground_truth_poses(args.bag)
    if truth_poses:
        report['drive_pose_error'] = {
            key: pose_errors(stamps, observations, truth_poses, positions, lens_height, mounting)
            for key, mounting in (('estimated_mounting', fit.mounting),
                                  ('mounting_ignored', IDEAL_MOUNTING))}
        for key, errors_of in report['drive_pose_error'].items():
            if errors_of:
                print('  drive localized, %s: mean %.1f mm, max %.1f mm, heading %.3f deg'
                      % (key.replace('_', ' '), 1000 * errors_of['mean_m'],
                         1000 * errors_of['max_m'], errors_of['mean_heading_deg']))
    write_params(args.out, params_file, fit.mounting, fit, args.bag, args.calibration)
    print('%s: wrote %s' % (PROGRAM, args.out))
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as stream:
            json.dump(report, stream, indent=2, sort_keys=True)
    if args.plot:
        plot_fit(args.plot, fit, positions)
    return report


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    from omni_bringup.graph import GraphParamsError
    from omni_common.bag_io import BagError
    from omni_common.params import ParameterError
    from omni_localizer.mounting_fit import MountingFitError
    try:
        run(args)
    except (UsageError, BagError, ParameterError, GraphParamsError, MountingFitError,
            OSError) as exc:
        message = ' '.join(str(exc).split())
        print('%s: error: %s' % (PROGRAM, message), file=sys.stderr, flush=True)
        return 1
    except KeyboardInterrupt:
        print('%s: interrupted; nothing written' % PROGRAM, file=sys.stderr, flush=True)
        return 130
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
