"""
The lens's mounting from a short drive under the beacons, without ground truth (no rclpy).

The beacons are fixed, so their apparent motion must be explained by a rigid motion of the
robot. A turn in place keeps base_link's origin still while the heading changes: a lens off the
axis circles it, a tilted lens sweeps its tilt round with the heading, and both show in how the
beacons' directions move. A straight line forward keeps the heading while base_link moves along
its own +x: the direction of travel seen by the lens gives the image's yaw (which a turn alone
cannot tell from the direction of the offset).

The bundle adjustment has the mounting (offset x, y; roll, pitch; image yaw), per turn the
base point, per line its start point and heading, and per frame the heading (turn) or the
distance along the line; its residuals are the beacon directions in the lens frame (unit rays,
two components across each measured ray), each whitened by its own measurement covariance;
the last fit, given the camera model's error shared between beacon images, whitens them all
jointly (a lens misfit repeats in every frame imaging a beacon at that radius, and weighed as
independent it pulled the estimate several of its sigmas off). The standard deviations come
from the information matrix, scaled up by the fit's chi-square per degree of freedom when the
residuals are larger than the tracks' covariance says.

Which frames turn and which drive straight is read from the per-frame poses the solver gives
with an ideal mounting (errors of centimetres and a degree or two do not hide a turn from a
line): at least half a turn in place and half a metre of straight line are needed.
"""
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import solve_triangular
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix

from omni_common.mounting import MOUNTING_NAMES, Mounting
from omni_localizer.pose_solver import PoseSolver, SolverConfig

TURN, LINE = 'turn', 'line'
_MOUNTING_SIZE = 5


class MountingFitError(ValueError):
    """The drive cannot give the mounting; the message says what is missing."""


@dataclass(frozen=True)
class FitConfig:
    """How turns and lines are told apart, what is enough, and when a residual is an outlier."""

    min_turn_rate: float = 0.05         # rad/s: turning in place at least this fast
    max_turn_radius: float = 0.3        # m: a turn's (ideal-mounting) positions circle within
    max_line_curvature: float = 0.2     # rad/m: a straight line turns less than this
    min_line_speed: float = 0.03        # m/s
    rate_window: float = 0.5            # s each side for the rates (per-frame noise averages)
    min_run_frames: int = 8             # shorter runs of one kind are not used
    min_turn_deg: float = 180.0         # needed in all (the offset's direction and size)
    min_line_length: float = 0.5        # m, needed in all (the image yaw)
    min_zenith_angle_deg: float = 3.0   # beacons closer to the zenith are not used
    outlier_sigmas: float = 5.0         # whitened residual beyond which a beacon is dropped


@dataclass
class Segment:
    """A run of frames of one kind: TURN (in place) or LINE (straight ahead)."""

    kind: str
    frames: np.ndarray          # indices into the frames given to fit_mounting
    extent: float               # turned (deg) or driven (m), from the ideal-mounting poses


@dataclass
class MountingFit:
    """The estimate, its standard deviations and how well the drive explains the beacons."""

    mounting: Mounting
    std: dict                   # parameter name -> standard deviation (m or deg)
    segments: list
    measurements: int           # beacon directions used
    outliers: int               # beacon directions dropped as outliers
    chi2_per_dof: float
    rms_deg: float              # residual angle, rms over the used directions
    naive_poses: np.ndarray     # (F, 3) per-frame poses with the ideal mounting (NaN: none)
    trajectory: np.ndarray = field(default=None)   # (F, 3) fitted base_link poses (NaN: unused)

    def summary(self):
        """Return a plain dict: estimates, standard deviations, the drive and the fit."""
        return {
            'mounting': self.mounting.to_parameters(),
            'std': dict(self.std),
            'turn_deg': float(sum(s.extent for s in self.segments if s.kind == TURN)),
            'line_m': float(sum(s.extent for s in self.segments if s.kind == LINE)),
            'frames_used': int(sum(len(s.frames) for s in self.segments)),
            'measurements': int(self.measurements), 'outliers': int(self.outliers),
            'chi2_per_dof': float(self.chi2_per_dof), 'rms_deg': float(self.rms_deg)}


def errors_against(estimate, truth):
    """{parameter name: estimate - truth} (image yaw wrapped), m or deg."""
    errors = {}
    for name in MOUNTING_NAMES:
        difference = getattr(estimate, name) - getattr(truth, name)
        if name == 'image_yaw_deg':
            difference = (difference + 180.0) % 360.0 - 180.0
        errors[name] = float(difference)
    return errors


