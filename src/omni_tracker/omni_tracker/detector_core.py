"""
The beacon detector node without ROS: which beacons to detect on a frame, and where.

The ``beacon_detector`` node converts messages and calls this; the offline graph
(omni_bringup.offline_graph) calls the same object. Beacons whose tracker reported waiting/lost
(or has said nothing for status_timeout seconds, e.g. it is not up yet or was restarted) are
detected (omni_tracker.detector) near their last known position. With use_geometry (default)
candidates must fit the beacon map seen through the camera model (omni_tracker.beacon_geometry):
the best consistent pair when both are wanted, or consistency with the other beacon's current
track (extrapolated to the image stamp with its pixel velocity) when one is re-detected.

A frame is judged only by what the trackers said about earlier frames (older stamps): what
arrives for this frame or later ones while it waits does not change its detections, so the same
frames give the same detections however the messages interleave. The predicted pixels use the
previous frame's pose once the localizer's word on that frame is in (the node holds the frame
until then, see omni_tracker.motion_prediction).
"""
import math
from collections import deque

from omni_calib.camera_params import CAMERA_PARAMETERS, mounted_camera_from_parameters
from omni_common.beacon_map import BEACON_MAP_PARAMETERS, beacon_map_from_parameters
from omni_common.params import ParameterError, ParamSpec, config_from
from omni_tracker.appearance import BeaconAppearance
from omni_tracker.beacon_geometry import GEOMETRY_PARAMETERS, BeaconMap, PairConsistency
from omni_tracker.detector import DETECTOR_PARAMETERS, BeaconDetector, DetectorConfig
from omni_tracker.motion_prediction import (make_prediction, PREDICTION_PARAMETERS,
                                            PredictionInputs, predictor_from_parameters)

# Declared by the detector and the debug view (the beacons' colours, drawn).
BEACON_COLOURS_PARAMETER = ParamSpec(
    'beacon_colours', [40.0, 40.0, 220.0, 220.0, 90.0, 30.0],
    'beacon colours, BGR 0..255, three values per beacon in beacon order', 0.0, 255.0)

PARAMS = BEACON_MAP_PARAMETERS + CAMERA_PARAMETERS + [
    BEACON_COLOURS_PARAMETER,
    ParamSpec('initial_pixels', [-1.0, -1.0, -1.0, -1.0],
              "optional (u, v) px per beacon where each is expected at start (the paper sets the "
              "landmarks' original image positions); negative = unknown"),
    ParamSpec('image_topic', 'omni/image_raw', 'input image topic (bgr8 preferred)'),
] + DETECTOR_PARAMETERS + [
    ParamSpec('status_timeout', 1.0,
              's without a tracker status after which its beacon is detected anyway', 0.05, 60.0),
    ParamSpec('use_geometry', True, 'choose candidates consistent with the beacon map through '
              'the camera model (rejects same-hue decoys); false: colour and last position only'),
] + GEOMETRY_PARAMETERS + [
    ParamSpec('anchor_max_age', 0.5, 'a track older than this (s, image stamps) is not used to '
              "check another beacon's re-detection", 0.0, 60.0),
] + PREDICTION_PARAMETERS

HISTORY = 16      # messages kept per beacon: enough for a detector a few frames behind


def build_geometry(p, names):
    """Build the PairConsistency from the parameters, or None when use_geometry is off."""
    if not p.use_geometry:
        return None
    _, positions = beacon_map_from_parameters(p)
    model = mounted_camera_from_parameters(p)    # the spacing test needs levelled rays
    try:
        beacon_map = BeaconMap(dict(zip(names, positions.tolist())), p.lens_height)
        return PairConsistency(model, beacon_map, p.geometry_pixel_sigma,
                               p.geometry_distance_sigma, p.geometry_gate)
    except ValueError as exc:
        raise ParameterError('beacon geometry: %s' % exc) from None


def beacon_colours(p):
    """Return {beacon name: (b, g, r)} from the parameter namespace; ParameterError if bad."""
    names = list(p.beacon_names)
    if len(p.beacon_colours) != 3 * len(names):
        raise ParameterError("parameter 'beacon_colours' needs 3 values per beacon (%d names, "
                             '%d values)' % (len(names), len(p.beacon_colours)))
    return {n: tuple(p.beacon_colours[3 * i:3 * i + 3]) for i, n in enumerate(names)}


def build_detector(p):
    """(beacon names, BeaconDetector) from the parameter namespace; ParameterError if bad."""
    names = list(p.beacon_names)
    colours = beacon_colours(p)
    if len(p.initial_pixels) not in (0, 2 * len(names)):
        raise ParameterError("parameter 'initial_pixels' needs 2 values per beacon")
    if p.min_radius >= p.max_radius:
        raise ParameterError("parameter 'min_radius' must be below 'max_radius'")
    try:
        appearances = [BeaconAppearance(n, colours[n]) for n in names]
        return names, BeaconDetector(appearances, config_from(DetectorConfig, p),
                                     geometry=build_geometry(p, names))
    except ParameterError:
        raise
    except ValueError as exc:
        raise ParameterError(str(exc)) from None


def _newest_before(entries, stamp_ns):
    """Return the entry with the newest stamp older than ``stamp_ns`` (last on ties)."""
    best = None
    for entry in entries:
        if entry[0] < stamp_ns and (best is None or entry[0] >= best[0]):
            best = entry
    return best


