"""
beacon_tracker node: one beacon's particle-filter tracker (run one process per beacon).

Keeps the last few frames; a detection for one of them (re)initialises the tracker there and the
later buffered frames are tracked at once, so no frame after a detection goes without a track.
Per frame: /omni/beacon_<name>/track (while tracking), /omni/beacon_<name>/status (always) and,
if enabled, /omni/beacon_<name>/particles.
"""
from collections import deque

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import Image

from omni_calib.camera_params import (CAMERA_PARAMETERS, camera_model_from_parameters,
                                      image_size_mismatch)
from omni_common.diagnostics import OK, WARN, DiagnosticsReporter
from omni_common.image_codec import ImageDecodeError, image_to_bgr
from omni_common.input_counts import InputCounts
from omni_common.node_main import run_node
from omni_common.params import ParameterError, ParamSpec, config_from, declare_parameters
from omni_common.qos import RELIABLE_QOS, SENSOR_QOS
from omni_tracker.appearance import (BeaconAppearance, MIN_RADIUS_PARAMETER,
                                     lacks_beacon_evidence)
from omni_tracker.beacon_tracking import (TRACKER_PARAMETERS, TRACKING, BeaconTracker,
                                          TrackerConfig)
from omni_tracker.messages import (parse_detection, particles_message, status_message,
                                   track_message)
from omni_tracker.particle_filter import PARTICLE_FILTER_PARAMETERS, ParticleFilterConfig
from omni_common.stamps import STAMP_PARAMETERS, AbsurdStamps, stamp_to_ns

# the camera parameters give the image size frames must have
PARAMS = STAMP_PARAMETERS + CAMERA_PARAMETERS + [MIN_RADIUS_PARAMETER] + [
    ParamSpec('beacon_name', 'a', 'beacon identity; topics are /omni/beacon_<name>/...'),
    ParamSpec('beacon_colour', [40.0, 40.0, 220.0], 'beacon colour, BGR 0..255', 0.0, 255.0),
    ParamSpec('image_topic', '/omni/image_raw', 'input image topic'),
    ParamSpec('publish_particles', False, 'publish the particle cloud as geometry_msgs/PoseArray'),
    ParamSpec('backfill_frames', 3,
              'at start-up, frames before the first detection that are tracked '
              'backwards so they get tracks too (0: off)', 0, 20),
    ParamSpec('buffer_frames', 20,
              'frames kept to initialise on a late-arriving detection', 1, 100),
    ParamSpec('seed', 0, 'random seed of the particle filter', 0, 2 ** 31 - 1),
] + PARTICLE_FILTER_PARAMETERS + TRACKER_PARAMETERS


