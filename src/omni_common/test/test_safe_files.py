"""Hostile files (FIFO, device, directory, deep nesting, huge) give one SafeFileError each."""
import os

import pytest

from omni_common.safe_files import (MAX_YAML_DEPTH, check_regular_file, load_yaml_file,
                                    open_regular_file, output_problem, parse_yaml, SafeFileError)

DEPTH = 25_000  # 100 kB of nesting


def test_plain_yaml_loads(tmp_path):
    path = tmp_path / 'ok.yaml'
    path.write_text('a: [1, 2.5, {b: c}]\nd: &x [1]\ne: *x\n')
    assert load_yaml_file(path) == {'a': [1, 2.5, {'b': 'c'}], 'd': [1], 'e': [1]}


BLOCK = ''.join(' ' * i + 'k:\n' for i in range(200)) + ' ' * 200 + '1\n'


@pytest.mark.parametrize('text', ['x: ' + '[' * DEPTH + ']' * DEPTH,
                                  'x: ' + '{a: ' * DEPTH + '1' + '}' * DEPTH, BLOCK],
                         ids=['flow-sequences', 'flow-mappings', 'block-mappings'])
def test_deep_nesting_is_one_error_not_a_recursion_error(tmp_path, text):
    path = tmp_path / 'deep.yaml'
    path.write_text(text)
    with pytest.raises(SafeFileError, match='deep|nesting') as info:
        load_yaml_file(path)
    assert str(path) in str(info.value) and '\n' not in str(info.value)


def test_nesting_up_to_the_limit_is_fine():
    depth = MAX_YAML_DEPTH - 1
    assert parse_yaml('[' * depth + ']' * depth, 'w') == eval('[' * depth + ']' * depth)


def test_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / 'calibration.yaml'
    os.mkfifo(fifo)
    # no writer ever opens it: a blocking open() would wait for ever
    for reader in (check_regular_file, open_regular_file, load_yaml_file):
        with pytest.raises(SafeFileError, match='is a FIFO, not a regular file'):
            reader(fifo)


@pytest.mark.parametrize('path, kind', [('/dev/zero', 'a device'), ('/dev/null', 'a device'),
                                        ('/tmp', 'a directory')])
def test_devices_and_directories_are_refused(path, kind):
    with pytest.raises(SafeFileError, match='is %s, not a regular file' % kind):
        load_yaml_file(path)


def test_missing_huge_binary_and_invalid_files(tmp_path):
    with pytest.raises(SafeFileError, match='cannot read: No such file'):
        load_yaml_file(tmp_path / 'missing.yaml')
    big = tmp_path / 'big.yaml'
    big.write_text('a: 1\n' * 100)
    with pytest.raises(SafeFileError, match='500 bytes, more than the 100 accepted'):
        load_yaml_file(big, max_bytes=100)
    binary = tmp_path / 'binary.yaml'
    binary.write_bytes(b'\x00\xff\xfe')
    with pytest.raises(SafeFileError, match='not UTF-8'):
        load_yaml_file(binary)
    evil = tmp_path / 'evil.yaml'
    evil.write_text('a: !!python/object/apply:os.system ["true"]\n')
    with pytest.raises(SafeFileError, match='not valid YAML'):
        load_yaml_file(evil)


def test_an_output_file_is_never_replaced_unasked(tmp_path):
    recorded = tmp_path / 'report.json'
    assert output_problem(None, False, '--force') is None
    assert output_problem(str(recorded), False, '--force') is None
    recorded.write_text('kept')
    problem = output_problem(str(recorded), False, '--force')
    assert 'not overwriting' in problem and '--force' in problem and '\n' not in problem
    assert output_problem(str(recorded), True, '--force') is None
    assert 'does not exist' in output_problem(str(tmp_path / 'no' / 'x.json'), True, '--force')
    assert recorded.read_text() == 'kept'
