"""
Shared fixtures: calibration images and their truth from the committed calibration bag.

The bag is bags/calibration, with its truth.yaml. These tests read only recorded data: the
simulator that rendered it sits above this package.
"""
import os

import pytest
import yaml

pytest_plugins = ['omni_testing.pytest_plugin']

BAG_RELATIVE = os.path.join('bags', 'calibration')


def find_calibration_bag():
    """bags/calibration of this workspace, searched upward from this file and from the cwd."""
    for start in (os.path.dirname(os.path.realpath(__file__)), os.getcwd()):
        path = start
        while True:
            candidate = os.path.join(path, BAG_RELATIVE)
            if os.path.isfile(os.path.join(candidate, 'metadata.yaml')) and \
                    os.path.isfile(os.path.join(candidate, 'truth.yaml')):
                return candidate
            parent = os.path.dirname(path)
            if parent == path:
                break
            path = parent
    return None


@pytest.fixture(scope='session')
def calibration_bag():
    path = find_calibration_bag()
    if path is None:
        pytest.skip('bags/calibration is not in this checkout')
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
