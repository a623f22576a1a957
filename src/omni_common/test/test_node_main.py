"""The shared node main(): ROS arguments checked before rcl, overrides matched to declarations."""
import contextlib
import signal
from types import SimpleNamespace

import pytest

from omni_common.node_main import (ArgumentError, Overrides, parse_override, read_params_file,
                                   ros_arguments, unmatched_overrides)


def test_ros_arguments_are_the_ros_args_sections():
    argv = ['exe', '--link', 'x', '--ros-args', '-p', 'a:=1', '--', 'tail', '--ros-args', '-r',
            'b:=c']
    assert ros_arguments(argv) == ['-p', 'a:=1', '-r', 'b:=c']


@pytest.mark.parametrize('rule, expected', [
    ('n_particles:=500', (None, 'n_particles', 500)),
    ('beacon_tracker_a:seed:=3', ('beacon_tracker_a', 'seed', 3)),
    ('camera_k:=[0.1, 0.2]', (None, 'camera_k', [0.1, 0.2])),
    ('name:=', (None, 'name', None)),
])
def test_good_overrides_parse(rule, expected):
    assert parse_override(rule) == expected


@pytest.mark.parametrize('rule, message', [
    ('foo', 'written name:=value'), (':=3', 'written name:=value'),
    ('lens_height:=[1,2', "the value '\\[1,2' is not valid YAML"),
])
def test_bad_overrides_name_the_argument(rule, message):
    with pytest.raises(ArgumentError, match=message) as info:
        parse_override(rule)
    assert str(info.value).startswith('-p %s' % rule)


def test_params_file_sections_and_nested_namespaces(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters: {lens_height: 1.0}\n'
                    'beacon_tracker_a:\n  ros__parameters: {n_particle: 5, nested: {x: 1}}\n'
                    'robot:\n  localizer:\n    ros__parameters: {map_frame: m}\n')
    assert read_params_file(path) == {'/**': {'lens_height': 1.0},
                                      'beacon_tracker_a': {'n_particle': 5, 'nested.x': 1},
                                      'robot/localizer': {'map_frame': 'm'}}


@pytest.mark.parametrize('text, message', [
    ('- a\n- b\n', 'top level must map node names'),
    ('node: {x: 1}\n', "entry 'node/x' needs a ros__parameters mapping"),
    ('node: {ros__parameters: [1]}\n', "entry 'node' needs a ros__parameters mapping"),
])
def test_bad_params_files_name_the_file(tmp_path, text, message):
    path = tmp_path / 'p.yaml'
    path.write_text(text)
    with pytest.raises(ArgumentError, match=message) as info:
        read_params_file(path)
    assert str(info.value).startswith('--params-file %s' % path)


def _node(name, declared):
    return SimpleNamespace(get_name=lambda: name, get_fully_qualified_name=lambda: '/' + name,
                           _parameters=dict.fromkeys(declared))


def test_only_overrides_addressed_to_the_node_are_checked(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters: {lens_height: 1.0}\n'
                    '/beacon_tracker_a:\n  ros__parameters: {n_particle: 5, seed: 1}\n'
                    'localizer:\n  ros__parameters: {map_frmae: m}\n')
    overrides = Overrides(['exe', '--ros-args', '--params-file', str(path), '-p', 'sed:=1',
                           '-p', 'localizer:oops:=2', '-p', 'beacon_tracker_a:seeed:=3'])
    tracker = _node('beacon_tracker_a', ['n_particles', 'seed'])
    localizer = _node('localizer', ['map_frame', 'lens_height'])
    # '/**' entries are shared by all nodes: lens_height is no typo for the tracker
    assert unmatched_overrides(tracker, overrides) == ['n_particle', 'sed', 'seeed']
    assert unmatched_overrides(localizer, overrides) == ['map_frmae', 'oops', 'sed']


