"""
The fast particle histograms and peak percentile give exactly what the plain formulas give.

The particle filter's disk and ring histograms come from one gather and one bincount over the
pixels the samples cover (their coordinates in float32); the reference below is the former
way: a bin image of a region of interest reaching every sample, samples outside it in the
'outside' bin, one bincount per kind. Same terms summed in the same order, so the histograms
are bit for bit the same (and the tracks and poses with them). Seeded random frames and
particle clouds, borders included.
"""
import numpy as np
import pytest

from omni_tracker.appearance import BeaconAppearance, high_percentile
from omni_tracker.particle_filter import (ColourParticleFilter, DISK_KERNEL, DISK_OFFSETS,
                                          RING_OFFSETS)


def reference_histograms(histogram, bgr, centres, radii, offsets, kernel):
    """(P, n_bins) histograms of P regions: a bin image reaching them all, a mask, a bincount."""
    height, width = bgr.shape[:2]
    reach = float(np.max(radii)) * RING_OFFSETS[:, 0].max() + 2
    x0 = int(np.clip(np.floor(centres[:, 0].min() - reach), 0, width))
    x1 = int(np.clip(np.ceil(centres[:, 0].max() + reach) + 1, 0, width))
    y0 = int(np.clip(np.floor(centres[:, 1].min() - reach), 0, height))
    y1 = int(np.clip(np.ceil(centres[:, 1].max() + reach) + 1, 0, height))
    if x1 - x0 < 1 or y1 - y0 < 1:
        bins = np.full((1, 1), histogram.outside_bin, np.int32)
        x0 = y0 = -10 ** 6
    else:
        bins = histogram.bin_image(bgr[y0:y1, x0:x1])
    count = centres.shape[0]
    # the samples' coordinates in float32, as the filter computes them
    centres, radii, offsets = (np.asarray(a, np.float32) for a in (centres, radii, offsets))
    xs = np.rint(centres[:, None, 0] + radii[:, None] * offsets[None, :, 0]).astype(np.int64) - x0
    ys = np.rint(centres[:, None, 1] + radii[:, None] * offsets[None, :, 1]).astype(np.int64) - y0
    rows, cols = bins.shape
    inside = (xs >= 0) & (ys >= 0) & (xs < cols) & (ys < rows)
    sample_bins = np.where(inside, bins[np.clip(ys, 0, rows - 1), np.clip(xs, 0, cols - 1)],
                           histogram.outside_bin)
    flat = (np.arange(count)[:, None] * histogram.n_bins + sample_bins).ravel()
    weights = np.broadcast_to(kernel, sample_bins.shape).ravel()
    hist = np.bincount(flat, weights=weights, minlength=count * histogram.n_bins)
    return hist.reshape(count, histogram.n_bins) / kernel.sum()


def test_region_histograms_are_the_per_kind_reference_bit_for_bit():
    rng = np.random.default_rng(11)
    image = rng.integers(0, 256, (240, 320, 3), dtype=np.uint8)
    image[100:140, 150:190] = (40, 40, 220)           # a beacon-coloured patch among noise
    pf = ColourParticleFilter(seed=0)
    for trial in range(150):
        count = (1, 500, 37)[trial % 3]
        # anywhere from well off the image to its middle, tight and spread clouds
        centre = rng.uniform(-40, 360, 2)
        centres = centre + rng.normal(0, rng.uniform(0.5, 30), (count, 2))
        radii = rng.uniform(1, 25) * np.exp(rng.normal(0, 0.1, count))
        disk, ring = pf.region_histograms(image, centres, radii)
        assert np.array_equal(disk, reference_histograms(
            pf.histogram, image, centres, radii, DISK_OFFSETS, DISK_KERNEL))
        assert np.array_equal(ring, reference_histograms(
            pf.histogram, image, centres, radii, RING_OFFSETS, np.ones(len(RING_OFFSETS))))


def test_a_region_wholly_off_the_image_is_all_outside():
    pf = ColourParticleFilter(seed=0)
    image = np.zeros((50, 60, 3), np.uint8)
    disk, ring = pf.region_histograms(image, np.array([[-500.0, 20.0]]), np.array([5.0]))
    outside = pf.histogram.outside_bin
    assert disk[0, outside] == pytest.approx(1.0) and ring[0, outside] == pytest.approx(1.0)


@pytest.mark.parametrize('percentile', [99.5, 50.0, 90.0, 99.9, 0.0, 100.0])
def test_high_percentile_is_numpy_s_percentile(percentile):
    rng = np.random.default_rng(5)
    appearance = BeaconAppearance('a', (40.0, 40.0, 220.0))
    for trial in range(300):
        size = int(rng.integers(201, 4000))
        if trial % 3 == 0:
            values = rng.normal(0, 1, size).astype(np.float32)
        elif trial % 3 == 1:        # many ties
            values = rng.integers(0, 5, size).astype(np.float32) * np.float32(0.1)
        else:                       # membership maps, as measure_centre has them
            side = int(rng.integers(15, 60))
            values = appearance.membership(rng.integers(0, 256, (side, side, 3), np.uint8))
        assert high_percentile(values, percentile) == float(np.percentile(values, percentile))
