"""
beacon_detector node: publishes a detection for every beacon whose tracker is not tracking.

Subscribes /omni/image_raw and each tracker's status and track; the logic is
omni_tracker.detector_core.DetectorCore, this node converts messages. Detections go to
/omni/beacon_<name>/detection with the image's header. The localizer's poses (agv/pose, and the
pose in its per-frame status) and odometry (odom) predict the beacons' pixels: a lost beacon is
searched there first; a frame to predict waits, bounded, for the localizer's word on the
previous one (omni_tracker.localizer_feedback).
"""
import copy
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from omni_calib.camera_params import camera_model_from_parameters, image_size_mismatch
from omni_common.diagnostics import DiagnosticsReporter, OK, WARN
from omni_common.frame_status import (DETECTOR_STATUS_NAME, DETECTOR_STATUS_TOPIC,
                                      frame_status_message)
from omni_common.image_codec import image_to_bgr, ImageDecodeError
from omni_common.input_counts import InputCounts
from omni_common.node_main import run_node
from omni_common.params import declare_parameters
from omni_common.qos import (PER_FRAME_PUBLISHER_QOS, PER_FRAME_SUBSCRIBER_QOS, RELIABLE_QOS,
                             SENSOR_QOS)
from omni_common.shared_image import subscribe_image
from omni_common.stamps import stamp_to_ns
from omni_tracker import detector_core
from omni_tracker.detector_core import DetectorCore
from omni_tracker.localizer_feedback import LocalizerFeedback
from omni_tracker.messages import (detection_message, ODOMETRY_TOPIC, parse_odometry_twist,
                                   parse_robot_pose, parse_status, ROBOT_POSE_TOPIC)
from rclpy.node import Node

PARAMS = detector_core.PARAMS


class BeaconDetectorNode(Node):
    """Wiring of DetectorCore: image, statuses and tracks in; detections out."""

    def __init__(self, image_source=None, **node_options):
        """Start; ``image_source``: the process's shared images (omni_common.shared_image)."""
        super().__init__('beacon_detector', **node_options)
        p = declare_parameters(self, PARAMS)
        self.core = DetectorCore(p)
        self.names = self.core.names
        self.diagnostics = DiagnosticsReporter(self, 'beacon_detector')
        self.input_counts = InputCounts()
        self.camera_model = camera_model_from_parameters(p)
        self.image_size_mismatches = 0
        # one per image: which beacons were searched for and found (lockstep replay waits on it)
        self.frame_status_pub = self.create_publisher(DiagnosticArray, DETECTOR_STATUS_TOPIC,
                                                      PER_FRAME_PUBLISHER_QOS)
        self.publishers_ = {n: self.create_publisher(PoseWithCovarianceStamped,
                                                     'omni/beacon_%s/detection' % n,
                                                     PER_FRAME_PUBLISHER_QOS)
                            for n in self.names}
        for n in self.names:
            self.create_subscription(Odometry, 'omni/beacon_%s/track' % n,
                                     lambda msg, n=n: self.on_track(n, msg),
                                     PER_FRAME_SUBSCRIBER_QOS)
        self.create_subscription(PoseWithCovarianceStamped, ROBOT_POSE_TOPIC,
                                 lambda msg: self.core.on_pose(*parse_robot_pose(msg)),
                                 RELIABLE_QOS)
        self.create_subscription(Odometry, ODOMETRY_TOPIC,
                                 lambda msg: self.core.on_odometry(*parse_odometry_twist(msg)),
                                 RELIABLE_QOS)
        # Depth 1: when detection is slower than the camera, work on the newest frame, not a
        # backlog (a tracker can only initialise on a frame it still has buffered).
        newest_only = copy.copy(SENSOR_QOS)
        newest_only.depth = 1
        # the trackers' statuses come to on_status through the feedback's subscriptions
        self.feedback = LocalizerFeedback(self, p.feedback_timeout, self.names, self.core,
                                          self.process_frame, own_detector=True,
                                          on_tracker_status=self.on_status)
        subscribe_image(self, image_source, p.image_topic, self.on_image, newest_only)
        self.diagnostics.set(OK, 'waiting for images')

    def on_status(self, name, msg):
        """Pass a tracker's per-frame status (state and last position) to the core."""
        parsed = parse_status(msg, name)
        if parsed is not None:
            self.core.on_status(name, stamp_to_ns(msg.header.stamp), *parsed, time.monotonic())

    def on_track(self, name, msg):
        """Pass a tracker's track (position and pixel velocity) to the core."""
        self.core.on_track(name, stamp_to_ns(msg.header.stamp), msg.pose.pose.position.x,
                           msg.pose.pose.position.y, msg.twist.twist.linear.x,
                           msg.twist.twist.linear.y)

    def on_image(self, msg, info):
        """Detect the beacons whose trackers need one; say what was done with the frame."""
        self.input_counts.on_received(info)
        mismatch = image_size_mismatch(self.camera_model, msg.width, msg.height)
        if mismatch:
            self.image_size_mismatches += 1
            self.diagnostics.bad_input(mismatch)
            self.diagnostics.update(image_size_mismatches=self.image_size_mismatches)
            return
        stamp_ns = stamp_to_ns(msg.header.stamp)
        # a frame to predict waits for the localizer's word on the previous one (not blocking)
        self.feedback.frame(stamp_ns,
                            lambda: self.core.awaits_feedback(stamp_ns, time.monotonic()),
                            (msg, stamp_ns))
        self.update_counts()

    def update_counts(self):
        """Frame and feedback counters into the diagnostics."""
        self.diagnostics.update(**self.input_counts.values(), **self.feedback.counts)

    def process_frame(self, frame):
        """Detect on a frame (now, or once the localizer's word on the previous one is in)."""
        msg, stamp_ns = frame
        if self.core.begin_frame(stamp_ns):
            self.get_logger().info('image stamps jumped back to %d.%09d: detector restarted'
                                   % divmod(stamp_ns, 10**9))
        wanted = self.core.wanted(stamp_ns, time.monotonic())
        detected = self.detect(msg, stamp_ns, wanted) if wanted else {}
        if detected is not None:
            self.input_counts.on_processed()
        self.frame_status_pub.publish(frame_status_message(
            msg.header, DETECTOR_STATUS_NAME, OK if detected is not None else WARN, 'frame',
            searched=' '.join(wanted), detected=' '.join(sorted(detected or {}))))
        self.feedback.on_own_detector_status(stamp_ns, sorted(detected or {}))
        self.update_counts()

    def detect(self, msg, stamp_ns, wanted):
        """Detect the ``wanted`` beacons (the frame is decoded only then); None: undecodable."""
        try:
            bgr = image_to_bgr(msg)
        except ImageDecodeError as exc:
            self.diagnostics.bad_input(str(exc))
            return None
        detections = self.core.detect(bgr, stamp_ns, wanted)
        for name, det in detections.items():
            self.publishers_[name].publish(detection_message(msg.header, det))
        ok, message = self.core.summary(wanted, detections)
        self.diagnostics.set(OK if ok else WARN, message,
                             detections_published=self.core.detections_published,
                             last_scores=' '.join('%s=%.2f' % (n, d.score)
                                                  for n, d in sorted(detections.items())))
        return detections

    def close(self):
        """Log what the wait for the localizer's word did (run_node calls this at shutdown)."""
        self.get_logger().info('detector stopping: %s' % self.feedback.summary())


def main(args=None):
    """Run the node (ros2 run omni_tracker beacon_detector)."""
    return run_node(BeaconDetectorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
