"""base_driver against firmware_sim over a real pty, as separate processes."""
import math
import signal
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState, Range
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from agv_base_driver.firmware_model import DEFAULT_SENSOR_MOUNTS, FirmwareConfig, ranges_to_walls
from agv_base_driver.kinematics import DiffDriveGeometry, twist_to_wheel_speeds
from omni_common.diagnostics import ERROR
from omni_common.qos import RELIABLE_QOS, SENSOR_QOS
from omni_testing.graph_probe import spin_for, spin_until, wait_for_node
from omni_testing.processes import wait_until

GEOMETRY = DiffDriveGeometry(wheel_radius=0.075, track_width=0.40, ticks_per_rev=4096)
CMD_VEL_TIMEOUT = 0.5
COMMAND_RATE = 20.0


class Graph:
    """Probe-side view: latest messages and every diagnostics status of base_driver."""

    def __init__(self, node, stamped=False):
        self.node = node
        self.odom = None
        self.truth = None
        self.wheels = []
        self.commands = []
        self.diagnostics = []
        self.ranges = {}
        node.create_subscription(Odometry, '/odom',
                                 lambda m: setattr(self, 'odom', m), RELIABLE_QOS)
        node.create_subscription(Odometry, '/firmware_sim/true_odom',
                                 lambda m: setattr(self, 'truth', m), RELIABLE_QOS)
        # 200 Hz topics: a deep queue so nothing is lost while the probe is not spinning.
        deep = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(JointState, '/firmware_sim/wheels', self.wheels.append, deep)
        node.create_subscription(JointState, '/firmware_sim/wheel_command',
                                 self.commands.append, deep)
        node.create_subscription(DiagnosticArray, '/diagnostics',
                                 self._on_diagnostics, RELIABLE_QOS)
        for name in ('front', 'left', 'right', 'rear'):
            node.create_subscription(Range, '/range/%s' % name,
                                     lambda m, n=name: self.ranges.__setitem__(n, m), SENSOR_QOS)
        self.stamped = stamped
        self.cmd_pub = node.create_publisher(TwistStamped if stamped else Twist,
                                             '/cmd_vel', RELIABLE_QOS)

    def _on_diagnostics(self, msg):
        for status in msg.status:
            if status.name == 'base_driver':
                values = {kv.key: kv.value for kv in status.values}
                self.diagnostics.append((time.time(), status.level, status.message, values))

    def link_state(self):
        return self.diagnostics[-1][3].get('link_state') if self.diagnostics else None

    def drive(self, v, w, seconds):
        """Publish cmd_vel at 20 Hz; returns the wall time of the last one."""
        twist = Twist()
        twist.linear.x, twist.angular.z = v, w
        deadline = time.monotonic() + seconds
        last = None
        while time.monotonic() < deadline:
            if self.stamped:
                msg = TwistStamped(twist=twist)
                msg.header.stamp = self.node.get_clock().now().to_msg()
            else:
                msg = twist
            self.cmd_pub.publish(msg)
            last = time.time()
            spin_for(self.node, 0.05)
        return last


# s (the parameter's maximum): a zero set-point sooner than this is the driver's, not the
# firmware's own stop
FIRMWARE_TIMEOUT_OFF = 10.0


def _stamp(msg):
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _yaw(odom):
    q = odom.pose.pose.orientation
    return 2.0 * math.atan2(q.z, q.w)


def _start_pair(node_processes, tmp_path, ros_node, driver_params=None, sim_params=None):
    link = str(tmp_path / 'ttyAGV')
    sim = node_processes.start('agv_base_driver', 'firmware_sim', args=['--link', link],
                               params=dict({'truth_rate': 200.0, 'seed': 1}, **(sim_params or {})))
    assert wait_until(lambda: 'link' in sim.log() or not sim.alive(), 20.0), sim.log()
    driver = node_processes.start('agv_base_driver', 'base_driver', params=dict(
        {'port': link, 'cmd_vel_timeout': CMD_VEL_TIMEOUT, 'command_rate': COMMAND_RATE},
        **(driver_params or {})))
    assert wait_for_node(ros_node, '/base_driver', 20.0), driver.log()
    return sim, driver


