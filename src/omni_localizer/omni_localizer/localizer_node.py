"""
`localizer` node: beacon tracks -> /agv/pose, /agv/path and diagnostics.

Subscribes /omni/beacon_<name>/track (nav_msgs/Odometry) and /omni/beacon_<name>/status for each
configured beacon, groups them by image stamp (TrackSynchronizer), solves the pose (PoseSolver)
and publishes it with the image's stamp. Frames the solver rejects publish nothing; the reason
goes to a throttled log line and /diagnostics.
"""
import math
import time
from collections import Counter, OrderedDict, deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node

from omni_calib.camera_params import CAMERA_PARAMETERS, camera_model_from_parameters
from omni_common.beacon_map import BEACON_MAP_PARAMETERS, beacon_map_from_parameters
from omni_common.diagnostics import OK, WARN, DiagnosticsReporter
from omni_common.frame_status import POSE_STATUS_NAME, POSE_STATUS_TOPIC, frame_status_message
from omni_common.node_main import run_node
from omni_common.params import ParameterError, ParamSpec, config_from, declare_parameters
from omni_common.qos import LATCHED_QOS, RELIABLE_QOS
from omni_localizer.beacon_observations import ScalarLens, observe_frame
from omni_localizer.integrity import REASONS as INTEGRITY_REASONS
from omni_localizer.integrity import IntegrityConfig, IntegrityMonitor
from omni_localizer.localizer_messages import (TrackError, path_pose,
                                               pose_message, status_confidence, status_state,
                                               track_measurement)
from omni_localizer.pose_solver import (REASON_KEYS, REASONS, SOLVER_PARAMETERS, PoseSolver,
                                        SolverConfig)
from omni_localizer.track_sync import TrackSynchronizer
from omni_common.stamps import (NS_PER_S, STAMP_PARAMETERS, AbsurdStamps, ns_to_stamp,
                                stamp_to_ns)

PARAMETERS = BEACON_MAP_PARAMETERS + CAMERA_PARAMETERS + STAMP_PARAMETERS + [
    ParamSpec('pixel_sigma_floor', 0.015,
              'pixel noise added in quadrature to every track covariance: the lens model error '
              'of a calibration (0.01 px on the double sphere stress lens) and what the trackers '
              'miss, px', 0.0, 100.0),
    ParamSpec('track_covariance_scale', 0.01,
              'factor on the trackers\' pixel covariance: their centroid-noise estimate is about '
              '100 times the variance of the centre error measured on the integrity bags (NEES)',
              1e-4, 100.0),
    ParamSpec('default_pixel_sigma', 1.0,
              'pixel noise assumed when a track carries no covariance, px',
              0.01, 100.0),
] + SOLVER_PARAMETERS + [
    ParamSpec('sync_timeout', 0.3,
              'wait this long for all beacons of a frame before solving with what arrived, s',
              0.0, 10.0),
    ParamSpec('sync_max_pending', 50, 'frames waiting for beacons at most', 1, 10000),
    ParamSpec('path_max_length', 2000, 'poses kept in /agv/path', 1, 1000000),
    ParamSpec('path_jump_back', 1.0,
              'a pose this much older than the newest in /agv/path means the stamps jumped back '
              '(bag replayed, clock reset): the path starts again, s', 0.0, 1.0e9),
    ParamSpec('map_frame', 'map', 'frame_id of the published pose and path'),
    ParamSpec('integrity_p_value', 1e-3,
              'false-rejection rate of the integrity chi-square tests against the map; 0 '
              'disables them', 0.0, 0.5),
    ParamSpec('max_speed', 2.5, 'fastest the robot drives: larger pose jumps are rejected, m/s',
              0.01, 100.0),
    ParamSpec('max_yaw_rate', 7.0, 'fastest the robot turns: larger heading jumps are rejected, '
              'rad/s', 0.01, 100.0),
    ParamSpec('motion_gap', 0.5,
              'after this long without a published pose the next needs a confirming one; the '
              'motion test spans at most this; 0 disables both (poses of unrelated scenes), s',
              0.0, 60.0),
    ParamSpec('min_track_confidence', 0.0,
              'poses from a beacon tracked with less confidence are rejected; 0 disables',
              0.0, 1.0),
    ParamSpec('publish_rejected', False,
              'also publish poses the integrity monitor rejects on agv/pose_rejected (debugging)'),
]


def build_solver(values):
    """Build the PoseSolver from the parameter namespace (shared with the offline evaluation)."""
    _, positions = beacon_map_from_parameters(values)
    try:
        return PoseSolver(positions, values.lens_height, config_from(SolverConfig, values))
    except ValueError as exc:
        raise ParameterError('localizer parameters: %s' % exc) from None


def build_integrity_monitor(values):
    """Build the IntegrityMonitor from the parameter namespace (shared with bag_eval)."""
    _, positions = beacon_map_from_parameters(values)
    return IntegrityMonitor(positions, values.lens_height, IntegrityConfig(
        p_value=values.integrity_p_value, max_speed=values.max_speed,
        max_yaw_rate=values.max_yaw_rate, max_gap=values.motion_gap,
        min_confidence=values.min_track_confidence))


