"""
Localization results against ground truth (no rclpy; used by bag_eval and `make demo`).

Stamp matching, error statistics, the paper's table layout, JSON summary and a Fig. 12-style
plot.
"""
import json
import os
import tempfile

import numpy as np

from omni_common.angles import wrap_angle

# The paper's Tables 1 and 2: (x m, y m, heading deg) actual and localized, 8 poses each.
PAPER_TABLES = {
    1: {'actual': [(1.31, 1.35, 45), (2.00, 1.88, 68), (2.46, 2.67, 74), (2.34, 2.93, 144),
                   (1.35, 3.45, 162), (0.66, 3.00, 271), (0.00, 1.94, 135), (-0.92, 1.33, 137)],
        'localized': [(1.47, 1.33, 43), (2.32, 1.93, 66), (2.33, 2.69, 79), (2.38, 2.96, 148),
                      (1.38, 3.47, 160), (0.68, 3.06, 276), (-0.18, 2.00, 132),
                      (-0.88, 1.29, 135)]},
    2: {'actual': [(2.12, 1.06, 166), (2.05, 1.21, 168), (1.53, 1.58, 173), (1.07, 1.75, 176),
                   (0.52, 1.93, 179), (0.06, 1.73, 188), (-0.32, 0.51, 211), (-0.78, 1.22, 218)],
        'localized': [(2.23, 1.07, 165), (2.00, 1.18, 168), (1.55, 1.52, 171), (1.00, 1.78, 178),
                      (0.50, 1.90, 180), (0.00, 1.70, 191), (-0.35, 0.50, 210),
                      (-0.75, 1.20, 220)]},
}


def match_by_stamp(estimate_stamps, truth_stamps, tolerance_ns=0):
    """
    Pair every estimate with the ground-truth sample of the same stamp.

    Returns (estimate_index, truth_index) arrays of the matched pairs; with ``tolerance_ns`` > 0
    the nearest truth stamp within that distance counts. Duplicate estimate stamps all match.
    """
    estimate_stamps = np.asarray(estimate_stamps, dtype=np.int64)
    truth_stamps = np.asarray(truth_stamps, dtype=np.int64)
    if len(truth_stamps) == 0 or len(estimate_stamps) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    order = np.argsort(truth_stamps, kind='stable')
    sorted_truth = truth_stamps[order]
    right = np.clip(np.searchsorted(sorted_truth, estimate_stamps), 0, len(sorted_truth) - 1)
    left = np.clip(right - 1, 0, len(sorted_truth) - 1)
    pick = np.where(np.abs(sorted_truth[left] - estimate_stamps)
                    < np.abs(sorted_truth[right] - estimate_stamps), left, right)
    matched = np.abs(sorted_truth[pick] - estimate_stamps) <= tolerance_ns
    return np.nonzero(matched)[0], order[pick[matched]]


def pose_errors(estimate, truth):
    """Compare (M, 3) estimates with truths (x m, y m, yaw rad): position error m, |yaw| deg."""
    estimate = np.asarray(estimate, dtype=float).reshape(-1, 3)
    truth = np.asarray(truth, dtype=float).reshape(-1, 3)
    position = np.hypot(estimate[:, 0] - truth[:, 0], estimate[:, 1] - truth[:, 1])
    heading = np.abs(wrap_angle(np.degrees(estimate[:, 2] - truth[:, 2]), half_turn=180.0))
    return position, heading


def _stats(values, prefix, unit):
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return {'%s_mean_%s' % (prefix, unit): None, '%s_max_%s' % (prefix, unit): None,
                '%s_rms_%s' % (prefix, unit): None}
    return {'%s_mean_%s' % (prefix, unit): float(np.mean(values)),
            '%s_max_%s' % (prefix, unit): float(np.max(values)),
            '%s_rms_%s' % (prefix, unit): float(np.sqrt(np.mean(values ** 2)))}


def summarize(estimate_stamps, estimates, truth_stamps, truths, frames, latencies_s=None,
              tolerance_ns=0):
    """
    Error summary over all frames with both an estimate and ground truth.

    estimates / truths: (M, 3) / (K, 3) of (x, y, yaw rad); ``frames`` = images replayed;
    ``latencies_s``: image stamp -> pose publication per estimate, optional.
    """
    est_index, truth_index = match_by_stamp(estimate_stamps, truth_stamps, tolerance_ns)
    position, heading = pose_errors(np.asarray(estimates).reshape(-1, 3)[est_index],
                                    np.asarray(truths).reshape(-1, 3)[truth_index])
    summary = {'frames': int(frames), 'poses': int(len(estimate_stamps)),
               'matched_poses': int(len(est_index)),
               'pose_fraction': float(len(estimate_stamps) / frames) if frames else 0.0}
    summary.update(_stats(position, 'position_error', 'm'))
    summary.update(_stats(heading, 'heading_error', 'deg'))
    if latencies_s is not None and len(latencies_s):
        latencies = np.asarray(latencies_s, dtype=float)
        summary.update({'latency_mean_s': float(np.mean(latencies)),
                        'latency_max_s': float(np.max(latencies)),
                        'latency_p95_s': float(np.percentile(latencies, 95))})
    return summary


