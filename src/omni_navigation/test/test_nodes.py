"""navigator and pose_fusion as separate processes; the probe plays the robot (unicycle)."""
import math

import numpy as np
import yaml
from geometry_msgs.msg import PoseWithCovarianceStamped, Twist, TransformStamped
from nav_msgs.msg import Odometry, Path
from sensor_msgs.msg import Range
from std_msgs.msg import String
from std_srvs.srv import Trigger

from omni_common.qos import LATCHED_QOS, RELIABLE_QOS, SENSOR_QOS
from omni_common.stamps import stamp_to_seconds as stamp_seconds
from omni_navigation.messages import fill_pose, path_message
from omni_navigation.path_following import distance_to_polyline
from omni_testing.graph_probe import spin_for, spin_until, wait_for_node
from simulation import unicycle_step


class SimulatedRobot:
    """Integrates /cmd_vel (first-order lag) and publishes pose + odometry at 50 Hz."""

    def __init__(self, node, pose=(0.0, 0.5, 0.0)):
        self.node = node
        self.pose = np.array(pose, dtype=float)
        self.v = self.w = 0.0
        self.cmd = (0.0, 0.0)
        self.commands = []
        self.trace = []
        self.modes = []
        self.pose_pub = node.create_publisher(PoseWithCovarianceStamped,
                                              '/agv/pose_fused', RELIABLE_QOS)
        self.odom_pub = node.create_publisher(Odometry, '/odom', RELIABLE_QOS)
        self.teleop_pub = node.create_publisher(Twist, '/cmd_vel_teleop', RELIABLE_QOS)
        self.range_pub = node.create_publisher(Range, '/range/front', SENSOR_QOS)
        self.path_pub = node.create_publisher(Path, '/navigator/path', LATCHED_QOS)
        node.create_subscription(Twist, '/cmd_vel', self.on_cmd, RELIABLE_QOS)
        node.create_subscription(String, '/navigator/mode',
                                 lambda m: self.modes.append(m.data), LATCHED_QOS)
        self.front_range = math.inf
        self.teleop = None
        node.create_timer(0.02, self.tick)

    def on_cmd(self, msg):
        self.cmd = (msg.linear.x, msg.angular.z)
        self.commands.append((self.now(), msg.linear.x, msg.angular.z))

    def now(self):
        return self.node.get_clock().now().nanoseconds * 1e-9

    def tick(self):
        alpha = 1.0 - math.exp(-0.02 / 0.05)
        self.v += alpha * (self.cmd[0] - self.v)
        self.w += alpha * (self.cmd[1] - self.w)
        self.pose = unicycle_step(self.pose, self.v, self.w, 0.02)
        self.trace.append((self.now(),) + tuple(self.pose))
        stamp = self.node.get_clock().now().to_msg()
        pose = PoseWithCovarianceStamped()
        pose.header.stamp, pose.header.frame_id = stamp, 'map'
        fill_pose(pose.pose.pose, *self.pose)
        pose.pose.covariance = list(np.diag([1e-4, 1e-4, 0, 0, 0, 1e-4]).ravel())
        self.pose_pub.publish(pose)
        odom = Odometry()
        odom.header.stamp, odom.header.frame_id = stamp, 'odom'
        odom.twist.twist.linear.x, odom.twist.twist.angular.z = self.v, self.w
        self.odom_pub.publish(odom)
        rng = Range(min_range=0.02, max_range=4.0, range=float(self.front_range))
        rng.header.stamp = stamp
        self.range_pub.publish(rng)
        if self.teleop is not None:
            twist = Twist()
            twist.linear.x, twist.angular.z = self.teleop
            self.teleop_pub.publish(twist)


def call(node, service):
    client = node.create_client(Trigger, service)
    assert spin_until(node, client.service_is_ready, 10.0), service
    future = client.call_async(Trigger.Request())
    assert spin_until(node, future.done, 10.0)
    return future.result()


def recent_commands(robot, seconds):
    now = robot.now()
    return np.array([c[1:] for c in robot.commands if c[0] > now - seconds]).reshape(-1, 2)


