"""
Path following for a differential-drive robot: PID cross-track/heading or pure pursuit (no ROS).

The path is a polyline of waypoints in `map`. Progress is tracked segment by segment (never by
the nearest point of the whole path: a closed loop passes its start again at the end). Speed is
the smallest of: the speed limit, an acceleration ramp, a braking curve to the next sharp corner
or the goal (sqrt(2 a d), so the robot arrives instead of overshooting), a heading factor (turn
in place when the heading error is large) and the obstacle factor (linear from 1 at the
slow-down range to 0 at the stop range).

PID law (cross-track error e, left of the path positive; heading error eh = path - robot;
curvature feed-forward kappa on gently curved paths, see Polyline.reference):
    w = v kappa + kp_heading * eh - kp_cross * e - ki_cross * integral(e)
With e' = -v sin(eh) this is a damped second-order loop, e'' + kp_heading e' + v kp_cross e = 0:
the defaults (2.0, 3.0 at 0.3 m/s) are close to critical damping, i.e. no oscillation.
"""
import math
from dataclasses import dataclass

import numpy as np

from omni_common.angles import wrap_angle
from omni_common.params import ParamSpec, defaults_from

PID = 'pid'
PURE_PURSUIT = 'pure_pursuit'
CONTROLLERS = (PID, PURE_PURSUIT)

# The navigator node declares these; FollowerConfig takes its defaults from them.
FOLLOWER_PARAMETERS = [
    ParamSpec('controller', PID, 'path controller: %s' % ' or '.join(CONTROLLERS)),
    ParamSpec('max_linear_speed', 0.3, 'forward speed limit while following (m/s)', 0.01, 5.0),
    ParamSpec('min_linear_speed', 0.03,
              'creep speed when braking for a corner or the goal (m/s)', 0.0, 1.0),
    ParamSpec('max_angular_speed', 1.0, 'turn rate limit (rad/s)', 0.05, 10.0),
    ParamSpec('linear_acceleration', 0.5, 'speed-up ramp and braking curve (m/s^2)', 0.01, 10.0),
    ParamSpec('kp_heading', 2.0, 'heading error gain (rad/s per rad)', 0.0, 50.0),
    ParamSpec('kp_cross', 3.0, 'cross-track error gain (rad/s per m)', 0.0, 100.0),
    ParamSpec('ki_cross', 0.0, 'cross-track integral gain (rad/s per m s)', 0.0, 100.0),
    ParamSpec('integral_limit', 0.1, 'cross-track integral clamp (m s)', 0.0, 10.0),
    ParamSpec('max_cross_correction', 0.6, 'limit of the cross-track term (rad/s)', 0.0, 10.0),
    ParamSpec('lookahead', 0.3, 'pure pursuit lookahead distance (m)', 0.02, 5.0),
    ParamSpec('turn_in_place_angle', 0.6,
              'heading error above which the robot turns on the spot (rad)', 0.05, 3.2),
    ParamSpec('corner_angle', 0.3,
              'path turns sharper than this are stop-and-turn corners (rad)', 0.0, 3.2),
    ParamSpec('corner_tolerance', 0.02, 'a corner counts as reached this close (m)', 0.001, 1.0),
    ParamSpec('goal_tolerance', 0.05, 'the goal counts as reached this close (m)', 0.005, 2.0),
    ParamSpec('stop_distance', 0.3, 'obstacle nearer than this stops the robot (m)', 0.0, 10.0),
    ParamSpec('slowdown_distance', 0.8, 'obstacle nearer than this slows the robot (m)',
              0.0, 20.0),
]


class PathError(ValueError):
    """Not a usable path; the message says why."""


