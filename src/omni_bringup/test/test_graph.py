"""The one graph description: the launch file starts exactly its nodes, tools read the same."""
import importlib.util
import os
import sys
import types

import pytest
from omni_bringup import graph

LAUNCH_FILE = os.path.join(os.path.dirname(__file__), '..', 'launch', 'omni_graph.launch.py')


class Recorded:
    """A launch action or substitution: what it was built with."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def fake_launch_modules():
    """launch, launch_ros and ament_index_python stand-ins that record what is built."""
    modules = {}

    def module(name, **attributes):
        mod = types.ModuleType(name)
        mod.__dict__.update(attributes)
        modules[name] = mod
        return mod

    class LaunchDescription(Recorded):
        pass

    class DeclareLaunchArgument(Recorded):
        pass

    class IfCondition(Recorded):
        pass

    class LaunchConfiguration(Recorded):
        pass

    class Node(Recorded):
        pass

    module('launch', LaunchDescription=LaunchDescription)
    module('launch.actions', DeclareLaunchArgument=DeclareLaunchArgument)
    module('launch.conditions', IfCondition=IfCondition)
    module('launch.substitutions', LaunchConfiguration=LaunchConfiguration)
    module('launch_ros')
    module('launch_ros.actions', Node=Node)
    module('ament_index_python')
    module('ament_index_python.packages',
           get_package_share_directory=lambda package: '/share/%s' % package)
    return modules, (DeclareLaunchArgument, Node, LaunchConfiguration)


@pytest.fixture
def launched(monkeypatch):
    """Run the launch file's generate_launch_description() with fake launch modules."""
    modules, kinds = fake_launch_modules()
    for name, module in modules.items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location('omni_graph_launch', LAUNCH_FILE)
    launch_file = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(launch_file)
    description = launch_file.generate_launch_description()
    return description.args[0], kinds


def started(actions, kinds, arguments):
    """(package, executable, name) of every Node the launch would start with ``arguments``."""
    declare, node_kind, configuration = kinds
    values = {a.args[0]: a.kwargs.get('default_value') for a in actions
              if isinstance(a, declare)}
    values.update(arguments)
    nodes = []
    for action in actions:
        if not isinstance(action, node_kind):
            continue
        condition = action.kwargs.get('condition')
        if condition is not None:
            substitution = condition.args[0]
            assert isinstance(substitution, configuration)
            if values[substitution.args[0]] != 'true':
                continue
        nodes.append(action)
    return nodes


@pytest.mark.parametrize('options', [{}, {graph.WITH_RECTIFIER: True},
                                     {graph.WITH_BASE_DRIVER: True, graph.WITH_NAVIGATION: True},
                                     {option: True for option in graph.OPTIONS}])
def test_the_launch_file_starts_exactly_the_graph_description(launched, options):
    actions, kinds = launched
    arguments = {option: 'true' if options.get(option) else 'false' for option in graph.OPTIONS}
    nodes = started(actions, kinds, arguments)
    expected = graph.graph_nodes(**options)
    assert [(n.kwargs['package'], n.kwargs['executable'], n.kwargs['name']) for n in nodes] == \
        [(n.package, n.executable, n.name) for n in expected]
    configuration = kinds[2]
    for action, node in zip(nodes, expected):
        assert action.kwargs['remappings'] == list(node.remappings)
        params, *rest = action.kwargs['parameters']
        # every node reads the params_file argument; the camera nodes get the calibration
        assert isinstance(params, configuration) and params.args == ('params_file',)
        if node.takes_calibration:
            (calibration,) = rest
            assert calibration['calibration_file'].args == ('calibration',)
        else:
            assert rest == []
    declared = {a.args[0]: a.kwargs.get('default_value') for a in actions
                if isinstance(a, kinds[0])}
    assert declared['params_file'] == '/share/omni_bringup/config/graph.yaml'
    assert set(declared) == {'params_file', 'calibration'} | set(graph.OPTIONS)


def test_the_description_has_the_perception_graph_and_its_options():
    names = [n.name for n in graph.graph_nodes()]
    assert names == ['beacon_detector', 'beacon_tracker_a', 'beacon_tracker_b', 'localizer']
    everything = [n.name for n in graph.graph_nodes(**{o: True for o in graph.OPTIONS})]
    assert everything == ['rectifier'] + names + ['base_driver', 'pose_fusion', 'navigator']
    with pytest.raises(ValueError, match='unknown graph option'):
        graph.graph_nodes(with_lidar=True)


def test_node_parameters_are_file_then_calibration_then_overrides(tmp_path):
    path = tmp_path / 'graph.yaml'
    path.write_text('/**:\n  ros__parameters:\n    lens_height: 0.9\n    seed: 5\n'
                    'beacon_tracker_b:\n  ros__parameters:\n    seed: 7\n')
    tracker, driver = graph.graph_node('beacon_tracker_b'), graph.graph_node('base_driver')
    entries = graph.node_parameters(tracker, str(path), '/lens.yaml', {'seed': 9})
    assert entries == [str(path), {'calibration_file': '/lens.yaml'}, {'seed': 9}]
    assert graph.resolved_parameters(tracker, entries) == {
        'lens_height': 0.9, 'seed': 9, 'calibration_file': '/lens.yaml'}
    assert graph.resolved_parameters(tracker, entries[:1])['seed'] == 7
    assert graph.node_parameters(driver, str(path), '/lens.yaml') == [str(path)]
    # the installed default file is the one the launch file uses
    assert os.path.isfile(graph.default_params_file())
    with pytest.raises(graph.GraphParamsError, match='cannot read'):
        graph.load_params_file(str(tmp_path / 'missing.yaml'))
