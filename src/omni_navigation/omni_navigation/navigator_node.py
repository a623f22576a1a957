"""
`navigator` node: operation modes, path following and the obstacle stop (paper §5).

In:  pose (PoseWithCovarianceStamped, default /agv/pose_fused), /odom (measured speed, to know
     the robot has stopped), teleop Twist on /cmd_vel_teleop, a nav_msgs/Path on
     /navigator/path (or the waypoint YAML `path_file`), sensor_msgs/Range obstacle sensors.
Out: /cmd_vel (Twist, every control period), /navigator/mode (std_msgs/String, latched),
     /navigator/taught_path and /navigator/active_path (nav_msgs/Path, latched), /diagnostics.
Services (std_srvs/Trigger): ~/mode/{idle,remote,teach,playback,autonomous}, ~/save_taught_path.
"""
import math
import os
import sys
import time

from geometry_msgs.msg import PoseWithCovarianceStamped, Twist
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from sensor_msgs.msg import Range
from std_msgs.msg import String
from std_srvs.srv import Trigger

from omni_common.diagnostics import OK, WARN, DiagnosticsReporter
from omni_common.node_main import run_node
from omni_common.params import ParameterError, ParamSpec, config_from, declare_parameters
from omni_common.qos import LATCHED_QOS, RELIABLE_QOS, SENSOR_QOS
from omni_navigation.messages import (MessageError, path_message, path_points,
                                      pose_with_covariance)
from omni_navigation.modes import (AUTONOMOUS, IDLE, MODE_PARAMETERS, MODES, PLAYBACK,
                                   SOURCE_FOLLOW, SOURCE_TELEOP, TEACH, ModeConfig, ModeMachine)
from omni_navigation.path_files import (PathFileError, TeachRecorder, load_path, save_path,
                                        smooth_path)
from omni_navigation.path_following import (FOLLOWER_PARAMETERS, FollowerConfig, PathError,
                                            PathFollower, Polyline, obstacle_speed_scale)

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
    ParamSpec('pose_topic', '/agv/pose_fused', 'robot pose in map (PoseWithCovarianceStamped)'),
    ParamSpec('odom_topic', '/odom', 'odometry, for the measured speed'),
    ParamSpec('teleop_topic', '/cmd_vel_teleop', 'hand-driving input (geometry_msgs/Twist)'),
    ParamSpec('cmd_vel_topic', '/cmd_vel', 'velocity command output (geometry_msgs/Twist)'),
    ParamSpec('path_topic', '/navigator/path',
              'path input for autonomous mode (nav_msgs/Path, map)'),
    ParamSpec('front_range_topics', ['/range/front'],
              'forward-looking range sensors (sensor_msgs/Range)'),
    ParamSpec('rear_range_topics', ['/range/rear'],
              'backward-looking range sensors (sensor_msgs/Range)'),
    ParamSpec('front_bumper_topics', ['/bumper/front'], 'front bumpers (Range, -inf = contact)'),
    ParamSpec('rear_bumper_topics', ['/bumper/rear'], 'rear bumpers (Range, -inf = contact)'),
    ParamSpec('range_timeout', 1.0, 'range readings older than this are ignored (s)', 0.05, 60.0),
    ParamSpec('map_frame', 'map', 'frame of the pose and the paths'),
    ParamSpec('control_rate', 20.0, 'command rate (Hz)', 1.0, 200.0),
    ParamSpec('pose_timeout', 0.5,
              'following stops when the pose is older than this (s)', 0.05, 10.0),
] + FOLLOWER_PARAMETERS + [
    ParamSpec('teleop_max_linear_speed', 0.5, 'teleop speed limit (m/s)', 0.0, 5.0),
    ParamSpec('teleop_max_angular_speed', 1.5, 'teleop turn rate limit (rad/s)', 0.0, 10.0),
] + MODE_PARAMETERS


