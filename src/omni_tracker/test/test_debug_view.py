"""
The debug picture and markers: offline (DebugView) and the debug_view node as its own process.

A frame is drawn once every beacon has reported on it, at most once per period and never twice;
the picture shows each track's circle in its beacon's colour at the tracked pixel and radius,
the particles as dots, and the pose line (red "no pose" without one). The node, fed a frame,
its tracks and statuses and a pose by this test, publishes that picture on omni/image_debug and
the beacons (at their map positions) and the robot (at the pose) on agv/markers.
"""
import math

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Image
from std_msgs.msg import Header
from visualization_msgs.msg import Marker, MarkerArray

from omni_common.image_codec import bgr_to_image, image_to_bgr
from omni_common.qos import PER_FRAME_PUBLISHER_QOS, RELIABLE_QOS, SENSOR_QOS
from omni_testing.graph_probe import spin_until, wait_for_node
from omni_tracker.beacon_tracking import TrackOutput, TRACKING
from omni_tracker.debug_view import DebugView
from omni_tracker.messages import status_message, track_message

COLOURS = {'a': (40, 40, 220), 'b': (220, 90, 30)}
GREY = 90


def grey_frame(size=400):
    return np.full((size, size, 3), GREY, np.uint8)


def ring_pixels(image, u, v, radius, colour):
    """Share of the circle's pixels (every 10 degrees) painted ``colour``."""
    angles = np.radians(np.arange(0, 360, 10))
    xs = np.rint(u + radius * np.cos(angles)).astype(int)
    ys = np.rint(v + radius * np.sin(angles)).astype(int)
    return float(np.mean(np.all(image[ys, xs] == colour, axis=1)))


def reddish(region):
    """Whether text in RED (anti-aliased over the grey) was drawn in ``region``."""
    pixels = region.reshape(-1, 3).astype(int)
    return bool(np.any(pixels[:, 2] - pixels[:, 1] > 60))


def test_a_frame_is_drawn_once_complete_once_per_period_and_never_twice():
    view = DebugView(COLOURS, period=0.5)
    view.on_image(1, grey_frame())
    view.on_status('a', 1, 'tracking', 0.9)
    assert view.frame_to_draw(10.0) is None            # b has not reported
    view.on_status('b', 1, 'lost', 0.1)
    assert view.frame_to_draw(10.0) == 1
    view.draw(1, 10.0)
    assert view.frame_to_draw(11.0) is None            # drawn already
    for name in COLOURS:
        view.on_status(name, 2, 'tracking', 1.0)
    view.on_image(2, grey_frame())
    assert view.frame_to_draw(10.2) is None            # within the period
    assert view.frame_to_draw(10.6) == 2


def test_the_picture_shows_tracks_particles_and_the_pose():
    view = DebugView(COLOURS, period=0.0)
    view.on_image(5, grey_frame())
    view.on_track('a', 5, 120.0, 150.0, 14.0)
    view.on_track('b', 5, 280.0, 200.0, 9.0)
    view.on_particles('a', 5, [(60.0, 300.0, 14.0), (70.0, 310.0, 14.0)])
    for name in COLOURS:
        view.on_status(name, 5, 'tracking', 0.95)
    picture = view.draw(5, 0.0)
    assert ring_pixels(picture, 120, 150, 14, COLOURS['a']) > 0.8
    assert ring_pixels(picture, 280, 200, 9, COLOURS['b']) > 0.8
    assert tuple(picture[300, 60]) == COLOURS['a'] and tuple(picture[310, 70]) == COLOURS['a']
    assert reddish(picture[-30:, :200])                # "no pose"
    view.on_image(6, grey_frame())
    for name in COLOURS:
        view.on_status(name, 6, 'tracking', 0.95)
    view.on_pose(6, 1.0, 2.0, 0.5, np.diag([1e-6, 1e-6, 1e-6]))
    picture = view.draw(6, 1.0)
    bottom = picture[-30:, :200]
    assert not reddish(bottom) and np.any(np.all(bottom > 200, axis=-1))   # the pose, white
    assert np.all(picture[100:130, 330:360] == GREY)   # nothing drawn where nothing was said