def naive_poses(observations, positions, lens_height):
    """Per-frame (x, y, yaw) solved with an ideal mounting and no consistency gates (F, 3)."""
    config = SolverConfig(consistency_p_value=0.0, max_position_std=100.0,
                          max_yaw_std_deg=180.0, range_gap_tolerance=1.0)
    batch = PoseSolver(positions, lens_height, config).solve_batch(observations)
    return np.stack([batch.x, batch.y, batch.yaw], axis=-1)


def find_segments(times, poses, config=FitConfig()):
    """Find the runs of frames turning in place and driving straight in per-frame poses (F, 3)."""
    times = np.asarray(times, dtype=float)
    ok = np.all(np.isfinite(poses), axis=1)
    index = np.flatnonzero(ok)
    kinds = np.full(len(times), '', dtype=object)
    if len(index) < 3:
        return []
    yaw = np.unwrap(poses[index, 2])
    posed_times = times[index]
    befores = np.searchsorted(posed_times, posed_times - config.rate_window, side='left')
    afters = np.searchsorted(posed_times, posed_times + config.rate_window, side='right') - 1
    for k, (before, after) in enumerate(zip(befores, afters)):
        dt = posed_times[after] - posed_times[before]
        if not (before < k < after and dt > 0):
            continue
        yaw_rate = (yaw[after] - yaw[before]) / dt
        speed = math.hypot(*(poses[index[after], :2] - poses[index[before], :2])) / dt
        turning = abs(yaw_rate) >= config.min_turn_rate
        if turning and speed <= abs(yaw_rate) * config.max_turn_radius:
            kinds[index[k]] = TURN
        elif speed >= config.min_line_speed and abs(yaw_rate) <= speed * config.max_line_curvature:
            kinds[index[k]] = LINE
    segments = []
    start = 0
    order = list(index)
    while start < len(order):
        kind = kinds[order[start]]
        end = start
        while end + 1 < len(order) and kinds[order[end + 1]] == kind:
            end += 1
        run = np.array(order[start:end + 1])
        if kind and len(run) >= config.min_run_frames:
            if kind == TURN:
                turned = np.unwrap(poses[run, 2])
                extent = math.degrees(abs(turned[-1] - turned[0]))
            else:
                extent = float(math.hypot(*(poses[run[-1], :2] - poses[run[0], :2])))
            segments.append(Segment(kind, run, extent))
        start = end + 1
    return segments


def _measurement_rows(observations, config):
    """Frame, beacon, measured-ray basis (M, 2, 3) and whitening (M, 2, 2) of usable beacons."""
    omega = np.asarray(observations.omega, dtype=float)
    alpha = np.asarray(observations.alpha, dtype=float)
    cov = np.asarray(observations.cov, dtype=float)
    usable = np.asarray(observations.valid, dtype=bool) & np.isfinite(omega) \
        & np.isfinite(alpha) & np.all(np.isfinite(cov), axis=(-1, -2)) \
        & (omega >= math.radians(config.min_zenith_angle_deg))
    frames, beacons = np.nonzero(usable)
    w, a, c = omega[usable], alpha[usable], cov[usable]
    # across the ray m(omega, alpha): e_omega = dm/domega, e_alpha = dm/dalpha / sin(omega)
    basis = np.stack([
        np.stack([np.cos(w) * np.cos(a), np.cos(w) * np.sin(a), -np.sin(w)], axis=-1),
        np.stack([-np.sin(a), np.cos(a), np.zeros_like(a)], axis=-1)], axis=1)
    scale = np.stack([np.ones_like(w), np.sin(w)], axis=-1)
    across = c * scale[:, :, None] * scale[:, None, :]
    # whitening = inverse Cholesky factor of the 2x2 covariance
    l00 = np.sqrt(across[:, 0, 0])
    l10 = across[:, 1, 0] / l00
    l11 = np.sqrt(np.maximum(across[:, 1, 1] - l10 * l10, 1e-30))
    whitening = np.zeros_like(across)
    whitening[:, 0, 0] = 1.0 / l00
    whitening[:, 1, 0] = -l10 / (l00 * l11)
    whitening[:, 1, 1] = 1.0 / l11
    good = np.all(np.isfinite(whitening), axis=(1, 2))
    return frames[good], beacons[good], basis[good], whitening[good], scale[good]


