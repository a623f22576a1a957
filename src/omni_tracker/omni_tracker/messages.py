"""
Message packing for the tracker topics (the workspace's standard-message contract).

Detection: geometry_msgs/PoseWithCovarianceStamped, position = (u, v, radius) px,
covariance[0, 1, 6, 7] = pixel covariance, [14] = radius variance.
Track: nav_msgs/Odometry, child_frame_id beacon_<name>, same layout plus twist = px/s.
Status: diagnostic_msgs/DiagnosticArray with one status named beacon_<name>.
Robot pose (agv/pose, the localizer's) and odometry (odom) in: what the motion prediction takes.
"""
import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Pose, PoseArray, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from omni_common.angles import quaternion_to_yaw
from omni_common.stamps import stamp_to_ns

# Inputs of the motion prediction: the localizer's agv/pose and the base driver's odom, in the
# robot's namespace (like every topic of the graph).
ROBOT_POSE_TOPIC = 'agv/pose'
ODOMETRY_TOPIC = 'odom'


def _fill_pixel_covariance(target, covariance, radius_variance):
    cov = [0.0] * 36
    cov[0], cov[1] = float(covariance[0][0]), float(covariance[0][1])
    cov[6], cov[7] = float(covariance[1][0]), float(covariance[1][1])
    cov[14] = float(radius_variance)
    target.covariance = cov


def detection_message(header, detection):
    msg = PoseWithCovarianceStamped()
    msg.header = header
    msg.pose.pose.position.x = float(detection.u)
    msg.pose.pose.position.y = float(detection.v)
    msg.pose.pose.position.z = float(detection.radius)
    msg.pose.pose.orientation.w = 1.0
    _fill_pixel_covariance(msg.pose, detection.covariance, detection.radius_variance)
    return msg


def parse_detection(msg):
    """-> (u, v, radius) or raises ValueError for a non-finite or non-positive-radius detection."""
    p = msg.pose.pose.position
    u, v, radius = float(p.x), float(p.y), float(p.z)
    if not (math.isfinite(u) and math.isfinite(v) and math.isfinite(radius) and radius > 0):
        raise ValueError('detection (%r, %r, radius %r) is not finite/positive' % (u, v, radius))
    return u, v, radius


def track_message(header, name, out):
    msg = Odometry()
    msg.header = header
    msg.child_frame_id = 'beacon_%s' % name
    msg.pose.pose.position.x = out.u
    msg.pose.pose.position.y = out.v
    msg.pose.pose.position.z = out.radius
    msg.pose.pose.orientation.w = 1.0
    _fill_pixel_covariance(msg.pose, out.covariance, out.radius_variance)
    msg.twist.twist.linear.x = out.du
    msg.twist.twist.linear.y = out.dv
    msg.twist.twist.linear.z = out.dradius
    return msg


def status_message(header, name, out):
    status = DiagnosticStatus(name='beacon_%s' % name,
                              level=DiagnosticStatus.OK if out.tracking else DiagnosticStatus.WARN,
                              message=out.state)
    status.values = [KeyValue(key='state', value=out.state),
                     KeyValue(key='confidence', value='%.4f' % out.confidence),
                     KeyValue(key='ess', value='%.1f' % out.ess),
                     KeyValue(key='u', value='%.4f' % out.u),
                     KeyValue(key='v', value='%.4f' % out.v)]
    array = DiagnosticArray()
    array.header = header
    array.status = [status]
    return array


def parse_status(msg, name):
    """-> (state, u, v) from a tracker status array, or None when it holds no status for name."""
    for status in msg.status:
        if status.name == 'beacon_%s' % name:
            values = {kv.key: kv.value for kv in status.values}
            try:
                u, v = float(values.get('u', 'nan')), float(values.get('v', 'nan'))
            except ValueError:
                u = v = float('nan')
            return values.get('state', ''), u, v
    return None


def particles_message(header, particles, base_radius):
    msg = PoseArray()
    msg.header = header
    poses = []
    for u, v, _, _, scale in particles.tolist():
        pose = Pose()
        pose.position.x, pose.position.y, pose.position.z = u, v, scale * base_radius
        pose.orientation.w = 1.0
        poses.append(pose)
    msg.poses = poses
    return msg


def parse_robot_pose(msg):
    """-> (stamp_ns, x, y, yaw) of a geometry_msgs/PoseWithCovarianceStamped robot pose."""
    pose = msg.pose.pose
    return (stamp_to_ns(msg.header.stamp), float(pose.position.x), float(pose.position.y),
            quaternion_to_yaw(pose.orientation))


def parse_odometry_twist(msg):
    """-> (stamp_ns, vx, vy, wz) body twist of a nav_msgs/Odometry (m/s, rad/s)."""
    twist = msg.twist.twist
    return (stamp_to_ns(msg.header.stamp), float(twist.linear.x), float(twist.linear.y),
            float(twist.angular.z))