def waypoint_rows(waypoint_stamps, waypoint_truths, estimate_stamps, estimates, tolerance_ns=0):
    """Return actual and localized (x, y, heading deg) per waypoint; NaN where no pose came."""
    truths = np.asarray(waypoint_truths, dtype=float).reshape(-1, 3)
    localized = np.full_like(truths, np.nan)
    truth_index, est_index = match_by_stamp(waypoint_stamps, estimate_stamps, tolerance_ns)
    localized[truth_index] = np.asarray(estimates, dtype=float).reshape(-1, 3)[est_index]
    actual = truths.copy()
    actual[:, 2] = np.degrees(actual[:, 2]) % 360.0
    localized[:, 2] = np.degrees(localized[:, 2]) % 360.0
    return actual, localized


def _cell(pose, decimals):
    if not np.all(np.isfinite(pose)):
        return '(no pose)'
    # + 0.0 turns a rounded -0.00 into 0.00
    x, y = round(float(pose[0]), decimals) + 0.0, round(float(pose[1]), decimals) + 0.0
    return '(%.*f, %.*f, %.0f°)' % (decimals, x, decimals, y, round(float(pose[2])) % 360)


def format_paper_table(actual, localized, title, extra_rows=(), columns=4, decimals=2):
    """
    Format poses in the paper's Table 1/2 layout.

    A header row of pose numbers, then 'Actual Coordinates' and 'Localization Coordinates' rows,
    ``columns`` poses per block. ``extra_rows``: (label, (K, 3)).
    """
    rows = [('Actual Coordinates', np.asarray(actual, float)),
            ('Localization Coordinates', np.asarray(localized, float))]
    rows += [(label, np.asarray(values, float)) for label, values in extra_rows]
    count = len(rows[0][1])
    label_width = max(len(label) for label, _ in rows + [('(x, y, φ)', None)])
    lines = [title]
    for start in range(0, count, columns):
        indices = range(start, min(start + columns, count))
        cells = [[_cell(values[i], decimals) for i in indices] for _, values in rows]
        width = max([len(c) for row in cells for c in row] + [6])
        header = '%-*s | ' % (label_width, '(x, y, φ)') \
            + ' | '.join('%-*d' % (width, i + 1) for i in indices)
        lines.append(header)
        lines.append('-' * len(header))
        for (label, _), row in zip(rows, cells):
            lines.append('%-*s | ' % (label_width, label)
                         + ' | '.join('%-*s' % (width, c) for c in row))
        lines.append('')
    return '\n'.join(lines).rstrip() + '\n'


def format_summary(summary):
    def value(key, scale=1.0, fmt='%.2f'):
        v = summary.get(key)
        return 'n/a' if v is None else fmt % (v * scale)
    lines = [
        'frames replayed %d, poses published %d (%.1f %%), matched to ground truth %d' % (
            summary['frames'], summary['poses'], 100.0 * summary['pose_fraction'],
            summary['matched_poses']),
        'position error: mean %s cm, max %s cm, RMS %s cm' % (
            value('position_error_mean_m', 100), value('position_error_max_m', 100),
            value('position_error_rms_m', 100)),
        'heading error:  mean %s°, max %s°, RMS %s°' % (
            value('heading_error_mean_deg'), value('heading_error_max_deg'),
            value('heading_error_rms_deg')),
    ]
    if summary.get('nees_coverage') is not None or 'availability' in summary:
        availability = summary.get('availability')
        lines.append('availability (posed / frames with every beacon visible) %s; NEES inside the '
                     '99%% region %s; poses > 10 cm off: %s' % (
                         'n/a' if availability is None else '%.1f %%' % (100 * availability),
                         value('nees_coverage', 100, '%.1f %%'), summary.get('gross_errors', 0)))
    if 'latency_mean_s' in summary:
        lines.append('latency image stamp -> pose: mean %s ms, p95 %s ms, max %s ms' % (
            value('latency_mean_s', 1e3, '%.1f'), value('latency_p95_s', 1e3, '%.1f'),
            value('latency_max_s', 1e3, '%.1f')))
    return '\n'.join(lines) + '\n'


def write_json(path, summary, overwrite=True):
    """Write the summary atomically (temp file + rename); refuse an existing file unless told."""
    if not overwrite and os.path.exists(path):
        raise FileExistsError('%s exists; not overwriting it' % path)
    directory = os.path.dirname(os.path.abspath(path))
    fd, temp = tempfile.mkstemp(dir=directory, prefix='.tmp-', suffix='.json')
    try:
        with os.fdopen(fd, 'w') as f:
            json.dump(summary, f, indent=2, sort_keys=True, allow_nan=False)
            f.write('\n')
        os.replace(temp, path)
    except BaseException:
        if os.path.exists(temp):
            os.unlink(temp)
        raise


