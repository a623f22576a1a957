"""The paper's experiment paths: waypoints hit exactly, smooth, drivable, inside the room."""
import math

import numpy as np
import pytest

from omni_sim.scene import load_scene
from omni_sim.trajectories import EXPERIMENT_1, EXPERIMENT_2, Trajectory, mirrored


@pytest.mark.parametrize('waypoints', [EXPERIMENT_1, EXPERIMENT_2, mirrored(EXPERIMENT_1),
                                       mirrored(EXPERIMENT_2)])
def test_waypoint_frames_are_exactly_at_the_table_poses(waypoints):
    trajectory = Trajectory(waypoints)
    sample = trajectory.sample(trajectory.waypoint_frames * trajectory.dt)
    table = np.asarray(waypoints)
    assert np.allclose(sample.x, table[:, 0], atol=1e-12)
    assert np.allclose(sample.y, table[:, 1], atol=1e-12)
    heading_error = np.angle(np.exp(1j * (sample.yaw - np.radians(table[:, 2]))))
    assert np.max(np.abs(heading_error)) < 1e-12


@pytest.mark.parametrize('waypoints', [EXPERIMENT_1, EXPERIMENT_2, mirrored(EXPERIMENT_1)])
def test_path_is_smooth_slow_and_inside_the_room(waypoints):
    scene = load_scene()
    trajectory = Trajectory(waypoints)
    sample = trajectory.sample(trajectory.frame_times())
    speed = np.hypot(sample.vx, sample.vy)
    assert speed.max() < 0.36
    assert np.abs(sample.yaw_rate).max() < 0.7
    assert speed[0] == 0 and speed[-1] == 0        # starts and stops at rest
    margin = 0.3
    assert scene.x_range[0] + margin < sample.x.min()
    assert sample.x.max() < scene.x_range[1] - margin
    assert scene.y_range[0] + margin < sample.y.min()
    assert sample.y.max() < scene.y_range[1] - margin
    # Velocity is the derivative of position: finite differences agree (C1, no jumps).
    dense = trajectory.sample(np.arange(0, trajectory.duration, 0.01))
    assert np.max(np.abs(np.diff(dense.x) / 0.01 - 0.5 * (dense.vx[1:] + dense.vx[:-1]))) < 1e-3
    assert np.max(np.abs(np.diff(dense.yaw))) < 0.01


def test_mirrored_run_reflects_y_and_heading():
    plain, mirror = Trajectory(EXPERIMENT_1), Trajectory(mirrored(EXPERIMENT_1))
    a, b = plain.sample(plain.frame_times()), mirror.sample(mirror.frame_times())
    assert np.allclose(a.x, b.x) and np.allclose(a.y, -b.y) and np.allclose(a.yaw, -b.yaw)


def test_bad_waypoints_are_rejected():
    with pytest.raises(ValueError):
        Trajectory([(0.0, 0.0, 0.0)])
    with pytest.raises(ValueError):
        Trajectory([(0.0, 0.0, 0.0), (1.0, math.nan, 0.0)])