class Polyline:
    """Waypoints (N, 2) in map, N >= 2, no zero-length segments."""

    def __init__(self, points):
        points = np.asarray(points, dtype=float)
        if points.ndim != 2 or points.shape[1] < 2:
            raise PathError('a path needs (x, y) points, got an array of shape %s'
                            % (points.shape,))
        points = points[:, :2]
        if not np.all(np.isfinite(points)):
            raise PathError('path points must be finite numbers')
        keep = np.ones(len(points), dtype=bool)
        keep[1:] = np.hypot(*np.diff(points, axis=0).T) > 1e-6  # drop repeated points
        points = points[keep]
        if len(points) < 2:
            raise PathError('a path needs at least two distinct points')
        self.points = points
        delta = np.diff(points, axis=0)
        self.lengths = np.hypot(delta[:, 0], delta[:, 1])
        self.directions = delta / self.lengths[:, None]
        self.headings = np.arctan2(delta[:, 1], delta[:, 0])
        # Signed turn at the end of each segment (0 after the last).
        self.signed_turns = np.append(wrap_angle(np.diff(self.headings)), 0.0)
        self.turns = np.abs(self.signed_turns)

    @property
    def segment_count(self):
        return len(self.lengths)

    @property
    def length(self):
        return float(self.lengths.sum())

    def project(self, segment, position):
        """(along, cross) of ``position`` on segment: along from its start, cross left positive."""
        offset = np.asarray(position[:2], dtype=float) - self.points[segment]
        d = self.directions[segment]
        return float(offset @ d), float(d[0] * offset[1] - d[1] * offset[0])

    def reference(self, segment, along, corner_angle):
        """
        Path heading and curvature at ``along`` on ``segment``.

        A gentle vertex (turn <= corner_angle, e.g. a taught curve) is rounded: the heading
        blends linearly over the half segments either side of it and the curvature is that
        blend's rate, the feed-forward a PID needs to follow a curve without lagging outside it.
        Sharp corners are not rounded: the robot stops and turns there.
        """
        length = self.lengths[segment]
        fraction = min(max(along / length, 0.0), 1.0)
        heading, curvature = float(self.headings[segment]), 0.0
        if fraction > 0.5 and self.turns[segment] <= corner_angle:
            turn = float(self.signed_turns[segment])
            heading += turn * (fraction - 0.5)
            curvature = turn / length
        elif fraction < 0.5 and segment > 0 and self.turns[segment - 1] <= corner_angle:
            turn = float(self.signed_turns[segment - 1])
            heading -= turn * (0.5 - fraction)
            curvature = turn / length
        return heading, curvature

    def point_at(self, segment, along):
        """Return the point ``along`` metres past the start of ``segment`` (or of a later one)."""
        while segment < self.segment_count - 1 and along > self.lengths[segment]:
            along -= self.lengths[segment]
            segment += 1
        along = min(along, self.lengths[segment])
        return self.points[segment] + along * self.directions[segment]


def distance_to_polyline(positions, points):
    """Unsigned distance of each of (P, 2) positions to the polyline through (N, 2) points."""
    positions = np.asarray(positions, dtype=float)[:, None, :2]
    a, b = np.asarray(points, dtype=float)[:-1, :2], np.asarray(points, dtype=float)[1:, :2]
    ab = b - a
    denom = np.maximum((ab ** 2).sum(axis=1), 1e-12)
    s = np.clip(((positions - a) * ab).sum(axis=2) / denom, 0.0, 1.0)
    closest = a + s[..., None] * ab
    return np.sqrt(((positions - closest) ** 2).sum(axis=2)).min(axis=1)


def obstacle_speed_scale(distance, stop_distance, slowdown_distance):
    """
    1 when the nearest obstacle is beyond slowdown_distance, 0 inside stop_distance.

    REP-117 ranges: +inf = nothing in range, -inf = contact (a bumper); NaN is not a reading and
    is treated as clear here (the node reports it as bad input instead).
    """
    if math.isnan(distance) or distance == math.inf:
        return 1.0
    if distance <= stop_distance:
        return 0.0
    if distance >= slowdown_distance or slowdown_distance <= stop_distance:
        return 1.0
    return (distance - stop_distance) / (slowdown_distance - stop_distance)


@dataclass
@defaults_from(FOLLOWER_PARAMETERS)
class FollowerConfig:
    controller: str
    max_linear_speed: float
    min_linear_speed: float              # so a corner or the goal is reached
    max_angular_speed: float
    linear_acceleration: float
    kp_heading: float
    kp_cross: float
    ki_cross: float
    integral_limit: float                # anti-windup
    max_cross_correction: float          # caps -kp_cross*e so a far start does not spin
    lookahead: float
    turn_in_place_angle: float
    corner_angle: float                  # a turn sharper than this brakes to a stop first
    corner_tolerance: float
    goal_tolerance: float
    stop_distance: float
    slowdown_distance: float


@dataclass
class FollowCommand:
    v: float
    w: float
    cross_track: float = 0.0
    heading_error: float = 0.0
    segment: int = 0
    done: bool = False
    blocked: bool = False
    speed_scale: float = 1.0


