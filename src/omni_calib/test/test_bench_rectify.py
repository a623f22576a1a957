"""
Benchmarks (pytest-benchmark): per-frame rectification three ways, and map build times.

- remap: our precomputed maps, one cv2.remap per frame (what the rectifier node does);
- cv2.fisheye.undistortImage: OpenCV rebuilds its map on every call (its model stops at 90 deg);
- SVR per pixel: evaluating the inverse SVR for every output pixel of every frame.
All produce the same 320x320 perspective view (110 deg field) from an 800x800 fisheye frame.
Few rounds each, so `make test` runs them once, quickly; compare the printed table.
"""
import cv2
import numpy as np
import pytest

from omni_calib.rectify import (camera_info_fields, panorama_maps, perspective_focal,
                                perspective_maps, perspective_rays, remap)

SIZE, FOV = 320, 110.0


@pytest.fixture(scope='module')
def quick_calibration(cylinder_image, grid_image):
    from omni_calib.calibration import calibrate_grid
    return calibrate_grid(grid_image[0], cylinder_image[0], svr_grid={'C': [0.01], 'gamma': [1.0]})


@pytest.fixture(scope='module')
def frame(grid_image):
    return grid_image[0]


def test_bench_remap_per_frame(benchmark, true_lens, frame):
    maps = perspective_maps(true_lens, SIZE, SIZE, FOV)
    out = benchmark.pedantic(remap, args=(frame, maps), rounds=20, iterations=1)
    assert out.shape == (SIZE, SIZE, 3)


def test_bench_opencv_undistort_image_per_frame(benchmark, true_lens, frame):
    fields = camera_info_fields(true_lens)
    k = np.array(fields['k']).reshape(3, 3)
    d = np.array(fields['d']).reshape(4, 1)
    focal = perspective_focal(SIZE, FOV)
    k_new = np.array([[focal, 0, (SIZE - 1) / 2], [0, focal, (SIZE - 1) / 2], [0, 0, 1.0]])
    out = benchmark.pedantic(cv2.fisheye.undistortImage, args=(frame, k, d),
                             kwargs={'Knew': k_new, 'new_size': (SIZE, SIZE)},
                             rounds=10, iterations=1)
    # Same view as ours (below 90 deg the two models coincide for these coefficients).
    ours = remap(frame, perspective_maps(true_lens, SIZE, SIZE, FOV))
    assert np.mean(np.abs(out.astype(int) - ours)) < 2.0


def test_bench_svr_per_pixel_per_frame(benchmark, quick_calibration, frame):
    svr = quick_calibration.svr
    rays = perspective_rays(SIZE, SIZE, FOV).reshape(-1, 3)

    def rectify_with_svr():
        pixels = svr.ray_to_pixel(rays).reshape(SIZE, SIZE, 2).astype(np.float32)
        return cv2.remap(frame, pixels[..., 0], pixels[..., 1], cv2.INTER_LINEAR)
    out = benchmark.pedantic(rectify_with_svr, rounds=1, iterations=1)
    assert out.shape == (SIZE, SIZE, 3)


def test_bench_build_maps_radial_model(benchmark, true_lens):
    def build():
        return perspective_maps(true_lens, 640, 640, 120.0), panorama_maps(true_lens, 1440, 360)
    benchmark.pedantic(build, rounds=3, iterations=1)


def test_bench_build_maps_svr_tabulated(benchmark, quick_calibration):
    """What the rectifier does with use_svr: tabulate the inverse SVR once, then build the maps."""
    svr = quick_calibration.svr
    maps = benchmark.pedantic(lambda: perspective_maps(svr.tabulated(), 640, 640, 120.0),
                              rounds=1, iterations=1)
    direct = perspective_maps(svr, 64, 64, 120.0)
    sampled = perspective_maps(svr.tabulated(), 64, 64, 120.0)
    assert np.max(np.abs(direct[0] - sampled[0])) < 0.02
    assert np.max(np.abs(direct[1] - sampled[1])) < 0.02
    assert maps[0].shape == (640, 640)
