"""
One beacon's tracker node without ROS: frame buffer, detections, start-up backfill.

The ``beacon_tracker`` node converts messages and calls this; the offline graph
(omni_bringup.offline_graph) calls the same object, so both run the same logic. A frame goes
in with ``on_image``, a detection with ``on_detection``; each returns the outputs to publish,
in order, as TrackerEvent (track, status), plus the events worth a log line.

Keeps the last few frames; a detection for one of them (re)initialises the tracker there and the
later buffered frames are tracked at once, so no frame after a detection goes without a track.
A detection for a frame not yet seen is kept until that frame arrives.
"""
from collections import deque
from dataclasses import dataclass, replace

from omni_calib.camera_params import CAMERA_PARAMETERS
from omni_common.beacon_map import BEACON_MAP_PARAMETERS
from omni_common.lockstep import REFUSED
from omni_common.params import ParameterError, ParamSpec, config_from
from omni_common.stamps import STAMP_PARAMETERS
from omni_tracker.appearance import (BeaconAppearance, MIN_RADIUS_PARAMETER,
                                     lacks_beacon_evidence)
from omni_tracker.beacon_tracking import (TRACKER_PARAMETERS, TRACKING, BeaconTracker,
                                          TrackerConfig, TrackOutput)
from omni_tracker.motion_prediction import (make_prediction, PREDICTION_PARAMETERS,
                                            PredictionInputs, predictor_from_parameters)
from omni_tracker.particle_filter import PARTICLE_FILTER_PARAMETERS, ParticleFilterConfig

# the camera parameters give the image size frames must have
PARAMS = STAMP_PARAMETERS + CAMERA_PARAMETERS + [MIN_RADIUS_PARAMETER] + [
    ParamSpec('beacon_name', 'a', 'beacon identity; topics are /omni/beacon_<name>/...'),
    ParamSpec('beacon_colour', [40.0, 40.0, 220.0], 'beacon colour, BGR 0..255', 0.0, 255.0),
    ParamSpec('image_topic', 'omni/image_raw', 'input image topic'),
    ParamSpec('publish_particles', False,
              'publish the particle cloud as geometry_msgs/PoseArray'),
    ParamSpec('backfill_frames', 3, 'at start-up, frames before the first detection that are '
              'tracked backwards so they get tracks too (0: off)', 0, 20),
    ParamSpec('buffer_frames', 20, 'frames kept to initialise on a late-arriving detection',
              1, 100),
    ParamSpec('seed', 0, 'random seed of the particle filter', 0, 2 ** 31 - 1),
] + PARTICLE_FILTER_PARAMETERS + TRACKER_PARAMETERS + BEACON_MAP_PARAMETERS \
    + PREDICTION_PARAMETERS

TRACK = 'track'
STATUS = 'status'
LOST = 'lost'                    # the beacon was being tracked and is lost on this frame
INITIALISED = 'initialised'      # a detection started the track on this frame
STALE_DETECTION = 'stale'        # a detection for a frame no longer buffered
BAD_DETECTION = 'bad detection'  # the tracker could not start on a detection
REFUSED_DETECTION = 'refused'    # no beacon evidence at a detection: not started there
BACKFILL = 'backfill'            # detail of a track from the backward start-up filter
RESTARTED = 'restarted'          # image stamps went backwards: the tracker started afresh


@dataclass
class TrackerEvent:
    """What happened on one frame: publish a track / status, or a line worth logging."""

    kind: str
    stamp_ns: int
    tag: object = None             # the caller's per-frame handle (the node: the image header)
    output: object = None          # beacon_tracking.TrackOutput for track and status
    detail: str = ''


def build_tracker_factory(p):
    """Return seed -> BeaconTracker for the parameter namespace; ParameterError if bad."""
    if len(p.beacon_colour) != 3:
        raise ParameterError("parameter 'beacon_colour' needs three BGR values")
    if not p.beacon_name or not p.beacon_name.replace('_', '').isalnum():
        raise ParameterError("parameter 'beacon_name' must be a non-empty identifier, got %r"
                             % p.beacon_name)
    try:
        appearance = BeaconAppearance(p.beacon_name, tuple(p.beacon_colour))
    except ValueError as exc:
        raise ParameterError(str(exc)) from None
    filter_config = config_from(ParticleFilterConfig, p)
    config = config_from(TrackerConfig, p)

    def make_tracker(seed):
        return BeaconTracker(appearance, filter_config, config, seed=seed)
    try:
        make_tracker(p.seed)
    except ValueError as exc:
        raise ParameterError(str(exc)) from None
    return make_tracker, appearance


