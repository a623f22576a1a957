"""
The one-frame scalar path (observe_frame + PoseSolver.solve_frame) gives the batch's results.

Same reasons, poses and covariances to 1e-9, on valid and on degenerate inputs.
"""
import math

import numpy as np
import pytest

from omni_calib.fisheye_model import FisheyeModel
from omni_common.angles import wrap_angle
from omni_localizer import pose_solver as ps
from omni_localizer.beacon_observations import (BeaconObservations, FrameObservations, ScalarLens,
                                                observe_frame, observe_pixels)
from synthetic import LENS_HEIGHT, PAPER_BEACONS, isotropic_cov, lens_model, render_pixels

THREE_BEACONS = np.array([[0.0, 0.0, 2.43], [1.67, 0.0, 2.46], [0.5, 2.2, 2.9]])


def _random_frames(beacons, count, seed):
    """
    Make pixels, covariances and valid flags of ``count`` frames, a third broken on purpose.

    Broken as: NaN, missing, non-positive-definite covariance, beacons overhead or on the horizon,
    shrunk or rotated pixels (ranges that miss, bearings that disagree), huge noise.
    """
    rng = np.random.default_rng(seed)
    model = lens_model()
    poses = np.stack([rng.uniform(-3.0, 4.5, count),
                      rng.choice([-1.0, 1.0], count) * rng.uniform(0.0, 4.0, count),
                      rng.uniform(-math.pi, math.pi, count)], axis=-1)
    # overhead
    poses[:10, :2] = beacons[rng.integers(0, len(beacons), 10), :2] + rng.normal(0, 0.01, (10, 2))
    # horizon
    poses[10:14, :2] = [[-9.0, 0.5], [9.0, -3.0], [0.8, 9.0], [-7.0, -7.0]]
    pixels = render_pixels(model, poses, beacons) + rng.normal(0.0, 0.3, (count, len(beacons), 2))
    sigma = rng.uniform(0.05, 1.5, (count, len(beacons)))
    cov = np.eye(2) * (sigma ** 2)[..., None, None]
    cov[..., 0, 1] = cov[..., 1, 0] = 0.3 * sigma ** 2 * rng.uniform(-1, 1, (count, len(beacons)))
    valid = rng.uniform(size=(count, len(beacons))) > 0.08
    centre = np.array([model.cx, model.cy])
    broken = rng.integers(0, 7, count)
    for index in np.flatnonzero(rng.uniform(size=count) < 0.35):
        beacon = rng.integers(len(beacons))
        kind = broken[index]
        if kind == 0:
            pixels[index, beacon, rng.integers(2)] = np.nan
        elif kind == 1:
            cov[index, beacon] = [[1.0, 2.0], [2.0, 1.0]]
        elif kind == 2:
            cov[index, beacon, 0, 0] = np.inf
        elif kind == 3:
            pixels[index] = centre + 0.2 * (pixels[index] - centre)
        elif kind == 4:
            angle = math.radians(rng.uniform(5, 40))
            rot = np.array([[math.cos(angle), -math.sin(angle)],
                            [math.sin(angle), math.cos(angle)]])
            pixels[index, beacon] = centre + rot @ (pixels[index, beacon] - centre)
        elif kind == 5:
            cov[index] *= 1e4
        else:
            pixels[index, beacon] = centre + rng.normal(0, 0.02, 2)
    return model, pixels, cov, valid


def _assert_same(single, batch, index, tolerance=1e-9):
    reference = batch.frame(index)
    assert single.reason == reference.reason, (index, single.message, reference.message)
    assert single.ok == reference.ok and single.dof == reference.dof
    np.testing.assert_array_equal(single.used, reference.used)
    np.testing.assert_array_equal(single.zenith, reference.zenith)
    np.testing.assert_array_equal(single.horizon, reference.horizon)
    if not reference.ok:
        assert math.isnan(single.x) and np.all(np.isnan(single.cov))
        return
    assert abs(single.x - reference.x) < tolerance and abs(single.y - reference.y) < tolerance
    assert abs(wrap_angle(single.yaw - reference.yaw)) < tolerance
    scale = np.max(np.abs(reference.cov))
    np.testing.assert_allclose(single.cov, reference.cov, rtol=0, atol=tolerance * scale)
    assert abs(single.chi2 - reference.chi2) <= tolerance * max(1.0, reference.chi2)


@pytest.mark.parametrize('beacons,seed',
                         [(PAPER_BEACONS, 0), (PAPER_BEACONS, 1), (THREE_BEACONS, 2)])
