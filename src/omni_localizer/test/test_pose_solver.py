import math

import numpy as np
import pytest

from omni_localizer import pose_solver as ps
from omni_common.angles import wrap_angle
from omni_localizer.beacon_observations import observe_pixels
from synthetic import LENS_HEIGHT, PAPER_BEACONS, isotropic_cov, lens_model, render_pixels

# The paper's Table 1 and 2 actual poses (x m, y m, heading deg).
PAPER_POSES = np.array([
    (1.31, 1.35, 45), (2.00, 1.88, 68), (2.46, 2.67, 74), (2.34, 2.93, 144),
    (1.35, 3.45, 162), (0.66, 3.00, 271), (0.00, 1.94, 135), (-0.92, 1.33, 137),
    (2.12, 1.06, 166), (2.05, 1.21, 168), (1.53, 1.58, 173), (1.07, 1.75, 176),
    (0.52, 1.93, 179), (0.06, 1.73, 188), (-0.32, 0.51, 211), (-0.78, 1.22, 218)], dtype=float)


def paper_poses_rad():
    poses = PAPER_POSES.copy()
    poses[:, 2] = wrap_angle(np.radians(poses[:, 2]))
    return poses


def grid_poses(seed=0, count=400):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-2.5, 4.0, count)
    y = rng.choice([-1.0, 1.0], count) * rng.uniform(0.15, 3.5, count)
    yaw = rng.uniform(-math.pi, math.pi, count)
    # wrap-around headings near +-180 deg
    yaw[:8] = [math.pi - 1e-6, -math.pi + 1e-6, math.pi, -math.pi, math.radians(179.9),
               math.radians(-179.9), 0.0, 1e-9]
    return np.stack([x, y, yaw], axis=-1)


def solve_exact(poses, beacons=PAPER_BEACONS, sigma=0.3, config=None):
    model = lens_model()
    pixels = render_pixels(model, poses, beacons)
    solver = ps.PoseSolver(beacons, LENS_HEIGHT, config)
    return solver.solve_pixels(model, pixels, isotropic_cov(len(poses), len(beacons), sigma))


def assert_poses_match(batch, poses, tol_position=1e-7, tol_yaw=1e-7):
    assert np.all(batch.ok), [ps.REASONS[r] for r in batch.reason[~batch.ok]]
    np.testing.assert_allclose(batch.x, poses[:, 0], atol=tol_position)
    np.testing.assert_allclose(batch.y, poses[:, 1], atol=tol_position)
    assert np.max(np.abs(wrap_angle(batch.yaw - poses[:, 2]))) < tol_yaw


def test_exact_paper_table_poses_from_exact_pixels():
    poses = paper_poses_rad()
    assert_poses_match(solve_exact(poses), poses)


def test_exact_poses_both_half_planes_and_wrapping_headings():
    poses = grid_poses()
    assert (poses[:, 1] < 0).sum() > 100 and (poses[:, 1] > 0).sum() > 100
    assert_poses_match(solve_exact(poses), poses)


def test_mirror_image_trajectory_localizes_as_well():
    poses = paper_poses_rad()
    mirrored = poses * [1.0, -1.0, -1.0]   # reflect in the AB line: y -> -y, yaw -> -yaw
    beacons = PAPER_BEACONS.copy()
    result = solve_exact(mirrored, beacons)
    assert_poses_match(result, mirrored)
    assert np.all(result.y < 0)
    # the covariances of mirror poses are mirror images too
    reference = solve_exact(poses, beacons)
    flip = np.diag([1.0, -1.0, -1.0])
    np.testing.assert_allclose(flip @ result.cov @ flip, reference.cov, rtol=5e-3, atol=1e-12)


def test_single_frame_api_matches_batch():
    model = lens_model()
    solver = ps.PoseSolver(PAPER_BEACONS, LENS_HEIGHT)
    pose = np.array([[0.8, -1.2, 2.5]])
    pixels = render_pixels(model, pose)[0]
    obs = observe_pixels(model, pixels, isotropic_cov(1, 2, 0.5)[0])
    result = solver.solve(obs)
    assert result.ok and result.reason_key == 'ok' and result.message == 'ok'
    assert abs(result.x - 0.8) < 1e-8 and abs(result.y + 1.2) < 1e-8
    assert abs(result.yaw - 2.5) < 1e-8
    assert result.cov.shape == (3, 3) and result.dof == 1


