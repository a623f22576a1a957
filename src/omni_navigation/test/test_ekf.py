import math

import numpy as np
from omni_navigation.ekf import (ACCEPTED, GATED, INITIALISED, INVALID, REINITIALISED, TOO_OLD,
                                 EkfConfig, PoseEkf, pose_covariance_3x3)
from omni_common.angles import wrap_angle
from omni_navigation.se2 import between, compose
from simulation import DriftingOdometry, unicycle_step

CAMERA_SIGMA = np.array([0.02, 0.02, math.radians(1.5)])
CAMERA_COV = np.diag(CAMERA_SIGMA ** 2)


def drive(duration, v, w, start=(0.5, 0.5, 0.0), odom_rate=50.0, camera_rate=10.0, delay=0.12,
          occluded=lambda t: False, seed=0, outliers=()):
    """Run the filter on a unicycle drive; returns (times, truth, fused) at odometry rate."""
    rng = np.random.default_rng(seed)
    ekf = PoseEkf(EkfConfig())
    odom = DriftingOdometry(seed=seed)
    pose = np.array(start, dtype=float)
    dt = 1.0 / odom_rate
    truth_history = {}
    pending = []  # (arrival time, stamp, measured pose)
    next_camera = 0.0
    times, truths, fused = [], [], []
    for step in range(int(duration * odom_rate)):
        t = step * dt
        if step:
            new_pose = unicycle_step(pose, v, w, dt)
            odom_pose = odom.advance(between(pose, new_pose), dt)
            pose = new_pose
        else:
            odom_pose = odom.pose.copy()
        truth_history[round(t, 6)] = pose.copy()
        ekf.add_odometry(t, odom_pose)
        if t + 1e-9 >= next_camera:
            next_camera += 1.0 / camera_rate
            if not occluded(t):
                measured = pose + rng.normal(0.0, 1.0, 3) * CAMERA_SIGMA
                if any(abs(t - o) < 1e-6 for o in outliers):
                    measured[:2] += 1.0
                pending.append((t + delay, t, measured))
        for item in [p for p in pending if p[0] <= t + 1e-9]:
            pending.remove(item)
            ekf.update_pose(item[1], item[2], CAMERA_COV)
        if ekf.initialised:
            times.append(t)
            truths.append(pose.copy())
            fused.append(ekf.pose)
    return ekf, np.array(times), np.array(truths), np.array(fused)


def position_errors(truth, fused):
    return np.hypot(*(truth[:, :2] - fused[:, :2]).T)


def test_fused_pose_beats_the_camera_and_stays_smooth():
    ekf, times, truth, fused = drive(20.0, 0.3, 0.25)
    settled = times > 2.0
    errors = position_errors(truth[settled], fused[settled])
    assert np.sqrt(np.mean(errors ** 2)) < 0.015  # camera alone: 2 cm per axis
    yaw_error = np.abs(wrap_angle(truth[settled, 2] - fused[settled, 2]))
    assert np.degrees(yaw_error).max() < 2.0
    # Smooth: between two odometry messages the fused pose moves about v*dt, no camera jumps.
    steps = np.hypot(*np.diff(fused[settled, :2], axis=0).T)
    assert steps.max() < 0.3 / 50.0 + 0.01
    assert ekf.counts[GATED] == 0


def test_two_second_occlusion_drifts_less_than_5_cm():
    occlusion = (10.0, 12.0)
    _, times, truth, fused = drive(14.0, 0.3, 0.2,
                                   occluded=lambda t: occlusion[0] <= t < occlusion[1])
    during = (times >= occlusion[0]) & (times < occlusion[1] + 0.12)
    errors = position_errors(truth[during], fused[during])
    assert errors.max() <= 0.05
    start_error = position_errors(truth[times == times[during][0]],
                                  fused[times == times[during][0]])
    assert errors.max() - start_error[0] < 0.05


