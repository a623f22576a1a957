"""
The localizer node without ROS: beacon tracks grouped by image stamp, solved into poses.

The ``localizer`` node converts messages and calls this; the offline graph
(omni_bringup.offline_graph) calls the same object. Tracks and not-tracking statuses go in per
beacon and frame (TrackSynchronizer); every frame that becomes ready is solved (PoseSolver, the
scalar one-frame path), checked by the integrity monitor (map, motion, confirmation, tracker
confidence), and comes back as a FrameResult: a pose, or the reason there is none.
"""
import math
from collections import Counter, OrderedDict
from dataclasses import dataclass

import numpy as np
from omni_calib.camera_params import (CAMERA_PARAMETERS, calibration_uncertainty_from_parameters,
                                      camera_model_from_parameters, mounted_camera_from_parameters,
                                      mounting_from_parameters)
from omni_common.beacon_map import (BEACON_MAP_PARAMETERS, BEACON_RADII_PARAMETER,
                                    beacon_map_from_parameters, beacon_radii_from_parameters)
from omni_common.params import ParameterError, ParamSpec, config_from
from omni_common.stamps import NS_PER_S, STAMP_PARAMETERS
from omni_localizer.beacon_observations import ScalarLens, observe_frame
from omni_localizer.calibration_error import CalibrationError
from omni_localizer.integrity import REASONS as INTEGRITY_REASONS
from omni_localizer.integrity import INTEGRITY_PARAMETERS, IntegrityConfig, IntegrityMonitor
from omni_localizer.pose_solver import (REASON_KEYS, REASONS, SOLVER_PARAMETERS, PoseSolver,
                                        SolverConfig)
from omni_localizer.silhouette import SilhouetteCorrection
from omni_localizer.track_sync import TrackSynchronizer

PARAMETERS = BEACON_MAP_PARAMETERS + [BEACON_RADII_PARAMETER] + CAMERA_PARAMETERS \
    + STAMP_PARAMETERS + [
    ParamSpec('pixel_sigma_floor', 0.005,
              'pixel noise added in quadrature to every track covariance, in every direction: '
              "the pixel grid's error, which a tracker's noise estimate does not see (a still "
              "blob's is the same in every frame; 0.005 px: a noiseless blob's centroid scatter "
              'over sub-pixel positions), px', 0.0, 100.0),
    ParamSpec('pixel_sigma_radial', 0.010,
              "the camera model's radial error after calibration, along the image radius "
              'through the principal point only (a radial model fitted to a lens errs in '
              'radius, not in azimuth), shared by beacons at similar radii (0.010 px: the '
              "fitted polynomial against the double sphere stress lens's truth where the "
              'beacons image), px', 0.0, 100.0),
    ParamSpec('pixel_sigma_radial_length', 50.0,
              'image radii this far apart have radial model errors correlated by exp(-1/2): '
              'a polynomial fitted to a lens leaves a misfit that changes sign every 100 px or '
              'so of radius (50 px: the stress lens fit\'s), px', 0.0, 10000.0),
    ParamSpec('exposure_time', 0.010,
              "the camera's exposure time T: a beacon whose image accelerates by a during it is "
              'imaged centred a T^2 / 24 off its path, which the localizer takes out (0.010 s: '
              "the simulator's), s", 0.0, 1.0),
    ParamSpec('pixel_sigma_per_acceleration', 4.2e-6,
              "pixel noise per px/s^2 of the beacon's image acceleration, added in quadrature: "
              'what is left of the a T^2 / 24 taken out (exposure_time), the acceleration being '
              'estimated from two tracks 0.1 s apart (4.2e-6 s^2 = T^2 / 24 for 10 ms: as '
              'uncertain as the correction itself), s^2', 0.0, 1.0),
    ParamSpec('pixel_sigma_per_speed', 5.0e-5,
              "pixel noise per px/s of the beacon's image speed, added in quadrature along its "
              'image velocity: a blob smeared over the streak v T is located along the streak '
              'less well than its noise says (5e-5 s, 0.5 % of the streak for 10 ms: measured '
              "against the simulator's beacon pixels at 100-1500 px/s), s", 0.0, 1.0),
    ParamSpec('max_track_sigma', 1.0,
              "a track whose pixel sigma (the tracker's, with the blur and calibration terms) "
              "exceeds this is not solved with (a particle filter's guess or a start without a "
              'measured blob: no use at millimetres, and the map test would pass anything with '
              'it); counted as rejected_imprecise_track, px',
              0.0, 1000.0),
    ParamSpec('default_pixel_sigma', 1.0,
              'pixel noise assumed when a track carries no covariance, px',
              0.01, 100.0),
] + SOLVER_PARAMETERS + [
    ParamSpec('sync_timeout', 0.3,
              'wait this long for all beacons of a frame before solving with what arrived, s',
              0.0, 10.0),
    ParamSpec('sync_max_pending', 50, 'frames waiting for beacons at most', 1, 10000),
    ParamSpec('path_max_length', 2000, 'poses kept in /agv/path', 1, 1000000),
    ParamSpec('path_period', 1.0,
              'least time between two /agv/path messages (steady clock), each the whole kept '
              'path with every pose; 0: one with every pose (each costs about 14 us per pose '
              'kept, 28 ms at 2000), s', 0.0, 3600.0),
    ParamSpec('path_jump_back', 1.0,
              'a pose this much older than the newest in /agv/path means the stamps jumped back '
              '(bag replayed, clock reset): the path starts again, s', 0.0, 1.0e9),
    ParamSpec('map_frame', 'map', 'frame_id of the published pose and path'),
] + INTEGRITY_PARAMETERS + [
    ParamSpec('publish_rejected', False,
              'also publish poses the integrity monitor rejects on agv/pose_rejected (debugging)'),
]


