"""Lens centre from the cylinder image (paper §2), against the renderer's exact principal point."""
import numpy as np
import pytest

from omni_calib.lens_centre import (CalibrationInputError, estimate_image_circle,
                                    estimate_lens_centre)


def test_centre_within_a_third_of_a_pixel(cylinder_image):
    image, truth = cylinder_image
    result = estimate_lens_centre(image)
    error = np.linalg.norm(result.centre - truth['principal_point'])
    assert error < 0.3
    assert np.all(result.sigma < 0.1)
    assert len(result.line_azimuths) == len(truth['line_azimuths_rad'])
    # Every line passes close to the centre and is straight.
    assert np.all(np.abs(result.line_offsets) < 0.5)
    assert np.all(result.line_residuals < 0.3)
    summary = result.summary()
    assert summary['n_lines'] == 24 and len(summary['line_residual_rms_px']) == 24


def test_image_without_lines_is_refused():
    image = np.zeros((800, 800, 3), np.uint8)
    yy, xx = np.mgrid[0:800, 0:800]
    image[(xx - 400) ** 2 + (yy - 400) ** 2 < 390 ** 2] = 200
    cx, cy, radius = estimate_image_circle(image)
    assert abs(cx - 400) < 1 and abs(radius - 390) < 2
    with pytest.raises(CalibrationInputError, match='radial lines'):
        estimate_lens_centre(image)
    with pytest.raises(CalibrationInputError, match='dark everywhere'):
        estimate_lens_centre(np.zeros((100, 100), np.uint8))
