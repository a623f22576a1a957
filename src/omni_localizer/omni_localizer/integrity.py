"""
Pose integrity monitor: a solved pose is published only if it passes these tests (no rclpy).

A localizer that is sometimes wrong and sure of itself is worse than none: the fusion and the
navigator trust /agv/pose and its covariance. Before a pose leaves the localizer it must pass

* ``map``: the measurement against the beacon map. From the two measured rays (incidence
  omega, azimuth alpha) of every beacon pair the horizontal offsets h * tan(omega) (cos alpha,
  sin alpha) imply the beacons' spacing; it is compared with the map's spacing, chi-square with
  the spacing variance propagated from the (omega, alpha) covariance. The solver's own residual
  chi-square (which weighs both elevation angles against the fitted pose) is tested at the same
  false-rejection rate.
* ``motion``: against the motion the robot can make since the last accepted pose (``max_speed``,
  ``max_yaw_rate``) plus both poses' uncertainty. If several poses in a row are rejected by this
  test alone and agree with each other, the last accepted pose was the wrong one: the monitor
  re-anchors on them.
* ``unconfirmed``: with no accepted pose in the last ``motion_gap`` seconds there is nothing to
  test the motion against, so a pose is accepted only once the next solved pose confirms it
  (within the motion limits); the first one is held back. Noise that happens to pass the map
  test once does not pass it twice at consistent places.
* ``confidence``: every beacon used must be tracked with at least ``min_track_confidence`` (the
  trackers' colour-histogram confidence drops when a beacon is partly hidden or smeared).

``IntegrityMonitor.check`` returns the reason key ('ok' or the test that failed) and counts the
rejections by reason.
"""
import math
from collections import Counter
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2 as chi2_distribution

from omni_common.params import ParamSpec, defaults_from

OK = 'ok'
MAP = 'map'
MOTION = 'motion'
CONFIDENCE = 'confidence'
UNCONFIRMED = 'unconfirmed'
REASONS = {
    UNCONFIRMED: 'first pose after a gap, waiting for the next pose to confirm it',
    MAP: 'measurement inconsistent with the beacon map (chi-square)',
    MOTION: 'pose jumps further than the robot can move since the last pose',
    CONFIDENCE: 'a beacon is tracked with too little confidence (partly hidden or smeared)',
}


# The localizer declares these; IntegrityConfig takes its defaults from them.
INTEGRITY_PARAMETERS = [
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
]


@dataclass(frozen=True)
@defaults_from(INTEGRITY_PARAMETERS)
class IntegrityConfig:
    """Limits of the integrity tests; lengths in m, angles in rad, times in s."""

    integrity_p_value: float        # false-rejection rate of each chi-square test; 0 disables
    max_speed: float
    max_yaw_rate: float
    motion_sigmas: float = 5.0      # standard deviations of both poses allowed on top
    motion_margin: float = 0.02     # m (and rad for the heading) on top: model errors
    reanchor_after: int = 3         # motion-only rejections in a row that agree -> re-anchor
    # s without an accepted pose: the next one needs confirming; 0 disables motion tests
    motion_gap: float
    min_track_confidence: float


