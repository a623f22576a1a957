"""
Fault suite (issue 14): each hostile case against real node processes, with the outcome asserted.

Bad start-up input (a missing, unparsable, 100 kB deeply nested or FIFO parameter file, an
unparsable ``-p``, a FIFO, device or deeply nested calibration file, for every node that reads
one) must end in one ``error:`` line naming the file or argument and exit code 2, never a
traceback or a hang. A misspelt override is warned about (refused with strict_parameters).
SIGINT/SIGTERM stop every executable with exit code 0, and the navigator and the base driver
send their stop command first. Absurd stamps are ignored and counted, a backward jump restarts
/agv/path, a bag replayed twice gives its poses twice, wrong image sizes and noise are refused.

Where each item of the issue is checked (all against separate processes):

1. record --overwrite keeps other files, refuses a non-bag: omni_bringup
   test_bag_tools.py::test_record_overwrite_keeps_the_users_other_files
2. future / zero stamps, /agv/path after a jump back:
   test_absurd_stamps_ignored_and_a_jump_back_restarts_the_path,
   test_tracker_and_detector_refuse_zero_stamps_and_wrong_sizes; /agv/path at most every
   path_period and at the stop: test_path_goes_out_at_most_every_path_period_and_at_the_stop
3. a bag replayed twice / looped: test_a_bag_replayed_twice_into_one_graph_gives_its_poses_twice,
   test_lockstep_replay.py (--loop 3: three times the poses)
4. deep YAML: test_every_node_refuses_a_deep_params_file_in_one_line, the deep calibration
   cases, test_tools_refuse_hostile_files_in_one_line
5. bad --params-file or -p: test_bad_arguments_and_hostile_files_are_one_line_and_exit_2
6. misspelt overrides: test_misspelt_override_warned_and_refused_when_strict
7. FIFO / device calibration files:
   test_every_calibration_reader_refuses_hostile_calibration_files and the localizer's cases
8. replay of a wrong-typed image topic: omni_bringup
   test_bag_tools.py::test_replay_refuses_an_image_topic_of_the_wrong_type
9. SIGINT / SIGTERM: test_sigint_and_sigterm_stop_every_executable_cleanly_after_the_stop_command
10. sockets and packets: test_dds_sockets.py
11. image sizes and beacon evidence: test_tracker_and_detector_refuse_zero_stamps_and_wrong_sizes,
    test_tracker_starts_only_on_beacon_evidence_not_on_noise
12. docs: test_docs.py::test_readme_names_the_paper_and_the_base_driver_diagnostics_rate
"""
import os
import signal
import subprocess
import time

import pytest
from geometry_msgs.msg import Twist
from sensor_msgs.msg import JointState

from omni_common.qos import PER_FRAME_PUBLISHER_QOS, RELIABLE_QOS
from omni_testing.graph_probe import spin_until, wait_for_node
from omni_testing.processes import find_executable, wait_until

NODES = [('omni_calib', 'rectifier'), ('omni_tracker', 'beacon_detector'),
         ('omni_tracker', 'beacon_tracker'), ('omni_localizer', 'localizer'),
         ('agv_base_driver', 'base_driver'), ('agv_base_driver', 'firmware_sim'),
         ('omni_navigation', 'pose_fusion'), ('omni_navigation', 'navigator'),
         ('omni_sim', 'camera_sim')]
BAG = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'bags',
                   'stress_occlusion_short')
DEPTH = 25_000  # '[' * DEPTH + ']' * DEPTH: 50 kB; with the mapping case over 100 kB in all


@pytest.fixture(scope='module')
def hostile(tmp_path_factory):
    """Hostile files: deep YAML (params and calibration), a FIFO, an unparsable file."""
    root = tmp_path_factory.mktemp('hostile')
    files = {'deep_params': root / 'deep_params.yaml', 'deep_calibration': root / 'deep.yaml',
             'unparsable': root / 'unparsable.yaml', 'fifo': root / 'fifo.yaml',
             'not_params': root / 'list.yaml'}
    files['deep_params'].write_text('/**:\n  ros__parameters:\n    lens_height: '
                                    + '[' * DEPTH + ']' * DEPTH + '\n')
    files['deep_calibration'].write_text('schema_version: 2\ncamera_model: '
                                         + '{a: ' * DEPTH + '1' + '}' * DEPTH + '\n')
    assert files['deep_params'].stat().st_size + files['deep_calibration'].stat().st_size > 1e5
    files['unparsable'].write_text('/**:\n  ros__parameters: {lens_height: [1, 2\n')
    files['not_params'].write_text('- 1\n- 2\n')
    os.mkfifo(files['fifo'])  # nobody ever writes: opening it for reading would block for ever
    return {key: str(path) for key, path in files.items()}


