"""
Benchmarks of the navigation cores against the node budgets.

One EKF odometry step, a late pose re-applied over 0.15 s of history, one follower step (the
node budgets: 50 Hz odometry, 10 Hz poses, 20 Hz control).
"""
import numpy as np
import pytest

from omni_navigation.ekf import PoseEkf
from omni_navigation.path_following import FollowerConfig, PathFollower

COV = np.diag([4e-4, 4e-4, 7e-4])


def filled_filter():
    ekf = PoseEkf()
    for i in range(100):
        ekf.add_odometry(0.02 * i, np.array([0.006 * i, 0.0, 0.0]))
    ekf.update_pose(1.0, np.array([0.3, 0.0, 0.0]), COV)
    return ekf


@pytest.mark.benchmark(group='navigation')
def test_bench_ekf_odometry_step(benchmark):
    ekf = filled_filter()
    state = {'i': 100}

    def step():
        state['i'] += 1
        ekf.add_odometry(0.02 * state['i'], np.array([0.006 * state['i'], 0.0, 0.0]))
    benchmark(step)
    assert ekf.initialised


@pytest.mark.benchmark(group='navigation')
def test_bench_ekf_late_pose_update(benchmark):
    ekf = filled_filter()
    t = {'stamp': 1.83}  # 0.15 s before the newest odometry (1.98 s)

    def update():
        t['stamp'] += 1e-4  # a fresh stamp each round: insert, update, re-apply ~8 increments
        return ekf.update_pose(t['stamp'], np.array([0.006 * 91.5, 0.0, 0.0]), COV)
    result = benchmark(update)
    assert result.accepted


@pytest.mark.benchmark(group='navigation')
def test_bench_follower_step(benchmark):
    follower = PathFollower(FollowerConfig())
    follower.set_path(np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.5], [0.0, 1.5], [0.0, 0.0]]))
    command = benchmark(follower.step, np.array([0.5, 0.01, 0.0]), 1.0)
    assert command.v >= 0.0
