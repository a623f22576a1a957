"""
Lockstep replay: the next frame goes out only when the graph has finished the previous one.

A frame is finished when every tracker has sent its status for it, the detector (when there is
one) has said which beacons it detected in it, every tracker the detector initialised on it has
said it is tracking (or refused the detection), and the localizer (when there is one) has
reported the frame solved or rejected with as many beacons as the trackers are tracking.
``FrameGate`` is that rule without rclpy; ``GraphGate`` subscribes to the per-frame status topics
(omni_common.frame_status) and blocks on a condition variable until the rule holds or the
per-frame timeout passes. ``FrameReports`` applies the same rule to the last few frames by stamp:
the detector and the trackers wait on it for their previous frame before they predict from its
pose (omni_tracker.localizer_feedback).
"""
import threading
from dataclasses import dataclass, field

from omni_common.frame_status import (DETECTOR_STATUS_NAME, DETECTOR_STATUS_TOPIC,
                                      parse_pose_status, POSE_STATUS_TOPIC,
                                      TRACKER_STATUS_TOPIC, status_values)

TRACKING = 'tracking'
# the state a tracker reports for a frame whose detection it could not start on (no beacon
# evidence there, or a bad detection): it has answered the detection
REFUSED = 'refused'


@dataclass
class _Frame:
    stamp_ns: int
    states: dict = field(default_factory=dict)     # tracker name -> set of states reported
    detected: frozenset = None                     # beacons the detector found (None: no word)
    solved_with: set = field(default_factory=set)  # beacon counts the localizer reported


class FrameGate:
    """Which reports one outstanding frame still lacks (no rclpy)."""

    def __init__(self, trackers, detector=True, localizer=True):
        """Wait on ``trackers`` (beacon names), and on the detector / localizer when true."""
        self.trackers = list(trackers)
        if not self.trackers:
            raise ValueError('lockstep needs at least one tracker to wait on')
        self.detector = detector
        self.localizer = localizer
        self.frame = None

    def expect(self, stamp_ns):
        """Start waiting for the frame stamped ``stamp_ns``; forget the previous one."""
        self.frame = _Frame(int(stamp_ns))

    def _current(self, stamp_ns):
        return self.frame if self.frame is not None and self.frame.stamp_ns == stamp_ns else None

    def on_tracker(self, name, stamp_ns, state):
        """Record that tracker ``name`` reported ``state`` for the frame ``stamp_ns``."""
        frame = self._current(stamp_ns)
        if frame is not None and name in self.trackers:
            frame.states.setdefault(name, set()).add(state)

    def on_detector(self, stamp_ns, detected):
        """Record that the detector handled the frame and found the beacons ``detected``."""
        frame = self._current(stamp_ns)
        if frame is not None:
            frame.detected = frozenset(detected)

    def on_localizer(self, stamp_ns, beacons):
        """Record that the localizer solved or rejected the frame with ``beacons`` beacons."""
        frame = self._current(stamp_ns)
        if frame is not None:
            frame.solved_with.add(int(beacons))

    def missing(self):
        """List what the outstanding frame still waits for (empty: finished)."""
        if self.frame is None:
            return []
        return frame_missing(self.frame, self.trackers, self.detector, self.localizer)


def frame_missing(frame, trackers, detector=True, localizer=True, detector_moved_on=False):
    """
    List what ``frame`` (a _Frame) still lacks under the lockstep rule (empty: finished).

    ``detector_moved_on``: the detector has reported a later frame (it skipped this one, or no
    detection for this one can come any more).
    """
    missing = []
    detected = frame.detected
    if detected is None and detector_moved_on:
        detected = frozenset()
    if detector and detected is None:
        missing.append('beacon_detector')
    for name in trackers:
        states = frame.states.get(name)
        if not states:
            missing.append('beacon_tracker_%s' % name)
        elif detected and name in detected and TRACKING not in states \
                and REFUSED not in states:
            missing.append('beacon_tracker_%s initialisation' % name)
    if localizer and not missing:
        tracking = sum(TRACKING in frame.states[name] for name in trackers)
        if tracking not in frame.solved_with:
            missing.append('localizer')
    return missing


