"""
Wire protocol between the host (base_driver) and the motor/servo controller firmware.

Frame layout (all multi-byte payload fields little-endian, CRC big-endian):

    0xAA 0x55 | LEN | TYPE | SEQ | PAYLOAD (LEN bytes) | CRC16 hi | CRC16 lo

CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, xorout 0) over LEN, TYPE, SEQ and
PAYLOAD. Every message type has one fixed payload length, so a frame whose LEN does not match its
TYPE is rejected before its CRC is even looked at. The decoder never trusts a sync pair: on any
failure it drops exactly one byte and searches again, so a real frame hidden behind garbage (or
inside the span a false sync claimed) is still found. See the package README for the tables.
"""
import binascii
import struct
from dataclasses import dataclass, field, fields
from typing import ClassVar, Dict, Tuple

SYNC = b'\xAA\x55'
HEADER_SIZE = 5  # sync(2) + len + type + seq
CRC_SIZE = 2
OVERHEAD = HEADER_SIZE + CRC_SIZE
MAX_PAYLOAD = 32
PROTOCOL_VERSION = 1

# Fault flag bits (Status.faults).
FAULT_ESTOP = 1 << 0
FAULT_CMD_TIMEOUT = 1 << 1
FAULT_STALL_LEFT = 1 << 2
FAULT_STALL_RIGHT = 1 << 3
FAULT_BATTERY_LOW = 1 << 4
FAULT_BATTERY_CRITICAL = 1 << 5
FAULT_OVERCURRENT = 1 << 6
FAULT_RX_ERRORS = 1 << 7
FAULT_NAMES = {
    FAULT_ESTOP: 'estop', FAULT_CMD_TIMEOUT: 'cmd_timeout', FAULT_STALL_LEFT: 'stall_left',
    FAULT_STALL_RIGHT: 'stall_right', FAULT_BATTERY_LOW: 'battery_low',
    FAULT_BATTERY_CRITICAL: 'battery_critical', FAULT_OVERCURRENT: 'overcurrent',
    FAULT_RX_ERRORS: 'rx_errors',
}

# Drive states (Enable.state, Status.drive_state).
DRIVE_DISABLED = 0
DRIVE_ENABLED = 1
DRIVE_ESTOP = 2

