"""Particle filter and the per-beacon tracker on synthetic sequences with exact truth."""
import numpy as np
import pytest

from omni_tracker.appearance import BeaconAppearance
from omni_tracker.beacon_tracking import LOST, TRACKING, WAITING, BeaconTracker, TrackerConfig
from omni_tracker.detector import BeaconDetector
from omni_tracker.particle_filter import ColourParticleFilter, ParticleFilterConfig
from omni_tracker.synthetic_scene import (BEACON_A_BGR, BEACON_B_BGR, SequenceSpec,
                                          make_sequence)

APPEARANCES = [BeaconAppearance('a', BEACON_A_BGR), BeaconAppearance('b', BEACON_B_BGR)]


def run_sequence(kind, refine=True, initial_priors=False, config=None, seed=0):
    """
    Run detector + a tracker per beacon on a synthetic run; per frame (state, err u/v, vis).

    ``kind``: a named sequence, or the frames themselves.
    """
    detector = BeaconDetector(APPEARANCES)
    config = config or TrackerConfig(refine=refine)
    trackers = {a.name: BeaconTracker(a, config=config, seed=seed + i)
                for i, a in enumerate(APPEARANCES)}
    log = {name: [] for name in trackers}
    for frame in make_sequence(kind) if isinstance(kind, str) else kind:
        stamp = frame.stamp_ns * 1e-9
        need = [n for n, t in trackers.items() if t.state != TRACKING]
        fresh = {}
        if need:
            priors = {n: (trackers[n].last_output.u, trackers[n].last_output.v)
                      for n in need if trackers[n].last_output is not None}
            if initial_priors and frame.index == 0:
                # The paper sets the landmarks' original image positions at initialisation.
                priors = {n: frame.truth[n][:2] for n in need}
            for name, det in detector.detect(frame.image, priors=priors, names=need).items():
                fresh[name] = trackers[name].initialise(frame.image, stamp, det.u,
                                                        det.v, det.radius)
        for name, tracker in trackers.items():
            out = fresh.get(name) or tracker.update(frame.image, stamp)
            u, v, vis = frame.truth[name]
            log[name].append((out.state, out.u - u, out.v - v, vis))
    return log


def rms(entries):
    e = np.array([(du, dv) for state, du, dv, _ in entries if state == TRACKING])
    return float(np.sqrt(np.mean(np.sum(e ** 2, axis=1))))


@pytest.mark.parametrize('kind', ['experiment', 'fast', 'lighting', 'rim'])
def test_tracks_every_frame_subpixel(kind):
    log = run_sequence(kind)
    for name, entries in log.items():
        assert all(state == TRACKING for state, *_ in entries), (kind, name)
        assert rms(entries) <= 0.5, (kind, name, rms(entries))
        assert max(np.hypot(du, dv) for _, du, dv, _ in entries) < 1.5


def test_dropped_frames_are_tracked_through_by_the_motion_gate():
    """
    Beacons moving 10 px a frame on a curve, then only every 6th frame: 60 px jumps.

    The constant-velocity particles land several px off the beacon after each gap, more than
    the refinement accepts; the search gated by the beacon's move finds it. Without that
    search most seeds lose a beacon at least once.
    """
    frames = list(make_sequence(SequenceSpec(n_frames=48, speed_px=10.0)))
    frames = frames[:12] + frames[12::6]

    def failures(config, seed):
        log = run_sequence(frames, config=config, seed=seed)
        return sum(not (state == TRACKING and np.hypot(du, dv) < 1.5)
                   for entries in log.values() for state, du, dv, _ in entries)

    seeds = range(8)
    assert [failures(TrackerConfig(), seed) for seed in seeds] == [0] * len(seeds)
    assert sum(failures(TrackerConfig(motion_gate_growth=0.0), seed) > 0 for seed in seeds) >= 3


def test_particle_filter_alone_stays_on_the_beacon():
    log = run_sequence('experiment', refine=False)
    for name, entries in log.items():
        assert all(state == TRACKING for state, *_ in entries)
        assert rms(entries) < 3.0


