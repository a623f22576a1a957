"""Beacon detection: colour mask -> Circular Hough Transform -> identity by colour -> sub-pixel centre.

The paper binarised the image in an FPGA and ran a CHT on a DSP (§4.1); here the binarisation is
the union of the beacons' colour-membership masks and the CHT is cv2.HoughCircles. Each circle is
given the identity of the beacon colour that fills it best. Near the rim of the fisheye image a
sphere images as an ellipse that the CHT can miss, so every colour blob the CHT did not hit is a
candidate too (scored lower); either way the centre is the soft-membership centroid of the blob
(appearance.measure_centre), which is exact for ellipses as well. No rclpy here.
"""
from dataclasses import dataclass

import cv2
import numpy as np

from omni_tracker.appearance import measure_centre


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


@dataclass
class DetectorConfig:
    min_radius: float = 2.0
    max_radius: float = 30.0
    mask_threshold: float = 0.35     # membership above which a pixel is beacon-coloured
    hough_accumulator: float = 8.0   # cv2.HoughCircles param2: votes needed for a small circle
    hough_canny: float = 100.0       # cv2.HoughCircles param1 on the 0/255 mask
    min_score: float = 0.3
    blob_only_penalty: float = 0.8   # score factor for candidates without CHT support
    prior_sigma: float = 60.0        # px: how strongly a last-known position is preferred


class BeaconDetector:
    """Finds each configured beacon (appearance.BeaconAppearance) in a BGR frame."""

    def __init__(self, appearances, config=None):
        self.appearances = list(appearances)
        if not self.appearances:
            raise ValueError('at least one beacon appearance is needed')
        names = [a.name for a in self.appearances]
        if len(set(names)) != len(names):
            raise ValueError('beacon names must be unique, got %r' % names)
        self.config = config or DetectorConfig()
        if not 0 < self.config.min_radius < self.config.max_radius:
            raise ValueError('need 0 < min_radius < max_radius')

    def masks(self, bgr):
        """(K, H, W) float32 memberships, one per beacon, and the union mask (uint8 0/255)."""
        memberships = np.stack([a.membership(bgr) for a in self.appearances])
        union = (memberships.max(axis=0) > self.config.mask_threshold).astype(np.uint8) * 255
        return memberships, union

    def hough_circles(self, union_mask):
        cfg = self.config
        blurred = cv2.GaussianBlur(union_mask, (5, 5), 1.0)
        circles = cv2.HoughCircles(blurred, cv2.HOUGH_GRADIENT, dp=1,
                                   minDist=max(2.0 * cfg.min_radius, 4.0), param1=cfg.hough_canny,
                                   param2=cfg.hough_accumulator, minRadius=int(np.floor(cfg.min_radius)),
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
            if means[k] < cfg.mask_threshold:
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
            count, _, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
            for label in range(1, count):
                area = stats[label, cv2.CC_STAT_AREA]
                cu, cv = centroids[label]
                if not (min_area <= area <= max_area) or claimed[k][int(round(cv)), int(round(cu))]:
                    continue
                radius = np.sqrt(area / np.pi)
                det = self._refined(bgr, k, cu, cv, radius, hough=False)
                if det is not None:
                    found.append(det)
        return found

    def detect(self, bgr, priors=None, names=None):
        """Best detection per beacon name -> Detection (names without one are absent).

        ``priors`` maps a name to a last-known (u, v): candidates near it are preferred, which is
        how a lost tracker is re-acquired on its own beacon rather than on a same-hue decoy.
        """
        priors = priors or {}
        wanted = set(names) if names is not None else {a.name for a in self.appearances}
        best = {}
        for det in self.candidates(bgr):
            if det.name not in wanted or det.score < self.config.min_score:
                continue
            rank = det.score
            prior = priors.get(det.name)
            if prior is not None and np.all(np.isfinite(prior)):
                d2 = (det.u - prior[0]) ** 2 + (det.v - prior[1]) ** 2
                rank *= np.exp(-0.5 * d2 / self.config.prior_sigma ** 2)
            if det.name not in best or rank > best[det.name][0]:
                best[det.name] = (rank, det)
        return {name: det for name, (rank, det) in best.items()}

    def _refined(self, bgr, k, cu, cv, radius, hough):
        cfg = self.config
        appearance = self.appearances[k]
        m = measure_centre(bgr, appearance, cu, cv, search_radius=2.0 * radius + 4.0)
        if m is None or not (cfg.min_radius * 0.5 <= m.radius <= cfg.max_radius * 1.5):
            return None
        fill = min(m.area / (np.pi * m.axes[0] * m.axes[1]), 1.0) if m.axes[1] > 0 else 0.0
        score = float(np.clip(m.strength, 0.0, 1.0) * fill * (1.0 if hough else cfg.blob_only_penalty))
        return Detection(name=appearance.name, u=m.u, v=m.v, radius=m.radius, score=score,
                         covariance=m.covariance, radius_variance=0.25, hough=hough)


def _disk_pixels(cu, cv, radius, width, height):
    r = int(np.ceil(radius))
    ys, xs = np.mgrid[int(cv) - r:int(cv) + r + 1, int(cu) - r:int(cu) + r + 1]
    keep = ((xs - cu) ** 2 + (ys - cv) ** 2 <= radius ** 2) & (xs >= 0) & (ys >= 0) & (xs < width) & (ys < height)
    return ys[keep], xs[keep]


def _mark(mask, u, v, radius):
    ys, xs = _disk_pixels(u, v, radius, mask.shape[1], mask.shape[0])
    mask[ys, xs] = True
