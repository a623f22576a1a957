"""SerialLink (pyserial) against PtyPort over a real pseudo-terminal: data, unplug, replug."""
import os
import time

import pytest

from agv_base_driver import protocol as p
from agv_base_driver.pty_port import LinkPathError, PtyPort
from agv_base_driver.serial_link import SerialLink


def _read_until(link, n, timeout=2.0):
    data = b''
    deadline = time.monotonic() + timeout
    while len(data) < n and time.monotonic() < deadline:
        data += link.read()
        time.sleep(0.005)
    return data


@pytest.fixture
def pty(tmp_path):
    port = PtyPort(str(tmp_path / 'ttyAGV'))
    port.plug()
    yield port
    port.close()


def test_bytes_both_ways_through_the_symlink(pty):
    link = SerialLink(pty.link_path)
    assert link.try_open() and link.is_open
    frame = p.encode_frame(p.WheelVelocity(1.0, -1.0), 3)
    assert link.write(frame)
    deadline = time.monotonic() + 2.0
    got = b''
    while len(got) < len(frame) and time.monotonic() < deadline:
        got += pty.read()
    assert got == frame  # raw mode: no echo, no newline translation
    pty.write(frame)
    assert _read_until(link, len(frame)) == frame
    link.close()


def test_unplug_closes_the_link_and_replug_reopens_it(pty):
    link = SerialLink(pty.link_path, initial_backoff=0.05, max_backoff=0.2)
    assert link.try_open()
    pty.unplug()
    assert not os.path.lexists(pty.link_path)
    deadline = time.monotonic() + 1.0
    while link.is_open and time.monotonic() < deadline:
        link.read()
        link.write(b'x')
    assert not link.is_open and link.disconnects == 1
    assert 'failed' in link.last_error
    assert not link.try_open()  # backoff, then the device is missing
    time.sleep(0.06)
    assert not link.try_open() and 'cannot open' in link.last_error
    pty.plug()
    deadline = time.monotonic() + 1.0
    while not link.try_open() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert link.is_open
    pty.write(b'hello')
    assert _read_until(link, 5) == b'hello'
    link.close()


def test_missing_port_never_raises_and_backs_off():
    now = [0.0]
    link = SerialLink('/nonexistent/ttyX', initial_backoff=0.1, max_backoff=0.4,
                      clock=lambda: now[0])
    attempts = []
    for step in range(200):
        now[0] = step * 0.01
        before = link.open_failures
        link.try_open()
        if link.open_failures > before:
            attempts.append(round(now[0], 2))
    # 0.1 doubling, capped at 0.4
    assert attempts[:6] == pytest.approx([0.0, 0.1, 0.3, 0.7, 1.1, 1.5], abs=0.03)
    assert link.read() == b'' and link.write(b'x') is False


def test_refuses_to_replace_a_regular_file(tmp_path):
    victim = tmp_path / 'precious.txt'
    victim.write_text('recorded data')
    with pytest.raises(LinkPathError):
        PtyPort(str(victim))
    assert victim.read_text() == 'recorded data'
