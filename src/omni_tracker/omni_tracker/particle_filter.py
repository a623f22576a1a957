"""
Colour-histogram particle filter for one beacon (paper §4.2, Nummiaro et al. 2003).

State per particle: (u, v, du, dv, scale) in px, px/s and a factor on the initial radius.
Motion: constant velocity with white acceleration noise, plus small position and log-scale
diffusion. Observation: HSV histogram (H x S bins for chromatic pixels, V bins for the greys, one
bin for "outside the image") of a disk of radius scale * r0 around the particle, kernel-weighted
(Epanechnikov); the likelihood is exp(-d^2 / 2 sigma^2) with d^2 the Bhattacharyya distance to
the reference histogram, plus a term that penalises a surrounding ring that looks like the
reference too (which is what makes the scale observable: a disk that is too small still looks
pure). Reference adapts during stable tracking: q <- (1 - alpha) q + alpha p(estimate).
Systematic resampling when the effective sample size falls below N/2.

All particles' histograms (disks and rings) come from one gather + one bincount over
precomputed sample offsets, with only the pixels the samples cover converted to bins; there is
no Python loop over particles or pixels. No rclpy here.
"""
from dataclasses import dataclass

import cv2
import numpy as np

from omni_common.params import ParamSpec, defaults_from

# The beacon_tracker node declares these; ParticleFilterConfig takes its defaults from them.
PARTICLE_FILTER_PARAMETERS = [
    ParamSpec('n_particles', 500, 'number of particles', 10, 100000),
    ParamSpec('sigma_position', 1.0, 'position diffusion per frame (px)', 0.0, 100.0),
    ParamSpec('sigma_acceleration', 500.0,
              'white acceleration of the constant-velocity model (px/s^2)', 0.0, 1.0e5),
    ParamSpec('sigma_scale', 0.03, 'log-scale diffusion per frame', 0.0, 1.0),
    ParamSpec('max_speed', 600.0, 'largest beacon image speed (px/s)', 1.0, 1.0e5),
    ParamSpec('likelihood_sigma', 0.12, 'likelihood width on the Bhattacharyya distance',
              0.01, 2.0),
    ParamSpec('ring_weight', 0.5, 'weight of the surrounding-ring term in the likelihood',
              0.0, 5.0),
    ParamSpec('adapt_rate', 0.1, 'reference histogram update rate alpha (Nummiaro)', 0.0, 1.0),
    ParamSpec('adapt_threshold', 0.8,
              'update the reference only above this Bhattacharyya coefficient', 0.0, 1.0),
]


@dataclass
@defaults_from(PARTICLE_FILTER_PARAMETERS)
class ParticleFilterConfig:
    n_particles: int
    sigma_position: float
    sigma_acceleration: float
    sigma_scale: float
    min_scale: float = 0.5
    max_scale: float = 2.0
    max_speed: float                   # velocities are clipped to this
    likelihood_sigma: float
    ring_weight: float                 # the "ring must not look like the beacon" term
    hue_bins: int = 8
    saturation_bins: int = 8
    value_bins: int = 4
    min_saturation: int = 50           # 0..255: greyer pixels go to the value bins
    min_value: int = 40                # 0..255: darker pixels go to the value bins
    adapt_rate: float
    adapt_threshold: float
    resample_fraction: float = 0.5     # resample when ESS < fraction * N
    init_sigma_position: float = 1.0   # px
    init_sigma_velocity: float = 20.0  # px/s
    init_sigma_scale: float = 0.05

    def validate(self):
        if self.n_particles < 10:
            raise ValueError('n_particles must be at least 10')
        for name in ('sigma_position', 'sigma_acceleration', 'sigma_scale', 'likelihood_sigma',
                     'init_sigma_position', 'init_sigma_velocity', 'init_sigma_scale'):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError('%s must be a finite non-negative number, got %r' % (name, value))
        if self.likelihood_sigma <= 0:
            raise ValueError('likelihood_sigma must be positive')
        if not 0 < self.min_scale < 1 < self.max_scale:
            raise ValueError('need 0 < min_scale < 1 < max_scale')
        if not 0 <= self.adapt_rate <= 1 or not 0 < self.resample_fraction <= 1:
            raise ValueError('adapt_rate must be in [0, 1] and resample_fraction in (0, 1]')
        return self


def _disk_offsets(ring_radii, ring_counts):
    pts = []
    for radius, count in zip(ring_radii, ring_counts):
        angles = np.arange(count) * (2 * np.pi / count) + (0.5 * np.pi / count if count > 1 else 0)
        pts.append(np.stack([radius * np.cos(angles), radius * np.sin(angles)], axis=1))
    return np.concatenate(pts)


