"""The params YAMLs in config/ carry exactly the nodes' declared parameters and defaults."""
import os

import pytest
import yaml

from agv_base_driver import base_driver_node, firmware_sim_node

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')


@pytest.mark.parametrize('node, specs', [('base_driver', base_driver_node.SPECS),
                                         ('firmware_sim', firmware_sim_node.SPECS)])
def test_default_yaml_matches_declared_parameters(node, specs):
    with open(os.path.join(CONFIG, '%s.yaml' % node)) as f:
        params = yaml.safe_load(f)['/**/' + node]['ros__parameters']
    assert params == {spec.name: spec.default for spec in specs}
    for spec in specs:
        spec.check(spec.default)  # every default is inside its own range
        assert spec.description


def test_paper_defaults_watchdog_and_firmware_timeout():
    driver = {s.name: s.default for s in base_driver_node.SPECS}
    sim = {s.name: s.default for s in firmware_sim_node.SPECS}
    assert driver['cmd_vel_timeout'] == 0.5 and sim['cmd_timeout'] == 0.2
    assert driver['wheel_radius'] == sim['wheel_radius']
    assert driver['track_width'] == sim['track_width']