def test_three_beacons_at_arbitrary_heights():
    beacons = np.array([[0.0, 0.0, 2.43], [1.67, 0.0, 2.46], [0.5, 2.2, 2.9]])
    poses = grid_poses(seed=3, count=200)
    result = solve_exact(poses, beacons)
    assert_poses_match(result, poses)
    assert np.all(result.dof == 3)
    # with a beacon missing per frame, the remaining two still solve
    model = lens_model()
    valid = np.ones((len(poses), 3), dtype=bool)
    valid[np.arange(len(poses)), np.arange(len(poses)) % 3] = False
    partial = ps.PoseSolver(beacons, LENS_HEIGHT).solve_pixels(
        model, render_pixels(model, poses, beacons), isotropic_cov(len(poses), 3, 0.3), valid)
    assert_poses_match(partial, poses, 1e-6, 1e-6)
    assert np.array_equal(partial.used, valid)


def test_robot_on_the_ab_line_is_solved_from_bearings():
    poses = np.array([[0.8, 0.0, 0.3], [3.0, 0.0, -2.0], [-1.5, 0.0, 1.0], [0.4, 1e-4, 3.0]])
    assert_poses_match(solve_exact(poses), poses, 1e-6, 1e-6)


def test_covariance_scales_with_pixel_sigma_and_matches_monte_carlo():
    model = lens_model()
    solver = ps.PoseSolver(PAPER_BEACONS, LENS_HEIGHT)
    poses = paper_poses_rad()[[0, 6, 14]]
    pixels = render_pixels(model, poses)
    small = solver.solve_pixels(model, pixels, isotropic_cov(3, 2, 0.25))
    large = solver.solve_pixels(model, pixels, isotropic_cov(3, 2, 1.0))
    np.testing.assert_allclose(large.cov, 16.0 * small.cov, rtol=1e-6)
    for cov in small.cov:
        assert np.all(np.linalg.eigvalsh(cov) > 0)
        np.testing.assert_allclose(cov, cov.T)

    rng = np.random.default_rng(42)
    samples = 4000
    sigma = 1.0
    for index in range(3):
        noisy = pixels[index][None] + rng.normal(0.0, sigma, (samples, 2, 2))
        batch = solver.solve_pixels(model, noisy, isotropic_cov(samples, 2, sigma))
        assert batch.ok.mean() > 0.99
        errors = np.stack([batch.x - poses[index, 0], batch.y - poses[index, 1],
                           wrap_angle(batch.yaw - poses[index, 2])], axis=-1)[batch.ok]
        empirical = np.cov(errors.T)
        predicted = large.cov[index]
        # standard deviations within 10 %, correlations within 0.06
        np.testing.assert_allclose(np.sqrt(np.diag(empirical)),
                                   np.sqrt(np.diag(predicted)), rtol=0.1)
        d_e, d_p = np.sqrt(np.diag(empirical)), np.sqrt(np.diag(predicted))
        np.testing.assert_allclose(empirical / np.outer(d_e, d_e), predicted / np.outer(d_p, d_p),
                                   atol=0.06)
        assert np.all(np.abs(errors.mean(axis=0)) < 4 * d_p / math.sqrt(samples) + 2e-4)


def test_missing_and_nan_inputs_are_rejected():
    model = lens_model()
    solver = ps.PoseSolver(PAPER_BEACONS, LENS_HEIGHT)
    pixels = render_pixels(model, paper_poses_rad()[:4])
    cov = isotropic_cov(4, 2, 0.3)
    pixels[0, 1] = np.nan
    cov[1, 0, 0, 0] = np.inf
    cov[2, 1] = [[1.0, 2.0], [2.0, 1.0]]       # not positive definite
    valid = np.ones((4, 2), dtype=bool)
    valid[3, 0] = False
    batch = solver.solve_pixels(model, pixels, cov, valid)
    assert not np.any(batch.ok)
    assert np.all(batch.reason == ps.TOO_FEW_BEACONS)
    assert np.all(np.isnan(batch.x)) and np.all(np.isnan(batch.cov))