# Sample points on the unit disk (kernel region) and on the surrounding ring, in radii.
DISK_OFFSETS = _disk_offsets([0.0, 0.22, 0.44, 0.64, 0.82, 0.96], [1, 6, 12, 16, 22, 26])
DISK_KERNEL = 1.0 - np.sum(DISK_OFFSETS ** 2, axis=1)           # Epanechnikov
RING_OFFSETS = _disk_offsets([1.35, 1.6], [24, 28])
# every sample of a region: its disk's, then its ring's, with their histogram weights
SAMPLE_OFFSETS = np.concatenate([DISK_OFFSETS, RING_OFFSETS])
SAMPLE_X = np.ascontiguousarray(SAMPLE_OFFSETS[:, 0], dtype=np.float32)
SAMPLE_Y = np.ascontiguousarray(SAMPLE_OFFSETS[:, 1], dtype=np.float32)
SAMPLE_WEIGHTS = np.concatenate([DISK_KERNEL, np.ones(len(RING_OFFSETS))])
DISK_KERNEL_SUM = DISK_KERNEL.sum()


@dataclass
class FilterEstimate:
    state: np.ndarray        # (5,) u, v, du, dv, scale
    covariance: np.ndarray   # (5, 5) weighted particle covariance
    radius: float            # scale * r0 (px)
    rho: float               # Bhattacharyya coefficient of the estimate's disk vs reference, 0..1
    ess: float               # effective sample size before any resampling
    resampled: bool


class HsvHistogram:
    """Maps BGR pixels to histogram bin indices; the last bin (index n_bins - 1) is 'outside'."""

    def __init__(self, config):
        self.hue_bins, self.sat_bins = config.hue_bins, config.saturation_bins
        self.val_bins = config.value_bins
        self.min_saturation, self.min_value = config.min_saturation, config.min_value
        self.chromatic_bins = self.hue_bins * self.sat_bins
        self.n_bins = self.chromatic_bins + self.val_bins + 1
        self.outside_bin = self.n_bins - 1
        self._slots, self._weights = {}, {}    # per region count: cached sample layout

    def bin_image(self, bgr):
        hsv = cv2.cvtColor(np.ascontiguousarray(bgr), cv2.COLOR_BGR2HSV)
        h = hsv[..., 0].astype(np.int32) * self.hue_bins // 180
        s = hsv[..., 1].astype(np.int32) * self.sat_bins // 256
        v = hsv[..., 2].astype(np.int32) * self.val_bins // 256
        chromatic = (hsv[..., 1] >= self.min_saturation) & (hsv[..., 2] >= self.min_value)
        return np.where(chromatic, h * self.sat_bins + s, self.chromatic_bins + v).astype(np.int32)

    def region_histograms(self, bgr, centres, radii):
        """
        Disk and ring histograms (each (P, n_bins), normalised, kernel-weighted) of P regions.

        ``centres`` (P, 2) and ``radii`` (P,) in full-image px. One gather and one bincount for
        all of them: the sample points (DISK_OFFSETS then RING_OFFSETS, scaled by each radius)
        are rounded to pixels, only the pixels they cover are converted to bins (a bin image
        of their bounding box, the part off the image in the 'outside' bin), and each sample
        adds its weight (DISK_KERNEL; 1 on the ring) to its region's histogram, in sample
        order, so each bin sums the same terms in the same order as a histogram per region.
        The samples are laid out sample-major, (S, P): consecutive additions then go to
        different regions' bins instead of waiting on each other in one (twice as fast).
        """
        count = centres.shape[0]
        height, width = bgr.shape[:2]
        radii = np.ascontiguousarray(radii, dtype=float)
        # samples off the image land one pixel beyond its border: all of them 'outside'
        xs, x0, x1 = self._sample_pixels(centres[:, 0], radii, SAMPLE_X, width)
        ys, y0, y1 = self._sample_pixels(centres[:, 1], radii, SAMPLE_Y, height)
        bins = np.full((y1 - y0, x1 - x0), self.outside_bin, np.intp)
        ix0, iy0, ix1, iy1 = max(x0, 0), max(y0, 0), min(x1, width), min(y1, height)
        if ix1 > ix0 and iy1 > iy0:
            bins[iy0 - y0:iy1 - y0, ix0 - x0:ix1 - x0] = self.bin_image(bgr[iy0:iy1, ix0:ix1])
        # each sample's index into the box, still in floats (whole numbers, exact below 2^24
        # in float32): one cast
        if (x1 - x0) * (y1 - y0) >= 1 << 24:
            ys = ys.astype(np.float64)
        ys *= x1 - x0
        ys += xs
        ys -= y0 * (x1 - x0) + x0
        flat = bins.ravel()[ys.astype(np.intp)]
        flat += self._sample_slots(count)
        hist = np.bincount(flat.ravel(), weights=self._sample_weights(count),
                           minlength=count * 2 * self.n_bins).reshape(count, 2, self.n_bins)
        return hist[:, 0] / DISK_KERNEL_SUM, hist[:, 1] / len(RING_OFFSETS)

    @staticmethod
    def _sample_pixels(centres, radii, offsets, size):
        """
        (S, P) the samples' pixel coordinates along one axis, as whole float32s in -1..size.

        With the range they span (first, last + 1), found from each region's extreme offsets:
        rounding c + r * o is monotonic in o, so the extremes of the samples are those of the
        extreme offsets, and the clip is needed only when they leave -1..size.
        """
        # float32: half the memory traffic of float64; whole pixels to 2^24 are exact in it,
        # and a sample 6e-5 px (float32's step at 800 px) from a pixel's edge may round to
        # either side (there, either pixel is as right)
        centres = np.ascontiguousarray(centres, dtype=np.float32)
        radii = radii.astype(np.float32)
        extremes = np.rint(np.multiply.outer(offsets[[offsets.argmin(), offsets.argmax()]],
                                             radii) + centres)
        first, last = float(extremes.min()), float(extremes.max())
        pixels = np.multiply.outer(offsets, radii)
        pixels += centres
        np.rint(pixels, out=pixels)
        if first < -1 or last > size:
            np.clip(pixels, -1, size, out=pixels)
            first, last = min(max(first, -1), size), min(max(last, -1), size)
        return pixels, int(first), int(last) + 1

    def _sample_slots(self, count):
        # (S, P): where each sample's bin goes in the flat (P, 2, n_bins) histograms
        slots = self._slots.get(count)
        if slots is None:
            per_sample = np.where(np.arange(len(SAMPLE_OFFSETS)) < len(DISK_OFFSETS), 0,
                                  self.n_bins)
            slots = (per_sample[:, None] + np.arange(count) * (2 * self.n_bins)).astype(np.intp)
            self._slots[count] = slots
        return slots

    def _sample_weights(self, count):
        weights = self._weights.get(count)
        if weights is None:
            weights = np.repeat(SAMPLE_WEIGHTS, count)
            self._weights[count] = weights
        return weights