# Two tracks of a beacon further apart than this give no image acceleration (ns).
ACCELERATION_MAX_GAP_NS = 250_000_000


def build_solver(values):
    """Build the PoseSolver from the parameter namespace (shared with the offline evaluation)."""
    _, positions = beacon_map_from_parameters(values)
    try:
        return PoseSolver(positions, values.lens_height, config_from(SolverConfig, values),
                          mounting_from_parameters(values).offset)
    except ValueError as exc:
        raise ParameterError('localizer parameters: %s' % exc) from None


def build_integrity_monitor(values):
    """Build the IntegrityMonitor from the parameter namespace (shared with bag_eval)."""
    _, positions = beacon_map_from_parameters(values)
    return IntegrityMonitor(positions, values.lens_height,
                            config_from(IntegrityConfig, values))


@dataclass
class FrameResult:
    """One solved frame: ``result`` (PoseResult) ok or not, or ``error`` when solving failed."""

    frame: object                  # track_sync.SyncedFrame
    result: object = None          # pose_solver.PoseResult
    error: str = ''
    integrity: str = 'ok'          # the integrity monitor's reason key when it rejected the pose
    newest: bool = False           # the newest frame solved so far (it extends the path)
    path_restarted: bool = False   # stamps jumped back: the path starts again with this frame

    @property
    def stamp_ns(self):
        """Return the image stamp of the frame."""
        return self.frame.stamp_ns

    @property
    def solved(self):
        """Whether the solver gave a pose (the integrity monitor may still reject it)."""
        return self.result is not None and bool(self.result.ok)

    @property
    def ok(self):
        """Whether the frame gave a pose to publish."""
        return self.solved and self.integrity == 'ok'

    @property
    def reason_key(self):
        """'ok', or the key of why there is no pose (solver or integrity monitor)."""
        if self.error:
            return 'solver_failed'
        if not self.solved:
            return REASON_KEYS[self.result.reason]
        return self.integrity

    @property
    def reason(self):
        """Why there is no pose, in words ('' when there is one)."""
        if self.error:
            return self.error
        if not self.solved:
            return REASONS[self.result.reason]
        return '' if self.ok else INTEGRITY_REASONS[self.integrity]


