"""
The paper's experiment paths: Table 1 / Table 2 "actual coordinates" as waypoints.

They are joined by a smooth drivable (C2) path sampled at a fixed frame rate with the waypoint
frames exactly on the waypoints. Position and heading are interpolated by clamped cubic splines in
time (the robot starts and stops at rest), each leg lasting long enough for the cruise speed and
the yaw-rate limit, and rounded to whole frames. No rclpy here.
"""
import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

# (x m, y m, heading deg) in the map frame, from the paper's Tables 1 and 2 ("Actual Coordinates").
EXPERIMENT_1 = ((1.31, 1.35, 45.0), (2.00, 1.88, 68.0), (2.46, 2.67, 74.0), (2.34, 2.93, 144.0),
                (1.35, 3.45, 162.0), (0.66, 3.00, 271.0), (0.00, 1.94, 135.0),
                (-0.92, 1.33, 137.0))
EXPERIMENT_2 = ((2.12, 1.06, 166.0), (2.05, 1.21, 168.0), (1.53, 1.58, 173.0), (1.07, 1.75, 176.0),
                (0.52, 1.93, 179.0), (0.06, 1.73, 188.0), (-0.32, 0.51, 211.0),
                (-0.78, 1.22, 218.0))
EXPERIMENTS = {'experiment1': EXPERIMENT_1, 'experiment2': EXPERIMENT_2}


def mirrored(waypoints):
    """Reflect the run in the AB line: y -> -y, heading -> -heading."""
    return tuple((x, -y, -heading) for x, y, heading in waypoints)


@dataclass(frozen=True)
class TrajectorySample:
    t: np.ndarray        # (N,) s since the start of the run
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray      # rad, continuous (unwrapped)
    vx: np.ndarray       # map-frame velocity, m/s
    vy: np.ndarray
    yaw_rate: np.ndarray  # rad/s


class Trajectory:
    """
    Smooth path through waypoints [(x, y, heading_deg), ...].

    ``speed`` (m/s) and ``max_yaw_rate`` (rad/s) set each leg's duration; the robot holds still
    for ``lead_in`` s before the first waypoint and ``lead_out`` s after the last. With
    ``stop_at_waypoints`` the robot comes to rest at every waypoint and each leg is its own
    clamped spline: a leg between two waypoints at the same place is a turn in place, a leg
    between two of the same heading a straight line (what a mounting calibration drives); the
    headings are then taken as written, so 0 -> 360 deg is one full turn.
    """

    def __init__(self, waypoints, speed=0.3, max_yaw_rate=0.6, rate_hz=10.0, lead_in=1.0,
                 lead_out=1.0, stop_at_waypoints=False):
        table = np.asarray(waypoints, dtype=float)
        if table.ndim != 2 or table.shape[1] != 3 or len(table) < 2 \
                or not np.all(np.isfinite(table)):
            raise ValueError('waypoints must be at least two finite (x, y, heading_deg) rows')
        if not (speed > 0 and max_yaw_rate > 0 and rate_hz > 0 and lead_in >= 0 and lead_out >= 0):
            raise ValueError('speed, max_yaw_rate and rate_hz must be > 0; lead_in/out >= 0')
        self.waypoints = table
        self.rate_hz = float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        # Shortest turn between consecutive table headings; stopping at each, the headings as
        # written (0 -> 360 is a full turn in place).
        self._yaw_knots = np.radians(table[:, 2])
        if not stop_at_waypoints:
            self._yaw_knots = np.unwrap(self._yaw_knots)
        legs = np.hypot(np.diff(table[:, 0]), np.diff(table[:, 1]))
        turns = np.abs(np.diff(self._yaw_knots))
        # A clamped spline peaks above the mean leg speed; 1.3 keeps the peak near `speed`.
        durations = np.maximum(1.3 * legs / speed, 1.3 * turns / max_yaw_rate)
        leg_frames = np.maximum(np.ceil(durations * self.rate_hz - 1e-9), 1).astype(int)
        first = int(round(lead_in * self.rate_hz))
        self.waypoint_frames = first + np.concatenate([[0], np.cumsum(leg_frames)])
        self.frame_count = int(self.waypoint_frames[-1] + round(lead_out * self.rate_hz) + 1)
        knot_times = self.waypoint_frames * self.dt
        self._t0, self._t1 = knot_times[0], knot_times[-1]
        self._knot_times = knot_times
        columns = (table[:, 0], table[:, 1], self._yaw_knots)
        if stop_at_waypoints:
            self._legs = [[CubicSpline(knot_times[i:i + 2], values[i:i + 2], bc_type='clamped')
                           for values in columns] for i in range(len(table) - 1)]
        else:
            self._legs = [[CubicSpline(knot_times, values, bc_type='clamped')
                           for values in columns]]

    @property
    def duration(self):
        return (self.frame_count - 1) * self.dt

    def frame_times(self):
        return np.arange(self.frame_count) * self.dt

    def sample(self, t):
        """Pose and velocity at time(s) t; held at the end waypoints outside the driven span."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        moving = (t > self._t0) & (t < self._t1)
        clamped = np.clip(t, self._t0, self._t1)
        leg = np.clip(np.searchsorted(self._knot_times, clamped, side='right') - 1, 0,
                      len(self._legs) - 1)
        position, rates = np.zeros((3, t.size)), np.zeros((3, t.size))
        for index, splines in enumerate(self._legs):
            mine = leg == index
            for axis, spline in enumerate(splines):
                position[axis, mine] = spline(clamped[mine])
                rates[axis, mine] = np.where(moving[mine], spline(clamped[mine], 1), 0.0)
        return TrajectorySample(t, position[0], position[1], position[2], *rates)

    def waypoint_headings(self):
        """Table headings (rad, unwrapped as the spline uses them)."""
        return self._yaw_knots.copy()


def figure_eight(centre=(0.83, 1.5), half_size=(1.3, 0.8), loops=1, points_per_loop=16,
                 turn_per_metre=2.0):
    """
    Waypoints (x, y, heading_deg) on a figure-eight (x = sin t, y = sin 2t, scaled).

    The heading turns by ``turn_per_metre`` rad per metre of path, always the same way: with a
    Trajectory whose max_yaw_rate / speed equals that ratio, the robot reaches its top speed and
    its top yaw rate on every leg together.
    """
    t = np.linspace(0.0, 2.0 * math.pi * loops, points_per_loop * loops + 1)
    x = centre[0] + half_size[0] * np.sin(t)
    y = centre[1] + half_size[1] * np.sin(2.0 * t)
    legs = np.hypot(np.diff(x), np.diff(y))
    heading = np.degrees(turn_per_metre * np.concatenate([[0.0], np.cumsum(legs)]))
    return tuple((float(a), float(b), float(c)) for a, b, c in zip(x, y, heading))


def mounting_drive(start=(0.83, 1.0), heading_deg=0.0, turn_deg=360.0, line=1.8):
    """
    Waypoints of a mounting calibration drive: a turn in place, then a straight line forward.

    Drive them with ``Trajectory(..., stop_at_waypoints=True)``. The defaults stand the robot
    between the paper's beacons, 1 m off their line, and drive parallel to it.
    """
    x, y = start
    end = heading_deg + turn_deg
    along = math.radians(end)
    return ((x, y, heading_deg), (x, y, end),
            (x + line * math.cos(along), y + line * math.sin(along), end))
