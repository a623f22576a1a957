"""
The per-frame status topics: one DiagnosticArray per image, stamped with the image's stamp.

Every perception node says what it did with each frame: a tracker its state, the detector which
beacons it searched for and found, the localizer whether the frame gave a pose and from how many
beacons. Lockstep replay (omni_common.lockstep) waits on them; nothing else needs to.
"""
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

TRACKER_STATUS_TOPIC = '/omni/beacon_%s/status'   # % beacon name; built by omni_tracker.messages
DETECTOR_STATUS_TOPIC = '/omni/detector/status'
DETECTOR_STATUS_NAME = 'beacon_detector'
POSE_STATUS_TOPIC = '/agv/pose_status'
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
