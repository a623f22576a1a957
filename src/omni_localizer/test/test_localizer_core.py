"""
The localizer core offline: tracks in by beacon and frame, poses out, against exact geometry.

Exact pixels of the paper's beacons seen from known poses (synthetic.render_pixels through the
nominal lens the parameters declare) go in as the trackers would send them.
"""
import math

import numpy as np
import pytest
from omni_common.params import ParameterError, values_from_parameters
from omni_localizer.localizer_core import LocalizerCore, PARAMETERS
from synthetic import lens_model, render_pixels

POSES = np.array([[0.8, 1.2, 0.3], [1.1, 1.4, -0.4], [0.2, 0.9, 2.0]])
COV = np.eye(2) * 0.04


def core(**given):
    """Build a LocalizerCore from the declared defaults and ``given``, point beacons."""
    given.setdefault('beacon_radii', [0.0])   # the tests give the centres' exact pixels
    return LocalizerCore(values_from_parameters(PARAMETERS, given))


def test_complete_frames_give_the_true_pose():
    localizer = core(motion_gap=0.0)     # unrelated poses: no motion or confirmation test
    pixels = render_pixels(lens_model(), POSES)
    results = []
    for k, frame in enumerate(pixels):
        stamp = 1000 + k
        assert localizer.on_track('a', stamp, frame[0], COV, now=0.0) == []
        results += localizer.on_track('b', stamp, frame[1], COV, now=0.0)
    assert [r.stamp_ns for r in results] == [1000, 1001, 1002]
    for result, truth in zip(results, POSES):
        assert result.ok and result.newest
        assert math.hypot(result.result.x - truth[0], result.result.y - truth[1]) < 1e-6
        assert abs(math.remainder(result.result.yaw - truth[2], math.tau)) < 1e-6
    assert localizer.poses_published == 3 and not localizer.rejections


def test_an_imprecise_track_is_the_beacons_absence():
    # a particle filter's guess with pixels of sigma would make the map test pass anything
    localizer = core(motion_gap=0.0, max_track_sigma=1.0)
    frame = render_pixels(lens_model(), POSES[:1])[0]
    assert localizer.on_track('a', 1000, frame[0], COV, now=0.0) == []
    results = localizer.on_track('b', 1000, frame[1], np.eye(2) * 4.0, now=0.0)
    assert len(results) == 1 and not results[0].ok
    assert results[0].reason_key == 'too_few_beacons'
    assert int(results[0].frame.valid.sum()) == 2       # both tracked: the status says so
    assert localizer.rejection_values()['rejected_imprecise_track'] == 1
    assert localizer.poses_published == 0


def test_beacon_radii_one_for_all_or_one_per_beacon():
    assert list(core(beacon_radii=[0.1]).silhouette.radial_offsets.shape)[0] == 2
    with pytest.raises(ParameterError, match='beacon_radii must hold one radius for all'):
        core(beacon_radii=[0.1, 0.1, 0.1])


def test_a_frame_rejected_for_a_missing_beacon_is_solved_when_its_track_comes():
    localizer = core(motion_gap=0.0)
    frame = render_pixels(lens_model(), POSES[:1])[0]
    localizer.on_track('a', 7, frame[0], COV, now=0.0)
    # b's tracker was waiting on this frame: released with one beacon, rejected
    (rejected,) = localizer.on_status('b', 7, 'waiting', now=0.0)
    assert not rejected.ok and localizer.rejection_values() == {'rejected_too_few_beacons': 1}
    # ... then a detection started b on that very frame: its track re-opens the frame
    (solved,) = localizer.on_track('b', 7, frame[1], COV, now=0.0)
    assert solved.ok and localizer.rejection_values() == {'rejected_too_few_beacons': 0}
    assert math.hypot(solved.result.x - POSES[0, 0], solved.result.y - POSES[0, 1]) < 1e-6
    # a tracking status says nothing new; an older frame solved later does not extend the path
    assert localizer.on_status('a', 8, 'tracking', now=0.0) == []
    localizer.on_track('a', 5, frame[0], COV, now=0.0)
    (older,) = localizer.on_track('b', 5, frame[1], COV, now=0.0)
    assert older.ok and not older.newest


def test_a_silent_tracker_releases_the_frame_after_the_sync_timeout():
    localizer = core(sync_timeout=0.3)
    frame = render_pixels(lens_model(), POSES[:1])[0]
    localizer.on_track('a', 9, frame[0], COV, now=10.0)
    assert localizer.flush(now=10.2) == []
    (released,) = localizer.flush(now=10.31)
    assert not released.ok and not released.frame.complete


