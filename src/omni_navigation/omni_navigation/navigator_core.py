"""
The navigator node without ROS: operation modes, path following and the obstacle stop (§5).

The ``navigator`` node converts messages, keeps the files and calls this. Inputs go in with the
time they arrived (s, the node's clock); ``control`` gives the command of one control period
with its diagnostics; ``switch`` changes the operation mode and says what the node must publish
or save (the path now followed, the path just taught).
"""
import math
from dataclasses import dataclass, field

from omni_common.diagnostics import OK, WARN
from omni_common.params import ParameterError, ParamSpec, config_from
from omni_navigation.modes import (AUTONOMOUS, IDLE, MODE_PARAMETERS, ModeConfig, ModeMachine,
                                   MODES, PLAYBACK, SOURCE_FOLLOW, SOURCE_TELEOP, TEACH)
from omni_navigation.path_files import smooth_path, TeachRecorder
from omni_navigation.path_following import (FOLLOWER_PARAMETERS, FollowerConfig,
                                            obstacle_speed_scale,
                                            PathError, PathFollower)

PARAMETERS = [
    ParamSpec('initial_mode', IDLE, 'mode at start: one of %s' % ', '.join(MODES)),
    ParamSpec('path_file', '',
              'waypoint YAML followed in autonomous mode (empty: wait for the path topic)'),
    ParamSpec('taught_path_file', 'taught_path.yaml',
              'taught path YAML: loaded at start if it exists; saves go to the next free '
              'name-N.yaml'),
    ParamSpec('auto_save_taught_path', True, 'save the taught path when teach mode ends'),
    ParamSpec('teach_spacing', 0.05, 'distance between recorded teach points (m)', 0.005, 5.0),
    ParamSpec('teach_smoothing_window', 7,
              'moving-average window over taught points (points, odd)', 1, 101),
    ParamSpec('pose_topic', 'agv/pose_fused', 'robot pose in map (PoseWithCovarianceStamped)'),
    ParamSpec('odom_topic', 'odom', 'odometry, for the measured speed'),
    ParamSpec('teleop_topic', 'cmd_vel_teleop', 'hand-driving input (geometry_msgs/Twist)'),
    ParamSpec('cmd_vel_topic', 'cmd_vel', 'velocity command output (geometry_msgs/Twist)'),
    ParamSpec('path_topic', 'navigator/path',
              'path input for autonomous mode (nav_msgs/Path, map)'),
    ParamSpec('front_range_topics', ['range/front'],
              'forward-looking range sensors (sensor_msgs/Range)'),
    ParamSpec('rear_range_topics', ['range/rear'],
              'backward-looking range sensors (sensor_msgs/Range)'),
    ParamSpec('front_bumper_topics', ['bumper/front'], 'front bumpers (Range, -inf = contact)'),
    ParamSpec('rear_bumper_topics', ['bumper/rear'], 'rear bumpers (Range, -inf = contact)'),
    ParamSpec('range_timeout', 1.0, 'range readings older than this are ignored (s)', 0.05, 60.0),
    ParamSpec('map_frame', 'map', 'frame of the pose and the paths'),
    ParamSpec('control_rate', 20.0, 'command rate (Hz)', 1.0, 200.0),
    ParamSpec('pose_timeout', 0.5,
              'following stops when the pose is older than this (s)', 0.05, 10.0),
] + FOLLOWER_PARAMETERS + [
    ParamSpec('teleop_max_linear_speed', 0.5, 'teleop speed limit (m/s)', 0.0, 5.0),
    ParamSpec('teleop_max_angular_speed', 1.5, 'teleop turn rate limit (rad/s)', 0.0, 10.0),
] + MODE_PARAMETERS


@dataclass
class Control:
    """One control period: the command and the diagnostics that go with it."""

    v: float
    w: float
    level: int
    message: str
    values: dict = field(default_factory=dict)
    goal_reached_now: bool = False      # the goal was reached in this period (log it once)


@dataclass
class Switch:
    """What a mode request did: ``result`` (ModeMachine's), what to publish and save."""

    result: object
    active_path: object = None          # the path now followed (playback / autonomous)
    taught: object = None               # TeachOutcome when teach mode ended


@dataclass
class TeachOutcome:
    """The end of teach mode: the smoothed path (None when too short to be one)."""

    points: int
    length: float
    path: object = None


