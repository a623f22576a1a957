"""
Where the centre of a beacon sphere's image lies from the image of the sphere's centre.

The trackers measure the centroid of the beacon's coloured blob. Through a fisheye the blob is
the image of the cone of rays that touch the sphere, and a lens whose magnification changes
across that cone images it off-centre: on the integrity bags' double sphere lens the centroid
lies 0.002-0.006 px inside the image of the centre, both beacons alike, which solves every
range short. The offset follows from the camera model, the beacon's height above the lens
(which fixes its distance along each ray) and its radius, so it is taken out, not carried as
noise.
"""
import numpy as np

# Points on the silhouette's rim (its polygon's centroid is exact to ~1e-6 px with 64).
RIM_POINTS = 64
# Table step along the image radius, px (the offset changes by < 1e-4 px over it).
TABLE_STEP_PX = 2.0


def polygon_centroids(points):
    """Area centroids of closed polygons (..., K, 2) (shoelace formula): (..., 2)."""
    x, y = points[..., 0], points[..., 1]
    x1, y1 = np.roll(x, -1, axis=-1), np.roll(y, -1, axis=-1)
    cross = x * y1 - x1 * y
    area6 = 3.0 * cross.sum(axis=-1)
    return np.stack([((x + x1) * cross).sum(axis=-1), ((y + y1) * cross).sum(axis=-1)],
                    axis=-1) / area6[..., None]


def sphere_image_offsets(camera_model, rays, heights_above_lens, radii):
    """
    Centroid of each sphere's image minus the image of its centre, (N, 2) px.

    ``rays``: (N, 3) unit rays (optical frame, z up) to the sphere centres; the spheres lie
    ``heights_above_lens`` (N,) above the lens (so at that over ray z along the ray), with
    ``radii`` (N,). A sphere not above the lens, or with radius 0, gets 0.
    """
    rays = np.asarray(rays, dtype=float).reshape(-1, 3)
    heights = np.broadcast_to(np.asarray(heights_above_lens, dtype=float), rays.shape[:1])
    radii = np.broadcast_to(np.asarray(radii, dtype=float), rays.shape[:1])
    with np.errstate(divide='ignore', invalid='ignore'):
        distance = heights / rays[:, 2]
        sin_alpha = radii / distance
    usable = (rays[:, 2] > 1e-6) & (radii > 0) & np.isfinite(sin_alpha) & (sin_alpha > 0) \
        & (sin_alpha < 1)
    offsets = np.zeros((rays.shape[0], 2))
    if not usable.any():
        return offsets
    centre = rays[usable]
    sin_alpha = sin_alpha[usable]
    cos_alpha = np.sqrt(1.0 - sin_alpha ** 2)
    # an orthonormal pair perpendicular to each ray
    helper = np.where(np.abs(centre[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    first = np.cross(centre, helper)
    first /= np.linalg.norm(first, axis=1, keepdims=True)
    second = np.cross(centre, first)
    phase = np.linspace(0.0, 2.0 * np.pi, RIM_POINTS, endpoint=False)
    rim = (cos_alpha[:, None, None] * centre[:, None, :]
           + sin_alpha[:, None, None] * (np.cos(phase)[None, :, None] * first[:, None, :]
                                         + np.sin(phase)[None, :, None] * second[:, None, :]))
    rim_pixels = camera_model.ray_to_pixel(rim.reshape(-1, 3)).reshape(-1, RIM_POINTS, 2)
    centroid = polygon_centroids(rim_pixels)
    offsets[usable] = centroid - camera_model.ray_to_pixel(centre)
    return np.where(np.isfinite(offsets), offsets, 0.0)


class SilhouetteCorrection:
    """
    Beacon blob centroids -> images of the beacon centres, for a radially symmetric lens.

    The offset of a beacon's blob depends only on its distance from the principal point, so it
    is tabulated once per beacon along the image radius and interpolated per track.
    """

    def __init__(self, camera_model, heights_above_lens, radii):
        """Tabulate each beacon's radial offset (``camera_model``: a FisheyeModel)."""
        self.cx, self.cy = float(camera_model.cx), float(camera_model.cy)
        self.radii_px = np.arange(0.0, float(camera_model.max_radius) + TABLE_STEP_PX,
                                  TABLE_STEP_PX)
        along_x = camera_model.pixel_to_ray(
            np.stack([self.cx + self.radii_px, np.full_like(self.radii_px, self.cy)], axis=1))
        self.radial_offsets = np.stack([
            sphere_image_offsets(camera_model, along_x, height, radius)[:, 0]
            for height, radius in zip(np.ravel(heights_above_lens), np.ravel(radii))])

    def centres(self, pixels):
        """(N, 2) blob centroids (beacon order; NaN rows pass through) -> (N, 2) centre images."""
        pixels = np.asarray(pixels, dtype=float).reshape(-1, 2)
        du, dv = pixels[:, 0] - self.cx, pixels[:, 1] - self.cy
        radius = np.hypot(du, dv)
        offset = np.array([np.interp(r, self.radii_px, table) if np.isfinite(r) else 0.0
                           for r, table in zip(radius, self.radial_offsets)])
        scale = np.where(radius > 0, offset / np.where(radius > 0, radius, 1.0), 0.0)
        return pixels - np.stack([du * scale, dv * scale], axis=1)
