"""
`navigator` node: operation modes, path following and the obstacle stop (paper §5).

In:  pose (PoseWithCovarianceStamped, default /agv/pose_fused), /odom (measured speed, to know
     the robot has stopped), teleop Twist on /cmd_vel_teleop, a nav_msgs/Path on
     /navigator/path (or the waypoint YAML `path_file`), sensor_msgs/Range obstacle sensors.
Out: /cmd_vel (Twist, every control period), /navigator/mode (std_msgs/String, latched),
     /navigator/taught_path and /navigator/active_path (nav_msgs/Path, latched), /diagnostics.
Services (std_srvs/Trigger): ~/mode/{idle,remote,teach,playback,autonomous}, ~/save_taught_path.
The logic is omni_navigation.navigator_core.NavigatorCore; this node converts messages and keeps
the path files.
"""
import math
import os
import sys
import time

from geometry_msgs.msg import PoseWithCovarianceStamped, Twist
from nav_msgs.msg import Odometry, Path
from omni_common.diagnostics import DiagnosticsReporter
from omni_common.node_main import run_node
from omni_common.params import declare_parameters, ParameterError
from omni_common.qos import LATCHED_QOS, RELIABLE_QOS, SENSOR_QOS
from omni_navigation import navigator_core
from omni_navigation.messages import (MessageError, path_message, path_points,
                                      pose_with_covariance)
from omni_navigation.modes import MODES
from omni_navigation.navigator_core import NavigatorCore
from omni_navigation.path_files import load_path, PathFileError, save_path
from omni_navigation.path_following import PathError, Polyline
from rclpy.node import Node
from sensor_msgs.msg import Range
from std_msgs.msg import String
from std_srvs.srv import Trigger

PARAMETERS = navigator_core.PARAMETERS