class FrameReports:
    """
    The per-frame reports of the last few frames by stamp, and whether one is finished (no rclpy).

    What a node that predicts from the localizer's poses waits on for its previous frame: the
    rule of FrameGate (detector, every tracker, the localizer with as many beacons as are
    tracking), so the localizer's answer it finds is its final one for that frame (a tracker
    initialised on the frame by a detection makes the localizer answer it twice).
    """

    def __init__(self, keep=64):
        """Remember the reports of ``keep`` frames at most."""
        from collections import OrderedDict
        self.frames = OrderedDict()        # stamp ns -> _Frame
        self.keep = int(keep)
        self.detector_ns = None            # the detector's latest report (it goes in order)
        self.tracker_ns = {}               # each tracker's latest report (they go in order)

    def _frame(self, stamp_ns):
        stamp_ns = int(stamp_ns)
        frame = self.frames.get(stamp_ns)
        if frame is None:
            frame = self.frames[stamp_ns] = _Frame(stamp_ns)
            while len(self.frames) > self.keep:
                self.frames.popitem(last=False)
        return frame

    def _later(self, stamp_ns):
        return [frame for stamp, frame in self.frames.items() if stamp >= stamp_ns]

    def on_tracker(self, name, stamp_ns, state):
        """Record that tracker ``name`` reported ``state`` for the frame ``stamp_ns``."""
        stamp_ns = int(stamp_ns)
        if stamp_ns < self.tracker_ns.get(name, stamp_ns):
            # stamps went back (a bag replayed again): its reports of the old run are void
            for frame in self._later(stamp_ns):
                frame.states.pop(name, None)
        self.tracker_ns[name] = stamp_ns
        self._frame(stamp_ns).states.setdefault(name, set()).add(state)

    def on_detector(self, stamp_ns, detected):
        """Record that the detector handled the frame and found the beacons ``detected``."""
        stamp_ns = int(stamp_ns)
        if self.detector_ns is not None and stamp_ns < self.detector_ns:
            for frame in self._later(stamp_ns):
                frame.detected = None
        self._frame(stamp_ns).detected = frozenset(detected)
        self.detector_ns = stamp_ns

    def restart_localizer(self, stamp_ns):
        """
        Forget the localizer's reports of frames from ``stamp_ns`` on (the caller's went back).

        The localizer answers frames out of order (a late track re-opens a frame), so its own
        stamps do not tell a new run; the caller's images do, before the localizer can answer
        any frame of the new run.
        """
        for frame in self._later(int(stamp_ns)):
            frame.solved_with.clear()

    def on_localizer(self, stamp_ns, beacons):
        """Record that the localizer solved or rejected the frame with ``beacons`` beacons."""
        self._frame(stamp_ns).solved_with.add(int(beacons))

    def missing(self, stamp_ns, trackers, detector=True, localizer=True):
        """List what the frame ``stamp_ns`` still lacks (empty: finished)."""
        frame = self.frames.get(int(stamp_ns)) or _Frame(int(stamp_ns))
        moved_on = self.detector_ns is not None and self.detector_ns > stamp_ns
        return frame_missing(frame, trackers, detector, localizer, moved_on)


class GraphGate:
    """FrameGate fed by the live per-frame status topics of ``node`` (spun by someone else)."""

    def __init__(self, node, trackers, detector=True, localizer=True, timeout=10.0):
        """Subscribe on ``node``; ``timeout``: seconds one frame may take before it is counted."""
        from diagnostic_msgs.msg import DiagnosticArray

        from omni_common.qos import RELIABLE_QOS
        self.gate = FrameGate(trackers, detector, localizer)
        self.timeout = float(timeout)
        self.timeouts = []                 # (stamp_ns, what was missing)
        self.frames = 0
        self._condition = threading.Condition()
        self.subscriptions = []
        for name in self.gate.trackers:
            self.subscriptions.append(node.create_subscription(
                DiagnosticArray, TRACKER_STATUS_TOPIC % name,
                lambda msg, name=name: self._on_tracker(name, msg), RELIABLE_QOS))
        if detector:
            self.subscriptions.append(node.create_subscription(
                DiagnosticArray, DETECTOR_STATUS_TOPIC, self._on_detector, RELIABLE_QOS))
        if localizer:
            self.subscriptions.append(node.create_subscription(
                DiagnosticArray, POSE_STATUS_TOPIC, self._on_localizer, RELIABLE_QOS))

    def connected(self):
        """Tell whether every status subscription has matched a publisher."""
        return all(s.get_publisher_count() >= 1 for s in self.subscriptions)

    def unconnected_topics(self):
        """List the status topics without a matched publisher."""
        return [s.topic_name for s in self.subscriptions if s.get_publisher_count() < 1]

    def _update(self, apply):
        with self._condition:
            apply()
            self._condition.notify_all()

    def _on_tracker(self, name, msg):
        from omni_common.stamps import stamp_to_ns
        values = status_values(msg, 'beacon_%s' % name) or {}
        self._update(lambda: self.gate.on_tracker(name, stamp_to_ns(msg.header.stamp),
                                                  values.get('state', '')))

    def _on_detector(self, msg):
        from omni_common.stamps import stamp_to_ns
        values = status_values(msg, DETECTOR_STATUS_NAME) or {}
        detected = values.get('detected', '').split()
        self._update(lambda: self.gate.on_detector(stamp_to_ns(msg.header.stamp), detected))

    def _on_localizer(self, msg):
        parsed = parse_pose_status(msg)
        if parsed is not None:
            self._update(lambda: self.gate.on_localizer(parsed[0], parsed[2]))

    def expect(self, stamp_ns):
        """Call before publishing the frame stamped ``stamp_ns``."""
        with self._condition:
            self.gate.expect(stamp_ns)

    def wait(self, should_stop=lambda: False):
        """Block until the expected frame is finished; True, or False on a (counted) timeout."""
        import time
        deadline = time.monotonic() + self.timeout
        with self._condition:
            while True:
                missing = self.gate.missing()
                if not missing:
                    self.frames += 1
                    return True
                if should_stop():
                    return False
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    self.frames += 1
                    self.timeouts.append((self.gate.frame.stamp_ns, missing))
                    return False
                # woken by every status message; the short slice only re-checks should_stop
                self._condition.wait(min(remaining, 0.2))

    def summary(self):
        """Summarise in one line: frames gated, frames timed out and what they lacked."""
        if not self.timeouts:
            return 'lockstep: %d frames, 0 timed out' % self.frames
        lacking = {}
        for _, missing in self.timeouts:
            for what in missing:
                lacking[what] = lacking.get(what, 0) + 1
        return 'lockstep: %d frames, %d timed out after %.3g s (waiting for %s)' % (
            self.frames, len(self.timeouts), self.timeout,
            ', '.join('%s %d' % item for item in sorted(lacking.items())))
