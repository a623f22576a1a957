"""
The mounting from a drive (omni_localizer.mounting_fit), on synthetic beacon pixels.

The drive and the pixels are made here, apart from the fit: the lens's pose from the robot's
through the lever arm, the tilt with scipy's Euler angles (not omni_common.mounting), the
beacons' pixels through the lens model with Gaussian pixel noise of the covariance the fit is
told. The estimate must be within the issue's targets (tilt 0.05 deg, offset 5 mm, image yaw
0.1 deg) and within four of its own standard deviations.
"""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from omni_calib.fisheye_model import base_to_optical
from omni_common.mounting import IDEAL_MOUNTING, Mounting
from omni_localizer.beacon_observations import observe_pixels
from omni_localizer.mounting_fit import (errors_against, find_segments, fit_mounting, LINE,
                                         MountingFitError, TURN)
from synthetic import beacon_rays_base, isotropic_cov, LENS_HEIGHT, lens_model, PAPER_BEACONS

RATE = 10.0
PIXEL_SIGMA = 0.3
TARGETS = {'lens_offset_x': 0.005, 'lens_offset_y': 0.005, 'lens_roll_deg': 0.05,
           'lens_pitch_deg': 0.05, 'image_yaw_deg': 0.1}


def _ramp(frames):
    """0 -> 1 smoothly over ``frames`` frames (at rest at both ends)."""
    s = np.linspace(0.0, 1.0, frames)
    return 0.5 - 0.5 * np.cos(np.pi * s)


def drive(start=(0.6, 1.1), heading=0.3, turn_deg=360.0, line=1.8, rest=10):
    """(F,) times and (F, 3) base_link poses: rest, a turn in place, rest, a line, rest."""
    x0, y0 = start
    still = np.tile([x0, y0, heading], (rest, 1))
    turn = np.stack([np.full(70, x0), np.full(70, y0),
                     heading + math.radians(turn_deg) * _ramp(70)], axis=-1)
    end = heading + math.radians(turn_deg)
    along = line * _ramp(70)
    straight = np.stack([x0 + along * math.cos(end), y0 + along * math.sin(end),
                         np.full(70, end)], axis=-1)
    poses = np.concatenate([still, turn, np.tile(turn[-1], (rest, 1)), straight,
                            np.tile(straight[-1], (rest, 1))])
    return np.arange(len(poses)) / RATE, poses


def observed_pixels(poses, mounting, distortion=None):
    """(F, N, 2) beacon pixels seen through ``mounting``, plus ``distortion(pixels)`` if given."""
    model = lens_model()
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    ox, oy = mounting.lens_offset_x, mounting.lens_offset_y
    lens = poses + np.stack([c * ox - s * oy, s * ox + c * oy, np.zeros_like(c)], axis=-1)
    base_from_lens = Rotation.from_euler(
        'zxy', [mounting.image_yaw_deg, mounting.lens_roll_deg, mounting.lens_pitch_deg],
        degrees=True).as_matrix()
    rays = beacon_rays_base(lens, PAPER_BEACONS, LENS_HEIGHT) @ base_from_lens
    pixels = model.ray_to_pixel(base_to_optical(rays))
    return pixels if distortion is None else pixels + distortion(pixels)


def observe(poses, mounting, seed, sigma=PIXEL_SIGMA, distortion=None, extra_cov=0.0):
    """
    Return the beacons' noisy pixels seen through ``mounting`` as lens BeaconObservations.

    Gaussian noise of ``sigma`` px; the covariance the fit is told adds ``extra_cov`` px^2 (a
    lens misfit's own share, as the localizer adds it).
    """
    model = lens_model()
    pixels = observed_pixels(poses, mounting, distortion)
    pixels = pixels + np.random.default_rng(seed).normal(0.0, sigma, pixels.shape)
    cov = isotropic_cov(len(poses), 2, math.sqrt(sigma ** 2 + extra_cov))
    return observe_pixels(model, pixels, cov)