def test_occlusion_lost_within_3_frames_and_reacquired_within_5():
    log = run_sequence('occlusion')
    states = [state for state, *_ in log['a']]
    vis = [v for *_, v in log['a']]
    hidden = [k for k, v in enumerate(vis) if v < 0.5]
    first_hidden, back = hidden[0], hidden[-1] + 1
    assert LOST in states[first_hidden:first_hidden + 3]
    assert all(s != TRACKING for s in states[first_hidden + 3:back])
    assert TRACKING in states[back:back + 5]
    assert all(s == TRACKING for s in states[back + 5:])
    assert rms([e for k, e in enumerate(log['a']) if k >= back]) <= 0.5
    assert all(state == TRACKING for state, *_ in log['b'])


def test_decoy_causes_no_identity_swap():
    log = run_sequence('decoy', initial_priors=True)
    # The decoy sweeps past beacon A at 25-90 px; a tracker on it would be tens of px off.
    for name, entries in log.items():
        assert all(state == TRACKING for state, *_ in entries)
        assert max(np.hypot(du, dv) for _, du, dv, _ in entries) < 1.5
        assert rms(entries) <= 0.5


def test_beacon_leaving_the_image_is_declared_lost():
    from omni_tracker.synthetic_scene import SequenceSpec
    spec = SequenceSpec(n_frames=40, leave_image=True)
    tracker = BeaconTracker(APPEARANCES[1], seed=3)
    states = []
    for frame in make_sequence(spec):
        if frame.index == 0:
            det = BeaconDetector(APPEARANCES).detect(frame.image)['b']
            tracker.initialise(frame.image, 0.0, det.u, det.v, det.radius)
            continue
        out = tracker.update(frame.image, frame.stamp_ns * 1e-9)
        states.append(out.state)
        if np.isnan(frame.truth['b'][0]):
            break
    assert states[-1] == LOST


def test_waiting_before_initialise_and_seeded_reproducibility():
    frames = list(make_sequence('experiment'))[:6]
    tracker = BeaconTracker(APPEARANCES[0], seed=5)
    assert tracker.update(frames[0].image, 0.0).state == WAITING
    results = []
    for _ in range(2):
        pf = ColourParticleFilter(ParticleFilterConfig(n_particles=200), seed=11)
        u, v, _ = frames[0].truth['a']
        pf.initialise(frames[0].image, u, v, 8.0)
        for f in frames[1:]:
            est = pf.step(f.image, 0.1)
        results.append(est.state)
    np.testing.assert_array_equal(results[0], results[1])


def test_systematic_resampling_keeps_heavy_particles():
    pf = ColourParticleFilter(ParticleFilterConfig(n_particles=100), seed=0)
    pf.particles = np.arange(100, dtype=float)[:, None] * np.ones((1, 5))
    w = np.full(100, 1e-6)
    w[7], w[42] = 0.75, 0.25
    pf.weights = w / w.sum()
    pf.resample()
    ids, counts = np.unique(pf.particles[:, 0], return_counts=True)
    assert set(ids) == {7.0, 42.0}
    assert abs(counts[list(ids).index(7.0)] - 75) <= 1


def test_config_validation():
    with pytest.raises(ValueError):
        ParticleFilterConfig(n_particles=3).validate()
    with pytest.raises(ValueError):
        ParticleFilterConfig(likelihood_sigma=0.0).validate()
    with pytest.raises(ValueError):
        TrackerConfig(lost_after_frames=0).validate()
    with pytest.raises(ValueError):
        TrackerConfig(motion_gate_growth=-1.0).validate()
    pf = ColourParticleFilter(seed=0)
    with pytest.raises(RuntimeError):
        pf.step(np.zeros((10, 10, 3), np.uint8), 0.1)
    with pytest.raises(ValueError):
        pf.initialise(np.zeros((10, 10, 3), np.uint8), np.nan, 1.0, 2.0)
