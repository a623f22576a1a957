"""The camera model's error at a frame's beacons, jointly (omni_localizer.calibration_error)."""
import math

import numpy as np
import pytest
from omni_localizer.calibration_error import CalibrationError
from synthetic import lens_model

MODEL = lens_model()
CENTRE = np.array([MODEL.cx, MODEL.cy])


def at(radius, azimuth_deg):
    azimuth = math.radians(azimuth_deg)
    return CENTRE + radius * np.array([math.cos(azimuth), math.sin(azimuth)])


def test_the_radial_misfit_lies_along_the_radius_only():
    error = CalibrationError(MODEL, None, radial_sigma=0.01, radial_length=50.0)
    cov = error.between(at(200.0, 30.0), at(200.0, 30.0))
    radial = np.array([math.cos(math.radians(30.0)), math.sin(math.radians(30.0))])
    tangential = np.array([-radial[1], radial[0]])
    assert radial @ cov @ radial == pytest.approx(1e-4)
    assert tangential @ cov @ tangential == pytest.approx(0.0, abs=1e-18)


def test_beacons_at_equal_radii_share_the_misfit_and_far_apart_radii_do_not():
    error = CalibrationError(MODEL, None, radial_sigma=0.01, radial_length=50.0)
    first, second = at(200.0, 0.0), at(200.0, 90.0)
    # the same radius: the same radial error, along each one's own radius
    np.testing.assert_allclose(error.between(first, second), 1e-4 * np.outer([1, 0], [0, 1]),
                               atol=1e-18)
    correlation = error.between(at(200.0, 0.0), at(250.0, 0.0))[0, 0] / 1e-4
    assert correlation == pytest.approx(math.exp(-0.5))
    assert abs(error.between(at(100.0, 0.0), at(400.0, 0.0))[0, 0]) < 1e-4 * 1e-7


def test_the_joint_covariance_is_a_covariance():
    """Symmetric and positive semi-definite over any pixels (it is a kernel), zero for NaN."""
    error = CalibrationError(MODEL, None, radial_sigma=0.01, radial_length=50.0)
    rng = np.random.default_rng(3)
    pixels = CENTRE + rng.uniform(-300.0, 300.0, size=(6, 2))
    pixels[4] = np.nan
    joint = error.joint(pixels)
    flat = joint.transpose(0, 2, 1, 3).reshape(12, 12)
    np.testing.assert_allclose(flat, flat.T, atol=1e-20)
    assert np.linalg.eigvalsh(flat).min() > -1e-12
    assert not joint[4].any() and not joint[:, 4].any()
    # at the principal point every direction is radial
    np.testing.assert_allclose(error.between(CENTRE, CENTRE), 1e-4 * np.eye(2))
