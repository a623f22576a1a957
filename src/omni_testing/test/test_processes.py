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