def run_concurrently(commands, timeout=120):
    """Run every command at once; ``[(returncode, stdout + stderr), ...]`` (a hang fails)."""
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              stdin=subprocess.DEVNULL) for cmd in commands]
    results = []
    for proc, cmd in zip(procs, commands):
        try:
            output, _ = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            output, _ = proc.communicate()
            pytest.fail('%s hung: %s' % (' '.join(cmd), output))
        results.append((proc.returncode, output))
    return results


def assert_one_error_line(returncode, output, names, command):
    lines = [line for line in output.splitlines() if line.strip()]
    assert returncode == 2, (command, returncode, output)
    assert 'Traceback' not in output and len(lines) == 1, (command, output)
    assert 'error:' in lines[0] and names in lines[0], (command, lines[0])


def test_every_node_refuses_a_deep_params_file_in_one_line(hostile):
    commands = [[find_executable(package, exe), '--ros-args', '--params-file',
                 hostile['deep_params']] for package, exe in NODES]
    for command, (returncode, output) in zip(commands, run_concurrently(commands)):
        assert_one_error_line(returncode, output, hostile['deep_params'], command)
        assert 'nest' in output, output


CASES = [
    (['--params-file', '/no/such/params.yaml'], '/no/such/params.yaml'),
    (['--params-file', 'unparsable'], 'unparsable'),
    (['--params-file', 'fifo'], 'fifo'),
    (['--params-file', 'not_params'], 'not_params'),
    (['-p', 'lens_height:=[1, 2'], '-p lens_height:=[1, 2'),
    (['-p', 'lens_height:=-3.0'], 'lens_height'),
    (['-p', 'calibration_file:=deep_calibration'], 'deep_calibration'),
    (['-p', 'calibration_file:=fifo'], 'fifo'),
    (['-p', 'calibration_file:=/dev/zero'], '/dev/zero'),
]


def test_bad_arguments_and_hostile_files_are_one_line_and_exit_2(hostile):
    def resolve(arg):
        if ':=' in arg:
            name, _, value = arg.partition(':=')
            return '%s:=%s' % (name, hostile.get(value, value))
        return hostile.get(arg, arg)
    localizer = find_executable('omni_localizer', 'localizer')
    commands = [[localizer, '--ros-args'] + [resolve(a) for a in args] for args, _ in CASES]
    results = run_concurrently(commands)
    for (args, names), command, (returncode, output) in zip(CASES, commands, results):
        assert_one_error_line(returncode, output, resolve(names), command)


CALIBRATION_READERS = [('omni_calib', 'rectifier'), ('omni_tracker', 'beacon_detector'),
                       ('omni_tracker', 'beacon_tracker')]   # and the localizer, above


def test_every_calibration_reader_refuses_hostile_calibration_files(hostile):
    """Issues 14.4 and 14.7 for each node that reads a calibration file, not only the localizer."""
    cases = [(package, exe, path) for package, exe in CALIBRATION_READERS
             for path in (hostile['deep_calibration'], hostile['fifo'], '/dev/zero')]
    commands = [[find_executable(package, exe), '--ros-args', '-p', 'calibration_file:=' + path]
                for package, exe, path in cases]
    for (_, _, path), command, (returncode, output) in zip(cases, commands,
                                                           run_concurrently(commands)):
        assert_one_error_line(returncode, output, path, command)


def test_tools_refuse_hostile_files_in_one_line(hostile, tmp_path):
    bag = tmp_path / 'bag'
    bag.mkdir()
    os.mkfifo(bag / 'metadata.yaml')
    deep_bag = tmp_path / 'deep_bag'      # record --overwrite reads the metadata it replaces
    deep_bag.mkdir()
    (deep_bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: '
                                            + '[' * DEPTH + ']' * DEPTH + '\n')
    commands = [
        [find_executable('omni_lab', 'bag_eval'), BAG, '--params',
         hostile['deep_params']],
        [find_executable('omni_lab', 'bag_eval'), BAG, '--params',
         hostile['fifo']],
        [find_executable('omni_lab', 'bag_eval'), BAG,
         '--calibration', hostile['deep_calibration']],
        [find_executable('omni_bringup', 'replay'), str(bag)],
        [find_executable('omni_bringup', 'record'), str(deep_bag), '--all', '--overwrite',
         '--quiet'],
    ]
    for command, (returncode, output) in zip(commands, run_concurrently(commands)):
        lines = [line for line in output.splitlines() if line.strip()]
        assert returncode != 0 and 'Traceback' not in output and len(lines) == 1, \
            (command, output)
        assert 'error' in lines[0].lower(), (command, lines[0])


