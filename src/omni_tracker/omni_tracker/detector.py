"""
Beacon detection: colour mask -> Circular Hough Transform -> identity by colour -> sub-pixel fit.

The paper binarised the image in an FPGA and ran a CHT on a DSP (§4.1); here the binarisation is
the union of the beacons' colour-membership masks and the CHT is cv2.HoughCircles. Each circle is
given the identity of the beacon colour that fills it best. Near the rim of the fisheye image a
sphere images as an ellipse that the CHT can miss, so every colour blob the CHT did not hit is a
candidate too (scored lower); either way the centre is the soft-membership centroid of the blob
(appearance.measure_centre), which is exact for ellipses as well.

Choosing among candidates (several per colour when a same-hue decoy is in view) is a cost
minimisation: -2 log(score), plus (distance to the last known position / prior_sigma)^2 when
there is one, plus the squared normalised mismatch between the beacon spacing the candidates imply
and the map's (beacon_geometry.PairConsistency) when the detector knows the map. Both beacons
wanted: the best consistent (A, B) pair, over all pairs at once. One wanted while the other is
tracked: its candidates are checked against the other's current track ("anchor"). Candidates
beyond the geometric gate are never reported. No rclpy here.
"""
from dataclasses import dataclass

import cv2
import numpy as np

from omni_common.params import ParamSpec, defaults_from
from omni_tracker.appearance import MIN_RADIUS_PARAMETER, measure_centre

# The beacon_detector node declares these; DetectorConfig takes its defaults from them.
DETECTOR_PARAMETERS = [
    MIN_RADIUS_PARAMETER,
    ParamSpec('max_radius', 30.0, 'largest beacon image radius searched (px)', 2.0, 400.0),
    ParamSpec('mask_threshold', 0.35, 'colour membership above which a pixel is beacon-coloured',
              0.05, 0.95),
    ParamSpec('hough_accumulator', 8.0, 'cv2.HoughCircles accumulator threshold (param2)',
              1.0, 200.0),
    ParamSpec('hough_canny', 100.0, 'cv2.HoughCircles Canny high threshold (param1)',
              1.0, 500.0),
    ParamSpec('min_score', 0.3, 'lowest detection score published (0..1)', 0.0, 1.0),
    ParamSpec('prior_sigma', 60.0, 'px scale over which a last known position is preferred',
              1.0, 2000.0),
    ParamSpec('require_geometry', True, 'when every (A, B) pairing contradicts the map, detect '
              'neither (false: each its best candidate anyway)'),
]


@dataclass
class Detection:
    name: str
    u: float
    v: float
    radius: float
    score: float              # 0..1: colour strength x ellipse fill (x Hough support)
    covariance: np.ndarray    # 2x2 px^2
    radius_variance: float    # px^2
    hough: bool               # found by the CHT (False: colour blob only, e.g. a rim ellipse)
    geometry_error: float = float('nan')   # normalised spacing mismatch; NaN = not checked


@dataclass
@defaults_from(DETECTOR_PARAMETERS)
class DetectorConfig:
    min_radius: float
    max_radius: float
    mask_threshold: float
    hough_accumulator: float         # cv2.HoughCircles param2: votes needed for a small circle
    hough_canny: float               # cv2.HoughCircles param1 on the 0/255 mask
    min_score: float
    blob_only_penalty: float = 0.8   # score factor for candidates without CHT support
    prior_sigma: float
    require_geometry: bool


