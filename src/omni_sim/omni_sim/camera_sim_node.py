"""
`camera_sim` node: renders /omni/image_raw live from the simulated robot's true pose.

The closed-loop simulator's camera: firmware_sim integrates the robot's true motion and publishes
it on /firmware_sim/true_odom (map frame); this node renders the upward fisheye view of the
scene (omni_sim Renderer) for the newest true pose at ``rate`` Hz, stamped with that pose's stamp,
so the image and the truth share one clock. It also publishes the truth the bags carry:
/ground_truth/pose (PoseStamped) and /ground_truth/beacon_pixels (PoseArray, [A, B]).

``blackout`` (live parameter) stops the frames, e.g. to test a beacon loss downstream.
"""
import math
import sys

from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import Image

from omni_common.angles import quaternion_to_yaw
from omni_common.diagnostics import OK, WARN, DiagnosticsReporter
from omni_common.ground_truth import (BEACON_PIXELS_TOPIC, POSE_TOPIC, beacon_pixels_message,
                                      pose_message)
from omni_common.image_codec import bgr_to_image
from omni_common.node_main import run_node
from omni_common.params import ParameterError, ParamSpec, declare_parameters
from omni_common.qos import RELIABLE_QOS, SENSOR_QOS
from omni_common.replayer import published_name
from omni_sim.renderer import Renderer
from omni_sim.scene import SceneError, load_scene
from omni_common.stamps import stamp_to_seconds

PARAMETERS = [
    ParamSpec('scene_file', '',
              'scene YAML (empty: the paper room, omni_sim/config/paper_room.yaml)'),
    ParamSpec('rate', 10.0, 'frame rate (Hz)', 0.1, 60.0),
    ParamSpec('truth_topic', 'firmware_sim/true_odom',
              'true robot pose in map (nav_msgs/Odometry)'),
    ParamSpec('image_topic', 'omni/image_raw', 'rendered image output (bgr8)'),
    ParamSpec('frame_id', 'omni_camera_optical_frame', 'frame_id of the images'),
    ParamSpec('truth_timeout', 0.5,
              'no frame when the newest true pose is older than this (s)', 0.01, 60.0),
    ParamSpec('noise', True, 'add the scene\'s sensor noise'),
    ParamSpec('publish_truth', True, 'publish /ground_truth/pose and /ground_truth/beacon_pixels'),
    ParamSpec('blackout', False,
              'publish no frames while true (simulated camera/beacon loss)', read_only=False),
]


class CameraSimNode(Node):
    def __init__(self):
        super().__init__('camera_sim')
        self.prm = prm = declare_parameters(self, PARAMETERS)
        try:
            self.scene = load_scene(prm.scene_file or None)
        except SceneError as exc:
            raise ParameterError("parameter 'scene_file': %s" % exc) from None
        self.renderer = Renderer(self.scene)
        self.blackout = prm.blackout
        self.truth = None
        self.truth_wall = None
        self.time_origin = None
        self.last_rendered_stamp = None
        self.frames = 0
        self.diagnostics = DiagnosticsReporter(self, 'camera_sim')
        self.diagnostics.set(WARN, 'waiting for the true pose on %s' % prm.truth_topic)
        self.image_pub = self.create_publisher(Image, prm.image_topic, SENSOR_QOS)
        if prm.publish_truth:
            # the bag's names, relative to this node as a replay publishes them
            self.pose_pub = self.create_publisher(PoseStamped, published_name(POSE_TOPIC),
                                                  RELIABLE_QOS)
            self.pixels_pub = self.create_publisher(
                PoseArray, published_name(BEACON_PIXELS_TOPIC), RELIABLE_QOS)
        self.create_subscription(Odometry, prm.truth_topic, self.on_truth, RELIABLE_QOS)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.create_timer(1.0 / prm.rate, self.render)

    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def on_set_parameters(self, params):
        for param in params:
            if param.name == 'blackout':
                self.blackout = bool(param.value)
                self.get_logger().info('blackout %s' % ('on' if self.blackout else 'off'))
        return SetParametersResult(successful=True)

    def on_truth(self, msg):
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        values = (p.x, p.y, q.x, q.y, q.z, q.w, msg.twist.twist.linear.x,
                  msg.twist.twist.angular.z)
        if not all(math.isfinite(v) for v in values):
            self.diagnostics.bad_input('true pose is not finite')
            return
        self.truth = msg
        self.truth_wall = self._now()

    def render(self):
        if self.truth is None or self.blackout:
            if self.blackout:
                self.diagnostics.set(WARN, 'blackout: no frames', frames=self.frames)
            return
        if self._now() - self.truth_wall > self.prm.truth_timeout:
            self.diagnostics.set(WARN, 'true pose is stale', frames=self.frames)
            return
        msg = self.truth
        stamp = msg.header.stamp
        if stamp == self.last_rendered_stamp:
            return
        self.last_rendered_stamp = stamp
        seconds = stamp_to_seconds(stamp)
        if self.time_origin is None:
            self.time_origin = seconds
        t = seconds - self.time_origin  # scene time: noise seed, occluder keyframes
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        yaw = quaternion_to_yaw(q)
        v, w = msg.twist.twist.linear.x, msg.twist.twist.angular.z
        velocity = (v * math.cos(yaw), v * math.sin(yaw), w)
        image = self.renderer.render(p.x, p.y, yaw, t, velocity, noise=self.prm.noise)
        self.image_pub.publish(bgr_to_image(image, stamp, self.prm.frame_id))
        self.frames += 1
        if self.prm.publish_truth:
            self.publish_truth(stamp, p.x, p.y, yaw, t)
        self.diagnostics.set(OK, 'rendering', frames=self.frames)

    def publish_truth(self, stamp, x, y, yaw, t):
        self.pose_pub.publish(pose_message(stamp, x, y, yaw))
        self.pixels_pub.publish(beacon_pixels_message(
            stamp, self.renderer.beacon_truth(x, y, yaw, t), self.prm.frame_id))


def main(args=None):
    return run_node(CameraSimNode, args=args)


if __name__ == '__main__':
    sys.exit(main())
