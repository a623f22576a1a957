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


def evaluate(ground_truth, estimates, latencies_s=None):
    """Summarize all frames of the bag (see evaluation.summarize), plus the waypoint rows."""
    summary = evaluation.summarize(estimates.stamps, estimates.poses, ground_truth.truth_stamps,
                                   ground_truth.truth, frames=len(ground_truth.frame_stamps),
                                   latencies_s=latencies_s)
    summary['rejected'] = dict(estimates.rejected)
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