class BeaconTrackerNode(Node):
    def __init__(self):
        super().__init__('beacon_tracker')
        p = declare_parameters(self, PARAMS)
        if len(p.beacon_colour) != 3:
            raise ParameterError("parameter 'beacon_colour' needs three BGR values")
        if not p.beacon_name or not p.beacon_name.replace('_', '').isalnum():
            raise ParameterError("parameter 'beacon_name' must be a non-empty identifier, got %r"
                                 % p.beacon_name)
        try:
            appearance = BeaconAppearance(p.beacon_name, tuple(p.beacon_colour))
            self.appearance, self.min_radius = appearance, p.min_radius
            self.make_tracker = lambda seed: BeaconTracker(
                appearance, config_from(ParticleFilterConfig, p), config_from(TrackerConfig, p),
                seed=seed)
            self.tracker = self.make_tracker(p.seed)
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        self.name = p.beacon_name
        self.seed = p.seed
        self.backfill_frames = p.backfill_frames
        # newest frame this tracker published a track for
        self.last_tracked_ns = None
        self.publish_particles = p.publish_particles
        self.frames = deque(maxlen=p.buffer_frames)   # (stamp_ns, header, bgr)
        # (stamp_ns, u, v, radius) for a frame not yet seen
        self.pending_detection = None
        self.counts = {'frames': 0, 'tracks': 0, 'initialisations': 0,
                       'losses': 0, 'backfilled': 0}
        self.input_counts = InputCounts()
        self.camera_model = camera_model_from_parameters(p)
        self.image_size_mismatches = 0
        self.absurd_stamps = AbsurdStamps.from_parameters(p)
        base = '/omni/beacon_%s' % self.name
        self.track_pub = self.create_publisher(Odometry, base + '/track', RELIABLE_QOS)
        self.status_pub = self.create_publisher(DiagnosticArray, base + '/status', RELIABLE_QOS)
        self.particles_pub = self.create_publisher(PoseArray, base + '/particles', SENSOR_QOS) \
            if self.publish_particles else None
        self.diagnostics = DiagnosticsReporter(self, 'beacon_tracker_%s' % self.name)
        self.diagnostics.set(WARN, 'waiting for a detection')
        self.create_subscription(PoseWithCovarianceStamped, base + '/detection',
                                 self.on_detection, RELIABLE_QOS)
        self.create_subscription(Image, p.image_topic, self.on_image, SENSOR_QOS)

    def on_image(self, msg, info):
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
        if self.frames and stamp_ns < self.frames[-1][0]:
            self.restart(stamp_ns)
        self.frames.append((stamp_ns, msg.header, bgr.copy()))
        pending = self.pending_detection
        if pending is not None and pending[0] == stamp_ns and self.tracker.state != TRACKING:
            self.pending_detection = None
            self.initialise_on(len(self.frames) - 1, *pending[1:])
        else:
            self.process(stamp_ns, msg.header, bgr)
        self.input_counts.on_processed()
        self.diagnostics.update(**self.input_counts.values())

    def restart(self, stamp_ns):
        """Stamps went backwards (a bag replayed again): start afresh, as on a clock jump."""
        self.get_logger().info('image stamps jumped back to %d.%09d: tracker restarted'
                               % divmod(stamp_ns, 10**9))
        self.tracker = self.make_tracker(self.seed)
        self.frames.clear()
        self.last_tracked_ns = self.pending_detection = None
        self.counts['restarts'] = self.counts.get('restarts', 0) + 1

    def process(self, stamp_ns, header, bgr):
        was_tracking = self.tracker.state == TRACKING
        out = self.tracker.update(bgr, stamp_ns * 1e-9)
        self.counts['frames'] += 1
        self.publish(header, out)
        if was_tracking and not out.tracking:
            self.counts['losses'] += 1
            self.get_logger().warning('beacon %s lost (confidence %.2f)'
                                      % (self.name, out.confidence))

    def publish(self, header, out):
        if out.tracking:
            stamp_ns = stamp_to_ns(header.stamp)
            self.last_tracked_ns = max(stamp_ns, self.last_tracked_ns or stamp_ns)
            self.track_pub.publish(track_message(header, self.name, out))
            self.counts['tracks'] += 1
            if self.particles_pub is not None:
                self.particles_pub.publish(particles_message(header, self.tracker.particles(),
                                                             self.tracker.filter.base_radius))
        self.status_pub.publish(status_message(header, self.name, out))
        self.diagnostics.set(OK if out.tracking else WARN, out.state, confidence=out.confidence,
                             ess=out.ess, **self.counts)

    def on_detection(self, msg):
        if self.tracker.state == TRACKING:
            return
        try:
            u, v, radius = parse_detection(msg)
        except ValueError as exc:
            self.diagnostics.bad_input(str(exc))
            return
        stamp_ns = stamp_to_ns(msg.header.stamp)
        index = next((i for i, (s, _, _) in enumerate(self.frames) if s == stamp_ns), None)
        if index is None:
            if not self.frames or stamp_ns > self.frames[-1][0]:
                # The detector was quicker than our copy of its frame: use it when that arrives.
                self.pending_detection = (stamp_ns, u, v, radius)
            else:
                self.get_logger().info('detection for a frame no longer buffered; waiting for '
                                       'the next', throttle_duration_sec=5.0)
            return
        self.initialise_on(index, u, v, radius)

    def initialise_on(self, index, u, v, radius):
        stamp_ns, header, bgr = self.frames[index]
        # a detection is a claim: start only where the frame shows the beacon's colour blob
        weak = lacks_beacon_evidence(bgr, self.appearance, u, v, radius, self.min_radius)
        if weak:
            self.counts['refused_detections'] = self.counts.get('refused_detections', 0) + 1
            self.diagnostics.bad_input('detection refused: %s' % weak)
            self.diagnostics.update(refused_detections=self.counts['refused_detections'])
            return
        try:
            out = self.tracker.initialise(bgr, stamp_ns * 1e-9, u, v, radius)
        except ValueError as exc:
            self.diagnostics.bad_input('cannot initialise: %s' % exc)
            return
        self.counts['initialisations'] += 1
        self.get_logger().info('beacon %s initialised at (%.2f, %.2f) r=%.2f'
                               % (self.name, u, v, radius))
        previously_tracked_ns = self.last_tracked_ns
        self.publish(header, out)
        self.backfill(index, u, v, radius, previously_tracked_ns)
        # Catch up on frames that arrived after the detected one.
        for later_ns, later_header, later_bgr in list(self.frames)[index + 1:]:
            self.process(later_ns, later_header, later_bgr)

    def backfill(self, index, u, v, radius, previously_tracked_ns):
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
        for older_ns, older_header, older_bgr in reversed(older):
            out = backward.update(older_bgr, -older_ns * 1e-9)
            if not out.tracking:
                break
            msg = track_message(older_header, self.name, out)
            rates = msg.twist.twist.linear  # the backward filter runs in reversed time
            rates.x, rates.y, rates.z = -rates.x, -rates.y, -rates.z
            self.track_pub.publish(msg)
            self.counts['backfilled'] += 1


def main(args=None):
    return run_node(BeaconTrackerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
