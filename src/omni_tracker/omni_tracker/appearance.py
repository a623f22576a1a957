"""
Beacon colour appearance: a soft per-pixel membership map and a sub-pixel centre measurement.

Membership is the projection of a pixel's chroma (BGR minus its grey level) onto the beacon's
chroma direction, normalised so the pure beacon colour scores 1 and any grey scores 0. A pixel
blending a fraction alpha of the beacon with a grey background scores alpha, so the anti-aliased
rim contributes in proportion to its coverage and the weighted centroid is sub-pixel accurate.
Chroma orthogonal to the beacon's (other hues) is subtracted, so a blue pixel never counts as red.
No rclpy here.
"""
import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from omni_common.params import ParamSpec


@dataclass(frozen=True)
class BeaconAppearance:
    """A beacon's identity and colour (BGR, 0..255)."""

    name: str
    bgr: tuple

    def __post_init__(self):
        bgr = np.asarray(self.bgr, dtype=float).ravel()
        if bgr.size != 3 or not np.all(np.isfinite(bgr)) or np.any(bgr < 0) or np.any(bgr > 255):
            raise ValueError('beacon %r colour must be three BGR values in 0..255, got %r'
                             % (self.name, self.bgr))
        chroma = bgr - bgr.mean()
        if np.linalg.norm(chroma) < 20.0:
            raise ValueError('beacon %r colour %r is too grey to be told apart by colour'
                             % (self.name, self.bgr))
        object.__setattr__(self, 'bgr', tuple(float(c) for c in bgr))

    @property
    def chroma(self):
        bgr = np.asarray(self.bgr, dtype=float)
        return bgr - bgr.mean()

    def membership(self, bgr_image, off_hue_penalty=1.0):
        """
        (H, W) float32 map: ~1 on the beacon colour, ~0 on greys and other hues.

        Brightness scales it (a shaded or under-exposed beacon scores < 1); callers gate relative
        to the local peak, so only the shape of the map matters, not its scale.
        """
        pixels = np.asarray(bgr_image, dtype=np.float32)
        # One pass of OpenCV over the pixels (numpy's chroma arithmetic took 4x as long). Three
        # output channels (the third unused) take OpenCV's vectorised 3x3 path: a full 800x800
        # frame in 1 ms instead of 3.7 with two (the same sums, rounded within float32's
        # precision differently).
        projected = cv2.transform(pixels.reshape(-1, 1, 3), _chroma_projection(self.bgr))
        along, across = projected[:, 0, 0], projected[:, 0, 1]
        weights = along - np.float32(off_hue_penalty) * np.abs(across)
        return weights.reshape(pixels.shape[:-1])


@functools.lru_cache(maxsize=64)
def _chroma_projection(bgr):
    """
    (3, 3) float32: a pixel's chroma along the beacon's, and across it, in beacon units; 0.

    Chroma (BGR minus its grey level) lives in the plane orthogonal to grey. The beacon's
    chroma direction d lies in it, so the part of a pixel's chroma off d is one number: its
    component along the unit vector orthogonal to both grey and d. d sums to zero, so
    p . d = chroma(p) . d: both rows apply to the pixel itself.
    """
    direction = np.asarray(bgr, dtype=float) - np.mean(bgr)
    norm2 = float(direction @ direction)
    off = np.cross(np.ones(3), direction)
    off /= np.linalg.norm(off)
    return np.array([direction / norm2, off / np.sqrt(norm2), np.zeros(3)], dtype=np.float32)


@dataclass
class CentreMeasurement:
    """Sub-pixel beacon measurement in full-image pixels."""

    u: float
    v: float
    radius: float        # equivalent-area radius (px)
    axes: tuple          # ellipse semi-axes (major, minor) from second moments (px)
    angle_deg: float     # major-axis angle, image x toward image y
    strength: float      # peak membership in the blob (brightness-relative)
    area: float          # soft area (sum of weights, px^2)
    covariance: np.ndarray  # 2x2 centre covariance estimate (px^2)


PEAK_PERCENTILE = 99.5


