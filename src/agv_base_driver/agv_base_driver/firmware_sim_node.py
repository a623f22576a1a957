"""
firmware_sim: the motor/servo controller firmware on a pseudo-terminal, as a separate process.

Wires FirmwareEndpoint (model + fault injection) to a PtyPort and publishes the ground truth the
tests compare against:
  /firmware_sim/true_odom      nav_msgs/Odometry  true pose in `map`, true body twist
  /firmware_sim/wheels         sensor_msgs/JointState  wheel angles (rad) and true speeds (rad/s)
  /firmware_sim/wheel_command  sensor_msgs/JointState  the set-points the firmware is applying
Faults are live parameters (fault.*, plugged); ~/unplug and ~/replug (std_srvs/Trigger) too.
Obstacles: the live parameter `obstacles` (x, y, radius per disc in map, radius 0 = empty slot)
places discs the ultrasonic sensors and bumpers see; ~/clear_obstacles (std_srvs/Trigger)
removes them all.
"""
import argparse
import sys
import time

import numpy as np
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from agv_base_driver.firmware_model import (FIRMWARE_PARAMETERS, FirmwareConfig,
                                            FirmwareEndpoint, LinkFaults, obstacle_array)
from agv_base_driver.kinematics import wheel_speeds_to_twist
from agv_base_driver.pty_port import LinkPathError, PtyPort
from agv_base_driver.robot_parameters import (RANGE_SENSOR_PARAMETERS, SERVO_PARAMETERS,
                                              WHEEL_GEOMETRY_PARAMETERS)
from omni_common.angles import set_yaw
from omni_common.node_main import run_node
from omni_common.params import (ParameterError, ParamSpec, attribute_name, config_from,
                                declare_parameters)
from omni_common.qos import RELIABLE_QOS

WHEEL_JOINTS = ['left_wheel_joint', 'right_wheel_joint']

SPECS = [
    ParamSpec('link_path', '',
              'symlink created to the pty slave (the driver\'s port); empty: none'),
    ParamSpec('loop_rate', 200.0, 'firmware main loop rate (Hz)', 20.0, 2000.0),
    ParamSpec('truth_rate', 50.0, 'rate of the ground-truth topics (Hz)', 1.0, 500.0),
] + (FIRMWARE_PARAMETERS + WHEEL_GEOMETRY_PARAMETERS + RANGE_SENSOR_PARAMETERS
     + SERVO_PARAMETERS) + [
    # Live fault injection (change with a parameter client at run time).
    ParamSpec('fault.garbage_rate', 0.0, 'random garbage bursts per second on the wire',
              0.0, 1000.0, read_only=False),
    ParamSpec('fault.crc_error_probability', 0.0,
              'probability an outgoing frame gets a byte flipped', 0.0, 1.0, read_only=False),
    ParamSpec('fault.drop_probability', 0.0, 'probability an outgoing frame is dropped',
              0.0, 1.0, read_only=False),
    ParamSpec('fault.delay', 0.0, 'extra latency of every outgoing frame (s)',
              0.0, 10.0, read_only=False),
    ParamSpec('fault.frozen', False, 'firmware stops talking (hung) while true', read_only=False),
    ParamSpec('fault.stall_left', False,
              'left wheel mechanically blocked while true', read_only=False),
    ParamSpec('fault.stall_right', False,
              'right wheel mechanically blocked while true', read_only=False),
    ParamSpec('plugged', True,
              'false = cable pulled: pty closed and symlink removed', read_only=False),
]


