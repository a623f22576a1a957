"""
debug_view node: what the graph sees, as pictures and markers (off unless started).

    ros2 run omni_tracker debug_view [--ros-args -p rate:=2.0]
    ros2 launch omni_bringup omni_graph.launch.py with_debug_view:=true

Publishes ``omni/image_debug`` (bgr8): the newest frame every tracker has reported on, at most
``rate`` times a second, with each beacon's track (circle, name, state, confidence), its
particles (when the trackers publish them, ``publish_particles``), the beacons that are lost or
waiting, and the pose (omni_tracker.debug_view). And ``agv/markers``
(visualization_msgs/MarkerArray in ``map_frame``): a sphere and a label per beacon at its map
position, an arrow for the robot's last pose and a cylinder of its 3-sigma position
uncertainty, for RViz or Foxglove. It only listens: the graph runs the same with or without it
(in the single-process graph its track and status topics then also go over DDS).
"""
import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import Image
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from omni_common.beacon_map import BEACON_MAP_PARAMETERS, BEACON_RADIUS, beacon_map_from_parameters
from omni_common.diagnostics import DiagnosticsReporter, OK
from omni_common.frame_status import status_values
from omni_common.image_codec import bgr_to_image, ImageDecodeError, image_to_bgr
from omni_common.params import declare_parameters, ParamSpec
from omni_common.qos import PER_FRAME_SUBSCRIBER_QOS, RELIABLE_QOS, SENSOR_QOS
from omni_common.stamps import ns_to_stamp, stamp_to_ns
from omni_tracker.debug_view import DebugView
from omni_tracker.detector_core import BEACON_COLOURS_PARAMETER, beacon_colours
from omni_tracker.messages import parse_robot_pose, ROBOT_POSE_TOPIC

PARAMS = BEACON_MAP_PARAMETERS + [
    BEACON_COLOURS_PARAMETER,
    ParamSpec('rate', 2.0, 'at most this many pictures and marker sets a second (each picture '
              'copies a frame)', 0.1, 60.0),
    ParamSpec('image_topic', 'omni/image_raw', 'input image topic'),
    ParamSpec('map_frame', 'map', 'frame of the beacon and robot markers'),
]


def status_report(msg, name):
    """Return (state, confidence) of beacon ``name`` in a tracker status array, or None."""
    values = status_values(msg, 'beacon_%s' % name)
    if values is None:
        return None
    try:
        confidence = float(values.get('confidence', 0.0))
    except ValueError:
        confidence = 0.0
    return values.get('state', ''), confidence


def rgba(bgr, alpha=1.0):
    """Return a marker colour (r, g, b, a in 0..1) of a BGR 0..255 colour."""
    return ColorRGBA(r=bgr[2] / 255.0, g=bgr[1] / 255.0, b=bgr[0] / 255.0, a=float(alpha))


def markers_message(names, positions, colours, pose, stamp, frame):
    """MarkerArray: a sphere and a label per beacon; the robot's arrow and uncertainty."""
    markers = []

    def marker(namespace, index, kind, colour):
        m = Marker(ns=namespace, id=index, type=kind, action=Marker.ADD, color=colour)
        m.header.stamp, m.header.frame_id = stamp, frame
        m.pose.orientation.w = 1.0
        return m
    for index, (name, position) in enumerate(zip(names, positions)):
        sphere = marker('beacons', index, Marker.SPHERE, rgba(colours[name]))
        sphere.pose.position.x, sphere.pose.position.y, sphere.pose.position.z = map(
            float, position)
        sphere.scale.x = sphere.scale.y = sphere.scale.z = 2 * BEACON_RADIUS
        label = marker('beacon_names', index, Marker.TEXT_VIEW_FACING, rgba((255, 255, 255)))
        label.pose.position.x, label.pose.position.y = float(position[0]), float(position[1])
        label.pose.position.z = float(position[2]) + 3 * BEACON_RADIUS
        label.scale.z, label.text = 0.12, name
        markers += [sphere, label]
    if pose is not None:
        x, y, yaw, sigmas = pose
        arrow = marker('robot', 0, Marker.ARROW, rgba((0, 200, 255)))
        arrow.pose.position.x, arrow.pose.position.y = x, y
        arrow.pose.orientation.z, arrow.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.4, 0.06, 0.06
        spread = marker('robot_uncertainty', 0, Marker.CYLINDER, rgba((0, 200, 255), 0.4))
        spread.pose.position.x, spread.pose.position.y = x, y
        # axis-aligned 3-sigma extent in map x and y (a few mm for a good pose)
        spread.scale.x, spread.scale.y = max(6 * sigmas[0], 0.01), max(6 * sigmas[1], 0.01)
        spread.scale.z = 0.01
        markers += [arrow, spread]
    return MarkerArray(markers=markers)


