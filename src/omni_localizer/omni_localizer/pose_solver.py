"""
Robot pose (x, y, yaw) in `map` from beacons' incidence angles and azimuths (no rclpy).

Paper §4.3, corrected (../shared/paper/NOTES.md) and extended:

* Closed form for an initial guess from two beacons i, j: horizontal ranges
  rho = (h - v) * tan(omega), then along the baseline x' = (rho_i^2 - rho_j^2 + d^2) / (2 d) and
  across it y' = +-sqrt(rho_i^2 - x'^2). The sign is not assumed (the paper keeps y >= 0): the
  cross product of the two bearing vectors, sin(alpha_j - alpha_i), is positive exactly when the
  robot is left of the directed line i -> j, and it is rotation invariant so the robot-frame
  azimuths give it directly. Heading: circular mean of (map bearing - image azimuth).
* Weighted Gauss-Newton over all N >= 2 beacons at arbitrary (x, y, z), residuals in incidence
  angle (the range measurement; its noise stays Gaussian near the horizon where tan explodes) and
  azimuth (the bearing), weighted by the covariance propagated from the trackers' pixel
  covariance. The pose covariance is the inverse information matrix at the solution.
* Degenerate or inconsistent geometry gives ok=False with a reason, never NaN or a wild pose:
  too few usable beacons, ranges that cannot intersect, heading or position unobservable, a
  chi-square test on the residuals, and an upper bound on the resulting standard deviations.
  Beacons near the zenith (azimuth meaningless) lose their bearing and beacons near the horizon
  lose their range; both are flagged per frame.

Everything is vectorised over P frames x N beacons (``solve_batch``). One frame at a time (the
node's case) numpy's call overhead dominates, so ``solve_frame`` runs the same algorithm on plain
floats; the two agree to rounding (tested).
"""
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chi2 as chi2_distribution

from omni_common.angles import wrap_angle
from omni_common.mounting import Mounting
from omni_common.params import ParamSpec, defaults_from
from omni_localizer.beacon_observations import (BeaconObservations, FrameObservations,
                                                observe_frame, observe_pixels)

OK = 0
TOO_FEW_BEACONS = 1
RANGES_DO_NOT_INTERSECT = 2
UNDERDETERMINED = 3
INCONSISTENT = 4
NOT_CONVERGED = 5
UNCERTAIN = 6
REASONS = {
    OK: 'ok',
    TOO_FEW_BEACONS: 'fewer than two beacons with a usable range',
    RANGES_DO_NOT_INTERSECT: 'beacon ranges cannot intersect',
    UNDERDETERMINED: 'pose not observable from these beacons (no usable bearing or singular '
                     'geometry)',
    INCONSISTENT: 'beacon measurements are mutually inconsistent (chi-square test failed)',
    NOT_CONVERGED: 'least squares did not converge',
    UNCERTAIN: 'pose uncertainty above the configured limit',
}
REASON_KEYS = {OK: 'ok', TOO_FEW_BEACONS: 'too_few_beacons',
               RANGES_DO_NOT_INTERSECT: 'ranges_do_not_intersect',
               UNDERDETERMINED: 'underdetermined',
               INCONSISTENT: 'inconsistent', NOT_CONVERGED: 'not_converged',
               UNCERTAIN: 'uncertain'}

# Information floor that keeps the 3x3 normal equations invertible; 1e-9 /m^2 is a 30 km sigma,
# so an unobservable direction shows up as a huge covariance and fails the uncertainty gate.
_REGULARISATION = 1e-9
_TINY_RANGE2 = 1e-12
_EYE2 = np.eye(2)
_NO_INFORMATION = (0.0, 0.0, 0.0, 0.0)
_REGULARISER3 = _REGULARISATION * np.eye(3)


# The localizer node declares these; SolverConfig takes its defaults from them.
SOLVER_PARAMETERS = [
    ParamSpec('min_incidence_deg', 2.0,
              'beacons closer to the zenith than this are used through their tangent only, deg',
              0.0, 30.0),
    ParamSpec('max_incidence_deg', 80.0, 'beacons closer to the horizon lose their range, deg',
              10.0, 89.9),
    ParamSpec('range_gap_tolerance', 0.05,
              'how far two range circles may miss each other (plus 4 sigma) before rejection, m',
              0.0, 10.0),
    ParamSpec('consistency_p_value', 1e-6,
              'chi-square false-rejection probability of the residual test; 0 disables it',
              0.0, 0.5),
    ParamSpec('max_position_std', 0.25, 'poses with a larger position std are not published, m',
              0.001, 100.0),
    ParamSpec('max_yaw_std_deg', 5.0, 'poses with a larger heading std are not published, deg',
              0.01, 180.0),
]


@dataclass(frozen=True)
@defaults_from(SOLVER_PARAMETERS)
class SolverConfig:
    """Gates and iteration limits; angles in degrees (radians as properties), lengths in metres."""

    min_incidence_deg: float       # closer to the zenith the azimuth is meaningless
    max_incidence_deg: float       # closer to the horizon the range is meaningless
    range_gap_tolerance: float     # ranges may miss each other by this much ...
    range_gap_sigmas: float = 4.0  # ... plus this many standard deviations
    consistency_p_value: float
    max_position_std: float
    max_yaw_std_deg: float
    max_iterations: int = 10
    convergence_step: float = 1e-9  # m and rad

    @property
    def min_incidence(self):
        return math.radians(self.min_incidence_deg)

    @property
    def max_incidence(self):
        return math.radians(self.max_incidence_deg)

    @property
    def max_yaw_std(self):
        return math.radians(self.max_yaw_std_deg)

    def __post_init__(self):
        if not 0.0 <= self.min_incidence < self.max_incidence < math.pi / 2:
            raise ValueError('need 0 <= min_incidence < max_incidence < 90 deg')
        if not 0.0 <= self.consistency_p_value < 1.0:
            raise ValueError('consistency_p_value must lie in [0, 1)')
        if self.max_iterations < 1:
            raise ValueError('max_iterations must be at least 1')