def high_percentile(values, percentile=PEAK_PERCENTILE):
    """
    Return ``float(np.percentile(values, percentile))`` (linear method) of a float32 array.

    The same value, computed as numpy does it (the two order statistics around the virtual
    index (n - 1) q, interpolated in float32 from the nearer one), without np.percentile's
    generic machinery, which cost more than the rest of a centre measurement.
    """
    flat = np.asarray(values, dtype=np.float32).ravel()
    virtual = (flat.size - 1) * (percentile / 100.0)
    below = int(np.floor(virtual))
    if below >= flat.size - 1:
        return float(flat.max())
    gamma = virtual - below
    ordered = np.partition(flat, (below, below + 1))
    low, high = ordered[below], ordered[below + 1]
    difference = high - low
    if gamma >= 0.5:
        return float(high - difference * (1 - gamma))
    return float(low + difference * gamma)


# Fewest fully covered pixels to fit the brightness plane over a blob (three unknowns).
MIN_INTERIOR_PIXELS = 8


def _interior_gain(weights, interior, dx, dy, peak):
    """
    Return the blob's brightness (a plane over the window) and the weight noise relative to it.

    Membership scales with brightness, and vignetting makes a blob brighter on its side nearer
    the image centre: weights taken relative to one peak pull the centroid inwards (0.014 px on
    the integrity bags' lens). Over the fully covered interior pixels the membership is the
    brightness plus image noise, so a least-squares plane there is the gain to divide out, and
    the scatter about it is the per-pixel weight noise. A blob too small for a plane gets the
    peak and a noise from its interior's spread, or 0.1 of the peak without an interior.
    ``dx`` (a row) and ``dy`` (a column) are the window's pixel coordinates from the guess.
    """
    rows, columns = np.nonzero(interior)
    values = weights[rows, columns].astype(np.float64)
    if values.size < MIN_INTERIOR_PIXELS:
        sigma = float(np.std(values)) / peak if values.size > 3 else 0.1
        return peak, sigma
    design = np.stack([np.ones(values.size), dx[0, columns], dy[rows, 0]])
    try:
        # the normal equations of three unknowns: lstsq's machinery cost more than the fit
        coef = np.linalg.solve(design @ design.T, design @ values)
    except np.linalg.LinAlgError:      # the interior on one line: no plane
        coef = np.zeros(3)
    if not coef[0] > 0.5 * peak:
        return peak, float(np.std(values)) / peak
    residual = values - coef @ design
    sigma = float(np.sqrt((residual @ residual) / (values.size - 3))) / coef[0]
    gain = coef[0] + coef[1] * dx + coef[2] * dy
    return np.maximum(gain, 0.5 * coef[0]).astype(np.float32), sigma


