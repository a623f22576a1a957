"""
beacon_detector node: publishes a detection for every beacon whose tracker is not tracking.

Subscribes /omni/image_raw and each tracker's status and track; on a frame, beacons whose tracker
reported waiting/lost (or has said nothing for status_timeout seconds, e.g. it is not up yet or
was restarted) are detected (omni_tracker.detector) near their last known position and published
on /omni/beacon_<name>/detection with the image's header. With use_geometry (default) candidates
must fit the beacon map seen through the camera model (omni_tracker.beacon_geometry): the best
consistent pair when both are wanted, or consistency with the other beacon's current track
(extrapolated to the image stamp with its pixel velocity) when one is re-detected.
"""
import copy
import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import Image

from omni_common.diagnostics import OK, WARN, DiagnosticsReporter
from omni_common.frame_status import (DETECTOR_STATUS_NAME, DETECTOR_STATUS_TOPIC,
                                      frame_status_message)
from omni_common.image_codec import ImageDecodeError, image_to_bgr
from omni_common.input_counts import InputCounts
from omni_common.node_main import run_node
from omni_common.params import ParameterError, ParamSpec, config_from, declare_parameters
from omni_common.qos import RELIABLE_QOS, SENSOR_QOS
from omni_common.beacon_map import BEACON_MAP_PARAMETERS, beacon_map_from_parameters
from omni_calib.camera_params import (CAMERA_PARAMETERS, camera_model_from_parameters,
                                      image_size_mismatch)
from omni_tracker.appearance import BeaconAppearance
from omni_tracker.beacon_geometry import GEOMETRY_PARAMETERS, BeaconMap, PairConsistency
from omni_tracker.detector import DETECTOR_PARAMETERS, BeaconDetector, DetectorConfig
from omni_tracker.messages import detection_message, parse_status
from omni_common.stamps import stamp_to_ns

PARAMS = BEACON_MAP_PARAMETERS + CAMERA_PARAMETERS + [
    ParamSpec('beacon_colours', [40.0, 40.0, 220.0, 220.0, 90.0, 30.0],
              'beacon colours, BGR 0..255, three values per beacon in beacon order', 0.0, 255.0),
    ParamSpec('initial_pixels', [-1.0, -1.0, -1.0, -1.0],
              "optional (u, v) px per beacon where each is expected at start (the paper sets the "
              "landmarks' original image positions); negative = unknown"),
    ParamSpec('image_topic', '/omni/image_raw', 'input image topic (bgr8 preferred)'),
] + DETECTOR_PARAMETERS + [
    ParamSpec('status_timeout', 1.0,
              's without a tracker status after which its beacon is detected anyway',
              0.05, 60.0),
    ParamSpec('use_geometry', True, 'choose candidates consistent with the beacon map through the '
              'camera model (rejects same-hue decoys); false: colour and last position only'),
] + GEOMETRY_PARAMETERS + [
    ParamSpec('anchor_max_age', 0.5,
              'a track older than this (s, image stamps) is not used to check '
              'another beacon\'s re-detection', 0.0, 60.0),
]


def build_geometry(p, names):
    """Build the PairConsistency from the parameters, or None when use_geometry is off."""
    if not p.use_geometry:
        return None
    _, positions = beacon_map_from_parameters(p)
    model = camera_model_from_parameters(p)
    try:
        beacon_map = BeaconMap(dict(zip(names, positions.tolist())),
                               p.lens_height)
        return PairConsistency(model, beacon_map, p.geometry_pixel_sigma,
                               p.geometry_distance_sigma,
                               p.geometry_gate)
    except ValueError as exc:
        raise ParameterError('beacon geometry: %s' % exc) from None