class LocalizerNode(Node):
    def __init__(self):
        super().__init__('localizer')
        self.values = declare_parameters(self, PARAMETERS)
        self.names, _ = beacon_map_from_parameters(self.values)
        self.solver = build_solver(self.values)
        self.camera_model = camera_model_from_parameters(self.values)
        self.lens = ScalarLens.for_model(self.camera_model)
        self.sync = TrackSynchronizer(self.names, self.values.sync_timeout,
                                      self.values.sync_max_pending)
        self.pose_publisher = self.create_publisher(PoseWithCovarianceStamped,
                                                    '/agv/pose', RELIABLE_QOS)
        self.integrity = build_integrity_monitor(self.values)
        self.rejected_publisher = None
        if self.values.publish_rejected:
            self.rejected_publisher = self.create_publisher(
                PoseWithCovarianceStamped, 'agv/pose_rejected', RELIABLE_QOS)
        # trackers' confidence by (beacon, image stamp), from their status messages
        self.confidence = OrderedDict()
        self.path_publisher = self.create_publisher(Path, '/agv/path', LATCHED_QOS)
        # one per solved or rejected frame, with how many beacons it had (lockstep replay)
        self.pose_status_publisher = self.create_publisher(DiagnosticArray, POSE_STATUS_TOPIC,
                                                           RELIABLE_QOS)
        self.path = Path()
        self.path.header.frame_id = self.values.map_frame
        self.path_poses = deque(maxlen=self.values.path_max_length)
        self.last_path_stamp = -1
        self.path_restarts = 0
        self.path_sync_restarts = 0
        self.absurd_stamps = AbsurdStamps.from_parameters(self.values)
        self.diagnostics = DiagnosticsReporter(self, 'localizer')
        self.poses_published = 0
        self.rejections = Counter()
        # a rejected frame can still be solved when a late track re-opens it; then it is no
        # longer counted as rejected
        self.rejected_frames = OrderedDict()
        for name in self.names:
            self.create_subscription(Odometry, '/omni/beacon_%s/track' % name,
                                     lambda msg, name=name: self.on_track(name, msg), RELIABLE_QOS)
            self.create_subscription(DiagnosticArray, '/omni/beacon_%s/status' % name,
                                     lambda msg,
                                     name=name: self.on_status(name, msg), RELIABLE_QOS)
        # timed-out frames (a tracker that stays silent) are released from here
        self.create_timer(max(self.values.sync_timeout / 2.0, 0.02), self.flush)
        self.diagnostics.set(OK, 'waiting for beacon tracks', poses_published=0)
        self.get_logger().info('localizer: beacons %s at %s, lens height %.3f m, %s' % (
            ', '.join(self.names),
            np.array2string(self.solver.positions, precision=3).replace('\n', ''),
            self.solver.lens_height, self.camera_model))

    def on_track(self, name, msg):
        if self.absurd_stamps.ignore(stamp_to_ns(msg.header.stamp), self, self.diagnostics,
                                     'beacon %s track' % name):
            return
        try:
            stamp_ns, pixel, cov = track_measurement(msg, self.values.default_pixel_sigma)
        except TrackError as exc:
            self.diagnostics.bad_input('beacon %s: %s' % (name, exc))
            # the beacon has answered for this frame, with nothing usable: don't wait for it
            if self.sync.add_absent(name, stamp_to_ns(msg.header.stamp), time.monotonic()):
                self.flush()
            return
        if self.sync.add_track(name, stamp_ns, pixel, cov, time.monotonic()):
            self.flush()

    def on_status(self, name, msg):
        stamp_ns, state = status_state(msg, 'beacon_%s' % name)
        if self.absurd_stamps.ignore(stamp_ns, self, self.diagnostics,
                                     'beacon %s status' % name):
            return
        confidence = status_confidence(msg, 'beacon_%s' % name)
        if confidence is not None:
            self.confidence[(name, stamp_ns)] = confidence
            while len(self.confidence) > 200 * len(self.names):
                self.confidence.popitem(last=False)
        if state is None:
            self.diagnostics.bad_input('beacon %s: status without a beacon_%s state'
                                       % (name, name))
            return
        if state != 'tracking' and self.sync.add_absent(name, stamp_ns, time.monotonic()):
            self.flush()

    def flush(self):
        for frame in self.sync.pop_ready(time.monotonic()):
            outcome = 'solver_failed'
            try:
                outcome = self.solve_frame(frame)
            except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
                # never die on one frame; the solver itself should already have rejected it
                self.diagnostics.bad_input('frame %d: solver failed: %s' % (frame.stamp_ns, exc))
            self.publish_frame_status(frame, outcome)

    def publish_frame_status(self, frame, outcome):
        """Say what became of the frame (after its pose, if any) and update the counters."""
        from std_msgs.msg import Header
        header = Header(stamp=ns_to_stamp(frame.stamp_ns), frame_id=self.values.map_frame)
        self.pose_status_publisher.publish(frame_status_message(
            header, POSE_STATUS_NAME, OK if outcome == 'ok' else WARN, outcome,
            result=outcome, beacons=int(frame.valid.sum())))
        self.diagnostics.update(frames_received=self.sync.frames_seen,
                                frames_processed=self.sync.frames_released - self.sync.reopened,
                                frames_dropped=self.sync.late_messages,
                                frames_incomplete=self.sync.incomplete_released,
                                sync_restarts=self.sync.restarts)

    def solve_frame(self, frame):
        # the scalar one-frame path: the batch path's results at a tenth of its cost
        obs = observe_frame(self.camera_model, frame.pixels,
                            frame.pixel_cov * self.values.track_covariance_scale, frame.valid,
                            self.values.pixel_sigma_floor, self.lens)
        result = self.solver.solve_frame(obs)
        stamp = ns_to_stamp(frame.stamp_ns)
        self._forget_rejection(frame.stamp_ns)
        integrity = 'ok'
        if result.ok:
            confidence = [self.confidence.get((name, frame.stamp_ns), math.nan)
                          for name in self.names]
            integrity = self.integrity.check(
                frame.stamp_ns * 1e-9, (result.x, result.y, result.yaw), result.cov, obs.omega,
                obs.alpha, np.asarray(obs.cov, dtype=float).reshape(-1, 2, 2), result.used,
                result.chi2, result.dof, confidence)
            if integrity != 'ok' and self.rejected_publisher is not None:
                self.rejected_publisher.publish(pose_message(result, stamp, self.values.map_frame))
        if not result.ok or integrity != 'ok':
            key = REASON_KEYS[result.reason] if not result.ok else integrity
            message = REASONS[result.reason] if not result.ok else INTEGRITY_REASONS[integrity]
            self.rejections[key] += 1
            self.rejected_frames[frame.stamp_ns] = key
            while len(self.rejected_frames) > 1000:
                self.rejected_frames.popitem(last=False)
            self.get_logger().warning(
                'no pose (yet) for frame %d.%09d: %s (%d beacons tracked)' % (
                    frame.stamp_ns // 10**9, frame.stamp_ns % 10**9, message,
                    int(frame.valid.sum())), throttle_duration_sec=5.0)
            self.diagnostics.set(WARN, 'last frame rejected: %s' % message,
                                 **self._rejection_values())
            return key
        self.sync.mark_solved(frame.stamp_ns)
        pose = pose_message(result, stamp, self.values.map_frame)
        self.pose_publisher.publish(pose)
        self.poses_published += 1
        self._restart_path_on_jump_back(frame.stamp_ns)
        if frame.stamp_ns > self.last_path_stamp:
            self.last_path_stamp = frame.stamp_ns
            self.path_poses.append(path_pose(pose))
            self.path.header.stamp = stamp
            self.path.poses = list(self.path_poses)
            self.path_publisher.publish(self.path)
        std = np.sqrt(np.diag(result.cov))
        message = 'localizing'
        if result.zenith.any() or result.horizon.any():
            message = 'localizing; beacon near %s' % ('zenith'
                                                      if result.zenith.any() else 'horizon')
        self.diagnostics.set(OK, message, poses_published=self.poses_published,
                             x=result.x, y=result.y, yaw_deg=math.degrees(result.yaw),
                             std_x=std[0], std_y=std[1], std_yaw_deg=math.degrees(std[2]),
                             chi2=result.chi2, beacons_used=int(result.used.sum()),
                             late_messages=self.sync.late_messages,
                             reopened_frames=self.sync.reopened,
                             **self._rejection_values())
        return 'ok'

    def _restart_path_on_jump_back(self, stamp_ns):
        # The path only grows with newer stamps (frames may be solved out of order); stamps that
        # went back, or a replayed bag the synchroniser restarted on, start a new path instead
        # of freezing the old one until the clock catches up.
        jumped = stamp_ns < self.last_path_stamp - self.values.path_jump_back * NS_PER_S
        if jumped or self.sync.restarts != self.path_sync_restarts:
            self.path_sync_restarts = self.sync.restarts
            self.path_poses.clear()
            self.last_path_stamp = -1
            self.path_restarts += 1
            self.diagnostics.update(path_restarts=self.path_restarts)
            self.get_logger().info('stamps jumped back to %d.%09d: /agv/path starts again'
                                   % divmod(stamp_ns, NS_PER_S))

    def _forget_rejection(self, stamp_ns):
        key = self.rejected_frames.pop(stamp_ns, None)
        if key is not None:
            self.rejections[key] -= 1

    def _rejection_values(self):
        return {'rejected_' + key: count for key, count in self.rejections.items()}

    def close(self):
        """Log one line of what this run did (run_node calls it at shutdown)."""
        rejected = ', '.join('%s %d' % item for item in sorted(self.rejections.items())
                             if item[1]) or 'none'
        self.get_logger().info('localizer stopping: %d poses published; frames rejected: %s; '
                               'late track messages %d; bad inputs %d' % (
                                   self.poses_published, rejected, self.sync.late_messages,
                                   self.diagnostics.bad_input_count))


def main(args=None):
    return run_node(LocalizerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
