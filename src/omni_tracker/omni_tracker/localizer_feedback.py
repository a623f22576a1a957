"""
The graph's last word on a node's previous frame, waited for without blocking (rclpy side).

The detector and the trackers predict a frame's beacon pixels from the localizer's poses
(omni_tracker.motion_prediction). The previous frame's pose and the next image come from two
processes and may arrive in either order, so a node holds a frame that will be predicted until
its previous frame is finished, by the lockstep replay's rule (omni_common.lockstep.FrameReports:
the detector's status, every tracker's, and the localizer's status with as many beacons as are
tracking; a tracker a detection initialises on a frame makes the localizer answer that frame
twice, and only the second answer has the pose). The localizer's status carries the pose it
published (one ordered topic), so every pose up to the previous frame is then in. The wait is
bounded by the ``feedback_timeout`` parameter on a steady-clock timer; the held frame is
processed from a status callback or the timer, never by blocking the executor. No wait when no
localizer publishes its statuses (a node run alone), or when the core lacks nothing.
"""
from diagnostic_msgs.msg import DiagnosticArray
from omni_common.frame_status import (DETECTOR_STATUS_NAME, DETECTOR_STATUS_TOPIC,
                                      parse_pose_status, POSE_STATUS_TOPIC, status_values,
                                      TRACKER_STATUS_TOPIC)
from omni_common.lockstep import FrameReports
from omni_common.qos import PER_FRAME_SUBSCRIBER_QOS
from omni_common.stamps import stamp_to_ns
from omni_tracker.motion_prediction import FeedbackWait
from rclpy.clock import Clock, ClockType