@dataclass
class PoseBatch:
    """
    Results for P frames.

    x, y, yaw (P,), cov (P, 3, 3) over (x, y, yaw), ok (P,), reason (P,) codes (see REASONS),
    chi2 and dof (P,), used (P, N) beacons in the fit, zenith / horizon (P, N) beacons that lost
    their bearing / range. Where ok is False the pose fields are NaN.
    """

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    cov: np.ndarray
    ok: np.ndarray
    reason: np.ndarray
    chi2: np.ndarray
    dof: np.ndarray
    used: np.ndarray
    zenith: np.ndarray
    horizon: np.ndarray

    def __len__(self):
        return len(self.ok)

    def frame(self, index):
        return PoseResult(ok=bool(self.ok[index]), reason=int(self.reason[index]),
                          x=float(self.x[index]), y=float(self.y[index]),
                          yaw=float(self.yaw[index]), cov=self.cov[index].copy(),
                          chi2=float(self.chi2[index]), dof=int(self.dof[index]),
                          used=self.used[index].copy(), zenith=self.zenith[index].copy(),
                          horizon=self.horizon[index].copy())


@dataclass
class PoseResult:
    ok: bool
    reason: int
    x: float = math.nan
    y: float = math.nan
    yaw: float = math.nan
    cov: np.ndarray = field(default_factory=lambda: np.full((3, 3), np.nan))
    chi2: float = math.nan
    dof: int = 0
    used: np.ndarray = None
    zenith: np.ndarray = None
    horizon: np.ndarray = None

    @property
    def message(self):
        return REASONS[self.reason]

    @property
    def reason_key(self):
        return REASON_KEYS[self.reason]


