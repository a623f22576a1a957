import pytest

pytest_plugins = ['omni_testing.pytest_plugin']


@pytest.fixture(scope='session')
def true_lens():
    from omni_calib.fisheye_model import FisheyeModel
    from omni_sim.calibration_scenes import TRUE_LENS
    return FisheyeModel(**TRUE_LENS)


@pytest.fixture(scope='session')
def cylinder_image(true_lens):
    from omni_sim.calibration_scenes import render_cylinder
    return render_cylinder(true_lens, seed=0)


@pytest.fixture(scope='session')
def grid_image(true_lens):
    from omni_sim.calibration_scenes import render_grid_target
    return render_grid_target(true_lens, seed=0)


@pytest.fixture(scope='session')
def grid_calibration(cylinder_image, grid_image):
    """The full cylinder + grid calibration, run once for the session (~30 s on 2 cores)."""
    from omni_calib.calibration import calibrate_grid
    return calibrate_grid(grid_image[0], cylinder_image[0], seed=0)
