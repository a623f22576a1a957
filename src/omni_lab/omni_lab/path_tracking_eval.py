"""Closed-loop tracking figures against the simulator's truth; the path-vs-truth plot (no ROS)."""
import math

import numpy as np

from omni_navigation.path_following import distance_to_polyline


def rectangle(x0, y0, width, height):
    """Return the closed counter-clockwise rectangle from (x0, y0) heading +X: (5, 2) points."""
    return np.array([[x0, y0], [x0 + width, y0], [x0 + width, y0 + height], [x0, y0 + height],
                     [x0, y0]], dtype=float)


def corners_visited(truth_xy, waypoints, tolerance):
    """For each waypoint, whether the truth came within ``tolerance`` of it, in order."""
    truth_xy = np.asarray(truth_xy, dtype=float)[:, :2]
    visited, start = [], 0
    for point in np.asarray(waypoints, dtype=float)[:, :2]:
        distance = np.array([])
        if start < len(truth_xy):
            distance = np.hypot(*(truth_xy[start:] - point).T)
        hit = np.flatnonzero(distance <= tolerance)
        visited.append(bool(hit.size))
        if hit.size:
            start += int(hit[0])
    return visited


def tracking_summary(truth_xy, waypoints, corner_tolerance=0.1, moving=None):
    """Cross-track RMS / max of the true positions against the path and loop completion."""
    truth_xy = np.asarray(truth_xy, dtype=float)[:, :2]
    errors = distance_to_polyline(truth_xy, waypoints)
    if moving is not None:
        errors = errors[np.asarray(moving, dtype=bool)]
    visited = corners_visited(truth_xy, waypoints, corner_tolerance)
    return {
        'samples': int(errors.size),
        'cross_track_rms': float(np.sqrt(np.mean(errors ** 2))) if errors.size else math.nan,
        'cross_track_max': float(errors.max()) if errors.size else math.nan,
        'cross_track_p95': float(np.percentile(errors, 95)) if errors.size else math.nan,
        'corners_visited': int(sum(visited)),
        'corners': len(visited),
        'loop_completed': bool(all(visited)),
        'final_error': float(np.hypot(*(truth_xy[-1] - np.asarray(waypoints)[-1, :2])))
        if len(truth_xy) else math.nan,
    }


def position_errors(estimate_xy, truth_xy):
    return np.hypot(*(np.asarray(estimate_xy)[:, :2] - np.asarray(truth_xy)[:, :2]).T)


def interpolate_truth(truth_t, truth_xy, times):
    """Truth positions at ``times`` (linear; truth comes at 50 Hz)."""
    truth_xy = np.asarray(truth_xy, dtype=float)
    return np.stack([np.interp(times, truth_t, truth_xy[:, k]) for k in range(2)], axis=1)


def format_summary(summary):
    rows = [('cross-track RMS', '%.1f cm' % (100 * summary['cross_track_rms'])),
            ('cross-track max', '%.1f cm' % (100 * summary['cross_track_max'])),
            ('cross-track p95', '%.1f cm' % (100 * summary['cross_track_p95'])),
            ('corners visited', '%d / %d' % (summary['corners_visited'], summary['corners'])),
            ('loop completed', 'yes' if summary['loop_completed'] else 'NO'),
            ('final position error', '%.1f cm' % (100 * summary['final_error']))]
    for key, label in (('fused_rms', 'fused pose error RMS'),
                       ('camera_rms', 'localizer pose error RMS'),
                       ('obstacle_clearance', 'closest approach to obstacle'),
                       ('duration', 'duration')):
        if key in summary and summary[key] is not None:
            if key == 'duration':
                rows.append((label, '%.1f s' % summary[key]))
            else:  # pose errors are sub-centimetre: millimetres say more
                rows.append((label, '%.1f mm' % (1000.0 * summary[key])))
    width = max(len(label) for label, _ in rows)
    return '\n'.join('%-*s  %s' % (width, label, value) for label, value in rows)


def plot_tracking(path_png, waypoints, truth_xy, fused_xy=None, camera_xy=None, obstacles=(),
                  title='closed loop: path vs truth'):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    waypoints = np.asarray(waypoints)
    fig, ax = plt.subplots(figsize=(7, 6))
    ax.plot(waypoints[:, 0], waypoints[:, 1], 'k--', lw=1, label='path')
    truth_xy = np.asarray(truth_xy)
    if len(truth_xy):
        ax.plot(truth_xy[:, 0], truth_xy[:, 1], 'g-', lw=1.5, label='truth')
    if fused_xy is not None and len(fused_xy):
        fused_xy = np.asarray(fused_xy)
        ax.plot(fused_xy[:, 0], fused_xy[:, 1], 'b-', lw=0.8, alpha=0.7, label='fused pose')
    if camera_xy is not None and len(camera_xy):
        camera_xy = np.asarray(camera_xy)
        ax.plot(camera_xy[:, 0], camera_xy[:, 1], 'r.', ms=2, alpha=0.5, label='localizer pose')
    for x, y, r in obstacles:
        ax.add_patch(plt.Circle((x, y), r, color='orange', alpha=0.6))
    ax.plot([0.0, 1.67], [0.0, 0.0], 'm^', ms=9, label='beacons A, B')
    ax.set_aspect('equal')
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize=8)
    fig.tight_layout()
    fig.savefig(path_png, dpi=120)
    plt.close(fig)
    return path_png
