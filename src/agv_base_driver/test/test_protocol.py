"""Protocol: CRC, round trip of every message type, and a decoder that survives any byte stream."""
import struct

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agv_base_driver import protocol as p

SETTINGS = settings(max_examples=300, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])


def f32(x):
    return struct.unpack('<f', struct.pack('<f', x))[0]


EXAMPLES = [
    p.Heartbeat(host_time_ms=123456),
    p.WheelVelocity(left=f32(-3.25), right=f32(7.5)),
    p.ServoCommand(servo_id=2, angle=f32(0.7854)),
    p.Enable(state=p.DRIVE_ESTOP),
    p.VersionRequest(),
    p.Version(protocol=1, major=2, minor=3, patch=4, boot_id=0xDEADBEEF, name=b'agv-fw'),
    p.Encoders(time_ms=2 ** 32 - 1, left_ticks=-2 ** 31, right_ticks=2 ** 31 - 1,
               left_speed=f32(1.1), right_speed=f32(-2.2)),
    p.Status(time_ms=5, battery_voltage=f32(24.3), faults=p.FAULT_ESTOP | p.FAULT_STALL_LEFT,
             drive_state=p.DRIVE_ENABLED, servo_count=1, rx_errors=65535),
    p.Ranges(time_ms=9, bumpers=0b10, front_mm=1234, left_mm=p.NO_ECHO_MM, right_mm=0, rear_mm=40),
]


def test_crc16_ccitt_false_check_value():
    assert p.crc16(b'123456789') == 0x29B1


def test_every_message_type_has_an_example():
    assert {type(m) for m in EXAMPLES} == set(p.MESSAGE_TYPES.values())


@pytest.mark.parametrize('message', EXAMPLES, ids=lambda m: type(m).__name__)
def test_round_trip_every_message_type(message):
    frame = p.encode_frame(message, seq=200)
    assert frame[:2] == p.SYNC and len(frame) == p.OVERHEAD + p.PAYLOAD_SIZES[message.TYPE]
    decoder = p.FrameDecoder()
    (decoded,) = decoder.feed(frame)
    assert decoded == p.Frame(seq=200, message=message)
    assert decoder.stats.errors == 0 and decoder.pending == 0


def test_version_name_is_text():
    version = p.Version(name=b'agv-fw')
    (frame,) = p.FrameDecoder().feed(p.encode_frame(version, 0))
    assert frame.message.name_str == 'agv-fw'


def test_unencodable_field_is_a_protocol_error():
    with pytest.raises(p.ProtocolError):
        p.ServoCommand(servo_id=300).pack()
    with pytest.raises(p.ProtocolError):
        p.Heartbeat(host_time_ms=-1).pack()


def test_byte_at_a_time_and_sequence_gaps_counted():
    encoder = p.FrameEncoder()
    frames = [encoder.encode(p.Heartbeat(i)) for i in range(10)]
    stream = b''.join(f for i, f in enumerate(frames) if i not in (3, 4, 7))
    decoder = p.FrameDecoder()
    out = []
    for i in range(len(stream)):
        out += decoder.feed(stream[i:i + 1])
    assert [f.message.host_time_ms for f in out] == [0, 1, 2, 5, 6, 8, 9]
    assert decoder.stats.seq_gaps == 3


def test_false_sync_claiming_a_long_frame_waits_then_flush_recovers_what_follows():
    real = p.encode_frame(p.Heartbeat(7), 1)
    fake_header = p.SYNC + bytes((20, p.Encoders.TYPE, 0))  # claims 20 more bytes
    decoder = p.FrameDecoder()
    assert decoder.feed(fake_header + real) == []  # could still be a real Encoders frame
    assert [f.message for f in decoder.flush()] == [p.Heartbeat(7)]


# ---- property-based ---------------------------------------------------------------------------