def test_ranges_that_cannot_intersect_are_rejected():
    model = lens_model()
    solver = ps.PoseSolver(PAPER_BEACONS, LENS_HEIGHT)
    pose = np.array([[0.8, 0.5, 0.0]])
    pixels = render_pixels(model, pose)
    # push both beacons toward the image centre: both ranges shrink far below the spacing
    centre = np.array([model.cx, model.cy])
    pixels = centre + 0.2 * (pixels - centre)
    batch = solver.solve_pixels(model, pixels, isotropic_cov(1, 2, 0.3))
    assert batch.reason[0] == ps.RANGES_DO_NOT_INTERSECT and not batch.ok[0]


def test_inconsistent_bearings_are_rejected():
    model = lens_model()
    solver = ps.PoseSolver(PAPER_BEACONS, LENS_HEIGHT)
    pose = np.array([[1.0, 1.5, 0.4]])
    pixels = render_pixels(model, pose)
    centre = np.array([model.cx, model.cy])
    # rotate beacon B's pixel 15 degrees about the centre: ranges fine, bearings disagree
    angle = math.radians(15)
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    pixels[0, 1] = centre + rot @ (pixels[0, 1] - centre)
    batch = solver.solve_pixels(model, pixels, isotropic_cov(1, 2, 0.5))
    assert batch.reason[0] == ps.INCONSISTENT
    # the same input passes when the chi-square gate is disabled
    loose = ps.PoseSolver(PAPER_BEACONS, LENS_HEIGHT,
                          ps.SolverConfig(consistency_p_value=0.0, max_iterations=50))
    assert loose.solve_pixels(model, pixels, isotropic_cov(1, 2, 0.5)).ok[0]


def test_beacon_at_the_zenith_loses_only_its_bearing():
    # robot right under beacon A: A's azimuth is meaningless, range 0 and B still fix the pose
    poses = np.array([[0.0, 0.0, 0.7], [0.005, -0.004, -2.0]])
    result = solve_exact(poses)
    assert np.all(result.zenith[:, 0]) and not np.any(result.zenith[:, 1])
    assert_poses_match(result, poses, 1e-6, 1e-6)


def test_beacon_near_the_horizon_loses_its_range():
    # far away, both beacons low on the horizon: ranges unusable -> rejected, not a wild pose
    cfg = ps.SolverConfig(max_incidence_deg=60.0)
    result = solve_exact(np.array([[-6.0, 0.5, 0.0]]), config=cfg)
    assert np.all(result.horizon[0]) and result.reason[0] == ps.TOO_FEW_BEACONS
    # one beacon past the limit: only bearings of both plus one range -> underdetermined/uncertain
    # or solved, but never silently wrong
    result = solve_exact(np.array([[-2.0, 0.2, 0.0]]), config=ps.SolverConfig(
        max_incidence_deg=55.0))
    assert result.horizon[0].tolist() == [False, True]
    if result.ok[0]:
        assert abs(result.x[0] + 2.0) < 1e-6 and abs(result.y[0] - 0.2) < 1e-6
    else:
        assert result.reason[0] in (ps.TOO_FEW_BEACONS, ps.UNDERDETERMINED, ps.UNCERTAIN)


def test_uncertainty_gate_rejects_noisy_far_poses():
    # at sigma 2 px the position std is about 2.4 cm at (1, 1) and 38 cm at (5, 5)
    cfg = ps.SolverConfig(max_position_std=0.05)
    result = solve_exact(np.array([[1.0, 1.0, 0.0], [5.0, 5.0, 0.0]]), sigma=2.0, config=cfg)
    assert result.ok[0] and result.reason[1] == ps.UNCERTAIN
    assert not result.ok[1] and np.isnan(result.x[1])


def test_bad_maps_and_configs_are_refused():
    with pytest.raises(ValueError, match='N >= 2'):
        ps.PoseSolver([[0, 0, 2.4]], 0.88)
    with pytest.raises(ValueError, match='above the lens'):
        ps.PoseSolver([[0, 0, 2.4], [1, 0, 0.5]], 0.88)
    with pytest.raises(ValueError, match='same floor point'):
        ps.PoseSolver([[0, 0, 2.4], [0, 0, 2.6]], 0.88)
    with pytest.raises(ValueError, match='finite'):
        ps.PoseSolver([[0, 0, 2.4], [1, np.nan, 2.6]], 0.88)
    with pytest.raises(ValueError):
        ps.SolverConfig(min_incidence_deg=60.0, max_incidence_deg=30.0)
    solver = ps.PoseSolver(PAPER_BEACONS, LENS_HEIGHT)
    with pytest.raises(ValueError, match='3 beacons'):
        model = lens_model()
        solver.solve_pixels(model, np.zeros((1, 3, 2)), isotropic_cov(1, 3, 1.0))


