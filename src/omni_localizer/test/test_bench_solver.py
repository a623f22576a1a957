"""
Solver cost (target: <= 50 us per pose). Results are asserted for correctness, never for time.

pytest-benchmark prints the table (group pose_solver): the node's one-frame scalar path
(observe_frame + solve_frame), the same frame through the numpy batch path, and a batch of 1000.
"""
import numpy as np
import pytest

from omni_localizer.beacon_observations import (FrameObservations, ScalarLens, observe_frame,
                                                observe_pixels)
from omni_localizer.pose_solver import PoseSolver
from synthetic import LENS_HEIGHT, PAPER_BEACONS, isotropic_cov, lens_model, render_pixels


def _poses(count, seed=7):
    rng = np.random.default_rng(seed)
    return np.stack([rng.uniform(-1.5, 3.0, count), rng.uniform(-3.0, 3.0, count),
                     rng.uniform(-np.pi, np.pi, count)], axis=-1)


@pytest.fixture(scope='module')
def setup():
    model = lens_model()
    poses = _poses(1000)
    poses[np.abs(poses[:, 1]) < 0.1, 1] = 0.5
    pixels = render_pixels(model, poses) + np.random.default_rng(1).normal(0, 0.3, (1000, 2, 2))
    cov = isotropic_cov(1000, 2, 0.3)
    return model, PoseSolver(PAPER_BEACONS, LENS_HEIGHT), poses, pixels, cov


@pytest.mark.benchmark(group='pose_solver')
def test_bench_single_pose_from_angles(benchmark, setup):
    """One frame, angles already computed: the scalar solve_frame."""
    model, solver, poses, pixels, cov = setup
    obs = FrameObservations.from_batch(observe_pixels(model, pixels[:1], cov[:1]))
    result = benchmark(solver.solve_frame, obs)
    assert result.ok and np.hypot(result.x - poses[0, 0], result.y - poses[0, 1]) < 0.05


@pytest.mark.benchmark(group='pose_solver')
def test_bench_single_frame_pixels_to_angles(benchmark, setup):
    """Observe one frame: pixel -> (omega, alpha) + covariance (10 warm-started scalar Newtons)."""
    model, solver, poses, pixels, cov = setup
    lens = ScalarLens.for_model(model)
    obs = benchmark(observe_frame, model, pixels[0], cov[0], None, 0.1, lens)
    assert all(obs.valid)


@pytest.mark.benchmark(group='pose_solver')
def test_bench_single_pose_from_pixels(benchmark, setup):
    """One frame from pixels, as the localizer node does it: observe_frame + solve_frame."""
    model, solver, poses, pixels, cov = setup
    lens = ScalarLens.for_model(model)
    result = benchmark(solver.solve_pixels_frame, model, pixels[0], cov[0], None, 0.0, lens)
    assert result.ok and np.hypot(result.x - poses[0, 0], result.y - poses[0, 1]) < 0.05


@pytest.mark.benchmark(group='pose_solver')
def test_bench_single_pose_from_pixels_through_numpy_batch(benchmark, setup):
    """The same frame through the vectorised path (P = 1): what the node did before."""
    model, solver, poses, pixels, cov = setup
    batch = benchmark(solver.solve_pixels, model, pixels[:1], cov[:1])
    assert batch.ok[0]


@pytest.mark.benchmark(group='pose_solver')
def test_bench_batch_of_1000_poses_from_pixels(benchmark, setup):
    """Offline evaluation path: divide the time by 1000 for the per-pose cost."""
    model, solver, poses, pixels, cov = setup
    batch = benchmark(solver.solve_pixels, model, pixels, cov)
    assert batch.ok.mean() > 0.99
    error = np.hypot(batch.x - poses[:, 0], batch.y - poses[:, 1])[batch.ok]
    assert np.median(error) < 0.02
