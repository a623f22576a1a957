"""Every command-line tool answers bad input with one clear line and a non-zero exit."""
import subprocess

import pytest

from omni_testing.processes import find_executable

CASES = [
    ('omni_bringup', 'replay', ['/no/such/bag']),
    ('omni_bringup', 'record', ['/no/such/folder/bag', '--all', '--quiet']),
    ('omni_lab', 'parameter_docs', ['--check', '/no/such/PARAMETERS.md']),
    ('omni_calib', 'calibrate',
     ['--bag', '/no/such/bag', '--out', '/tmp/omni-never-written.yaml']),
    ('omni_lab', 'bag_eval', ['/no/such/bag']),
    ('omni_lab', 'demo', ['--rate', '0']),
    ('omni_lab', 'compare_trackers', ['--bag', '/no/such/bag']),
    ('omni_lab', 'evaluate_tracking', ['/no/such/bag']),
    ('omni_sim', 'generate_bags', ['--bags', 'no_such_bag', '--out', '/tmp']),
    ('omni_lab', 'closed_loop', ['--width', '-1']),
    ('omni_bringup', 'calibrate_mounting', ['/no/such/bag', '--out', '/tmp/omni-never.yaml']),
]


@pytest.mark.parametrize('package, executable, args', CASES, ids=[c[1] for c in CASES])
def test_bad_input_is_one_line_and_nonzero(package, executable, args):
    result = subprocess.run([find_executable(package, executable)] + args, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode != 0
    assert 'Traceback' not in result.stderr, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert executable in lines[0] or 'error' in lines[0].lower(), lines[0]
