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

    class UnlessCondition(Recorded):
        pass

    class AndSubstitution(Recorded):
        pass

    class NotSubstitution(Recorded):
        pass

    class LaunchConfiguration(Recorded):
        pass

    class Node(Recorded):
        pass

    module('launch', LaunchDescription=LaunchDescription)
    module('launch.actions', DeclareLaunchArgument=DeclareLaunchArgument)
    module('launch.conditions', IfCondition=IfCondition, UnlessCondition=UnlessCondition)
    module('launch.substitutions', LaunchConfiguration=LaunchConfiguration,
           AndSubstitution=AndSubstitution, NotSubstitution=NotSubstitution)
    module('launch_ros')
    module('launch_ros.actions', Node=Node)
    module('ament_index_python')
    module('ament_index_python.packages',
           get_package_share_directory=lambda package: '/share/%s' % package)
    return modules, (DeclareLaunchArgument, Node, LaunchConfiguration, UnlessCondition,
                     AndSubstitution, NotSubstitution)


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
    declare, node_kind, configuration, unless, conjunction, negation = kinds
    values = {a.args[0]: a.kwargs.get('default_value') for a in actions
              if isinstance(a, declare)}
    values.update(arguments)

    def true(substitution):
        if isinstance(substitution, conjunction):
            return all(true(part) for part in substitution.args)
        if isinstance(substitution, negation):
            return not true(substitution.args[0])
        assert isinstance(substitution, configuration)
        return values[substitution.args[0]] == 'true'
    nodes = []
    for action in actions:
        if not isinstance(action, node_kind):
            continue
        condition = action.kwargs.get('condition')
        if condition is not None and true(condition.args[0]) == isinstance(condition, unless):
            continue
        nodes.append(action)
    return nodes


@pytest.mark.parametrize('options', [{}, {graph.WITH_RECTIFIER: True},
                                     {graph.WITH_BASE_DRIVER: True, graph.WITH_NAVIGATION: True},
                                     {option: True for option in graph.OPTIONS}])
def test_the_launch_file_starts_exactly_the_graph_description(launched, options):
    actions, kinds = launched
    arguments = {option: 'true' if options.get(option) else 'false' for option in graph.OPTIONS}
    nodes = started(actions, kinds, dict(arguments, single_process='false'))
    expected = graph.graph_nodes(**options)
    assert [(n.kwargs['package'], n.kwargs['executable'], n.kwargs['name']) for n in nodes] == \
        [(n.package, n.executable, n.name) for n in expected]
    configuration = kinds[2]
    for action, node in zip(nodes, expected):
        assert action.kwargs['remappings'] == list(node.remappings)
        assert action.kwargs['namespace'].args == ('namespace',)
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
    assert set(declared) == {'namespace', 'params_file', 'calibration', 'single_process'} \
        | set(graph.OPTIONS)
    assert declared['single_process'] == 'false' and declared['namespace'] == ''


@pytest.mark.parametrize('options', [{}, {graph.WITH_RECTIFIER: True},
                                     {option: True for option in graph.OPTIONS}])
def test_single_process_runs_the_perception_nodes_in_one_process(launched, options):
    actions, kinds = launched
    arguments = {option: 'true' if options.get(option) else 'false' for option in graph.OPTIONS}
    nodes = started(actions, kinds, dict(arguments, single_process='true'))
    separate = [n for n in graph.graph_nodes(**options) if not n.component]
    assert [(n.kwargs['package'], n.kwargs['executable']) for n in nodes] == \
        [(n.package, n.executable) for n in separate] + [('omni_bringup', 'perception_graph')]
    single = nodes[-1].kwargs
    # no name (it would rename every node of the process); the graph's files and calibration
    assert 'name' not in single
    flag, rectifier = single['arguments']
    assert flag == '--with-rectifier' and rectifier.args == (graph.WITH_RECTIFIER,)
    params, calibration = single['parameters']
    assert params.args == ('params_file',)
    assert calibration['calibration_file'].args == ('calibration',)
    # the calibration reaches every node of the process ('/**'): all of them read the camera
    assert all(n.takes_calibration for n in graph.perception_nodes(
        **{option: True for option in graph.OPTIONS}))


def test_the_perception_nodes_are_the_graph_nodes_with_a_component():
    from omni_bringup.perception_graph import node_arguments, node_class
    names = [n.name for n in graph.perception_nodes()]
    assert names == ['beacon_detector', 'beacon_tracker_a', 'beacon_tracker_b', 'localizer']
    assert [n.name for n in graph.perception_nodes(with_rectifier=True)] == names + ['rectifier']
    for node in graph.perception_nodes(with_rectifier=True):
        assert callable(node_class(node.component))
    assert node_arguments(graph.graph_node('beacon_tracker_b')) == [
        '--ros-args', '-r', '__node:=beacon_tracker_b']


def test_the_description_has_the_perception_graph_and_its_options():
    names = [n.name for n in graph.graph_nodes()]
    assert names == ['beacon_detector', 'beacon_tracker_a', 'beacon_tracker_b', 'localizer']
    everything = [n.name for n in graph.graph_nodes(**{o: True for o in graph.OPTIONS})]
    assert everything == ['camera'] + names + ['rectifier', 'base_driver', 'pose_fusion',
                                               'navigator', 'debug_view']
    with pytest.raises(ValueError, match='unknown graph option'):
        graph.graph_nodes(with_lidar=True)


def test_a_section_for_the_node_in_any_namespace_is_its_own(tmp_path):
    path = tmp_path / 'graph.yaml'
    path.write_text('/**:\n  ros__parameters:\n    seed: 5\n'
                    '/**/beacon_tracker_b:\n  ros__parameters:\n    seed: 7\n    n: 1\n'
                    'beacon_tracker_b:\n  ros__parameters:\n    n: 2\n')
    assert graph.load_params_file(str(path)) == {'**': {'seed': 5},
                                                 'beacon_tracker_b': {'seed': 7, 'n': 2}}
    assert graph.resolved_parameters(graph.graph_node('beacon_tracker_b'), [str(path)]) == {
        'seed': 7, 'n': 2}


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


def test_the_feedback_edges_are_the_topics_the_predicting_nodes_subscribe():
    from omni_common.frame_status import POSE_STATUS_TOPIC
    from omni_tracker.messages import ODOMETRY_TOPIC, ROBOT_POSE_TOPIC
    everything = {n.name for n in graph.graph_nodes(**{o: True for o in graph.OPTIONS})}
    topics = {}
    for publisher, topic, subscribers in graph.FEEDBACK:
        assert publisher in everything and set(subscribers) <= everything
        # relative: follows a namespaced graph (-r __ns:=/agv1 moves the whole robot)
        assert not topic.startswith('/')
        topics.setdefault(publisher, set()).add(topic)
    assert topics == {'localizer': {ROBOT_POSE_TOPIC, POSE_STATUS_TOPIC},
                      'base_driver': {ODOMETRY_TOPIC}}