def test_predict_angles_round_trip():
    solver = ps.PoseSolver(PAPER_BEACONS, LENS_HEIGHT)
    poses = grid_poses(seed=5, count=50)
    omega, alpha = solver.predict_angles(poses[:, 0], poses[:, 1], poses[:, 2])
    from omni_localizer.beacon_observations import BeaconObservations
    cov = np.broadcast_to(np.eye(2) * 1e-6, omega.shape + (2, 2))
    batch = solver.solve_batch(BeaconObservations(omega, alpha, cov, np.ones(omega.shape, bool)))
    assert_poses_match(batch, poses, 1e-8, 1e-8)


def test_singular_information_in_one_frame_does_not_fail_the_batch():
    from omni_localizer.beacon_observations import BeaconObservations
    solver = ps.PoseSolver(PAPER_BEACONS, LENS_HEIGHT)
    poses = paper_poses_rad()[:3]
    omega, alpha = solver.predict_angles(poses[:, 0], poses[:, 1], poses[:, 2])
    cov = np.broadcast_to(np.eye(2) * 1e-6, omega.shape + (2, 2)).copy()
    cov[1] = np.eye(2) * 1e300            # frame 1: practically no information at all
    batch = solver.solve_batch(BeaconObservations(omega, alpha, cov, np.ones(omega.shape, bool)))
    assert batch.ok.tolist() == [True, False, True]
    assert batch.reason[1] in (ps.UNDERDETERMINED, ps.UNCERTAIN)


def test_a_lens_off_base_link_gives_base_link_poses_and_the_lever_arms_covariance():
    model = lens_model()
    offset = np.array([0.06, -0.04])
    poses = grid_poses(seed=5, count=120)
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    lens_poses = poses + np.stack([c * offset[0] - s * offset[1],
                                   s * offset[0] + c * offset[1], np.zeros_like(c)], axis=-1)
    pixels = render_pixels(model, lens_poses)
    cov = isotropic_cov(len(poses), 2, 0.4)
    mounted = ps.PoseSolver(PAPER_BEACONS, LENS_HEIGHT, lens_offset=offset)
    result = mounted.solve_pixels(model, pixels, cov)
    assert_poses_match(result, poses, 1e-6, 1e-6)
    # the lens's covariance carried to base_link through the heading's lever arm
    at_lens = ps.PoseSolver(PAPER_BEACONS, LENS_HEIGHT).solve_pixels(model, pixels, cov)
    assert_poses_match(at_lens, lens_poses, 1e-6, 1e-6)
    for k in range(len(poses)):
        jacobian = np.eye(3)
        jacobian[0, 2] = s[k] * offset[0] + c[k] * offset[1]
        jacobian[1, 2] = -c[k] * offset[0] + s[k] * offset[1]
        np.testing.assert_allclose(result.cov[k], jacobian @ at_lens.cov[k] @ jacobian.T,
                                   rtol=1e-6, atol=1e-14)
    # predict_angles sees the beacons from the lens too
    omega, alpha = mounted.predict_angles(poses[:, 0], poses[:, 1], poses[:, 2])
    exact = observe_pixels(model, pixels, cov)
    np.testing.assert_allclose(omega, exact.omega, atol=1e-9)
    np.testing.assert_allclose(wrap_angle(alpha - exact.alpha), 0.0, atol=1e-9)
    # the single-frame path agrees
    single = mounted.solve_pixels_frame(model, pixels[3], cov[3])
    assert single.ok and abs(single.x - poses[3, 0]) < 1e-6 and abs(single.y - poses[3, 1]) < 1e-6
    with pytest.raises(ValueError, match='lens_offset'):
        ps.PoseSolver(PAPER_BEACONS, LENS_HEIGHT, lens_offset=(float('nan'), 0.0))
