"""
EKF fusing wheel odometry with the beacon localizer's pose, with delayed measurements (no ROS).

State: the robot's pose (x, y, yaw) in `map`. Odometry drives the prediction: each /odom message
gives the cumulative pose in `odom`; the increment between two of them, expressed in the earlier
base_link, is applied in map (so the filter never assumes odom and map are aligned). Its noise
grows with the distance and angle rolled, plus a small random walk per second.

Camera poses arrive late (exposure -> tracker -> localizer takes ~0.1 s). The filter keeps a short
history of odometry increments with the posterior after each; a pose stamped t is applied where it
belongs (the increment spanning t is split), and the later increments are re-applied on top.
Outliers are rejected by a Mahalanobis gate on the innovation; a run of rejections in a row
means the filter is the one that is wrong (e.g. started from a bad pose) and it re-initialises.

map -> odom (REP-105) is fused(t) ∘ odom(t)^-1 at the newest odometry time.
"""
import bisect
import math
from dataclasses import dataclass

import numpy as np

from omni_common.angles import wrap_angle
from omni_common.params import ParamSpec, defaults_from
from omni_navigation.se2 import between, compose, inverse

ACCEPTED = 'accepted'
INITIALISED = 'initialised'
REINITIALISED = 'reinitialised'
GATED = 'gated'
TOO_OLD = 'too_old'
INVALID = 'invalid'


# The pose_fusion node declares these; EkfConfig takes its defaults from them.
EKF_PARAMETERS = [
    ParamSpec('translation_variance_per_m', 1e-4,
              'odometry position variance per metre travelled (m^2/m)', 0.0, 1.0),
    ParamSpec('rotation_variance_per_rad', 1e-4,
              'odometry yaw variance per radian turned (rad^2/rad)', 0.0, 1.0),
    ParamSpec('yaw_variance_per_m', 1e-4,
              'odometry yaw variance per metre travelled (rad^2/m)', 0.0, 1.0),
    ParamSpec('position_random_walk', 1e-5,
              'position variance growth per second, even standing (m^2/s)', 0.0, 1.0),
    ParamSpec('yaw_random_walk', 1e-5, 'yaw variance growth per second (rad^2/s)', 0.0, 1.0),
    ParamSpec('measurement_variance_floor', 1e-5,
              'variance added to every localizer pose (m^2, rad^2)', 0.0, 1.0),
    ParamSpec('default_position_variance', 0.0025,
              'localizer position variance when its covariance is unusable (m^2)', 1e-8, 10.0),
    ParamSpec('default_yaw_variance', 0.0012,
              'localizer yaw variance when its covariance is unusable (rad^2)', 1e-8, 10.0),
    ParamSpec('gate_chi2', 16.27,
              'Mahalanobis gate on the pose innovation (chi-square, 3 dof)', 0.1, 1e6),
    ParamSpec('reinit_after_rejections', 10,
              'consecutive gated poses after which the filter restarts from the pose', 1, 1000),
    ParamSpec('history_seconds', 2.0, 'odometry history kept to apply late poses (s)', 0.1, 30.0),
    ParamSpec('max_odom_step', 0.5,
              'larger jumps between odometry messages are resets, not motion (m)', 0.01, 100.0),
]


@dataclass
@defaults_from(EKF_PARAMETERS)
class EkfConfig:
    translation_variance_per_m: float   # along and across
    rotation_variance_per_rad: float
    yaw_variance_per_m: float           # wheel-diameter mismatch
    position_random_walk: float         # unmodelled slip
    yaw_random_walk: float
    measurement_variance_floor: float
    default_position_variance: float
    default_yaw_variance: float
    gate_chi2: float                    # 16.27: the chi-square(3 dof) 0.999 quantile
    reinit_after_rejections: int
    history_seconds: float
    max_odom_step: float


@dataclass
class UpdateResult:
    status: str
    mahalanobis2: float = float('nan')

    @property
    def accepted(self):
        return self.status in (ACCEPTED, INITIALISED, REINITIALISED)


