import signal
import subprocess
import sys

import pytest

from omni_testing.processes import NodeProcesses, find_executable, wait_until


def test_missing_executable_is_reported_clearly():
    with pytest.raises(FileNotFoundError, match='not found on AMENT_PREFIX_PATH'):
        find_executable('no_such_pkg', 'no_such_exe')


def test_start_command_logs_and_stops(tmp_path):
    procs = NodeProcesses(tmp_path)
    proc = procs.start_command([sys.executable, '-c',
                                'print("hello", flush=True); import time; time.sleep(30)'],
                               name='sleeper')
    assert wait_until(lambda: 'hello' in proc.log(), 10)
    assert proc.alive()
    procs.stop_all()
    assert not proc.alive()


DRIVER = '''
import sys, time
from omni_testing.processes import NodeProcesses
procs = NodeProcesses(sys.argv[1])
try:
    child = procs.start_command([sys.executable, '-c', 'import time; time.sleep(300)'], 'child')
    print(child.pid, flush=True)
    time.sleep(300)
except KeyboardInterrupt:
    print('interrupted', flush=True)
finally:
    procs.stop_all()
'''


def test_sigterm_to_the_starting_process_stops_its_children(tmp_path):
    """A tool like bag_eval killed with SIGTERM leaves no node running (they have own sessions)."""
    import os
    import signal
    import subprocess
    driver = subprocess.Popen([sys.executable, '-c', DRIVER, str(tmp_path)],
                              stdout=subprocess.PIPE, text=True)
    child = int(driver.stdout.readline())
    driver.send_signal(signal.SIGTERM)
    output, _ = driver.communicate(timeout=30)
    assert 'interrupted' in output
    assert wait_until(lambda: not os.path.exists('/proc/%d' % child)
                      or open('/proc/%d/stat' % child).read().split()[2] == 'Z', 10)


def test_children_take_sigint_where_the_starter_ignored_it(tmp_path):
    """Started from ``make test &`` (SIGINT ignored), the nodes must still stop on SIGINT."""
    starter = subprocess.run(
        [sys.executable, '-c', 'import signal, sys\n'
         'signal.signal(signal.SIGINT, signal.SIG_IGN)\n'
         'from omni_testing.processes import NodeProcesses\n'
         'procs = NodeProcesses(sys.argv[1])\n'
         'child = procs.start_command([sys.executable, "-c", "import time; time.sleep(60)"], '
         '"child")\n'
         'print(child.pid, flush=True)\n'
         'print(child.stop(signal.SIGINT, 10.0), flush=True)\n', str(tmp_path)],
        capture_output=True, text=True, timeout=60)
    assert starter.returncode == 0, starter.stderr
    # KeyboardInterrupt (exit 1 or -SIGINT), not the SIGABRT / SIGKILL the stop escalates to
    assert starter.stdout.split()[1] in ('1', str(-signal.SIGINT)), starter.stdout


def test_a_hung_process_writes_its_stacks_before_it_is_killed(tmp_path):
    procs = NodeProcesses(tmp_path)
    proc = procs.start_command([sys.executable, '-c',
                                'import signal, time\n'
                                'signal.signal(signal.SIGINT, signal.SIG_IGN)\n'
                                'print("ready", flush=True)\n'
                                'def stuck_here():\n'
                                '    time.sleep(60)\n'
                                'stuck_here()\n'], name='hung')
    assert wait_until(lambda: 'ready' in proc.log(), 10)
    proc.popen.send_signal(signal.SIGINT)
    assert proc.wait_for_exit(0.5) is None
    assert not proc.alive()
    assert 'stuck_here' in proc.log()