def test_scalar_path_matches_batch_on_random_valid_and_degenerate_frames(beacons, seed):
    model, pixels, cov, valid = _random_frames(beacons, 400, seed)
    solver = ps.PoseSolver(beacons, LENS_HEIGHT, ps.SolverConfig(min_incidence_deg=2.0))
    floor = 0.1
    lens = ScalarLens.for_model(model)
    observations = observe_pixels(model, pixels, cov, valid, floor)
    reasons = set()
    for index in range(len(pixels)):
        # each frame alone through the batch path: its iteration count does not depend on others
        batch = solver.solve_batch(BeaconObservations(
            observations.omega[index:index + 1], observations.alpha[index:index + 1],
            observations.cov[index:index + 1], observations.valid[index:index + 1],
            observations.tangent[index:index + 1], observations.tangent_cov[index:index + 1]))
        frame = observe_frame(model, pixels[index], cov[index], valid[index], floor, lens)
        reference = FrameObservations.from_batch(observations, index)
        assert frame.valid == reference.valid
        for mine, theirs in ((frame.omega, reference.omega), (frame.alpha, reference.alpha)):
            np.testing.assert_allclose(mine, theirs, rtol=0, atol=1e-12)
        ok = np.array(reference.valid)
        if ok.any():
            scale = np.max(np.abs(np.array(reference.cov)[ok]))
            np.testing.assert_allclose(np.array(frame.cov)[ok], np.array(reference.cov)[ok],
                                       rtol=0, atol=1e-9 * scale)
        single = solver.solve_pixels_frame(model, pixels[index], cov[index],
                                           valid[index], floor, lens)
        _assert_same(single, batch, 0)
        reasons.add(single.reason)
    # the random set really covered the degenerate cases, not only good frames
    assert {ps.OK, ps.TOO_FEW_BEACONS, ps.RANGES_DO_NOT_INTERSECT,
            ps.INCONSISTENT} <= reasons, reasons


def test_scalar_path_matches_the_whole_batch_for_good_frames():
    """
    In a batch every frame iterates until the slowest converges.

    Those extra steps (each below convergence_step) move a good frame's linearisation point a
    little: 1e-8 instead of 1e-9.
    """
    model, pixels, cov, valid = _random_frames(PAPER_BEACONS, 200, 5)
    solver = ps.PoseSolver(PAPER_BEACONS, LENS_HEIGHT)
    batch = solver.solve_pixels(model, pixels, cov, valid, 0.1)
    lens = ScalarLens.for_model(model)
    for index in np.flatnonzero(batch.ok):
        single = solver.solve_pixels_frame(model, pixels[index], cov[index],
                                           valid[index], 0.1, lens)
        _assert_same(single, batch, index, tolerance=1e-8)


def test_zenith_tangents_derived_from_angles_when_absent():
    solver = ps.PoseSolver(PAPER_BEACONS, LENS_HEIGHT)
    # (exactly overhead, the first-order tangent covariance is singular: observe_pixels always
    # supplies tangents, so only near-zenith poses are compared here)
    poses = np.array([[0.01, 0.0, 0.7], [0.005, -0.004, -2.0], [1.665, 0.003, 1.0]])
    omega, alpha = solver.predict_angles(poses[:, 0], poses[:, 1], poses[:, 2])
    cov = np.broadcast_to(np.eye(2) * 1e-6, omega.shape + (2, 2)).copy()
    valid = np.ones(omega.shape, bool)
    assert solver.solve_batch(BeaconObservations(omega, alpha, cov, valid)).zenith.any()
    for index in range(len(poses)):
        one = slice(index, index + 1)
        batch = solver.solve_batch(BeaconObservations(omega[one], alpha[one],
                                                      cov[one], valid[one]))
        obs = FrameObservations(omega[index].tolist(), alpha[index].tolist(),
                                [tuple(c) for c in cov[index].reshape(-1, 4).tolist()],
                                [True, True])
        _assert_same(solver.solve_frame(obs), batch, 0)


def test_pathological_numbers_fall_back_to_numpy_semantics():
    solver = ps.PoseSolver(PAPER_BEACONS, LENS_HEIGHT)
    obs = FrameObservations(omega=[0.7, 0.6], alpha=[1.0, -1.0],
                            cov=[(1e-6, 0.0, 0.0, 1e-6), (1e300, 0.0, 0.0, 1e300)],
                            valid=[True, True])
    result = solver.solve_frame(obs)
    assert not result.ok and np.isnan(result.x)
    with pytest.raises(ValueError, match='the map has 3'):
        ps.PoseSolver(THREE_BEACONS, LENS_HEIGHT).solve_frame(obs)


def test_other_camera_models_use_their_own_pixel_to_ray():
    class ShiftedModel(FisheyeModel):
        def pixel_to_ray(self, pixels):
            return super().pixel_to_ray(np.asarray(pixels, dtype=float) - [1.0, 0.0])

    model = ShiftedModel(**{'f': 236.0, 'cx': 403.7, 'cy': 396.2, 'k': [0.018, -0.0021]})
    assert ScalarLens.for_model(model) is None
    pixels = render_pixels(lens_model(), np.array([[1.0, 1.2, 0.4]]))[0] + [1.0, 0.0]
    frame = observe_frame(model, pixels, isotropic_cov(1, 2, 0.3)[0])
    reference = FrameObservations.from_batch(observe_pixels(model, pixels,
                                                            isotropic_cov(1, 2, 0.3)[0]))
    assert frame.omega == reference.omega and frame.alpha == reference.alpha
    solver = ps.PoseSolver(PAPER_BEACONS, LENS_HEIGHT)
    result = solver.solve_frame(frame)
    assert result.ok and abs(result.x - 1.0) < 1e-8 and abs(result.y - 1.2) < 1e-8