def test_modes_teleop_watchdog_teach_playback_and_obstacle(node_processes, ros_node, tmp_path):
    taught_file = tmp_path / 'taught.yaml'
    taught_file.write_text('user data\n')  # an existing file must never be overwritten
    proc = node_processes.start('omni_navigation', 'navigator', params={
        'taught_path_file': str(tmp_path / 'missing-dir' / 'taught.yaml'),
        'teleop_timeout': 0.3, 'front_bumper_topics': [''], 'rear_bumper_topics': [''],
        'rear_range_topics': ['']})
    assert wait_for_node(ros_node, '/navigator', 20.0), proc.log()
    robot = SimulatedRobot(ros_node)
    assert spin_until(ros_node, lambda: robot.modes and robot.modes[-1] == 'idle',
                      10.0), proc.log()

    # Preconditions: nothing taught, no path.
    assert not call(ros_node, '/navigator/mode/playback').success
    assert not call(ros_node, '/navigator/mode/autonomous').success

    # Remote: teleop passes through; the watchdog zeroes a silent teleop.
    robot.teleop = (0.2, 0.0)
    assert call(ros_node, '/navigator/mode/remote').success
    spin_for(ros_node, 1.5)
    assert np.allclose(recent_commands(robot, 0.5), [0.2, 0.0])
    robot.teleop = None
    spin_for(ros_node, 0.8)
    assert np.allclose(recent_commands(robot, 0.3), 0.0)

    # A switch stops the robot first, even with teleop still coming in.
    robot.teleop = (0.25, 0.0)
    spin_for(ros_node, 1.0)
    assert call(ros_node, '/navigator/mode/teach').success
    spin_for(ros_node, 0.15)
    assert np.allclose(recent_commands(robot, 0.1), 0.0)
    assert spin_until(ros_node, lambda: robot.v > 0.2, 5.0)

    # Obstacle stop applies to teleop too.
    robot.front_range = 0.2
    spin_for(ros_node, 0.5)
    assert np.allclose(recent_commands(robot, 0.2)[:, 0], 0.0)
    robot.front_range = math.inf

    # Teach: drive a curve by hand, then end teaching (saves to the configured file).
    teach_start = robot.now()
    for w in (0.0, 0.4, 0.4, 0.0, -0.3):
        robot.teleop = (0.25, w)
        spin_for(ros_node, 1.5)
    teach_end = robot.now()
    robot.teleop = None
    assert call(ros_node, '/navigator/mode/idle').success
    saved = tmp_path / 'missing-dir' / 'taught.yaml'
    assert spin_until(ros_node, lambda: saved.exists(), 5.0), proc.log()
    assert len(yaml.safe_load(saved.read_text())['waypoints']) > 20
    response = call(ros_node, '/navigator/save_taught_path')
    assert response.success and response.message.endswith('taught-1.yaml')  # no overwrite
    assert taught_file.read_text() == 'user data\n'
    taught = np.array([t[1:3] for t in robot.trace if teach_start + 0.5 < t[0] < teach_end])

    # Playback: go back to the start by teleport (a new pose), follow the taught path.
    spin_until(ros_node, lambda: abs(robot.v) < 0.01, 5.0)
    robot.pose = np.array([taught[0, 0], taught[0, 1], 0.0])
    spin_for(ros_node, 0.5)
    start = robot.now()
    assert call(ros_node, '/navigator/mode/playback').success
    assert spin_until(ros_node, lambda: len(robot.trace) and robot.now() - start > 3.0 and
                      abs(robot.v) < 0.005 and robot.now() - start > 5.0, 40.0)
    played = np.array([t[1:3] for t in robot.trace if t[0] > start + 0.5])
    errors = distance_to_polyline(played, taught)
    print('teach/playback RMS %.4f m' % np.sqrt(np.mean(errors ** 2)))
    assert np.sqrt(np.mean(errors ** 2)) < 0.05
    assert np.hypot(*(played[-1] - taught[-1])) < 0.1

    # Autonomous on a published path; an obstacle stops it, clearing it resumes.
    line_start = robot.pose[:2]
    heading = robot.pose[2]
    goal = line_start + 1.5 * np.array([math.cos(heading), math.sin(heading)])
    robot.path_pub.publish(path_message([[*line_start, 0.0], [*goal, 0.0]],
                                        ros_node.get_clock().now().to_msg()))
    spin_for(ros_node, 0.5)
    assert call(ros_node, '/navigator/mode/autonomous').success
    assert spin_until(ros_node, lambda: robot.v > 0.2, 10.0), proc.log()
    robot.front_range = 0.25
    spin_for(ros_node, 1.5)
    assert abs(robot.v) < 0.01
    held = robot.pose.copy()
    spin_for(ros_node, 1.0)
    assert np.hypot(*(robot.pose[:2] - held[:2])) < 0.005
    robot.front_range = math.inf
    assert spin_until(ros_node, lambda: robot.v > 0.1, 5.0)
    assert spin_until(ros_node,
                      lambda: np.hypot(*(robot.pose[:2] - goal)) < 0.08 and abs(robot.v) < 0.01,
                      20.0)
    assert proc.alive()
    assert robot.modes[-1] == 'autonomous'