def test_the_integrity_monitor_confirms_the_first_pose_and_rejects_impossible_motion():
    localizer = core(max_speed=1.0)
    still, jumped = render_pixels(lens_model(), np.array([POSES[0], POSES[0] + [0.5, 0.0, 0.0]]))

    def solve(stamp_s, frame):
        stamp = int(stamp_s * 1e9)
        localizer.on_track('a', stamp, frame[0], COV, now=0.0)
        (result,) = localizer.on_track('b', stamp, frame[1], COV, now=0.0)
        return result
    first = solve(1.0, still)
    # a pose after none (or after a gap) is published only once a second one confirms it
    assert not first.ok and first.solved and first.reason_key == 'unconfirmed'
    assert solve(1.1, still).ok
    # 0.5 m in 0.1 s is five times max_speed: not published, counted by its reason
    moved = solve(1.2, jumped)
    assert not moved.ok and moved.reason_key == 'motion' and moved.reason
    assert localizer.rejection_values() == {'rejected_unconfirmed': 1, 'rejected_motion': 1}
    assert localizer.poses_published == 1


def test_a_beacons_image_acceleration_widens_its_pixel_covariance():
    localizer = core(pixel_sigma_per_acceleration=1e-5, pixel_sigma_per_speed=0.0,
                     exposure_time=0.02, motion_gap=0.0)
    pixels = render_pixels(lens_model(), POSES[:1])[0]
    step = 100_000_000                                  # 10 Hz
    variances, centres = [], []
    # b turns from (0, 0) px/s to (300, 400) px/s in one frame: 5000 px/s^2; a keeps still
    for k, velocity in enumerate([(0.0, 0.0), (300.0, 400.0), (300.0, 400.0)]):
        localizer.on_track('a', k * step, pixels[0], COV, 0.0, (0.0, 0.0))
        (result,) = localizer.on_track('b', k * step, pixels[1], COV, 0.0, velocity)
        variances.append(result.frame.pixel_cov[:, 0, 0])
        centres.append(result.frame.pixels)
    assert np.allclose(variances[0], 0.04)              # no previous track: no acceleration
    assert np.allclose(variances[1], [0.04, 0.04 + (1e-5 * 5000.0) ** 2])
    assert np.allclose(variances[2], 0.04)              # constant velocity: no blur term
    # the blob of an image path curving by a during the exposure T is centred a T^2 / 24 off
    # it, toward the inside: taken out
    np.testing.assert_allclose(centres[1][1], pixels[1] - np.array([3000.0, 4000.0]) * (
        0.02 ** 2 / 24.0))
    np.testing.assert_allclose(centres[1][0], pixels[0])
    np.testing.assert_allclose(centres[2], pixels)
    # an older (backfilled) track and a missing velocity add nothing
    assert localizer.on_track('b', step // 2, pixels[1], COV, 0.0, (900.0, 0.0)) == []
    (older,) = localizer.on_track('a', step // 2, pixels[0], COV, 0.0, None)
    assert np.allclose(older.frame.pixel_cov[:, 0, 0], 0.04)


def test_a_beacons_image_speed_widens_its_pixel_covariance_along_its_velocity():
    """The streak v T is located less well along it: (k |v|)^2 along v, nothing across."""
    localizer = core(pixel_sigma_per_acceleration=0.0, pixel_sigma_per_speed=1e-4,
                     motion_gap=0.0)
    pixels = render_pixels(lens_model(), POSES[:1])[0]
    localizer.on_track('a', 0, pixels[0], COV, 0.0, (0.0, 0.0))
    (result,) = localizer.on_track('b', 0, pixels[1], COV, 0.0, (300.0, 400.0))
    added = result.frame.pixel_cov[1] - COV
    along, across = np.array([0.6, 0.8]), np.array([-0.8, 0.6])
    assert along @ added @ along == pytest.approx((1e-4 * 500.0) ** 2)
    assert across @ added @ across == pytest.approx(0.0, abs=1e-15)
    assert np.allclose(result.frame.pixel_cov[0], COV)


def poses_through_sampled_lenses(localizer, model, covariance, samples=600):
    """
    Image the beacons' true rays through lenses sampled from ``covariance`` and solve them.

    Returns (the published pose of the exact pixels, the poses of the sampled lenses' pixels):
    what a calibration off by its stated uncertainty does to the pose, with no linearisation
    and no help from the localizer's own model of it.
    """
    from omni_calib.calibration_uncertainty import PixelUncertainty
    truth = PixelUncertainty(model, covariance)
    rays = model.pixel_to_ray(render_pixels(model, POSES[:1])[0])
    rng = np.random.default_rng(11)
    tiny = np.eye(2) * 1e-12                    # the trackers: exact
    poses = []

    def solve(stamp, pixels):
        localizer.on_track('a', stamp, pixels[0], tiny, 0.0)
        (result,) = localizer.on_track('b', stamp, pixels[1], tiny, 0.0)
        return result
    exact = solve(0, model.ray_to_pixel(rays))
    assert exact.ok, exact.reason
    for k, params in enumerate(rng.multivariate_normal(truth.params, covariance, samples)):
        result = solve(k + 1, truth.family.project(params, rays))
        if result.ok:       # the map test rejects its p-value's share (0.1 %)
            poses.append([result.result.x, result.result.y, result.result.yaw])
    assert len(poses) >= 0.99 * samples
    return exact.result, np.array(poses)


def test_the_pose_covariance_is_what_lenses_off_by_the_calibrations_uncertainty_give(
        tmp_path, monkeypatch):
    """
    A calibration's parameter error moves both beacons' images at once.

    The published covariance (tracks exact, the calibration file's covariance the only error)
    is the spread of the poses solved from lenses sampled from that covariance; counting the
    error per beacon, as if independent, is measurably not.
    """
    from omni_calib.calibration_file import save_calibration
    model = lens_model()
    covariance = np.diag([0.3, 0.2, 0.2] + [4e-3] * len(model.k)) ** 2
    path = str(tmp_path / 'lens.yaml')
    save_calibration(path, model, covariance=covariance)
    given = dict(calibration_file=path, motion_gap=0.0, pixel_sigma_floor=0.0,
                 pixel_sigma_radial=0.0, max_position_std=10.0, max_yaw_std_deg=90.0)
    localizer = core(**given)
    exact, poses = poses_through_sampled_lenses(localizer, model, covariance)
    assert np.allclose([exact.x, exact.y, exact.yaw], POSES[0], atol=1e-6)
    scatter = np.cov(poses.T)
    published = np.asarray(exact.cov)
    np.testing.assert_allclose(np.sqrt(np.diag(published)), np.sqrt(np.diag(scatter)),
                               rtol=0.12)
    # the same calibration counted per beacon (no shared part) misstates the spread
    monkeypatch.setattr(LocalizerCore, '_angle_cross_covariance',
                        staticmethod(lambda obs, shared: {}))
    per_beacon, _ = poses_through_sampled_lenses(core(**given), model, covariance, samples=0)
    misstated = np.sqrt(np.diag(np.asarray(per_beacon.cov)) / np.diag(scatter))
    assert np.max(np.abs(misstated - 1.0)) > 0.3, misstated


def test_a_double_sphere_lens_shares_its_misfit_between_the_beacons_too(
        tmp_path, monkeypatch):
    """The numpy observation path (any camera model but the odd polynomial) carries it too."""
    from omni_calib.calibration_file import save_calibration
    from omni_calib.double_sphere import DoubleSphereModel
    model = DoubleSphereModel(198.0, 198.0, 401.3, 398.6, -0.2, 0.59)
    path = str(tmp_path / 'double_sphere.yaml')
    save_calibration(path, model)
    pixels = render_pixels(model, POSES[:1])[0]

    def solved():
        localizer = core(calibration_file=path, motion_gap=0.0, pixel_sigma_radial=0.5)
        localizer.on_track('a', 0, pixels[0], COV, 0.0)
        (result,) = localizer.on_track('b', 0, pixels[1], COV, 0.0)
        assert result.ok, result.reason
        assert np.allclose([result.result.x, result.result.y, result.result.yaw], POSES[0],
                           atol=1e-6)
        return np.diag(result.result.cov)
    shared = solved()
    monkeypatch.setattr(LocalizerCore, '_angle_cross_covariance',
                        staticmethod(lambda obs, shared: {}))
    assert np.max(np.abs(shared / solved() - 1.0)) > 0.05


def test_the_frame_status_carries_the_published_pose_exactly():
    from omni_common.angles import quaternion_to_yaw
    from omni_common.frame_status import parse_pose_status
    from omni_common.stamps import ns_to_stamp
    from omni_localizer.localizer_messages import frame_status, pose_message
    localizer = core(motion_gap=0.0)
    pixels = render_pixels(lens_model(), POSES[:1])[0]
    localizer.on_track('a', 2000, pixels[0], COV, now=0.0)
    (solved,) = localizer.on_track('b', 2000, pixels[1], COV, now=0.0)
    (alone,) = localizer.on_status('a', 2001, 'lost', 0.0) + localizer.on_track(
        'b', 2001, pixels[1], COV, now=0.0)
    pose = pose_message(solved.result, ns_to_stamp(solved.stamp_ns), 'map')
    p = pose.pose.pose
    # what a subscriber of agv/pose parses, to the last bit: the status and the pose agree
    assert parse_pose_status(frame_status(solved, 'map', pose)) == (
        2000, 'ok', 2, (p.position.x, p.position.y, quaternion_to_yaw(p.orientation)))
    assert parse_pose_status(frame_status(alone, 'map')) == (2001, 'too_few_beacons', 1, None)