def test_misspelt_override_warned_and_refused_when_strict(node_processes):
    tracker = node_processes.start('omni_tracker', 'beacon_tracker',
                                   ros_args=['-p', 'n_particle:=-5', '-p', 'sed:=3'])
    strict = node_processes.start('omni_tracker', 'beacon_tracker', node_name='strict_tracker',
                                  ros_args=['-p', 'n_particle:=-5', '-p',
                                            'strict_parameters:=true'])
    assert wait_until(lambda: 'no parameter of' in tracker.log() or not tracker.alive(),
                      60), tracker.log()
    assert tracker.alive(), tracker.log()
    warning = next(line for line in tracker.log().splitlines() if 'no parameter' in line)
    assert "'n_particle' (did you mean 'n_particles'?)" in warning
    assert "'sed' (did you mean 'seed'?)" in warning, warning
    assert strict.wait_for_exit(60) == 2, strict.log()
    lines = [line for line in strict.log().splitlines() if line.strip()]
    assert len(lines) == 1 and "'n_particle'" in lines[0] and 'strict' in lines[0], lines


class StopProbe:
    """The probe side of the stop test: teleop in, /cmd_vel and wheel commands recorded."""

    def __init__(self, node):
        self.node = node
        self.cmd_vel = []        # (monotonic time, linear x)
        self.wheels = []         # (monotonic time, max |wheel velocity|)
        self.teleop = node.create_publisher(Twist, '/cmd_vel_teleop', RELIABLE_QOS)
        self.cmd_pub = node.create_publisher(Twist, '/cmd_vel', RELIABLE_QOS)
        self.drive_teleop = True
        self.drive_cmd_vel = False
        node.create_subscription(Twist, '/cmd_vel', lambda m: self.cmd_vel.append(
            (time.monotonic(), m.linear.x)), RELIABLE_QOS)
        node.create_subscription(JointState, '/firmware_sim/wheel_command',
                                 lambda m: self.wheels.append(
                                     (time.monotonic(), max(map(abs, m.velocity), default=0.0))),
                                 RELIABLE_QOS)
        node.create_timer(0.05, self.tick)

    def tick(self):
        moving = Twist()
        moving.linear.x = 0.2
        if self.drive_teleop:
            self.teleop.publish(moving)
        if self.drive_cmd_vel:
            self.cmd_pub.publish(moving)


def _stop_and_wait(proc, sig, ros_node):
    at = time.monotonic()
    proc.popen.send_signal(sig)
    spin_until(ros_node, lambda: not proc.alive(), 30)
    return at, proc.wait_for_exit(5)


