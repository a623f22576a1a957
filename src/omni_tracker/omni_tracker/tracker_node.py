"""
beacon_tracker node: one beacon's particle-filter tracker (run one process per beacon).

The logic is omni_tracker.tracker_core.TrackerCore; this node converts messages. Per frame:
/omni/beacon_<name>/track (while tracking), /omni/beacon_<name>/status (always) and, if enabled,
/omni/beacon_<name>/particles. The localizer's poses (agv/pose, and the pose in its per-frame
status) and odometry (odom) predict where the beacon is in the next frame
(omni_tracker.motion_prediction); a frame to predict waits, bounded, for the localizer's word on
the previous one (omni_tracker.localizer_feedback).
"""
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from omni_calib.camera_params import camera_model_from_parameters, image_size_mismatch
from omni_common.diagnostics import DiagnosticsReporter, OK, WARN
from omni_common.image_codec import image_to_bgr, ImageDecodeError
from omni_common.input_counts import InputCounts
from omni_common.node_main import run_node
from omni_common.params import declare_parameters
from omni_common.qos import (PER_FRAME_PUBLISHER_QOS, PER_FRAME_SUBSCRIBER_QOS, RELIABLE_QOS,
                             SENSOR_QOS)
from omni_common.shared_image import subscribe_image
from omni_common.stamps import AbsurdStamps, stamp_to_ns
from omni_tracker import tracker_core
from omni_tracker.localizer_feedback import LocalizerFeedback
from omni_tracker.messages import (ODOMETRY_TOPIC, parse_detection, parse_odometry_twist,
                                   parse_robot_pose, particles_message, ROBOT_POSE_TOPIC,
                                   status_message, track_message)
from omni_tracker.tracker_core import TrackerCore
from rclpy.node import Node

PARAMS = tracker_core.PARAMS


