"""
Offline detector + per-beacon trackers over a frame sequence: what the nodes do, in one loop.

Trackers that are tracking are updated first; then a tracker that was not tracking is
(re)initialised from the detector on that frame, near its last known position and, when the
detector knows the beacon map, consistent with the beacons tracked on that same frame. Used by the
bag tests and tools. No rclpy here.
"""
from omni_common.beacon_map import PAPER_BEACONS
from omni_tracker.beacon_geometry import paper_consistency
from omni_tracker.beacon_tracking import TRACKING, BeaconTracker
from omni_tracker.detector import BeaconDetector


def default_detector(appearances):
    """
    Build the offline detector for these beacons.

    With the paper's beacon map and nominal lens when the names are the paper's (a, b), else one
    that goes by colour and last known positions only.
    """
    names = {a.name for a in appearances}
    geometry = paper_consistency() if names <= set(PAPER_BEACONS) and len(names) >= 2 else None
    return BeaconDetector(appearances, geometry=geometry)


def track_frames(frames, appearances, initial_priors=None, seed=0, detector=None, trackers=None):
    """
    frames: iterable of (bgr, stamp_s). Yields {name: TrackOutput} per frame.

    ``detector`` defaults to default_detector(appearances); ``trackers`` (name -> BeaconTracker)
    to one default tracker per appearance, seeded seed + index.
    """
    detector = detector or default_detector(appearances)
    trackers = trackers or {a.name: BeaconTracker(a, seed=seed + i)
                            for i, a in enumerate(appearances)}
    priors = dict(initial_priors or {})
    for image, stamp in frames:
        # As in the nodes: a tracker that declares itself lost on this frame reports it here and
        # is re-detected from the next frame on.
        need = [n for n, t in trackers.items() if t.state != TRACKING]
        outputs = {n: t.update(image, stamp) for n, t in trackers.items() if n not in need}
        if need:
            anchors = {n: (o.u, o.v) for n, o in outputs.items() if o.tracking}
            for name, det in detector.detect(image, priors=priors, names=need,
                                             anchors=anchors).items():
                outputs[name] = trackers[name].initialise(image, stamp, det.u, det.v, det.radius)
        for name, tracker in trackers.items():
            if name not in outputs:
                outputs[name] = tracker.update(image, stamp)   # waiting / lost: no estimate
            if outputs[name].tracking:
                priors[name] = (outputs[name].u, outputs[name].v)
        yield outputs