def test_sigint_and_sigterm_stop_every_executable_cleanly_after_the_stop_command(
        node_processes, ros_node, tmp_path):
    probe = StopProbe(ros_node)
    link = str(tmp_path / 'ttyAGV')
    started = {}
    started['firmware_sim'] = node_processes.start('agv_base_driver', 'firmware_sim',
                                                   args=['--link', link])
    assert wait_until(lambda: os.path.exists(link) or not started['firmware_sim'].alive(), 60), \
        started['firmware_sim'].log()
    # no watchdog: a zero wheel command after the signal can only be the shutdown's
    started['base_driver'] = node_processes.start('agv_base_driver', 'base_driver',
                                                  params={'port': link, 'cmd_vel_timeout': 0.0})
    started['navigator'] = node_processes.start(
        'omni_navigation', 'navigator',
        params={'initial_mode': 'remote', 'taught_path_file': str(tmp_path / 'taught.yaml')})
    for package, exe in NODES:
        if exe not in started:
            params = {'rate': 1.0} if exe == 'camera_sim' else None
            started[exe] = node_processes.start(package, exe, params=params)
    started['replay'] = node_processes.start('omni_bringup', 'replay',
                                             [BAG, '--loop', '--quiet'])
    started['record'] = node_processes.start('omni_bringup', 'record',
                                             [str(tmp_path / 'recorded'), '--topics',
                                              '/navigator/mode', '--quiet'])
    started['image_stream'] = node_processes.start(
        'omni_lab', 'image_stream', ['--rate', '5', '--count', '100000', '--width', '32',
                                     '--height', '32', '--topic', '/fault_suite/stream'])
    for name in ('firmware_sim', 'base_driver', 'navigator', 'rectifier', 'beacon_detector',
                 'beacon_tracker', 'localizer', 'pose_fusion', 'camera_sim', 'omni_replay',
                 'omni_record', 'image_stream'):
        assert wait_for_node(ros_node, '/' + name, 90), (name, node_processes.dump_logs())

    # navigator in remote mode passes the teleop on; the last /cmd_vel it sends must be zero
    assert spin_until(ros_node, lambda: sum(v > 0.1 for _, v in probe.cmd_vel) >= 3, 60), \
        node_processes.dump_logs()
    at, code = _stop_and_wait(started['navigator'], signal.SIGINT, ros_node)
    assert code == 0, started['navigator'].log()
    assert spin_until(ros_node, lambda: any(t > at and v == 0.0 for t, v in probe.cmd_vel), 10), \
        probe.cmd_vel[-5:]
    assert probe.cmd_vel[-1][1] == 0.0, probe.cmd_vel[-5:]

    # base driver driving on the probe's /cmd_vel: it commands zero wheels before it exits
    probe.drive_teleop, probe.drive_cmd_vel = False, True
    assert spin_until(ros_node, lambda: sum(v > 0.1 for _, v in probe.wheels) >= 3, 60), \
        node_processes.dump_logs()
    at, code = _stop_and_wait(started['base_driver'], signal.SIGTERM, ros_node)
    assert code == 0, started['base_driver'].log()
    assert spin_until(ros_node, lambda: any(t > at and v == 0.0 for t, v in probe.wheels), 10), \
        probe.wheels[-5:]
    probe.drive_cmd_vel = False

    rest = [name for name in started if name not in ('navigator', 'base_driver')]
    for i, name in enumerate(rest):
        started[name].popen.send_signal(signal.SIGINT if i % 2 == 0 else signal.SIGTERM)
    for name in rest:
        assert started[name].wait_for_exit(30) == 0, (name, started[name].log())
    for name, proc in started.items():
        assert 'Traceback' not in proc.log(), (name, proc.log())


def _beacon_pixels(pose):
    """Exact pixels of beacons A and B seen from ``pose`` (x, y, yaw) through the nominal lens."""
    import numpy as np
    from omni_calib.fisheye_model import FisheyeModel, NOMINAL_LENS, base_to_optical
    beacons = np.array([[0.0, 0.0, 2.43], [1.67, 0.0, 2.46]])  # the graph's default map
    x, y, yaw = pose
    d = beacons - np.array([x, y, 0.88])
    c, s = np.cos(yaw), np.sin(yaw)
    rays = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], -1)
    lens = FisheyeModel(NOMINAL_LENS['f'], NOMINAL_LENS['cx'], NOMINAL_LENS['cy'],
                        NOMINAL_LENS['k'])
    return lens.ray_to_pixel(base_to_optical(rays))


