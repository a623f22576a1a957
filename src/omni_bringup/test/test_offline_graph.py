"""
Offline (the cores in this process) and live (the graph's node processes) agree exactly.

Both are built from omni_bringup.graph with the same parameter file: the offline graph runs the
detector, tracker and localizer cores; the live graph is started as separate processes and fed
the same frames one at a time from the test process, each frame only after the previous one
was fully answered (the detector's and every tracker's status and the tracks and pose the
offline run gave for it), so the live graph sees what a lockstep replay gives it. The committed
occlusion bag covers start-up, a loss behind the occluder and the re-detection checked against
the other beacon.
"""
import os

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from omni_bringup import graph
from omni_bringup.offline_graph import graph_values, OfflineGraph
from omni_common.angles import quaternion_to_yaw
from omni_common.bag_io import BagReader
from omni_common.frame_status import (DETECTOR_STATUS_TOPIC, POSE_STATUS_NAME,
                                      POSE_STATUS_TOPIC, status_values)
from omni_common.image_codec import bgr_to_image, image_to_bgr
from omni_common.qos import RELIABLE_QOS, SENSOR_QOS
from omni_common.stamps import ns_to_stamp, stamp_to_ns
from omni_localizer.localizer_messages import pose_message
from omni_testing.graph_probe import spin_until, wait_for_node
from omni_tracker import tracker_core
from sensor_msgs.msg import Image

BAGS = os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..', '..', 'bags'))
IMAGE_TOPIC = '/omni/image_raw'


def bag_images(name):
    """Read the bag's image messages, in order."""
    path = os.path.join(BAGS, name)
    if not os.path.isdir(path):
        pytest.skip('bag %s not present' % path)
    with BagReader(path) as reader:
        return [msg for _, _, msg in reader.decoded([IMAGE_TOPIC])]


def pose_row(msg):
    """(x, y, yaw) and the 36 covariance values of a pose message, exactly as sent."""
    p = msg.pose.pose.position
    return (p.x, p.y, quaternion_to_yaw(msg.pose.pose.orientation)), tuple(msg.pose.covariance)


def run_offline(images, values):
    """Poses {stamp: row} and tracks {(beacon, stamp)} of the offline graph."""
    offline = OfflineGraph(values)
    tracks = set()
    offline.tracking.listeners.append(
        lambda name, event, msg: tracks.add((name, event.stamp_ns))
        if event.kind == tracker_core.TRACK else None)
    for msg in images:
        offline.process(stamp_to_ns(msg.header.stamp), image_to_bgr(msg), msg.header.frame_id)
    offline.finish()
    map_frame = values.localizer.map_frame
    poses = {stamp: pose_row(pose_message(result, pose_stamp(stamp), map_frame))
             for stamp, result in offline.poses().items()}
    return poses, tracks


def pose_stamp(stamp_ns):
    """builtin_interfaces/Time of a stamp in ns."""
    from omni_common.stamps import ns_to_stamp
    return ns_to_stamp(stamp_ns)


class LiveProbe:
    """Test-side subscriptions to what the live graph publishes, by stamp."""

    def __init__(self, node, names):
        self.node = node
        self.image_pub = node.create_publisher(Image, IMAGE_TOPIC, SENSOR_QOS)
        self.poses, self.tracks, self.statuses = {}, set(), set()
        node.create_subscription(PoseWithCovarianceStamped, '/agv/pose', lambda m: self.poses.
                                 setdefault(stamp_to_ns(m.header.stamp), pose_row(m)),
                                 RELIABLE_QOS)
        self.detector_frames, self.pose_statuses = set(), set()
        # (stamp, beacons the localizer solved or rejected the frame with)
        node.create_subscription(DiagnosticArray, POSE_STATUS_TOPIC, lambda m: self.
                                 pose_statuses.add((stamp_to_ns(m.header.stamp), int(
                                     status_values(m, POSE_STATUS_NAME)['beacons']))),
                                 RELIABLE_QOS)
        node.create_subscription(DiagnosticArray, DETECTOR_STATUS_TOPIC, lambda m: self.
                                 detector_frames.add(stamp_to_ns(m.header.stamp)), RELIABLE_QOS)
        for name in names:
            node.create_subscription(Odometry, '/omni/beacon_%s/track' % name, lambda m, n=name:
                                     self.tracks.add((n, stamp_to_ns(m.header.stamp))),
                                     RELIABLE_QOS)
            node.create_subscription(DiagnosticArray, '/omni/beacon_%s/status' % name,
                                     lambda m, n=name: self.statuses.add(
                                         (n, stamp_to_ns(m.header.stamp))), RELIABLE_QOS)