class PathFollower:
    def __init__(self, config=None):
        self.config = config or FollowerConfig()
        if self.config.controller not in CONTROLLERS:
            raise PathError("controller must be one of %s, got '%s'"
                            % (', '.join(CONTROLLERS), self.config.controller))
        self.path = None
        self.reset()

    def reset(self):
        self.segment = 0
        self.done = False
        self._integral = 0.0
        self._last_t = None
        self._last_v = 0.0

    def reset_speed(self):
        """Forget the speed ramp (the robot was held still by someone else)."""
        self._last_t = None
        self._last_v = 0.0

    def set_path(self, points):
        self.path = Polyline(points)
        self.reset()

    @property
    def has_path(self):
        return self.path is not None

    def _advance(self, position):
        """Move to the next segment once this one's end is reached; True at the goal."""
        c, path = self.config, self.path
        while True:
            along, _ = path.project(self.segment, position)
            remaining = path.lengths[self.segment] - along
            last = self.segment == path.segment_count - 1
            if last:
                end = path.points[-1]
                return remaining <= 0.0 or math.hypot(position[0] - end[0], position[1] - end[1]) \
                    <= c.goal_tolerance
            tolerance = c.corner_tolerance if path.turns[self.segment] > c.corner_angle \
                else max(c.corner_tolerance, c.lookahead if c.controller == PURE_PURSUIT else 0.0)
            if remaining > tolerance:
                return False
            self.segment += 1
            self._integral = 0.0

    def _braking_distance(self, position):
        """Distance to the next point where the robot must stop (sharp corner or goal)."""
        path, c = self.path, self.config
        along, _ = path.project(self.segment, position)
        distance = path.lengths[self.segment] - along
        for segment in range(self.segment, path.segment_count):
            if segment > self.segment:
                distance += path.lengths[segment]
            if path.turns[segment] > c.corner_angle or segment == path.segment_count - 1:
                return max(distance, 0.0)
        return max(distance, 0.0)

    def step(self, pose, t, obstacle_distance=math.inf):
        """Command (v, w) for the robot at ``pose`` = (x, y, yaw) in map at time ``t`` (s)."""
        c = self.config
        dt = 0.0 if self._last_t is None else min(max(t - self._last_t, 0.0), 0.5)
        self._last_t = t
        if self.path is None or self.done:
            self._last_v = 0.0
            return FollowCommand(0.0, 0.0, segment=self.segment, done=self.done)
        x, y, yaw = (float(value) for value in pose)
        if self._advance((x, y)):
            self.done = True
            self._last_v = 0.0
            return FollowCommand(0.0, 0.0, segment=self.segment, done=True)
        path = self.path
        along, cross = path.project(self.segment, (x, y))
        heading, curvature = path.reference(self.segment, along, c.corner_angle)
        heading_error = float(wrap_angle(heading - yaw))
        self._integral = float(np.clip(self._integral + cross * dt, -c.integral_limit,
                                       c.integral_limit))

        if c.controller == PURE_PURSUIT:
            target = path.point_at(self.segment, max(along, 0.0) + c.lookahead)
            dx, dy = target[0] - x, target[1] - y
            alpha = float(wrap_angle(math.atan2(dy, dx) - yaw))
            steer_error = alpha
        else:
            steer_error = heading_error

        # Speed: limit, ramp, brake to the next stop point, turn factor, obstacle factor.
        brake = math.sqrt(2.0 * c.linear_acceleration * self._braking_distance((x, y)))
        v = min(c.max_linear_speed, self._last_v + c.linear_acceleration * dt,
                max(brake, c.min_linear_speed))
        turning = abs(steer_error) > c.turn_in_place_angle
        if turning:
            v = 0.0
        else:
            # Fades to zero at the turn-in-place angle
            # (full speed below half of it), so the robot does not drift sideways leaving a corner.
            v *= min(1.0, 2.0 * (1.0 - abs(steer_error) / c.turn_in_place_angle))
        # The ramp keeps the unscaled speed: feeding the scaled one back would compound the
        # scale with the ramp and stop the robot far outside stop_distance.
        nominal_v = v
        scale = obstacle_speed_scale(obstacle_distance, c.stop_distance, c.slowdown_distance)
        v *= scale
        # Near the stop range the scaled speed only creeps asymptotically: call it a stop.
        blocked = scale == 0.0 or (scale < 1.0 and v < 0.5 * c.min_linear_speed and not turning)
        if blocked:
            v = 0.0

        if c.controller == PURE_PURSUIT and not turning:
            distance = max(math.hypot(target[0] - x, target[1] - y), 1e-3)
            w = 2.0 * v * math.sin(steer_error) / distance
            if v < c.min_linear_speed:
                w = c.kp_heading * steer_error  # creeping or stopped: steer directly
        elif turning:
            w = c.kp_heading * steer_error
        else:
            correction = float(np.clip(c.kp_cross * cross + c.ki_cross * self._integral,
                                       -c.max_cross_correction, c.max_cross_correction))
            w = v * curvature + c.kp_heading * heading_error - correction
        w = float(np.clip(w, -c.max_angular_speed, c.max_angular_speed))
        if blocked:
            w = 0.0  # a blocked robot holds still: turning on the spot can sweep into the obstacle
        self._last_v = nominal_v
        return FollowCommand(v, w, cross_track=cross, heading_error=heading_error,
                             segment=self.segment, blocked=blocked, speed_scale=scale)
