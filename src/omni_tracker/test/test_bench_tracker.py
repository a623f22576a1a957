"""
Speed benchmarks (pytest-benchmark; no timed asserts).

One 500-particle update per beacon on an 800x800 frame, the OpenCV CSRT update for comparison,
and the detector.
"""
import cv2
import numpy as np

from omni_tracker.appearance import BeaconAppearance
from omni_tracker.beacon_tracking import BeaconTracker
from omni_tracker.detector import BeaconDetector
from omni_tracker.particle_filter import ColourParticleFilter, ParticleFilterConfig
from omni_tracker.synthetic_scene import BEACON_A_BGR, BEACON_B_BGR, make_sequence

FRAMES = list(make_sequence('experiment'))[:2]
TRUTH = FRAMES[0].truth['a']
APPEARANCE = BeaconAppearance('a', BEACON_A_BGR)


def test_bench_pf_update_500_particles(benchmark):
    pf = ColourParticleFilter(ParticleFilterConfig(n_particles=500), seed=0)
    pf.initialise(FRAMES[0].image, TRUTH[0], TRUTH[1], 8.0)
    benchmark.pedantic(pf.step, args=(FRAMES[1].image, 0.1), rounds=50, iterations=1)


def test_bench_tracker_update_with_refinement(benchmark):
    tracker = BeaconTracker(APPEARANCE, seed=0)
    tracker.initialise(FRAMES[0].image, 0.0, TRUTH[0], TRUTH[1], 8.0)
    stamps = iter(np.arange(1, 1000) * 0.1)
    benchmark.pedantic(lambda: tracker.update(FRAMES[1].image, next(stamps)),
                       rounds=50, iterations=1)


def test_bench_csrt_update(benchmark):
    tracker = cv2.TrackerCSRT_create()
    tracker.init(FRAMES[0].image, (int(TRUTH[0]) - 11, int(TRUTH[1]) - 11, 22, 22))
    benchmark.pedantic(tracker.update, args=(FRAMES[1].image,), rounds=20, iterations=1)


def test_bench_detector(benchmark):
    detector = BeaconDetector([APPEARANCE, BeaconAppearance('b', BEACON_B_BGR)])
    result = benchmark.pedantic(detector.detect, args=(FRAMES[0].image,), rounds=5, iterations=1)
    assert set(result) == {'a', 'b'}


def test_bench_beacon_map_check_20x20_pairs(benchmark):
    from omni_tracker.beacon_geometry import paper_consistency
    consistency = paper_consistency()
    rng = np.random.default_rng(0)
    a, b = rng.uniform(100, 700, (20, 2)), rng.uniform(100, 700, (20, 2))
    errors = benchmark.pedantic(consistency.normalised_errors, args=('a', a, 'b', b),
                                rounds=50, iterations=1)
    assert errors.shape == (20, 20)
