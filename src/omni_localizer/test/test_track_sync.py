import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry

from omni_common.angles import quaternion_to_yaw
from omni_localizer import localizer_messages as lm
from omni_localizer.pose_solver import PoseResult
from omni_localizer.track_sync import TrackSynchronizer

COV = np.eye(2) * 0.25


def test_frame_released_when_every_beacon_answered():
    sync = TrackSynchronizer(['a', 'b'], timeout=1.0)
    sync.add_track('a', 100, [1.0, 2.0], COV, now=0.0)
    assert sync.pop_ready(now=0.1) == []
    sync.add_track('b', 100, [3.0, 4.0], COV, now=0.1)
    (frame,) = sync.pop_ready(now=0.1)
    assert frame.stamp_ns == 100 and frame.complete and frame.valid.tolist() == [True, True]
    np.testing.assert_allclose(frame.pixels, [[1, 2], [3, 4]])
    assert sync.pending_count == 0


def test_lost_status_completes_a_frame_and_timeout_releases_stragglers():
    sync = TrackSynchronizer(['a', 'b', 'c'], timeout=0.5)
    sync.add_track('a', 1, [1.0, 1.0], COV, now=0.0)
    sync.add_track('b', 1, [2.0, 2.0], COV, now=0.0)
    sync.add_absent('c', 1, now=0.01)
    sync.add_track('a', 2, [1.0, 1.0], COV, now=0.02)
    (frame,) = sync.pop_ready(now=0.02)
    assert frame.stamp_ns == 1 and frame.complete and frame.valid.tolist() == [True, True, False]
    assert sync.pop_ready(now=0.3) == []
    (late,) = sync.pop_ready(now=0.6)
    assert late.stamp_ns == 2 and not late.complete and late.valid.tolist() == [True, False, False]
    # a message for a frame that already gave a pose is counted and dropped
    sync.mark_solved(1)
    assert not sync.add_track('c', 1, [0.0, 0.0], COV, now=0.7)
    assert sync.late_messages == 1 and sync.pending_count == 0
    # a track for a released frame that gave no pose (tracker initialised on it late) re-opens it
    assert sync.add_track('b', 2, [5.0, 6.0], COV, now=0.7)
    assert sync.reopened == 1
    (again,) = sync.pop_ready(now=0.7)
    assert again.stamp_ns == 2 and again.valid.tolist() == [True, True, False]
    assert not again.complete
    np.testing.assert_allclose(again.pixels[:2], [[1, 1], [5, 6]])
    # a late status for a released frame changes nothing
    assert not sync.add_absent('c', 2, now=0.8) and sync.pending_count == 0


def test_pending_limit_and_stamp_order():
    sync = TrackSynchronizer(['a', 'b'], timeout=10.0, max_pending=3)
    for stamp in (5, 3, 4, 1, 2):
        sync.add_track('a', stamp, [0.0, 0.0], COV, now=0.0)
    frames = sync.pop_ready(now=0.0)
    assert [f.stamp_ns for f in frames] == [3, 5]     # the two oldest arrivals, in stamp order
    sync.add_track('b', 1, [0.0, 0.0], COV, now=0.0)
    assert [f.stamp_ns for f in sync.pop_ready(now=0.0)] == [1]
    with pytest.raises(KeyError):
        sync.add_track('z', 1, [0, 0], COV, now=0.0)
    with pytest.raises(ValueError):
        TrackSynchronizer(['a', 'a'])


def _odometry(u, v, cov=(0.25, 0.0, 0.0, 0.25), sec=12, nanosec=345):
    msg = Odometry()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z = u, v, 9.0
    covariance = [0.0] * 36
    covariance[0], covariance[1], covariance[6], covariance[7] = cov
    msg.pose.covariance = covariance
    return msg


def test_track_measurement_conversion_and_validation():
    stamp, pixel, cov = lm.track_measurement(_odometry(10.0, 20.0, (0.5, 0.1, 0.1, 0.4)), 1.0)
    assert stamp == 12 * 10**9 + 345
    np.testing.assert_allclose(pixel, [10, 20])
    np.testing.assert_allclose(cov, [[0.5, 0.1], [0.1, 0.4]])
    _, _, cov = lm.track_measurement(_odometry(1.0, 2.0, (0, 0, 0, 0)), 2.0)
    np.testing.assert_allclose(cov, np.eye(2) * 4.0)
    with pytest.raises(lm.TrackError, match='not finite'):
        lm.track_measurement(_odometry(math.nan, 2.0), 1.0)
    with pytest.raises(lm.TrackError, match='covariance is not finite'):
        lm.track_measurement(_odometry(1.0, 2.0, (math.inf, 0, 0, 1)), 1.0)
    with pytest.raises(lm.TrackError, match='positive definite'):
        lm.track_measurement(_odometry(1.0, 2.0, (1.0, 2.0, 2.0, 1.0)), 1.0)


def test_status_state():
    array = DiagnosticArray()
    array.header.stamp.sec = 3
    array.status = [DiagnosticStatus(name='beacon_a',
                                     values=[KeyValue(key='state', value='lost')])]
    assert lm.status_state(array, 'beacon_a') == (3 * 10**9, 'lost')
    assert lm.status_state(array, 'beacon_b') == (3 * 10**9, None)