class NavigatorNode(Node):
    """Wiring of NavigatorCore: pose, odometry, teleop, ranges, path in; cmd_vel, paths out."""

    def __init__(self):
        super().__init__('navigator')
        self.prm = prm = declare_parameters(self, PARAMETERS)
        given_path = taught_path = None
        if prm.path_file:
            try:
                given_path = load_path(prm.path_file)
            except PathFileError as exc:
                raise ParameterError("parameter 'path_file': %s" % exc) from None
        if prm.taught_path_file and os.path.exists(prm.taught_path_file):
            try:
                taught_path = load_path(prm.taught_path_file)
            except PathFileError as exc:
                raise ParameterError("parameter 'taught_path_file': %s" % exc) from None
        self.core = NavigatorCore(prm, given_path, taught_path, now=self._now())
        self.diagnostics = DiagnosticsReporter(self, 'navigator')

        self.cmd_pub = self.create_publisher(Twist, prm.cmd_vel_topic, RELIABLE_QOS)
        self.mode_pub = self.create_publisher(String, 'navigator/mode', LATCHED_QOS)
        self.taught_pub = self.create_publisher(Path, 'navigator/taught_path', LATCHED_QOS)
        self.active_pub = self.create_publisher(Path, 'navigator/active_path', LATCHED_QOS)
        self.create_subscription(PoseWithCovarianceStamped, prm.pose_topic,
                                 self.on_pose, RELIABLE_QOS)
        self.create_subscription(Odometry, prm.odom_topic, self.on_odom, RELIABLE_QOS)
        self.create_subscription(Twist, prm.teleop_topic, self.on_teleop, RELIABLE_QOS)
        self.create_subscription(Path, prm.path_topic, self.on_path, LATCHED_QOS)
        for topic in set(t for t in self.core.front_topics + self.core.rear_topics if t):
            self.create_subscription(Range, topic, lambda m,
                                     t=topic: self.on_range(t, m), SENSOR_QOS)
        for mode in MODES:
            self.create_service(Trigger, '~/mode/%s' % mode,
                                lambda req, res, m=mode: self.on_mode_request(m, res))
        self.create_service(Trigger, '~/save_taught_path', self.on_save)
        if taught_path is not None:
            self.publish_path(self.taught_pub, taught_path)
        self.switch(prm.initial_mode)
        self.create_timer(1.0 / prm.control_rate, self.control)

    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------------------ inputs
    def on_pose(self, msg):
        """Pass the robot pose to the core."""
        try:
            t, pose, _ = pose_with_covariance(msg, self.prm.map_frame)
        except MessageError as exc:
            self.diagnostics.bad_input('pose: %s' % exc)
            return
        self.core.on_pose(t, pose)

    def on_odom(self, msg):
        """Pass the measured speed and turn rate to the core."""
        v, w = msg.twist.twist.linear.x, msg.twist.twist.angular.z
        if not (math.isfinite(v) and math.isfinite(w)):
            self.diagnostics.bad_input('odometry twist is not finite')
            return
        self.core.on_odometry(v, w)

    def on_teleop(self, msg):
        """Pass a hand-driving command to the core."""
        v, w = msg.linear.x, msg.angular.z
        if not (math.isfinite(v) and math.isfinite(w)):
            self.diagnostics.bad_input('teleop twist is not finite (%r, %r)' % (v, w))
            return
        self.core.on_teleop(v, w, self._now())

    def on_range(self, topic, msg):
        """Pass a range or bumper reading to the core."""
        distance = msg.range
        if math.isnan(distance):
            self.diagnostics.bad_input('%s: range is NaN' % topic)
            return
        self.core.on_range(topic, distance, self._now())

    def on_path(self, msg):
        """Take a new path for autonomous mode (restarting on it when following)."""
        try:
            points = path_points(msg, self.prm.map_frame)
            Polyline(points)  # validates
        except (MessageError, PathError) as exc:
            self.diagnostics.bad_input('path: %s' % exc)
            return
        restart = self.core.on_path(points)
        self.get_logger().info('new path: %d waypoints' % len(points))
        if restart:
            self.switch(self.core.mode)  # restart on the new path, stopping first

    # ------------------------------------------------------------------ modes
    def switch(self, mode):
        """Change the operation mode; publish what follows from it."""
        switch = self.core.switch(mode, self._now())
        result = switch.result
        if not result.ok:
            return result
        self.publish_zero()  # stop at once; the machine holds zero until the robot is still
        if switch.taught is not None:
            self.report_teach(switch.taught)
        if switch.active_path is not None:
            self.publish_path(self.active_pub, switch.active_path)
        self.mode_pub.publish(String(data=mode))
        self.get_logger().info('mode: %s' % result.message)
        return result

    def report_teach(self, taught):
        """Publish (and save) the path taught, or say why there is none."""
        if taught.path is None:
            self.get_logger().warning('teach ended with %d points (%.2f m): nothing taught'
                                      % (taught.points, taught.length))
            return
        self.publish_path(self.taught_pub, taught.path)
        self.get_logger().info('taught path: %d points, %.2f m' % (taught.points, taught.length))
        if self.prm.auto_save_taught_path:
            self.save_taught()

    def publish_path(self, publisher, points):
        """Publish waypoints as a nav_msgs/Path in the map frame."""
        publisher.publish(path_message(points, self.get_clock().now().to_msg(),
                                       self.prm.map_frame))

    def save_taught(self):
        """Save the taught path to the next free taught_path_file name; (ok, message)."""
        taught_path = self.core.taught_path
        if taught_path is None:
            return False, 'no taught path yet'
        if not self.prm.taught_path_file:
            return False, 'taught_path_file is empty'
        try:
            written = save_path(self.prm.taught_path_file, taught_path,
                                metadata={'stamp': time.time(), 'points': len(taught_path)})
        except OSError as exc:
            message = 'cannot save the taught path to %s: %s' % (self.prm.taught_path_file, exc)
            self.get_logger().error(message)
            return False, message
        self.get_logger().info('taught path saved to %s' % written)
        return True, written

    def on_mode_request(self, mode, response):
        """Serve ~/mode/<mode>."""
        result = self.switch(mode)
        response.success, response.message = result.ok, result.message
        return response

    def on_save(self, request, response):
        """Serve ~/save_taught_path."""
        response.success, response.message = self.save_taught()
        return response

    # ------------------------------------------------------------------ control
    def publish_zero(self):
        """Command standstill."""
        self.publish(0.0, 0.0)

    def publish(self, v, w):
        """Publish one velocity command."""
        twist = Twist()
        twist.linear.x, twist.angular.z = float(v), float(w)
        self.cmd_pub.publish(twist)

    def control(self):
        """Run one control period of the core and publish its command."""
        control = self.core.control(self._now())
        if control.goal_reached_now:
            self.get_logger().info('%s: goal reached' % self.core.mode)
        self.diagnostics.set(control.level, control.message, **control.values)
        self.publish(control.v, control.w)

    def close(self):
        """Stop the robot (run_node calls this at shutdown)."""
        self.publish_zero()


def main(args=None):
    """Run the node (ros2 run omni_navigation navigator)."""
    return run_node(NavigatorNode, args=args)


if __name__ == '__main__':
    sys.exit(main())
