"""
Fault suite (issue 14): each hostile case against real node processes, with the outcome asserted.

Bad start-up input (a missing, unparsable, 100 kB deeply nested or FIFO parameter file, an
unparsable ``-p``, a FIFO, device or deeply nested calibration file) must end in one ``error:``
line naming the file or argument and exit code 2, never a traceback or a hang. A misspelt
override is warned about (refused with strict_parameters). SIGINT/SIGTERM stop every executable
with exit code 0, and the navigator and the base driver send their stop command first.
"""
import os
import signal
import subprocess
import time

import pytest
from geometry_msgs.msg import Twist
from sensor_msgs.msg import JointState

from omni_common.qos import RELIABLE_QOS
from omni_testing.graph_probe import spin_until, wait_for_node
from omni_testing.processes import find_executable, wait_until

NODES = [('omni_calib', 'rectifier'), ('omni_tracker', 'beacon_detector'),
         ('omni_tracker', 'beacon_tracker'), ('omni_localizer', 'localizer'),
         ('agv_base_driver', 'base_driver'), ('agv_base_driver', 'firmware_sim'),
         ('omni_navigation', 'pose_fusion'), ('omni_navigation', 'navigator'),
         ('omni_sim', 'camera_sim')]
BAG = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'bags',
                   'stress_occlusion_short')
DEPTH = 25_000  # '[' * DEPTH + ']' * DEPTH: 50 kB; with the mapping case over 100 kB in all


@pytest.fixture(scope='module')
def hostile(tmp_path_factory):
    """Hostile files: deep YAML (params and calibration), a FIFO, an unparsable file."""
    root = tmp_path_factory.mktemp('hostile')
    files = {'deep_params': root / 'deep_params.yaml', 'deep_calibration': root / 'deep.yaml',
             'unparsable': root / 'unparsable.yaml', 'fifo': root / 'fifo.yaml',
             'not_params': root / 'list.yaml'}
    files['deep_params'].write_text('/**:\n  ros__parameters:\n    lens_height: '
                                    + '[' * DEPTH + ']' * DEPTH + '\n')
    files['deep_calibration'].write_text('schema_version: 2\ncamera_model: '
                                         + '{a: ' * DEPTH + '1' + '}' * DEPTH + '\n')
    assert files['deep_params'].stat().st_size + files['deep_calibration'].stat().st_size > 1e5
    files['unparsable'].write_text('/**:\n  ros__parameters: {lens_height: [1, 2\n')
    files['not_params'].write_text('- 1\n- 2\n')
    os.mkfifo(files['fifo'])  # nobody ever writes: opening it for reading would block for ever
    return {key: str(path) for key, path in files.items()}


def run_concurrently(commands, timeout=120):
    """Run every command at once; ``[(returncode, stdout + stderr), ...]`` (a hang fails)."""
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              stdin=subprocess.DEVNULL) for cmd in commands]
    results = []
    for proc, cmd in zip(procs, commands):
        try:
            output, _ = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            output, _ = proc.communicate()
            pytest.fail('%s hung: %s' % (' '.join(cmd), output))
        results.append((proc.returncode, output))
    return results


def assert_one_error_line(returncode, output, names, command):
    lines = [line for line in output.splitlines() if line.strip()]
    assert returncode == 2, (command, returncode, output)
    assert 'Traceback' not in output and len(lines) == 1, (command, output)
    assert 'error:' in lines[0] and names in lines[0], (command, lines[0])


def test_every_node_refuses_a_deep_params_file_in_one_line(hostile):
    commands = [[find_executable(package, exe), '--ros-args', '--params-file',
                 hostile['deep_params']] for package, exe in NODES]
    for command, (returncode, output) in zip(commands, run_concurrently(commands)):
        assert_one_error_line(returncode, output, hostile['deep_params'], command)
        assert 'nest' in output, output


