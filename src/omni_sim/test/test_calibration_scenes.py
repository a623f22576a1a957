"""Calibration scenes: the truth they return agrees with the lens and with the rendered pixels."""
import math

import cv2
import numpy as np
import pytest
import yaml

from omni_calib.fisheye_model import FisheyeModel
from omni_sim.calibration_scenes import (TRUE_LENS, render_checkerboard_views, render_cylinder,
                                         render_grid_target)


@pytest.fixture(scope='module')
def lens():
    return FisheyeModel(**TRUE_LENS)


def test_true_lens_matches_the_simulator_contract(lens):
    assert (lens.f, lens.cx, lens.cy, list(lens.k)) == (236.0, 403.7, 396.2, [0.018, -0.0021])
    assert lens.max_radius < min(lens.cx, lens.cy, 800 - lens.cx, 800 - lens.cy)


def test_cylinder_lines_are_radial_through_the_principal_point(lens):
    image, truth = render_cylinder(lens, seed=1)
    assert image.shape == (800, 800, 3) and image.dtype == np.uint8
    assert truth['principal_point'] == [lens.cx, lens.cy]
    yaml.safe_dump(truth)
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY).astype(float)
    # Sample each line's azimuth at several radii: dark there, bright half-way between lines.
    azimuths = np.array(truth['line_azimuths_rad'])
    for radius in (120.0, 250.0, 360.0):
        u = lens.cx + radius * np.cos(azimuths)
        v = lens.cy + radius * np.sin(azimuths)
        assert np.all(gray[np.rint(v).astype(int), np.rint(u).astype(int)] < 90)
    between = np.sort(azimuths)
    mid = (between + np.roll(between, -1)
           + np.where(np.arange(len(between)) == len(between) - 1, 2 * math.pi, 0)) / 2
    u = lens.cx + 250 * np.cos(mid)
    v = lens.cy + 250 * np.sin(mid)
    assert np.all(gray[np.rint(v).astype(int), np.rint(u).astype(int)] > 150)
    # Outside the image circle is black.
    assert gray[5, 5] < 10 and gray[795, 795] < 10


def test_grid_truth_is_consistent_and_covers_the_field(lens):
    image, truth = render_grid_target(lens, seed=2)
    yaml.safe_dump(truth)
    pixels = np.array(truth['image_points'])
    targets = np.array(truth['target_points'])
    np.testing.assert_allclose(lens.ray_to_pixel(targets), pixels, atol=1e-9)
    ideal = np.array(truth['ideal_points'])
    omega = np.radians(truth['incidence_deg'])
    np.testing.assert_allclose(np.hypot(ideal[:, 0] - lens.cx, ideal[:, 1] - lens.cy),
                               lens.f * omega, atol=1e-9)
    assert len(pixels) > 800
    assert max(truth['incidence_deg']) > 90.0           # crossings just past the horizon
    assert np.sum(omega > math.radians(80)) > 100
    # The crossings are X-junctions in the image: cornerSubPix started 1 px off finds them.
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    start = (pixels + 1.0).astype(np.float32).reshape(-1, 1, 2)
    refined = cv2.cornerSubPix(gray, start, (4, 4), (-1, -1),
                               (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 60,
                                1e-4)).reshape(-1, 2)
    error = np.linalg.norm(refined - pixels, axis=1)
    assert np.median(error) < 0.1 and np.percentile(error, 95) < 0.3


def test_checkerboard_views_truth_and_variety(lens):
    views = render_checkerboard_views(lens, board=(9, 6), square=0.04, n_views=8, seed=4)
    assert len(views) == 8
    incidences = [truth['max_corner_incidence_deg'] for _, truth in views]
    assert max(incidences) > 90.0                       # some views reach past 90 degrees
    assert min(truth['visible_fraction'] for _, truth in views) < 1.0   # some partial
    for image, truth in views:
        yaml.safe_dump(truth)
        corners = np.array(truth['corners_px'])
        rotation, _ = cv2.Rodrigues(np.array(truth['rvec']))
        cols, rows = truth['board']
        i, j = np.meshgrid(np.arange(cols), np.arange(rows))
        board = np.stack([i.ravel() * 0.04, j.ravel() * 0.04, np.zeros(cols * rows)], -1)
        projected = lens.ray_to_pixel(board @ rotation.T + np.array(truth['tvec']))
        visible = np.isfinite(corners[:, 0])
        np.testing.assert_allclose(projected[visible], corners[visible], atol=1e-9)
    # A fully visible board is found where the truth says.
    image, truth = next(v for v in views if v[1]['visible_fraction'] == 1.0)
    ok, found = cv2.findChessboardCornersSB(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), (9, 6),
                                            flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)
    assert ok
    grid = np.array(truth['corners_px']).reshape(6, 9, 2)
    found = found.reshape(-1, 2)
    best = min(np.max(np.linalg.norm(found - g.reshape(-1, 2), axis=1))
               for g in (grid, grid[::-1], grid[:, ::-1], grid[::-1, ::-1]))
    assert best < 0.5


def test_rendering_is_seeded(lens):
    a, _ = render_grid_target(lens, seed=7)
    b, _ = render_grid_target(lens, seed=7)
    c, _ = render_grid_target(lens, seed=8)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