class TrackerCore(PredictionInputs):
    """The tracker node's state and logic; ``p`` is the namespace of PARAMS' values."""

    def __init__(self, p):
        self.make_tracker, self.appearance = build_tracker_factory(p)
        self.min_radius = p.min_radius
        self.tracker = self.make_tracker(p.seed)
        self.name = p.beacon_name
        self.seed = p.seed
        self.backfill_frames = p.backfill_frames
        self.frames = deque(maxlen=p.buffer_frames)   # (stamp_ns, tag, bgr)
        self.last_tracked_ns = None       # newest frame a track was published for
        self.pending_detection = None     # (stamp_ns, u, v, radius) for a frame not yet seen
        self.counts = {'frames': 0, 'tracks': 0, 'initialisations': 0, 'losses': 0,
                       'backfilled': 0, 'restarts': 0, 'refused_detections': 0,
                       'predicted_frames': 0}
        try:
            self.predictor = predictor_from_parameters(p)
        except ParameterError as exc:
            raise ParameterError('motion prediction: %s' % exc) from None
        self.values = p

    @property
    def tracking(self):
        """Whether the tracker follows its beacon right now."""
        return self.tracker.state == TRACKING

    def on_image(self, stamp_ns, bgr, tag=None):
        """Track a new frame (kept by reference: the caller must not reuse its memory)."""
        events = []
        if self.frames and stamp_ns < self.frames[-1][0]:
            self.restart()
            events.append(TrackerEvent(RESTARTED, stamp_ns, tag))
        self.frames.append((stamp_ns, tag, bgr))
        pending = self.pending_detection
        if pending is not None and pending[0] == stamp_ns and not self.tracking:
            self.pending_detection = None
            return events + self._initialise_on(len(self.frames) - 1, *pending[1:])
        self._process(stamp_ns, tag, bgr, events)
        return events

    def awaits_feedback(self, stamp_ns):
        """
        Return the previous frame whose localizer word the frame ``stamp_ns`` waits for, or None.

        A frame that will be predicted (tracking, prediction on) waits for the word on the frame
        before it, when that one gave a track (the localizer answers every frame it has tracks
        for) and the word is not in yet.
        """
        if self.predictor is None or not self.tracking or not self.frames:
            return None
        previous = self.frames[-1][0]
        if stamp_ns <= previous or self.last_tracked_ns != previous \
                or self.predictor.has_answer(previous):
            return None
        return previous

    def prediction(self, stamp_ns):
        """
        Return the Prediction of this beacon for the frame ``stamp_ns``, or None.

        From the poses older than the previous frame, and the previous frame's own once the
        localizer's word on it is in (one frame ahead; else two).
        """
        if self.predictor is None:
            return None
        previous = [s for s, _, _ in self.frames if s < stamp_ns]
        previous = max(previous) if previous else None
        through = previous if self.predictor.has_answer(previous) else None
        pixel = self.predictor.pixels_at(stamp_ns, previous, through).get(self.name)
        if pixel is None:
            return None
        return make_prediction(pixel, self.values)

    def restart(self):
        """Start afresh: stamps went backwards (a bag replayed again), as on a clock jump."""
        self.tracker = self.make_tracker(self.seed)
        if self.predictor is not None:
            self.predictor.restart()
        self.frames.clear()
        self.last_tracked_ns = self.pending_detection = None
        self.counts['restarts'] += 1

    def on_detection(self, stamp_ns, u, v, radius):
        """Take the detector's (u, v, radius) px for the frame stamped ``stamp_ns``."""
        if self.tracking:
            return []
        index = next((i for i, (s, _, _) in enumerate(self.frames) if s == stamp_ns), None)
        if index is None:
            if not self.frames or stamp_ns > self.frames[-1][0]:
                # The detector was quicker than our copy of its frame: use it when that arrives.
                self.pending_detection = (stamp_ns, u, v, radius)
                return []
            return [TrackerEvent(STALE_DETECTION, stamp_ns)]
        return self._initialise_on(index, u, v, radius)

    def _process(self, stamp_ns, tag, bgr, events):
        was_tracking = self.tracking
        prediction = self.prediction(stamp_ns) if was_tracking else None
        if prediction is not None:
            self.counts['predicted_frames'] += 1
        out = self.tracker.update(bgr, stamp_ns * 1e-9, prediction)
        self.counts['frames'] += 1
        self._publish(stamp_ns, tag, out, events)
        if was_tracking and not out.tracking:
            self.counts['losses'] += 1
            events.append(TrackerEvent(LOST, stamp_ns, tag, out))

    def _publish(self, stamp_ns, tag, out, events):
        if out.tracking:
            self.last_tracked_ns = max(stamp_ns, self.last_tracked_ns or stamp_ns)
            events.append(TrackerEvent(TRACK, stamp_ns, tag, out))
            self.counts['tracks'] += 1
        events.append(TrackerEvent(STATUS, stamp_ns, tag, out))

    def _initialise_on(self, index, u, v, radius):
        stamp_ns, tag, bgr = self.frames[index]
        # a detection is a claim: start only where the frame shows the beacon's colour blob
        weak = lacks_beacon_evidence(bgr, self.appearance, u, v, radius, self.min_radius)
        if weak:
            self.counts['refused_detections'] += 1
            return [TrackerEvent(REFUSED_DETECTION, stamp_ns, tag, detail=weak),
                    self._refused_status(stamp_ns, tag)]
        try:
            out = self.tracker.initialise(bgr, stamp_ns * 1e-9, u, v, radius)
        except ValueError as exc:
            return [TrackerEvent(BAD_DETECTION, stamp_ns, tag, detail=str(exc)),
                    self._refused_status(stamp_ns, tag)]
        self.counts['initialisations'] += 1
        events = [TrackerEvent(INITIALISED, stamp_ns, tag, out)]
        previously_tracked_ns = self.last_tracked_ns
        self._publish(stamp_ns, tag, out, events)
        self._backfill(index, u, v, radius, previously_tracked_ns, events)
        # Catch up on frames that arrived after the detected one.
        for later_ns, later_tag, later_bgr in list(self.frames)[index + 1:]:
            self._process(later_ns, later_tag, later_bgr, events)
        return events

    @staticmethod
    def _refused_status(stamp_ns, tag):
        """Return a second status for the frame: its detection was answered, not started on."""
        return TrackerEvent(STATUS, stamp_ns, tag, TrackOutput(state=REFUSED))

    def _backfill(self, index, u, v, radius, previously_tracked_ns, events):
        """
        At start-up, track backwards from the first detection over the older buffered frames.

        The first detection can come from a later frame than the first one the beacon was
        visible in (the detector was busy, or its first best-effort frame was lost): a second
        filter run backwards in time gives those frames their tracks too, so the localizer can
        still solve them. Only before the first track: after a loss the frames before the
        re-detection hold a partly hidden beacon, whose centre is not worth publishing.
        """
        if previously_tracked_ns is not None or self.backfill_frames == 0:
            return
        # Few frames: while this runs the node takes no new images (keep it short under load).
        older = list(self.frames)[max(0, index - self.backfill_frames):index]
        if not older:
            return
        stamp_ns, _, bgr = self.frames[index]
        backward = self.make_tracker(self.seed + 1)
        try:
            backward.initialise(bgr, -stamp_ns * 1e-9, u, v, radius)
        except ValueError:
            return
        newer_ns = stamp_ns
        for older_ns, older_tag, older_bgr in reversed(older):
            if (newer_ns - older_ns) * 1e-9 > backward.config.max_dt:
                break          # frames from before a gap in the stream: another scene
            newer_ns = older_ns
            out = backward.update(older_bgr, -older_ns * 1e-9)
            if not out.tracking:
                break
            # the backward filter runs in reversed time: its rates have the wrong sign
            out = replace(out, du=-out.du, dv=-out.dv, dradius=-out.dradius)
            events.append(TrackerEvent(TRACK, older_ns, older_tag, out, BACKFILL))
            self.counts['backfilled'] += 1

    def particles(self):
        """Return the current particle cloud (a copy) or None."""
        return self.tracker.particles()
