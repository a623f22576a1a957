"""
Geometry of the calibration targets, shared by the simulator's renderer and the detectors.

- Grid box (the paper's Fig. 2 strip target generalised to 185 degrees): a square box around the
  lens, a ceiling plus four walls reaching below the lens, carrying alternating strips in two
  directions (a checker pattern). The strip-edge crossings strictly inside each face are the
  calibration points. Coordinates are in the camera optical frame (z up the optical axis), metres.
- Checkerboard: inner corners on the board plane, row-major like OpenCV.
- Undistorted reference: the ideal equidistant image ``centre + f * omega * (cos phi, sin phi)``,
  finite over the whole field (a pinhole reference is not, past 90 degrees).
"""
import math

import numpy as np

# Half-width of the square box, ceiling height above the lens, lower edge of the walls (below the
# lens, negative), strip (checker square) size, and the height of one wall strip edge: 1 cm below
# the lens, so the lowest crossings sit just past 90 degrees incidence; metres.
GRID_TARGET = dict(half_width=0.5, ceiling=0.5, floor=-0.2, square=0.05, wall_origin=-0.01)


def grid_target_points(rig=None):
    """Return the box's (N, 3) strip crossings (optical frame), (N,) face ids, 0 = ceiling."""
    rig = dict(GRID_TARGET, **(rig or {}))
    w, s = float(rig['half_width']), float(rig['square'])
    n = int(round(w / s))
    inner = np.arange(-n + 1, n) * s                       # strictly inside (-w, w)
    a, b = np.meshgrid(inner, inner)
    ceiling = np.stack([a.ravel(), b.ravel(), np.full(a.size, float(rig['ceiling']))], axis=-1)
    z0 = float(rig['wall_origin'])
    heights = (z0
               + np.arange(math.floor((rig['floor'] - z0) / s),
                           math.ceil((rig['ceiling'] - z0) / s) + 1) * s)
    # Crossings half a strip clear of the wall's edges only.
    heights = heights[(heights > rig['floor'] + s / 2) & (heights < rig['ceiling'] - s / 2)]
    t, h = np.meshgrid(inner, heights)
    t, h = t.ravel(), h.ravel()
    walls = [np.stack([np.full(t.size, w), t, h], -1), np.stack([np.full(t.size, -w), t, h], -1),
             np.stack([t, np.full(t.size, w), h], -1), np.stack([t, np.full(t.size, -w), h], -1)]
    points = np.concatenate([ceiling] + walls)
    faces = np.concatenate([np.zeros(len(ceiling), int)]
                           + [np.full(t.size, i + 1) for i in range(4)])
    return points, faces


def board_object_points(board, square):
    """(cols*rows, 3) inner-corner positions on the board plane (z = 0), row-major like OpenCV."""
    cols, rows = board
    i, j = np.meshgrid(np.arange(cols), np.arange(rows))
    return np.stack([i.ravel() * square, j.ravel() * square, np.zeros(cols * rows)],
                    -1).astype(float)


def incidence(rays):
    rays = np.asarray(rays, dtype=float)
    return np.arctan2(np.hypot(rays[..., 0], rays[..., 1]), rays[..., 2])


def ideal_equidistant(rays, f_ideal, centre):
    """Map rays (any length) to undistorted coordinates: centre + f * omega * (cos, sin) phi."""
    rays = np.asarray(rays, dtype=float)
    rho = np.hypot(rays[..., 0], rays[..., 1])
    omega = np.arctan2(rho, rays[..., 2])
    safe = np.where(rho > 0, rho, 1.0)
    return np.stack([centre[0] + f_ideal * omega * np.where(rho > 0, rays[..., 0] / safe, 0),
                     centre[1]
                     + f_ideal * omega * np.where(rho > 0, rays[..., 1] / safe, 0)], axis=-1)


def rays_from_ideal(ideal, f_ideal, centre):
    """Inverse of ideal_equidistant: (N, 2) undistorted px -> (N, 3) unit rays."""
    ideal = np.asarray(ideal, dtype=float)
    du, dv = ideal[..., 0] - centre[0], ideal[..., 1] - centre[1]
    radius = np.hypot(du, dv)
    omega = radius / f_ideal
    safe = np.where(radius > 0, radius, 1.0)
    s = np.sin(omega)
    return np.stack([s * np.where(radius > 0, du / safe, 0),
                     s * np.where(radius > 0, dv / safe, 0),
                     np.cos(omega)], axis=-1)