def motion_jacobians(yaw, increment):
    """d(pose')/d(pose) and d(pose')/d(increment) for pose' = pose ∘ increment."""
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = increment[0], increment[1]
    f = np.array([[1.0, 0.0, -s * dx - c * dy], [0.0, 1.0, c * dx - s * dy], [0.0, 0.0, 1.0]])
    g = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return f, g


def pose_covariance_3x3(covariance_6x6):
    """(x, y, yaw) block of a ROS row-major 6x6 pose covariance."""
    cov = np.asarray(covariance_6x6, dtype=float).reshape(6, 6)
    index = np.array([0, 1, 5])
    return cov[np.ix_(index, index)]


class PoseEkf:
    def __init__(self, config=None):
        self.config = config or EkfConfig()
        # History, one entry per odometry message (or inserted measurement time): stamp (s),
        # odom pose, body increment since the previous entry, posterior state and covariance.
        self._t = []
        self._odom = []
        self._inc = []
        self._x = []
        self._P = []
        self._rejections = 0
        self.last_update_time = None
        self.counts = {ACCEPTED: 0, INITIALISED: 0, REINITIALISED: 0, GATED: 0, TOO_OLD: 0,
                       INVALID: 0, 'odom_resets': 0}

    # ------------------------------------------------------------------ queries
    @property
    def initialised(self):
        return bool(self._x) and self._x[-1] is not None

    @property
    def time(self):
        return self._t[-1] if self._t else None

    @property
    def pose(self):
        return None if not self.initialised else self._x[-1].copy()

    @property
    def covariance(self):
        return None if not self.initialised else self._P[-1].copy()

    @property
    def odom_pose(self):
        return None if not self._odom or self._odom[-1] is None else self._odom[-1].copy()

    def map_to_odom(self):
        """Return the map -> odom transform (x, y, yaw) at the newest odometry time, or None."""
        if not self.initialised or self.odom_pose is None:
            return None
        return compose(self._x[-1], inverse(self._odom[-1]))

    # ------------------------------------------------------------------ odometry
    def add_odometry(self, t, odom_pose):
        """Cumulative odometry pose (x, y, yaw in `odom`) at stamp t (s). False if ignored."""
        odom_pose = np.asarray(odom_pose, dtype=float)
        if odom_pose.shape != (3,) or not np.all(np.isfinite(odom_pose)) or not math.isfinite(t):
            return False
        if self._t and t <= self._t[-1]:
            return False  # out of order or duplicate; odometry comes in order
        increment = np.zeros(3)
        if self._odom and self._odom[-1] is not None:
            increment = between(self._odom[-1], odom_pose)
            if math.hypot(increment[0], increment[1]) > self.config.max_odom_step:
                increment = np.zeros(3)  # driver restarted / odometry reset: do not jump
                self.counts['odom_resets'] += 1
        self._append(t, odom_pose, increment)
        self._trim()
        return True

    def _append(self, t, odom_pose, increment):
        self._t.append(float(t))
        self._odom.append(odom_pose)
        self._inc.append(increment)
        self._x.append(None)
        self._P.append(None)
        self._propagate(len(self._t) - 1)

    def _trim(self):
        horizon = self._t[-1] - self.config.history_seconds
        drop = bisect.bisect_left(self._t, horizon) - 1
        if drop > 0:
            for series in (self._t, self._odom, self._inc, self._x, self._P):
                del series[:drop]

    def _process_noise(self, increment, dt):
        c = self.config
        distance = math.hypot(increment[0], increment[1])
        q_translation = c.translation_variance_per_m * distance + c.position_random_walk * dt
        q_yaw = (c.rotation_variance_per_rad * abs(increment[2]) + c.yaw_variance_per_m * distance
                 + c.yaw_random_walk * dt)
        return np.diag([q_translation, q_translation, q_yaw])

    def _propagate(self, i):
        """Posterior of entry i from entry i-1's posterior and increment i."""
        if i == 0 or self._x[i - 1] is None:
            return
        x, P = self._x[i - 1], self._P[i - 1]
        increment = self._inc[i]
        f, g = motion_jacobians(x[2], increment)
        q = self._process_noise(increment, max(0.0, self._t[i] - self._t[i - 1]))
        self._x[i] = compose(x, increment)
        self._P[i] = f @ P @ f.T + g @ q @ g.T

    def _propagate_from(self, i):
        for j in range(i, len(self._t)):
            self._propagate(j)

    def _entry_at(self, t):
        """Index of a history entry stamped exactly t (inserted if needed), or None if too old."""
        k = bisect.bisect_right(self._t, t) - 1
        if k < 0:
            if self._t:
                return None
            self._append(t, None, np.zeros(3))  # no odometry yet: camera-only filter
            return 0
        if self._t[k] == t:
            return k
        if k == len(self._t) - 1:
            self._append(t, self._odom[k], np.zeros(3))  # newer than the odometry: hold still
            return k + 1
        # Split increment k+1 at t (constant velocity across the odometry period).
        fraction = (t - self._t[k]) / (self._t[k + 1] - self._t[k])
        whole = self._inc[k + 1]
        first = whole * fraction
        second = between(first, whole)
        odom = None if self._odom[k] is None else compose(self._odom[k], first)
        for series, value in ((self._t, t), (self._odom, odom), (self._inc, first),
                              (self._x, None), (self._P, None)):
            series.insert(k + 1, value)
        self._inc[k + 2] = second
        self._propagate(k + 1)
        return k + 1

    # ------------------------------------------------------------------ measurement
    def measurement_covariance(self, covariance):
        c = self.config
        r = None if covariance is None else np.array(covariance, dtype=float).reshape(3, 3)
        if r is None or not np.all(np.isfinite(r)) or np.any(np.diag(r) <= 0.0):
            r = np.diag([c.default_position_variance, c.default_position_variance,
                         c.default_yaw_variance])
        r = 0.5 * (r + r.T) + c.measurement_variance_floor * np.eye(3)
        return r

    def update_pose(self, t, pose, covariance=None):
        """Apply a localizer pose (x, y, yaw in map) stamped t with a 3x3 covariance."""
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)) or not math.isfinite(t):
            self.counts[INVALID] += 1
            return UpdateResult(INVALID)
        r = self.measurement_covariance(covariance)
        i = self._entry_at(float(t))
        if i is None:
            self.counts[TOO_OLD] += 1
            return UpdateResult(TOO_OLD)
        if self._x[i] is None:
            if self.initialised:  # older than the pose the filter started from
                self.counts[TOO_OLD] += 1
                return UpdateResult(TOO_OLD)
            self._reset_at(i, pose, r)
            self.counts[INITIALISED] += 1
            return UpdateResult(INITIALISED, 0.0)
        x, P = self._x[i], self._P[i]
        innovation = pose - x
        innovation[2] = float(wrap_angle(innovation[2]))
        s = P + r
        d2 = float(innovation @ np.linalg.solve(s, innovation))
        if d2 > self.config.gate_chi2:
            self._rejections += 1
            if self._rejections >= self.config.reinit_after_rejections:
                self._reset_at(i, pose, r)
                self.counts[REINITIALISED] += 1
                return UpdateResult(REINITIALISED, d2)
            self.counts[GATED] += 1
            return UpdateResult(GATED, d2)
        self._rejections = 0
        gain = np.linalg.solve(s, P).T  # P S^-1 (S, P symmetric)
        x_new = x + gain @ innovation
        x_new[2] = float(wrap_angle(x_new[2]))
        identity_minus = np.eye(3) - gain
        # Joseph form keeps P symmetric positive definite after many updates.
        P_new = identity_minus @ P @ identity_minus.T + gain @ r @ gain.T
        self._x[i], self._P[i] = x_new, P_new
        self._propagate_from(i + 1)
        self.last_update_time = max(self.last_update_time or t, t)
        self.counts[ACCEPTED] += 1
        return UpdateResult(ACCEPTED, d2)

    def _reset_at(self, i, pose, r):
        self._rejections = 0
        # Entries before i cannot be right any more; without a state they are only odometry.
        for j in range(i):
            self._x[j] = self._P[j] = None
        self._x[i], self._P[i] = pose.copy(), r.copy()
        self._propagate_from(i + 1)
        self.last_update_time = self._t[i] if self.last_update_time is None \
            else max(self.last_update_time, self._t[i])
