import math

import numpy as np
import pytest

from omni_navigation.path_following import (PURE_PURSUIT, FollowerConfig, PathError, PathFollower,
                                            Polyline, distance_to_polyline, obstacle_speed_scale)
from simulation import front_range, run_follower

RECTANGLE = np.array([[0.0, 0.6], [2.0, 0.6], [2.0, 2.1], [0.0, 2.1], [0.0, 0.6]])


def sign_changes(values, deadband):
    signs = np.sign(np.where(np.abs(values) < deadband, 0.0, values))
    signs = signs[signs != 0]
    return int(np.count_nonzero(np.diff(signs)))


def test_pid_rectangle_cross_track_and_no_oscillation():
    follower = PathFollower(FollowerConfig())
    follower.set_path(RECTANGLE)
    times, poses, commands = run_follower(follower, (0.0, 0.6, 0.0), 60.0, pose_noise=0.005)
    assert commands[-1].done, 'loop not completed'
    assert np.hypot(*(poses[-1, :2] - RECTANGLE[-1])) < 0.06
    errors = distance_to_polyline(poses, RECTANGLE)
    assert np.sqrt(np.mean(errors ** 2)) < 0.02
    assert errors.max() < 0.05
    speeds = np.array([c.v for c in commands])
    assert speeds.max() <= 0.3 + 1e-9
    # No oscillation: along each straight, the cross-track error settles without ringing.
    segments = np.array([c.segment for c in commands])
    path = Polyline(RECTANGLE)
    cross = np.array([path.project(s, p)[1] for s, p in zip(segments, poses)])
    for segment in range(4):
        on = (segments == segment) & (speeds > 0.2)
        assert sign_changes(cross[on], deadband=0.005) <= 1
    assert times[-1] < 45.0


def test_pid_recovers_from_an_offset_start_without_overshoot():
    follower = PathFollower(FollowerConfig())
    follower.set_path([[0.0, 0.0], [4.0, 0.0]])
    _, poses, commands = run_follower(follower, (0.0, 0.3, 0.0), 30.0)
    assert commands[-1].done
    lateral = poses[:, 1]
    assert lateral.min() > -0.03   # approaches from the left without crossing much
    settled = poses[:, 0] > 2.0
    assert np.abs(lateral[settled]).max() < 0.01


def test_pure_pursuit_completes_the_rectangle():
    follower = PathFollower(FollowerConfig(controller=PURE_PURSUIT, lookahead=0.25))
    follower.set_path(RECTANGLE)
    _, poses, commands = run_follower(follower, (0.0, 0.6, 0.0), 60.0, pose_noise=0.005)
    assert commands[-1].done
    errors = distance_to_polyline(poses, RECTANGLE)
    assert np.sqrt(np.mean(errors ** 2)) < 0.05


def test_obstacle_stops_before_contact_and_run_resumes_when_cleared():
    follower = PathFollower(FollowerConfig())
    follower.set_path([[0.0, 0.0], [3.0, 0.0]])
    obstacle, radius = (1.5, 0.0), 0.1
    clear_at = 12.0
    times, poses, commands = run_follower(follower, (0.0, 0.0, 0.0), 40.0, obstacle=obstacle,
                                          radius=radius, obstacle_active=lambda t: t < clear_at)
    blocked = np.array([c.blocked for c in commands])
    assert blocked.any()
    before = times < clear_at
    # Front of the robot (sensor 0.25 m ahead) never reached the obstacle's surface.
    gaps = np.array([front_range(p, obstacle, radius) for p in poses[before]])
    assert np.nanmin(gaps) > 0.2
    stopped = poses[(times > 9.0) & (times < clear_at)]
    assert np.ptp(stopped[:, 0]) < 0.005  # standing still while blocked
    assert commands[-1].done and times[-1] > clear_at


def test_obstacle_speed_scale():
    assert obstacle_speed_scale(math.inf, 0.3, 0.8) == 1.0
    assert obstacle_speed_scale(-math.inf, 0.3, 0.8) == 0.0
    assert obstacle_speed_scale(0.2, 0.3, 0.8) == 0.0
    assert obstacle_speed_scale(0.55, 0.3, 0.8) == pytest.approx(0.5)
    assert obstacle_speed_scale(float('nan'), 0.3, 0.8) == 1.0


def test_polyline_validation_and_distance():
    with pytest.raises(PathError):
        Polyline([[0.0, 0.0]])
    with pytest.raises(PathError):
        Polyline([[0.0, 0.0], [0.0, 0.0]])
    with pytest.raises(PathError):
        Polyline([[0.0, 0.0], [np.nan, 1.0]])
    with pytest.raises(PathError):
        PathFollower(FollowerConfig(controller='magic'))
    d = distance_to_polyline([[1.0, 0.5], [3.0, 0.0], [-1.0, 0.0]], [[0, 0], [2, 0], [2, 2]])
    np.testing.assert_allclose(d, [0.5, 1.0, 1.0])