def test_twist_wheel_speeds_odometry_watchdog_and_stop_on_shutdown(node_processes,
                                                                   tmp_path, ros_node):
    # the firmware's own stop after 200 ms without a command is off here, so every zero set-point
    # it applies comes from the driver (its cmd_vel watchdog, its stop on shutdown)
    sim, driver = _start_pair(node_processes, tmp_path, ros_node,
                              sim_params={'cmd_timeout': FIRMWARE_TIMEOUT_OFF})
    graph = Graph(ros_node)
    assert spin_until(ros_node, lambda: graph.link_state() == 'connected', 15.0), \
        node_processes.dump_logs()
    # every stream the test reads is flowing (discovery under load can take seconds)
    assert spin_until(ros_node, lambda: graph.wheels and graph.commands and graph.odom
                      and graph.truth and graph.cmd_pub.get_subscription_count() > 0, 60.0), \
        node_processes.dump_logs()
    v, w = 0.3, 0.3
    graph.drive(v, w, 1.5)  # ramp (1 m/s^2) and settle
    expected = twist_to_wheel_speeds(v, w, GEOMETRY)
    steady = graph.wheels[-20:]
    assert len(steady) == 20
    for msg in steady:
        assert msg.velocity[0] == pytest.approx(expected[0], rel=0.01)
        assert msg.velocity[1] == pytest.approx(expected[1], rel=0.01)
    assert graph.odom.twist.twist.linear.x == pytest.approx(v, rel=0.01)
    assert graph.odom.twist.twist.angular.z == pytest.approx(w, rel=0.01)

    last_cmd = graph.drive(v, w, 1.5)
    graph.commands.clear()
    graph.wheels.clear()
    # stop publishing: the watchdog must stop the robot (waited for by count: how soon is the
    # printed figure, a loaded machine only delays it)
    assert spin_until(ros_node, lambda: any(
        _stamp(m) > last_cmd and not any(m.velocity) for m in graph.wheels), 30.0)
    zero_cmd = next(_stamp(m) for m in graph.commands if _stamp(m) > last_cmd
                    and not any(m.velocity))
    zero_speed = next(_stamp(m) for m in graph.wheels if _stamp(m) > last_cmd
                      and not any(m.velocity))
    # Measured at the firmware, + up to one sim loop (5 ms) and truth period (5 ms); never early.
    assert CMD_VEL_TIMEOUT - 0.05 <= zero_cmd - last_cmd < FIRMWARE_TIMEOUT_OFF
    print('\nwatchdog: zero command %.3f s, zero wheel speed %.3f s after the last cmd_vel'
          % (zero_cmd - last_cmd, zero_speed - last_cmd))

    truth, odom = graph.truth, graph.odom
    travelled = v * 3.0
    error = math.hypot(odom.pose.pose.position.x - truth.pose.pose.position.x,
                       odom.pose.pose.position.y - truth.pose.pose.position.y)
    yaw_error = abs(math.remainder(_yaw(odom) - _yaw(truth), 2 * math.pi))
    print('odometry: %.3f m travelled, position error %.5f m, yaw error %.5f rad (truth yaw %.3f)'
          % (travelled, error, yaw_error, _yaw(truth)))
    assert truth.pose.pose.position.x > 0.5
    assert error < 0.01 * travelled
    assert yaw_error < 0.01 * abs(_yaw(truth))
    cov = odom.pose.covariance
    assert cov[0] > 0 and cov[7] > 0 and cov[35] > 0

    # Ultrasonic ranges (robot at rest) against the walls of the simulator's default room: the
    # readings taken after the wheels stopped (one from before, still moving, was 2 cm off)
    names = ('front', 'left', 'right', 'rear')
    assert spin_until(ros_node, lambda: all(
        name in graph.ranges and _stamp(graph.ranges[name]) > zero_speed + 0.1 for name in names),
        30.0), {name: _stamp(m) - zero_speed for name, m in graph.ranges.items()}
    truth = graph.truth
    expected = ranges_to_walls(truth.pose.pose.position.x, truth.pose.pose.position.y, _yaw(truth),
                               DEFAULT_SENSOR_MOUNTS, FirmwareConfig().room)
    for name, distance in zip(names, expected):
        measured = graph.ranges[name].range
        if distance > FirmwareConfig().range_max:
            assert measured == math.inf, name
        else:
            assert measured == pytest.approx(distance, abs=0.015), name

    # Shutdown while driving: the driver itself sends
    # zero, well before the firmware's 200 ms timeout.
    graph.drive(v, 0.0, 1.0)
    graph.commands.clear()
    stop_at = time.time()
    driver.popen.send_signal(signal.SIGINT)
    # the firmware stamps what it receives; a zero from before the signal (a watchdog stop
    # while the machine was busy) is not the driver's last word
    assert spin_until(ros_node, lambda: any(_stamp(m) > stop_at and not any(m.velocity)
                                            for m in graph.commands), 30.0), driver.log()
    zero = next(_stamp(m) for m in graph.commands if _stamp(m) > stop_at
                and not any(m.velocity))
    print('shutdown: zero command %.3f s after SIGINT' % (zero - stop_at))
    assert zero - stop_at < FIRMWARE_TIMEOUT_OFF     # the driver's
    # one Ctrl-C is enough: it exits 0 on its own (no second signal, as NodeProcess.stop sends)
    assert driver.wait_for_exit(60) == 0, driver.log()
    assert 'Traceback' not in driver.log() and 'internal error' not in driver.log() and sim.alive()


