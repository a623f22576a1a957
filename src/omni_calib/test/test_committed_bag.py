"""
The issue's targets on the committed calibration bag (bags/calibration) against its truth.yaml.

The centre / SVR / angle targets run in test_lens_centre.py and test_grid_calibration.py on this
bag's images (conftest fixtures); here: the bag is found, its lens is the simulator's, and the
checkerboard target holds on its checkerboard views.
"""
import numpy as np
import pytest

from omni_calib.calibrate import bag_images
from omni_calib.checkerboard import calibrate_checkerboard
from omni_calib.fisheye_model import FisheyeModel


@pytest.fixture
def bag(calibration_bag):
    if calibration_bag is None:
        pytest.skip('bags/calibration is not in this checkout (generate it with omni_sim)')
    return calibration_bag


def test_bag_truth_is_the_true_lens(bag, true_lens, cylinder_image, grid_image):
    _, truth = bag
    assert FisheyeModel.from_dict(truth['camera']).to_dict() == true_lens.to_dict()
    assert cylinder_image[1]['principal_point'] == [true_lens.cx, true_lens.cy]
    assert len(grid_image[1]['image_points']) > 800


def test_checkerboard_target_on_the_bag(bag, true_lens):
    path, truth = bag
    images, names = bag_images(path, truth['topics']['checkerboard'])
    assert len(images) == len(truth['checkerboard'])
    result = calibrate_checkerboard(images, tuple(truth['checkerboard'][0]['board']),
                                    truth['checkerboard'][0]['square'], names=names)
    assert result.rms_px <= 0.15
    assert len(result.used) >= max(3, len(images) - 1)
    assert np.hypot(result.camera_model.cx - true_lens.cx,
                    result.camera_model.cy - true_lens.cy) < 1.0
