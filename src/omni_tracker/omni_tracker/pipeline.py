"""
Offline detector + per-beacon trackers over a frame sequence, in one loop, no rclpy.

TrackingGraph runs the nodes' own cores (detector_core, tracker_core) with the nodes' parameters,
in the live graph's order; the offline graph (omni_bringup.offline_graph) and bag_eval --offline
use it. track_frames, for the tracking evaluation, runs the algorithm objects directly: trackers
that are tracking are updated first; then a tracker that was not tracking is (re)initialised
from the detector on that frame, near its last known position and, when the detector knows the
beacon map, consistent with the beacons tracked on that same frame.
"""
from omni_common.beacon_map import PAPER_BEACONS
from omni_common.frame_status import parse_pose_status
from omni_common.params import ParameterError
from omni_common.stamps import ns_to_stamp, stamp_to_ns
from omni_tracker.beacon_geometry import paper_consistency
from omni_tracker.beacon_tracking import TRACKING, BeaconTracker
from omni_tracker.detector import BeaconDetector
from omni_tracker.detector_core import DetectorCore
from omni_tracker.messages import (detection_message, parse_detection, parse_odometry_twist,
                                   parse_robot_pose, parse_status, status_message,
                                   track_message)
from omni_tracker.tracker_core import STATUS, TRACK, TrackerCore


def default_detector(appearances):
    """
    Build a detector with the paper's beacon map and nominal lens.

    That is when the names are the paper's (a, b); else one that goes by colour and last known
    positions only.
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
            found = detector.detect(image, priors=priors, names=need, anchors=anchors)
            for name, det in found.items():
                outputs[name] = trackers[name].initialise(image, stamp, det.u, det.v, det.radius)
        for name, tracker in trackers.items():
            if name not in outputs:
                outputs[name] = tracker.update(image, stamp)   # waiting / lost: no estimate
            if outputs[name].tracking:
                priors[name] = (outputs[name].u, outputs[name].v)
        yield outputs


class TrackingGraph:
    """
    The detector and tracker cores wired as the live graph wires their nodes, no DDS.

    Per frame, in the live graph's order: the detector judges the frame by what the trackers
    said about earlier frames, every tracker takes the frame, then the detections reach their
    trackers. What the trackers publish passes through the same message conversions as live
    (omni_tracker.messages) before the detector hears it, and goes to ``listeners`` too
    (callables (name, TrackerEvent, message)). ``now`` is a clock that never lets a status
    time out, as in a lockstep replay.
    """

    def __init__(self, detector_values, tracker_values, listeners=()):
        self.detector = DetectorCore(detector_values)
        self.trackers = {}
        for values in tracker_values:
            if values.beacon_name in self.trackers:
                raise ParameterError('two trackers for beacon %r' % values.beacon_name)
            self.trackers[values.beacon_name] = TrackerCore(values)
        missing = sorted(set(self.detector.names) - set(self.trackers))
        if missing:
            raise ParameterError('no tracker for beacon(s) %s' % ', '.join(missing))
        self.listeners = list(listeners)
        self.now = 0.0

    def process(self, stamp_ns, bgr, frame_id=''):
        """Run one frame through the graph; returns {name: [TrackerEvent]} in publish order."""
        from std_msgs.msg import Header
        header = Header(stamp=ns_to_stamp(stamp_ns), frame_id=frame_id)
        self.detector.begin_frame(stamp_ns)
        wanted = self.detector.wanted(stamp_ns, self.now)
        detections = self.detector.detect(bgr, stamp_ns, wanted) if wanted else {}
        events = {name: [] for name in self.trackers}
        for name, tracker in self.trackers.items():
            events[name] += self._deliver(name, tracker.on_image(stamp_ns, bgr, header))
        for name, detection in detections.items():
            if name not in self.trackers:
                continue
            u, v, radius = parse_detection(detection_message(header, detection))
            events[name] += self._deliver(name, self.trackers[name].on_detection(
                stamp_ns, u, v, radius))
        return events

    def on_robot_pose(self, msg):
        """Hand a published robot pose (PoseWithCovarianceStamped) to the detector and trackers."""
        pose = parse_robot_pose(msg)
        self.detector.on_pose(*pose)
        for tracker in self.trackers.values():
            tracker.on_pose(*pose)

    def on_localizer_status(self, msg):
        """Hand the localizer's per-frame status (DiagnosticArray) to the detector and trackers."""
        parsed = parse_pose_status(msg)
        if parsed is None:
            return
        stamp_ns, _, _, pose = parsed
        # offline every node has heard everything of a frame before the next: each is final
        for core in [self.detector] + list(self.trackers.values()):
            core.on_feedback(stamp_ns, pose)
            core.on_final(stamp_ns)

    def on_odometry(self, msg):
        """Hand an odometry message (nav_msgs/Odometry) to the detector and trackers."""
        twist = parse_odometry_twist(msg)
        self.detector.on_odometry(*twist)
        for tracker in self.trackers.values():
            tracker.on_odometry(*twist)

    def _deliver(self, name, events):
        for event in events:
            if event.kind == TRACK:
                msg = track_message(event.tag, name, event.output)
                self.detector.on_track(name, stamp_to_ns(msg.header.stamp),
                                       msg.pose.pose.position.x, msg.pose.pose.position.y,
                                       msg.twist.twist.linear.x, msg.twist.twist.linear.y)
            elif event.kind == STATUS:
                msg = status_message(event.tag, name, event.output)
                self.detector.on_status(name, stamp_to_ns(msg.header.stamp),
                                        *parse_status(msg, name), self.now)
            else:
                continue
            for listener in self.listeners:
                listener(name, event, msg)
        return events