class DetectorCore(PredictionInputs):
    """The detector node's state and logic; ``p`` is the namespace of PARAMS' values."""

    def __init__(self, p):
        self.names, self.detector = build_detector(p)
        self.status_timeout = p.status_timeout
        self.anchor_max_age = p.anchor_max_age
        # per beacon, newest last: (stamp ns, state, arrival time), (stamp ns, u, v) and
        # (stamp ns, u, v, du, dv)
        self.statuses = {n: deque(maxlen=HISTORY) for n in self.names}
        self.positions = {n: deque(maxlen=HISTORY) for n in self.names}
        self.tracks = {n: deque(maxlen=HISTORY) for n in self.names}
        self.initial_positions = {}
        for i, n in enumerate(self.names):
            start = p.initial_pixels[2 * i:2 * i + 2]
            if len(p.initial_pixels) == 2 * len(self.names) and min(start) >= 0:
                self.initial_positions[n] = (-math.inf, float(start[0]), float(start[1]))
        self.last_image_ns = self.previous_image_ns = None
        self.detections_published = 0
        self.predictor = predictor_from_parameters(p)
        self.values = p
        self.gated_searches = self.full_frame_searches = 0
        self.restart()

    def begin_frame(self, stamp_ns):
        """
        Start on the frame ``stamp_ns``; True when stamps went back and the past is forgotten.

        A bag replayed again (a loop) starts over, as the trackers do on a backward jump.
        """
        restarted = self.last_image_ns is not None and stamp_ns < self.last_image_ns
        if restarted:
            self.restart()
        self.previous_image_ns = None if restarted else self.last_image_ns
        self.last_image_ns = stamp_ns
        return restarted

    def restart(self):
        """Forget what the trackers said (back to the initial pixels) and the robot's poses."""
        if self.predictor is not None:
            self.predictor.restart()
        for name in self.names:
            self.statuses[name].clear()
            self.tracks[name].clear()
            self.positions[name].clear()
            if name in self.initial_positions:
                self.positions[name].append(self.initial_positions[name])

    def awaits_feedback(self, stamp_ns, now):
        """
        Return the previous frame whose localizer word the frame ``stamp_ns`` waits for, or None.

        Call before begin_frame. A frame with beacons to detect (predicted, prediction on) waits
        for the word on the frame before it when that word is not in yet.
        """
        previous = self.last_image_ns
        if self.predictor is None or previous is None or stamp_ns <= previous \
                or self.predictor.has_answer(previous) or not self.wanted(stamp_ns, now):
            return None
        return previous

    def predictions(self, stamp_ns, names):
        """
        {name: Prediction} of the beacons ``names`` in the frame ``stamp_ns``.

        From the poses older than the previous frame, and the previous frame's own once the
        localizer's word on it is in.
        """
        if self.predictor is None:
            return {}
        previous = self.previous_image_ns
        through = previous if self.predictor.has_answer(previous) else None
        pixels = self.predictor.pixels_at(stamp_ns, previous, through)
        return {n: make_prediction(pixels[n], self.values) for n in names if n in pixels}

    def on_status(self, name, stamp_ns, state, u, v, now):
        """Take a tracker's status for the frame ``stamp_ns`` (received at ``now``, s)."""
        self.statuses[name].append((stamp_ns, state, now))
        if math.isfinite(u) and math.isfinite(v):
            self.positions[name].append((stamp_ns, u, v))

    def on_track(self, name, stamp_ns, u, v, du, dv):
        """Take a tracker's track (pixel and pixel velocity) for the frame ``stamp_ns``."""
        if not (math.isfinite(u) and math.isfinite(v)):
            return
        self.positions[name].append((stamp_ns, u, v))
        velocity_ok = math.isfinite(du) and math.isfinite(dv)
        self.tracks[name].append((stamp_ns, u, v, du if velocity_ok else 0.0,
                                  dv if velocity_ok else 0.0))

    def wanted(self, stamp_ns, now):
        """Beacons to detect on the frame ``stamp_ns``: their trackers are not tracking."""
        wanted = []
        for name in self.names:
            status = _newest_before(self.statuses[name], stamp_ns)
            if status is None or status[1] != 'tracking' or now - status[2] > self.status_timeout:
                wanted.append(name)
        return wanted

    def priors(self, stamp_ns):
        """Last known (u, v) of every beacon before the frame ``stamp_ns``."""
        priors = {}
        for name in self.names:
            newest = _newest_before(self.positions[name], stamp_ns)
            if newest is not None:
                priors[name] = newest[1:]
        return priors

    def anchors(self, stamp_ns, wanted):
        """Return the pixel of every tracked beacon not being re-detected, at ``stamp_ns``."""
        anchors = {}
        for name in self.names:
            newest = _newest_before(self.tracks[name], stamp_ns)
            if name in wanted or newest is None:
                continue
            track_ns, u, v, du, dv = newest
            dt = (stamp_ns - track_ns) * 1e-9
            if abs(dt) <= self.anchor_max_age:
                anchors[name] = (u + du * dt, v + dv * dt)
        return anchors

    def detect(self, bgr, stamp_ns, wanted):
        """{name: Detection} for the wanted beacons on this frame (those found)."""
        gates = self.predictions(stamp_ns, wanted)
        detections = self.detector.detect(bgr, priors=self.priors(stamp_ns), names=wanted,
                                          anchors=self.anchors(stamp_ns, wanted), gates=gates)
        self.gated_searches += bool(gates)
        self.full_frame_searches += self.detector.full_frame_searches
        self.detections_published += len(detections)
        return detections

    def summary(self, wanted, detections):
        """(ok, message) for the diagnostics after a detection pass."""
        missing = sorted(set(wanted) - set(detections))
        rejected = sorted(set(self.detector.geometry_rejections) & set(missing))
        message = 'not found: %s' % ', '.join(missing) if missing \
            else 'detected %s' % ', '.join(sorted(detections))
        if rejected:
            message += ' (candidates for %s contradict the beacon map)' % ', '.join(rejected)
        return not missing, message
