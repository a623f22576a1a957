"""Offline detector + per-beacon trackers over a frame sequence: what the nodes do, in one loop.

A tracker that is not tracking is (re)initialised from the detector on that frame, near its
last known position; used by the bag tests and tools. No rclpy here.
"""
from omni_tracker.beacon_tracking import TRACKING, BeaconTracker
from omni_tracker.detector import BeaconDetector


def track_frames(frames, appearances, initial_priors=None, seed=0):
    """frames: iterable of (bgr, stamp_s). Yields {name: TrackOutput} per frame."""
    detector = BeaconDetector(appearances)
    trackers = {a.name: BeaconTracker(a, seed=seed + i) for i, a in enumerate(appearances)}
    priors = dict(initial_priors or {})
    for image, stamp in frames:
        need = [n for n, t in trackers.items() if t.state != TRACKING]
        outputs = {}
        if need:
            for name, det in detector.detect(image, priors=priors, names=need).items():
                outputs[name] = trackers[name].initialise(image, stamp, det.u, det.v, det.radius)
        for name, tracker in trackers.items():
            if name not in outputs:
                outputs[name] = tracker.update(image, stamp)
            if outputs[name].tracking:
                priors[name] = (outputs[name].u, outputs[name].v)
        yield outputs
