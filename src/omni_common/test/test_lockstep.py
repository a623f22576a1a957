"""The lockstep rule (omni_common.lockstep.FrameGate) on hand-made report sequences."""
import struct

import pytest

from omni_common.lockstep import FrameGate
from omni_common.replayer import header_stamp_ns


def test_a_frame_is_finished_when_every_node_has_reported():
    gate = FrameGate(['a', 'b'])
    gate.expect(100)
    assert gate.missing() == ['beacon_detector', 'beacon_tracker_a', 'beacon_tracker_b']
    gate.on_tracker('a', 100, 'tracking')
    gate.on_tracker('b', 100, 'tracking')
    gate.on_detector(100, [])
    assert gate.missing() == ['localizer']
    gate.on_localizer(100, 1)            # solved early, before the second track: not this one
    assert gate.missing() == ['localizer']
    gate.on_localizer(100, 2)
    assert gate.missing() == []


def test_a_detection_makes_the_gate_wait_for_the_initialised_tracker():
    gate = FrameGate(['a', 'b'])
    gate.expect(7)
    gate.on_tracker('a', 7, 'waiting')
    gate.on_tracker('b', 7, 'lost')
    gate.on_detector(7, ['a'])
    assert gate.missing() == ['beacon_tracker_a initialisation']
    gate.on_localizer(7, 0)
    gate.on_tracker('a', 7, 'tracking')  # initialised on this frame by the detection
    assert gate.missing() == ['localizer']
    gate.on_localizer(7, 1)
    assert gate.missing() == []


def test_reports_for_other_frames_are_ignored_and_nodes_can_be_left_out():
    gate = FrameGate(['a'], detector=False, localizer=False)
    gate.expect(2)
    gate.on_tracker('a', 1, 'tracking')
    gate.on_tracker('z', 2, 'tracking')
    assert gate.missing() == ['beacon_tracker_a']
    gate.on_tracker('a', 2, 'waiting')
    assert gate.missing() == []
    gate.expect(2)                       # the same stamp again (a loop): starts afresh
    assert gate.missing() == ['beacon_tracker_a']
    with pytest.raises(ValueError):
        FrameGate([])


@pytest.mark.parametrize('endian', ['<', '>'])
def test_header_stamp_is_read_from_the_cdr_bytes(endian):
    encapsulation = b'\x00\x01\x00\x00' if endian == '<' else b'\x00\x00\x00\x00'
    cdr = encapsulation + struct.pack(endian + 'iI', 1_700_000_003, 250_000_000) + b'rest'
    assert header_stamp_ns(cdr) == 1_700_000_003_250_000_000


def test_a_refused_detection_is_an_answer_too():
    gate = FrameGate(['a', 'b'])
    gate.expect(8)
    gate.on_tracker('a', 8, 'waiting')
    gate.on_tracker('b', 8, 'tracking')
    gate.on_detector(8, ['a'])
    assert gate.missing() == ['beacon_tracker_a initialisation']
    gate.on_tracker('a', 8, 'refused')   # no beacon evidence at the detection: not started
    assert gate.missing() == ['localizer']
    gate.on_localizer(8, 1)
    assert gate.missing() == []


def test_the_pose_status_round_trips_the_pose_and_refuses_garbage():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from omni_common.frame_status import (frame_status_message, parse_pose_status,
                                          POSE_STATUS_NAME, pose_status_message)
    from omni_common.stamps import ns_to_stamp
    from std_msgs.msg import Header
    header = Header(stamp=ns_to_stamp(5 * 10 ** 9 + 7))
    pose = (0.1 + 0.2, -1.0 / 3.0, 3.141592653589793)
    assert parse_pose_status(pose_status_message(header, 'ok', 2, pose)) == (
        5 * 10 ** 9 + 7, 'ok', 2, pose)
    assert parse_pose_status(pose_status_message(header, 'map', 2)) == (
        5 * 10 ** 9 + 7, 'map', 2, None)
    bad = frame_status_message(header, POSE_STATUS_NAME, DiagnosticStatus.OK, 'ok',
                               result='ok', beacons='two', x='nan', y='1', yaw='0')
    assert parse_pose_status(bad) == (5 * 10 ** 9 + 7, 'ok', -1, None)
    assert parse_pose_status(DiagnosticArray()) is None


def test_frame_reports_apply_the_lockstep_rule_to_recent_frames_by_stamp():
    from omni_common.lockstep import FrameReports
    reports = FrameReports(keep=4)
    trackers = ['a', 'b']
    assert reports.missing(100, trackers) == [
        'beacon_detector', 'beacon_tracker_a', 'beacon_tracker_b']
    # frame 100: a lost, b tracking; the detector found a on it
    reports.on_tracker('a', 100, 'lost')
    reports.on_tracker('b', 100, 'tracking')
    reports.on_detector(100, ['a'])
    assert reports.missing(100, trackers) == ['beacon_tracker_a initialisation']
    # the localizer's first answer (a not yet initialised) is not its last word
    reports.on_localizer(100, 1)
    reports.on_tracker('a', 100, 'tracking')
    assert reports.missing(100, trackers) == ['localizer']
    reports.on_localizer(100, 2)
    assert reports.missing(100, trackers) == []
    # frame 200 the detector skipped: its report of a later frame stands for it
    reports.on_tracker('a', 200, 'tracking')
    reports.on_tracker('b', 200, 'tracking')
    reports.on_localizer(200, 2)
    assert reports.missing(200, trackers) == ['beacon_detector']
    reports.on_detector(300, [])
    assert reports.missing(200, trackers) == []
    assert reports.missing(200, trackers, detector=False) == []
    # only the last few frames are kept
    for stamp in (400, 500, 600):
        reports.on_tracker('a', stamp, 'tracking')
    assert 100 not in reports.frames and len(reports.frames) == 4
    # a bag replayed again: each source's reports of the old run no longer count
    reports.on_tracker('a', 200, 'lost')
    reports.on_tracker('b', 200, 'tracking')
    reports.on_detector(200, ['a'])
    reports.restart_localizer(200)
    assert reports.missing(200, trackers) == ['beacon_tracker_a initialisation']
    assert reports.frames[600].states == {}