class FirmwareSimNode(Node):
    def __init__(self, link_override=None):
        super().__init__('firmware_sim')
        prm = declare_parameters(self, SPECS)
        if len(prm.room) != 4 or prm.room[0] >= prm.room[1] or prm.room[2] >= prm.room[3]:
            raise ParameterError(
                "parameter 'room' must be [x_min, x_max, y_min, y_max] with min < max")
        if len(prm.initial_pose) != 3:
            raise ParameterError("parameter 'initial_pose' must be [x, y, yaw]")
        if prm.battery_empty_voltage >= prm.battery_full_voltage:
            raise ParameterError("battery_empty_voltage must be below battery_full_voltage")
        config = config_from(FirmwareConfig, prm,
                             obstacles=tuple(self._checked_obstacles(prm.obstacles)))
        self.faults = LinkFaults()
        self.endpoint = FirmwareEndpoint(config, self.faults)
        self._apply_faults({s.name: getattr(prm, attribute_name(s)) for s in SPECS
                            if not s.read_only})
        link_path = link_override if link_override is not None else prm.link_path
        try:
            self.port = PtyPort(link_path)
        except LinkPathError as exc:
            raise ParameterError(str(exc)) from None
        self.want_plugged = prm.plugged
        if self.want_plugged:
            self._plug()
        self.odom_pub = self.create_publisher(Odometry, 'firmware_sim/true_odom', RELIABLE_QOS)
        self.wheels_pub = self.create_publisher(JointState, 'firmware_sim/wheels', RELIABLE_QOS)
        self.command_pub = self.create_publisher(JointState,
                                                 'firmware_sim/wheel_command', RELIABLE_QOS)
        self.create_service(Trigger, '~/unplug', self._on_unplug)
        self.create_service(Trigger, '~/replug', self._on_replug)
        self.create_service(Trigger, '~/clear_obstacles', self._on_clear_obstacles)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._last_tick = time.monotonic()
        self.create_timer(1.0 / prm.loop_rate, self._tick)
        self.create_timer(1.0 / prm.truth_rate, self._publish_truth)

    def _plug(self):
        path = self.port.plug()
        self.get_logger().info('plugged: pty %s%s' % (
            path, ' linked at %s' % self.port.link_path if self.port.link_path else ''))
        print('pty %s link %s' % (path, self.port.link_path or '-'), flush=True)

    def _unplug(self):
        self.port.unplug()
        self.endpoint.link.clear()  # bytes in flight die with the cable
        self.get_logger().info('unplugged')

    def _on_unplug(self, request, response):
        self.want_plugged = False
        self._unplug()
        response.success, response.message = True, 'unplugged'
        return response

    def _on_replug(self, request, response):
        self.want_plugged = True
        response.success, response.message = True, 'plugged: %s' % self._plug_path()
        return response

    def _plug_path(self):
        return self.port.plug() if not self.port.plugged else self.port.slave_path

    @staticmethod
    def _checked_obstacles(value):
        """Flat x, y, r list -> discs; ParameterError (with the reason) if malformed."""
        flat = list(value) if value is not None else []  # `obstacles: []` in YAML arrives unset
        try:
            discs = obstacle_array(flat)
        except ValueError as exc:
            raise ParameterError("parameter 'obstacles': %s" % exc) from None
        if np.any(np.abs(discs) > 1000.0) or np.any(np.asarray(flat[2::3], dtype=float) < 0.0):
            raise ParameterError("parameter 'obstacles': coordinates within +-1000 m, radii >= 0")
        return discs.ravel()

    def _on_clear_obstacles(self, request, response):
        result = self.set_parameters([Parameter('obstacles', Parameter.Type.DOUBLE_ARRAY, [])])[0]
        response.success = result.successful
        response.message = 'obstacles cleared' if result.successful else result.reason
        self.get_logger().info(response.message)
        return response

    def _apply_faults(self, values):
        f, st = self.faults, self.endpoint.model.state
        for name, value in values.items():
            if name == 'fault.garbage_rate':
                f.garbage_rate = value
            elif name == 'fault.crc_error_probability':
                f.crc_error_probability = value
            elif name == 'fault.drop_probability':
                f.drop_probability = value
            elif name == 'fault.delay':
                f.delay = value
            elif name == 'fault.frozen':
                f.frozen = bool(value)
            elif name == 'fault.stall_left':
                st.stalled[0] = bool(value)
            elif name == 'fault.stall_right':
                st.stalled[1] = bool(value)

    def _on_set_parameters(self, params):
        values = {prm.name: prm.value for prm in params}
        if 'obstacles' in values:
            try:
                discs = self._checked_obstacles(values['obstacles'])
            except ParameterError as exc:
                self.get_logger().warning(str(exc))
                return SetParametersResult(successful=False, reason=str(exc))
            self.endpoint.model.set_obstacles(discs)
            self.get_logger().info('obstacles: %s' % (
                ', '.join('(%.3f, %.3f, r %.3f)' % tuple(d) for d in discs.reshape(-1, 3))
                or 'none'))
        self._apply_faults(values)
        if 'plugged' in values:
            self.want_plugged = bool(values['plugged'])
            if self.want_plugged:
                self._plug_path()
            else:
                self._unplug()
        return SetParametersResult(successful=True)

    def _tick(self):
        now = time.monotonic()
        # A scheduling hiccup must not become one huge physics step.
        dt = min(now - self._last_tick, 0.05)
        self._last_tick = now
        if self.port.plugged:
            self.endpoint.receive(self.port.read())
        self.port.write(self.endpoint.advance(dt))

    def _publish_truth(self):
        model = self.endpoint.model
        st = model.state
        stamp = self.get_clock().now().to_msg()
        odom = Odometry()
        odom.header.stamp = stamp
        odom.header.frame_id = 'map'
        odom.child_frame_id = 'base_link'
        odom.pose.pose.position.x, odom.pose.pose.position.y = float(st.x), float(st.y)
        set_yaw(odom.pose.pose.orientation, st.yaw)
        v, w = wheel_speeds_to_twist(st.speed[0], st.speed[1], model.geometry)
        odom.twist.twist.linear.x, odom.twist.twist.angular.z = float(v), float(w)
        self.odom_pub.publish(odom)
        wheels = JointState(name=WHEEL_JOINTS, position=[float(a) for a in st.wheel_angle],
                            velocity=[float(s) for s in st.speed])
        wheels.header.stamp = stamp
        self.wheels_pub.publish(wheels)
        command = JointState(name=WHEEL_JOINTS, velocity=[float(s) for s in np.asarray(st.target)])
        command.header.stamp = stamp
        self.command_pub.publish(command)

    def close(self):
        self.port.close()


def main(args=None):
    import rclpy.utilities
    argv = rclpy.utilities.remove_ros_args(args if args is not None else sys.argv)[1:]
    parser = argparse.ArgumentParser(prog='firmware_sim',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--link', help='symlink to create to the pty slave (overrides link_path)')
    options = parser.parse_args(argv)
    return run_node(lambda: FirmwareSimNode(link_override=options.link), args=args)


if __name__ == '__main__':
    sys.exit(main())
