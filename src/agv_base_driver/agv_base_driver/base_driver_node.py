"""
base_driver: ROS side of the motor/servo controller. Wires DriverCore and SerialLink to topics.

In:  cmd_vel (geometry_msgs/Twist, or TwistStamped when use_stamped_cmd_vel), servo_command
     (sensor_msgs/JointState: names servo_<id>, positions in rad), estop (std_msgs/Bool).
Out: odom (nav_msgs/Odometry), joint_states (wheels), battery (sensor_msgs/BatteryState),
     range/<front|left|right|rear> and bumper/<front|rear> (sensor_msgs/Range), /diagnostics.
"""
import math
import sys

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import BatteryState, JointState, Range
from std_msgs.msg import Bool

from agv_base_driver import protocol as p
from agv_base_driver.driver_core import (DISCONNECTED, DRIVER_PARAMETERS, HANDSHAKE, SILENT,
                                         DriverConfig, DriverCore)
from agv_base_driver.robot_parameters import (RANGE_SENSOR_PARAMETERS, SERVO_PARAMETERS,
                                              WHEEL_GEOMETRY_PARAMETERS)
from agv_base_driver.serial_link import SerialLink
from omni_common.angles import set_yaw
from omni_common.diagnostics import ERROR, OK, STALE, WARN, DiagnosticsReporter
from omni_common.frames import FRAME_PREFIX_PARAMETER, robot_frame
from omni_common.node_main import run_node
from omni_common.params import ParamSpec, ParameterError, config_from, declare_parameters
from omni_common.qos import RELIABLE_QOS, SENSOR_QOS

SPECS = [
    ParamSpec('port', '/dev/ttyACM0',
              'serial device of the motor controller (a stable symlink is best)'),
    ParamSpec('baudrate', 115200, 'serial baud rate', 1200, 4000000),
] + WHEEL_GEOMETRY_PARAMETERS + DRIVER_PARAMETERS + SERVO_PARAMETERS + [
    ParamSpec('use_stamped_cmd_vel', False,
              'subscribe geometry_msgs/TwistStamped instead of Twist'),
    ParamSpec('silent_reopen_timeout', 3.0,
              'reopen the port after the controller was silent this long (s)', 0.1, 60.0),
    ParamSpec('reconnect_initial_backoff', 0.1,
              'first reopen delay after a failure (s), doubled per failure', 0.01, 10.0),
    ParamSpec('reconnect_max_backoff', 1.0, 'longest reopen delay (s)', 0.01, 60.0),
    ParamSpec('poll_rate', 100.0, 'serial read rate (Hz)', 10.0, 1000.0),
    ParamSpec('odom_frame_id', 'odom', 'frame of the odometry pose'),
    ParamSpec('base_frame_id', 'base_link', 'child frame of the odometry'),
    FRAME_PREFIX_PARAMETER,
] + RANGE_SENSOR_PARAMETERS + [
    ParamSpec('bumper_distance', 0.01,
              'bumper switch travel, a fixed-distance Range (m)', 0.0, 1.0),
    ParamSpec('battery_warn_voltage', 22.5,
              'diagnostics WARN below this battery voltage (V)', 0.0, 100.0),
    ParamSpec('battery_error_voltage', 21.8,
              'diagnostics ERROR below this battery voltage (V)', 0.0, 100.0),
    ParamSpec('diagnostics_period', 0.25,
              '/diagnostics publish period (s); link changes publish at once', 0.05, 10.0),
]

LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', STALE: 'STALE'}
DRIVE_STATE_NAMES = {0: 'disabled', 1: 'enabled', 2: 'estop'}


