"""The `localizer` executable as a separate process, fed synthetic tracks from this process."""
import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry, Path

from omni_common.qos import LATCHED_QOS, PER_FRAME_PUBLISHER_QOS, RELIABLE_QOS
from omni_common.angles import quaternion_to_yaw, wrap_angle
from omni_common.stamps import stamp_to_ns
from omni_testing.graph_probe import spin_for, spin_until, wait_for_node
from synthetic import lens_model, render_pixels

POSES = np.array([[1.31, 1.35, math.radians(45)], [0.66, 3.0, math.radians(-89)],
                  [-0.32, 0.51, math.radians(-149)], [1.31, -1.35, math.radians(-45)],
                  [2.5, -2.0, math.radians(179.5)], [0.2, -0.4, 0.0]])


def _track(stamp, name, pixel, sigma=0.5):
    msg = Odometry()
    msg.header.stamp = stamp
    msg.header.frame_id = 'omni_camera_optical_frame'
    msg.child_frame_id = 'beacon_%s' % name
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(pixel[0]), float(pixel[1])
    msg.pose.pose.position.z = 12.0
    covariance = [0.0] * 36
    covariance[0] = covariance[7] = sigma ** 2
    msg.pose.covariance = covariance
    return msg


def _status(stamp, name, state):
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    level = DiagnosticStatus.OK if state == 'tracking' else DiagnosticStatus.WARN
    msg.status = [DiagnosticStatus(name='beacon_%s' % name, level=level, message=state,
                                   values=[KeyValue(key='state', value=state)])]
    return msg


@pytest.fixture
def graph(node_processes, ros_node):
    # unrelated poses 1 s apart: no motion or confirmation test (motion_gap 0)
    proc = node_processes.start('omni_localizer', 'localizer',
                                params={'sync_timeout': 0.5, 'motion_gap': 0.0,
                                        'beacon_radii': [0.0]})   # exact centre pixels
    assert wait_for_node(ros_node, '/localizer'), proc.log()
    poses, paths, diagnostics = [], [], []
    ros_node.create_subscription(PoseWithCovarianceStamped, '/agv/pose',
                                 poses.append, RELIABLE_QOS)
    ros_node.create_subscription(Path, '/agv/path', paths.append, LATCHED_QOS)
    ros_node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, RELIABLE_QOS)
    publishers = {}
    for name in 'ab':
        publishers[name] = (ros_node.create_publisher(Odometry,
                                                      '/omni/beacon_%s/track' % name,
                                                      PER_FRAME_PUBLISHER_QOS),
                            ros_node.create_publisher(DiagnosticArray,
                                                      '/omni/beacon_%s/status' % name,
                                                      PER_FRAME_PUBLISHER_QOS))
    assert spin_until(ros_node, lambda: all(p.get_subscription_count() > 0
                                            for pair in publishers.values()
                                            for p in pair), 15.0), proc.log()
    return proc, ros_node, publishers, poses, paths, diagnostics


def test_poses_from_synthetic_tracks_in_both_half_planes(graph):
    proc, node, publishers, poses, paths, diagnostics = graph
    pixels = render_pixels(lens_model(), POSES)
    stamps = [Time(sec=100 + i, nanosec=250_000_000) for i in range(len(POSES))]
    for stamp, frame in zip(stamps, pixels):
        for index, name in enumerate('ab'):
            publishers[name][1].publish(_status(stamp, name, 'tracking'))
            publishers[name][0].publish(_track(stamp, name, frame[index]))
        spin_for(node, 0.05)
    assert spin_until(node, lambda: len(poses) >= len(POSES), 10.0), proc.log()
    by_stamp = {stamp_to_ns(p.header.stamp): p for p in poses}
    for stamp, truth in zip(stamps, POSES):
        pose = by_stamp[stamp_to_ns(stamp)]
        assert pose.header.frame_id == 'map'
        assert math.hypot(pose.pose.pose.position.x - truth[0],
                          pose.pose.pose.position.y - truth[1]) < 1e-6
        assert abs(wrap_angle(quaternion_to_yaw(pose.pose.pose.orientation) - truth[2])) < 1e-6
        cov = np.array(pose.pose.covariance).reshape(6, 6)
        assert 0 < cov[0, 0] < 1e-2 and 0 < cov[5, 5] < 1e-2 and cov[2, 2] >= 1e3
    assert spin_until(node, lambda: paths and len(paths[-1].poses) == len(POSES), 5.0)
    assert paths[-1].header.frame_id == 'map'
    assert proc.alive()