class DebugViewNode(Node):
    """Listens to the graph; draws the debug picture and the markers at ``rate``."""

    def __init__(self, **node_options):
        """Subscribe to the images, every beacon's track, status and particles, and the pose."""
        super().__init__('debug_view', **node_options)
        self.p = declare_parameters(self, PARAMS)
        self.names, self.positions = beacon_map_from_parameters(self.p)
        self.colours = beacon_colours(self.p)
        self.view = DebugView(self.colours, 1.0 / self.p.rate)
        self.pictures = 0
        self.image_pub = self.create_publisher(Image, 'omni/image_debug', SENSOR_QOS)
        self.marker_pub = self.create_publisher(MarkerArray, 'agv/markers', RELIABLE_QOS)
        self.diagnostics = DiagnosticsReporter(self, 'debug_view')
        self.diagnostics.set(OK, 'waiting for frames', pictures=0)
        self.create_subscription(Image, self.p.image_topic, self.on_image, SENSOR_QOS)
        self.create_subscription(PoseWithCovarianceStamped, ROBOT_POSE_TOPIC, self.on_pose,
                                 RELIABLE_QOS)
        for name in self.names:
            base = 'omni/beacon_%s' % name
            self.create_subscription(Odometry, base + '/track',
                                     lambda msg, n=name: self.on_track(n, msg),
                                     PER_FRAME_SUBSCRIBER_QOS)
            self.create_subscription(DiagnosticArray, base + '/status',
                                     lambda msg, n=name: self.on_status(n, msg),
                                     PER_FRAME_SUBSCRIBER_QOS)
            self.create_subscription(PoseArray, base + '/particles',
                                     lambda msg, n=name: self.on_particles(n, msg), SENSOR_QOS)

    def on_image(self, msg):
        """Keep the frame (a view on the message, no copy) for its picture."""
        try:
            bgr = image_to_bgr(msg)
        except ImageDecodeError as exc:
            self.diagnostics.bad_input(str(exc))
            return
        self.view.on_image(stamp_to_ns(msg.header.stamp), bgr)

    def on_track(self, name, msg):
        position = msg.pose.pose.position
        self.view.on_track(name, stamp_to_ns(msg.header.stamp), position.x, position.y,
                           position.z)

    def on_particles(self, name, msg):
        self.view.on_particles(name, stamp_to_ns(msg.header.stamp),
                               [(p.position.x, p.position.y, p.position.z) for p in msg.poses])

    def on_pose(self, msg):
        stamp_ns, x, y, yaw = parse_robot_pose(msg)
        c = msg.pose.covariance
        pose = (x, y, yaw, [[c[0], c[1], c[5]], [c[6], c[7], c[11]], [c[30], c[31], c[35]]])
        self.view.on_pose(stamp_ns, *pose)

    def on_status(self, name, msg):
        """Take a beacon's word on a frame: the picture is drawn once every beacon's is in."""
        report = status_report(msg, name)
        if report is None:
            return
        self.view.on_status(name, stamp_to_ns(msg.header.stamp), *report)
        now = time.monotonic()
        stamp = self.view.frame_to_draw(now)
        if stamp is None:
            return
        picture = self.view.draw(stamp, now)
        header_stamp = ns_to_stamp(stamp)
        self.image_pub.publish(bgr_to_image(picture, header_stamp, msg.header.frame_id))
        latest_pose = next(reversed(self.view.poses.values()), None)
        self.marker_pub.publish(markers_message(self.names, self.positions, self.colours,
                                                latest_pose, header_stamp, self.p.map_frame))
        self.pictures += 1
        self.diagnostics.set(OK, 'drawing', pictures=self.pictures)


def main(args=None):
    from omni_common.node_main import run_node
    return run_node(DebugViewNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