class _Problem:
    """The bundle adjustment's unknowns, residuals and Jacobian sparsity."""

    def __init__(self, segments, rows, positions, lens_height):
        self.positions = np.asarray(positions, dtype=float)
        self.lens_height = float(lens_height)
        self.frames, self.beacons, self.basis, self.whitening, self.scale = rows
        self.full_whitening = None     # (2M, 2M) when the rows' errors are correlated
        self.segments = segments
        # column layout: mounting, then each segment's own, then one per frame of a segment
        self.segment_column, column = [], _MOUNTING_SIZE
        for segment in segments:
            self.segment_column.append(column)
            column += 2 if segment.kind == TURN else 3
        self.frame_column = {}
        self.frame_segment = {}
        for number, segment in enumerate(segments):
            for frame in segment.frames:
                self.frame_column[int(frame)] = column
                self.frame_segment[int(frame)] = number
                column += 1
        self.size = column
        keep = np.array([int(f) in self.frame_column for f in self.frames], dtype=bool)
        self.select(keep)

    def select(self, keep):
        """Use only the measurement rows ``keep`` (M,) from now on."""
        self.frames, self.beacons = self.frames[keep], self.beacons[keep]
        self.basis, self.whitening = self.basis[keep], self.whitening[keep]
        self.scale, self.full_whitening = self.scale[keep], None
        self.row_frame_column = np.array([self.frame_column[int(f)] for f in self.frames],
                                         dtype=int)
        self.row_segment = np.array([self.frame_segment[int(f)] for f in self.frames],
                                    dtype=int)
        turn = np.array([s.kind == TURN for s in self.segments])
        self.row_turn = turn[self.row_segment] if len(self.frames) else np.zeros(0, bool)
        self.row_segment_column = np.array(self.segment_column, dtype=int)[self.row_segment] \
            if len(self.frames) else np.zeros(0, int)

    def initial(self, poses):
        """
        Start from the ideal-mounting poses: no offset or tilt, each segment's mean geometry.

        The image yaw starts from the lines: the ideal-mounting heading is the image's up
        direction, the true heading the direction of travel (lines are driven forward), so a
        camera turned on its mount by any angle starts near its yaw.
        """
        x = np.zeros(self.size)
        lines = [s for s in self.segments if s.kind == LINE]
        image_yaw = 0.0
        if lines:
            turned = []
            for segment in lines:
                travel = poses[segment.frames[-1], :2] - poses[segment.frames[0], :2]
                turned.append(np.angle(np.mean(np.exp(1j * poses[segment.frames, 2])))
                              - math.atan2(travel[1], travel[0]))
            weights = [segment.extent for segment in lines]
            image_yaw = float(np.angle(np.average(np.exp(1j * np.array(turned)),
                                                  weights=weights)))
        x[4] = image_yaw
        for number, segment in enumerate(self.segments):
            column = self.segment_column[number]
            frames = segment.frames
            if segment.kind == TURN:
                x[column:column + 2] = np.mean(poses[frames, :2], axis=0)
                for frame in frames:
                    x[self.frame_column[int(frame)]] = poses[frame, 2] - image_yaw
            else:
                heading = float(np.angle(np.mean(np.exp(1j * poses[frames, 2])))) - image_yaw
                centre = np.mean(poses[frames, :2], axis=0)
                x[column:column + 3] = (centre[0], centre[1], heading)
                along = (poses[frames, :2] - centre) @ np.array([math.cos(heading),
                                                                 math.sin(heading)])
                for frame, distance in zip(frames, along):
                    x[self.frame_column[int(frame)]] = distance
        return x

    def base_poses(self, x):
        """(M, 3) base_link pose of each measurement row's frame."""
        own = x[self.row_frame_column]
        first = x[self.row_segment_column]
        second = x[self.row_segment_column + 1]
        third = x[np.where(self.row_turn, self.row_segment_column,
                           self.row_segment_column + 2)]
        yaw = np.where(self.row_turn, own, third)
        base_x = np.where(self.row_turn, first, first + own * np.cos(third))
        base_y = np.where(self.row_turn, second, second + own * np.sin(third))
        return base_x, base_y, yaw

    def mounting(self, x):
        ox, oy, roll, pitch, image_yaw = x[:_MOUNTING_SIZE]
        return Mounting(lens_offset_x=ox, lens_offset_y=oy, lens_roll_deg=math.degrees(roll),
                        lens_pitch_deg=math.degrees(pitch),
                        image_yaw_deg=math.degrees(image_yaw))

    def residuals(self, x):
        """Return the whitened residuals, two per measurement, at the unknowns ``x``."""
        across = self.across(x)
        if self.full_whitening is not None:
            return self.full_whitening @ across.ravel()
        return np.einsum('mij,mj->mi', self.whitening, across).ravel()

    def correlate(self, observations, shared_pixel_cov):
        """
        Whiten all rows jointly: their own covariance plus what the camera model's error shares.

        ``shared_pixel_cov(frames, beacons)`` gives the (M, M, 2, 2) pixel covariance between
        the rows' beacon images; its diagonal blocks are in each row's own covariance already.
        """
        rows = len(self.frames)
        jacobian = np.asarray(observations.jacobian, dtype=float)[self.frames, self.beacons]
        jacobian = jacobian * self.scale[:, :, None]          # into the residual's components
        shared = np.einsum('iak,ijkl,jbl->ijab', jacobian,
                           shared_pixel_cov(self.frames, self.beacons), jacobian)
        shared[np.arange(rows), np.arange(rows)] = np.linalg.inv(
            np.swapaxes(self.whitening, 1, 2) @ self.whitening)
        covariance = shared.transpose(0, 2, 1, 3).reshape(2 * rows, 2 * rows)
        factor = np.linalg.cholesky(0.5 * (covariance + covariance.T))
        self.full_whitening = solve_triangular(factor, np.eye(2 * rows), lower=True)

    def across(self, x):
        """Return the measured rays' angles off the predicted ones (M, 2), rad."""
        mounting = self.mounting(x)
        base_x, base_y, yaw = self.base_poses(x)
        lens_x, lens_y, _ = mounting.lens_pose(base_x, base_y, yaw)
        target = self.positions[self.beacons]
        dx, dy = target[:, 0] - lens_x, target[:, 1] - lens_y
        dz = target[:, 2] - self.lens_height
        cos_yaw, sin_yaw = np.cos(yaw), np.sin(yaw)
        in_base = np.stack([cos_yaw * dx + sin_yaw * dy, -sin_yaw * dx + cos_yaw * dy, dz],
                           axis=-1)
        in_lens = in_base @ mounting.rotation()            # base_from_lens^T, row-wise
        in_lens /= np.linalg.norm(in_lens, axis=1, keepdims=True)
        return np.einsum('mij,mj->mi', self.basis, in_lens)

    def jacobian(self, x, step=1e-6):
        """
        Return the whitened residuals' Jacobian at ``x``, by central differences.

        Each row depends on one per-frame unknown, so all of those move at once; the few shared
        unknowns (mounting, segments) one at a time: 2 * (shared + 1) evaluations.
        """
        rows = len(self.frames)
        raw = np.zeros((2 * rows, self.size))
        shared = min(self.frame_column.values(), default=self.size)
        for column in range(shared):
            ahead, behind = x.copy(), x.copy()
            ahead[column] += step
            behind[column] -= step
            raw[:, column] = (self.across(ahead) - self.across(behind)).ravel() / (2 * step)
        ahead, behind = x.copy(), x.copy()
        ahead[shared:] += step
        behind[shared:] -= step
        change = (self.across(ahead) - self.across(behind)) / (2 * step)
        raw[np.arange(2 * rows), np.repeat(self.row_frame_column, 2)] = change.ravel()
        if self.full_whitening is not None:
            return self.full_whitening @ raw
        blocks = raw.reshape(rows, 2, self.size)
        return np.einsum('mij,mjk->mik', self.whitening, blocks).reshape(2 * rows, self.size)

    def sparsity(self):
        rows = len(self.frames)
        pattern = lil_matrix((2 * rows, self.size), dtype=int)
        for m in range(rows):
            columns = list(range(_MOUNTING_SIZE)) + [self.row_frame_column[m]]
            width = 2 if self.row_turn[m] else 3
            columns += list(range(self.row_segment_column[m],
                                  self.row_segment_column[m] + width))
            for r in (2 * m, 2 * m + 1):
                pattern[r, columns] = 1
        return pattern


