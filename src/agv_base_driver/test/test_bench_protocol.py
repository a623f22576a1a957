"""
Decoder and driver-core speed (pytest-benchmark).

A 115200-baud link carries at most ~11.5 kB/s; the decoder must be far faster than that on one
core, even on a noisy wire.
"""
import numpy as np
import pytest

from agv_base_driver import protocol as p
from agv_base_driver.driver_core import DriverCore
from agv_base_driver.firmware_model import FirmwareEndpoint


def _noisy_stream(frames=1000, seed=0):
    rng = np.random.default_rng(seed)
    encoder = p.FrameEncoder()
    chunks = []
    for i in range(frames):
        chunks.append(encoder.encode(p.Encoders(i, i * 7, -i * 5, 1.5, -1.5)))
        if i % 10 == 0:
            chunks.append(rng.integers(0, 256, 16, dtype=np.uint8).tobytes())
    return b''.join(chunks)


@pytest.mark.benchmark(group='protocol')
def test_bench_decode_1000_frames_with_garbage(benchmark):
    stream = _noisy_stream()

    def decode():
        decoder = p.FrameDecoder()
        return [decoder.feed(stream[i:i + 64]) for i in range(0, len(stream), 64)]
    chunks = benchmark(decode)
    assert sum(len(c) for c in chunks) == 1000
    rate = len(stream) / benchmark.stats.stats.mean
    benchmark.extra_info['bytes_per_second'] = rate
    print('\ndecoder: %.2f MB/s (%.0fx a 115200-baud link)' % (rate / 1e6, rate / 11520))


@pytest.mark.benchmark(group='protocol')
def test_bench_one_second_of_closed_loop(benchmark):
    """One simulated second: 200 firmware steps, 20 command ticks, all frames both ways."""
    def second():
        core, fw = DriverCore(), FirmwareEndpoint()
        fw.receive(core.on_connected(0.0))
        for step in range(1, 201):
            t = step * 0.005
            core.set_cmd_vel(0.3, 0.1, t)
            core.receive(fw.advance(0.005), t)
            if step % 10 == 0:
                fw.receive(core.control_step(t))
        return core
    core = benchmark(second)
    assert core.odometry.distance > 0.1
    print('\nclosed loop: %.1f ms of CPU per simulated second'
          % (1000 * benchmark.stats.stats.mean))
