"""The centre of a beacon sphere's image against a fine raster of that image (exact truth)."""
import numpy as np
import pytest

from omni_calib.fisheye_model import FisheyeModel
from omni_localizer.silhouette import SilhouetteCorrection, sphere_image_offsets

# A lens whose radial magnification falls off strongly (so the offset is large enough to see).
MODEL = FisheyeModel(236.0, 403.7, 396.2, k=(0.05, -0.01))


def _rastered_centroid(model, ray, alpha, step=0.04):
    """Area centroid of the pixels whose ray lies within alpha of ``ray`` (fine raster)."""
    centre = model.ray_to_pixel(ray[None])[0]
    span = 2.0 + model.f * alpha * 1.5
    axis = np.arange(-span, span, step) + step / 2
    grid = np.stack(np.meshgrid(centre[0] + axis, centre[1] + axis), axis=-1).reshape(-1, 2)
    inside = model.pixel_to_ray(grid) @ ray >= np.cos(alpha)
    return grid[inside].mean(axis=0) - centre


@pytest.mark.parametrize('incidence_deg', [20.0, 45.0, 70.0])
def test_offset_is_the_centroid_of_the_sphere_image(incidence_deg):
    omega, azimuth = np.radians(incidence_deg), 0.7
    ray = np.array([np.sin(omega) * np.cos(azimuth), np.sin(omega) * np.sin(azimuth),
                    np.cos(omega)])
    height, radius = 1.0, 0.15
    alpha = np.arcsin(radius * ray[2] / height)
    offset = sphere_image_offsets(MODEL, ray[None], [height], [radius])[0]
    truth = _rastered_centroid(MODEL, ray, alpha)
    assert np.abs(truth).max() > 2e-3          # an offset worth taking out
    assert np.abs(offset - truth).max() < 0.1 * np.abs(truth).max(), (offset, truth)


def test_correction_maps_blob_centroids_back_to_the_centre_images():
    heights, radii = np.array([1.55, 1.58]), np.array([0.08, 0.12])
    correction = SilhouetteCorrection(MODEL, heights, radii)
    omega = np.radians([35.0, 60.0])
    rays = np.stack([np.sin(omega) * np.cos([0.3, 2.5]), np.sin(omega) * np.sin([0.3, 2.5]),
                     np.cos(omega)], axis=1)
    centres = MODEL.ray_to_pixel(rays)
    blobs = centres + sphere_image_offsets(MODEL, rays, heights, radii)
    assert np.abs(correction.centres(blobs) - centres).max() < 1e-4
    # a missing track stays missing; a point beacon is not moved
    assert np.isnan(correction.centres(np.array([[np.nan, np.nan], blobs[1]]))[0]).all()
    point = SilhouetteCorrection(MODEL, heights, [0.0, 0.0])
    assert np.array_equal(point.centres(blobs), blobs)
