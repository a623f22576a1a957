"""
Offline evaluation over a bag's ground truth, without DDS (no rclpy node).

``solve_ground_truth_pixels`` feeds the solver the simulator's exact beacon-centre projections
(/ground_truth/beacon_pixels), optionally with seeded pixel noise: it isolates the geometry (camera
model, beacon map, solver) from detection and tracking, so a regression there shows up on its own.
"""
from dataclasses import dataclass

import numpy as np

from omni_lab import evaluation


@dataclass
class OfflineEstimates:
    stamps: np.ndarray        # (M,) ns of the frames that got a pose
    poses: np.ndarray         # (M, 3) x, y, yaw
    covariances: np.ndarray   # (M, 3, 3)
    rejected: dict            # reason key -> count over frames without a pose


def solve_ground_truth_pixels(ground_truth, solver, camera_model, pixel_sigma=0.0, seed=0,
                              min_visible_fraction=0.2):
    """
    Solve every frame of /ground_truth/beacon_pixels.

    Beacons outside the field or less than ``min_visible_fraction`` visible count as not tracked.
    """
    from omni_localizer.pose_solver import REASON_KEYS
    pixels = ground_truth.beacon_pixels
    if pixels.ndim != 3 or pixels.shape[1] != solver.beacon_count:
        raise ValueError('the bag has %d beacons in %s, the beacon map has %d' % (
            pixels.shape[1] if pixels.ndim == 3 else 0, 'ground-truth pixels',
            solver.beacon_count))
    rng = np.random.default_rng(seed)
    uv = pixels[..., :2] + (rng.normal(0.0, pixel_sigma, pixels[..., :2].shape)
                            if pixel_sigma > 0 else 0.0)
    valid = np.all(np.isfinite(uv), axis=-1) & (pixels[..., 2] >= min_visible_fraction)
    sigma = max(pixel_sigma, 0.05)
    cov = np.broadcast_to(np.eye(2) * sigma ** 2, uv.shape[:2] + (2, 2))
    batch = solver.solve_pixels(camera_model, np.where(valid[..., None], uv, np.nan), cov, valid)
    keys, counts = np.unique(batch.reason[~batch.ok], return_counts=True)
    return OfflineEstimates(stamps=ground_truth.pixel_stamps[batch.ok],
                            poses=np.stack([batch.x, batch.y, batch.yaw], -1)[batch.ok],
                            covariances=batch.cov[batch.ok],
                            rejected={REASON_KEYS[int(k)]: int(c) for k, c in zip(keys, counts)})


# Share of a 3-DoF Gaussian inside its 99% region: the NEES bound an honest covariance meets.
NEES_REGION = 0.99
# A beacon counts as visible in a frame when this share of its disc is in view (simulator truth).
VISIBLE_FRACTION = 0.9
# Poses further off than this are integrity failures whatever their covariance says (m).
GROSS_ERROR_M = 0.10


def integrity_figures(ground_truth, estimates, visible_fraction=VISIBLE_FRACTION):
    """
    Availability, NEES coverage and gross errors of the estimates against the bag's truth.

    availability = posed frames among the frames whose beacons are all visible (at least
    ``visible_fraction`` of each disc in view), None when there is no such frame;
    nees_coverage = share of matched poses whose NEES e' P^-1 e (x, y, yaw) lies inside the 99%
    chi-square region of 3 DoF; poses_beacon_hidden = poses in frames where a beacon is not
    visible; gross_errors = poses more than GROSS_ERROR_M off.
    """
    from scipy.stats import chi2 as chi2_distribution
    out = {}
    stamps = np.asarray(estimates.stamps, dtype=np.int64)
    posed = set(stamps.tolist())
    pixels = ground_truth.beacon_pixels
    if pixels.ndim == 3 and len(pixels):
        visible = np.all(np.isfinite(pixels[..., 0]) & (pixels[..., 2] >= visible_fraction),
                         axis=1)
        both = ground_truth.pixel_stamps[visible].tolist()
        hidden = ground_truth.pixel_stamps[~visible].tolist()
        out['frames_all_beacons_visible'] = len(both)
        out['availability'] = (sum(1 for s in both if s in posed) / len(both)) if both else None
        out['poses_beacon_hidden'] = sum(1 for s in hidden if s in posed)
    est_index, truth_index = evaluation.match_by_stamp(stamps, ground_truth.truth_stamps)
    if len(est_index):
        error = np.asarray(estimates.poses)[est_index] - ground_truth.truth[truth_index]
        error[:, 2] = (error[:, 2] + np.pi) % (2 * np.pi) - np.pi
        cov = np.asarray(estimates.covariances)[est_index]
        with np.errstate(all='ignore'):
            nees = np.einsum('pi,pi->p', error, np.linalg.solve(cov, error[..., None])[..., 0])
        limit = chi2_distribution.ppf(NEES_REGION, 3)
        out['nees_coverage'] = float(np.mean(nees <= limit))
        out['nees_mean'] = float(np.nanmean(nees))
        out['gross_errors'] = int(np.sum(np.hypot(error[:, 0], error[:, 1]) > GROSS_ERROR_M))
    else:
        out.update(nees_coverage=None, nees_mean=None, gross_errors=0)
    return out


def evaluate(ground_truth, estimates, latencies_s=None):
    """Summarize all frames of the bag (see evaluation.summarize), plus the waypoint rows."""
    summary = evaluation.summarize(estimates.stamps, estimates.poses, ground_truth.truth_stamps,
                                   ground_truth.truth, frames=len(ground_truth.frame_stamps),
                                   latencies_s=latencies_s)
    summary['rejected'] = dict(estimates.rejected)
    summary.update(integrity_figures(ground_truth, estimates))
    if ground_truth.has_waypoints:
        actual, localized = evaluation.waypoint_rows(ground_truth.waypoint_stamps,
                                                     ground_truth.waypoints,
                                                     estimates.stamps, estimates.poses)
    else:
        actual = localized = np.zeros((0, 3))
    summary['waypoints'] = [{'actual': [float(v) for v in a],
                             'localized': [float(v) if np.isfinite(v) else None for v in b]}
                            for a, b in zip(actual, localized)]
    return summary, actual, localized