def test_bad_and_lost_input_publishes_nothing_and_the_node_goes_on(graph):
    proc, node, publishers, poses, paths, diagnostics = graph
    pixels = render_pixels(lens_model(), POSES[:3])
    # frame 1: beacon a NaN (bad input), beacon b fine -> rejected, no pose
    bad = Time(sec=200)
    publishers['a'][0].publish(_track(bad, 'a', [math.nan, 5.0]))
    publishers['b'][0].publish(_track(bad, 'b', pixels[0, 1]))
    # frame 2: beacon b lost (status only) -> no pose, released without waiting for the timeout
    lost = Time(sec=201)
    publishers['a'][0].publish(_track(lost, 'a', pixels[1, 0]))
    publishers['b'][1].publish(_status(lost, 'b', 'lost'))
    # frame 3: ranges that cannot intersect (both pixels pulled to the centre) -> rejected
    model = lens_model()
    centre = np.array([model.cx, model.cy])
    wild = Time(sec=202)
    for index, name in enumerate('ab'):
        publishers[name][0].publish(_track(wild, name, centre + 0.2 * (pixels[2, index] - centre)))
    # frame 4: good
    good = Time(sec=203)
    for index, name in enumerate('ab'):
        publishers[name][0].publish(_track(good, name, pixels[2, index]))
    assert spin_until(node, lambda: len(poses) >= 1, 10.0), proc.log()
    spin_for(node, 1.0)
    assert [stamp_to_ns(p.header.stamp) for p in poses] == [stamp_to_ns(good)]

    def localizer_status():
        for array in reversed(diagnostics):
            for status in array.status:
                if status.name == 'localizer':
                    return {kv.key: kv.value for kv in status.values}
        return None
    assert spin_until(node,
                      lambda: (localizer_status() or {}).get('rejected_too_few_beacons') == '2',
                      5.0), localizer_status()
    values = localizer_status()
    assert values['rejected_ranges_do_not_intersect'] == '1' and values['bad_input_count'] == '1'
    assert proc.alive()


def test_bad_parameters_exit_with_one_clear_line(node_processes):
    proc = node_processes.start('omni_localizer', 'localizer',
                                params={'beacon_positions': [0.0, 0.0, 2.43, 1.67, 0.0]})
    assert proc.wait_for_exit(20) == 2
    log = proc.log()
    assert 'beacon_positions must hold x, y, z' in log and 'Traceback' not in log