class BeaconDetectorNode(Node):
    def __init__(self):
        super().__init__('beacon_detector')
        p = declare_parameters(self, PARAMS)
        names = list(p.beacon_names)
        if len(p.beacon_colours) != 3 * len(names):
            raise ParameterError("parameter 'beacon_colours' needs 3 values per beacon "
                                 '(%d names, %d values)' % (len(names), len(p.beacon_colours)))
        if len(p.initial_pixels) not in (0, 2 * len(names)):
            raise ParameterError("parameter 'initial_pixels' needs 2 values per beacon")
        if p.min_radius >= p.max_radius:
            raise ParameterError("parameter 'min_radius' must be below 'max_radius'")
        try:
            appearances = [BeaconAppearance(n, tuple(p.beacon_colours[3 * i:3 * i + 3]))
                           for i, n in enumerate(names)]
            self.detector = BeaconDetector(appearances, config_from(DetectorConfig, p),
                                           geometry=build_geometry(p, names))
        except ParameterError:
            raise
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        self.names = names
        self.status_timeout = p.status_timeout
        self.last_status = {n: None for n in names}     # (state, monotonic time)
        self.anchor_max_age = p.anchor_max_age
        self.last_known = {}
        self.last_track = {}                           # name -> (stamp ns, u, v, du, dv)
        for i, n in enumerate(names):
            initial = p.initial_pixels[2 * i:2 * i + 2]
            if len(p.initial_pixels) == 2 * len(names) and min(initial) >= 0:
                self.last_known[n] = tuple(initial)
        self.initial_known = dict(self.last_known)
        self.last_image_ns = None
        self.diagnostics = DiagnosticsReporter(self, 'beacon_detector')
        self.detections_published = 0
        self.input_counts = InputCounts()
        self.camera_model = camera_model_from_parameters(p)
        self.image_size_mismatches = 0
        # one per image: which beacons were searched for and found (lockstep replay waits on it)
        self.frame_status_pub = self.create_publisher(DiagnosticArray, DETECTOR_STATUS_TOPIC,
                                                      RELIABLE_QOS)
        self.publishers_ = {n: self.create_publisher(PoseWithCovarianceStamped,
                                                     '/omni/beacon_%s/detection' % n, RELIABLE_QOS)
                            for n in names}
        for n in names:
            self.create_subscription(DiagnosticArray, '/omni/beacon_%s/status' % n,
                                     lambda msg, n=n: self.on_status(n, msg), RELIABLE_QOS)
            self.create_subscription(Odometry, '/omni/beacon_%s/track' % n,
                                     lambda msg, n=n: self.on_track(n, msg), RELIABLE_QOS)
        # Depth 1: when detection is slower than the
        # camera, work on the newest frame, not a backlog
        # (a tracker can only initialise on a frame it still has buffered).
        newest_only = copy.copy(SENSOR_QOS)
        newest_only.depth = 1
        self.create_subscription(Image, p.image_topic, self.on_image, newest_only)
        self.diagnostics.set(OK, 'waiting for images')

    def on_status(self, name, msg):
        parsed = parse_status(msg, name)
        if parsed is None:
            return
        state, u, v = parsed
        self.last_status[name] = (state, time.monotonic())
        if math.isfinite(u) and math.isfinite(v):
            self.last_known[name] = (u, v)

    def on_track(self, name, msg):
        u, v = msg.pose.pose.position.x, msg.pose.pose.position.y
        du, dv = msg.twist.twist.linear.x, msg.twist.twist.linear.y
        if math.isfinite(u) and math.isfinite(v):
            self.last_known[name] = (u, v)
            velocity_ok = math.isfinite(du) and math.isfinite(dv)
            self.last_track[name] = (stamp_to_ns(msg.header.stamp), u, v,
                                     du if velocity_ok else 0.0, dv if velocity_ok else 0.0)

    def anchors(self, stamp_ns, wanted):
        """Return the pixel of each tracked beacon not being re-detected, moved to ``stamp_ns``."""
        anchors = {}
        for name, (track_ns, u, v, du, dv) in self.last_track.items():
            dt = (stamp_ns - track_ns) * 1e-9
            if name in wanted or abs(dt) > self.anchor_max_age:
                continue
            anchors[name] = (u + du * dt, v + dv * dt)
        return anchors

    def wanted(self):
        now = time.monotonic()
        return [n for n, s in self.last_status.items()
                if s is None or s[0] != 'tracking' or now - s[1] > self.status_timeout]

    def on_image(self, msg, info):
        self.input_counts.on_received(info)
        mismatch = image_size_mismatch(self.camera_model, msg.width, msg.height)
        if mismatch:
            self.image_size_mismatches += 1
            self.diagnostics.bad_input(mismatch)
            self.diagnostics.update(image_size_mismatches=self.image_size_mismatches)
            return
        stamp_ns = stamp_to_ns(msg.header.stamp)
        if self.last_image_ns is not None and stamp_ns < self.last_image_ns:
            self.restart(stamp_ns)
        self.last_image_ns = stamp_ns
        wanted = self.wanted()
        detected = self.detect(msg, wanted) if wanted else {}
        if detected is not None:
            self.input_counts.on_processed()
        self.frame_status_pub.publish(frame_status_message(
            msg.header, DETECTOR_STATUS_NAME, OK if detected is not None else WARN, 'frame',
            searched=' '.join(wanted), detected=' '.join(sorted(detected or {}))))
        self.diagnostics.update(**self.input_counts.values())

    def restart(self, stamp_ns):
        """Stamps went backwards (a bag replayed again): forget the trackers' past, as they do."""
        self.get_logger().info('image stamps jumped back to %d.%09d: detector restarted'
                               % divmod(stamp_ns, 10**9))
        self.last_status = {n: None for n in self.names}
        self.last_known = dict(self.initial_known)
        self.last_track = {}

    def detect(self, msg, wanted):
        """Detect the ``wanted`` beacons in the image; their detections, None if undecodable."""
        try:
            bgr = image_to_bgr(msg)
        except ImageDecodeError as exc:
            self.diagnostics.bad_input(str(exc))
            return None
        anchors = self.anchors(stamp_to_ns(msg.header.stamp), wanted)
        detections = self.detector.detect(bgr, priors=self.last_known,
                                          names=wanted, anchors=anchors)
        for name, det in detections.items():
            self.publishers_[name].publish(detection_message(msg.header, det))
            self.detections_published += 1
        missing = sorted(set(wanted) - set(detections))
        rejected = sorted(set(self.detector.geometry_rejections) & set(missing))
        if missing:
            message = 'not found: %s' % ', '.join(missing)
        else:
            message = 'detected %s' % ', '.join(sorted(detections))
        if rejected:
            message += ' (candidates for %s contradict the beacon map)' % ', '.join(rejected)
        self.diagnostics.set(WARN if missing else OK, message,
                             detections_published=self.detections_published,
                             last_scores=' '.join('%s=%.2f' % (n, d.score)
                                                  for n, d in sorted(detections.items())))
        return detections


def main(args=None):
    return run_node(BeaconDetectorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
