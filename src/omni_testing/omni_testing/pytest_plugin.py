"""
pytest plugin: confines DDS to this machine before any test touches rclpy.

Loaded from each test folder's conftest.py (``pytest_plugins = ['omni_testing.pytest_plugin']``).
Every session gets the workspace's loopback profile (shared memory + UDP on 127.0.0.1 only), a
private domain id and a throwaway ROS_HOME, even when pytest is started by hand outside
``tools/ros_env``; the processes the tests start inherit it.
"""
import os
import random
import shutil
import tempfile

import pytest

from omni_testing.processes import NodeProcesses

_PROFILE_RELATIVE = os.path.join('share', 'omni_bringup', 'config', 'fastdds_localhost_shm.xml')


def _find_localhost_profile():
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        candidate = os.path.join(prefix, _PROFILE_RELATIVE)
        if prefix and os.path.isfile(candidate):
            return candidate
    here = os.path.dirname(os.path.abspath(__file__))
    source_tree = os.path.join(here, '..', '..', 'omni_bringup', 'config',
                               'fastdds_localhost_shm.xml')
    return os.path.abspath(source_tree) if os.path.isfile(source_tree) else None


def isolate_dds(environ=os.environ):
    """
    Set the loopback profile, a private domain and a temporary ROS_HOME; return the temp dir.

    With the profile the discovery range is SYSTEM_DEFAULT, so the profile's transports stay the
    only ones (LOCALHOST makes rmw_fastrtps bind UDP on 0.0.0.0 and the external address too).
    Without it (the profile not found) LOCALHOST is the best the middleware offers.
    """
    environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    for variable in ('ROS_STATIC_PEERS', 'ROS_LOCALHOST_ONLY', 'ROS_DISCOVERY_SERVER'):
        environ.pop(variable, None)
    # A fresh domain for every session: concurrent test runs on one machine must not cross-talk.
    environ['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 100))
    ros_home = tempfile.mkdtemp(prefix='omni-pytest-ros-')
    environ['ROS_HOME'] = ros_home
    environ['ROS_LOG_DIR'] = os.path.join(ros_home, 'log')
    profile = _find_localhost_profile()
    if profile:
        environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = profile
        environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SYSTEM_DEFAULT'
    else:
        environ.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
        environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return ros_home


def pytest_configure(config):
    config._omni_ros_home = isolate_dds()


def pytest_unconfigure(config):
    shutil.rmtree(getattr(config, '_omni_ros_home', ''), ignore_errors=True)


def pytest_report_header(config):
    return ('DDS: discovery=%s domain=%s profile=%s' % (
        os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE'), os.environ.get('ROS_DOMAIN_ID'),
        os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', 'default')))


@pytest.fixture
def node_processes(tmp_path):
    """Start ROS executables as separate processes; all are stopped at teardown."""
    procs = NodeProcesses(log_dir=tmp_path)
    yield procs
    procs.stop_all()


@pytest.fixture
def ros_node():
    """Yield an rclpy node in the test process, for probing the graph; context shut down after."""
    from omni_testing.graph_probe import make_probe_node
    node, context, executor = make_probe_node()
    yield node
    executor.shutdown()
    node.destroy_node()
    context.try_shutdown()
