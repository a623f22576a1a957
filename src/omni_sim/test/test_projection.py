"""The simulator's true lens: projection round trip and the cylinder-lines-are-radial property."""
import math

import numpy as np

from omni_sim.scene import load_scene


def _field_pixels(model, step=7):
    v, u = np.mgrid[0:model.height:step, 0:model.width:step].astype(float)
    pixels = np.stack([u.ravel(), v.ravel()], axis=-1)
    return pixels[model.in_field(pixels)]


def test_true_lens_fills_185_degrees_inside_the_image():
    model = load_scene().model
    assert math.isclose(math.degrees(model.max_incidence) * 2, 185.0)
    assert model.cx - model.max_radius > 0 and model.cx + model.max_radius < model.width
    assert model.cy - model.max_radius > 0 and model.cy + model.max_radius < model.height
    # The principal point is off the image centre, so calibration has work to do.
    assert abs(model.cx - (model.width - 1) / 2) > 2 and abs(model.cy - (model.height - 1) / 2) > 2


def test_pixel_ray_pixel_round_trip_over_the_whole_field():
    model = load_scene().model
    pixels = _field_pixels(model, step=3)
    back = model.ray_to_pixel(model.pixel_to_ray(pixels))
    assert np.max(np.abs(back - pixels)) < 1e-9


def test_ray_pixel_ray_round_trip_up_to_92_5_degrees():
    model = load_scene().model
    rng = np.random.default_rng(3)
    omega = rng.uniform(0.0, model.max_incidence, 20000)
    azimuth = rng.uniform(-math.pi, math.pi, omega.size)
    rays = np.stack([np.sin(omega) * np.cos(azimuth), np.sin(omega) * np.sin(azimuth),
                     np.cos(omega)], axis=-1)
    back = model.pixel_to_ray(model.ray_to_pixel(rays))
    assert np.max(np.abs(back - rays)) < 1e-9


def test_cylinder_wall_lines_image_as_radial_lines_through_the_principal_point():
    # A line on a cylinder around the optical axis, parallel to it, at azimuth phi: all its points
    # (above and below the lens, up to the field edge) must map to image azimuth phi.
    model = load_scene().model
    radius = 0.25
    for phi in np.linspace(-math.pi, math.pi, 25, endpoint=False):
        heights = np.linspace(-0.01, 2.0, 400)
        points = np.stack([np.full_like(heights, radius * math.cos(phi)),
                           np.full_like(heights, radius * math.sin(phi)), heights], axis=-1)
        pixels = model.ray_to_pixel(points)
        image_azimuth = np.arctan2(pixels[:, 1] - model.cy, pixels[:, 0] - model.cx)
        assert np.max(np.abs(np.angle(np.exp(1j * (image_azimuth - phi))))) < 1e-9
        # ...and the image radius falls monotonically as the point rises toward the axis.
        image_radius = np.hypot(pixels[:, 0] - model.cx, pixels[:, 1] - model.cy)
        assert np.all(np.diff(image_radius) < 0)