def test_pose_message_layout():
    cov = np.array([[1e-4, 2e-5, 3e-6], [2e-5, 4e-4, 5e-6], [3e-6, 5e-6, 6e-5]])
    result = PoseResult(ok=True, reason=0, x=1.5, y=-2.0, yaw=math.radians(170), cov=cov)
    stamp = lm.PoseStamped().header.stamp
    stamp.sec = 7
    msg = lm.pose_message(result, stamp, 'map')
    assert msg.header.frame_id == 'map' and msg.header.stamp.sec == 7
    assert msg.pose.pose.position.x == 1.5 and msg.pose.pose.position.y == -2.0
    assert abs(quaternion_to_yaw(msg.pose.pose.orientation) - math.radians(170)) < 1e-12
    full = np.array(msg.pose.covariance).reshape(6, 6)
    np.testing.assert_allclose(full[np.ix_([0, 1, 5], [0, 1, 5])], cov)
    assert full[2, 2] == full[3, 3] == full[4, 4] == lm.UNKNOWN_VARIANCE


def test_calibration_file_gives_the_camera_model(tmp_path):
    """The localizer reads calibration files through omni_calib's one loader."""
    from types import SimpleNamespace

    import yaml
    from omni_calib.calibration_file import save_calibration
    from omni_calib.camera_params import camera_model_from_parameters
    from omni_calib.fisheye_model import FisheyeModel
    from omni_common.params import ParameterError
    model = FisheyeModel(231.5, 401.0, 398.5, [0.02, -0.002])
    path = str(tmp_path / 'calibration.yaml')
    save_calibration(path, model, figures={'rms_px': 0.05})
    loaded = camera_model_from_parameters(SimpleNamespace(calibration_file=path))
    assert loaded.to_dict() == model.to_dict()
    # omni_calib's validation applies: a tampered file or a bare model mapping is refused clearly
    text = open(path).read().replace('odd_polynomial_equidistant', 'pinhole')
    open(path, 'w').write(text)
    with pytest.raises(ParameterError, match='model must be'):
        camera_model_from_parameters(SimpleNamespace(calibration_file=path))
    bare = tmp_path / 'bare.yaml'
    bare.write_text(yaml.safe_dump(model.to_dict()))
    with pytest.raises(ParameterError, match='camera model'):
        camera_model_from_parameters(SimpleNamespace(calibration_file=str(bare)))
    with pytest.raises(ParameterError, match='camera model'):
        camera_model_from_parameters(
            SimpleNamespace(calibration_file=str(tmp_path / 'missing.yaml')))


def test_a_replayed_bag_restarts_the_synchroniser():
    """Issue 14.3: the second pass of a looped bag repeats stamps; it must give frames again."""
    sync = TrackSynchronizer(['a', 'b'], timeout=1.0)
    for stamp in (10, 20, 30):
        sync.add_track('a', stamp, [1.0, 2.0], COV, now=0.0)
        sync.add_track('b', stamp, [3.0, 4.0], COV, now=0.0)
        (frame,) = sync.pop_ready(now=0.0)
        sync.mark_solved(frame.stamp_ns)
    # pass two: the trackers restarted; their statuses for stamp 10 come too late to count
    assert not sync.add_absent('a', 10, now=1.0)
    assert sync.restarts == 0
    # ... but a second track for stamp 10 is the sign: start afresh
    assert sync.add_track('b', 10, [3.0, 4.0], COV, now=1.0)
    assert sync.restarts == 1 and sync.late_messages == 0
    assert sync.add_absent('a', 10, now=1.0)
    (frame,) = sync.pop_ready(now=1.0)
    assert frame.stamp_ns == 10 and frame.complete and frame.valid.tolist() == [False, True]
    for stamp in (20, 30):
        assert sync.add_track('a', stamp, [1.0, 2.0], COV, now=1.0)
        assert sync.add_track('b', stamp, [3.0, 4.0], COV, now=1.0)
        (frame,) = sync.pop_ready(now=1.0)
        assert frame.stamp_ns == stamp and frame.valid.all()
    assert sync.restarts == 1 and sync.frames_seen == 6 and sync.frames_released == 6


def test_a_late_track_or_a_status_taken_after_the_track_is_no_restart():
    sync = TrackSynchronizer(['a', 'b'], timeout=1.0)
    sync.add_absent('a', 10, now=0.0)
    sync.add_absent('b', 10, now=0.0)
    sync.pop_ready(now=0.0)
    assert sync.add_track('a', 10, [1.0, 2.0], COV, now=0.1)     # initialised on that frame
    assert sync.restarts == 0 and sync.reopened == 1
    # b's track taken before its (earlier) waiting status: the frame still gets both
    assert sync.add_track('b', 20, [3.0, 4.0], COV, now=0.2)
    assert sync.add_absent('b', 20, now=0.2)
    assert sync.add_track('a', 20, [1.0, 2.0], COV, now=0.2)
    ready = [f for f in sync.pop_ready(now=0.2) if f.stamp_ns == 20]
    assert sync.restarts == 0 and ready[0].valid.tolist() == [True, True]