class LocalizerCore:
    """The localizer node's state and logic; ``values`` is the namespace of PARAMETERS."""

    def __init__(self, values):
        self.values = values
        self.names, positions = beacon_map_from_parameters(values)
        self.solver = build_solver(values)
        self.integrity = build_integrity_monitor(values)
        # trackers' confidence by (beacon, image stamp), from their status messages
        self.confidence = OrderedDict()
        self.camera_model = camera_model_from_parameters(values)
        self.calibration_error = CalibrationError(
            self.camera_model, calibration_uncertainty_from_parameters(values),
            values.pixel_sigma_radial, values.pixel_sigma_radial_length)
        # the solver's observations are levelled through the mounting; the lens's own error
        # model and blob correction stay the bare lens's
        self.observed_camera = mounted_camera_from_parameters(values)
        self.lens = ScalarLens.for_model(self.observed_camera)
        self.silhouette = SilhouetteCorrection(
            self.camera_model, positions[:, 2] - values.lens_height,
            beacon_radii_from_parameters(values))
        self.sync = TrackSynchronizer(self.names, values.sync_timeout, values.sync_max_pending)
        self.poses_published = 0
        self.rejections = Counter()
        # a rejected frame can still be solved when a late track re-opens it; then it is no
        # longer counted as rejected
        self.rejected_frames = OrderedDict()
        self.imprecise_frames = OrderedDict()    # frames whose imprecise tracks are counted
        self.last_path_stamp = -1
        self.last_velocity = {}           # beacon -> (stamp ns, du, dv) of its newest track
        self.path_restarts = 0
        self._path_sync_restarts = 0

    def on_track(self, name, stamp_ns, pixel, pixel_cov, now, pixel_velocity=None):
        """
        Take a beacon's track for the frame ``stamp_ns``; FrameResults of frames now ready.

        The track's pixel covariance is the tracker's (image noise) plus
        (``pixel_sigma_per_acceleration`` x a)^2, a the beacon's image acceleration (px/s^2)
        from this track's ``pixel_velocity`` v (px/s) and the beacon's previous track, plus
        (``pixel_sigma_per_speed`` x |v|)^2 along v; the camera model's error, which the
        frame's beacons share, and ``pixel_sigma_floor`` come in with the solve (solve_frame).
        """
        acceleration = self._acceleration(name, stamp_ns, pixel_velocity)
        # a blob smeared along a curved image path is centred off the path, toward its inside:
        # the mean of p0 + v t + a t^2 / 2 over the exposure T is p0 + a T^2 / 24
        pixel = np.asarray(pixel, dtype=float) - acceleration * (
            self.values.exposure_time ** 2 / 24.0)
        blur = self.values.pixel_sigma_per_acceleration * math.hypot(*acceleration)
        pixel_cov = np.asarray(pixel_cov, dtype=float) + np.eye(2) * blur ** 2
        if pixel_velocity is not None and all(math.isfinite(c) for c in pixel_velocity):
            streak = self.values.pixel_sigma_per_speed * np.asarray(pixel_velocity, dtype=float)
            pixel_cov = pixel_cov + np.outer(streak, streak)
        if self.sync.add_track(name, stamp_ns, pixel, pixel_cov, now):
            return self.flush(now)
        return []

    def _acceleration(self, name, stamp_ns, velocity):
        """Return the change of the beacon's pixel velocity / dt since its previous track, or 0."""
        none = np.zeros(2)
        if velocity is None or not all(math.isfinite(c) for c in velocity):
            return none
        previous = self.last_velocity.get(name)
        if previous is not None and stamp_ns <= previous[0]:
            if stamp_ns >= previous[0] - ACCELERATION_MAX_GAP_NS:
                return none           # a backfilled (older) track: keep the newest
            previous = None           # stamps went back: a new run
        self.last_velocity[name] = (stamp_ns, velocity[0], velocity[1])
        if previous is None or stamp_ns - previous[0] > ACCELERATION_MAX_GAP_NS:
            return none
        return np.array([velocity[0] - previous[1], velocity[1] - previous[2]]) / (
            (stamp_ns - previous[0]) / NS_PER_S)

    def on_absent(self, name, stamp_ns, now):
        """Note that the beacon answered this frame with nothing usable: do not wait for it."""
        if self.sync.add_absent(name, stamp_ns, now):
            return self.flush(now)
        return []

    def on_status(self, name, stamp_ns, state, now, confidence=None):
        """Take a tracker's state (and confidence) for the frame; not tracking: no track."""
        if confidence is not None:
            self.confidence[(name, stamp_ns)] = confidence
            while len(self.confidence) > 200 * len(self.names):
                self.confidence.popitem(last=False)
        if state != 'tracking':
            return self.on_absent(name, stamp_ns, now)
        return []

    def flush(self, now):
        """Solve every frame that is complete or has timed out."""
        results = []
        for frame in self.sync.pop_ready(now):
            try:
                results.append(self.solve_frame(frame))
            except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
                # never die on one frame; the solver itself should already have rejected it
                results.append(FrameResult(frame, error='frame %d: solver failed: %s'
                                           % (frame.stamp_ns, exc)))
        return results

    def measurements(self, frame):
        """
        Return what a frame's tracks measure, ready to observe.

        The beacon centres' pixels (N, 2), their pixel covariance (N, 2, 2) with the camera
        model's error, that error's joint covariance (N, N, 2, 2) and which tracks are precise
        enough to use (N,).
        """
        centres = self.silhouette.centres(frame.pixels)
        shared = self.calibration_error.joint(centres)
        pixel_cov = np.asarray(frame.pixel_cov, dtype=float).reshape(-1, 2, 2) \
            + shared[np.arange(len(shared)), np.arange(len(shared))]
        return centres, pixel_cov, shared, self._precise(frame, pixel_cov)

    def solve_frame(self, frame):
        """One synchronised frame -> FrameResult (rejections counted by reason)."""
        # the scalar one-frame path: the batch path's results at a tenth of its cost
        centres, pixel_cov, shared, usable = self.measurements(frame)
        obs = observe_frame(self.observed_camera, centres, pixel_cov, usable,
                            self.values.pixel_sigma_floor, self.lens)
        cross_cov = self._angle_cross_covariance(obs, shared)
        result = self.solver.solve_frame(obs, cross_cov)
        key = self.rejected_frames.pop(frame.stamp_ns, None)
        if key is not None:
            self.rejections[key] -= 1
        frame_result = FrameResult(frame, result)
        if result.ok:
            confidence = [self.confidence.get((name, frame.stamp_ns), math.nan)
                          for name in self.names]
            frame_result.integrity = self.integrity.check(
                frame.stamp_ns * 1e-9, (result.x, result.y, result.yaw), result.cov, obs.omega,
                obs.alpha, np.asarray(obs.cov, dtype=float).reshape(-1, 2, 2), result.used,
                result.chi2, result.dof, confidence, cross_cov)
        if not frame_result.ok:
            key = frame_result.reason_key
            self.rejections[key] += 1
            self.rejected_frames[frame.stamp_ns] = key
            while len(self.rejected_frames) > 1000:
                self.rejected_frames.popitem(last=False)
            return frame_result
        self.sync.mark_solved(frame.stamp_ns)
        self.poses_published += 1
        frame_result.path_restarted = self._restart_path_on_jump_back(frame.stamp_ns)
        frame_result.newest = frame.stamp_ns > self.last_path_stamp
        if frame_result.newest:
            self.last_path_stamp = frame.stamp_ns
        return frame_result

    @staticmethod
    def _angle_cross_covariance(obs, shared):
        """{(i, j): (2, 2)} the shared pixel errors' covariance in (omega, alpha), i < j."""
        cross = {}
        if obs.jacobian is None:
            return cross
        for i in range(len(shared)):
            for j in range(i + 1, len(shared)):
                if obs.valid[i] and obs.valid[j] and shared[i, j].any():
                    first = np.reshape(obs.jacobian[i], (2, 2))
                    second = np.reshape(obs.jacobian[j], (2, 2))
                    cross[(i, j)] = first @ shared[i, j] @ second.T
        return cross

    def _precise(self, frame, pixel_cov):
        """
        Return the frame's tracks precise enough to solve with (``max_track_sigma``).

        ``pixel_cov`` (N, 2, 2): the tracks' with the camera model's error. An imprecise track
        still counts as tracked (the frame's status says how many beacons the trackers sent),
        so the frame is answered, without it, once.
        """
        with np.errstate(invalid='ignore'):
            precise = np.trace(pixel_cov, axis1=1, axis2=2) \
                <= 2.0 * self.values.max_track_sigma ** 2
        imprecise = frame.valid & ~precise
        if imprecise.any() and frame.stamp_ns not in self.imprecise_frames:
            self.imprecise_frames[frame.stamp_ns] = True
            while len(self.imprecise_frames) > 1000:
                self.imprecise_frames.popitem(last=False)
            self.rejections['imprecise_track'] += int(imprecise.sum())
        return frame.valid & precise

    def _restart_path_on_jump_back(self, stamp_ns):
        # The path only grows with newer stamps (frames may be solved out of order); stamps that
        # went back, or a replayed bag the synchroniser restarted on, start a new path instead
        # of freezing the old one until the clock catches up.
        jumped = stamp_ns < self.last_path_stamp - self.values.path_jump_back * NS_PER_S
        if not jumped and self.sync.restarts == self._path_sync_restarts:
            return False
        self._path_sync_restarts = self.sync.restarts
        self.last_path_stamp = -1
        self.path_restarts += 1
        return True

    def rejection_values(self):
        """{'rejected_<reason>': count} for the diagnostics."""
        return {'rejected_' + key: count for key, count in self.rejections.items()}