NO_ECHO_MM = 0xFFFF  # ultrasonic reading meaning "nothing within range"
RANGE_SENSOR_NAMES = ('front', 'left', 'right', 'rear')
BUMPER_NAMES = ('front', 'rear')


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE; binascii.crc_hqx is exactly this polynomial, unreflected, in C."""
    return binascii.crc_hqx(data, 0xFFFF)


class ProtocolError(ValueError):
    """A payload that cannot be encoded or decoded (wrong size, out-of-range field)."""


@dataclass(frozen=True)
class Message:
    TYPE: ClassVar[int] = -1
    FORMAT: ClassVar[str] = '<'

    def pack(self) -> bytes:
        try:
            return struct.pack(self.FORMAT, *self._fields())
        except struct.error as exc:
            raise ProtocolError('%s: %s' % (type(self).__name__, exc)) from None

    def _fields(self):
        return [getattr(self, f.name) for f in fields(self)]

    @classmethod
    def unpack(cls, payload: bytes):
        if len(payload) != struct.calcsize(cls.FORMAT):
            raise ProtocolError('%s payload must be %d bytes, got %d'
                                % (cls.__name__, struct.calcsize(cls.FORMAT), len(payload)))
        return cls(*struct.unpack(cls.FORMAT, payload))


# ---- host -> controller -------------------------------------------------------------------

@dataclass(frozen=True)
class Heartbeat(Message):
    """Host is alive; the controller echoes nothing, it only refreshes its link watchdog."""

    TYPE: ClassVar[int] = 0x01
    FORMAT: ClassVar[str] = '<I'
    host_time_ms: int = 0


@dataclass(frozen=True)
class WheelVelocity(Message):
    """Wheel angular velocity set-points (rad/s, + = robot forward); refresh the 200 ms timeout."""

    TYPE: ClassVar[int] = 0x02
    FORMAT: ClassVar[str] = '<ff'
    left: float = 0.0
    right: float = 0.0


@dataclass(frozen=True)
class ServoCommand(Message):
    """Servo position set-point (rad) for servo channel ``servo_id``."""

    TYPE: ClassVar[int] = 0x03
    FORMAT: ClassVar[str] = '<Bf'
    servo_id: int = 0
    angle: float = 0.0


@dataclass(frozen=True)
class Enable(Message):
    """Drive state request: DRIVE_DISABLED, DRIVE_ENABLED, DRIVE_ESTOP (latched until ENABLED)."""

    TYPE: ClassVar[int] = 0x04
    FORMAT: ClassVar[str] = '<B'
    state: int = DRIVE_ENABLED


@dataclass(frozen=True)
class VersionRequest(Message):
    """Ask the controller for its Version (handshake after every (re)connect)."""

    TYPE: ClassVar[int] = 0x05
    FORMAT: ClassVar[str] = '<'


# ---- controller -> host -------------------------------------------------------------------

@dataclass(frozen=True)
class Version(Message):
    TYPE: ClassVar[int] = 0x81
    FORMAT: ClassVar[str] = '<BBBBI12s'
    protocol: int = PROTOCOL_VERSION
    major: int = 0
    minor: int = 0
    patch: int = 0
    boot_id: int = 0  # random per firmware boot: a changed id means the counters restarted
    name: bytes = b''

    @classmethod
    def unpack(cls, payload):
        version = super().unpack(payload)
        return cls(*[getattr(version, f.name) for f in fields(version)][:-1],
                   name=version.name.rstrip(b'\0'))

    @property
    def name_str(self):
        return self.name.rstrip(b'\0').decode('ascii', 'replace')


@dataclass(frozen=True)
class Encoders(Message):
    """Cumulative encoder ticks (int32, wrapping) and measured wheel speeds (rad/s)."""

    TYPE: ClassVar[int] = 0x82
    FORMAT: ClassVar[str] = '<Iiiff'
    time_ms: int = 0  # controller uptime, wraps at 2**32
    left_ticks: int = 0
    right_ticks: int = 0
    left_speed: float = 0.0
    right_speed: float = 0.0


@dataclass(frozen=True)
class Status(Message):
    TYPE: ClassVar[int] = 0x83
    FORMAT: ClassVar[str] = '<IfHBBH'
    time_ms: int = 0
    battery_voltage: float = 0.0
    faults: int = 0
    drive_state: int = DRIVE_DISABLED
    servo_count: int = 0
    rx_errors: int = 0  # frames the controller rejected (CRC, length), wraps at 2**16


@dataclass(frozen=True)
class Ranges(Message):
    """Ultrasonic ranges in mm (RANGE_SENSOR_NAMES order, NO_ECHO_MM = nothing) and bumper bits."""

    TYPE: ClassVar[int] = 0x84
    FORMAT: ClassVar[str] = '<IB4H'
    time_ms: int = 0
    bumpers: int = 0
    front_mm: int = NO_ECHO_MM
    left_mm: int = NO_ECHO_MM
    right_mm: int = NO_ECHO_MM
    rear_mm: int = NO_ECHO_MM

    @property
    def ranges_mm(self):
        return (self.front_mm, self.left_mm, self.right_mm, self.rear_mm)


MESSAGE_TYPES: Dict[int, type] = {cls.TYPE: cls for cls in (
    Heartbeat, WheelVelocity, ServoCommand, Enable, VersionRequest,
    Version, Encoders, Status, Ranges)}
PAYLOAD_SIZES: Dict[int, int] = {t: struct.calcsize(cls.FORMAT)
                                 for t, cls in MESSAGE_TYPES.items()}
assert max(PAYLOAD_SIZES.values()) <= MAX_PAYLOAD


def encode_frame(message: Message, seq: int) -> bytes:
    """One complete frame for ``message`` with sequence number ``seq`` (taken mod 256)."""
    payload = message.pack()
    body = bytes((len(payload), message.TYPE, seq & 0xFF)) + payload
    return SYNC + body + struct.pack('>H', crc16(body))


@dataclass(frozen=True)
class Frame:
    seq: int
    message: Message


@dataclass
class DecoderStats:
    frames: int = 0
    crc_errors: int = 0
    length_errors: int = 0  # LEN impossible for TYPE, or unknown TYPE
    payload_errors: int = 0
    skipped_bytes: int = 0  # bytes thrown away while hunting for sync
    seq_gaps: int = 0  # frames missing according to the sequence numbers

    @property
    def errors(self):
        return self.crc_errors + self.length_errors + self.payload_errors


@dataclass
class FrameDecoder:
    """
    Incremental decoder: ``feed(bytes) -> [Frame]``, resynchronising after any garbage.

    A frame is accepted only if sync, LEN for its TYPE, and CRC all check out. A partial frame is
    kept until the rest arrives; ``flush()`` gives up on it (for the end of a stream or a link
    that went quiet) and recovers whatever complete frames follow it.
    """

    stats: DecoderStats = field(default_factory=DecoderStats)
    _buffer: bytearray = field(default_factory=bytearray)
    _last_seq: int = None

    def reset(self):
        self._buffer.clear()
        self._last_seq = None

    @property
    def pending(self):
        return len(self._buffer)

    def feed(self, data: bytes):
        self._buffer += data
        return self._drain(final=False)

    def flush(self):
        frames = self._drain(final=True)
        self.stats.skipped_bytes += len(self._buffer)
        self._buffer.clear()
        return frames

    def _drain(self, final):
        frames = []
        buf = self._buffer
        start = 0
        while True:
            sync_at = buf.find(SYNC, start)
            if sync_at < 0:
                # Keep a trailing 0xAA: it may be the first half of the next sync.
                keep = 1 if start < len(buf) and buf[-1] == SYNC[0] else 0
                self.stats.skipped_bytes += len(buf) - start - keep
                start = len(buf) - keep
                break
            self.stats.skipped_bytes += sync_at - start
            start = sync_at
            if len(buf) - start < HEADER_SIZE:
                if final:
                    start += 1
                    self.stats.skipped_bytes += 1
                    continue
                break
            length, msg_type = buf[start + 2], buf[start + 3]
            if PAYLOAD_SIZES.get(msg_type) != length:
                self.stats.length_errors += 1
                start += 1
                continue
            end = start + HEADER_SIZE + length + CRC_SIZE
            if end > len(buf):
                if final:
                    start += 1
                    self.stats.skipped_bytes += 1
                    continue
                break
            body = bytes(buf[start + 2:end - CRC_SIZE])
            if crc16(body) != (buf[end - 2] << 8 | buf[end - 1]):
                self.stats.crc_errors += 1
                start += 1
                continue
            try:
                message = MESSAGE_TYPES[msg_type].unpack(body[3:])
            except ProtocolError:
                self.stats.payload_errors += 1
                start += 1
                continue
            frames.append(Frame(seq=body[2], message=message))
            self._count_seq(body[2])
            start = end
        del buf[:start]
        return frames

    def _count_seq(self, seq):
        self.stats.frames += 1
        if self._last_seq is not None:
            gap = (seq - self._last_seq - 1) & 0xFF
            if gap < 0x80:  # larger: a duplicate or reordered frame, not a loss
                self.stats.seq_gaps += gap
        self._last_seq = seq


class FrameEncoder:
    """Numbers outgoing frames with a wrapping 8-bit sequence."""

    def __init__(self):
        self.seq = 0

    def encode(self, message: Message) -> bytes:
        frame = encode_frame(message, self.seq)
        self.seq = (self.seq + 1) & 0xFF
        return frame


def fault_names(faults: int) -> Tuple[str, ...]:
    return tuple(name for bit, name in FAULT_NAMES.items() if faults & bit)