class TrackFeed:
    """The probe as both trackers: tracks and statuses for frames stamped as asked."""

    def __init__(self, node, pose):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from nav_msgs.msg import Odometry, Path
        from omni_common.qos import LATCHED_QOS
        self.node, self.pixels = node, _beacon_pixels(pose)
        self.poses, self.paths, self.values = [], [], {}
        self.publishers = {name: (node.create_publisher(Odometry, '/omni/beacon_%s/track' % name,
                                                        PER_FRAME_PUBLISHER_QOS),
                                  node.create_publisher(DiagnosticArray,
                                                        '/omni/beacon_%s/status' % name,
                                                        PER_FRAME_PUBLISHER_QOS))
                           for name in 'ab'}
        # volatile: a pose sent before this subscription matched is lost (connected waits)
        self.pose_subscription = node.create_subscription(
            PoseWithCovarianceStamped, '/agv/pose', self.poses.append, RELIABLE_QOS)
        node.create_subscription(Path, '/agv/path', self.paths.append, LATCHED_QOS)
        node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diagnostics,
                                 RELIABLE_QOS)

    def on_diagnostics(self, msg):
        for status in msg.status:
            if status.name == 'localizer':
                self.values.update({kv.key: kv.value for kv in status.values})

    def connected(self):
        # This side matching the localizer's pose publisher is not enough: a pose it sends
        # before it has matched this subscription too is lost (volatile). Its diagnostics
        # arriving shows it has discovered this node's subscriptions, announced together.
        return self.pose_subscription.get_publisher_count() > 0 and bool(self.values) and all(
            p.get_subscription_count() > 0 for pair in self.publishers.values() for p in pair)

    def frame(self, stamp_ns):
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        from nav_msgs.msg import Odometry
        from omni_common.stamps import ns_to_stamp
        stamp = ns_to_stamp(stamp_ns)
        for index, name in enumerate('ab'):
            status = DiagnosticArray()
            status.header.stamp = stamp
            status.status = [DiagnosticStatus(name='beacon_%s' % name, message='tracking',
                                              values=[KeyValue(key='state', value='tracking')])]
            track = Odometry()
            track.header.stamp = stamp
            track.child_frame_id = 'beacon_%s' % name
            track.pose.pose.position.x, track.pose.pose.position.y = map(
                float, self.pixels[index])
            track.pose.covariance[0] = track.pose.covariance[7] = 0.25
            self.publishers[name][1].publish(status)
            self.publishers[name][0].publish(track)

    def path_stamps(self):
        from omni_common.stamps import stamp_to_ns
        return [stamp_to_ns(p.header.stamp) for p in self.paths[-1].poses] if self.paths else []