@pytest.mark.parametrize('mounting', [
    Mounting(0.05, -0.03, 1.5, -2.0, 0.6),
    Mounting(-0.02, 0.08, -3.0, 1.0, -1.5),
    Mounting(0.03, 0.02, 0.8, 2.7, 90.0),          # the camera turned a quarter on its mount
], ids=['a', 'b', 'quarter-turned'])
def test_the_drive_gives_the_mounting_within_the_targets(mounting):
    times, poses = drive()
    fit = fit_mounting(times, observe(poses, mounting, seed=1), PAPER_BEACONS, LENS_HEIGHT)
    errors = errors_against(fit.mounting, mounting)
    for name, target in TARGETS.items():
        assert abs(errors[name]) <= target, (name, errors, fit.std)
        assert abs(errors[name]) <= 4.0 * fit.std[name] + 1e-6, (name, errors, fit.std)
        assert 0.0 < fit.std[name] < target
    assert fit.outliers == 0 and fit.chi2_per_dof < 1.3
    kinds = [segment.kind for segment in fit.segments]
    assert TURN in kinds and LINE in kinds
    summary = fit.summary()
    assert summary['turn_deg'] > 300 and 1.5 < summary['line_m'] < 2.1
    # the fitted trajectory is the drive's (base_link, not the lens)
    used = np.all(np.isfinite(fit.trajectory), axis=1)
    assert np.max(np.hypot(*(fit.trajectory[used, :2] - poses[used, :2]).T)) < 0.02


def test_an_ideal_mounting_is_found_ideal():
    times, poses = drive(start=(1.2, -0.9), heading=-2.0)
    fit = fit_mounting(times, observe(poses, IDEAL_MOUNTING, seed=2), PAPER_BEACONS,
                       LENS_HEIGHT)
    for name, error in errors_against(fit.mounting, IDEAL_MOUNTING).items():
        assert abs(error) <= TARGETS[name]


def test_a_drive_without_a_line_or_without_a_turn_is_refused_with_what_is_missing():
    times, poses = drive(line=0.0)
    with pytest.raises(MountingFitError, match='straight line of at least'):
        fit_mounting(times, observe(poses, Mounting(0.05), 3), PAPER_BEACONS, LENS_HEIGHT)
    times, poses = drive(turn_deg=0.0)
    with pytest.raises(MountingFitError, match='0 deg turning in place'):
        fit_mounting(times, observe(poses, Mounting(0.05), 3), PAPER_BEACONS, LENS_HEIGHT)


def test_a_wrong_beacon_is_dropped_as_an_outlier():
    times, poses = drive()
    mounting = Mounting(0.04, 0.01, 1.0, -1.0, 0.3)
    observations = observe(poses, mounting, seed=4)
    observations.alpha[40, 0] += math.radians(3.0)       # a reflection taken for beacon A
    fit = fit_mounting(times, observations, PAPER_BEACONS, LENS_HEIGHT)
    assert fit.outliers >= 1
    for name, error in errors_against(fit.mounting, mounting).items():
        assert abs(error) <= TARGETS[name]


def test_segments_are_told_apart_from_the_poses():
    times, poses = drive()
    segments = find_segments(times, poses)
    assert [segment.kind for segment in segments] == [TURN, LINE]
    assert segments[0].extent == pytest.approx(360.0, abs=25.0)
    assert segments[1].extent == pytest.approx(1.8, abs=0.2)
    assert find_segments(times[:2], poses[:2]) == []


def test_a_lens_misfit_the_frames_share_is_weighed_jointly_and_the_std_covers_it():
    """A radial misfit is the same wherever a beacon images at that radius: it never averages."""
    from omni_localizer.calibration_error import CalibrationError
    times, poses = drive()
    mounting = Mounting(-0.045, -0.065, -2.1, 1.9, 2.4)
    model = lens_model()
    misfit_sigma, misfit_length, noise = 0.03, 50.0, 0.03

    def misfit(pixels):
        offset = pixels - (model.cx, model.cy)
        radius = np.hypot(offset[..., 0], offset[..., 1])
        along = misfit_sigma * np.sqrt(2.0) * np.sin(2.0 * np.pi * radius / 180.0 + 0.4)
        return offset / radius[..., None] * along[..., None]

    error = CalibrationError(model, None, misfit_sigma, misfit_length)
    observed = observe(poses, mounting, seed=5, sigma=noise, distortion=misfit,
                       extra_cov=misfit_sigma ** 2)
    pixels = observed_pixels(poses, mounting, misfit)
    independent = fit_mounting(times, observed, PAPER_BEACONS, LENS_HEIGHT)
    joint = fit_mounting(times, observed, PAPER_BEACONS, LENS_HEIGHT,
                         shared_pixel_cov=lambda f, b: error.joint(pixels[f, b]))
    errors = errors_against(joint.mounting, mounting)
    for name, target in TARGETS.items():
        assert abs(errors[name]) <= target, (name, errors, joint.std)
        assert abs(errors[name]) <= 3.0 * joint.std[name], (name, errors, joint.std)
    # weighed as independent, the misfit pulls the estimate several of its sigmas off
    apart = errors_against(independent.mounting, mounting)
    assert max(abs(apart[name]) / independent.std[name] for name in TARGETS) \
        > max(abs(errors[name]) / joint.std[name] for name in TARGETS) + 1.0, (apart, errors)