class NavigatorCore:
    """The navigator node's state and logic; ``prm`` is the namespace of PARAMETERS."""

    def __init__(self, prm, given_path=None, taught_path=None, now=0.0):
        if prm.initial_mode not in MODES:
            raise ParameterError("parameter 'initial_mode' must be one of %s, got '%s'"
                                 % (', '.join(MODES), prm.initial_mode))
        if prm.slowdown_distance < prm.stop_distance:
            raise ParameterError('slowdown_distance must not be below stop_distance')
        self.prm = prm
        try:
            self.follower = PathFollower(config_from(FollowerConfig, prm))
        except PathError as exc:
            raise ParameterError("parameter 'controller': %s" % exc) from None
        self.given_path = given_path
        self.taught_path = taught_path
        self.recorder = TeachRecorder(prm.teach_spacing)
        self.machine = ModeMachine(config_from(ModeConfig, prm), now=now)
        self.front_topics = list(prm.front_range_topics) + list(prm.front_bumper_topics)
        self.rear_topics = list(prm.rear_range_topics) + list(prm.rear_bumper_topics)
        self.pose = self.pose_time = None
        self.measured_speed = None
        self.measured_turn_rate = 0.0
        self.teleop = (0.0, 0.0)
        self.teleop_time = None
        self.ranges = {}  # topic -> (distance, receive time)
        self.goal_reached = False

    @property
    def mode(self):
        """Return the current operation mode."""
        return self.machine.mode

    # ------------------------------------------------------------------ inputs
    def on_pose(self, t, pose):
        """Take the robot's pose (x, y, yaw) in map at time ``t``; teach mode records it."""
        self.pose, self.pose_time = pose, t
        if self.machine.mode == TEACH and not self.machine.stopping:
            self.recorder.add(*pose)

    def on_odometry(self, v, w):
        """Take the measured speed and turn rate (finite)."""
        self.measured_speed, self.measured_turn_rate = v, w

    def on_teleop(self, v, w, now):
        """Take a hand-driving command (finite) received at ``now``."""
        self.teleop, self.teleop_time = (v, w), now

    def on_range(self, topic, distance, now):
        """Take a range reading (not NaN; -inf is a bumper contact) from ``topic``."""
        self.ranges[topic] = (distance, now)

    def on_path(self, points):
        """Take a new validated path; True when autonomous mode must restart on it."""
        self.given_path = points
        return self.machine.mode == AUTONOMOUS

    # ------------------------------------------------------------------ modes
    def switch(self, mode, now):
        """Request ``mode``; on success the node publishes zero at once (the machine holds it)."""
        left = self.machine.mode
        result = self.machine.request(mode, now, has_taught_path=self.taught_path is not None,
                                      has_path=self.given_path is not None)
        if not result.ok:
            return Switch(result)
        switch = Switch(result)
        if left == TEACH:
            switch.taught = self.finish_teach()
        if mode == TEACH:
            self.recorder.clear()
        self.goal_reached = False
        active = {PLAYBACK: self.taught_path, AUTONOMOUS: self.given_path}.get(mode)
        if active is not None:
            self.follower.set_path(active)
            switch.active_path = active
        return switch

    def finish_teach(self):
        """End teach mode: the recorded points smoothed into the taught path, if long enough."""
        if self.pose is not None:
            self.recorder.finish(*self.pose)
        points = self.recorder.points
        outcome = TeachOutcome(len(points), self.recorder.length)
        if len(points) < 2 or self.recorder.length < 2 * self.prm.teach_spacing:
            return outcome
        self.taught_path = outcome.path = smooth_path(points, self.prm.teach_smoothing_window)
        return outcome

    # ------------------------------------------------------------------ control
    def nearest(self, topics, now):
        """Return the nearest fresh range among ``topics`` (inf when none)."""
        distances = [d
                     for d, t in (self.ranges.get(topic, (math.inf, -math.inf))
                                  for topic in topics)
                     if now - t <= self.prm.range_timeout]
        return min(distances, default=math.inf)

    def control(self, now):
        """Compute the command of one control period and its diagnostics."""
        prm = self.prm
        mode = self.machine.mode
        source = self.machine.source(now, self.measured_speed, self.measured_turn_rate)
        front, rear = self.nearest(self.front_topics, now), self.nearest(self.rear_topics, now)
        values = {'mode': mode, 'stopping': self.machine.stopping, 'source': source,
                  'front_obstacle': front, 'rear_obstacle': rear}
        control = Control(0.0, 0.0, OK, mode, values)
        if source == SOURCE_TELEOP:
            if self.machine.teleop_fresh(now, self.teleop_time):
                v = max(-prm.teleop_max_linear_speed,
                        min(prm.teleop_max_linear_speed, self.teleop[0]))
                control.w = max(-prm.teleop_max_angular_speed,
                                min(prm.teleop_max_angular_speed, self.teleop[1]))
                scale = obstacle_speed_scale(front if v > 0 else rear, prm.stop_distance,
                                             prm.slowdown_distance)
                control.v = v * scale
                if scale == 0.0:
                    control.level, control.message = WARN, '%s: obstacle, stopped' % mode
            else:
                control.message = '%s: no teleop (watchdog)' % mode
        elif source == SOURCE_FOLLOW:
            self._follow(now, front, control)
        elif self.machine.stopping:
            control.message = '%s: stopping before the switch' % mode
        values['goal_reached'] = self.goal_reached
        return control

    def _follow(self, now, front, control):
        mode = self.machine.mode
        pose_age = math.inf if self.pose_time is None else now - self.pose_time
        if pose_age > self.prm.pose_timeout:
            control.level, control.message = WARN, '%s: no pose for %.1f s, holding still' % (
                mode, min(pose_age, 1e6))
            self.follower.reset_speed()
            return
        command = self.follower.step(self.pose, now, front)
        control.v, control.w = command.v, command.w
        control.values.update(cross_track=command.cross_track,
                              heading_error=command.heading_error, segment=command.segment,
                              speed_scale=command.speed_scale)
        if command.done:
            control.goal_reached_now = not self.goal_reached
            self.goal_reached = True
            control.message = '%s: goal reached' % mode
        elif command.blocked:
            control.level, control.message = WARN, '%s: obstacle at %.2f m, stopped' % (
                mode, front)
