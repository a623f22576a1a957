"""
Strip-crossing detection on the grid-box target image (paper §3, Fig. 2).

The rig's geometry is known (``targets.GRID_TARGET``), so every crossing has a known ray. We grow
the set of located crossings outward from the optical axis: predict the next ring of crossings
with a radial model fitted to those found so far, refine each prediction to the X-junction with
``cv2.cornerSubPix``, keep it only if it moved little and the neighbourhood really is an X (four
light/dark sign changes around it), refit, and go to the next ring. The model only guides the
search; the reported positions are image measurements.
"""
import math

import cv2
import numpy as np

from omni_calib.fisheye_model import MAX_INCIDENCE_RAD
from omni_calib.lens_centre import CalibrationInputError, estimate_image_circle, to_gray
from omni_calib.model_fit import fit_radial_params, project_radial
from omni_calib.targets import grid_target_points, incidence

STAGES_DEG = (20, 35, 50, 62, 72, 80, 86, 90, 93)


def x_junction_mask(gray, points, radius=3.5, n_samples=24, min_contrast=25.0):
    """Mark points whose surrounding ring alternates light/dark exactly four times (an X)."""
    angles = np.arange(n_samples) * 2 * np.pi / n_samples
    xs = (points[:, 0:1] + radius * np.cos(angles)).astype(np.float32)
    ys = (points[:, 1:2] + radius * np.sin(angles)).astype(np.float32)
    ring = cv2.remap(gray.astype(np.float32), xs, ys, cv2.INTER_LINEAR)
    centred = ring - ring.mean(axis=1, keepdims=True)
    signs = centred > 0
    changes = np.sum(signs != np.roll(signs, 1, axis=1), axis=1)
    contrast = ring.max(axis=1) - ring.min(axis=1)
    return (changes == 4) & (contrast > min_contrast)


def refine_junctions(gray, guesses, window=4):
    pts = np.ascontiguousarray(guesses, dtype=np.float32).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 60, 1e-4)
    refined = cv2.cornerSubPix(gray, pts.copy(), (window, window), (-1, -1), criteria)
    return refined.reshape(-1, 2).astype(float)


def detect_grid_points(image, rig=None, centre=None, max_shift_px=2.5, edge_margin_px=7.0,
                       window=4):
    """
    Locate the grid box's crossings.

    Returns a dict with 'image_points' (M,2), 'target_points' (M,3), 'ids' (M,) indices into
    ``targets.grid_target_points(rig)``, and 'circle' (cx, cy, R).
    """
    gray = to_gray(image)
    circle = estimate_image_circle(gray)
    centre = np.asarray(centre if centre is not None else circle[:2], dtype=float)
    circle_radius = circle[2]
    targets, _ = grid_target_points(rig)
    rays = targets / np.linalg.norm(targets, axis=1, keepdims=True)
    omega = incidence(rays)
    # Start from the equidistant lens that fills the measured image circle.
    params = [circle_radius / MAX_INCIDENCE_RAD, centre[0], centre[1]]
    found = np.zeros(len(targets), bool)
    located = np.full((len(targets), 2), np.nan)
    for limit in STAGES_DEG:
        candidates = np.nonzero((omega < math.radians(limit)) & ~found)[0]
        if len(candidates) == 0:
            continue
        predicted = project_radial(np.asarray(params, float), rays[candidates])
        radius = np.hypot(predicted[:, 0] - circle[0], predicted[:, 1] - circle[1])
        height, width = gray.shape[:2]
        margin = window + 2
        inside = ((radius < circle_radius - edge_margin_px)
                  & np.all(np.isfinite(predicted), axis=1)
                  & (predicted[:, 0] >= margin) & (predicted[:, 0] < width - margin)
                  & (predicted[:, 1] >= margin) & (predicted[:, 1] < height - margin))
        candidates, predicted = candidates[inside], predicted[inside]
        if len(candidates) == 0:
            continue
        refined = refine_junctions(gray, predicted, window)
        good = ((np.linalg.norm(refined - predicted, axis=1) < max_shift_px)
                & x_junction_mask(gray, refined))
        located[candidates[good]] = refined[good]
        found[candidates[good]] = True
        if found.sum() >= 12:
            # More radial terms only once the crossings reach far enough out to pin them down.
            n_k = 1 if limit <= 35 else (2 if limit <= 62 else 4)
            params, errors = fit_radial_params(located[found], rays[found],
                                               n_k=n_k, initial=params)
            # Drop crossings the smooth model cannot explain (a wrong junction).
            bad = np.nonzero(found)[0][errors > max(0.5, 5 * np.median(errors))]
            found[bad] = False
            located[bad] = np.nan
    if found.sum() < 30:
        raise CalibrationInputError('found only %d grid crossings; is this the grid-box target '
                                    'image?' % found.sum())
    ids = np.nonzero(found)[0]
    return {'image_points': located[ids], 'target_points': targets[ids], 'ids': ids,
            'circle': circle, 'guide_params': params}