class BaseDriverNode(Node):
    def __init__(self):
        super().__init__('base_driver')
        prm = declare_parameters(self, SPECS)
        if prm.servo_min_angle > prm.servo_max_angle:
            raise ParameterError('servo_min_angle %.3f is above servo_max_angle %.3f'
                                 % (prm.servo_min_angle, prm.servo_max_angle))
        if prm.reconnect_initial_backoff > prm.reconnect_max_backoff:
            raise ParameterError('reconnect_initial_backoff is above reconnect_max_backoff')
        if prm.range_min >= prm.range_max:
            raise ParameterError('range_min must be below range_max')
        self.prm = prm
        self.core = DriverCore(config_from(DriverConfig, prm))
        self.link = SerialLink(prm.port, prm.baudrate, prm.reconnect_initial_backoff,
                               prm.reconnect_max_backoff)
        self.diagnostics = DiagnosticsReporter(self, 'base_driver', hardware_id=prm.port,
                                               period=prm.diagnostics_period)
        self.odom_pub = self.create_publisher(Odometry, 'odom', RELIABLE_QOS)
        self.joint_pub = self.create_publisher(JointState, 'joint_states', RELIABLE_QOS)
        self.battery_pub = self.create_publisher(BatteryState, 'battery', RELIABLE_QOS)
        self.range_pubs = [self.create_publisher(Range, 'range/%s' % name, SENSOR_QOS)
                           for name in p.RANGE_SENSOR_NAMES]
        self.bumper_pubs = [self.create_publisher(Range, 'bumper/%s' % name, SENSOR_QOS)
                            for name in p.BUMPER_NAMES]
        if prm.use_stamped_cmd_vel:
            self.create_subscription(TwistStamped, 'cmd_vel',
                                     lambda m: self._on_twist(m.twist), RELIABLE_QOS)
        else:
            self.create_subscription(Twist, 'cmd_vel', self._on_twist, RELIABLE_QOS)
        self.create_subscription(JointState, 'servo_command', self._on_servo, RELIABLE_QOS)
        self.create_subscription(Bool, 'estop', self._on_estop, RELIABLE_QOS)
        self._silent_since = None
        self.internal_errors = 0
        self._last_state = None
        self._last_level = None
        self.create_timer(1.0 / prm.poll_rate, lambda: self._guarded(self._poll))
        self.create_timer(1.0 / prm.command_rate, lambda: self._guarded(self._control))
        self._update_diagnostics(publish_now=True)

    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    # ---- inputs ------------------------------------------------------------------------------
    def _on_twist(self, twist):
        if not self.core.set_cmd_vel(twist.linear.x, twist.angular.z, self._now()):
            self.diagnostics.bad_input('cmd_vel is not finite (%r, %r); ignored'
                                       % (twist.linear.x, twist.angular.z))

    def _on_servo(self, msg):
        if len(msg.position) != len(msg.name):
            self.diagnostics.bad_input('servo_command: %d names but %d positions'
                                       % (len(msg.name), len(msg.position)))
            return
        for name, angle in zip(msg.name, msg.position):
            servo_id = _servo_id(name)
            error = 'servo name %r is not servo_<id>' % name if servo_id is None \
                else self.core.set_servo(servo_id, angle)
            if error:
                self.diagnostics.bad_input('servo_command: %s' % error)

    def _on_estop(self, msg):
        self.core.set_estop(bool(msg.data))
        self.get_logger().warning('e-stop %s' % ('ENGAGED' if msg.data else 'released'))
        self._update_diagnostics(publish_now=True)

    def _guarded(self, callback):
        # A driver that dies leaves the wheels on their last command until the firmware's own
        # timeout: report an unexpected error, command zero, and keep going.
        try:
            callback()
        except Exception as exc:  # noqa: BLE001 - deliberately broad, see above
            self.internal_errors += 1
            self.get_logger().error('internal error in %s: %s: %s' % (
                callback.__name__, type(exc).__name__, exc), throttle_duration_sec=5.0)
            self.core.shaper.stop()
            self.core.cmd_time = None

    # ---- serial ------------------------------------------------------------------------------
    def _poll(self):
        if not self.link.is_open:
            return
        data = self.link.read()
        if not self.link.is_open:
            self._lost()
            return
        now = self._now()
        self.link.write(self.core.watchdog_step(now))
        for message in self.core.receive(data, now):
            if isinstance(message, p.Encoders):
                self._publish_odometry(message)
            elif isinstance(message, p.Ranges):
                self._publish_ranges(message)
            elif isinstance(message, p.Status):
                self._publish_battery(message)
            elif isinstance(message, p.Version):
                self.get_logger().info('controller %s %d.%d.%d (protocol %d) on %s' % (
                    message.name_str, message.major, message.minor, message.patch,
                    message.protocol, self.link.port))
        self._update_diagnostics()

    def _lost(self):
        self.core.on_disconnected()
        self.get_logger().error('serial link lost: %s; reconnecting' % self.link.last_error,
                                throttle_duration_sec=5.0)
        self._update_diagnostics(publish_now=True)

    def _control(self):
        now = self._now()
        if not self.link.is_open:
            if self.link.try_open():
                self.get_logger().info('opened %s' % self.link.port)
                self.link.write(self.core.on_connected(now))
            else:
                self.core.on_disconnected()
                self._update_diagnostics()
                return
        state = self.core.link_state(now)
        if state == SILENT:
            self._silent_since = now if self._silent_since is None else self._silent_since
            if now - self._silent_since > self.prm.silent_reopen_timeout:
                self.link.close('controller silent for %.1f s' % (now - self._silent_since))
                self._silent_since = None
                self._lost()
                return
        else:
            self._silent_since = None
        self.link.write(self.core.control_step(now))
        if not self.link.is_open:
            self._lost()
            return
        self._update_diagnostics()

    # ---- outputs -----------------------------------------------------------------------------
    def _publish_odometry(self, enc):
        odom_state = self.core.odometry
        stamp = self.get_clock().now().to_msg()
        msg = Odometry()
        msg.header.stamp = stamp
        msg.header.frame_id = robot_frame(self.prm.frame_prefix, self.prm.odom_frame_id)
        msg.child_frame_id = robot_frame(self.prm.frame_prefix, self.prm.base_frame_id)
        msg.pose.pose.position.x = float(odom_state.x)
        msg.pose.pose.position.y = float(odom_state.y)
        set_yaw(msg.pose.pose.orientation, odom_state.yaw)
        msg.pose.covariance = odom_state.pose_covariance_6x6().ravel().tolist()
        msg.twist.twist.linear.x = float(odom_state.v)
        msg.twist.twist.angular.z = float(odom_state.w)
        msg.twist.covariance = odom_state.twist_covariance_6x6().ravel().tolist()
        self.odom_pub.publish(msg)
        to_rad = 2.0 * math.pi / self.prm.ticks_per_rev
        joints = JointState(name=['left_wheel_joint', 'right_wheel_joint'],
                            position=[enc.left_ticks * to_rad, enc.right_ticks * to_rad],
                            velocity=[float(enc.left_speed), float(enc.right_speed)])
        joints.header.stamp = stamp
        self.joint_pub.publish(joints)

    def _publish_ranges(self, ranges):
        stamp = self.get_clock().now().to_msg()
        for name, publisher, mm in zip(p.RANGE_SENSOR_NAMES, self.range_pubs, ranges.ranges_mm):
            msg = Range(radiation_type=Range.ULTRASOUND,
                        field_of_view=self.prm.range_field_of_view,
                        min_range=self.prm.range_min, max_range=self.prm.range_max)
            msg.header.stamp = stamp
            msg.header.frame_id = robot_frame(self.prm.frame_prefix, 'range_%s_link' % name)
            msg.range = math.inf if mm == p.NO_ECHO_MM else mm / 1000.0  # REP-117: +inf = no echo
            publisher.publish(msg)
        for bit, (name, publisher) in enumerate(zip(p.BUMPER_NAMES, self.bumper_pubs)):
            # A bumper is a fixed-distance ranger: -inf = contact, +inf = clear (REP-117).
            msg = Range(radiation_type=Range.INFRARED, field_of_view=0.0,
                        min_range=self.prm.bumper_distance, max_range=self.prm.bumper_distance)
            msg.header.stamp = stamp
            msg.header.frame_id = robot_frame(self.prm.frame_prefix, 'bumper_%s_link' % name)
            msg.range = -math.inf if ranges.bumpers & (1 << bit) else math.inf
            publisher.publish(msg)

    def _publish_battery(self, status):
        msg = BatteryState(voltage=float(status.battery_voltage), present=True,
                           current=math.nan, charge=math.nan, capacity=math.nan,
                           design_capacity=math.nan, percentage=math.nan,
                           power_supply_status=BatteryState.POWER_SUPPLY_STATUS_DISCHARGING,
                           power_supply_technology=BatteryState.POWER_SUPPLY_TECHNOLOGY_UNKNOWN)
        health = BatteryState.POWER_SUPPLY_HEALTH_GOOD
        if status.faults & p.FAULT_BATTERY_CRITICAL \
                or status.battery_voltage < self.prm.battery_error_voltage:
            health = BatteryState.POWER_SUPPLY_HEALTH_DEAD
        msg.power_supply_health = health
        msg.header.stamp = self.get_clock().now().to_msg()
        self.battery_pub.publish(msg)

    def _update_diagnostics(self, publish_now=False):
        now = self._now()
        core, link, stats = self.core, self.link, self.core.decoder.stats
        state = core.link_state(now)
        level, message = OK, 'connected'
        status = core.status
        faults = p.fault_names(status.faults) if status else ()
        if state == DISCONNECTED:
            level, message = ERROR, 'disconnected: %s' % (link.last_error or 'not open')
        elif state == HANDSHAKE:
            level, message = ERROR, 'waiting for controller handshake'
            if core.incompatible is not None:
                message = 'controller speaks protocol %d, driver %d' % (
                    core.incompatible.protocol, p.PROTOCOL_VERSION)
        elif state == SILENT:
            level, message = (ERROR, 'controller silent for more than %.2f s'
                              % self.prm.link_timeout)
        elif status is not None:
            voltage = status.battery_voltage
            serious = {'stall_left', 'stall_right', 'battery_critical', 'overcurrent'}
            if serious & set(faults) or voltage < self.prm.battery_error_voltage:
                level, message = ERROR, 'faults: %s' % ', '.join(faults)
            elif core.estop_requested or 'estop' in faults:
                level, message = WARN, 'e-stop engaged'
            elif 'battery_low' in faults or voltage < self.prm.battery_warn_voltage:
                level, message = WARN, 'battery low: %.2f V' % voltage
            elif core.watchdog_tripped(now):
                message = 'connected, idle (no fresh cmd_vel)'
        values = dict(
            link_state=state, port=link.port, frames_received=stats.frames,
            crc_errors=stats.crc_errors, length_errors=stats.length_errors,
            skipped_bytes=stats.skipped_bytes, sequence_gaps=stats.seq_gaps,
            frames_sent=core.frames_sent, tx_overflows=link.tx_overflows,
            disconnects=link.disconnects, open_failures=link.open_failures,
            handshakes=core.connects, encoder_jumps=core.encoder_jumps,
            invalid_telemetry=core.invalid_telemetry, internal_errors=self.internal_errors,
            cmd_vel_age=core.cmd_age(now), watchdog=core.watchdog_tripped(now),
            wheel_command_left=core.wheel_command[0], wheel_command_right=core.wheel_command[1],
            faults=','.join(faults) or 'none')
        if status is not None:
            values.update(battery_voltage=status.battery_voltage,
                          drive_state=DRIVE_STATE_NAMES.get(status.drive_state, '?'),
                          controller_rx_errors=status.rx_errors)
        if core.version is not None:
            values['firmware'] = '%s %d.%d.%d' % (core.version.name_str, core.version.major,
                                                  core.version.minor, core.version.patch)
        self.diagnostics.set(level, message, **values)
        changed = (state, level) != (self._last_state, self._last_level)
        self._last_state, self._last_level = state, level
        if changed:
            text = 'link %s: %s (%s)' % (state, message, LEVEL_NAMES.get(level, level))
            if level == OK:
                self.get_logger().info(text)
            else:
                self.get_logger().warning(text)
        if publish_now or changed:
            self.diagnostics.publish()

    def close(self):
        """Zero velocity on shutdown, however the node is stopped."""
        if self.link.is_open:
            self.link.write(self.core.stop_frames())
            self.link.close('driver shut down')


def _servo_id(name):
    prefix = 'servo_'
    if name.startswith(prefix) and name[len(prefix):].isdigit():
        return int(name[len(prefix):])
    return None


def main(args=None):
    return run_node(BaseDriverNode, args=args)


if __name__ == '__main__':
    sys.exit(main())