class BeaconTrackerNode(Node):
    """Wiring of TrackerCore: image and detection in; track, status, particles out."""

    def __init__(self, image_source=None, **node_options):
        """Start; ``image_source``: the process's shared images (omni_common.shared_image)."""
        super().__init__('beacon_tracker', **node_options)
        p = declare_parameters(self, PARAMS)
        self.core = TrackerCore(p)
        self.name = p.beacon_name
        self.input_counts = InputCounts()
        self.camera_model = camera_model_from_parameters(p)
        self.image_size_mismatches = 0
        self.absurd_stamps = AbsurdStamps.from_parameters(p)
        base = 'omni/beacon_%s' % self.name
        self.track_pub = self.create_publisher(Odometry, base + '/track', PER_FRAME_PUBLISHER_QOS)
        self.status_pub = self.create_publisher(DiagnosticArray, base + '/status',
                                                PER_FRAME_PUBLISHER_QOS)
        self.particles_pub = self.create_publisher(PoseArray, base + '/particles', SENSOR_QOS) \
            if p.publish_particles else None
        self.diagnostics = DiagnosticsReporter(self, 'beacon_tracker_%s' % self.name)
        self.diagnostics.set(WARN, 'waiting for a detection')
        # Created before the image subscription: a pose and an image ready at once are taken in
        # this order, so a frame is predicted from the poses of the frames before it.
        self.create_subscription(PoseWithCovarianceStamped, ROBOT_POSE_TOPIC, self.on_robot_pose,
                                 RELIABLE_QOS)
        self.create_subscription(Odometry, ODOMETRY_TOPIC, self.on_odometry, RELIABLE_QOS)
        self.create_subscription(PoseWithCovarianceStamped, base + '/detection',
                                 self.on_detection, PER_FRAME_SUBSCRIBER_QOS)
        self.feedback = LocalizerFeedback(self, p.feedback_timeout, p.beacon_names, self.core,
                                          self.process_frame, own_tracker=self.name)
        subscribe_image(self, image_source, p.image_topic, self.on_image, SENSOR_QOS)

    def on_robot_pose(self, msg):
        """Take the localizer's pose: the motion prediction's input."""
        self.core.on_pose(*parse_robot_pose(msg))

    def on_odometry(self, msg):
        """Take odometry's twist: the motion prediction's velocity when recent."""
        self.core.on_odometry(*parse_odometry_twist(msg))

    def on_image(self, msg, info):
        """Decode the frame and hand it to the core (``info``: rclpy's message info)."""
        self.input_counts.on_received(info)
        if self.absurd_stamps.ignore(stamp_to_ns(msg.header.stamp), self, self.diagnostics,
                                     'image'):
            return
        mismatch = image_size_mismatch(self.camera_model, msg.width, msg.height)
        if mismatch:
            self.image_size_mismatches += 1
            self.diagnostics.bad_input(mismatch)
            self.diagnostics.update(image_size_mismatches=self.image_size_mismatches)
            return
        try:
            bgr = image_to_bgr(msg)
        except ImageDecodeError as exc:
            self.diagnostics.bad_input(str(exc))
            self.diagnostics.update(**self.input_counts.values())
            return
        stamp_ns = stamp_to_ns(msg.header.stamp)
        # a frame to predict waits for the localizer's word on the previous one (not blocking)
        self.feedback.frame(stamp_ns, lambda: self.core.awaits_feedback(stamp_ns),
                            (stamp_ns, bgr, msg.header))
        self.update_counts()

    def process_frame(self, frame):
        """Track a frame (now, or once the localizer's word on the previous one is in)."""
        stamp_ns, bgr, header = frame
        # the core keeps the read-only view (and with it the message) in its frame buffer: no copy
        self.emit(self.core.on_image(stamp_ns, bgr, header))
        self.input_counts.on_processed()
        self.update_counts()

    def update_counts(self):
        """Frame and feedback counters into the diagnostics."""
        self.diagnostics.update(**self.input_counts.values(), **self.feedback.counts)

    def on_detection(self, msg):
        """Pass a detection on: it (re)starts the track on its frame when not tracking."""
        if self.core.tracking:
            return
        try:
            u, v, radius = parse_detection(msg)
        except ValueError as exc:
            self.diagnostics.bad_input(str(exc))
            return
        self.emit(self.core.on_detection(stamp_to_ns(msg.header.stamp), u, v, radius))

    def emit(self, events):
        """Publish the core's outputs in order; log what is worth a line."""
        for event in events:
            out = event.output
            if event.kind == tracker_core.TRACK:
                self.track_pub.publish(track_message(event.tag, self.name, out))
                if self.particles_pub is not None and event.detail != tracker_core.BACKFILL:
                    self.particles_pub.publish(particles_message(
                        event.tag, self.core.particles(), self.core.tracker.filter.base_radius))
            elif event.kind == tracker_core.STATUS:
                self.status_pub.publish(status_message(event.tag, self.name, out))
                self.feedback.on_own_tracker_status(self.name, event.stamp_ns, out.state)
                self.diagnostics.set(OK if out.tracking else WARN, out.state,
                                     confidence=out.confidence, ess=out.ess, **self.core.counts)
            elif event.kind == tracker_core.LOST:
                self.get_logger().warning('beacon %s lost (confidence %.2f)'
                                          % (self.name, out.confidence))
            elif event.kind == tracker_core.INITIALISED:
                self.get_logger().info('beacon %s initialised at (%.2f, %.2f) r=%.2f'
                                       % (self.name, out.u, out.v, out.radius))
            elif event.kind == tracker_core.BAD_DETECTION:
                self.diagnostics.bad_input('cannot initialise: %s' % event.detail)
            elif event.kind == tracker_core.REFUSED_DETECTION:
                self.diagnostics.bad_input('detection refused: %s' % event.detail)
                self.diagnostics.update(refused_detections=self.core.counts['refused_detections'])
            elif event.kind == tracker_core.RESTARTED:
                self.get_logger().info('image stamps jumped back to %d.%09d: tracker restarted'
                                       % divmod(event.stamp_ns, 10**9))
            elif event.kind == tracker_core.STALE_DETECTION:
                self.get_logger().info('detection for a frame no longer buffered; waiting for '
                                       'the next', throttle_duration_sec=5.0)

    def close(self):
        """Log what the wait for the localizer's word did (run_node calls this at shutdown)."""
        self.get_logger().info('tracker %s stopping: %s' % (self.name, self.feedback.summary()))


def main(args=None):
    """Run the node (ros2 run omni_tracker beacon_tracker)."""
    return run_node(BeaconTrackerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