class LocalizerFeedback:
    """
    Hold at most one frame of ``node`` until the frame before it is finished.

    ``core`` takes each localizer status (``on_feedback(stamp_ns, pose)``) and the news that a
    frame is finished (``on_final(stamp_ns)``); ``process(payload)`` handles a frame (held or
    not): every frame received is processed, a held one at the latest when the next comes
    (``counts``'s ``feedback_late``; FeedbackWait). ``trackers``: the beacon names whose
    trackers' statuses count.

    A node's own statuses are passed in (``on_own_tracker_status``, ``on_own_detector_status``),
    not subscribed to: ``own_tracker`` (its beacon's name) or ``own_detector``. A node that uses
    the trackers' statuses itself gets each one from here (``on_tracker_status(name, msg)``): one
    subscription per topic and node, each a wake-up of its executor and a message taken.
    """

    def __init__(self, node, timeout, trackers, core, process, own_tracker=None,
                 own_detector=False, on_tracker_status=None):
        """Subscribe to the per-frame statuses on ``node``; ``timeout`` s at most per frame."""
        self.wait = FeedbackWait(timeout)
        self.reports = FrameReports()
        self.last_ns = None              # the newest frame's stamp (a jump back: a new run)
        self.core = core
        self.process = process
        self.node = node
        # the topics are kept, not the subscriptions: in the single-process graph these are
        # handed over in-process (omni_bringup.in_process), and their publishers are counted
        # on the graph
        self.localizer_topic = node.create_subscription(
            DiagnosticArray, POSE_STATUS_TOPIC, self._on_localizer,
            PER_FRAME_SUBSCRIBER_QOS).topic_name
        self.own_tracker = own_tracker
        self.own_detector = own_detector
        self.on_tracker_status = on_tracker_status
        self.detector_topic = None if own_detector else node.create_subscription(
            DiagnosticArray, DETECTOR_STATUS_TOPIC, self._on_detector,
            PER_FRAME_SUBSCRIBER_QOS).topic_name
        self.tracker_topics = {name: node.create_subscription(
            DiagnosticArray, TRACKER_STATUS_TOPIC % name,
            lambda msg, name=name: self._on_tracker(name, msg),
            PER_FRAME_SUBSCRIBER_QOS).topic_name
            for name in trackers if name != own_tracker}
        self.timer = None
        if self.wait.timeout > 0.0:
            # steady: a replay's simulated clock stands still while the graph works on a frame
            self.timer = node.create_timer(self.wait.timeout, self._on_timer,
                                           clock=Clock(clock_type=ClockType.STEADY_TIME),
                                           autostart=False)

    @property
    def counts(self):
        """Return the waits, timeouts and dropped held frames, for the diagnostics."""
        return dict(self.wait.counts)

    def summary(self):
        """Say what the waits did (the node logs it at shutdown)."""
        counts = self.wait.counts
        return ('localizer feedback: %d frames held, %d timed out, %d went on late (a newer '
                'frame came)' % (counts['feedback_waits'], counts['feedback_timeouts'],
                                 counts['feedback_late']))

    def missing(self, stamp_ns):
        """List what the frame ``stamp_ns`` lacks: the nodes that publish their statuses."""
        trackers = [name for name, topic in self.tracker_topics.items()
                    if self._published(topic)]
        if self.own_tracker is not None:
            trackers.append(self.own_tracker)
        detector = self.own_detector or self._published(self.detector_topic)
        return self.reports.missing(stamp_ns, trackers, detector=detector)

    def frame(self, stamp_ns, awaits, payload):
        """
        Handle the new frame ``stamp_ns``; ``awaits()``: the frame whose final word it lacks.

        A frame still held goes on first (late: the graph is behind). The new one is held
        until the frame it awaits is finished, or processed now.
        """
        late = self.wait.release_late()
        if late is not None:
            self._stop_timer()
            self.process(late)
        if self.last_ns is not None and stamp_ns < self.last_ns:
            self.reports.restart_localizer(stamp_ns)
        self.last_ns = stamp_ns
        awaited_ns = awaits()     # after the late frame: it may be the one awaited now
        if awaited_ns is not None and not self.missing(awaited_ns):
            self.core.on_final(awaited_ns)
            awaited_ns = None
        if self.wait.should_hold(awaited_ns, self._published(self.localizer_topic)):
            self.wait.hold(awaited_ns, payload)
            self.timer.reset()
            return
        self.process(payload)

    def _published(self, topic):
        return self.node.count_publishers(topic) > 0

    def on_own_tracker_status(self, name, stamp_ns, state):
        """Record this node's own tracker status (it need not come back over DDS first)."""
        self.reports.on_tracker(name, stamp_ns, state)
        self._check()

    def on_own_detector_status(self, stamp_ns, detected):
        """Record this node's own detector status."""
        self.reports.on_detector(stamp_ns, detected)
        self._check()

    def _on_localizer(self, msg):
        parsed = parse_pose_status(msg)
        if parsed is None:
            return
        stamp_ns, _, beacons, pose = parsed
        self.core.on_feedback(stamp_ns, pose)
        self.reports.on_localizer(stamp_ns, beacons)
        self.wait.quiet = False          # the localizer answers (again)
        self._check()

    def _on_detector(self, msg):
        values = status_values(msg, DETECTOR_STATUS_NAME)
        if values is not None:
            self.reports.on_detector(stamp_to_ns(msg.header.stamp),
                                     values.get('detected', '').split())
            self._check()

    def _on_tracker(self, name, msg):
        if self.on_tracker_status is not None:
            self.on_tracker_status(name, msg)
        values = status_values(msg, 'beacon_%s' % name)
        if values is not None:
            self.reports.on_tracker(name, stamp_to_ns(msg.header.stamp),
                                    values.get('state', ''))
            self._check()

    def _check(self):
        pending = self.wait.pending
        if pending is None or self.missing(pending[0]):
            return
        self.core.on_final(pending[0])
        released = self.wait.on_answer(pending[0])
        self._stop_timer()
        self.process(released)

    def _on_timer(self):
        self._stop_timer()
        released = self.wait.time_out()
        if released is not None:
            self.process(released)

    def _stop_timer(self):
        if self.timer is not None:
            self.timer.cancel()