CASES = [
    (['--params-file', '/no/such/params.yaml'], '/no/such/params.yaml'),
    (['--params-file', 'unparsable'], 'unparsable'),
    (['--params-file', 'fifo'], 'fifo'),
    (['--params-file', 'not_params'], 'not_params'),
    (['-p', 'lens_height:=[1, 2'], '-p lens_height:=[1, 2'),
    (['-p', 'lens_height:=-3.0'], 'lens_height'),
    (['-p', 'calibration_file:=deep_calibration'], 'deep_calibration'),
    (['-p', 'calibration_file:=fifo'], 'fifo'),
    (['-p', 'calibration_file:=/dev/zero'], '/dev/zero'),
]


def test_bad_arguments_and_hostile_files_are_one_line_and_exit_2(hostile):
    def resolve(arg):
        if ':=' in arg:
            name, _, value = arg.partition(':=')
            return '%s:=%s' % (name, hostile.get(value, value))
        return hostile.get(arg, arg)
    localizer = find_executable('omni_localizer', 'localizer')
    commands = [[localizer, '--ros-args'] + [resolve(a) for a in args] for args, _ in CASES]
    results = run_concurrently(commands)
    for (args, names), command, (returncode, output) in zip(CASES, commands, results):
        assert_one_error_line(returncode, output, resolve(names), command)


def test_tools_refuse_hostile_files_in_one_line(hostile, tmp_path):
    bag = tmp_path / 'bag'
    bag.mkdir()
    os.mkfifo(bag / 'metadata.yaml')
    commands = [
        [find_executable('omni_lab', 'bag_eval'), BAG, '--params',
         hostile['deep_params']],
        [find_executable('omni_lab', 'bag_eval'), BAG, '--params',
         hostile['fifo']],
        [find_executable('omni_lab', 'bag_eval'), BAG,
         '--calibration', hostile['deep_calibration']],
        [find_executable('omni_bringup', 'replay'), str(bag)],
    ]
    for command, (returncode, output) in zip(commands, run_concurrently(commands)):
        lines = [line for line in output.splitlines() if line.strip()]
        assert returncode != 0 and 'Traceback' not in output and len(lines) == 1, \
            (command, output)
        assert 'error' in lines[0].lower(), (command, lines[0])


def test_misspelt_override_warned_and_refused_when_strict(node_processes):
    tracker = node_processes.start('omni_tracker', 'beacon_tracker',
                                   ros_args=['-p', 'n_particle:=-5', '-p', 'sed:=3'])
    strict = node_processes.start('omni_tracker', 'beacon_tracker', node_name='strict_tracker',
                                  ros_args=['-p', 'n_particle:=-5', '-p',
                                            'strict_parameters:=true'])
    assert wait_until(lambda: 'no parameter of' in tracker.log() or not tracker.alive(),
                      60), tracker.log()
    assert tracker.alive(), tracker.log()
    warning = next(line for line in tracker.log().splitlines() if 'no parameter' in line)
    assert "'n_particle' (did you mean 'n_particles'?)" in warning
    assert "'sed' (did you mean 'seed'?)" in warning, warning
    assert strict.popen.wait(60) == 2, strict.log()
    lines = [line for line in strict.log().splitlines() if line.strip()]
    assert len(lines) == 1 and "'n_particle'" in lines[0] and 'strict' in lines[0], lines


class StopProbe:
    """The probe side of the stop test: teleop in, /cmd_vel and wheel commands recorded."""

    def __init__(self, node):
        self.node = node
        self.cmd_vel = []        # (monotonic time, linear x)
        self.wheels = []         # (monotonic time, max |wheel velocity|)
        self.teleop = node.create_publisher(Twist, '/cmd_vel_teleop', RELIABLE_QOS)
        self.cmd_pub = node.create_publisher(Twist, '/cmd_vel', RELIABLE_QOS)
        self.drive_teleop = True
        self.drive_cmd_vel = False
        node.create_subscription(Twist, '/cmd_vel', lambda m: self.cmd_vel.append(
            (time.monotonic(), m.linear.x)), RELIABLE_QOS)
        node.create_subscription(JointState, '/firmware_sim/wheel_command',
                                 lambda m: self.wheels.append(
                                     (time.monotonic(), max(map(abs, m.velocity), default=0.0))),
                                 RELIABLE_QOS)
        node.create_timer(0.05, self.tick)

    def tick(self):
        moving = Twist()
        moving.linear.x = 0.2
        if self.drive_teleop:
            self.teleop.publish(moving)
        if self.drive_cmd_vel:
            self.cmd_pub.publish(moving)


