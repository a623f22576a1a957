"""
Waypoint/taught path YAML files and the teach recorder (no ROS).

File format (yaml.safe_load, validated on load):

    frame_id: map            # optional, must be 'map' when given
    closed: false            # optional: true appends the first point at the end (a loop)
    waypoints:               # at least two [x, y] or [x, y, yaw] entries, metres / radians
      - [0.0, 0.6]
      - [2.0, 0.6, 1.5708]
    taught:                  # optional metadata written by teach mode
      stamp: 1718000000.0
      points: 42
"""
import math
import os

import numpy as np
import yaml

from omni_common.safe_files import SafeFileError, load_yaml_file


class PathFileError(ValueError):
    """A path file that cannot be used; the message names the file and the problem."""


def parse_path(data, where='path'):
    """Validate a loaded YAML mapping; return (N, 3) waypoints (yaw NaN where not given)."""
    if not isinstance(data, dict):
        raise PathFileError('%s: expected a mapping with a "waypoints" list' % where)
    frame = data.get('frame_id', 'map')
    if frame != 'map':
        raise PathFileError("%s: frame_id must be 'map', got %r" % (where, frame))
    closed = data.get('closed', False)
    if not isinstance(closed, bool):
        raise PathFileError('%s: "closed" must be true or false' % where)
    waypoints = data.get('waypoints')
    if not isinstance(waypoints, list) or len(waypoints) < 2:
        raise PathFileError('%s: "waypoints" must be a list of at least two [x, y] or [x, y, yaw]'
                            % where)
    rows = []
    for i, point in enumerate(waypoints):
        if not isinstance(point, (list, tuple)) or len(point) not in (2, 3) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in point):
            raise PathFileError('%s: waypoint %d must be [x, y] or [x, y, yaw] numbers, got %r'
                                % (where, i, point))
        if not all(math.isfinite(v) for v in point):
            raise PathFileError('%s: waypoint %d is not finite: %r' % (where, i, point))
        rows.append([float(point[0]), float(point[1]),
                     float(point[2]) if len(point) == 3 else math.nan])
    array = np.array(rows)
    if closed and np.hypot(*(array[0, :2] - array[-1, :2])) > 1e-9:
        array = np.vstack([array, array[:1]])
    if np.all(np.hypot(*np.diff(array[:, :2], axis=0).T) < 1e-6):
        raise PathFileError('%s: all waypoints are at the same place' % where)
    return array


def load_path(path):
    """(N, 3) waypoints from a YAML file; PathFileError with a clear message otherwise."""
    try:
        data = load_yaml_file(path)
    except SafeFileError as exc:
        raise PathFileError(str(exc)) from None
    return parse_path(data, where=path)


def free_path(path):
    """``path`` if nothing is there, else the first free ``stem-N.ext``: never overwrite."""
    if not os.path.exists(path):
        return path
    stem, ext = os.path.splitext(path)
    n = 1
    while os.path.exists('%s-%d%s' % (stem, n, ext)):
        n += 1
    return '%s-%d%s' % (stem, n, ext)


def save_path(path, waypoints, overwrite=False, metadata=None):
    """
    Write waypoints (N, 2|3) as a path YAML; returns the file name actually written.

    Without ``overwrite`` an existing file is kept and the next free ``name-N.yaml`` is used.
    """
    waypoints = np.asarray(waypoints, dtype=float)
    target = path if overwrite else free_path(path)
    directory = os.path.dirname(os.path.abspath(target))
    os.makedirs(directory, exist_ok=True)
    rows = []
    for row in waypoints:
        values = [round(float(v), 4) for v in row[:3] if math.isfinite(v)]
        rows.append(values[:3] if len(values) >= 2 else values)
    data = {'frame_id': 'map', 'closed': False, 'waypoints': rows}
    if metadata:
        data['taught'] = dict(metadata)
    temporary = target + '.tmp'
    with open(temporary, 'w') as f:
        f.write('# Path for omni_navigation (x, y[, yaw] in map, m / rad).\n')
        yaml.safe_dump(data, f, default_flow_style=None, sort_keys=False)
    os.replace(temporary, target)  # a crash mid-write never leaves half a file
    return target


class TeachRecorder:
    """
    Keeps the localized poses of a hand-driven run, one every ``spacing`` metres.

    Turning on the spot adds no point: a few-millimetre segment would carry a random heading.
    """

    def __init__(self, spacing=0.05):
        self.spacing = spacing
        self.clear()

    def clear(self):
        self._points = []

    def add(self, x, y, yaw):
        """Record the pose if it moved far enough from the last kept one; True if kept."""
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            return False
        if self._points:
            lx, ly, _ = self._points[-1]
            if math.hypot(x - lx, y - ly) < self.spacing:
                return False
        self._points.append((float(x), float(y), float(yaw)))
        return True

    def finish(self, x, y, yaw):
        """Keep the final pose (where the teacher stopped) as the last point."""
        if self._points and math.hypot(x - self._points[-1][0], y - self._points[-1][1]) \
                < 0.2 * self.spacing:
            return
        if all(math.isfinite(v) for v in (x, y, yaw)):
            self._points.append((float(x), float(y), float(yaw)))

    @property
    def points(self):
        return np.array(self._points, dtype=float).reshape(-1, 3)

    @property
    def length(self):
        p = self.points
        return float(np.hypot(*np.diff(p[:, :2], axis=0).T).sum()) if len(p) > 1 else 0.0


def smooth_path(points, window=5):
    """
    Smooth (N, 2|3) path points by a moving average over ``window`` neighbours, ends kept.

    Localization noise on taught points (~1 cm at 5 cm spacing) would otherwise give every
    segment a different heading and the follower would brake at each one as at a corner.
    """
    points = np.asarray(points, dtype=float)
    window = int(window) | 1  # odd, centred
    if len(points) < 3 or window < 3:
        return points.copy()
    half = min(window // 2, (len(points) - 1) // 2)
    window = 2 * half + 1
    xy = points[:, :2]
    # Odd reflection about the end points keeps them fixed and the end directions unbiased.
    padded = np.vstack([2 * xy[0] - xy[half:0:-1], xy, 2 * xy[-1] - xy[-2:-half - 2:-1]])
    kernel = np.ones(window) / window
    smoothed = np.stack([np.convolve(padded[:, k], kernel, mode='valid') for k in range(2)],
                        axis=1)
    out = points.copy()
    out[:, :2] = smoothed
    return out
