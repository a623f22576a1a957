"""
The ground-truth topics of simulator bags: their names and layout, written and read here only.

The simulator (omni_sim's bag library and camera_sim node) builds them with the message
functions below; the evaluation reads them back with the readers. ``/ground_truth/pose`` and
``/ground_truth/waypoint`` are PoseStamped in ``map`` (yaw about +z);
``/ground_truth/beacon_pixels`` is a PoseArray with one pose per beacon in map order: position
x, y = the beacon's pixel (u, v), z = its visible fraction (0 hidden, 1 whole).
"""
import numpy as np

from omni_common.angles import quaternion_to_yaw, set_yaw
from omni_common.stamps import stamp_to_ns

IMAGE_TOPIC = '/omni/image_raw'
POSE_TOPIC = '/ground_truth/pose'
WAYPOINT_TOPIC = '/ground_truth/waypoint'
BEACON_PIXELS_TOPIC = '/ground_truth/beacon_pixels'
MAP_FRAME = 'map'


def pose_message(stamp, x, y, yaw, frame_id=MAP_FRAME):
    """Build the PoseStamped of a true planar pose (z = 0)."""
    from geometry_msgs.msg import PoseStamped
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = float(x), float(y), 0.0
    set_yaw(msg.pose.orientation, yaw)
    return msg


def beacon_pixels_message(stamp, pixels, frame_id):
    """Build the PoseArray of (u, v, visible fraction) per beacon, in map order."""
    from geometry_msgs.msg import Pose, PoseArray
    msg = PoseArray()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    for u, v, visible in pixels:
        pose = Pose()
        pose.position.x, pose.position.y, pose.position.z = float(u), float(v), float(visible)
        msg.poses.append(pose)
    return msg


def planar_pose(pose):
    """Return (x, y, yaw) of a geometry_msgs/Pose of the truth topics."""
    return pose.position.x, pose.position.y, quaternion_to_yaw(pose.orientation)


def beacon_pixels(msg):
    """Return [(u, v, visible fraction)] per beacon of a /ground_truth/beacon_pixels message."""
    return [(p.position.x, p.position.y, p.position.z) for p in msg.poses]


def bag_frames(path, names=('a', 'b')):
    """Yield (image, stamp s, truth {name: (u, v, visible)}) per image of a simulator bag."""
    from omni_common.bag_io import BagReader
    from omni_common.image_codec import image_to_bgr
    truth_by_stamp = {}
    with BagReader(path) as reader:
        for _, _, msg in reader.decoded([BEACON_PIXELS_TOPIC]):
            truth_by_stamp[stamp_to_ns(msg.header.stamp)] = dict(zip(names, beacon_pixels(msg)))
        for _, _, msg in reader.decoded([IMAGE_TOPIC]):
            key = stamp_to_ns(msg.header.stamp)
            if key in truth_by_stamp:
                yield np.ascontiguousarray(image_to_bgr(msg)), key * 1e-9, truth_by_stamp[key]


def ground_truth_poses(path):
    """Return {stamp ns: (x, y, yaw)} of the bag's /ground_truth/pose ({} when it has none)."""
    from omni_common.bag_io import BagReader
    with BagReader(path) as reader:
        if POSE_TOPIC not in reader.topics:
            return {}
        return {stamp_to_ns(msg.header.stamp): planar_pose(msg.pose)
                for _, _, msg in reader.decoded([POSE_TOPIC])}
