"""Integrity monitor: map, motion and confirmation tests on exact synthetic measurements."""
import math

import numpy as np

from omni_localizer.integrity import (MAP, MOTION, OK, UNCONFIRMED, IntegrityConfig,
                                      IntegrityMonitor)
from omni_localizer.pose_solver import PoseSolver

BEACONS = np.array([[0.0, 0.0, 2.43], [1.67, 0.0, 2.46]])
LENS_HEIGHT = 0.88
SIGMA = 1e-3          # rad, per angle
COV = np.eye(3) * 1e-6


def _measure(x, y, yaw):
    omega, alpha = PoseSolver(BEACONS, LENS_HEIGHT).predict_angles(x, y, yaw)
    return omega[0], alpha[0], np.tile(np.eye(2) * SIGMA ** 2, (2, 1, 1))


def _check(monitor, t, pose, omega=None):
    measured_omega, alpha, cov = _measure(*pose)
    omega = measured_omega if omega is None else omega
    return monitor.check(t, pose, COV, omega, alpha, cov, np.array([True, True]))


def test_first_pose_waits_for_confirmation_then_poses_pass():
    monitor = IntegrityMonitor(BEACONS, LENS_HEIGHT)
    assert _check(monitor, 0.0, (1.0, 1.0, 0.3)) == UNCONFIRMED
    assert _check(monitor, 0.1, (1.05, 1.0, 0.35)) == OK
    assert _check(monitor, 0.2, (1.10, 1.0, 0.40)) == OK
    assert monitor.rejected[UNCONFIRMED] == 1 and monitor.accepted == 2


def test_spacing_inconsistent_with_the_map_is_rejected():
    monitor = IntegrityMonitor(BEACONS, LENS_HEIGHT)
    omega, _, _ = _measure(1.0, 1.0, 0.3)
    # beacon A's elevation off by 20 sigma: the implied spacing no longer matches the map
    assert _check(monitor, 0.0, (1.0, 1.0, 0.3), omega + np.array([20 * SIGMA, 0.0])) == MAP
    assert monitor.spacing_chi2(*_measure(1.0, 1.0, 0.3), np.array([True, True])) < 1e-9


def test_the_spacing_test_counts_the_errors_the_beacons_share():
    """
    Both elevations off by one shared error (a lens model's).

    Sampled, the spacing chi-square averages 1 (its degree of freedom) when the shared part is
    given, and is misjudged when the errors are taken as independent.
    """
    monitor = IntegrityMonitor(BEACONS, LENS_HEIGHT)
    omega, alpha, _ = _measure(1.0, 1.0, 0.3)
    own, common = 0.2 * SIGMA, SIGMA
    cov = np.tile(np.diag([own ** 2 + common ** 2, own ** 2]), (2, 1, 1))
    cross = {(0, 1): np.diag([common ** 2, 0.0])}
    rng = np.random.default_rng(4)
    used = np.array([True, True])
    joint, alone = [], []
    for _ in range(4000):
        shared = rng.normal(0.0, common)
        noisy = omega + shared + rng.normal(0.0, own, 2)
        tilted = alpha + rng.normal(0.0, own, 2)
        joint.append(monitor.spacing_chi2(noisy, tilted, cov, used, cross))
        alone.append(monitor.spacing_chi2(noisy, tilted, cov, used))
    assert abs(np.mean(joint) - 1.0) < 0.1
    assert abs(np.mean(alone) - 1.0) > 0.3


def test_jump_beyond_the_robot_motion_is_rejected_and_a_new_track_reanchors():
    config = IntegrityConfig(max_speed=2.0, max_yaw_rate=6.0)
    monitor = IntegrityMonitor(BEACONS, LENS_HEIGHT, config)
    for i in range(3):
        _check(monitor, 0.1 * i, (1.0 + 0.1 * i, 1.0, 0.0))
    # 0.5 m in 0.1 s at 2 m/s is impossible; so is a 1 rad turn
    assert _check(monitor, 0.3, (1.7, 1.0, 0.0)) == MOTION
    assert _check(monitor, 0.3, (1.3, 1.0, 1.0)) == MOTION
    # three mutually consistent poses away from the anchor: the anchor was the outlier
    assert _check(monitor, 0.4, (2.0, 1.5, 0.0)) == MOTION
    assert _check(monitor, 0.5, (2.05, 1.5, 0.0)) == MOTION
    assert _check(monitor, 0.6, (2.1, 1.5, 0.0)) == OK
    assert monitor.rejected[MOTION] == 4


def test_after_a_gap_the_motion_reference_is_dropped():
    monitor = IntegrityMonitor(BEACONS, LENS_HEIGHT)
    _check(monitor, 0.0, (1.0, 1.0, 0.0))
    assert _check(monitor, 0.1, (1.0, 1.0, 0.0)) == OK
    assert _check(monitor, 5.0, (2.0, 2.0, math.pi / 2)) == UNCONFIRMED
    assert _check(monitor, 5.1, (2.0, 2.0, math.pi / 2)) == OK