u32 = st.integers(0, 2 ** 32 - 1)
i32 = st.integers(-2 ** 31, 2 ** 31 - 1)
u16 = st.integers(0, 2 ** 16 - 1)
u8 = st.integers(0, 255)
fl = st.floats(width=32, allow_nan=False)

messages = st.one_of(
    st.builds(p.Heartbeat, u32),
    st.builds(p.WheelVelocity, fl, fl),
    st.builds(p.ServoCommand, u8, fl),
    st.builds(p.Enable, u8),
    st.just(p.VersionRequest()),
    st.builds(p.Version, u8, u8, u8, u8, u32,
              st.binary(max_size=12).map(lambda b: b.rstrip(b'\0'))),
    st.builds(p.Encoders, u32, i32, i32, fl, fl),
    st.builds(p.Status, u32, fl, u16, u8, u8, u16),
    st.builds(p.Ranges, u32, u8, u16, u16, u16, u16),
)


@SETTINGS
@given(message=messages, seq=u8)
def test_round_trip_property(message, seq):
    (frame,) = p.FrameDecoder().feed(p.encode_frame(message, seq))
    assert frame == p.Frame(seq, message)


@SETTINGS
@given(data=st.binary(max_size=600), cuts=st.lists(st.integers(0, 600), max_size=8))
def test_random_bytes_never_raise_and_yield_only_frames_really_present(data, cuts):
    decoder = p.FrameDecoder()
    frames = []
    for chunk in _split(data, cuts):
        frames += decoder.feed(chunk)
    frames += decoder.flush()
    for frame in frames:
        assert p.encode_frame(frame.message, frame.seq) in data
    assert decoder.pending == 0


def _split(data, cuts):
    points = sorted({0, len(data), *[c for c in cuts if c <= len(data)]})
    return [data[a:b] for a, b in zip(points, points[1:])]


def _corrupt(frame, kind, where, value):
    """Damage a frame so that it is not a frame any more (each kind is one the CRC must catch)."""
    i = where % len(frame)
    if kind == 'flip_byte':  # any single-byte change: a burst <= 8 bits, always detected
        return frame[:i] + bytes((frame[i] ^ (value % 255 + 1),)) + frame[i + 1:]
    if kind == 'burst16':  # two adjacent bytes changed: a burst <= 16 bits, always detected
        i = min(i, len(frame) - 2)
        mask = value % 0xFFFF + 1
        return (frame[:i] + bytes((frame[i] ^ (mask >> 8), frame[i + 1] ^ (mask & 0xFF)))
                + frame[i + 2:])
    if kind == 'truncate':  # the tail never arrived (the next bytes get read as its tail)
        return frame[:max(1, i)]
    if kind == 'drop_byte':
        return frame[:i] + frame[i + 1:]
    raise AssertionError(kind)


stream_items = st.lists(st.tuples(
    st.binary(max_size=24),  # garbage before the frame
    messages,
    st.sampled_from(['intact', 'intact', 'flip_byte', 'burst16', 'truncate', 'drop_byte']),
    st.integers(0, 10 ** 6), st.integers(0, 10 ** 6)), max_size=12)


@SETTINGS
@given(items=stream_items, trailing=st.binary(max_size=24),
       cuts=st.lists(st.integers(0, 2000), max_size=10))
def test_corrupted_stream_recovers_every_intact_frame_and_accepts_no_corrupt_one(items,
                                                                                 trailing, cuts):
    stream = b''
    intact = []
    for seq, (garbage, message, kind, where, value) in enumerate(items):
        frame = p.encode_frame(message, seq)
        if kind == 'intact':
            intact.append(p.Frame(seq, message))
        else:
            frame = _corrupt(frame, kind, where, value)
        stream += garbage + frame
    stream += trailing
    decoder = p.FrameDecoder()
    frames = []
    for chunk in _split(stream, cuts):
        frames += decoder.feed(chunk)
    frames += decoder.flush()
    # Exactly the intact frames, in order: none lost, nothing corrupt (or invented) accepted.
    assert frames == intact