def test_pose_fusion_smooths_delayed_poses_and_survives_bad_input(node_processes, ros_node):
    proc = node_processes.start('omni_navigation', 'pose_fusion')
    assert wait_for_node(ros_node, '/pose_fusion', 20.0), proc.log()
    fused, corrections = [], []
    ros_node.create_subscription(PoseWithCovarianceStamped, '/agv/pose_fused',
                                 fused.append, RELIABLE_QOS)
    ros_node.create_subscription(TransformStamped, '/agv/map_to_odom',
                                 corrections.append, RELIABLE_QOS)
    odom_pub = ros_node.create_publisher(Odometry, '/odom', RELIABLE_QOS)
    pose_pub = ros_node.create_publisher(PoseWithCovarianceStamped, '/agv/pose', RELIABLE_QOS)
    assert spin_until(ros_node,
                      lambda: pose_pub.get_subscription_count()
                      and odom_pub.get_subscription_count(), 10.0)
    # Truth: 0.2 m/s along +X from (1, 1) in map; odometry starts at its own origin.
    clock = ros_node.get_clock()
    t0 = clock.now().nanoseconds * 1e-9
    pending = []
    rng = np.random.default_rng(0)
    while clock.now().nanoseconds * 1e-9 - t0 < 4.0:
        now_msg = clock.now().to_msg()
        t = stamp_seconds(now_msg) - t0
        odom = Odometry()
        odom.header.stamp, odom.header.frame_id = now_msg, 'odom'
        fill_pose(odom.pose.pose, 0.2 * t, 0.0, 0.0)
        odom_pub.publish(odom)
        if not pending or t - pending[-1][0] > 0.1:
            msg = PoseWithCovarianceStamped()
            msg.header.stamp, msg.header.frame_id = now_msg, 'map'
            fill_pose(msg.pose.pose, 1.0 + 0.2 * t + rng.normal(0, 0.01),
                      1.0 + rng.normal(0, 0.01), 0.0)
            msg.pose.covariance = list(np.diag([1e-4, 1e-4, 0, 0, 0, 1e-3]).ravel())
            pending.append((t, msg))
        for item in [p for p in pending if t - p[0] >= 0.12 and p[1] is not None]:
            pose_pub.publish(item[1])  # 120 ms late, like the localizer
            pending[pending.index(item)] = (item[0], None)
        bad = PoseWithCovarianceStamped()
        bad.header.frame_id = 'map'
        bad.pose.pose.position.x = float('nan')
        pose_pub.publish(bad)
        spin_for(ros_node, 0.02)
    spin_for(ros_node, 0.3)
    assert proc.alive(), proc.log()
    assert len(fused) > 50 and corrections
    last = fused[-1]
    t = stamp_seconds(last.header.stamp) - t0
    assert abs(last.pose.pose.position.x - (1.0 + 0.2 * t)) < 0.02
    assert abs(last.pose.pose.position.y - 1.0) < 0.02
    assert abs(corrections[-1].transform.translation.x - 1.0) < 0.02
    assert corrections[-1].header.frame_id == 'map' and corrections[-1].child_frame_id == 'odom'
