"""Shared fixtures: calibration images from the committed calibration bag (bags/calibration, made
by the simulator's bag generator with omni_sim.calibration_scenes), or rendered with the same
renderer when the bag is not there. Truth comes with them (the bag's truth.yaml)."""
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
        return None
    with open(os.path.join(path, 'truth.yaml')) as stream:
        truth = yaml.safe_load(stream)
    return path, truth


def _bag_image(calibration_bag, key):
    from omni_calib.calibrate import bag_images
    path, truth = calibration_bag
    images, _ = bag_images(path, truth['topics'][key], limit=1)
    return images[0], truth[key]


@pytest.fixture(scope='session')
def true_lens():
    from omni_calib.fisheye_model import FisheyeModel
    from omni_sim.calibration_scenes import TRUE_LENS
    return FisheyeModel(**TRUE_LENS)


@pytest.fixture(scope='session')
def cylinder_image(true_lens, calibration_bag):
    if calibration_bag is not None:
        return _bag_image(calibration_bag, 'cylinder')
    from omni_sim.calibration_scenes import render_cylinder
    return render_cylinder(true_lens, seed=0)


@pytest.fixture(scope='session')
def grid_image(true_lens, calibration_bag):
    if calibration_bag is not None:
        return _bag_image(calibration_bag, 'grid')
    from omni_sim.calibration_scenes import render_grid_target
    return render_grid_target(true_lens, seed=0)


@pytest.fixture(scope='session')
def grid_calibration(cylinder_image, grid_image):
    """The full cylinder + grid calibration, run once for the session (~30 s on 2 cores)."""
    from omni_calib.calibration import calibrate_grid
    return calibrate_grid(grid_image[0], cylinder_image[0], seed=0, truth=grid_image[1])