class PoseSolver:
    """
    Solve base_link (x, y, yaw) in `map` for beacons at ``beacon_positions`` (N, 3) metres.

    The lens is ``lens_height`` above the floor at ``lens_offset`` (x, y) in base_link, and the
    observations' angles are in base_link's axes (a tilted lens's rays levelled first:
    omni_calib.mounted_camera). The least squares solve the lens centre's pose; the results are
    base_link's, the covariance carried through the offset's lever arm.
    """

    def __init__(self, beacon_positions, lens_height, config=None, lens_offset=(0.0, 0.0)):
        positions = np.asarray(beacon_positions, dtype=float)
        if positions.ndim != 2 or positions.shape[1] != 3 or positions.shape[0] < 2:
            raise ValueError('beacon_positions must be an (N, 3) array with N >= 2, got shape %s'
                             % (positions.shape,))
        if not np.all(np.isfinite(positions)) or not math.isfinite(lens_height):
            raise ValueError('beacon positions and lens height must be finite')
        self.positions = positions
        self.lens_height = float(lens_height)
        self.heights = positions[:, 2] - self.lens_height       # beacon height above the lens
        if np.any(self.heights <= 0.05):
            raise ValueError('every beacon must be more than 5 cm above the lens (heights above '
                             'lens: %s)' % np.array2string(self.heights, precision=3))
        baselines = np.hypot(*(positions[:, None, :2] - positions[None, :, :2]).transpose(2, 0, 1))
        if np.any(baselines[~np.eye(len(positions), dtype=bool)] < 1e-3):
            raise ValueError('two beacons share the same floor point; they cannot fix a position')
        self.config = config or SolverConfig()
        offset = tuple(float(v) for v in lens_offset)
        if len(offset) != 2 or not all(math.isfinite(v) for v in offset):
            raise ValueError('lens_offset must be two finite numbers (x, y) in m')
        self.mounting = Mounting(lens_offset_x=offset[0], lens_offset_y=offset[1])
        # chi-square thresholds by degrees of freedom (index = dof), up to 2N - 3
        dofs = np.arange(2 * len(positions) + 1)
        if self.config.consistency_p_value > 0:
            self._chi2_limit = np.where(dofs > 0, chi2_distribution.isf(
                self.config.consistency_p_value, np.maximum(dofs, 1)), np.inf)
        else:
            self._chi2_limit = np.full(len(dofs), np.inf)

        # plain-float copies for solve_frame
        self._beacon_rows = [(float(px), float(py), float(h)) for (px, py, _), h
                             in zip(positions.tolist(), self.heights.tolist())]
        self._chi2_limit_list = self._chi2_limit.tolist()

    @property
    def beacon_count(self):
        return len(self.positions)

    # ---------------------------------------------------------------- public API
    def solve_pixels(self, camera_model, pixels, pixel_cov, valid=None, pixel_sigma_floor=0.0):
        """Pixels (P, N, 2) + covariance (P, N, 2, 2) -> PoseBatch; see observe_pixels."""
        return self.solve_batch(observe_pixels(camera_model, pixels, pixel_cov, valid,
                                               pixel_sigma_floor))

    def solve(self, observations):
        """One frame: BeaconObservations with P == 1 (or (N,) arrays) -> PoseResult."""
        return self.solve_frame(FrameObservations.from_batch(observations))

    def solve_pixels_frame(self, camera_model, pixels, pixel_cov, valid=None,
                           pixel_sigma_floor=0.0,
                           lens=None):
        """
        Solve one frame from pixels (N, 2) + covariance (N, 2, 2): a PoseResult, the scalar path.

        ``lens``: ScalarLens.for_model(camera_model), cached by a caller solving many frames.
        """
        return self.solve_frame(observe_frame(camera_model, pixels, pixel_cov, valid,
                                              pixel_sigma_floor, lens))

    def solve_frame(self, obs, cross_cov=None):
        """
        Solve FrameObservations to a PoseResult: the batch algorithm in plain floats.

        Same gates, same iterations, same results to rounding, at a few percent of numpy's call
        overhead. ``cross_cov``: {(i, j): (2, 2)} covariance between beacon i's and beacon j's
        (omega, alpha) errors (i < j), errors the beacons share (the calibration's); the
        solver weighs each beacon with its own covariance as always, and the pose covariance
        adds what the shared errors pass through its gains (see _with_shared_errors).
        """
        if len(obs.omega) != self.beacon_count:
            raise ValueError('observations have %d beacons, the map has %d'
                             % (len(obs.omega), self.beacon_count))
        try:
            result = self._solve_frame(obs)
            if cross_cov and result.ok:
                result = self._with_shared_errors(result, obs, cross_cov)
        except (ValueError, OverflowError, ZeroDivisionError):
            # only for pathological numbers (an infinite angle into math.sin, ...): numpy's
            # IEEE semantics then decide, exactly as for a batch
            return self.solve_batch(_batch_of_one(obs)).frame(0)
        if result.ok and not self.mounting.ideal:
            jacobian = self.mounting.base_from_lens_jacobian(result.yaw)
            result.x, result.y, _ = self.mounting.base_pose(result.x, result.y, result.yaw)
            result.cov = jacobian @ result.cov @ jacobian.T
        return result

    def solve_batch(self, obs):
        """Solve BeaconObservations over P frames to a PoseBatch."""
        # Extreme inputs may overflow in one frame; the finiteness gates reject that frame.
        with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
            batch = self._solve_batch(obs)
        if not self.mounting.ideal:
            # lens centre -> base_link; d base / d lens = I + lever arm in the yaw column
            jacobian = self.mounting.base_from_lens_jacobian(batch.yaw)
            batch.x, batch.y, _ = self.mounting.base_pose(batch.x, batch.y, batch.yaw)
            batch.cov = jacobian @ batch.cov @ np.swapaxes(jacobian, -1, -2)
        return batch

    def _solve_batch(self, obs):
        cfg = self.config
        omega = np.asarray(obs.omega, dtype=float)
        alpha = np.asarray(obs.alpha, dtype=float)
        cov = np.asarray(obs.cov, dtype=float)
        frames, beacons = omega.shape
        if beacons != self.beacon_count:
            raise ValueError('observations have %d beacons, the map has %d'
                             % (beacons, self.beacon_count))
        valid = np.asarray(obs.valid, dtype=bool) & np.isfinite(omega) & np.isfinite(alpha) \
            & np.all(np.isfinite(cov), axis=(-1, -2))
        omega = np.where(valid, omega, 0.5)
        alpha = np.where(valid, alpha, 0.0)
        cov = np.where(valid[..., None, None], cov, np.eye(2))
        near_zenith = valid & (omega < cfg.min_incidence)
        any_zenith = bool(near_zenith.any())
        if any_zenith:
            tangent, tangent_cov = _tangents(obs, omega, alpha, cov)
            zenith = near_zenith & np.all(np.isfinite(tangent), axis=-1) \
                & np.all(np.isfinite(tangent_cov), axis=(-1, -2))
            valid &= ~(near_zenith & ~zenith)
            tangent = np.where(zenith[..., None], tangent, 0.0)
            tangent_cov = np.where(zenith[..., None, None], tangent_cov, _EYE2)
        else:
            zenith, tangent = near_zenith, None
        horizon = valid & (omega > cfg.max_incidence)
        range_ok = valid & ~horizon & ~zenith
        bearing_ok = valid & ~zenith
        reason = np.zeros(frames, dtype=np.int64)

        # ---- information matrices: (omega, alpha) with the unusable parts dropped, or the tangent
        info = np.zeros((frames, beacons, 2, 2))
        both = range_ok & bearing_ok
        inverse = _inverse_2x2(np.where(both[..., None, None], cov, _EYE2))
        info[..., 0, 0] = np.where(both, inverse[..., 0, 0], _reciprocal(cov[..., 0, 0], range_ok))
        info[..., 1, 1] = np.where(both, inverse[..., 1, 1],
                                   _reciprocal(cov[..., 1, 1], bearing_ok))
        info[..., 0, 1] = info[..., 1, 0] = np.where(both, inverse[..., 0, 1], 0.0)
        if any_zenith:
            info = np.where(zenith[..., None, None], _inverse_2x2(tangent_cov), info)

        # ---- closed-form start from the first two beacons with ranges
        has_range = range_ok | zenith
        reason[has_range.sum(axis=1) < 2] = TOO_FEW_BEACONS
        unobservable = bearing_ok.sum(axis=1) + zenith.sum(axis=1) == 0
        reason[(reason == OK) & unobservable] = UNDERDETERMINED
        order = np.argsort(~has_range, axis=1, kind='stable')
        first, second = order[:, 0], order[:, 1 % beacons]
        rows = np.arange(frames)
        clipped = np.minimum(omega, cfg.max_incidence)
        rho = self.heights * np.tan(clipped)
        rho_sigma = self.heights / np.cos(clipped) ** 2 * np.sqrt(cov[..., 0, 0])
        x, y, gap, gap_sigma = _two_range_intersection(
            self.positions[first, :2], self.positions[second, :2],
            rho[rows, first], rho[rows, second], alpha[rows, first], alpha[rows, second],
            rho_sigma[rows, first], rho_sigma[rows, second])
        bad_gap = gap > cfg.range_gap_tolerance + cfg.range_gap_sigmas * gap_sigma
        reason[(reason == OK) & bad_gap] = RANGES_DO_NOT_INTERSECT
        yaw_weight = bearing_ok + 1e-3 * zenith     # an overhead beacon's azimuth: last resort
        yaw = _circular_mean(wrap_angle(np.arctan2(self.positions[:, 1] - y[:, None],
                                                   self.positions[:, 0] - x[:, None]) - alpha),
                             yaw_weight)
        state = np.stack([x, y, yaw], axis=-1)
        state = np.where(np.isfinite(state), state, 0.0)

        # ---- weighted Gauss-Newton over all beacons
        # The last iteration's normal matrix is the information at the solution (its step is
        # below convergence_step), and the chi-square after that step is r'Wr - g'delta.
        step_norm = np.full(frames, np.inf)
        pending = reason == OK
        for _ in range(cfg.max_iterations):
            residual, jacobian = self._residuals(state, omega, alpha, tangent, zenith)
            normal, gradient = _normal_equations(jacobian, info, residual)
            delta = _solve_3x3(normal, gradient)
            state = state + delta
            step_norm = np.max(np.abs(delta), axis=1)
            if np.all(step_norm[pending] < cfg.convergence_step):
                break
        state[:, 2] = wrap_angle(state[:, 2])
        pose_cov = _invert_3x3(normal)
        weighted_residual = (info @ residual[..., None])[..., 0]
        chi2 = np.maximum(np.sum(residual * weighted_residual, axis=(1, 2))
                          - np.sum(gradient * delta, axis=1), 0.0)
        dof = range_ok.sum(axis=1) + bearing_ok.sum(axis=1) + 2 * zenith.sum(axis=1) - 3

        # ---- gates
        finite = np.all(np.isfinite(state), axis=1) & np.all(np.isfinite(pose_cov), axis=(1, 2))
        reason[(reason == OK) & ~finite] = UNDERDETERMINED
        # inconsistent data also slows Gauss-Newton down (large residuals): report the cause
        chi2_limit = self._chi2_limit[np.clip(dof, 0, len(self._chi2_limit) - 1)]
        reason[(reason == OK) & (dof > 0) & ~(chi2 <= chi2_limit)] = INCONSISTENT
        reason[(reason == OK) & ~(step_norm < max(cfg.convergence_step, 1e-6))] = NOT_CONVERGED
        half_trace = 0.5 * (pose_cov[:, 0, 0] + pose_cov[:, 1, 1])
        half_difference = 0.5 * (pose_cov[:, 0, 0] - pose_cov[:, 1, 1])
        position_std = np.sqrt(np.maximum(half_trace
                                          + np.hypot(half_difference, pose_cov[:, 0, 1]), 0.0))
        yaw_std = np.sqrt(np.maximum(pose_cov[:, 2, 2], 0.0))
        reason[(reason == OK) & (position_std > 1e3)] = UNDERDETERMINED
        reason[(reason == OK) & ~((position_std <= cfg.max_position_std)
                                  & (yaw_std <= cfg.max_yaw_std))] = UNCERTAIN
        ok = reason == OK
        nan = np.where(ok, 0.0, np.nan)
        return PoseBatch(x=state[:, 0] + nan, y=state[:, 1] + nan, yaw=state[:, 2] + nan,
                         cov=pose_cov + nan[:, None, None], ok=ok, reason=reason, chi2=chi2,
                         dof=dof,
                         used=range_ok | bearing_ok | zenith, zenith=zenith, horizon=horizon)

    def _solve_frame(self, obs):
        """
        Run solve_batch for P == 1, line by line (see the comments there).

        Loops run over the few beacons and the Gauss-Newton iterations only.
        """
        cfg = self.config
        beacons = self._beacon_rows
        n = len(beacons)
        isfinite = math.isfinite
        omega, alpha, cov = [0.5] * n, [0.0] * n, [(1.0, 0.0, 0.0, 1.0)] * n
        valid, zenith, horizon = [False] * n, [False] * n, [False] * n
        range_ok, bearing_ok, info = [False] * n, [False] * n, [_NO_INFORMATION] * n
        tangent = [None] * n
        has_tangents = obs.tangent is not None and obs.tangent_cov is not None
        min_incidence, max_incidence = cfg.min_incidence, cfg.max_incidence
        for i in range(n):
            w, a, c = obs.omega[i], obs.alpha[i], tuple(obs.cov[i])
            if not (obs.valid[i] and isfinite(w) and isfinite(a) and isfinite(c[0])
                    and isfinite(c[1]) and isfinite(c[2]) and isfinite(c[3])):
                continue
            omega[i], alpha[i], cov[i] = w, a, c
            if w < min_incidence:
                # overhead: the tangent replaces (omega, alpha), or the beacon is dropped
                if has_tangents:
                    t, tc = tuple(obs.tangent[i]), tuple(obs.tangent_cov[i])
                else:
                    t, tc = _tangent_from_angles(w, a, c)
                if all(isfinite(v) for v in t) and all(isfinite(v) for v in tc):
                    valid[i] = zenith[i] = True
                    tangent[i], info[i] = t, _inverse_2x2_scalar(tc)
                continue
            valid[i] = bearing_ok[i] = True
            if w > max_incidence:
                horizon[i] = True
                info[i] = (0.0, 0.0, 0.0, 1.0 / c[3] if c[3] > 0 else 0.0)
            else:
                range_ok[i] = True
                inverse = _inverse_2x2_scalar(c)
                info[i] = (inverse[0], inverse[1], inverse[1], inverse[3])
        reason = OK

        has_range = [range_ok[i] or zenith[i] for i in range(n)]
        if sum(has_range) < 2:
            reason = TOO_FEW_BEACONS
        elif sum(bearing_ok) + sum(zenith) == 0:
            reason = UNDERDETERMINED
        order = [i for i in range(n) if has_range[i]] + [i for i in range(n) if not has_range[i]]
        first, second = order[0], order[1 % n]
        rho, rho_sigma = [], []
        for i in (first, second):
            clipped = min(omega[i], cfg.max_incidence)
            cos = math.cos(clipped)
            rho.append(beacons[i][2] * math.tan(clipped))
            rho_sigma.append(beacons[i][2] / (cos * cos) * _sqrt(cov[i][0]))
        x, y, gap, gap_sigma = _two_range_intersection_scalar(
            beacons[first], beacons[second], rho[0], rho[1], alpha[first], alpha[second],
            rho_sigma[0], rho_sigma[1])
        if reason == OK and gap > cfg.range_gap_tolerance + cfg.range_gap_sigmas * gap_sigma:
            reason = RANGES_DO_NOT_INTERSECT
        sin_sum = cos_sum = 0.0
        for i in range(n):
            weight = (1.0 if bearing_ok[i] else 0.0) + (1e-3 if zenith[i] else 0.0)
            heading = wrap_angle(math.atan2(beacons[i][1] - y, beacons[i][0] - x) - alpha[i])
            sin_sum += weight * math.sin(heading)
            cos_sum += weight * math.cos(heading)
        yaw = math.atan2(sin_sum, cos_sum)
        state = [v if isfinite(v) else 0.0 for v in (x, y, yaw)]

        # ---- weighted Gauss-Newton
        pending = reason == OK
        step_norm = math.inf
        convergence_step = cfg.convergence_step
        for _ in range(cfg.max_iterations):
            normal, gradient, residual_terms = self._normal_equations_frame(
                state, omega, alpha, tangent, zenith, info)
            inverse = _invert_3x3_scalar(normal)
            (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = inverse
            g0, g1, g2 = gradient
            d0 = m00 * g0 + m01 * g1 + m02 * g2
            d1 = m10 * g0 + m11 * g1 + m12 * g2
            d2 = m20 * g0 + m21 * g1 + m22 * g2
            state = [state[0] + d0, state[1] + d1, state[2] + d2]
            step_norm = _nan_max((abs(d0), abs(d1), abs(d2)))
            if not pending or step_norm < convergence_step:
                break
        state[2] = wrap_angle(state[2])
        pose_cov = inverse
        chi2 = residual_terms - (g0 * d0 + g1 * d1 + g2 * d2)
        chi2 = chi2 if not chi2 < 0.0 else 0.0
        dof = sum(range_ok) + sum(bearing_ok) + 2 * sum(zenith) - 3

        # ---- gates
        if reason == OK and not (all(isfinite(v) for v in state)
                                 and all(isfinite(v) for row in pose_cov for v in row)):
            reason = UNDERDETERMINED
        limit = self._chi2_limit_list[min(max(dof, 0), len(self._chi2_limit_list) - 1)]
        if reason == OK and dof > 0 and not chi2 <= limit:
            reason = INCONSISTENT
        if reason == OK and not step_norm < max(cfg.convergence_step, 1e-6):
            reason = NOT_CONVERGED
        half_trace = 0.5 * (pose_cov[0][0] + pose_cov[1][1])
        half_difference = 0.5 * (pose_cov[0][0] - pose_cov[1][1])
        position_std = _sqrt(_nan_max0(half_trace + math.hypot(half_difference, pose_cov[0][1])))
        yaw_std = _sqrt(_nan_max0(pose_cov[2][2]))
        if reason == OK and position_std > 1e3:
            reason = UNDERDETERMINED
        if reason == OK \
                and not (position_std <= cfg.max_position_std and yaw_std <= cfg.max_yaw_std):
            reason = UNCERTAIN
        used = np.array([range_ok[i] or bearing_ok[i] or zenith[i] for i in range(n)])
        if reason != OK:
            return PoseResult(ok=False, reason=reason, cov=np.full((3, 3), np.nan), chi2=chi2,
                              dof=dof,
                              used=used, zenith=np.array(zenith), horizon=np.array(horizon))
        return PoseResult(ok=True, reason=OK, x=state[0], y=state[1], yaw=state[2],
                          cov=np.array(pose_cov), chi2=chi2, dof=dof, used=used,
                          zenith=np.array(zenith), horizon=np.array(horizon))

    def _normal_equations_frame(self, state, omega, alpha, tangent, zenith, info):
        """J'WJ + regulariser, J'Wr and r'Wr over the beacons at ``state`` (see _residuals)."""
        n00 = n01 = n02 = n11 = n12 = n22 = 0.0
        g0 = g1 = g2 = rwr = 0.0
        for i in range(len(self._beacon_rows)):
            r0, r1, (a0, a1, a2), (b0, b1, b2) = self._linearise_beacon(
                i, state, omega, alpha, tangent, zenith)
            i00, i01, i10, i11 = info[i]
            # weighted = J' W, one row per state component; J'WJ is symmetric (W is)
            w00, w01 = a0 * i00 + b0 * i10, a0 * i01 + b0 * i11
            w10, w11 = a1 * i00 + b1 * i10, a1 * i01 + b1 * i11
            w20, w21 = a2 * i00 + b2 * i10, a2 * i01 + b2 * i11
            n00 += w00 * a0 + w01 * b0
            n01 += w00 * a1 + w01 * b1
            n02 += w00 * a2 + w01 * b2
            n11 += w10 * a1 + w11 * b1
            n12 += w10 * a2 + w11 * b2
            n22 += w20 * a2 + w21 * b2
            g0 += w00 * r0 + w01 * r1
            g1 += w10 * r0 + w11 * r1
            g2 += w20 * r0 + w21 * r1
            rwr += r0 * (i00 * r0 + i01 * r1) + r1 * (i10 * r0 + i11 * r1)
        return (((n00 + _REGULARISATION, n01, n02), (n01, n11 + _REGULARISATION, n12),
                 (n02, n12, n22 + _REGULARISATION)), (g0, g1, g2), rwr)

    def _linearise_beacon(self, i, state, omega, alpha, tangent, zenith):
        """Beacon i's residual (r0, r1) at ``state``, its rows d r / d state (see _residuals)."""
        x, y, yaw = state
        px, py, height = self._beacon_rows[i]
        dx, dy = px - x, py - y
        if zenith[i]:
            cos_yaw, sin_yaw = math.cos(yaw), math.sin(yaw)
            forward = (cos_yaw * dx + sin_yaw * dy) / height
            left = (-sin_yaw * dx + cos_yaw * dy) / height
            return (tangent[i][0] - forward, tangent[i][1] - left,
                    (-cos_yaw / height, -sin_yaw / height, left),
                    (sin_yaw / height, -cos_yaw / height, -forward))
        range2 = _nan_max_pair(dx * dx + dy * dy, _TINY_RANGE2)
        horizontal = _sqrt(range2)
        domega = height / (range2 + height * height) / horizontal
        return (omega[i] - math.atan2(horizontal, height),
                wrap_angle(alpha[i] - math.atan2(dy, dx) + yaw),
                (-domega * dx, -domega * dy, 0.0), (dy / range2, -dx / range2, -1.0))

    def _with_shared_errors(self, result, obs, cross_cov):
        """
        Return ``result`` with the shared errors' share in its covariance (or a rejection).

        The pose error is -sum_i K_i e_i with the gains K_i = (J'WJ)^-1 J_i' W_i of the weights
        the solve used; its covariance is (J'WJ)^-1 (the beacons' own covariances) plus
        sum_{i != j} K_i C_ij K_j' over the shared errors C_ij. A beacon solved through its
        tangent (overhead) has no (omega, alpha) residual: it takes no part in them.
        """
        state = (result.x, result.y, result.yaw)
        cov = np.asarray(result.cov, dtype=float)
        gains = {}
        for i in {k for pair in cross_cov for k in pair}:
            if not result.used[i] or result.zenith[i]:
                continue
            _, _, a, b = self._linearise_beacon(i, state, obs.omega, obs.alpha, None,
                                                result.zenith)
            c = np.asarray(obs.cov[i], dtype=float).reshape(2, 2)
            weight = np.array([[0.0, 0.0], [0.0, 1.0 / c[1, 1]]]) if result.horizon[i] \
                else np.linalg.inv(c)
            gains[i] = cov @ np.array([a, b]).T @ weight
        shared = np.zeros((3, 3))
        for (i, j), c in cross_cov.items():
            if i in gains and j in gains and i != j:
                term = gains[i] @ np.asarray(c, dtype=float).reshape(2, 2) @ gains[j].T
                shared += term + term.T
        total = cov + shared
        total = 0.5 * (total + total.T)
        if not (np.all(np.isfinite(total)) and np.all(np.linalg.eigvalsh(total) > 0.0)):
            # only from rounding: shared errors of a joint covariance keep the sum positive
            return result
        half_trace = 0.5 * (total[0, 0] + total[1, 1])
        position_std = math.sqrt(half_trace + math.hypot(0.5 * (total[0, 0] - total[1, 1]),
                                                         total[0, 1]))
        if not (position_std <= self.config.max_position_std
                and math.sqrt(total[2, 2]) <= self.config.max_yaw_std):
            return PoseResult(ok=False, reason=UNCERTAIN, cov=np.full((3, 3), np.nan),
                              chi2=result.chi2, dof=result.dof, used=result.used,
                              zenith=result.zenith, horizon=result.horizon)
        result.cov = total
        return result

    def predict_angles(self, x, y, yaw):
        """Predict noise-free (omega, alpha) (P, N) of each beacon from poses (P,): tests, sims."""
        x, y, yaw = self.mounting.lens_pose(*(np.asarray(v, float) for v in (x, y, yaw)))
        state = np.stack(np.broadcast_arrays(x, y, yaw), axis=-1).reshape(-1, 3)
        dx = self.positions[:, 0] - state[:, 0:1]
        dy = self.positions[:, 1] - state[:, 1:2]
        return (np.arctan2(np.hypot(dx, dy), self.heights),
                wrap_angle(np.arctan2(dy, dx) - state[:, 2:3]))

    # ---------------------------------------------------------------- internals
    def _residuals(self, state, omega, alpha, tangent, zenith):
        """
        Return residuals (P, N, 2) and their Jacobians (P, N, 2, 3) w.r.t. (x, y, yaw).

        (omega, alpha) for most beacons, the tangent for beacons overhead.
        """
        dx = self.positions[:, 0] - state[:, 0:1]
        dy = self.positions[:, 1] - state[:, 1:2]
        range2 = np.maximum(dx * dx + dy * dy, _TINY_RANGE2)
        horizontal = np.sqrt(range2)
        heights = self.heights
        residual = np.empty(dx.shape + (2,))
        residual[..., 0] = omega - np.arctan2(horizontal, heights)
        residual[..., 1] = wrap_angle(alpha - np.arctan2(dy, dx) + state[:, 2:3])
        domega = heights / (range2 + heights * heights) / horizontal
        jacobian = np.zeros(dx.shape + (2, 3))
        jacobian[..., 0, 0] = -domega * dx
        jacobian[..., 0, 1] = -domega * dy
        jacobian[..., 1, 0] = dy / range2
        jacobian[..., 1, 1] = -dx / range2
        jacobian[..., 1, 2] = -1.0
        if tangent is not None:
            cos, sin = np.cos(state[:, 2:3]), np.sin(state[:, 2:3])
            forward = (cos * dx + sin * dy) / heights      # map offset rotated into base_link
            left = (-sin * dx + cos * dy) / heights
            tangent_residual = np.stack([tangent[..., 0] - forward, tangent[..., 1] - left],
                                        axis=-1)
            tangent_jacobian = np.stack([
                np.stack([-cos / heights + 0 * dx, -sin / heights + 0 * dx, left], axis=-1),
                np.stack([sin / heights + 0 * dx, -cos / heights + 0 * dx, -forward],
                         axis=-1)], axis=-2)
            residual = np.where(zenith[..., None], tangent_residual, residual)
            jacobian = np.where(zenith[..., None, None], tangent_jacobian, jacobian)
        return residual, jacobian


def _solve_3x3(normal, gradient):
    """
    Solve batched 3x3 systems without ever raising.

    A numerically singular frame gets a NaN step (and is then reported as underdetermined)
    instead of failing the whole batch.
    """
    with np.errstate(all='ignore'):
        try:
            return np.linalg.solve(normal, gradient[..., None])[..., 0]
        except np.linalg.LinAlgError:
            return np.einsum('pij,pj->pi', _invert_3x3(normal), gradient)


def _invert_3x3(normal):
    with np.errstate(all='ignore'):
        try:
            return np.linalg.inv(normal)
        except np.linalg.LinAlgError:
            finite = np.all(np.isfinite(normal), axis=(1, 2))
            inverse = np.full(normal.shape, np.nan)
            good = finite & (np.abs(np.linalg.det(np.where(finite[:, None, None],
                                                           normal, 0.0))) > 1e-300)
            if np.any(good):
                inverse[good] = np.linalg.pinv(normal[good])
            return inverse


def _reciprocal(values, mask):
    """1 / values where mask and values > 0, else 0 (no information)."""
    good = mask & (values > 0)
    return np.where(good, 1.0 / np.where(good, values, 1.0), 0.0)


def _inverse_2x2(matrices):
    """Closed-form inverse of (..., 2, 2) matrices; singular ones give zeros (no information)."""
    a, b = matrices[..., 0, 0], matrices[..., 0, 1]
    c, d = matrices[..., 1, 0], matrices[..., 1, 1]
    det = a * d - b * c
    good = np.isfinite(det) & (det > 0)
    scale = np.where(good, 1.0 / np.where(good, det, 1.0), 0.0)
    inverse = np.empty(matrices.shape)
    inverse[..., 0, 0] = d * scale
    inverse[..., 0, 1] = -b * scale
    inverse[..., 1, 0] = -c * scale
    inverse[..., 1, 1] = a * scale
    return inverse


def _tangents(obs, omega, alpha, cov):
    """Return the observations' tangents, or (when absent) their first-order form from angles."""
    if obs.tangent is not None and obs.tangent_cov is not None:
        return np.asarray(obs.tangent, dtype=float), np.asarray(obs.tangent_cov, dtype=float)
    tan, sec2 = np.tan(omega), 1.0 / np.cos(omega) ** 2
    ca, sa = np.cos(alpha), np.sin(alpha)
    jac = np.stack([np.stack([sec2 * ca, -tan * sa], -1), np.stack([sec2 * sa, tan * ca], -1)], -2)
    return np.stack([tan * ca, tan * sa], -1), jac @ cov @ np.swapaxes(jac, -1, -2)


def _normal_equations(jacobian, info, residual):
    weighted = np.swapaxes(jacobian, -1, -2) @ info          # (P, N, 3, 2)
    normal = np.sum(weighted @ jacobian, axis=1) + _REGULARISER3
    gradient = np.sum(weighted @ residual[..., None], axis=1)[..., 0]
    return normal, gradient


def _circular_mean(angles, weights):
    return np.arctan2(np.sum(weights * np.sin(angles), axis=-1),
                      np.sum(weights * np.cos(angles), axis=-1))


def _two_range_intersection(p_i, p_j, rho_i, rho_j, alpha_i, alpha_j, sigma_i, sigma_j):
    """
    Intersect two range circles around floor points p_i, p_j (P, 2).

    The side comes from the bearing order. Returns x, y, and how far the circles miss each
    other (0 when they cut) with that gap's standard deviation.
    """
    baseline = p_j - p_i
    spacing = np.hypot(baseline[:, 0], baseline[:, 1])
    along_unit = baseline / spacing[:, None]
    across_unit = np.stack([-along_unit[:, 1], along_unit[:, 0]], axis=-1)
    along = (rho_i ** 2 - rho_j ** 2 + spacing ** 2) / (2.0 * spacing)
    gap = np.maximum.reduce([np.abs(rho_i - rho_j) - spacing, spacing - (rho_i + rho_j),
                             np.zeros_like(spacing)])
    across = np.sqrt(np.maximum(rho_i ** 2 - along ** 2, 0.0))
    # cross(bearing_i, bearing_j) > 0 <=> the robot is left of the directed line i -> j
    side = np.where(np.sin(alpha_j - alpha_i) >= 0.0, 1.0, -1.0)
    point = p_i + along[:, None] * along_unit + (side * across)[:, None] * across_unit
    return point[:, 0], point[:, 1], gap, np.hypot(sigma_i, sigma_j)


# ----------------------------------------------------------------
# plain-float helpers (solve_frame)
def _sqrt(value):
    """Take the square root as numpy does: NaN (not an exception) below zero."""
    return math.sqrt(value) if value >= 0.0 else math.nan


def _nan_max_pair(a, b):
    return a if (a != a or a >= b) else b


def _nan_max0(value):
    return value if (value != value or value >= 0.0) else 0.0


def _nan_max(values):
    best = -math.inf
    for value in values:
        if value != value:
            return math.nan
        best = value if value > best else best
    return best


def _inverse_2x2_scalar(m):
    a, b, c, d = m
    det = a * d - b * c
    scale = 1.0 / det if math.isfinite(det) and det > 0 else 0.0
    return d * scale, -b * scale, -c * scale, a * scale


def _invert_3x3_scalar(m):
    """Adjugate inverse; a singular or non-finite matrix gives NaN (-> underdetermined)."""
    (a, b, c), (d, e, f), (g, h, i) = m
    c00, c10, c20 = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * c00 + b * c10 + c * c20
    if not (math.isfinite(det) and det != 0.0):
        return ((math.nan,) * 3,) * 3
    s = 1.0 / det
    return ((c00 * s, (c * h - b * i) * s, (b * f - c * e) * s),
            (c10 * s, (a * i - c * g) * s, (c * d - a * f) * s),
            (c20 * s, (b * g - a * h) * s, (a * e - b * d) * s))


def _tangent_from_angles(omega, alpha, cov):
    """_tangents' first-order form for one beacon: (tangent, tangent_cov) 2- and 4-tuples."""
    tan, cos = math.tan(omega), math.cos(omega)
    sec2 = 1.0 / (cos * cos)
    ca, sa = math.cos(alpha), math.sin(alpha)
    j00, j01, j10, j11 = sec2 * ca, -tan * sa, sec2 * sa, tan * ca
    c00, c01, c10, c11 = cov
    a00, a01 = j00 * c00 + j01 * c10, j00 * c01 + j01 * c11
    a10, a11 = j10 * c00 + j11 * c10, j10 * c01 + j11 * c11
    return (tan * ca, tan * sa), (a00 * j00 + a01 * j01, a00 * j10 + a01 * j11,
                                  a10 * j00 + a11 * j01, a10 * j10 + a11 * j11)


def _two_range_intersection_scalar(beacon_i, beacon_j, rho_i, rho_j, alpha_i, alpha_j,
                                   sigma_i, sigma_j):
    """_two_range_intersection for one frame."""
    xi, yi = beacon_i[0], beacon_i[1]
    bx, by = beacon_j[0] - xi, beacon_j[1] - yi
    spacing = math.hypot(bx, by)
    ux, uy = bx / spacing, by / spacing
    along = (rho_i * rho_i - rho_j * rho_j + spacing * spacing) / (2.0 * spacing)
    gap = _nan_max((abs(rho_i - rho_j) - spacing, spacing - (rho_i + rho_j), 0.0))
    across = _sqrt(_nan_max0(rho_i * rho_i - along * along))
    side = 1.0 if math.sin(alpha_j - alpha_i) >= 0.0 else -1.0
    return (xi + along * ux - side * across * uy, yi + along * uy + side * across * ux,
            gap, math.hypot(sigma_i, sigma_j))


def _batch_of_one(obs):
    """Turn FrameObservations into BeaconObservations with P == 1."""
    tangent = tangent_cov = None
    if obs.tangent is not None and obs.tangent_cov is not None:
        tangent = np.array(obs.tangent, dtype=float).reshape(1, -1, 2)
        tangent_cov = np.array(obs.tangent_cov, dtype=float).reshape(1, -1, 2, 2)
    return BeaconObservations(np.array(obs.omega, dtype=float)[None],
                              np.array(obs.alpha, dtype=float)[None],
                              np.array(obs.cov, dtype=float).reshape(1, -1, 2, 2),
                              np.array(obs.valid, dtype=bool)[None], tangent, tangent_cov)
