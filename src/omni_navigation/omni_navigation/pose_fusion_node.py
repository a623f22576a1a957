"""
`pose_fusion` node: /odom + /agv/pose -> /agv/pose_fused and the map->odom correction.

The EKF (omni_navigation.ekf) runs on every odometry message, so the fused pose comes at the
odometry rate and keeps going through a beacon loss. map->odom (REP-105) is published as
geometry_msgs/TransformStamped on /agv/map_to_odom (tf2 is not available here; on a robot a
static relay to /tf gives the same tree: map -> odom -> base_link).
"""
import math
import sys

from geometry_msgs.msg import PoseWithCovarianceStamped, TransformStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node

from omni_common.diagnostics import OK, WARN, DiagnosticsReporter
from omni_common.frames import FRAME_PREFIX_PARAMETER, robot_frame
from omni_common.node_main import run_node
from omni_common.params import ParamSpec, config_from, declare_parameters
from omni_common.qos import RELIABLE_QOS
from omni_navigation.ekf import EKF_PARAMETERS, EkfConfig, PoseEkf
from omni_common.stamps import seconds_to_stamp, stamp_to_seconds
from omni_navigation.messages import (MessageError, fused_pose_message, planar_pose,
                                      pose_with_covariance, transform_message)

PARAMETERS = [
    ParamSpec('odom_topic', 'odom', 'wheel odometry input (nav_msgs/Odometry, frame odom)'),
    ParamSpec('pose_topic', 'agv/pose',
              'beacon localizer pose input (PoseWithCovarianceStamped, map)'),
    ParamSpec('fused_topic', 'agv/pose_fused',
              'fused pose output (PoseWithCovarianceStamped, map)'),
    ParamSpec('correction_topic', 'agv/map_to_odom', 'map->odom correction (TransformStamped)'),
    ParamSpec('map_frame', 'map', 'global frame of the localizer pose'),
    ParamSpec('odom_frame', 'odom', 'frame of the odometry'),
    FRAME_PREFIX_PARAMETER,
] + EKF_PARAMETERS + [
    ParamSpec('camera_timeout', 1.0,
              'no accepted pose for this long -> diagnostics WARN (s)', 0.05, 60.0),
    ParamSpec('camera_only_publish_age', 0.5,
              'publish on pose updates when odometry is older than this (s)', 0.01, 60.0),
]


class PoseFusionNode(Node):
    def __init__(self):
        super().__init__('pose_fusion')
        self.prm = prm = declare_parameters(self, PARAMETERS)
        self.odom_frame = robot_frame(prm.frame_prefix, prm.odom_frame)
        self.ekf = PoseEkf(config_from(EkfConfig, prm))
        self.diagnostics = DiagnosticsReporter(self, 'pose_fusion')
        self.diagnostics.set(WARN, 'waiting for a localizer pose')
        self.fused_pub = self.create_publisher(PoseWithCovarianceStamped,
                                               prm.fused_topic, RELIABLE_QOS)
        self.correction_pub = self.create_publisher(TransformStamped,
                                                    prm.correction_topic, RELIABLE_QOS)
        self.create_subscription(Odometry, prm.odom_topic, self.on_odom, RELIABLE_QOS)
        self.create_subscription(PoseWithCovarianceStamped, prm.pose_topic,
                                 self.on_pose, RELIABLE_QOS)
        self.create_timer(0.5, self.update_health)
        self._last_odom_wall = None

    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def on_odom(self, msg):
        try:
            if msg.header.frame_id and msg.header.frame_id != self.odom_frame:
                raise MessageError("odometry frame is '%s', expected '%s'"
                                   % (msg.header.frame_id, self.odom_frame))
            pose = planar_pose(msg.pose.pose)
        except MessageError as exc:
            self.diagnostics.bad_input('odometry: %s' % exc)
            return
        if not self.ekf.add_odometry(stamp_to_seconds(msg.header.stamp), pose):
            self.diagnostics.bad_input('odometry stamp is not newer than the last one; ignored')
            return
        self._last_odom_wall = self._now()
        self.publish(msg.header.stamp)

    def on_pose(self, msg):
        try:
            t, pose, covariance = pose_with_covariance(msg, self.prm.map_frame)
        except MessageError as exc:
            self.diagnostics.bad_input('localizer pose: %s' % exc)
            return
        result = self.ekf.update_pose(t, pose, covariance)
        if not result.accepted:
            self.get_logger().info('localizer pose at %.3f %s (d2 %.1f)' % (
                t, result.status, result.mahalanobis2), throttle_duration_sec=5.0)
        odom_stale = self._last_odom_wall is None or \
            self._now() - self._last_odom_wall > self.prm.camera_only_publish_age
        if result.accepted and odom_stale:
            self.publish(seconds_to_stamp(self.ekf.time))

    def publish(self, stamp):
        if not self.ekf.initialised:
            return
        self.fused_pub.publish(fused_pose_message(stamp, self.prm.map_frame, self.ekf.pose,
                                                  self.ekf.covariance))
        correction = self.ekf.map_to_odom()
        if correction is not None:
            self.correction_pub.publish(transform_message(stamp, self.prm.map_frame,
                                                          self.odom_frame, correction))

    def update_health(self):
        ekf = self.ekf
        values = dict(ekf.counts)
        if not ekf.initialised:
            self.diagnostics.set(WARN, 'waiting for a localizer pose', **values)
            return
        age = math.inf
        if ekf.last_update_time is not None:
            age = max(0.0, ekf.time - ekf.last_update_time)
        std = [math.sqrt(max(v, 0.0)) for v in ekf.covariance.diagonal()]
        values.update(pose_age=age, std_x=std[0], std_y=std[1], std_yaw_deg=math.degrees(std[2]))
        if age > self.prm.camera_timeout:
            self.diagnostics.set(WARN,
                                 'odometry only for %.1f s (no localizer pose)' % age, **values)
        else:
            self.diagnostics.set(OK, 'fusing', **values)


def main(args=None):
    return run_node(PoseFusionNode, args=args)


if __name__ == '__main__':
    sys.exit(main())
