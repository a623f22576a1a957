"""
demo: the paper's experiments 1 and 2 end to end, next to the paper's published results.

    ros2 run omni_lab demo [--out DIR] [--rate R] [--offline] [--params FILE]

Renders the two experiment bags once (omni_sim's bag cache, with a progress bar), evaluates each
through the live graph (bag_eval), and prints our table with the paper's localization row, each
error summary, a side-by-side comparison with the paper's Tables 1-2 figures, and the plot paths.
"""
import argparse
import os
import sys

from omni_lab import bag_eval

PROGRAM = 'demo'
# The paper's headline figures (../shared/paper/NOTES.md): mean / max position (m), heading (deg).
PAPER_SUMMARY = {1: (0.127, 0.324, 3.1, 5.0), 2: (0.060, 0.110, 1.5, 3.0)}


def parse_args(argv):
    parser = argparse.ArgumentParser(prog=PROGRAM, description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('--out', default='demo_results',
                        help='folder for the JSON summaries and plots')
    parser.add_argument('--rate', type=float, default=1.0, help='replay speed factor (1 = 10 Hz)')
    parser.add_argument('--offline', action='store_true', help='evaluate in-process, without DDS')
    parser.add_argument('--params', help='whole-graph parameter file passed to bag_eval')
    parser.add_argument('--calibration', help='camera calibration from `calibrate` (default: the '
                        'nominal lens); make demo calibrates from bags/calibration first')
    parser.add_argument('--quiet', action='store_true', help='no progress bars')
    return parser.parse_args(argv)


def comparison_table(results):
    """Our figures next to the paper's, one row per experiment."""
    header = '%-12s | %-26s | %-26s | %-22s | %-22s | %s' % (
        'experiment', 'position mean ours/paper', 'position max ours/paper',
        'heading mean ours/paper', 'heading max ours/paper', 'poses/frames')
    lines = [header, '-' * len(header)]
    for experiment, summary in results:
        paper = PAPER_SUMMARY[experiment]

        def cm(key):
            value = summary.get(key)
            return 'n/a' if value is None else '%.2f cm' % (100 * value)

        def deg(key):
            value = summary.get(key)
            return 'n/a' if value is None else '%.3f°' % value
        lines.append('%-12s | %-26s | %-26s | %-22s | %-22s | %d/%d' % (
            experiment, '%s / %.1f cm' % (cm('position_error_mean_m'), 100 * paper[0]),
            '%s / %.1f cm' % (cm('position_error_max_m'), 100 * paper[1]),
            '%s / %.1f°' % (deg('heading_error_mean_deg'), paper[2]),
            '%s / %.1f°' % (deg('heading_error_max_deg'), paper[3]),
            summary['poses'], summary['frames']))
    for experiment, summary in results:
        if summary.get('waypoint_position_error_mean_m') is not None:
            lines.append('experiment %d at its 8 waypoints only (as the paper): position mean '
                         '%.2f cm, max %.2f cm; heading mean %.2f°, max %.2f°' % (
                             experiment, 100 * summary['waypoint_position_error_mean_m'],
                             100 * summary['waypoint_position_error_max_m'],
                             summary['waypoint_heading_error_mean_deg'],
                             summary['waypoint_heading_error_max_deg']))
    return '\n'.join(lines) + '\n'


def main(argv=None):
    import json
    args = parse_args(sys.argv[1:] if argv is None else argv)
    if not args.rate > 0:
        print('%s: error: --rate must be positive' % PROGRAM, file=sys.stderr)
        return 2
    try:
        from omni_sim.bag_library import LibraryError, ensure_bag
    except ImportError:
        print('%s: error: omni_sim is not installed (run make build)' % PROGRAM, file=sys.stderr)
        return 1
    try:
        os.makedirs(args.out, exist_ok=True)
    except OSError as exc:
        print('%s: error: cannot create %s: %s' % (PROGRAM, args.out, exc.strerror),
              file=sys.stderr)
        return 1
    results, plots = [], []
    for experiment in (1, 2):
        name = 'experiment%d' % experiment
        try:
            print('== %s: bag (rendered once, then cached)' % name, flush=True)
            path = ensure_bag(name, progress=not args.quiet)
        except LibraryError as exc:
            print('%s: error: %s' % (PROGRAM, exc), file=sys.stderr)
            return 1
        out_json = os.path.join(args.out, '%s.json' % name)
        out_png = os.path.join(args.out, '%s.png' % name)
        for previous in (out_json, out_png):
            if os.path.exists(previous):
                print('(replacing the previous demo result %s)' % previous)
        command = [path, '--paper-experiment', str(experiment), '--json', out_json, '--plot',
                   out_png,
                   '--overwrite', '--rate', str(args.rate)]
        command += ['--offline'] if args.offline else []
        command += ['--params', args.params] if args.params else []
        command += ['--calibration', args.calibration] if args.calibration else []
        command += ['--quiet'] if args.quiet else []
        print('== %s: evaluation (%s)' % (name, 'offline' if args.offline else 'live graph'),
              flush=True)
        code = bag_eval.main(command)
        if code != 0:
            return code
        with open(out_json) as f:
            results.append((experiment, json.load(f)))
        plots.append(out_png)
    print('\n== ours vs the paper (Tables 1 and 2)')
    print(comparison_table(results), end='')
    print('plots: %s' % ', '.join(plots))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
