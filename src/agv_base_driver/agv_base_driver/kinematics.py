"""
Differential-drive kinematics, command limits and encoder odometry with covariance (no ROS).

Conventions (REP-103): v forward (m/s), w counter-clockwise (rad/s); wheel speeds in rad/s,
positive when that wheel drives the robot forward; track_width is the distance between the wheel
contact points.
"""
import math
from dataclasses import dataclass

import numpy as np

from omni_common.angles import TWO_PI, wrap_angle


@dataclass(frozen=True)
class DiffDriveGeometry:
    wheel_radius: float
    track_width: float
    ticks_per_rev: int

    @property
    def meters_per_tick(self):
        return TWO_PI * self.wheel_radius / self.ticks_per_rev


def twist_to_wheel_speeds(v, w, geometry):
    """(v, w) -> (left, right) wheel angular speeds; works on scalars and arrays."""
    half = 0.5 * geometry.track_width
    return (v - w * half) / geometry.wheel_radius, (v + w * half) / geometry.wheel_radius


def wheel_speeds_to_twist(left, right, geometry):
    r = geometry.wheel_radius
    return 0.5 * r * (left + right), r * (right - left) / geometry.track_width


def saturate_wheel_speeds(left, right, max_wheel_speed):
    """Scale both wheels by the same factor so neither exceeds the limit: keeps the curvature."""
    peak = max(abs(left), abs(right))
    if peak <= max_wheel_speed or peak == 0.0:
        return left, right
    scale = max_wheel_speed / peak
    return left * scale, right * scale


@dataclass
class SpeedLimiter:
    """Velocity then acceleration limit on one axis, like diff_drive_controller's SpeedLimiter."""

    max_velocity: float
    max_acceleration: float

    def limit(self, target, previous, dt):
        target = min(max(target, -self.max_velocity), self.max_velocity)
        if self.max_acceleration > 0.0 and dt > 0.0:
            step = self.max_acceleration * dt
            target = min(max(target, previous - step), previous + step)
        return target


class CommandShaper:
    """Turns a requested twist into wheel set-points under velocity, acceleration, wheel limits."""

    def __init__(self, geometry, max_linear_velocity, max_angular_velocity,
                 max_linear_acceleration, max_angular_acceleration, max_wheel_speed):
        self.geometry = geometry
        self.linear = SpeedLimiter(max_linear_velocity, max_linear_acceleration)
        self.angular = SpeedLimiter(max_angular_velocity, max_angular_acceleration)
        self.max_wheel_speed = max_wheel_speed
        self.v = 0.0
        self.w = 0.0

    def step(self, target_v, target_w, dt):
        """Advance the ramp by ``dt``; returns (left, right) wheel speeds to command."""
        if not (math.isfinite(target_v) and math.isfinite(target_w)):
            target_v = target_w = 0.0
        self.v = self.linear.limit(target_v, self.v, dt)
        self.w = self.angular.limit(target_w, self.w, dt)
        left, right = saturate_wheel_speeds(*twist_to_wheel_speeds(self.v, self.w, self.geometry),
                                            self.max_wheel_speed)
        # What the wheels will really do after saturation, so the next ramp starts from it.
        self.v, self.w = wheel_speeds_to_twist(left, right, self.geometry)
        return left, right

    def stop(self):
        """Immediate zero (watchdog, e-stop, shutdown): safety outranks the deceleration ramp."""
        self.v = self.w = 0.0
        return 0.0, 0.0


def tick_delta(new, old, bits=32):
    """Difference of two wrapping signed counters of ``bits`` bits."""
    span = 1 << bits
    return ((new - old + (span >> 1)) % span) - (span >> 1)


def integrate_arc(x, y, yaw, ds, dyaw):
    """Exact pose update for a constant-curvature step of length ds turning by dyaw."""
    if abs(dyaw) < 1e-9:
        mid = yaw + 0.5 * dyaw
        return x + ds * math.cos(mid), y + ds * math.sin(mid), yaw + dyaw
    radius = ds / dyaw
    return (x + radius * (math.sin(yaw + dyaw) - math.sin(yaw)),
            y - radius * (math.cos(yaw + dyaw) - math.cos(yaw)),
            yaw + dyaw)


class WheelOdometry:
    """
    Integrates wheel travel into a pose with covariance.

    Wheel travel noise is modelled as variance proportional to the distance each wheel rolled
    (``wheel_variance_per_meter``, m^2 per m), propagated through the motion Jacobians, so the
    covariance grows with distance driven and faster when turning.
    """

    def __init__(self, geometry, wheel_variance_per_meter, speed_variance):
        self.geometry = geometry
        self.k = wheel_variance_per_meter
        self.speed_variance = speed_variance
        self.reset()

    def reset(self, x=0.0, y=0.0, yaw=0.0):
        self.x, self.y, self.yaw = x, y, yaw
        self.covariance = np.zeros((3, 3))
        self.v = self.w = 0.0
        self.distance = 0.0

    def update_distances(self, d_left, d_right):
        """Advance by wheel travel (m); returns nothing, read x/y/yaw/covariance after."""
        b = self.geometry.track_width
        ds = 0.5 * (d_left + d_right)
        dyaw = (d_right - d_left) / b
        mid = self.yaw + 0.5 * dyaw
        c, s = math.cos(mid), math.sin(mid)
        f_pose = np.array([[1.0, 0.0, -ds * s], [0.0, 1.0, ds * c], [0.0, 0.0, 1.0]])
        # d(pose)/d(d_left, d_right), midpoint approximation (Siegwart & Nourbakhsh 5.2.4).
        a = ds / (2.0 * b)
        f_wheels = np.array([[0.5 * c + a * s, 0.5 * c - a * s],
                             [0.5 * s - a * c, 0.5 * s + a * c],
                             [-1.0 / b, 1.0 / b]])
        wheel_cov = np.diag([self.k * abs(d_left), self.k * abs(d_right)])
        self.covariance = f_pose @ self.covariance @ f_pose.T + f_wheels @ wheel_cov @ f_wheels.T
        self.x, self.y, yaw = integrate_arc(self.x, self.y, self.yaw, ds, dyaw)
        self.yaw = wrap_angle(yaw)
        self.distance += abs(ds)

    def update_ticks(self, d_left_ticks, d_right_ticks):
        m = self.geometry.meters_per_tick
        self.update_distances(d_left_ticks * m, d_right_ticks * m)

    def set_wheel_speeds(self, left, right):
        self.v, self.w = wheel_speeds_to_twist(left, right, self.geometry)

    def pose_covariance_6x6(self, fixed_variance=1e-6):
        """ROS row-major 6x6 (x, y, z, roll, pitch, yaw); planar motion pins z/roll/pitch."""
        cov = np.diag([0.0, 0.0, fixed_variance, fixed_variance, fixed_variance, 0.0])
        index = np.array([0, 1, 5])
        cov[np.ix_(index, index)] = self.covariance
        return cov

    def twist_covariance_6x6(self, fixed_variance=1e-6):
        r, b = self.geometry.wheel_radius, self.geometry.track_width
        var_v = 0.5 * r * r * self.speed_variance  # (r/2)^2 * 2 wheels
        var_w = 2.0 * r * r * self.speed_variance / (b * b)
        return np.diag([var_v, fixed_variance, fixed_variance, fixed_variance,
                        fixed_variance, var_w])
