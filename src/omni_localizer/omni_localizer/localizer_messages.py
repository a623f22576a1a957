"""Standard-message conversions of the localizer: tracks in, poses out (no rclpy node here)."""
import math

import numpy as np
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from omni_common.angles import quaternion_to_yaw, set_yaw
from omni_common.frame_status import pose_status_message
from omni_common.stamps import ns_to_stamp, stamp_to_ns


# Variance published for the pose components the solver does not estimate (z, roll, pitch):
# large, as REP-145 / robot_localization expect for "unknown".
UNKNOWN_VARIANCE = 1e6
_XY_YAW = (0, 1, 5)           # indices of x, y, yaw in the 6x6 pose covariance


class TrackError(ValueError):
    """A track message the localizer cannot use; the message says why."""


def track_measurement(odometry, default_sigma):
    """
    nav_msgs/Odometry track -> (stamp_ns, pixel (2,), pixel covariance (2, 2)).

    Covariance all zero means the tracker did not fill it: ``default_sigma`` px is used.
    Raises TrackError for NaN / infinite values or a covariance that is not positive definite.
    """
    position = odometry.pose.pose.position
    pixel = np.array([position.x, position.y], dtype=float)
    if not np.all(np.isfinite(pixel)):
        raise TrackError('track pixel is not finite: (%r, %r)' % (position.x, position.y))
    covariance = np.asarray(odometry.pose.covariance, dtype=float)
    cov = covariance[[0, 1, 6, 7]].reshape(2, 2)
    if not np.all(np.isfinite(cov)):
        raise TrackError('track pixel covariance is not finite')
    if not np.any(cov):
        cov = np.eye(2) * default_sigma ** 2
    cov = 0.5 * (cov + cov.T)
    if cov[0, 0] <= 0 or np.linalg.det(cov) <= 0:
        raise TrackError('track pixel covariance is not positive definite: %s'
                         % np.array2string(cov.ravel(), precision=4))
    return stamp_to_ns(odometry.header.stamp), pixel, cov


def track_pixel_velocity(odometry):
    """Return the image velocity (du, dv) px/s of a track's twist, None when not finite."""
    velocity = (float(odometry.twist.twist.linear.x), float(odometry.twist.twist.linear.y))
    return velocity if all(math.isfinite(c) for c in velocity) else None


def status_state(array, status_name):
    """(stamp_ns, state string or None) from a /omni/beacon_<name>/status DiagnosticArray."""
    for status in array.status:
        if status.name == status_name:
            for value in status.values:
                if value.key == 'state':
                    return stamp_to_ns(array.header.stamp), value.value
            return stamp_to_ns(array.header.stamp), None
    return stamp_to_ns(array.header.stamp), None


def status_confidence(array, status_name):
    """Return the tracker's 'confidence' (float) from its status DiagnosticArray, or None."""
    for status in array.status:
        if status.name == status_name:
            for value in status.values:
                if value.key == 'confidence':
                    try:
                        return float(value.value)
                    except ValueError:
                        return None
    return None


def pose_message(result, stamp, frame_id):
    """Convert a PoseResult (ok) to a PoseWithCovarianceStamped on the floor (z = 0)."""
    msg = PoseWithCovarianceStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.pose.pose.position.x = float(result.x)
    msg.pose.pose.position.y = float(result.y)
    msg.pose.pose.position.z = 0.0
    set_yaw(msg.pose.pose.orientation, result.yaw)
    covariance = np.zeros((6, 6))
    covariance[np.ix_(_XY_YAW, _XY_YAW)] = result.cov
    covariance[2, 2] = covariance[3, 3] = covariance[4, 4] = UNKNOWN_VARIANCE
    msg.pose.covariance = [float(v) for v in covariance.ravel()]
    return msg


def path_pose(pose_msg):
    stamped = PoseStamped()
    stamped.header = pose_msg.header
    stamped.pose = pose_msg.pose.pose
    return stamped


def frame_status(frame_result, map_frame, pose_msg=None):
    """
    Build the localizer's per-frame status of a FrameResult (omni_common.frame_status).

    ``pose_msg``: the /agv/pose message published for the frame; its (x, y, yaw) go in the
    status exactly as a subscriber parses them from that message (yaw from the quaternion).
    """
    from std_msgs.msg import Header
    header = Header(stamp=ns_to_stamp(frame_result.stamp_ns), frame_id=map_frame)
    pose = None
    if pose_msg is not None:
        p = pose_msg.pose.pose
        pose = (p.position.x, p.position.y, quaternion_to_yaw(p.orientation))
    return pose_status_message(header, frame_result.reason_key,
                               int(frame_result.frame.valid.sum()), pose)