class ColourParticleFilter:
    """One beacon's particle filter. Call initialise() once, then step() per frame."""

    def __init__(self, config=None, seed=0):
        self.config = (config or ParticleFilterConfig()).validate()
        self.rng = np.random.default_rng(seed)
        self.histogram = HsvHistogram(self.config)
        self.particles = None
        self.weights = None
        self.reference = None
        self.base_radius = None

    @property
    def initialised(self):
        return self.particles is not None

    def initialise(self, bgr, u, v, radius, velocity=(0.0, 0.0)):
        """Spread particles around a detection and take the reference histogram there."""
        if not (np.isfinite(u) and np.isfinite(v) and np.isfinite(radius) and radius > 0):
            raise ValueError('initialisation needs a finite centre and a positive radius')
        self.base_radius = float(radius)
        self.restart_at(u, v, velocity)
        self.reference = self.region_histograms(bgr, np.array([[u, v]]), np.array([radius]))[0][0]

    def restart_at(self, u, v, velocity, scale=1.0):
        """Spread the particles afresh around (u, v) at ``velocity`` (px/s), equal weights."""
        cfg = self.config
        n = cfg.n_particles
        p = np.empty((n, 5))
        p[:, 0] = u + cfg.init_sigma_position * self.rng.standard_normal(n)
        p[:, 1] = v + cfg.init_sigma_position * self.rng.standard_normal(n)
        p[:, 2] = velocity[0] + cfg.init_sigma_velocity * self.rng.standard_normal(n)
        p[:, 3] = velocity[1] + cfg.init_sigma_velocity * self.rng.standard_normal(n)
        p[:, 4] = scale * np.exp(cfg.init_sigma_scale * self.rng.standard_normal(n))
        self.particles = p
        self.weights = np.full(n, 1.0 / n)

    def region_histograms(self, bgr, centres, radii):
        """Disk and ring histograms (each (P, n_bins)) for P regions (HsvHistogram)."""
        return self.histogram.region_histograms(bgr, centres, radii)

    def predict(self, dt):
        cfg = self.config
        p, n = self.particles, self.particles.shape[0]
        accel = cfg.sigma_acceleration * self.rng.standard_normal((n, 2))
        p[:, 0:2] += (p[:, 2:4] * dt + 0.5 * accel * dt * dt + cfg.sigma_position
                      * self.rng.standard_normal((n, 2)))
        p[:, 2:4] = np.clip(p[:, 2:4] + accel * dt, -cfg.max_speed, cfg.max_speed)
        p[:, 4] = np.clip(p[:, 4] * np.exp(cfg.sigma_scale * self.rng.standard_normal(n)),
                          cfg.min_scale, cfg.max_scale)

    def step(self, bgr, dt, anchor=None, anchor_sigma=0.0):
        """
        Predict by dt seconds, weight against the frame, estimate, maybe resample and adapt.

        ``anchor`` (u, v) px replaces the constant-velocity prediction of the cloud's mean (the
        robot-motion prediction, motion_prediction): the cloud keeps its shape, moves there with
        velocities that imply the move, and spreads by ``anchor_sigma`` px more.
        """
        if not self.initialised:
            raise RuntimeError('particle filter used before initialise()')
        cfg = self.config
        self.predict(dt)
        if anchor is not None:
            self.move_to(anchor, dt, anchor_sigma)
        p = self.particles
        radii = p[:, 4] * self.base_radius
        disk, ring = self.region_histograms(bgr, p[:, 0:2], radii)
        sqrt_q = np.sqrt(self.reference)
        rho_disk = np.sqrt(disk) @ sqrt_q
        rho_ring = np.sqrt(ring) @ sqrt_q
        distance2 = (1.0 - rho_disk) + cfg.ring_weight * rho_ring
        log_w = np.log(np.maximum(self.weights, 1e-300)) - distance2 / (
            2 * cfg.likelihood_sigma ** 2)
        log_w -= log_w.max()
        w = np.exp(log_w)
        w /= w.sum()
        self.weights = w
        mean = w @ p
        centred = p - mean
        cov = (centred * w[:, None]).T @ centred
        ess = float(1.0 / np.sum(w * w))
        resampled = ess < cfg.resample_fraction * p.shape[0]
        if resampled:
            self.resample()
        mean_disk, _ = self.region_histograms(bgr, mean[None, 0:2],
                                              np.array([mean[4] * self.base_radius]))
        rho = float(np.sqrt(mean_disk[0]) @ sqrt_q)
        if rho > cfg.adapt_threshold and cfg.adapt_rate > 0:
            self.reference = (1 - cfg.adapt_rate) * self.reference + cfg.adapt_rate * mean_disk[0]
        return FilterEstimate(state=mean, covariance=cov, radius=float(mean[4] * self.base_radius),
                              rho=rho, ess=ess, resampled=resampled)

    def move_to(self, anchor, dt, sigma):
        """Move the cloud's weighted mean to ``anchor`` (u, v), velocities by the move / dt."""
        p = self.particles
        offset = np.asarray(anchor, dtype=float) - self.weights @ p[:, 0:2]
        p[:, 0:2] += offset + sigma * self.rng.standard_normal((p.shape[0], 2))
        if dt > 0:
            p[:, 2:4] = np.clip(p[:, 2:4] + offset / dt, -self.config.max_speed,
                                self.config.max_speed)

    def similarity(self, bgr, u, v, radius):
        """Bhattacharyya coefficient of the disk at (u, v, radius) against the reference."""
        disk, _ = self.region_histograms(bgr, np.array([[u, v]], dtype=float),
                                         np.array([radius], dtype=float))
        return float(np.sqrt(disk[0]) @ np.sqrt(self.reference))

    def resample(self):
        """Resample systematically: one uniform draw, N evenly spaced pointers into the CDF."""
        n = self.particles.shape[0]
        positions = (self.rng.random() + np.arange(n)) / n
        cdf = np.cumsum(self.weights)
        cdf[-1] = 1.0
        index = np.searchsorted(cdf, positions, side='left')
        self.particles = self.particles[index]
        self.weights = np.full(n, 1.0 / n)

    def shift(self, du, dv, dvel_u=0.0, dvel_v=0.0):
        """
        Move the whole cloud, and optionally its velocities (px/s) as well.

        Used to pull the cloud onto a sub-pixel measurement.
        """
        self.particles[:, 0] += du
        self.particles[:, 1] += dv
        if dvel_u or dvel_v:
            cfg = self.config
            self.particles[:, 2] = np.clip(self.particles[:, 2] + dvel_u,
                                           -cfg.max_speed, cfg.max_speed)
            self.particles[:, 3] = np.clip(self.particles[:, 3] + dvel_v,
                                           -cfg.max_speed, cfg.max_speed)