def plot_trajectory(path, truth, estimates, beacons, waypoints=None, title='', truth_stamps=None,
                    estimate_stamps=None):
    """
    Plot a PNG like the paper's Fig. 12.

    The path (ground truth line, localized points, beacons, waypoints), the heading over time
    and, with stamps, the errors over time. truth / estimates (K, 3) / (M, 3) of (x, y, yaw rad).
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    truth = np.asarray(truth, dtype=float).reshape(-1, 3)
    estimates = np.asarray(estimates, dtype=float).reshape(-1, 3)
    beacons = np.asarray(beacons, dtype=float).reshape(-1, 3)
    with_errors = truth_stamps is not None and estimate_stamps is not None and len(estimates) > 0
    figure, axes = plt.subplots(1, 3 if with_errors else 2,
                                figsize=(18 if with_errors else 12, 5.2))
    path_axes, heading_axes = axes[0], axes[1]
    path_axes.plot(truth[:, 0], truth[:, 1], '-', color='0.4', lw=1.5, label='ground truth')
    path_axes.plot(estimates[:, 0], estimates[:, 1], '.', color='tab:red', ms=3, label='localized')
    path_axes.plot(beacons[:, 0], beacons[:, 1], '*', color='tab:blue', ms=14, label='beacons')
    if waypoints is not None and len(waypoints):
        waypoints = np.asarray(waypoints, dtype=float).reshape(-1, 3)
        path_axes.plot(waypoints[:, 0], waypoints[:, 1], 'o', mfc='none', mec='k', ms=9,
                       label='waypoints')
        for i, (x, y, _) in enumerate(waypoints):
            path_axes.annotate(str(i + 1), (x, y), textcoords='offset points', xytext=(6, 6))
    path_axes.set_xlabel('x (m)')
    path_axes.set_ylabel('y (m)')
    path_axes.set_aspect('equal', adjustable='datalim')
    path_axes.grid(True, alpha=0.3)
    path_axes.legend(loc='best', fontsize=8)
    path_axes.set_title('path')
    t_truth = (np.arange(len(truth)) if truth_stamps is None
               else (np.asarray(truth_stamps, dtype=np.int64) - np.min(truth_stamps)) * 1e-9)
    origin = np.min(truth_stamps) if truth_stamps is not None and len(truth_stamps) else 0
    t_est = (np.arange(len(estimates)) if estimate_stamps is None
             else (np.asarray(estimate_stamps, dtype=np.int64) - origin) * 1e-9)
    heading_axes.plot(t_truth, np.degrees(np.unwrap(truth[:, 2])) if len(truth) else [], '-',
                      color='0.4', label='ground truth')
    heading_axes.plot(t_est, _unwrap_near(np.degrees(estimates[:, 2]), t_est, t_truth,
                                          np.degrees(np.unwrap(truth[:, 2]))
                                          if len(truth) else None),
                      '.', color='tab:red', ms=3, label='localized')
    heading_axes.set_xlabel('time (s)' if truth_stamps is not None else 'frame')
    heading_axes.set_ylabel('heading (deg)')
    heading_axes.grid(True, alpha=0.3)
    heading_axes.legend(loc='best', fontsize=8)
    heading_axes.set_title('orientation')
    if with_errors:
        est_index, truth_index = match_by_stamp(estimate_stamps, truth_stamps)
        position, heading = pose_errors(estimates[est_index], truth[truth_index])
        error_axes = axes[2]
        error_axes.plot(t_est[est_index], 100.0 * position, '.', color='tab:red', ms=3,
                        label='position error (cm)')
        error_axes.set_xlabel('time (s)')
        error_axes.set_ylabel('position error (cm)', color='tab:red')
        error_axes.grid(True, alpha=0.3)
        heading_error_axes = error_axes.twinx()
        heading_error_axes.plot(t_est[est_index], heading, '.', color='tab:blue', ms=3)
        heading_error_axes.set_ylabel('heading error (deg)', color='tab:blue')
        error_axes.set_title('errors against ground truth')
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def _unwrap_near(estimate_deg, t_est, t_truth, truth_unwrapped_deg):
    """Shift each estimate by whole turns to sit next to the unwrapped ground truth at its time."""
    if truth_unwrapped_deg is None or len(truth_unwrapped_deg) == 0 or len(estimate_deg) == 0:
        return estimate_deg
    reference = np.interp(t_est, t_truth, truth_unwrapped_deg)
    return reference + wrap_angle(estimate_deg - reference, half_turn=180.0)
