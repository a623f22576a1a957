"""
Shared fixtures: calibration images and their truth from the committed calibration bag.

The bag is bags/calibration, with its truth.yaml. These tests read only recorded data: the
simulator that rendered it sits above this package.
"""
import os

import pytest
import yaml

from omni_testing.bags import committed_bag

pytest_plugins = ['omni_testing.pytest_plugin']


@pytest.fixture(scope='session')
def calibration_bag():
    path = committed_bag('calibration')
    with open(os.path.join(path, 'truth.yaml')) as stream:
        truth = yaml.safe_load(stream)
    return path, truth


def _bag_image(calibration_bag, key):
    from omni_calib.calibrate import bag_images
    path, truth = calibration_bag
    images, _ = bag_images(path, truth['topics'][key], limit=1)
    return images[0], truth[key]


@pytest.fixture(scope='session')
def true_lens(calibration_bag):
    from omni_calib.fisheye_model import FisheyeModel
    return FisheyeModel.from_dict(calibration_bag[1]['camera'])


@pytest.fixture(scope='session')
def cylinder_image(calibration_bag):
    return _bag_image(calibration_bag, 'cylinder')


@pytest.fixture(scope='session')
def grid_image(calibration_bag):
    return _bag_image(calibration_bag, 'grid')


@pytest.fixture(scope='session')
def grid_calibration(cylinder_image, grid_image):
    """Run the full cylinder + grid calibration once for the session (~30 s on 2 cores)."""
    from omni_calib.calibration import calibrate_grid
    return calibrate_grid(grid_image[0], cylinder_image[0], seed=0, truth=grid_image[1])