def test_three_beacons_from_parameters(node_processes, ros_node):
    beacons = np.array([[0.0, 0.0, 2.43], [1.67, 0.0, 2.46], [0.4, 2.5, 2.8]])
    proc = node_processes.start('omni_localizer', 'localizer', params={
        'beacon_names': ['a', 'b', 'c'], 'beacon_positions': [float(v) for v in beacons.ravel()],
        'sync_timeout': 2.0, 'motion_gap': 0.0, 'beacon_radii': [0.0]})
    assert wait_for_node(ros_node, '/localizer'), proc.log()
    poses = []
    ros_node.create_subscription(PoseWithCovarianceStamped, '/agv/pose',
                                 poses.append, RELIABLE_QOS)
    tracks = {n: ros_node.create_publisher(Odometry, '/omni/beacon_%s/track' % n,
                                           PER_FRAME_PUBLISHER_QOS)
              for n in 'abc'}
    statuses = {n: ros_node.create_publisher(DiagnosticArray,
                                             '/omni/beacon_%s/status' % n,
                                             PER_FRAME_PUBLISHER_QOS)
                for n in 'abc'}
    assert spin_until(ros_node, lambda: all(p.get_subscription_count() > 0 for p in
                                            list(tracks.values()) + list(statuses.values())), 15.0)
    truth = np.array([[1.0, -1.5, 2.0], [0.5, 1.2, -0.7]])
    pixels = render_pixels(lens_model(), truth, beacons)
    # frame 1: all three beacons; frame 2: c lost -> released at once (no 2 s wait) from a and b
    first, second = Time(sec=300), Time(sec=301)
    for index, name in enumerate('abc'):
        tracks[name].publish(_track(first, name, pixels[0, index]))
    tracks['a'].publish(_track(second, 'a', pixels[1, 0]))
    tracks['b'].publish(_track(second, 'b', pixels[1, 1]))
    statuses['c'].publish(_status(second, 'c', 'lost'))
    assert spin_until(ros_node, lambda: len(poses) >= 2, 1.5), proc.log()
    for pose in poses:
        expected = truth[0] if pose.header.stamp.sec == 300 else truth[1]
        assert math.hypot(pose.pose.pose.position.x - expected[0],
                          pose.pose.pose.position.y - expected[1]) < 1e-6
        assert abs(wrap_angle(quaternion_to_yaw(pose.pose.pose.orientation) - expected[2])) < 1e-6
    assert sorted(p.header.stamp.sec for p in poses) == [300, 301]


def test_integrity_monitor_holds_back_jumps_and_counts_them(node_processes, ros_node):
    """A 10 Hz drive with one impossible 1 m jump: the jump goes to agv/pose_rejected only."""
    proc = node_processes.start('omni_localizer', 'localizer', params={
        'sync_timeout': 0.5, 'publish_rejected': True})
    assert wait_for_node(ros_node, '/localizer'), proc.log()
    poses, rejected, diagnostics = [], [], []
    ros_node.create_subscription(PoseWithCovarianceStamped, '/agv/pose', poses.append,
                                 RELIABLE_QOS)
    ros_node.create_subscription(PoseWithCovarianceStamped, '/agv/pose_rejected', rejected.append,
                                 RELIABLE_QOS)
    ros_node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, RELIABLE_QOS)
    tracks = {n: ros_node.create_publisher(Odometry, '/omni/beacon_%s/track' % n,
                                           PER_FRAME_PUBLISHER_QOS)
              for n in 'ab'}
    assert spin_until(ros_node, lambda: all(p.get_subscription_count() > 0
                                            for p in tracks.values()), 15.0), proc.log()
    drive = np.array([[1.0 + 0.05 * i, 1.2, 0.3 + 0.02 * i] for i in range(8)])
    drive[5] = [2.2, 2.0, 0.4]           # 1 m off in 0.1 s: more than max_speed allows
    stamps = [Time(sec=300, nanosec=100_000_000 * i) for i in range(len(drive))]
    for stamp, frame in zip(stamps, render_pixels(lens_model(), drive)):
        for index, name in enumerate('ab'):
            tracks[name].publish(_track(stamp, name, frame[index]))
        spin_for(ros_node, 0.05)
    # the first pose waits for the second to confirm it; the jump is rejected
    assert spin_until(ros_node, lambda: len(poses) >= 6 and rejected, 10.0), proc.log()
    spin_for(ros_node, 0.5)
    published = [stamp_to_ns(p.header.stamp) for p in poses]
    assert published == [stamp_to_ns(s) for i, s in enumerate(stamps) if i not in (0, 5)]
    expected = [stamp_to_ns(s) for s in (stamps[0], stamps[5])]
    assert [stamp_to_ns(p.header.stamp) for p in rejected] == expected

    def counts():
        for array in reversed(diagnostics):
            for status in array.status:
                if status.name == 'localizer':
                    return {kv.key: kv.value for kv in status.values}
        return {}
    assert spin_until(ros_node, lambda: counts().get('rejected_motion') == '1', 5.0), counts()
    assert counts().get('rejected_unconfirmed') == '1'