def warm_up(ros_node, probe, images, attempts=30):
    """
    Send the bag's first image, stamped after the bag, until the localizer solves one with both.

    A reliable message published before its subscriber matched is lost, and discovery is not
    symmetric: the probe seeing every endpoint does not mean the trackers' track publishers
    matched the localizer (a frame whose first tracks were lost that way stayed unanswered).
    A frame the localizer answered with both beacons went through every path of the graph:
    image, detection, track and status. The bag's frames then jump back in time, so every node
    starts afresh on them (the restart a replayed bag gets), as the offline run starts; the
    warm-up frames' own poses and tracks are not compared.
    """
    first = images[0]
    start = max(stamp_to_ns(m.header.stamp) for m in images) + 100 * 10 ** 9
    for k in range(attempts):
        stamp = start + k * 10 ** 8
        probe.image_pub.publish(bgr_to_image(image_to_bgr(first), ns_to_stamp(stamp),
                                             first.header.frame_id))
        if spin_until(ros_node, lambda: (stamp, 2) in probe.pose_statuses, 5.0):
            return
    raise AssertionError('the live graph solved none of %d warm-up frames' % attempts)


@pytest.mark.timeout(300) if hasattr(pytest.mark, 'timeout') else (lambda f: f)
def test_offline_and_live_give_identical_poses_on_the_occlusion_bag(node_processes, ros_node):
    images = bag_images('stress_occlusion_short')
    params_file = graph.default_params_file()
    values = graph_values(params_file)
    expected_poses, expected_tracks = run_offline(images, values)
    # frames 1 and 9: the first pose and the one after the occlusion wait for a confirming one,
    # and frame 2's beacon A, sliding behind the occluder, is a particle filter's guess
    assert len(expected_poses) >= 2, 'the offline run must localize part of the bag'

    names = [t.beacon_name for t in values.trackers]
    nodes = graph.graph_nodes()
    for node in nodes:
        node_processes.start_graph_node(node, graph.node_parameters(node, params_file))
    probe = LiveProbe(ros_node, names)
    for node in nodes:
        assert wait_for_node(ros_node, '/' + node.name, 30.0), node_processes.dump_logs()
    # every endpoint of the graph matched before the first frame (volatile messages are lost)
    assert spin_until(ros_node, lambda: probe.image_pub.get_subscription_count() >= 3
                      and ros_node.count_publishers('/agv/pose') >= 1
                      # the pose feedback: detector, trackers and this probe
                      and ros_node.count_subscribers('/agv/pose') >= 2 + len(names)
                      # their wait for the localizer's word: detector, trackers and this probe
                      and ros_node.count_subscribers(POSE_STATUS_TOPIC) >= 2 + len(names)
                      and all(ros_node.count_subscribers('/omni/beacon_%s/detection' % n) >= 1
                              and ros_node.count_subscribers('/omni/beacon_%s/track' % n) >= 3
                              and ros_node.count_subscribers('/omni/beacon_%s/status' % n) >= 3
                              for n in names), 30.0), node_processes.dump_logs()

    warm_up(ros_node, probe, images)
    unanswered = []
    for msg in images:
        stamp = stamp_to_ns(msg.header.stamp)
        wanted_tracks = {(n, s) for n, s in expected_tracks if s == stamp}

        def answered():
            # the localizer has had every track of the frame (as a lockstep replay waits)
            return (stamp in probe.detector_frames
                    and (stamp, len(wanted_tracks)) in probe.pose_statuses
                    and all((n, stamp) in probe.statuses for n in names)
                    and wanted_tracks <= probe.tracks
                    and (stamp not in expected_poses or stamp in probe.poses))
        probe.image_pub.publish(msg)
        if not spin_until(ros_node, answered, 20.0):
            unanswered.append(stamp)
    # late answers (a pose offline did not give) have had every later frame's wait to arrive
    spin_until(ros_node, lambda: False, 0.5)
    context = 'unanswered frames %s\n%s' % (unanswered, node_processes.dump_logs())
    bag_stamps = {stamp_to_ns(m.header.stamp) for m in images}
    live_poses = {s: p for s, p in probe.poses.items() if s in bag_stamps}
    live_tracks = {(n, s) for n, s in probe.tracks if s in bag_stamps}
    assert sorted(live_poses) == sorted(expected_poses), context
    for stamp, (pose, covariance) in expected_poses.items():
        assert live_poses[stamp][0] == pose, (stamp, live_poses[stamp][0], pose)
        assert np.array_equal(live_poses[stamp][1], covariance), stamp
    assert live_tracks == expected_tracks, context