class NavigatorNode(Node):
    def __init__(self):
        super().__init__('navigator')
        self.prm = prm = declare_parameters(self, PARAMETERS)
        if prm.initial_mode not in MODES:
            raise ParameterError("parameter 'initial_mode' must be one of %s, got '%s'"
                                 % (', '.join(MODES), prm.initial_mode))
        if prm.slowdown_distance < prm.stop_distance:
            raise ParameterError('slowdown_distance must not be below stop_distance')
        try:
            self.follower = PathFollower(config_from(FollowerConfig, prm))
        except PathError as exc:
            raise ParameterError("parameter 'controller': %s" % exc) from None
        self.given_path = None
        self.taught_path = None
        if prm.path_file:
            try:
                self.given_path = load_path(prm.path_file)
            except PathFileError as exc:
                raise ParameterError("parameter 'path_file': %s" % exc) from None
        if prm.taught_path_file and os.path.exists(prm.taught_path_file):
            try:
                self.taught_path = load_path(prm.taught_path_file)
            except PathFileError as exc:
                raise ParameterError("parameter 'taught_path_file': %s" % exc) from None
        self.recorder = TeachRecorder(prm.teach_spacing)
        self.diagnostics = DiagnosticsReporter(self, 'navigator')
        self.machine = ModeMachine(config_from(ModeConfig, prm), now=self._now())
        self.pose = self.pose_time = None
        self.measured_speed = None
        self.measured_turn_rate = 0.0
        self.teleop = (0.0, 0.0)
        self.teleop_time = None
        self.ranges = {}  # topic -> (distance, receive time)
        self.goal_reached = False

        self.cmd_pub = self.create_publisher(Twist, prm.cmd_vel_topic, RELIABLE_QOS)
        self.mode_pub = self.create_publisher(String, '/navigator/mode', LATCHED_QOS)
        self.taught_pub = self.create_publisher(Path, '/navigator/taught_path', LATCHED_QOS)
        self.active_pub = self.create_publisher(Path, '/navigator/active_path', LATCHED_QOS)
        self.create_subscription(PoseWithCovarianceStamped, prm.pose_topic,
                                 self.on_pose, RELIABLE_QOS)
        self.create_subscription(Odometry, prm.odom_topic, self.on_odom, RELIABLE_QOS)
        self.create_subscription(Twist, prm.teleop_topic, self.on_teleop, RELIABLE_QOS)
        self.create_subscription(Path, prm.path_topic, self.on_path, LATCHED_QOS)
        self.front_topics = list(prm.front_range_topics) + list(prm.front_bumper_topics)
        self.rear_topics = list(prm.rear_range_topics) + list(prm.rear_bumper_topics)
        for topic in set(t for t in self.front_topics + self.rear_topics if t):
            self.create_subscription(Range, topic, lambda m,
                                     t=topic: self.on_range(t, m), SENSOR_QOS)
        for mode in MODES:
            self.create_service(Trigger, '~/mode/%s' % mode,
                                lambda req, res, m=mode: self.on_mode_request(m, res))
        self.create_service(Trigger, '~/save_taught_path', self.on_save)
        if self.taught_path is not None:
            self.taught_pub.publish(path_message(self.taught_path, self.get_clock().now().to_msg(),
                                                 prm.map_frame))
        self.switch(prm.initial_mode)
        self.create_timer(1.0 / prm.control_rate, self.control)

    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------------------ inputs
    def on_pose(self, msg):
        try:
            t, pose, _ = pose_with_covariance(msg, self.prm.map_frame)
        except MessageError as exc:
            self.diagnostics.bad_input('pose: %s' % exc)
            return
        self.pose, self.pose_time = pose, t
        if self.machine.mode == TEACH and not self.machine.stopping:
            self.recorder.add(*pose)

    def on_odom(self, msg):
        v, w = msg.twist.twist.linear.x, msg.twist.twist.angular.z
        if not (math.isfinite(v) and math.isfinite(w)):
            self.diagnostics.bad_input('odometry twist is not finite')
            return
        self.measured_speed, self.measured_turn_rate = v, w

    def on_teleop(self, msg):
        v, w = msg.linear.x, msg.angular.z
        if not (math.isfinite(v) and math.isfinite(w)):
            self.diagnostics.bad_input('teleop twist is not finite (%r, %r)' % (v, w))
            return
        self.teleop, self.teleop_time = (v, w), self._now()

    def on_range(self, topic, msg):
        distance = msg.range
        if math.isnan(distance):
            self.diagnostics.bad_input('%s: range is NaN' % topic)
            return
        self.ranges[topic] = (distance, self._now())

    def on_path(self, msg):
        try:
            points = path_points(msg, self.prm.map_frame)
            Polyline(points)  # validates
        except (MessageError, PathError) as exc:
            self.diagnostics.bad_input('path: %s' % exc)
            return
        self.given_path = points
        self.get_logger().info('new path: %d waypoints' % len(points))
        if self.machine.mode == AUTONOMOUS:
            self.switch(AUTONOMOUS)  # restart on the new path, stopping first

    # ------------------------------------------------------------------ modes
    def switch(self, mode):
        now = self._now()
        left = self.machine.mode
        result = self.machine.request(mode, now, has_taught_path=self.taught_path is not None,
                                      has_path=self.given_path is not None)
        if not result.ok:
            return result
        self.publish_zero()  # stop at once; the machine holds zero until the robot is still
        if left == TEACH:
            self.finish_teach()
        if mode == TEACH:
            self.recorder.clear()
        self.goal_reached = False
        active = {PLAYBACK: self.taught_path, AUTONOMOUS: self.given_path}.get(mode)
        if active is not None:
            self.follower.set_path(active)
            self.active_pub.publish(path_message(active, self.get_clock().now().to_msg(),
                                                 self.prm.map_frame))
        self.mode_pub.publish(String(data=mode))
        self.get_logger().info('mode: %s' % result.message)
        return result

    def finish_teach(self):
        if self.pose is not None:
            self.recorder.finish(*self.pose)
        points = self.recorder.points
        if len(points) < 2 or self.recorder.length < 2 * self.prm.teach_spacing:
            self.get_logger().warning('teach ended with %d points (%.2f m): nothing taught'
                                      % (len(points), self.recorder.length))
            return
        self.taught_path = smooth_path(points, self.prm.teach_smoothing_window)
        self.taught_pub.publish(path_message(self.taught_path, self.get_clock().now().to_msg(),
                                             self.prm.map_frame))
        self.get_logger().info('taught path: %d points, %.2f m'
                               % (len(points), self.recorder.length))
        if self.prm.auto_save_taught_path:
            self.save_taught()

    def save_taught(self):
        if self.taught_path is None:
            return False, 'no taught path yet'
        if not self.prm.taught_path_file:
            return False, 'taught_path_file is empty'
        try:
            written = save_path(self.prm.taught_path_file, self.taught_path,
                                metadata={'stamp': time.time(), 'points': len(self.taught_path)})
        except OSError as exc:
            message = 'cannot save the taught path to %s: %s' % (self.prm.taught_path_file, exc)
            self.get_logger().error(message)
            return False, message
        self.get_logger().info('taught path saved to %s' % written)
        return True, written

    def on_mode_request(self, mode, response):
        result = self.switch(mode)
        response.success, response.message = result.ok, result.message
        return response

    def on_save(self, request, response):
        response.success, response.message = self.save_taught()
        return response

    # ------------------------------------------------------------------ control
    def nearest(self, topics, now):
        distances = [d
                     for d, t in (self.ranges.get(topic, (math.inf, -math.inf))
                                  for topic in topics)
                     if now - t <= self.prm.range_timeout]
        return min(distances, default=math.inf)

    def publish_zero(self):
        self.publish(0.0, 0.0)

    def publish(self, v, w):
        twist = Twist()
        twist.linear.x, twist.angular.z = float(v), float(w)
        self.cmd_pub.publish(twist)

    def control(self):
        now = self._now()
        prm = self.prm
        source = self.machine.source(now, self.measured_speed, self.measured_turn_rate)
        front, rear = self.nearest(self.front_topics, now), self.nearest(self.rear_topics, now)
        values = {'mode': self.machine.mode, 'stopping': self.machine.stopping, 'source': source,
                  'front_obstacle': front, 'rear_obstacle': rear}
        level, message = OK, self.machine.mode
        v = w = 0.0
        if source == SOURCE_TELEOP:
            if self.machine.teleop_fresh(now, self.teleop_time):
                v = max(-prm.teleop_max_linear_speed,
                        min(prm.teleop_max_linear_speed, self.teleop[0]))
                w = max(-prm.teleop_max_angular_speed,
                        min(prm.teleop_max_angular_speed, self.teleop[1]))
                scale = obstacle_speed_scale(front if v > 0 else rear, prm.stop_distance,
                                             prm.slowdown_distance)
                v *= scale
                if scale == 0.0:
                    level, message = WARN, '%s: obstacle, stopped' % self.machine.mode
            else:
                message = '%s: no teleop (watchdog)' % self.machine.mode
        elif source == SOURCE_FOLLOW:
            pose_age = math.inf if self.pose_time is None else now - self.pose_time
            if pose_age > prm.pose_timeout:
                level, message = WARN, '%s: no pose for %.1f s, holding still' % (
                    self.machine.mode, min(pose_age, 1e6))
                self.follower.reset_speed()
            else:
                command = self.follower.step(self.pose, now, front)
                v, w = command.v, command.w
                values.update(cross_track=command.cross_track, heading_error=command.heading_error,
                              segment=command.segment, speed_scale=command.speed_scale)
                if command.done:
                    if not self.goal_reached:
                        self.get_logger().info('%s: goal reached' % self.machine.mode)
                    self.goal_reached = True
                    message = '%s: goal reached' % self.machine.mode
                elif command.blocked:
                    level, message = WARN, '%s: obstacle at %.2f m, stopped' % (
                        self.machine.mode, front)
        elif self.machine.stopping:
            message = '%s: stopping before the switch' % self.machine.mode
        values['goal_reached'] = self.goal_reached
        self.diagnostics.set(level, message, **values)
        self.publish(v, w)

    def close(self):
        self.publish_zero()


def main(args=None):
    return run_node(NavigatorNode, args=args)


if __name__ == '__main__':
    sys.exit(main())