class BeaconDetector:
    """Finds each configured beacon (appearance.BeaconAppearance) in a BGR frame."""

    def __init__(self, appearances, config=None, geometry=None):
        self.appearances = list(appearances)
        if not self.appearances:
            raise ValueError('at least one beacon appearance is needed')
        names = [a.name for a in self.appearances]
        if len(set(names)) != len(names):
            raise ValueError('beacon names must be unique, got %r' % names)
        self.config = config or DetectorConfig()
        self.geometry = geometry          # beacon_geometry.PairConsistency or None
        # names whose candidates the last choose() rejected by geometry
        self.geometry_rejections = []
        self.full_frame_searches = 0      # 1 when the last detect() searched the whole frame
        if not 0 < self.config.min_radius < self.config.max_radius:
            raise ValueError('need 0 < min_radius < max_radius')

    def masks(self, bgr):
        """(K, H, W) float32 memberships, one per beacon, and the union mask (uint8 0/255)."""
        pixels = np.asarray(bgr, dtype=np.float32)     # converted once for every beacon
        memberships = np.stack([a.membership(pixels) for a in self.appearances])
        union = (memberships.max(axis=0) > self.config.mask_threshold).astype(np.uint8) * 255
        return memberships, union

    def hough_circles(self, union_mask):
        cfg = self.config
        blurred = cv2.GaussianBlur(union_mask, (5, 5), 1.0)
        circles = cv2.HoughCircles(blurred, cv2.HOUGH_GRADIENT, dp=1,
                                   minDist=max(2.0 * cfg.min_radius, 4.0), param1=cfg.hough_canny,
                                   param2=cfg.hough_accumulator,
                                   minRadius=int(np.floor(cfg.min_radius)),
                                   maxRadius=int(np.ceil(cfg.max_radius)))
        return np.zeros((0, 3)) if circles is None else circles.reshape(-1, 3).astype(float)

    def candidates(self, bgr):
        """All beacon candidates in the frame: list of Detection (several per name possible)."""
        cfg = self.config
        memberships, union = self.masks(bgr)
        circles = self.hough_circles(union)
        height, width = union.shape
        found = []
        claimed = [np.zeros((height, width), bool) for _ in self.appearances]
        # Identity of a circle: the beacon colour with the highest mean membership inside it.
        for cu, cv, cr in circles:
            ys, xs = _disk_pixels(cu, cv, max(cr * 0.7, 1.0), width, height)
            if xs.size == 0:
                continue
            means = memberships[:, ys, xs].mean(axis=1)
            k = int(np.argmax(means))
            # not beacon-coloured, or a blob already measured (the CHT often gives a blob two
            # near-identical circles)
            if means[k] < cfg.mask_threshold or claimed[k][_pixel(cv, height), _pixel(cu, width)]:
                continue
            det = self._refined(bgr, k, cu, cv, cr, hough=True)
            if det is not None:
                found.append(det)
                _mark(claimed[k], det.u, det.v, det.radius * 1.5 + 1)
        # Colour blobs the CHT missed (ellipses near the rim, partly hidden beacons).
        min_area = np.pi * cfg.min_radius ** 2 * 0.5
        max_area = np.pi * cfg.max_radius ** 2 * 2.0
        for k in range(len(self.appearances)):
            mask = (memberships[k] > cfg.mask_threshold).astype(np.uint8)
            # Grana's algorithm: the same labels and stats as the default, in 1.4 ms instead of
            # 4.7 on a full 800x800 frame (a full-frame search labels one mask per beacon)
            count, _, stats, centroids = cv2.connectedComponentsWithStatsWithAlgorithm(
                mask, 8, cv2.CV_32S, cv2.CCL_GRANA)
            for label in range(1, count):
                area = stats[label, cv2.CC_STAT_AREA]
                cu, cv = centroids[label]
                if not (min_area <= area <= max_area) \
                        or claimed[k][_pixel(cv, height), _pixel(cu, width)]:
                    continue
                radius = np.sqrt(area / np.pi)
                det = self._refined(bgr, k, cu, cv, radius, hough=False)
                if det is not None:
                    found.append(det)
        return found

    def detect(self, bgr, priors=None, names=None, anchors=None, gates=None):
        """
        Best detection per beacon name -> Detection (names without one are absent).

        ``priors`` maps a name to a last-known (u, v): candidates near it are preferred, which is
        how a lost tracker is re-acquired on its own beacon rather than on a same-hue decoy.
        ``anchors`` maps names of beacons tracked right now to their current (u, v): with the
        map known, a wanted beacon's candidates must be consistent with them. ``gates`` maps
        names to the pixel the robot's motion predicts (motion_prediction.Prediction): those
        beacons are searched within its gate first (their prior is the prediction); only the
        beacons not found there are searched in the full frame (and checked against the anchors).
        """
        wanted = set(names) if names is not None else {a.name for a in self.appearances}
        gates = {n: g for n, g in (gates or {}).items() if n in wanted}
        priors = dict(priors or {})
        priors.update({n: (g.u, g.v) for n, g in gates.items()})
        pool = []
        for name, gate in gates.items():
            pool += [d for d in self.candidates_near(bgr, gate) if d.name == name
                     and d.score >= self.config.min_score]
        rest = wanted - {d.name for d in pool}
        self.full_frame_searches = 0
        if rest:
            self.full_frame_searches = 1
            pool += [d for d in self.candidates(bgr) if d.name in rest
                     and d.score >= self.config.min_score]
        elif gates:
            # Every wanted beacon found where the map and a checked pose put it: that is the
            # geometry check. Another beacon's track extrapolated along its pixel velocity (the
            # anchor) is tens of px off in a fast turn and would veto the right candidate.
            anchors = {}
        return self.choose(pool, priors, anchors)

    def candidates_near(self, bgr, gate):
        """Candidates (Detection, full-image px) within ``gate.gate`` px of (gate.u, gate.v)."""
        height, width = bgr.shape[:2]
        reach = gate.gate + 2.0 * self.config.max_radius + 4.0
        x0, y0 = max(int(np.floor(gate.u - reach)), 0), max(int(np.floor(gate.v - reach)), 0)
        x1 = min(int(np.ceil(gate.u + reach)) + 1, width)
        y1 = min(int(np.ceil(gate.v + reach)) + 1, height)
        if x1 - x0 < 4 or y1 - y0 < 4:
            return []
        found = []
        for det in self.candidates(bgr[y0:y1, x0:x1]):
            det.u += x0
            det.v += y0
            if gate.contains(det.u, det.v):
                found.append(det)
        return found

    def choose(self, candidates, priors=None, anchors=None):
        """Choose the best candidate per name (cost: see the module doc): {name: Detection}."""
        priors = priors or {}
        geometry = self.geometry
        anchors = {n: a for n, a in (anchors or {}).items() if np.all(np.isfinite(a))}
        by_name = {}
        for det in candidates:
            by_name.setdefault(det.name, []).append(det)
        order = [a.name for a in self.appearances if a.name in by_name]
        self.geometry_rejections = []
        costs = {}
        for name in order:
            dets = by_name[name]
            cost = -2.0 * np.log(np.maximum([d.score for d in dets], 1e-12))
            prior = priors.get(name)
            if prior is not None and np.all(np.isfinite(prior)):
                d2 = np.array([(d.u - prior[0]) ** 2 + (d.v - prior[1]) ** 2 for d in dets])
                cost = cost + d2 / self.config.prior_sigma ** 2
            if geometry is not None and geometry.knows(name):
                # Consistency with every beacon tracked right now (not itself being re-detected).
                pixels = np.array([(d.u, d.v) for d in dets])
                checked = np.zeros(len(dets), bool)
                worst = np.zeros(len(dets))
                for other, (au, av) in anchors.items():
                    if other == name or other in by_name or not geometry.knows(other):
                        continue
                    err = geometry.normalised_errors(name, pixels, other, [(au, av)])[:, 0]
                    cost = cost + err ** 2
                    worst = np.maximum(worst, err)
                    checked[:] = True
                cost = np.where(checked & ~geometry.consistent(worst), np.inf, cost)
                if checked.any() and not np.isfinite(cost).any():
                    self.geometry_rejections.append(name)
                for d, c, e in zip(dets, checked, worst):
                    d.geometry_error = float(e) if c else float('nan')
            costs[name] = cost
        chosen = {}
        if geometry is not None:
            pairable = [n for n in order if geometry.knows(n)]
            if len(pairable) >= 2:
                first, second = pairable[:2]
                err = geometry.normalised_errors(
                    first, [(d.u, d.v) for d in by_name[first]],
                    second, [(d.u, d.v) for d in by_name[second]])
                total = costs[first][:, None] + costs[second][None, :] + err ** 2
                total = np.where(geometry.consistent(err), total, np.inf)
                if np.isfinite(total).any():
                    i, j = np.unravel_index(int(np.argmin(total)), total.shape)
                    for name, k in ((first, i), (second, j)):
                        chosen[name] = by_name[name][k]
                        chosen[name].geometry_error = float(err[i, j])
                elif self.config.require_geometry:
                    # Every pairing contradicts the map: at
                    # least one is a decoy, not knowable which.
                    costs[first] = costs[second] = np.full(1, np.inf)
                    self.geometry_rejections += [first, second]
        for name in order:
            if name in chosen or not np.isfinite(costs[name]).any():
                continue
            chosen[name] = by_name[name][int(np.argmin(costs[name]))]
        return chosen

    def _refined(self, bgr, k, cu, cv, radius, hough):
        cfg = self.config
        appearance = self.appearances[k]
        m = measure_centre(bgr, appearance, cu, cv, search_radius=2.0 * radius + 4.0)
        if m is None or not (cfg.min_radius * 0.5 <= m.radius <= cfg.max_radius * 1.5):
            return None
        fill = min(m.area / (np.pi * m.axes[0] * m.axes[1]), 1.0) if m.axes[1] > 0 else 0.0
        score = float(np.clip(m.strength, 0.0, 1.0) * fill
                      * (1.0 if hough else cfg.blob_only_penalty))
        return Detection(name=appearance.name, u=m.u, v=m.v, radius=m.radius, score=score,
                         covariance=m.covariance, radius_variance=0.25, hough=hough)


def _disk_pixels(cu, cv, radius, width, height):
    r = int(np.ceil(radius))
    ys, xs = np.mgrid[int(cv) - r:int(cv) + r + 1, int(cu) - r:int(cu) + r + 1]
    keep = (((xs - cu) ** 2 + (ys - cv) ** 2 <= radius ** 2) & (xs >= 0) & (ys >= 0)
            & (xs < width) & (ys < height))
    return ys[keep], xs[keep]


def _pixel(coordinate, size):
    """Return the pixel index nearest a coordinate, kept inside 0..size - 1."""
    return min(max(int(round(coordinate)), 0), size - 1)


def _mark(mask, u, v, radius):
    ys, xs = _disk_pixels(u, v, radius, mask.shape[1], mask.shape[0])
    mask[ys, xs] = True
