"""Offline test helpers: a unicycle robot, drifting odometry and a noisy delayed localizer."""
import math

import numpy as np

from omni_common.angles import wrap_angle
from omni_navigation.se2 import compose


def unicycle_step(pose, v, w, dt):
    x, y, yaw = pose
    if abs(w) < 1e-9:
        return np.array([x + v * dt * math.cos(yaw), y + v * dt * math.sin(yaw), yaw])
    r = v / w
    return np.array([x + r * (math.sin(yaw + w * dt) - math.sin(yaw)),
                     y - r * (math.cos(yaw + w * dt) - math.cos(yaw)),
                     float(wrap_angle(yaw + w * dt))])


class DriftingOdometry:
    """Odometry from the true increments with a scale error and a yaw-rate bias (seeded)."""

    def __init__(self, seed=0, scale_error=0.01, yaw_bias=0.002, noise=0.0005):
        self.rng = np.random.default_rng(seed)
        self.scale = 1.0 + scale_error
        self.yaw_bias = yaw_bias
        self.noise = noise
        self.pose = np.zeros(3)

    def advance(self, true_increment, dt):
        dx, dy, dyaw = true_increment
        noisy = np.array([dx * self.scale, dy * self.scale, dyaw + self.yaw_bias * dt])
        noisy += self.rng.normal(0.0, self.noise * math.sqrt(dt), 3)
        self.pose = compose(self.pose, noisy)
        return self.pose.copy()


class LaggedRobot:
    """Unicycle whose speeds follow the command through a first-order lag (motor + driver)."""

    def __init__(self, pose, time_constant=0.1):
        self.pose = np.array(pose, dtype=float)
        self.v = self.w = 0.0
        self.time_constant = time_constant

    def step(self, v_cmd, w_cmd, dt, substeps=5):
        h = dt / substeps
        alpha = 1.0 - math.exp(-h / self.time_constant)
        for _ in range(substeps):
            self.v += alpha * (v_cmd - self.v)
            self.w += alpha * (w_cmd - self.w)
            self.pose = unicycle_step(self.pose, self.v, self.w, h)
        return self.pose.copy()


def front_range(pose, obstacle, radius, mount=0.25, max_range=4.0):
    """Distance from a forward sensor at ``mount`` m ahead to a round obstacle on its axis."""
    x, y, yaw = pose
    sx, sy = x + mount * math.cos(yaw), y + mount * math.sin(yaw)
    dx, dy = obstacle[0] - sx, obstacle[1] - sy
    along = dx * math.cos(yaw) + dy * math.sin(yaw)
    across = -dx * math.sin(yaw) + dy * math.cos(yaw)
    if along <= 0.0 or abs(across) > radius:
        return math.inf
    distance = along - math.sqrt(radius ** 2 - across ** 2)
    return distance if distance <= max_range else math.inf


def run_follower(follower, start, duration, rate=20.0, pose_noise=0.0, seed=0,
                 obstacle=None, obstacle_active=lambda t: False, radius=0.1):
    """Run the closed loop in software; return times, true poses, commands."""
    rng = np.random.default_rng(seed)
    robot = LaggedRobot(start)
    times, poses, commands = [], [], []
    dt = 1.0 / rate
    for i in range(int(duration * rate)):
        t = i * dt
        measured = robot.pose + rng.normal(0.0, pose_noise, 3) * np.array([1.0, 1.0, 0.5])
        distance = math.inf
        if obstacle is not None and obstacle_active(t):
            distance = front_range(robot.pose, obstacle, radius)
        command = follower.step(measured, t, distance)
        robot.step(command.v, command.w, dt)
        times.append(t)
        poses.append(robot.pose.copy())
        commands.append(command)
        if command.done:
            break
    return np.array(times), np.array(poses), commands
