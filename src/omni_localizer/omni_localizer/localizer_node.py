"""
`localizer` node: beacon tracks -> /agv/pose, /agv/path and diagnostics.

Subscribes /omni/beacon_<name>/track (nav_msgs/Odometry) and /omni/beacon_<name>/status for each
configured beacon; the logic is omni_localizer.localizer_core.LocalizerCore (tracks grouped by
image stamp, the pose solved and checked by the integrity monitor), this node converts messages.
Poses go out with the image's stamp; frames the solver or the monitor rejects publish nothing
on /agv/pose (the monitor's rejections optionally on agv/pose_rejected), the reason goes to a
throttled log line and /diagnostics. /agv/path (every pose kept, up to path_max_length) goes out
at most every path_period, and at the stop.
"""
import math
import time
from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry, Path
from omni_common.diagnostics import DiagnosticsReporter, OK, WARN
from omni_common.frame_status import POSE_STATUS_TOPIC
from omni_common.node_main import run_node
from omni_common.params import declare_parameters
from omni_common.qos import (LATCHED_QOS, PER_FRAME_PUBLISHER_QOS, PER_FRAME_SUBSCRIBER_QOS,
                             RELIABLE_QOS)
from omni_common.stamps import AbsurdStamps, NS_PER_S, ns_to_stamp, stamp_to_ns
from omni_localizer import localizer_core
from omni_localizer.localizer_core import LocalizerCore
from omni_localizer.localizer_messages import (frame_status, path_pose, pose_message,
                                               status_confidence, status_state,
                                               track_measurement, track_pixel_velocity,
                                               TrackError)
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

PARAMETERS = localizer_core.PARAMETERS
build_solver = localizer_core.build_solver
build_integrity_monitor = localizer_core.build_integrity_monitor


