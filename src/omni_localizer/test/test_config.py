"""The packaged default parameter file is the node's declared defaults (the paper's setup)."""
import os

import pytest
import yaml

from omni_calib.camera_params import camera_model_from_parameters as build_camera_model
from omni_common.beacon_map import beacon_map_from_parameters as beacon_positions
from omni_localizer.localizer_node import PARAMETERS, build_solver
from omni_common.params import ParameterError, default_values

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config', 'localizer.yaml')


def _defaults():
    return default_values(PARAMETERS)


def test_default_yaml_matches_declared_defaults():
    with open(CONFIG) as f:
        data = yaml.safe_load(f)
    values = data['/**/localizer']['ros__parameters']
    declared = {spec.name: spec.default for spec in PARAMETERS}
    assert set(values) == set(declared)
    for name, default in declared.items():
        expected = pytest.approx(default) if isinstance(default, float) else default
        assert values[name] == expected
    for spec in PARAMETERS:
        spec.check(values[spec.name])
        assert spec.description


def test_defaults_are_the_paper_setup_and_build():
    values = _defaults()
    names, positions = beacon_positions(values)
    assert names == ['a', 'b']
    assert positions.tolist() == [[0.0, 0.0, 2.43], [1.67, 0.0, 2.46]]
    assert values.lens_height == 0.88
    solver = build_solver(values)
    assert solver.beacon_count == 2
    model = build_camera_model(values)
    assert (model.f, model.cx, model.cy) == (236.0, 403.7, 396.2)


def test_bad_beacon_tables_are_refused():
    values = _defaults()
    values.beacon_positions = [0.0, 0.0, 2.43]
    with pytest.raises(ParameterError, match='x, y, z for each'):
        beacon_positions(values)
    values = _defaults()
    values.beacon_names = ['a', 'a']
    with pytest.raises(ParameterError, match='unique'):
        beacon_positions(values)
    values = _defaults()
    values.beacon_positions = [0.0, 0.0, 2.43, 1.67, 0.0, 0.5]     # B below the lens
    with pytest.raises(ParameterError, match='above the lens'):
        build_solver(values)
    values = _defaults()
    values.calibration_file = '/nonexistent/calibration.yaml'
    with pytest.raises(ParameterError, match='cannot read'):
        build_camera_model(values)