def test_absurd_stamps_ignored_and_a_jump_back_restarts_the_path(node_processes, ros_node):
    from omni_common.stamps import NS_PER_S, stamp_to_ns
    # stamps, not motion, are under test: frames 30 s apart need no confirming second pose
    localizer = node_processes.start('omni_localizer', 'localizer', params={'motion_gap': 0.0})
    feed = TrackFeed(ros_node, (1.31, 1.35, 0.785))
    assert spin_until(ros_node, feed.connected, 60), localizer.log()
    now = ros_node.get_clock().now().nanoseconds
    normal = [now + i * NS_PER_S // 10 for i in range(12)]

    def send(stamps, poses_expected):
        for stamp in stamps:
            feed.frame(stamp)
        assert spin_until(ros_node, lambda: len(feed.poses) >= poses_expected, 30), \
            (len(feed.poses), localizer.log())

    send(normal[:4], 4)
    # one frame stamped a day ahead, one stamped 0: ignored, counted; the path goes on growing
    feed.frame(now + 86400 * NS_PER_S)
    feed.frame(0)
    send(normal[4:8], 8)
    assert spin_until(ros_node, lambda: feed.path_stamps() == normal[:8], 10), feed.path_stamps()
    assert spin_until(ros_node, lambda: int(feed.values.get('stamps_future', 0)) >= 4
                      and int(feed.values.get('stamps_zero', 0)) >= 4, 10), feed.values
    # a frame 30 s ahead is still plausible; the stamps then jump back: a new path, not frozen
    send([now + 30 * NS_PER_S], 9)
    send(normal[8:12], 13)
    assert spin_until(ros_node, lambda: feed.path_stamps() == normal[8:12], 10), feed.path_stamps()
    assert all(stamp_to_ns(p.header.stamp) > 0 for p in feed.poses)
    assert sorted(stamp_to_ns(p.header.stamp) for p in feed.poses) == sorted(
        normal + [now + 30 * NS_PER_S])
    assert spin_until(ros_node, lambda: int(feed.values.get('path_restarts', 0)) == 1, 10), \
        feed.values
    assert localizer.alive()


def test_path_goes_out_at_most_every_path_period_and_at_the_stop(node_processes, ros_node):
    from omni_common.stamps import NS_PER_S
    # a period longer than the test: the path may only come from the stop
    localizer = node_processes.start('omni_localizer', 'localizer',
                                     params={'motion_gap': 0.0, 'path_period': 3600.0})
    feed = TrackFeed(ros_node, (1.31, 1.35, 0.785))
    assert spin_until(ros_node, feed.connected, 60), localizer.log()
    now = ros_node.get_clock().now().nanoseconds
    stamps = [now + i * NS_PER_S // 10 for i in range(5)]
    for stamp in stamps:
        feed.frame(stamp)
    assert spin_until(ros_node, lambda: len(feed.poses) >= len(stamps), 30), localizer.log()
    assert feed.paths == []
    assert localizer.stop() == 0, localizer.log()
    assert spin_until(ros_node, lambda: feed.path_stamps() == stamps, 10), feed.path_stamps()
    assert len(feed.paths) == 1


def test_tracker_and_detector_refuse_zero_stamps_and_wrong_sizes(node_processes, ros_node):
    import numpy as np
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import Image
    from omni_common.image_codec import bgr_to_image
    from omni_common.qos import SENSOR_QOS
    from omni_common.stamps import ns_to_stamp, stamp_to_ns
    tracker = node_processes.start('omni_tracker', 'beacon_tracker')
    detector = node_processes.start('omni_tracker', 'beacon_detector')
    statuses, values = [], {'beacon_tracker_a': {}, 'beacon_detector': {}}
    ros_node.create_subscription(DiagnosticArray, '/omni/beacon_a/status',
                                 lambda m: statuses.append(stamp_to_ns(m.header.stamp)),
                                 RELIABLE_QOS)
    ros_node.create_subscription(
        DiagnosticArray, '/diagnostics', lambda m: [
            values[s.name].update({kv.key: kv.value for kv in s.values})
            for s in m.status if s.name in values], RELIABLE_QOS)
    images = ros_node.create_publisher(Image, '/omni/image_raw', SENSOR_QOS)
    assert spin_until(ros_node, lambda: images.get_subscription_count() >= 2, 60), \
        node_processes.dump_logs()
    now = ros_node.get_clock().now().nanoseconds
    frame, small = np.zeros((800, 800, 3), np.uint8), np.zeros((480, 640, 3), np.uint8)
    frame_id = 'omni_camera_optical_frame'
    sent = 0
    # best effort: resend until the good frame's status shows the tracker took images
    while not spin_until(ros_node, lambda: now in statuses, 0.5) and sent < 40:
        images.publish(bgr_to_image(frame, ns_to_stamp(0), frame_id))
        images.publish(bgr_to_image(small, ns_to_stamp(now - 1), frame_id))
        images.publish(bgr_to_image(frame, ns_to_stamp(now), frame_id))
        sent += 1
    assert now in statuses, tracker.log()
    # the detector keeps only the newest frame: give it the wrong-sized one alone
    sent = 0
    while not spin_until(ros_node, lambda: 'does not match' in detector.log(), 0.5) \
            and sent < 40:
        images.publish(bgr_to_image(small, ns_to_stamp(now + 1), frame_id))
        sent += 1
    assert spin_until(ros_node, lambda: int(values['beacon_tracker_a'].get('stamps_zero', 0))
                      and int(values['beacon_tracker_a'].get('image_size_mismatches', 0))
                      and int(values['beacon_detector'].get('image_size_mismatches', 0)), 10), \
        values
    assert 0 not in statuses and now - 1 not in statuses and now + 1 not in statuses
    assert '640x480 does not match the camera model 800x800' in detector.log()


def test_tracker_starts_only_on_beacon_evidence_not_on_noise(node_processes, ros_node):
    import numpy as np
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from sensor_msgs.msg import Image
    from omni_common.image_codec import bgr_to_image
    from omni_common.qos import SENSOR_QOS
    from omni_common.stamps import ns_to_stamp, stamp_to_ns
    from omni_tracker.appearance import BeaconAppearance
    from omni_tracker.detector import BeaconDetector
    from omni_tracker.messages import detection_message
    from omni_tracker.synthetic_scene import SequenceSpec, make_sequence
    tracker = node_processes.start('omni_tracker', 'beacon_tracker')
    states, values = {}, {}
    ros_node.create_subscription(
        DiagnosticArray, '/omni/beacon_a/status', lambda m: states.__setitem__(
            stamp_to_ns(m.header.stamp), m.status[0].message), RELIABLE_QOS)
    ros_node.create_subscription(
        DiagnosticArray, '/diagnostics', lambda m: [
            values.update({kv.key: kv.value for kv in s.values})
            for s in m.status if s.name == 'beacon_tracker_a'], RELIABLE_QOS)
    images = ros_node.create_publisher(Image, '/omni/image_raw', SENSOR_QOS)
    detections = ros_node.create_publisher(PoseWithCovarianceStamped,
                                           '/omni/beacon_a/detection', PER_FRAME_PUBLISHER_QOS)
    assert spin_until(ros_node, lambda: images.get_subscription_count() >= 1
                      and detections.get_subscription_count() >= 1, 60), tracker.log()
    now = ros_node.get_clock().now().nanoseconds
    noise = np.random.default_rng(0).integers(0, 256, (800, 800, 3), np.uint8)
    # what the colour-only detector makes of pure noise: a red "beacon" of about 1 px
    claimed = BeaconDetector([BeaconAppearance('a', (40, 40, 220))]).detect(noise)['a']
    beacon = next(iter(make_sequence(SequenceSpec(n_frames=1, seed=4))))
    for stamp_ns, image, detection in ((now, noise, claimed), (now + 1, beacon.image, None)):
        header = bgr_to_image(image, ns_to_stamp(stamp_ns), 'omni_camera_optical_frame')
        sent = 0
        while not spin_until(ros_node, lambda: stamp_ns in states, 0.5) and sent < 40:
            images.publish(header)
            sent += 1
        assert stamp_ns in states, tracker.log()
        if detection is None:
            u, v, visible = beacon.truth['a']
            detection = claimed.__class__(**dict(vars(claimed), u=u, v=v, radius=6.0))
        detections.publish(detection_message(header.header, detection))
        if image is noise:
            assert spin_until(ros_node, lambda: int(values.get('refused_detections', 0)) >= 1,
                              15), (states, values, tracker.log())
            # answered with a 'refused' status (the lockstep replay waits for an answer)
            assert states[stamp_ns] == 'refused' and 'detection refused' in tracker.log(), states
        else:
            spin_until(ros_node, lambda: states[stamp_ns] == 'tracking', 15)
    assert claimed.radius < 2.0
    assert states[now + 1] == 'tracking', (states, tracker.log())


def test_a_bag_replayed_twice_into_one_graph_gives_its_poses_twice(node_processes, ros_node):
    """
    Issue 14.3 with two replay runs into the same running graph (``--loop`` is in lockstep_replay).

    The second run's stamps jump back to the first frame's: the trackers and the localizer's
    synchroniser restart and the second run gives the first run's poses again, pose for pose.
    """
    import collections
    from omni_lab.perception_graph import PoseCollector, start_perception_graph
    collector = PoseCollector(ros_node)
    start_perception_graph(node_processes)
    assert spin_until(ros_node, collector.connected, 120), node_processes.dump_logs()
    runs = []
    for _ in range(2):
        first = len(collector.poses)
        replay = node_processes.start('omni_bringup', 'replay', [
            BAG, '--topics', '/omni/image_raw', '--lockstep', '--wait-for-subscribers', '3',
            '--wait-timeout', '120', '--lockstep-timeout', '60', '--quiet'])
        assert spin_until(ros_node, lambda: not replay.alive() and collector.complete(), 300), \
            node_processes.dump_logs()
        assert replay.popen.returncode == 0 and '0 timed out' in replay.log(), replay.log()
        runs.append(collections.Counter(bytes(p) for p in collector.poses[first:]))
    assert runs[0] and runs[1] == runs[0], [sum(run.values()) for run in runs]


def test_a_tool_that_starts_the_graph_stops_it_on_sigint_with_exit_0(
        node_processes, ros_node, tmp_path):
    """bag_eval interrupted mid-replay: its nodes stop with it, exit 0, no traceback."""
    # an earlier test's graph must have left, or its localizer would pass for this tool's
    assert spin_until(ros_node, lambda: '/localizer' not in
                      ros_node.get_fully_qualified_node_names(), 60), ros_node.get_node_names()
    tool = node_processes.start('omni_lab', 'bag_eval',
                                [BAG, '--realtime', '--rate', '0.02', '--quiet',
                                 '--log-dir', str(tmp_path / 'logs')])
    assert wait_for_node(ros_node, '/localizer', 90), tool.log()
    tool.popen.send_signal(signal.SIGINT)
    assert tool.wait_for_exit(60) == 0, tool.log()
    assert 'Traceback' not in tool.log() and 'interrupted' in tool.log(), tool.log()
    # the graph it started is gone too (rclpy sees the nodes leave the graph)
    assert spin_until(ros_node, lambda: not {'localizer', 'beacon_detector'} & set(
        ros_node.get_node_names()), 60), ros_node.get_node_names()
