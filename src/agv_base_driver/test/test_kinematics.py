"""Diff-drive kinematics, limits and odometry against closed-form ground truth."""
import math

import numpy as np
import pytest

from agv_base_driver.kinematics import (CommandShaper, DiffDriveGeometry, SpeedLimiter,
                                        WheelOdometry, saturate_wheel_speeds, tick_delta,
                                        twist_to_wheel_speeds, wheel_speeds_to_twist)

GEOMETRY = DiffDriveGeometry(wheel_radius=0.075, track_width=0.40, ticks_per_rev=4096)


def test_twist_wheel_round_trip_and_known_values():
    left, right = twist_to_wheel_speeds(0.3, 0.0, GEOMETRY)
    assert left == pytest.approx(4.0) and right == pytest.approx(4.0)
    left, right = twist_to_wheel_speeds(0.0, 1.0, GEOMETRY)  # spin in place CCW: right forward
    assert right == pytest.approx(0.2 / 0.075) and left == pytest.approx(-0.2 / 0.075)
    v = np.linspace(-1, 1, 7)
    w = np.linspace(2, -2, 7)
    back = wheel_speeds_to_twist(*twist_to_wheel_speeds(v, w, GEOMETRY), GEOMETRY)
    np.testing.assert_allclose(back, (v, w), atol=1e-12)


def test_wheel_saturation_keeps_curvature():
    left, right = saturate_wheel_speeds(30.0, 15.0, 10.0)
    assert (left, right) == pytest.approx((10.0, 5.0))
    assert saturate_wheel_speeds(3.0, -2.0, 10.0) == (3.0, -2.0)


def test_speed_limiter_velocity_and_acceleration():
    limiter = SpeedLimiter(max_velocity=1.0, max_acceleration=2.0)
    assert limiter.limit(5.0, 0.0, 0.1) == pytest.approx(0.2)
    assert limiter.limit(5.0, 0.95, 0.1) == pytest.approx(1.0)
    assert limiter.limit(-5.0, 0.0, 0.1) == pytest.approx(-0.2)


def test_shaper_ramps_then_holds_and_stops_at_once():
    shaper = CommandShaper(GEOMETRY, 1.0, 2.0, 1.0, 3.0, 20.0)
    speeds = [shaper.step(0.5, 0.0, 0.05) for _ in range(20)]
    v = [wheel_speeds_to_twist(left, right, GEOMETRY)[0] for left, right in speeds]
    np.testing.assert_allclose(v[:10], 0.05 * np.arange(1, 11), atol=1e-9)  # 1 m/s^2 ramp
    assert v[-1] == pytest.approx(0.5)
    assert shaper.stop() == (0.0, 0.0) and shaper.v == 0.0
    assert shaper.step(float('nan'), 0.0, 0.05) == (0.0, 0.0)


def test_tick_delta_wraps_int32():
    assert tick_delta(-2 ** 31 + 5, 2 ** 31 - 5) == 10
    assert tick_delta(2 ** 31 - 5, -2 ** 31 + 5) == -10
    assert tick_delta(100, 40) == 60


def test_odometry_circle_matches_closed_form():
    odom = WheelOdometry(GEOMETRY, wheel_variance_per_meter=1e-4, speed_variance=1e-4)
    v, w, dt, steps = 0.4, 0.5, 0.02, 500
    left, right = twist_to_wheel_speeds(v, w, GEOMETRY)
    for _ in range(steps):
        odom.update_distances(left * GEOMETRY.wheel_radius * dt,
                              right * GEOMETRY.wheel_radius * dt)
    t = dt * steps
    yaw = w * t
    assert odom.x == pytest.approx(v / w * math.sin(yaw), abs=1e-9)
    assert odom.y == pytest.approx(v / w * (1 - math.cos(yaw)), abs=1e-9)
    assert math.cos(odom.yaw - yaw) == pytest.approx(1.0)
    assert odom.distance == pytest.approx(v * t)


def test_odometry_covariance_grows_and_is_symmetric_positive():
    odom = WheelOdometry(GEOMETRY, wheel_variance_per_meter=1e-3, speed_variance=1e-4)
    previous = 0.0
    for _ in range(100):
        odom.update_distances(0.01, 0.012)
        trace = np.trace(odom.covariance)
        assert trace > previous
        previous = trace
    cov6 = odom.pose_covariance_6x6()
    np.testing.assert_allclose(cov6, cov6.T, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(cov6) > -1e-15)
    assert cov6[5, 5] == odom.covariance[2, 2] and cov6[0, 5] == odom.covariance[0, 2]


def test_straight_line_covariance_lateral_grows_faster_than_along_track():
    # Yaw uncertainty turns into lateral error: the classic banana-shaped odometry ellipse.
    odom = WheelOdometry(GEOMETRY, wheel_variance_per_meter=1e-3, speed_variance=1e-4)
    for _ in range(200):
        odom.update_distances(0.01, 0.01)
    assert odom.covariance[1, 1] > odom.covariance[0, 0]