def measure_centre(bgr_image, appearance, u, v, search_radius, gate_fraction=0.5, min_area=3.0,
                   min_strength=0.25, _grow=2):
    """
    Soft-membership centroid of the beacon-coloured blob nearest (u, v), within a window.

    The window is a square of half-size ``search_radius`` around (u, v). Pixels whose membership
    exceeds ``gate_fraction`` of the blob's peak form the blob core; the core's connected
    component nearest (u, v) is kept (so a same-hue object elsewhere in the window does not pull
    the centroid), grown by one pixel to take in the anti-aliased rim, and its pixels' membership
    weights the centroid. Returns a CentreMeasurement or None when no blob is there.
    """
    image = np.asarray(bgr_image)
    height, width = image.shape[:2]
    if not (np.isfinite(u) and np.isfinite(v) and np.isfinite(search_radius)):
        return None
    half = int(np.ceil(max(search_radius, 2.0)))
    x0, x1 = int(np.floor(u)) - half, int(np.floor(u)) + half + 2
    y0, y1 = int(np.floor(v)) - half, int(np.floor(v)) + half + 2
    x0c, y0c, x1c, y1c = max(x0, 0), max(y0, 0), min(x1, width), min(y1, height)
    if x1c - x0c < 2 or y1c - y0c < 2:
        return None
    weights = appearance.membership(image[y0c:y1c, x0c:x1c])
    peak = high_percentile(weights) if weights.size > 200 else float(weights.max())
    if peak < min_strength:
        return None
    core = (weights > gate_fraction * peak).astype(np.uint8)
    count, labels = cv2.connectedComponents(core, connectivity=8)
    if count < 2:
        return None
    # Component nearest the guess: smallest distance from any of its pixels to (u, v).
    ys, xs = np.nonzero(labels)
    dist2 = (xs + x0c - u) ** 2 + (ys + y0c - v) ** 2
    nearest = int(np.argmin(dist2))        # the first of the nearest, in row-major order
    chosen = labels[ys[nearest], xs[nearest]]
    blob = (labels == chosen).astype(np.uint8)
    touches = ((blob[0].any() and y0c == y0) or (blob[-1].any() and y1c == y1)
               or (blob[:, 0].any() and x0c == x0) or (blob[:, -1].any() and x1c == x1))
    if touches and _grow > 0:
        # The window cut the blob (a guess too small, e.g. for a rim ellipse): look wider.
        return measure_centre(image, appearance, u, v, search_radius * 1.6, gate_fraction,
                              min_area, min_strength, _grow - 1)
    # Fully covered pixels: the blob's core eroded by its anti-aliased rim.
    interior = cv2.erode(blob, _SQUARE_3X3)
    blob = cv2.dilate(blob, _SQUARE_3X3)
    dx = (np.arange(x0c, x1c) - u)[None, :]
    dy = (np.arange(y0c, y1c) - v)[:, None]
    gain, sigma_w = _interior_gain(weights, interior, dx, dy, peak)
    w = np.where(blob > 0, np.clip(weights / gain, 0.0, 1.0), 0.0)
    # the weighted centroid and second moments, and the blob's, in one pass of OpenCV each
    # (window coordinates; a dozen numpy reductions over the window took longer)
    weighted = cv2.moments(np.ascontiguousarray(w, dtype=np.float64))
    area = weighted['m00']
    if area < min_area:
        return None
    cu_window, cv_window = weighted['m10'] / area, weighted['m01'] / area
    cxx, cxy, cyy = weighted['mu20'] / area, weighted['mu11'] / area, weighted['mu02'] / area
    # eigenvalues of the 2x2 second-moment matrix, major first
    half_sum, half_difference = 0.5 * (cxx + cyy), 0.5 * (cxx - cyy)
    spread = math.hypot(half_difference, cxy)
    major, minor = max(half_sum + spread, 1e-6), max(half_sum - spread, 1e-6)
    # A uniform ellipse with semi-axis a has second moment a^2 / 4 along that axis.
    axes = (2.0 * math.sqrt(major), 2.0 * math.sqrt(minor))
    angle = math.degrees(0.5 * math.atan2(2.0 * cxy, cxx - cyy))
    # Centroid noise: every pixel of the blob carries the weight noise sigma_w (image noise,
    # measured on the interior), moving the centroid by sigma_w * (x - c) / area. The blob's
    # sum of (x - c)^2 is its own spread about its centroid plus its count times the offset.
    covered = cv2.moments(blob, binaryImage=True)
    count = covered['m00']
    spread_u = covered['mu20'] + count * (covered['m10'] / count - cu_window) ** 2
    spread_v = covered['mu02'] + count * (covered['m01'] / count - cv_window) ** 2
    var_u = max(sigma_w ** 2 * spread_u / area ** 2, 1e-8)
    var_v = max(sigma_w ** 2 * spread_v / area ** 2, 1e-8)
    return CentreMeasurement(u=x0c + cu_window, v=y0c + cv_window,
                             radius=math.sqrt(area / math.pi), axes=axes, angle_deg=angle,
                             strength=peak, area=area,
                             covariance=np.array([[var_u, 0.0], [0.0, var_v]]))


_SQUARE_3X3 = np.ones((3, 3), np.uint8)


# Declared by the detector (smallest radius searched) and the trackers (no start on less).
MIN_RADIUS_PARAMETER = ParamSpec(
    'min_radius', 2.0, 'smallest beacon image radius: the detector searches no smaller circles '
    'and a tracker starts on no smaller colour blob (px)', 1.0, 100.0)


def lacks_beacon_evidence(bgr_image, appearance, u, v, radius, min_radius):
    """
    Return why there is no beacon at (u, v, radius) in the image, or '' when there is one.

    The evidence is the beacon's colour blob measured there (measure_centre): it must exist
    and be at least ``min_radius`` px in radius. Noise gives colour specks of about 1 px.
    """
    measured = measure_centre(bgr_image, appearance, u, v, search_radius=2.0 * radius + 4.0)
    if measured is None:
        return 'no %s-coloured blob at (%.1f, %.1f)' % (appearance.name, u, v)
    if measured.radius < min_radius:
        return ('the %s-coloured blob at (%.1f, %.1f) has radius %.2f px, less than min_radius '
                '%.2f px' % (appearance.name, measured.u, measured.v, measured.radius,
                             min_radius))
    return ''
