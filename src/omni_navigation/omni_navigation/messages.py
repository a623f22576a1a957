"""Conversions between ROS messages and the pure modules' arrays (imports messages, not rclpy)."""
import math

import numpy as np
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, TransformStamped
from nav_msgs.msg import Path

from omni_common.angles import quaternion_to_yaw, set_yaw
from omni_navigation.ekf import pose_covariance_3x3
from omni_common.stamps import stamp_to_seconds


class MessageError(ValueError):
    """A message the node cannot use; the text says why."""


def planar_pose(pose):
    """(x, y, yaw) of a geometry_msgs/Pose; MessageError if not finite or not a unit quaternion."""
    q = pose.orientation
    values = (pose.position.x, pose.position.y, q.x, q.y, q.z, q.w)
    if not all(math.isfinite(v) for v in values):
        raise MessageError('pose is not finite')
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if abs(norm - 1.0) > 0.05:
        raise MessageError('orientation is not a unit quaternion (norm %.3f)' % norm)
    return np.array([pose.position.x, pose.position.y, quaternion_to_yaw(q)])


def pose_with_covariance(msg, expected_frame):
    """(stamp s, (x, y, yaw), 3x3 covariance or None) from a PoseWithCovarianceStamped."""
    if expected_frame and msg.header.frame_id != expected_frame:
        raise MessageError("pose frame is '%s', expected '%s'"
                           % (msg.header.frame_id, expected_frame))
    pose = planar_pose(msg.pose.pose)
    covariance = pose_covariance_3x3(msg.pose.covariance)
    return stamp_to_seconds(msg.header.stamp), pose, covariance


def fill_pose(pose_msg, x, y, yaw):
    pose_msg.position.x, pose_msg.position.y, pose_msg.position.z = float(x), float(y), 0.0
    set_yaw(pose_msg.orientation, yaw)
    return pose_msg


def fused_pose_message(stamp, frame_id, pose, covariance_3x3, fixed_variance=1e-6):
    msg = PoseWithCovarianceStamped()
    msg.header.stamp, msg.header.frame_id = stamp, frame_id
    fill_pose(msg.pose.pose, *pose)
    cov = np.diag([0.0, 0.0, fixed_variance, fixed_variance, fixed_variance, 0.0])
    index = np.array([0, 1, 5])
    cov[np.ix_(index, index)] = covariance_3x3
    msg.pose.covariance = [float(v) for v in cov.ravel()]
    return msg


def transform_message(stamp, parent, child, pose):
    msg = TransformStamped()
    msg.header.stamp, msg.header.frame_id, msg.child_frame_id = stamp, parent, child
    x, y, yaw = pose
    msg.transform.translation.x, msg.transform.translation.y = float(x), float(y)
    set_yaw(msg.transform.rotation, yaw)
    return msg


def path_points(msg, expected_frame='map'):
    """(N, 3) waypoints of a nav_msgs/Path; MessageError if unusable."""
    if msg.header.frame_id and expected_frame and msg.header.frame_id != expected_frame:
        raise MessageError("path frame is '%s', expected '%s'"
                           % (msg.header.frame_id, expected_frame))
    if len(msg.poses) < 2:
        raise MessageError('path has %d poses, needs at least two' % len(msg.poses))
    rows = []
    for i, stamped in enumerate(msg.poses):
        frame_id = stamped.header.frame_id
        if frame_id and expected_frame and frame_id != expected_frame:
            raise MessageError("path pose %d frame is '%s', expected '%s'"
                               % (i, stamped.header.frame_id, expected_frame))
        p = stamped.pose.position
        if not (math.isfinite(p.x) and math.isfinite(p.y)):
            raise MessageError('path pose %d is not finite' % i)
        q = stamped.pose.orientation
        yaw = quaternion_to_yaw(q) if any((q.x, q.y, q.z)) or q.w else math.nan
        rows.append([p.x, p.y, yaw])
    return np.array(rows)


def path_message(points, stamp, frame_id='map'):
    msg = Path()
    msg.header.stamp, msg.header.frame_id = stamp, frame_id
    for row in np.asarray(points, dtype=float):
        stamped = PoseStamped()
        stamped.header = msg.header
        yaw = row[2] if len(row) > 2 and math.isfinite(row[2]) else 0.0
        fill_pose(stamped.pose, row[0], row[1], yaw)
        msg.poses.append(stamped)
    return msg
