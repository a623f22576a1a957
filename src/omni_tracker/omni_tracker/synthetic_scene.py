"""
Synthetic beacon sequences with exact truth, for tests and the tracker comparison.

Anti-aliased coloured disks/ellipses (analytic edge coverage) moving over a textured, slightly
coloured ceiling with white round fixtures, sensor noise, and optionally an occluder, a same-hue
decoy, fast motion or a lighting change. Independent of the scene simulator (omni_sim) so the
tracker can be tested on its own; the simulator's bags are used as well when they exist.
No rclpy here. Everything is seeded.
"""
from dataclasses import dataclass

import cv2
import numpy as np

BEACON_A_BGR = (40, 40, 220)
BEACON_B_BGR = (220, 90, 30)


@dataclass
class Blob:
    u: float
    v: float
    a: float                 # semi-axis along angle (px)
    b: float                 # semi-axis across (px)
    bgr: tuple
    angle: float = 0.0       # rad, image x toward image y


@dataclass
class SyntheticFrame:
    image: np.ndarray
    truth: dict              # name -> (u, v, visible_fraction); NaN u, v when not in view
    index: int
    stamp_ns: int


def textured_background(size, rng, base=150.0, fixtures=6):
    """Draw a mottled grey ceiling (faint chroma) with bright white round light fixtures."""
    low = rng.normal(0.0, 1.0, (size // 16, size // 16, 3)).astype(np.float32)
    texture = cv2.resize(low, (size, size), interpolation=cv2.INTER_CUBIC)
    grey = cv2.resize(rng.normal(0.0, 1.0, (size // 8, size // 8)).astype(np.float32),
                      (size, size), interpolation=cv2.INTER_CUBIC)
    image = base + 18.0 * grey[..., None] + 6.0 * texture
    for _ in range(fixtures):
        centre = rng.uniform(0.15 * size, 0.85 * size, 2)
        radius = rng.uniform(6, 14)
        draw_blob(image, Blob(centre[0], centre[1], radius, radius, (245, 245, 245)))
    return image


def coverage(shape_hw, blob, x0, y0):
    """Compute how much of each pixel (0..1) an ellipse covers, over a window at (x0, y0)."""
    h, w = shape_hw
    ys, xs = np.mgrid[y0:y0 + h, x0:x0 + w].astype(np.float32)
    c, s = np.cos(blob.angle), np.sin(blob.angle)
    dx, dy = xs - blob.u, ys - blob.v
    p = (c * dx + s * dy) / blob.a
    q = (-s * dx + c * dy) / blob.b
    rho = np.sqrt(p * p + q * q)
    # Signed distance to the rim in px, along the local radius: unit-width linear ramp.
    scale = np.where(rho > 1e-6,
                     np.sqrt((p * blob.a) ** 2 + (q * blob.b) ** 2) / np.maximum(rho, 1e-6),
                     blob.a)
    return np.clip((1.0 - rho) * scale + 0.5, 0.0, 1.0)


def blob_window(blob, shape):
    r = int(np.ceil(max(blob.a, blob.b))) + 2
    x0, y0 = max(int(blob.u) - r, 0), max(int(blob.v) - r, 0)
    x1, y1 = min(int(blob.u) + r + 2, shape[1]), min(int(blob.v) + r + 2, shape[0])
    return x0, y0, x1, y1


def draw_blob(image, blob, occluder=None):
    """Blend an anti-aliased blob into float image in place; returns (drawn area, full area)."""
    x0, y0, x1, y1 = blob_window(blob, image.shape)
    if x1 <= x0 or y1 <= y0:
        return 0.0, np.pi * blob.a * blob.b
    cov = coverage((y1 - y0, x1 - x0), blob, x0, y0)
    if occluder is not None:
        ox0, oy0, ox1, oy1 = occluder
        ys, xs = np.mgrid[y0:y1, x0:x1]
        cov = np.where((xs >= ox0) & (xs < ox1) & (ys >= oy0) & (ys < oy1), 0.0, cov)
    region = image[y0:y1, x0:x1]
    region[:] = region * (1.0 - cov[..., None]) + np.asarray(blob.bgr, np.float32) * cov[..., None]
    return float(cov.sum()), np.pi * blob.a * blob.b


@dataclass
class SequenceSpec:
    """What a synthetic run contains (see make_sequence for the named kinds)."""

    n_frames: int = 40
    size: int = 800
    seed: int = 0
    rate_hz: float = 10.0
    noise_sigma: float = 2.0
    speed_px: float = 3.0          # beacon pixel speed per frame
    occlusion: tuple = None        # (beacon name, first frame, last frame) fully hidden
    decoy: bool = False            # a same-hue disk passing near beacon A
    lighting_change: bool = False  # exposure ramps down 30 % mid-run
    rim: bool = False              # beacons near the image-circle rim, drawn as ellipses
    leave_image: bool = False      # beacon B drifts out of the image...
    leave_from: int = 0            # ...starting at this frame


NAMED_SEQUENCES = {
    'experiment': SequenceSpec(),
    'occlusion': SequenceSpec(n_frames=50, occlusion=('a', 15, 24)),
    'decoy': SequenceSpec(n_frames=50, decoy=True),
    'fast': SequenceSpec(n_frames=40, speed_px=14.0),
    'lighting': SequenceSpec(n_frames=40, lighting_change=True),
    'rim': SequenceSpec(n_frames=40, rim=True),
}


def make_sequence(spec_or_name, seed=None):
    """Yield SyntheticFrame objects for a SequenceSpec or one of NAMED_SEQUENCES."""
    spec = NAMED_SEQUENCES[spec_or_name] if isinstance(spec_or_name, str) else spec_or_name
    rng = np.random.default_rng(spec.seed if seed is None else seed)
    size = spec.size
    background = textured_background(size, rng)
    centre = np.array([size / 2.0, size / 2.0])
    phase = rng.uniform(0, 2 * np.pi)
    for k in range(spec.n_frames):
        image = background.copy()
        truth = {}
        blobs = {}
        # Beacons circle the centre on a wobbly path; B across from A.
        if spec.rim:
            orbit, ang_speed = 0.40 * size, spec.speed_px / (0.40 * size)
        else:
            orbit, ang_speed = 0.18 * size, spec.speed_px / (0.18 * size)
        theta = phase + ang_speed * k
        for name, bgr, offset, radius in (('a', BEACON_A_BGR, 0.0, 8.0),
                                          ('b', BEACON_B_BGR, np.pi * 0.8, 6.5)):
            t = theta + offset
            r_orbit = orbit + (0.0 if spec.rim else 10.0 * np.sin(0.13 * k + offset))
            if spec.leave_image and name == 'b':
                r_orbit = orbit + 12.0 * max(k - spec.leave_from, 0)
            pos = centre + r_orbit * np.array([np.cos(t), np.sin(t)])
            if spec.rim:
                # Near the rim of a fisheye image a sphere is squeezed radially.
                blob = Blob(pos[0], pos[1], radius * 0.55, radius * 1.15, bgr, angle=t)
            else:
                blob = Blob(pos[0], pos[1], radius, radius, bgr)
            blobs[name] = blob
        if spec.decoy:
            # Same hue as beacon A, slightly larger, sweeping past it at 25-40 px distance.
            a = blobs['a']
            off = 60.0 * np.cos(0.12 * k) + 30.0
            decoy = Blob(a.u + off, a.v - 25.0, 9.0, 9.0, BEACON_A_BGR)
            draw_blob(image, decoy)
        for name, blob in blobs.items():
            occluder = None
            if spec.occlusion and spec.occlusion[0] == name \
                    and spec.occlusion[1] <= k <= spec.occlusion[2]:
                occluder = (blob.u - 30, blob.v - 30, blob.u + 30, blob.v + 30)
            drawn, full = draw_blob(image, blob, occluder)
            inside = 0 <= blob.u < size and 0 <= blob.v < size
            visible = min(drawn / full, 1.0) if full > 0 else 0.0
            truth[name] = (blob.u, blob.v, visible) if inside else (np.nan, np.nan, 0.0)
            if occluder is not None:
                x0, y0, x1, y1 = (int(np.clip(c, 0, size)) for c in occluder)
                image[y0:y1, x0:x1] = (90.0, 95.0, 100.0)
        if spec.lighting_change and k >= spec.n_frames // 2:
            image *= max(0.7, 1.0 - 0.03 * (k - spec.n_frames // 2))
        image += rng.normal(0.0, spec.noise_sigma, image.shape).astype(np.float32)
        yield SyntheticFrame(image=np.clip(image + 0.5, 0, 255).astype(np.uint8), truth=truth,
                             index=k, stamp_ns=int(round(k * 1e9 / spec.rate_hz)))