class IntegrityMonitor:
    """Stateful tests of solved poses against the map, the robot's motion and the tracks."""

    def __init__(self, beacon_positions, lens_height, config=None):
        """Beacon map (N, 3) in metres and the lens height above the floor (m)."""
        self.config = config or IntegrityConfig()
        positions = np.asarray(beacon_positions, dtype=float)
        self.heights = positions[:, 2] - float(lens_height)
        self.pairs = [(i, j) for i in range(len(positions)) for j in range(i + 1, len(positions))]
        self.spacings = [float(np.hypot(*(positions[j, :2] - positions[i, :2])))
                         for i, j in self.pairs]
        p = self.config.integrity_p_value
        self._limits = ([math.inf] * (2 * len(positions) + 1) if p <= 0 else
                        [math.inf] + [float(chi2_distribution.isf(p, k))
                                      for k in range(1, 2 * len(positions) + 1)])
        self.rejected = Counter()
        self.accepted = 0
        self._last = None               # (t, state (3,), cov (3, 3)) of the last accepted pose
        self._motion_streak = []        # candidates rejected by the motion test only
        self._pending = None            # a first pose after a gap, waiting for confirmation

    def reset(self):
        """Forget the motion history (the next pose is tested against the map only)."""
        self._last = None
        self._motion_streak = []
        self._pending = None

    # ---------------------------------------------------------------- the tests
    def spacing_chi2(self, omega, alpha, cov, used, cross_cov=None):
        """
        Largest chi-square (1 DoF) of implied vs mapped spacing over the used beacon pairs.

        ``cross_cov``: {(i, j): (2, 2)} covariance between two beacons' (omega, alpha) errors
        (i < j; errors they share, the camera model's), else independent.
        """
        worst = 0.0
        for (i, j), spacing in zip(self.pairs, self.spacings):
            if not (used[i] and used[j]):
                continue
            offsets, jacobians = [], []
            for k in (i, j):
                tan, sec2 = math.tan(omega[k]), 1.0 / math.cos(omega[k]) ** 2
                c, s = math.cos(alpha[k]), math.sin(alpha[k])
                h = self.heights[k]
                offsets.append((h * tan * c, h * tan * s))
                jacobians.append(np.array([[h * sec2 * c, -h * tan * s],
                                           [h * sec2 * s, h * tan * c]]))
            dx = offsets[1][0] - offsets[0][0]
            dy = offsets[1][1] - offsets[0][1]
            implied = math.hypot(dx, dy)
            if not implied > 0:
                continue
            direction = np.array([dx, dy]) / implied
            # d(implied)/d(omega, alpha) of each beacon, and what their errors share
            grad_i = -direction @ jacobians[0]
            grad_j = direction @ jacobians[1]
            variance = float(grad_i @ cov[i] @ grad_i + grad_j @ cov[j] @ grad_j)
            shared = (cross_cov or {}).get((i, j))
            if shared is not None:
                variance += 2.0 * float(grad_i @ np.asarray(shared, dtype=float) @ grad_j)
            if not variance > 0:
                continue
            worst = max(worst, (implied - spacing) ** 2 / variance)
        return worst

    def _map_ok(self, omega, alpha, cov, used, solver_chi2, dof, cross_cov=None):
        limit = self._limits[1]
        if self.spacing_chi2(omega, alpha, cov, used, cross_cov) > limit:
            return False
        if dof > 0 and math.isfinite(solver_chi2):
            return solver_chi2 <= self._limits[min(dof, len(self._limits) - 1)]
        return True

    def _motion_ok(self, reference, t, state, cov):
        cfg = self.config
        t0, state0, cov0 = reference
        dt = abs(t - t0)
        position_var = max(np.linalg.eigvalsh(cov[:2, :2]).max(), 0.0) \
            + max(np.linalg.eigvalsh(cov0[:2, :2]).max(), 0.0)
        yaw_var = max(cov[2, 2], 0.0) + max(cov0[2, 2], 0.0)
        reach = (cfg.max_speed * dt + cfg.motion_sigmas * math.sqrt(position_var)
                 + cfg.motion_margin)
        turn = cfg.max_yaw_rate * dt + cfg.motion_sigmas * math.sqrt(yaw_var) + cfg.motion_margin
        moved = math.hypot(state[0] - state0[0], state[1] - state0[1])
        turned = abs((state[2] - state0[2] + math.pi) % (2 * math.pi) - math.pi)
        return moved <= reach and turned <= turn

    def check(self, t, state, cov, omega, alpha, angle_cov, used, solver_chi2=math.nan, dof=0,
              confidence=None, cross_cov=None):
        """
        Test one solved pose; returns 'ok' (and remembers it) or the failing test's key.

        t: image time (s); state (x, y, yaw) and cov (3, 3) from the solver; omega, alpha (N,)
        and angle_cov (N, 2, 2) the beacons' measured angles; used (N,) beacons in the fit;
        confidence (N,) the trackers' confidence or None; cross_cov as for spacing_chi2.
        """
        state = np.asarray(state, dtype=float)
        cov = np.asarray(cov, dtype=float)
        used = np.asarray(used, dtype=bool)
        reason = OK
        if confidence is not None and self.config.min_track_confidence > 0:
            confidence = np.asarray(confidence, dtype=float)
            if np.any(used & ~(confidence >= self.config.min_track_confidence)):
                reason = CONFIDENCE
        if reason == OK and not self._map_ok(
                np.asarray(omega, float), np.asarray(alpha, float), np.asarray(angle_cov, float),
                used, solver_chi2, dof, cross_cov):
            reason = MAP
        candidate = (t, state, cov)
        if self.config.motion_gap <= 0:
            self._last = self._pending = None
            if reason != OK:
                self.rejected[reason] += 1
                return reason
            self.accepted += 1
            return OK
        if self._last is not None and abs(t - self._last[0]) > self.config.motion_gap:
            self._last = None
        if reason == OK and self._last is None:
            pending, self._pending = self._pending, None
            if pending is None or abs(t - pending[0]) > self.config.motion_gap \
                    or not self._motion_ok(pending, t, state, cov):
                self._pending = candidate
                reason = UNCONFIRMED
        elif reason == OK and not self._motion_ok(self._last, t, state, cov):
            reason = MOTION
            streak = self._motion_streak
            if streak and not self._motion_ok(streak[-1], t, state, cov):
                streak.clear()
            streak.append(candidate)
            if len(streak) >= self.config.reanchor_after:
                reason = OK              # the old anchor was the outlier
        if reason != MOTION:
            self._motion_streak = []
        if reason != OK:
            self.rejected[reason] += 1
            return reason
        self._last = candidate
        self._pending = None
        self.accepted += 1
        return OK


def check_batch(monitor, times, batch, observations, confidence=None):
    """
    Run ``monitor`` over solved frames in time order; returns the (P,) reason keys.

    times (P,) s; batch a pose_solver.PoseBatch and observations the BeaconObservations it was
    solved from; confidence (P, N) or None. Frames the solver rejected keep the solver's key.
    """
    from omni_localizer.pose_solver import REASON_KEYS
    out = [None] * len(batch)
    for index in np.argsort(np.asarray(times), kind='stable'):
        key = REASON_KEYS[int(batch.reason[index])]
        if batch.ok[index]:
            key = monitor.check(
                float(times[index]), (batch.x[index], batch.y[index], batch.yaw[index]),
                batch.cov[index], observations.omega[index], observations.alpha[index],
                observations.cov[index], batch.used[index], batch.chi2[index],
                int(batch.dof[index]), None if confidence is None else confidence[index])
        out[index] = key
    return out
