"""
One default per parameter: its declaration (omni_common.params.ParamSpec).

The config dataclasses of the cores take their defaults from the specs (``defaults_from``) and
the nodes build them from the declared values (``config_from``), so no literal default is
written twice.
"""
import ast
import dataclasses
import importlib
from pathlib import Path

import pytest

from omni_lab.parameter_docs import NODES
from omni_common.params import attribute_name

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted(p for p in (ROOT / 'src').glob('*/*/*.py') if p.parent.name == p.parents[1].name)


def declared_specs():
    return [spec for _, _, module, attribute in NODES
            for spec in getattr(importlib.import_module(module), attribute)]


def declared_names():
    """Parameter names, with the unit the config may hold them in (deg -> rad, Hz -> s)."""
    names = set()
    for spec in declared_specs():
        name = attribute_name(spec)
        names.add(name)
        if name.endswith('_deg'):
            names.add(name[:-len('_deg')])
        if name.endswith('_rate'):
            names.add(name[:-len('_rate')] + '_period')
    return names


def config_classes(tree):
    for node in ast.walk(tree):
        if isinstance(node, ast.ClassDef) and node.name.endswith('Config') and any(
                'dataclass' in ast.unparse(decorator) for decorator in node.decorator_list):
            yield node


def test_no_config_field_writes_a_declared_parameter_default():
    names = declared_names()
    repeated = []
    for path in SOURCES:
        for cls in config_classes(ast.parse(path.read_text(), str(path))):
            for statement in cls.body:
                if isinstance(statement, ast.AnnAssign) and statement.value is not None \
                        and statement.target.id in names:
                    repeated.append('%s:%d %s.%s' % (path.relative_to(ROOT), statement.lineno,
                                                     cls.name, statement.target.id))
    assert not repeated, 'config fields with a default of their own for a declared ' \
        'parameter (use omni_common.params.defaults_from): %s' % ', '.join(repeated)


def test_nodes_build_their_configs_from_the_declared_values():
    hand_built = []
    for path in SOURCES:
        if not path.name.endswith('_node.py'):
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                    and node.func.id.endswith('Config'):
                hand_built.append('%s:%d %s(...)'
                                  % (path.relative_to(ROOT), node.lineno, node.func.id))
    assert not hand_built, 'build configs with omni_common.params.config_from: %s' \
        % ', '.join(hand_built)


@pytest.mark.parametrize('module, name', [
    ('omni_tracker.particle_filter', 'ParticleFilterConfig'),
    ('omni_tracker.beacon_tracking', 'TrackerConfig'),
    ('omni_tracker.detector', 'DetectorConfig'),
    ('omni_localizer.pose_solver', 'SolverConfig'),
    ('omni_navigation.path_following', 'FollowerConfig'),
    ('omni_navigation.modes', 'ModeConfig'),
    ('omni_navigation.ekf', 'EkfConfig'),
    ('agv_base_driver.driver_core', 'DriverConfig'),
    ('agv_base_driver.firmware_model', 'FirmwareConfig'),
])
def test_config_defaults_are_the_node_declarations(module, name):
    config_class = getattr(importlib.import_module(module), name)
    declared = {}
    for spec in declared_specs():
        declared.setdefault(attribute_name(spec), []).append(spec)
    default = config_class()
    assert config_class.PARAMETER_SPECS, '%s takes no defaults from declarations' % name
    for spec in config_class.PARAMETER_SPECS:
        field = attribute_name(spec)
        # the very spec a node declares, not an equal copy of it
        assert any(spec is node_spec for node_spec in declared.get(field, ())), field
        value = getattr(default, field)
        assert (list(value) if isinstance(value, tuple) else value) == spec.default, field
    assert {f.name for f in dataclasses.fields(config_class)} >= {
        attribute_name(s) for s in config_class.PARAMETER_SPECS}
