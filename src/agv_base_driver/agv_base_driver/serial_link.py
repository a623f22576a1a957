"""
A serial port that never raises: open with exponential backoff, read/write, close on errors.

No ROS here. Every failure (missing device, permission, device unplugged mid-read, a hung-up
pty) closes the port and schedules a reopen; the caller only sees ``is_open`` change and
``last_error`` explain why.
"""
import errno
import os
import time

import serial

WRITE_TIMEOUT = 0.02  # s: a stuck port must not stall the node's executor for longer


class SerialLink:
    def __init__(self, port, baudrate=115200, initial_backoff=0.1, max_backoff=1.0,
                 factory=None, clock=time.monotonic):
        self.port = port
        self.baudrate = baudrate
        self.initial_backoff = initial_backoff
        self.max_backoff = max_backoff
        self._factory = factory or self._open_pyserial
        self._clock = clock
        self._serial = None
        self._backoff = initial_backoff
        self._next_attempt = -float('inf')
        self.last_error = ''
        self.open_failures = 0
        self.disconnects = 0
        self.tx_overflows = 0

    def _open_pyserial(self):
        port = serial.Serial(self.port, self.baudrate, timeout=0, write_timeout=WRITE_TIMEOUT,
                             exclusive=True)
        port.reset_input_buffer()  # bytes queued before we opened belong to nobody
        return port

    @property
    def is_open(self):
        return self._serial is not None

    def try_open(self):
        """Open if closed and the backoff has elapsed; True only on the call that opened it."""
        if self._serial is not None:
            return False
        now = self._clock()
        if now < self._next_attempt:
            return False
        try:
            self._serial = self._factory()
        except (serial.SerialException, OSError, ValueError) as exc:
            self.open_failures += 1
            self.last_error = 'cannot open %s: %s' % (self.port, _reason(exc))
            self._next_attempt = now + self._backoff
            self._backoff = min(2.0 * self._backoff, self.max_backoff)
            return False
        self._backoff = self.initial_backoff
        self.last_error = ''
        return True

    def read(self):
        """Whatever bytes are waiting (possibly b''); on a dead port: close and return b''."""
        if self._serial is None:
            return b''
        try:
            data = self._serial.read(4096)
        except (serial.SerialException, OSError) as exc:
            self._fail('read failed: %s' % _reason(exc))
            return b''
        return data

    def write(self, data):
        if self._serial is None or not data:
            return False
        try:
            self._serial.write(data)
        except serial.SerialTimeoutException:
            self.tx_overflows += 1  # the far end is not draining; drop, the decoder resyncs
            return False
        except (serial.SerialException, OSError) as exc:
            self._fail('write failed: %s' % _reason(exc))
            return False
        return True

    def close(self, reason='closed'):
        if self._serial is not None:
            try:
                self._serial.close()
            except (serial.SerialException, OSError):
                pass
            self._serial = None
            self.last_error = reason
            # Reopen promptly: a replugged device should come back fast.
            self._backoff = self.initial_backoff
            self._next_attempt = self._clock() + self.initial_backoff

    def _fail(self, reason):
        self.disconnects += 1
        self.close(reason)


def _reason(exc):
    if isinstance(exc, OSError) and exc.errno is not None:
        return '%s (%s)' % (os.strerror(exc.errno), errno.errorcode.get(exc.errno, exc.errno))
    return ' '.join(str(exc).split()) or type(exc).__name__