def test_the_node_publishes_the_picture_and_the_markers(node_processes, ros_node):
    pictures, markers = [], []
    ros_node.create_subscription(Image, '/omni/image_debug', pictures.append, SENSOR_QOS)
    ros_node.create_subscription(MarkerArray, '/agv/markers', markers.append, RELIABLE_QOS)
    image_pub = ros_node.create_publisher(Image, '/omni/image_raw', SENSOR_QOS)
    pose_pub = ros_node.create_publisher(PoseWithCovarianceStamped, '/agv/pose', RELIABLE_QOS)
    track_pubs = {n: ros_node.create_publisher(Odometry, '/omni/beacon_%s/track' % n,
                                               PER_FRAME_PUBLISHER_QOS) for n in COLOURS}
    status_pubs = {n: ros_node.create_publisher(DiagnosticArray, '/omni/beacon_%s/status' % n,
                                                PER_FRAME_PUBLISHER_QOS) for n in COLOURS}
    node_processes.start('omni_tracker', 'debug_view', params={'rate': 20.0})
    assert wait_for_node(ros_node, '/debug_view', timeout=60), node_processes.dump_logs()
    assert spin_until(ros_node, lambda: image_pub.get_subscription_count() >= 1
                      and pose_pub.get_subscription_count() >= 1
                      and all(p.get_subscription_count() >= 1 for p in status_pubs.values()),
                      30), node_processes.dump_logs()
    tracks = {'a': (120.0, 150.0, 14.0), 'b': (280.0, 200.0, 9.0)}
    for sec in range(1, 40):           # best-effort images: send frames until one is drawn
        header = Header(stamp=Time(sec=sec), frame_id='omni_camera_optical_frame')
        pose = PoseWithCovarianceStamped(header=Header(stamp=header.stamp, frame_id='map'))
        pose.pose.pose.position.x, pose.pose.pose.position.y = 1.0, 2.0
        pose.pose.pose.orientation.z, pose.pose.pose.orientation.w = math.sin(0.25), \
            math.cos(0.25)
        pose_pub.publish(pose)
        image_pub.publish(bgr_to_image(grey_frame(), header.stamp, header.frame_id))
        for name, (u, v, radius) in tracks.items():
            out = TrackOutput(state=TRACKING, u=u, v=v, radius=radius, covariance=np.eye(2),
                              confidence=0.9)
            track_pubs[name].publish(track_message(header, name, out))
            status_pubs[name].publish(status_message(header, name, out))
        if spin_until(ros_node, lambda: pictures and markers, 1.0):
            break
    assert pictures and markers, node_processes.dump_logs()
    picture = image_to_bgr(pictures[-1])
    for name, (u, v, radius) in tracks.items():
        assert ring_pixels(picture, u, v, radius, COLOURS[name]) > 0.8
    by_kind = {(m.ns, m.id): m for m in markers[-1].markers}
    beacon_a, beacon_b = by_kind[('beacons', 0)], by_kind[('beacons', 1)]
    assert beacon_a.type == Marker.SPHERE and beacon_a.header.frame_id == 'map'
    # the paper's beacon map (the node's defaults): A (0, 0, 2.43), B (1.67, 0, 2.46)
    assert (beacon_b.pose.position.x, beacon_b.pose.position.z) == (1.67, 2.46)
    assert beacon_a.color.r > 0.8 and beacon_a.color.b < 0.2     # red A, as its BGR says
    robot = by_kind[('robot', 0)]
    assert (robot.pose.position.x, robot.pose.position.y) == (1.0, 2.0)
    assert math.isclose(2 * math.atan2(robot.pose.orientation.z, robot.pose.orientation.w), 0.5)