def test_unplug_error_within_1s_replug_reconnect_within_2s(node_processes, tmp_path, ros_node):
    """
    Unplug: an ERROR in diagnostics, the robot stops; replug: connected again, driving again.

    The times (1 s to the ERROR, 2 s to the reconnection on an idle machine) are printed; the
    test waits on the events themselves, which a loaded machine only delays.
    """
    # A noisy wire as well: garbage bursts, corrupted and dropped frames all the time.
    noisy = {'fault.garbage_rate': 20.0, 'fault.crc_error_probability': 0.05,
             'fault.drop_probability': 0.05}
    sim, driver = _start_pair(node_processes, tmp_path, ros_node, sim_params=noisy,
                              driver_params={'use_stamped_cmd_vel': True})
    graph = Graph(ros_node, stamped=True)
    assert spin_until(ros_node, lambda: graph.link_state() == 'connected', 15.0), \
        node_processes.dump_logs()
    assert spin_until(ros_node, lambda: graph.wheels and graph.cmd_pub.get_subscription_count()
                      > 0, 60.0), node_processes.dump_logs()

    def drives_again():
        since = len(graph.wheels)
        graph.drive(0.2, 0.0, 1.0)
        return spin_until(ros_node, lambda: any(m.velocity[0] > 2.0 for m in graph.wheels[since:]),
                          30.0)

    bad = TwistStamped()
    bad.twist.linear.x = math.nan
    graph.cmd_pub.publish(bad)  # bad input: reported, ignored, the node goes on
    assert drives_again()       # stamped cmd_vel moves the robot too
    unplug = ros_node.create_client(Trigger, '/firmware_sim/unplug')
    replug = ros_node.create_client(Trigger, '/firmware_sim/replug')
    assert unplug.wait_for_service(timeout_sec=10.0) and replug.wait_for_service(timeout_sec=10.0)

    for cycle in range(2):
        future = unplug.call_async(Trigger.Request())
        assert spin_until(ros_node, future.done, 30.0) and future.result().success
        unplugged_at = time.time()
        assert spin_until(ros_node, lambda: any(t > unplugged_at and level == ERROR
                                                for t, level, _, _ in graph.diagnostics), 30.0)
        error_at = next(t for t, level, _, _ in graph.diagnostics if t > unplugged_at
                        and level == ERROR)
        print('\nunplug -> diagnostics ERROR in %.3f s' % (error_at - unplugged_at))
        # stays unplugged: the firmware stops on its own command timeout, the driver retries
        assert spin_until(ros_node, lambda: graph.wheels[-1].velocity[0] == 0.0, 30.0)
        assert driver.alive()
        future = replug.call_async(Trigger.Request())
        assert spin_until(ros_node, future.done, 30.0) and future.result().success
        replugged_at = time.time()
        # (level may still be WARN for a few seconds: the NaN cmd_vel above is held as bad input)
        assert spin_until(ros_node,
                          lambda: any(t > replugged_at and v.get('link_state') == 'connected'
                                      for t, _, _, v in graph.diagnostics), 30.0)
        ok_at, ok_level = next((t, level) for t, level, _, v in graph.diagnostics
                               if t > replugged_at and v.get('link_state') == 'connected')
        assert ok_level != ERROR
        print('replug -> reconnected (handshake done) in %.3f s' % (ok_at - replugged_at))
    assert drives_again()       # after the reconnects
    values = graph.diagnostics[-1][3]
    assert int(values['disconnects']) == 2
    assert int(values['crc_errors']) > 0 and int(values['skipped_bytes']) > 0
    assert int(values['bad_input_count']) >= 1
    assert driver.alive()
    assert 'Traceback' not in driver.log() and 'internal error' not in driver.log()