def _stop_and_wait(proc, sig, ros_node):
    at = time.monotonic()
    proc.popen.send_signal(sig)
    spin_until(ros_node, lambda: not proc.alive(), 30)
    return at, proc.popen.wait(5)


def test_sigint_and_sigterm_stop_every_executable_cleanly_after_the_stop_command(
        node_processes, ros_node, tmp_path):
    probe = StopProbe(ros_node)
    link = str(tmp_path / 'ttyAGV')
    started = {}
    started['firmware_sim'] = node_processes.start('agv_base_driver', 'firmware_sim',
                                                   args=['--link', link])
    assert wait_until(lambda: os.path.exists(link) or not started['firmware_sim'].alive(), 60), \
        started['firmware_sim'].log()
    # no watchdog: a zero wheel command after the signal can only be the shutdown's
    started['base_driver'] = node_processes.start('agv_base_driver', 'base_driver',
                                                  params={'port': link, 'cmd_vel_timeout': 0.0})
    started['navigator'] = node_processes.start(
        'omni_navigation', 'navigator',
        params={'initial_mode': 'remote', 'taught_path_file': str(tmp_path / 'taught.yaml')})
    for package, exe in NODES:
        if exe not in started:
            params = {'rate': 1.0} if exe == 'camera_sim' else None
            started[exe] = node_processes.start(package, exe, params=params)
    started['replay'] = node_processes.start('omni_bringup', 'replay',
                                             [BAG, '--loop', '--quiet'])
    started['record'] = node_processes.start('omni_bringup', 'record',
                                             [str(tmp_path / 'recorded'), '--topics',
                                              '/navigator/mode', '--quiet'])
    for name in ('firmware_sim', 'base_driver', 'navigator', 'rectifier', 'beacon_detector',
                 'beacon_tracker', 'localizer', 'pose_fusion', 'camera_sim', 'omni_replay',
                 'omni_record'):
        assert wait_for_node(ros_node, '/' + name, 90), (name, node_processes.dump_logs())

    # navigator in remote mode passes the teleop on; the last /cmd_vel it sends must be zero
    assert spin_until(ros_node, lambda: sum(v > 0.1 for _, v in probe.cmd_vel) >= 3, 60), \
        node_processes.dump_logs()
    at, code = _stop_and_wait(started['navigator'], signal.SIGINT, ros_node)
    assert code == 0, started['navigator'].log()
    assert spin_until(ros_node, lambda: any(t > at and v == 0.0 for t, v in probe.cmd_vel), 10), \
        probe.cmd_vel[-5:]
    assert probe.cmd_vel[-1][1] == 0.0, probe.cmd_vel[-5:]

    # base driver driving on the probe's /cmd_vel: it commands zero wheels before it exits
    probe.drive_teleop, probe.drive_cmd_vel = False, True
    assert spin_until(ros_node, lambda: sum(v > 0.1 for _, v in probe.wheels) >= 3, 60), \
        node_processes.dump_logs()
    at, code = _stop_and_wait(started['base_driver'], signal.SIGTERM, ros_node)
    assert code == 0, started['base_driver'].log()
    assert spin_until(ros_node, lambda: any(t > at and v == 0.0 for t, v in probe.wheels), 10), \
        probe.wheels[-5:]
    probe.drive_cmd_vel = False

    rest = [name for name in started if name not in ('navigator', 'base_driver')]
    for i, name in enumerate(rest):
        started[name].popen.send_signal(signal.SIGINT if i % 2 == 0 else signal.SIGTERM)
    for name in rest:
        assert started[name].popen.wait(30) == 0, (name, started[name].log())
    for name, proc in started.items():
        assert 'Traceback' not in proc.log(), (name, proc.log())
