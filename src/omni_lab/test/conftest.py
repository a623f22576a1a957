import os
import sys

import pytest

pytest_plugins = ['omni_testing.pytest_plugin']

# The localizer's synthetic two-beacon helpers (test/synthetic.py there) serve these tests too.
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..',
                                'omni_localizer', 'test'))


@pytest.fixture(scope='session')
def true_lens():
    """Return the simulator's calibration lens: the truth the calibration tests compare with."""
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