def _least_squares(problem, start, **robust):
    if problem.full_whitening is None:
        jacobian = {'jac_sparsity': problem.sparsity()}
    else:           # jointly whitened rows depend on every unknown: a dense Jacobian
        jacobian = {'jac': problem.jacobian}
    return least_squares(problem.residuals, start, method='trf', x_scale='jac', xtol=1e-12,
                         ftol=1e-12, gtol=1e-10, max_nfev=200, **jacobian, **robust)


def fit_mounting(times, observations, positions, lens_height, config=FitConfig(),
                 shared_pixel_cov=None):
    """
    Estimate the Mounting from a drive: a MountingFit, or MountingFitError when it cannot.

    ``times`` (F,) s; ``observations``: BeaconObservations (F, N) of the bare lens (rays in the
    lens frame, base_link's axes for an ideal mounting); beacons at ``positions`` (N, 3) in map,
    the lens ``lens_height`` above the floor. ``shared_pixel_cov(frames, beacons)``, when given,
    is the (M, M, 2, 2) pixel covariance the camera model's error shares between beacon images
    (omni_localizer.calibration_error; the observations need their ``jacobian``): a misfit of
    the lens model is the same in every frame that images a beacon at that radius, so it does
    not average down over the drive, and the last fit weighs the rows with it jointly.
    """
    poses = naive_poses(observations, positions, lens_height)
    segments = find_segments(times, poses, config)
    turned = sum(s.extent for s in segments if s.kind == TURN)
    driven = sum(s.extent for s in segments if s.kind == LINE)
    if turned < config.min_turn_deg or driven < config.min_line_length:
        posed = int(np.all(np.isfinite(poses), axis=1).sum())
        raise MountingFitError(
            'the drive needs a turn in place of at least %g deg and a straight line of at least '
            '%g m under the beacons; found %.0f deg turning in place and %.2f m straight '
            '(%d of %d frames posed)'
            % (config.min_turn_deg, config.min_line_length, turned, driven, posed, len(poses)))
    problem = _Problem(segments, _measurement_rows(observations, config), positions,
                       lens_height)
    start = problem.initial(poses)
    # Plain least squares first: from the ideal-mounting start the residuals are hundreds of
    # sigmas, where a robust loss flattens every gradient and crawls. From there a robust fit
    # finds the outliers (a reflection taken for a beacon), which are dropped before the last,
    # plain fit that gives the estimate and its information matrix.
    solution = _least_squares(problem, start)
    solution = _least_squares(problem, solution.x, loss='soft_l1', f_scale=3.0)
    whitened = solution.fun.reshape(-1, 2)
    keep = np.all(np.abs(whitened) <= config.outlier_sigmas, axis=1)
    outliers = int((~keep).sum())
    problem.select(keep)
    if shared_pixel_cov is not None and observations.jacobian is not None:
        problem.correlate(observations, shared_pixel_cov)
    solution = _least_squares(problem, solution.x)
    jacobian = solution.jac.toarray() if hasattr(solution.jac, 'toarray') else solution.jac
    information = jacobian.T @ jacobian
    covariance = np.linalg.pinv(information)
    dof = max(solution.fun.size - problem.size, 1)
    chi2_per_dof = float(solution.fun @ solution.fun) / dof
    covariance *= max(1.0, chi2_per_dof)
    sigma = np.sqrt(np.maximum(np.diag(covariance)[:_MOUNTING_SIZE], 0.0))
    std = {'lens_offset_x': float(sigma[0]), 'lens_offset_y': float(sigma[1]),
           'lens_roll_deg': math.degrees(sigma[2]), 'lens_pitch_deg': math.degrees(sigma[3]),
           'image_yaw_deg': math.degrees(sigma[4])}
    mounting = problem.mounting(solution.x)
    mounting = Mounting(**dict(mounting.to_parameters(), image_yaw_deg=(
        (mounting.image_yaw_deg + 180.0) % 360.0 - 180.0)))
    across = problem.across(solution.x)      # the basis is orthonormal: angles off the rays
    rms = math.degrees(math.sqrt(np.mean(np.sum(across ** 2, axis=1)))) if len(across) else 0.0
    trajectory = np.full((len(poses), 3), np.nan)
    base_x, base_y, yaw = problem.base_poses(solution.x)
    trajectory[problem.frames] = np.stack([base_x, base_y, yaw], axis=-1)
    return MountingFit(mounting, std, segments, len(problem.frames), outliers, chi2_per_dof,
                       rms, poses, trajectory)