def test_delayed_measurement_equals_in_order_processing():
    late, ordered = PoseEkf(), PoseEkf()
    odom = [(0.02 * i, np.array([0.006 * i, 0.0, 0.001 * i])) for i in range(30)]
    z_stamp, z = 0.25, np.array([0.08, 0.01, 0.01])  # halfway between two odometry messages
    ordered.update_pose(0.0, np.zeros(3), CAMERA_COV)
    late.update_pose(0.0, np.zeros(3), CAMERA_COV)
    for t, pose in odom:
        ordered.add_odometry(t, pose)
        if abs(t - 0.24) < 1e-9:
            # In-order reference: the pose at 0.25 is reached by an odometry message there.
            ordered.add_odometry(z_stamp, np.array([0.006 * 12.5, 0.0, 0.001 * 12.5]))
            ordered.update_pose(z_stamp, z, CAMERA_COV)
        late.add_odometry(t, pose)
    result = late.update_pose(z_stamp, z, CAMERA_COV)
    assert result.status == ACCEPTED
    np.testing.assert_allclose(late.pose, ordered.pose, atol=1e-6)
    np.testing.assert_allclose(late.covariance, ordered.covariance, atol=1e-9)


def test_yaw_wraps_across_pi():
    ekf = PoseEkf()
    ekf.add_odometry(0.0, np.zeros(3))
    ekf.update_pose(0.0, np.array([1.0, 1.0, math.pi - 0.01]), CAMERA_COV)
    result = ekf.update_pose(0.0, np.array([1.0, 1.0, -math.pi + 0.01]), CAMERA_COV)
    assert result.status == ACCEPTED and result.mahalanobis2 < 1.0
    assert abs(abs(ekf.pose[2]) - math.pi) < 0.011


def test_outlier_is_gated_and_a_persistent_offset_reinitialises():
    ekf, _, truth, fused = drive(6.0, 0.3, 0.0, outliers=(3.0,))
    assert ekf.counts[GATED] == 1
    assert position_errors(truth[-1:], fused[-1:])[0] < 0.03
    # The filter started wrong (first pose 1 m off): consistent poses elsewhere win after N.
    ekf = PoseEkf(EkfConfig(reinit_after_rejections=5))
    ekf.add_odometry(0.0, np.zeros(3))
    assert ekf.update_pose(0.0, np.array([1.0, 0.0, 0.0]), CAMERA_COV).status == INITIALISED
    statuses = []
    for i in range(1, 7):
        ekf.add_odometry(0.1 * i, np.zeros(3))
        statuses.append(ekf.update_pose(0.1 * i, np.zeros(3), CAMERA_COV).status)
    assert statuses[:4] == [GATED] * 4 and statuses[4] == REINITIALISED and statuses[5] == ACCEPTED
    assert np.allclose(ekf.pose[:2], 0.0, atol=0.02)


def test_map_to_odom_composes_to_the_fused_pose():
    ekf, _, _, _ = drive(5.0, 0.3, 0.3, start=(1.0, 2.0, 1.0))
    correction = ekf.map_to_odom()
    np.testing.assert_allclose(compose(correction, ekf.odom_pose), ekf.pose, atol=1e-9)
    # The odometry started at its own origin, so the correction is about the start pose.
    assert np.hypot(correction[0] - 1.0, correction[1] - 2.0) < 0.1


def test_bad_inputs_are_refused_and_old_poses_dropped():
    ekf = PoseEkf(EkfConfig(history_seconds=1.0))
    assert not ekf.add_odometry(0.0, [float('nan'), 0.0, 0.0])
    for i in range(200):
        ekf.add_odometry(0.02 * i, np.zeros(3))
    assert not ekf.add_odometry(1.0, np.zeros(3))  # out of order
    assert ekf.update_pose(3.9, [np.nan, 0.0, 0.0]).status == INVALID
    assert ekf.update_pose(1.0, [0.0, 0.0, 0.0]).status == TOO_OLD
    assert ekf.update_pose(3.9, [0.0, 0.0, 0.0], np.full((3, 3), np.nan)).status == INITIALISED
    # An odometry jump (driver restart) is not applied as motion.
    ekf.add_odometry(4.0, np.array([5.0, 0.0, 0.0]))
    assert np.allclose(ekf.pose, 0.0) and ekf.counts['odom_resets'] == 1


def test_pose_covariance_block():
    cov = np.arange(36.0).reshape(6, 6)
    np.testing.assert_array_equal(pose_covariance_3x3(cov.ravel()),
                                  [[0, 1, 5], [6, 7, 11], [30, 31, 35]])