class LocalizerNode(Node):
    """Wiring of LocalizerCore: tracks and statuses in; pose, path and diagnostics out."""

    def __init__(self, **node_options):
        """Start; ``node_options`` go to rclpy's Node (e.g. cli_args in a shared process)."""
        super().__init__('localizer', **node_options)
        self.values = declare_parameters(self, PARAMETERS)
        self.core = LocalizerCore(self.values)
        self.names = self.core.names
        # Volatile, not per-frame: the detector and the trackers get every pose they predict
        # from in its frame's status below, so no node misses one; a navigator or pose_fusion
        # (re)started later must not be handed poses from before it started.
        self.pose_publisher = self.create_publisher(PoseWithCovarianceStamped, 'agv/pose',
                                                    RELIABLE_QOS)
        self.rejected_publisher = None
        if self.values.publish_rejected:
            self.rejected_publisher = self.create_publisher(
                PoseWithCovarianceStamped, 'agv/pose_rejected', RELIABLE_QOS)
        self.path_publisher = self.create_publisher(Path, 'agv/path', LATCHED_QOS)
        # one per solved or rejected frame, with how many beacons it had (lockstep replay)
        self.pose_status_publisher = self.create_publisher(DiagnosticArray, POSE_STATUS_TOPIC,
                                                           PER_FRAME_PUBLISHER_QOS)
        self.path = Path()
        self.path.header.frame_id = self.values.map_frame
        self.path_poses = deque(maxlen=self.values.path_max_length)
        self.path_changed = False
        if self.values.path_period > 0:
            # the whole path in every message: sent with each pose, it cost more than the
            # solve once a few hundred poses were kept
            self.create_timer(self.values.path_period, self.publish_path,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.diagnostics = DiagnosticsReporter(self, 'localizer')
        self.absurd_stamps = AbsurdStamps.from_parameters(self.values)
        for name in self.names:
            self.create_subscription(Odometry, 'omni/beacon_%s/track' % name,
                                     lambda msg, name=name: self.on_track(name, msg),
                                     PER_FRAME_SUBSCRIBER_QOS)
            self.create_subscription(DiagnosticArray, 'omni/beacon_%s/status' % name,
                                     lambda msg, name=name: self.on_status(name, msg),
                                     PER_FRAME_SUBSCRIBER_QOS)
        # timed-out frames (a tracker that stays silent) are released from here
        self.create_timer(max(self.values.sync_timeout / 2.0, 0.02), self.flush)
        self.diagnostics.set(OK, 'waiting for beacon tracks', poses_published=0)
        solver = self.core.solver
        self.get_logger().info('localizer: beacons %s at %s, lens height %.3f m, %s' % (
            ', '.join(self.names),
            np.array2string(solver.positions, precision=3).replace('\n', ''),
            solver.lens_height, self.core.camera_model))

    def on_track(self, name, msg):
        """Pass a beacon track's pixel and covariance to the core."""
        now = time.monotonic()
        if self.absurd_stamps.ignore(stamp_to_ns(msg.header.stamp), self, self.diagnostics,
                                     'beacon %s track' % name):
            return
        try:
            stamp_ns, pixel, cov = track_measurement(msg, self.values.default_pixel_sigma)
        except TrackError as exc:
            self.diagnostics.bad_input('beacon %s: %s' % (name, exc))
            # the beacon has answered for this frame, with nothing usable: don't wait for it
            self.publish(self.core.on_absent(name, stamp_to_ns(msg.header.stamp), now))
            return
        self.publish(self.core.on_track(name, stamp_ns, pixel, cov, now,
                                        track_pixel_velocity(msg)))

    def on_status(self, name, msg):
        """Pass a tracker status (a beacon not tracking sends no track for that frame)."""
        stamp_ns, state = status_state(msg, 'beacon_%s' % name)
        if self.absurd_stamps.ignore(stamp_ns, self, self.diagnostics,
                                     'beacon %s status' % name):
            return
        if state is None:
            self.diagnostics.bad_input('beacon %s: status without a beacon_%s state'
                                       % (name, name))
            return
        confidence = status_confidence(msg, 'beacon_%s' % name)
        self.publish(self.core.on_status(name, stamp_ns, state, time.monotonic(), confidence))

    def flush(self):
        """Release frames whose trackers stayed silent for sync_timeout."""
        self.publish(self.core.flush(time.monotonic()))

    def publish(self, frame_results):
        """Pose (and path) for every solved frame; log and diagnose the rejected ones."""
        for frame_result in frame_results:
            pose = None
            if frame_result.error:
                self.diagnostics.bad_input(frame_result.error)
            elif frame_result.ok:
                pose = self.publish_pose(frame_result)
            else:
                self.report_rejection(frame_result)
            self.publish_frame_status(frame_result, pose)

    def publish_frame_status(self, frame_result, pose=None):
        """
        Say what became of the frame (after its pose, if any) and update the counters.

        The status carries the pose published for the frame: the detector and the trackers
        predict the next frame from it once it is in (omni_common.frame_status).
        """
        self.pose_status_publisher.publish(frame_status(frame_result, self.values.map_frame,
                                                        pose))
        sync = self.core.sync
        self.diagnostics.update(frames_received=sync.frames_seen,
                                frames_processed=sync.frames_released - sync.reopened,
                                frames_dropped=sync.late_messages,
                                frames_incomplete=sync.incomplete_released,
                                sync_restarts=sync.restarts)

    def report_rejection(self, frame_result):
        """Throttled log line and diagnostics for a frame without a pose."""
        stamp_ns, reason = frame_result.stamp_ns, frame_result.reason
        if frame_result.solved and self.rejected_publisher is not None:
            self.rejected_publisher.publish(pose_message(
                frame_result.result, ns_to_stamp(stamp_ns), self.values.map_frame))
        self.get_logger().warning(
            'no pose (yet) for frame %d.%09d: %s (%d beacons tracked)' % (
                stamp_ns // 10**9, stamp_ns % 10**9, reason,
                int(frame_result.frame.valid.sum())), throttle_duration_sec=5.0)
        self.diagnostics.set(WARN, 'last frame rejected: %s' % reason,
                             **self.core.rejection_values())

    def publish_pose(self, frame_result):
        """Publish the pose, extend the path if it is the newest frame; return the message."""
        result = frame_result.result
        stamp = ns_to_stamp(frame_result.stamp_ns)
        pose = pose_message(result, stamp, self.values.map_frame)
        self.pose_publisher.publish(pose)
        if frame_result.path_restarted:
            self.path_poses.clear()
            self.diagnostics.update(path_restarts=self.core.path_restarts)
            self.get_logger().info('stamps jumped back to %d.%09d: /agv/path starts again'
                                   % divmod(frame_result.stamp_ns, NS_PER_S))
        if frame_result.newest:
            self.path_poses.append(path_pose(pose))
            self.path.header.stamp = stamp
            self.path_changed = True
            if self.values.path_period == 0:
                self.publish_path()
        std = np.sqrt(np.diag(result.cov))
        message = 'localizing'
        if result.zenith.any() or result.horizon.any():
            message = 'localizing; beacon near %s' % ('zenith' if result.zenith.any()
                                                      else 'horizon')
        sync = self.core.sync
        self.diagnostics.set(OK, message, poses_published=self.core.poses_published,
                             x=result.x, y=result.y, yaw_deg=math.degrees(result.yaw),
                             std_x=std[0], std_y=std[1], std_yaw_deg=math.degrees(std[2]),
                             chi2=result.chi2, beacons_used=int(result.used.sum()),
                             late_messages=sync.late_messages, reopened_frames=sync.reopened,
                             **self.core.rejection_values())
        return pose

    def publish_path(self):
        """Publish /agv/path if a pose came since the last one."""
        if self.path_changed:
            self.path_changed = False
            self.path.poses = list(self.path_poses)
            self.path_publisher.publish(self.path)

    def close(self):
        """Send the path's last poses; log one line of what this run did (at shutdown)."""
        self.publish_path()
        rejected = ', '.join('%s %d' % item for item in sorted(self.core.rejections.items())
                             if item[1]) or 'none'
        self.get_logger().info(
            'localizer stopping: %d poses published; frames rejected: %s; late track messages '
            '%d; bad inputs %d' % (self.core.poses_published, rejected,
                                   self.core.sync.late_messages,
                                   self.diagnostics.bad_input_count))


def main(args=None):
    """Run the node (ros2 run omni_localizer localizer)."""
    return run_node(LocalizerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
