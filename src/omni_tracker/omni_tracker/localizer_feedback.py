"""
The localizer's word on a node's previous frame, waited for without blocking (rclpy side).

The detector and the trackers predict a frame's beacon pixels from the localizer's poses
(omni_tracker.motion_prediction). The previous frame's pose and the next image come from two
processes and may arrive in either order, so a node holds a frame that will be predicted until
the localizer's status of its previous frame is in (POSE_STATUS_TOPIC: one per frame, with the
pose it published), then predicts from every pose up to that frame. The wait is bounded by the
``feedback_timeout`` parameter, on a steady-clock timer; the held frame is processed from the
status callback or the timer, never by blocking the executor. No wait when no localizer
publishes the status topic (a node run alone), or when the core lacks nothing.
"""
from diagnostic_msgs.msg import DiagnosticArray
from omni_common.frame_status import parse_pose_status, POSE_STATUS_TOPIC
from omni_common.qos import RELIABLE_QOS
from omni_tracker.motion_prediction import FeedbackWait
from rclpy.clock import Clock, ClockType


class LocalizerFeedback:
    """
    Hold at most one frame of ``node`` until the localizer's word on the frame before it.

    ``on_answer(stamp_ns, pose)`` gives each localizer status to the node's core;
    ``process(payload)`` handles a frame (held or not); ``on_drop(payload)`` counts a held
    frame a newer one replaced.
    """

    def __init__(self, node, timeout, on_answer, process, on_drop):
        """Subscribe to the localizer's statuses on ``node``; ``timeout`` s at most per frame."""
        self.wait = FeedbackWait(timeout)
        self.on_answer_ = on_answer
        self.process = process
        self.on_drop = on_drop
        self.subscription = node.create_subscription(DiagnosticArray, POSE_STATUS_TOPIC,
                                                     self._on_status, RELIABLE_QOS)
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

    def localizer_present(self):
        """Whether a localizer publishes its per-frame statuses."""
        return self.subscription.get_publisher_count() > 0

    def frame(self, awaited_ns, payload):
        """
        Handle a new frame that lacks the word on ``awaited_ns`` (None: lacks nothing).

        Held until the word is in, or processed now; a frame held before it is dropped.
        """
        if self.wait.should_hold(awaited_ns, self.localizer_present()):
            replaced = self.wait.hold(awaited_ns, payload)
            if replaced is None:
                self.timer.reset()
            else:
                self.on_drop(replaced)
            return
        dropped = self.wait.drop()
        if dropped is not None:
            self._stop_timer()
            self.on_drop(dropped)
        self.process(payload)

    def _on_status(self, msg):
        parsed = parse_pose_status(msg)
        if parsed is None:
            return
        stamp_ns, _, _, pose = parsed
        self.on_answer_(stamp_ns, pose)
        released = self.wait.on_answer(stamp_ns)
        if released is not None:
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