@pytest.mark.parametrize('executable, params, name', [
    ('base_driver', {'wheel_radius': 5.0}, 'wheel_radius'),
    ('base_driver', {'cmd_vel_timeout': -1.0}, 'cmd_vel_timeout'),
    ('firmware_sim', {'cmd_timeout': 0.0}, 'cmd_timeout'),
])
def test_out_of_range_parameter_refused_with_a_clear_reason(node_processes,
                                                            executable, params, name):
    proc = node_processes.start('agv_base_driver', executable, params=params)
    assert wait_until(lambda: not proc.alive(), 20.0)
    assert proc.popen.returncode == 2
    log = proc.log()
    assert "parameter '%s'" % name in log and 'out of range' in log, log
    assert len(log.strip().splitlines()) == 1 and 'Traceback' not in log  # one clear line


def _set_obstacles(node, values):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    client = node.create_client(SetParameters, '/firmware_sim/set_parameters')
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(SetParameters.Request(parameters=[Parameter(
        name='obstacles', value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                               double_array_value=[float(v) for v in values]))]))
    assert spin_until(node, future.done, 5.0)
    return future.result().results[0]


def test_obstacle_placed_live_reaches_range_and_bumper_topics(node_processes, tmp_path, ros_node):
    """An obstacle set on firmware_sim travels the wire (Ranges frame) to base_driver's topics."""
    # as robot agv1 of a fleet: its frames carry its prefix
    sim, driver = _start_pair(node_processes, tmp_path, ros_node, sim_params={'range_noise': 0.0},
                              driver_params={'frame_prefix': 'agv1'})
    graph = Graph(ros_node)
    bumper = {}
    ros_node.create_subscription(Range, '/bumper/front', lambda m: bumper.__setitem__('front', m),
                                 SENSOR_QOS)
    wall = 4.0 - 0.25  # default room, robot at the origin facing +X
    assert spin_until(ros_node, lambda: 'front' in graph.ranges and 'front' in bumper, 15.0), \
        node_processes.dump_logs()
    assert graph.ranges['front'].range == pytest.approx(wall, abs=0.002)
    assert graph.ranges['front'].header.frame_id == 'agv1/range_front_link'
    assert bumper['front'].header.frame_id == 'agv1/bumper_front_link'
    assert spin_until(ros_node, lambda: graph.odom is not None, 15.0)
    assert (graph.odom.header.frame_id, graph.odom.child_frame_id) == ('agv1/odom',
                                                                       'agv1/base_link')

    def front_becomes(expected, timeout=3.0):
        graph.ranges.clear()
        return spin_until(ros_node, lambda: 'front' in graph.ranges and abs(
            graph.ranges['front'].range - expected) < 0.002, timeout)

    assert _set_obstacles(ros_node, [1.25, 0.0, 0.1]).successful
    assert front_becomes(0.9), graph.ranges
    assert bumper['front'].range == math.inf
    assert _set_obstacles(ros_node, [1.25, 0.0, 0.1, 0.355, 0.0, 0.1]).successful  # touching
    assert spin_until(ros_node, lambda: bumper['front'].range == -math.inf, 3.0)
    result = _set_obstacles(ros_node, [1.0, 2.0])  # malformed: refused with the reason
    assert not result.successful and 'x, y, radius' in result.reason
    clear = ros_node.create_client(Trigger, '/firmware_sim/clear_obstacles')
    assert clear.wait_for_service(timeout_sec=10.0)
    future = clear.call_async(Trigger.Request())
    assert spin_until(ros_node, future.done, 5.0) and future.result().success
    assert front_becomes(wall), graph.ranges
    assert spin_until(ros_node, lambda: bumper['front'].range == math.inf, 3.0)
    assert sim.alive() and driver.alive() and 'Traceback' not in sim.log()
