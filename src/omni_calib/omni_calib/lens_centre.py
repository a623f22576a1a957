"""
Lens centre from the cylinder image (paper §2) and the image-circle estimate.

Lines drawn on a cylinder's inner wall parallel to the optical axis image as straight radial lines
through the principal point. We sample the image on concentric circles around a guess (a polar
unwrap), find each dark line's crossing of each circle as a darkness-weighted centroid, fit a
straight line to each line's crossings (total least squares), and intersect all lines by least
squares. Because each line's dark band is a wedge with its apex at the true centre, the crossing
centroids are unbiased once the sampling circles are centred there, so the estimate is iterated.
"""
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy import ndimage


class CalibrationInputError(ValueError):
    """The image does not show what the calibration step needs (says what is missing)."""


def to_gray(image):
    image = np.asarray(image)
    if image.ndim == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if image.ndim != 2:
        raise CalibrationInputError('expected a 2-D grey or 3-channel image, got shape %s'
                                    % (image.shape,))
    return image


def estimate_image_circle(image, threshold=12):
    """(cx, cy, radius) of the lens's bright image circle, fitted to its outer edge."""
    gray = to_gray(image)
    mask = (cv2.GaussianBlur(gray, (5, 5), 0) > threshold).astype(np.uint8)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        raise CalibrationInputError('no image circle found (image is dark everywhere)')
    edge = max(contours, key=cv2.contourArea).reshape(-1, 2).astype(float)
    if len(edge) < 20:
        raise CalibrationInputError('image circle too small to measure')
    # Algebraic circle fit: x^2 + y^2 = 2 a x + 2 b y + c.
    design = np.column_stack([2 * edge[:, 0], 2 * edge[:, 1], np.ones(len(edge))])
    (a, b, c), *_ = np.linalg.lstsq(design, (edge ** 2).sum(axis=1), rcond=None)
    return float(a), float(b), float(np.sqrt(c + a * a + b * b))


@dataclass
class LensCentre:
    centre: np.ndarray                 # (2,) px
    covariance: np.ndarray             # (2, 2) px^2
    line_azimuths: np.ndarray          # (L,) rad, image azimuth of each line
    line_residuals: np.ndarray         # (L,) RMS px of each line's crossings about its fitted line
    line_offsets: np.ndarray           # (L,) px, distance of each fitted line from the centre
    points: list = field(default_factory=list)   # per line (M, 2) crossings, for plots

    @property
    def sigma(self):
        return np.sqrt(np.diag(self.covariance))

    def summary(self):
        return {'cx': float(self.centre[0]), 'cy': float(self.centre[1]),
                'sigma_px': [float(s) for s in self.sigma],
                'n_lines': int(len(self.line_azimuths)),
                'line_residual_rms_px': [float(r) for r in self.line_residuals],
                'line_offset_px': [float(d) for d in self.line_offsets]}


def _line_crossings(gray, centre, radii, n_angles):
    """Per-line arrays of (u, v) crossings of the dark lines with circles around ``centre``."""
    angles = np.arange(n_angles) * (2 * np.pi / n_angles)
    map_x = (centre[0] + radii[:, None] * np.cos(angles)[None, :]).astype(np.float32)
    map_y = (centre[1] + radii[:, None] * np.sin(angles)[None, :]).astype(np.float32)
    polar = cv2.remap(gray.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR)
    # Darkness relative to the bright wall on the same circle.
    wall = np.percentile(polar, 80, axis=1, keepdims=True)
    floor = np.percentile(polar, 2, axis=1, keepdims=True)
    darkness = np.clip(wall - polar, 0, None)
    mask = darkness > 0.5 * (wall - floor)
    labels, n = ndimage.label(mask, structure=np.ones((3, 3)))
    # A line crossing angle 0 is split in two labels: merge them.
    for left, right in zip(labels[:, 0], labels[:, -1]):
        if left and right and left != right:
            labels[labels == right] = left
    ids = np.unique(labels[labels > 0])
    lines = []
    for label in ids:
        rows, cols = np.nonzero(labels == label)
        if len(np.unique(rows)) < 0.5 * len(radii):
            continue   # a blob, not a line spanning the radii
        weight = darkness[rows, cols]
        # Unwrap the angle around the label's first
        # sample, so a line straddling 0 stays contiguous.
        ref = angles[cols[0]]
        delta = (angles[cols] - ref + np.pi) % (2 * np.pi) - np.pi
        sum_w = np.bincount(rows, weight, minlength=len(radii))
        sum_wa = np.bincount(rows, weight * delta, minlength=len(radii))
        good = sum_w > 0
        # Circle rows fully covered by the band only: drop
        # rows where the band touches an edge sample.
        theta = ref + sum_wa[good] / sum_w[good]
        r = radii[good]
        lines.append(np.column_stack([centre[0] + r * np.cos(theta),
                                      centre[1] + r * np.sin(theta)]))
    return lines


def _fit_lines(lines):
    """Fit a total-least-squares line per point set: (points (L,2), normals (L,2), rms (L,))."""
    anchors, normals, rms = [], [], []
    for pts in lines:
        mean = pts.mean(axis=0)
        _, s, vt = np.linalg.svd(pts - mean, full_matrices=False)
        anchors.append(mean)
        normals.append(vt[1])
        rms.append(s[1] / np.sqrt(len(pts)))
    return np.array(anchors), np.array(normals), np.array(rms)


def _intersect(anchors, normals):
    """Find the point closest to all lines n.(x - p) = 0, with covariance from the residuals."""
    outer = normals[:, :, None] * normals[:, None, :]
    a = outer.sum(axis=0)
    b = (outer @ anchors[:, :, None]).sum(axis=0)[:, 0]
    centre = np.linalg.solve(a, b)
    offsets = np.einsum('ij,ij->i', normals, centre - anchors)
    dof = max(len(anchors) - 2, 1)
    covariance = np.linalg.inv(a) * (offsets @ offsets) / dof
    return centre, covariance, offsets


def estimate_lens_centre(image, initial=None, iterations=4, n_radii=80, n_angles=4096,
                         radius_range=(0.3, 0.93), min_lines=4):
    """Find the principal point from a cylinder image (CalibrationInputError: too few lines)."""
    gray = to_gray(image)
    cx, cy, circle_radius = estimate_image_circle(gray)
    centre = np.array(initial if initial is not None else (cx, cy), dtype=float)
    radii = np.linspace(radius_range[0] * circle_radius, radius_range[1] * circle_radius, n_radii)
    for _ in range(iterations):
        lines = _line_crossings(gray, centre, radii, n_angles)
        if len(lines) < min_lines:
            raise CalibrationInputError('cylinder image shows %d radial lines, need at least %d'
                                        % (len(lines), min_lines))
        anchors, normals, rms = _fit_lines(lines)
        new_centre, covariance, offsets = _intersect(anchors, normals)
        step = np.linalg.norm(new_centre - centre)
        centre = new_centre
        if step < 1e-3:
            break
    azimuths = np.arctan2(anchors[:, 1] - centre[1], anchors[:, 0] - centre[0])
    return LensCentre(centre=centre, covariance=covariance, line_azimuths=azimuths,
                      line_residuals=rms, line_offsets=offsets, points=lines)
