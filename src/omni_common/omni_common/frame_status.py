"""
The per-frame status topics: one DiagnosticArray per image, stamped with the image's stamp.

Every perception node says what it did with each frame: a tracker its state, the detector which
beacons it searched for and found, the localizer whether the frame gave a pose and from how many
beacons. Lockstep replay (omni_common.lockstep) waits on them.

The localizer's status of a frame that gave a pose carries that pose too (``x``, ``y``, ``yaw``
exactly as /agv/pose gives them: the floats' repr, yaw from the published quaternion). The
detector and the trackers predict a frame from the previous frame's pose once that frame's
status is in: one topic from one publisher arrives in order, a pose on /agv/pose and a status
on this topic need not.
"""
import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from omni_common.stamps import stamp_to_ns

TRACKER_STATUS_TOPIC = 'omni/beacon_%s/status'   # % beacon name; built by omni_tracker.messages
DETECTOR_STATUS_TOPIC = 'omni/detector/status'
DETECTOR_STATUS_NAME = 'beacon_detector'
POSE_STATUS_TOPIC = 'agv/pose_status'
POSE_STATUS_NAME = 'localizer'


def frame_status_message(header, name, level, message, **values):
    """Build a DiagnosticArray: the image's header and one status ``name`` with ``values``."""
    status = DiagnosticStatus(name=name, level=level, message=message)
    status.values = [KeyValue(key=str(key), value=str(value)) for key, value in values.items()]
    array = DiagnosticArray()
    array.header = header
    array.status = [status]
    return array


def status_values(array, name):
    """Return the key-values of status ``name`` in ``array`` as a dict (None: no such status)."""
    for status in array.status:
        if status.name == name:
            return {kv.key: kv.value for kv in status.values}
    return None


POSE_KEYS = ('x', 'y', 'yaw')


def pose_status_message(header, outcome, beacons, pose=None):
    """
    Build the localizer's status of a frame: ``outcome`` ('ok' or why not), beacons it had.

    ``pose``: the (x, y, yaw) published for the frame (only with 'ok'), written exactly.
    """
    values = {'result': outcome, 'beacons': int(beacons)}
    if pose is not None:
        values.update((key, repr(float(value))) for key, value in zip(POSE_KEYS, pose))
    level = DiagnosticStatus.OK if outcome == 'ok' else DiagnosticStatus.WARN
    return frame_status_message(header, POSE_STATUS_NAME, level, outcome, **values)


def parse_pose_status(array):
    """
    Return (stamp ns, outcome, beacons, pose or None) of a localizer status, or None.

    None when ``array`` holds no localizer status; beacons is -1 when unreadable, the pose None
    when absent or not finite.
    """
    values = status_values(array, POSE_STATUS_NAME)
    if values is None:
        return None
    try:
        beacons = int(values.get('beacons', '-1'))
    except ValueError:
        beacons = -1
    pose = None
    try:
        if all(key in values for key in POSE_KEYS):
            pose = tuple(float(values[key]) for key in POSE_KEYS)
    except ValueError:
        pose = None
    if pose is not None and not all(math.isfinite(c) for c in pose):
        pose = None
    return stamp_to_ns(array.header.stamp), values.get('result', ''), beacons, pose