def test_a_section_for_the_node_in_any_namespace_is_its_own(tmp_path):
    # how the workspace's files address nodes ('/**/name'), so that __ns moves a robot
    path = tmp_path / 'p.yaml'
    path.write_text('/**/localizer:\n  ros__parameters: {map_frmae: m, map_frame: m}\n'
                    '/**:\n  ros__parameters: {lens_hieght: 1.0}\n')
    overrides = Overrides(['exe', '--ros-args', '--params-file', str(path)])
    namespaced = SimpleNamespace(get_name=lambda: 'localizer',
                                 get_fully_qualified_name=lambda: '/agv1/localizer',
                                 _parameters=dict.fromkeys(['map_frame']))
    assert unmatched_overrides(namespaced, overrides) == ['map_frmae']
    assert unmatched_overrides(_node('beacon_detector', []), overrides) == []


@pytest.mark.parametrize('argv, message', [
    (['--params-file'], '--params-file needs a file name'),
    (['-p'], '-p needs name:=value'),
    (['--log-level', 'loud'], '--log-level loud: the level must be one of'),
    (['--params-file', '/no/such.yaml'], '--params-file /no/such.yaml: cannot read'),
])
def test_bad_arguments_are_refused_before_rcl(argv, message):
    with pytest.raises(ArgumentError, match=message):
        Overrides(['exe', '--ros-args'] + argv)


@contextlib.contextmanager
def signal_handlers_restored():
    """Give SIGINT/SIGTERM and the wakeup fd back after run_nodes took them (same process)."""
    previous = {number: signal.getsignal(number) for number in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        signal.set_wakeup_fd(-1)
        for number, handler in previous.items():
            signal.signal(number, handler)


def test_run_nodes_spins_each_node_on_its_own_thread_and_closes_them_all():
    """Two nodes: each one's callbacks on a thread of its own; SIGTERM stops both, exit 0."""
    import os
    import threading

    import rclpy
    from omni_common.node_main import POLL_ATTRIBUTE, run_nodes

    threads = {'first': set(), 'second': set(), 'polled': set()}
    closed = []
    stopping = threading.Event()

    def factory(nodes):
        for name in threads:
            node = rclpy.create_node('run_nodes_' + name)
            node.close = (lambda name=name: closed.append(name))
            if name == 'polled':
                setattr(node, POLL_ATTRIBUTE, 0.01)
            node.create_timer(0.01, lambda name=name: tick(name))
            nodes.append(node)

    def tick(name):
        threads[name].add(threading.get_ident())
        if all(threads.values()) and not stopping.is_set():
            stopping.set()
            os.kill(os.getpid(), signal.SIGTERM)

    with signal_handlers_restored():
        assert run_nodes(factory, ['run_nodes_test']) == 0
    assert closed == list(threads)
    (first,), (second,), (polled,) = threads.values()
    assert len({first, second, polled}) == 3
    assert first == threading.get_ident()      # the first node spins in the calling thread


def test_a_failing_callback_stops_every_node_and_is_raised():
    import rclpy
    from omni_common.node_main import run_nodes

    closed = []

    def factory(nodes):
        for name in ('quiet', 'failing'):
            node = rclpy.create_node('run_nodes_' + name)
            node.close = (lambda name=name: closed.append(name))
            nodes.append(node)
        nodes[1].create_timer(0.01, lambda: 1 / 0)

    with signal_handlers_restored():
        with pytest.raises(ZeroDivisionError):
            run_nodes(factory, ['run_nodes_test'])
    assert closed == ['quiet', 'failing']


def test_a_refusal_destroys_every_node_built_including_the_refusing_one():
    import rclpy
    from rclpy.node import Node
    from omni_common.node_main import run_nodes
    from omni_common.params import ParameterError

    destroyed = []

    class Refusing(Node):
        def __init__(self):
            super().__init__('run_nodes_refusing')
            raise ParameterError('calibration_file: refused')

        def destroy_node(self):
            destroyed.append(self.get_name())
            return super().destroy_node()

    def factory(nodes):
        built = rclpy.create_node('run_nodes_built')
        real_destroy = built.destroy_node
        built.destroy_node = (lambda: destroyed.append(built.get_name()) or real_destroy())
        nodes.append(built)
        nodes.append(Refusing())

    with signal_handlers_restored():
        # argv given: the code comes back (as the executable, the process ends with it)
        assert run_nodes(factory, ['run_nodes_test']) == 2
    assert destroyed == ['run_nodes_built', 'run_nodes_refusing']
