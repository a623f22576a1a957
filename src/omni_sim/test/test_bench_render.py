"""Render speed at 800x800 (pytest-benchmark; the target is >= 10 frames/s on one core)."""
import math

import pytest

from omni_sim.renderer import Renderer
from omni_sim.scene import Scene, load_scene


@pytest.fixture(scope='module')
def renderer():
    return Renderer(load_scene())


def _report(benchmark, label):
    mean = benchmark.stats.stats.mean
    benchmark.extra_info['frames_per_second'] = 1.0 / mean
    print('\n%s: %.1f frames/s at 800x800 (%.1f ms/frame)' % (label, 1.0 / mean, 1000 * mean))


@pytest.mark.benchmark(group='render')
def test_bench_render_800x800_frame(benchmark, renderer):
    state = {'t': 0.0}

    def frame():
        state['t'] += 0.1
        return renderer.render(1.31, 1.35, math.radians(45), state['t'], (0.2, 0.2, 0.1))
    image = benchmark(frame)
    assert image.shape == (800, 800, 3)
    _report(benchmark, 'render (noise, vignetting, 10 ms exposure)')


@pytest.mark.benchmark(group='render')
def test_bench_render_with_motion_blur(benchmark):
    data = load_scene().to_dict()
    data['sensor']['exposure_time'] = 0.03
    renderer = Renderer(Scene(data))
    velocity = (1.0, 0.0, 2.0)
    subframes = renderer.blur_subframes(velocity)
    image = benchmark(renderer.render, 1.31, 1.35, 0.7, 1.0, velocity)
    assert image.shape == (800, 800, 3) and subframes > 1
    _report(benchmark, 'fast-motion render (%d blur sub-frames)' % subframes)
