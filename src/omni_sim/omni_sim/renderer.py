"""
Vectorised fisheye renderer of a Scene: the upward lens on the robot, looking at the ceiling.

Per-pixel rays in base_link are computed once from the scene's true lens (omni_calib
FisheyeModel.pixel_to_ray + optical_to_base) turned by the lens's mounting (tilt and image yaw);
they start at the lens centre, which the mounting may set off base_link's origin. A horizontal
plane at height h above the lens is hit at a base-frame offset h * (ray_x, ray_y) / ray_z, so
ceiling, fixture and occluder hits need no per-frame ray casting: only a rotation by the robot's
yaw. Walls and floor are intersected
analytically. Small objects (beacons, decoys, fixtures, panels, occluders) are drawn only inside
their projected bounding window with analytic edge coverage (signed distance to the edge in
pixels -> a one-pixel soft ramp), which anti-aliases them without supersampling.

Sensor effects: vignetting, an exposure gain schedule, motion blur (sub-frames along the robot's
velocity over the exposure time), Gaussian noise seeded by (scene seed, time). No rclpy here.
"""
import math

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from omni_calib.fisheye_model import base_to_optical, optical_to_base

_SILHOUETTE_SAMPLES = 48
_CONE_SAMPLES = 400
_WINDOW_MARGIN_PX = 3


def _rotation(yaw):
    """map_from_base for a heading yaw (rad)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _perpendicular_basis(direction):
    """Two unit vectors perpendicular to the unit vector ``direction`` and to each other."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(direction[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    first = np.cross(direction, helper)
    first /= np.linalg.norm(first)
    return first, np.cross(direction, first)


def _fibonacci_disc(count):
    """``count`` points spread evenly over the unit disc (sunflower pattern), (count, 2)."""
    index = np.arange(count) + 0.5
    radius = np.sqrt(index / count)
    angle = index * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=-1)


class Renderer:
    """Renders bgr8 frames of ``scene`` for robot poses (x, y, yaw) in the map frame."""

    def __init__(self, scene):
        self.scene = scene
        self.model = model = scene.model
        height, width = model.height, model.width
        v_grid, u_grid = np.mgrid[0:height, 0:width].astype(float)
        pixels = np.stack([u_grid, v_grid], axis=-1)
        self.field = model.in_field(pixels)
        radius_px = np.hypot(u_grid - model.cx, v_grid - model.cy)
        # Outside the image circle the lens polynomial is not inverted; park those rays pointing
        # down so no object can claim them (the final field mask blacks them out anyway).
        clipped = np.minimum(radius_px, model.max_radius)
        safe = np.where(radius_px > 0, radius_px, 1.0)
        clipped_pixels = np.stack([model.cx + (u_grid - model.cx) * clipped / safe,
                                   model.cy + (v_grid - model.cy) * clipped / safe], axis=-1)
        lens_rays = optical_to_base(model.pixel_to_ray(clipped_pixels))
        # the lens's incidence angle (the lens's own properties: pixel size, vignetting)
        omega = np.arccos(np.clip(lens_rays[..., 2], -1.0, 1.0))
        # The mounting, built here on its own (scipy's extrinsic z-x-y Euler angles: image yaw
        # about the lens axis, then roll about base x, then pitch about base y) so the bags'
        # truth does not come from the product's omni_common.mounting.
        self.mount_rotation = Rotation.from_euler(
            'zxy', [scene.image_yaw_deg, scene.lens_tilt_deg[0], scene.lens_tilt_deg[1]],
            degrees=True).as_matrix()                      # base_from_lens
        self.mount_offset = np.array([scene.lens_offset[0], scene.lens_offset[1], 0.0])
        rays = lens_rays @ self.mount_rotation.T
        rays[~self.field] = (0.0, 0.0, -1.0)
        self.rays = rays                                   # (H, W, 3) float64 base_link

        # Angular size of one pixel: radial d(omega)/dr
        # and tangential sin(omega)/r, geometric mean.
        eps = 1e-6
        dr_domega = (model.radius_from_incidence(omega + eps)
                     - model.radius_from_incidence(omega - eps)) / (2 * eps)
        radial = 1.0 / np.maximum(dr_domega, 1e-9)
        tangential = np.where(radius_px > 0.5, np.sin(omega) / np.maximum(radius_px, 0.5), radial)
        self.pixel_angle = np.sqrt(radial * tangential)

        # Unit-height horizontal plane: base offset (x, y)/z and metres per pixel on it.
        up = rays[..., 2] > 1e-3
        z_safe = np.where(up, rays[..., 2], 1.0)
        far = 1e6
        self.plane_offset = np.where(up[..., None], rays[..., :2] / z_safe[..., None], far)
        plane_radial = radial / (z_safe * z_safe)
        plane_tangential = np.where(radius_px > 0.5,
                                    np.tan(np.minimum(omega, 1.5)) / np.maximum(radius_px, 0.5),
                                    radial)
        self.plane_footprint = np.where(up, np.sqrt(plane_radial * plane_tangential), far)

        rise = scene.ceiling_height - scene.lens_height
        self._ceiling_ox = (rise * self.plane_offset[..., 0]).astype(np.float32)
        self._ceiling_oy = (rise * self.plane_offset[..., 1]).astype(np.float32)
        self._ceiling_foot = (rise * self.plane_footprint).astype(np.float32)
        self._ray_x = rays[..., 0].astype(np.float32)
        self._ray_y = rays[..., 1].astype(np.float32)
        self._ray_z = rays[..., 2].astype(np.float32)
        vignette = 1.0 - scene.vignetting * (omega / model.max_incidence) ** 2
        self._vignette = np.where(self.field, vignette, 0.0).astype(np.float32)
        self._field_u8 = self.field.astype(np.uint8)[None]
        self._up = up & self.field
        self._up_f32 = self._up.astype(np.float32)
        self._below_horizon = np.nonzero(self.field & (rays[..., 2] <= 1e-3))
        self._room = np.array([scene.x_range[0], scene.x_range[1], scene.y_range[0],
                               scene.y_range[1]], dtype=np.float32)
        self._tile = scene.tile_colour.astype(np.float32)
        self._grout_minus_tile = (scene.grout_colour - scene.tile_colour).astype(np.float32)
        # Gaussian noise by table look-up of 16-bit uniform draws (inverse normal CDF at the
        # 65536 quantile midpoints): exact to 1/65536 in probability, far faster than ziggurat.
        quantiles = (np.arange(65536) + 0.5) / 65536.0
        from scipy.special import ndtri
        self._noise_table = (ndtri(quantiles) * scene.noise_sigma + 0.5).astype(np.float32)
        self._palette = np.array([scene.wall_colour, scene.skirting_colour, scene.floor_colour],
                                 dtype=np.float32)
        self._cone = _fibonacci_disc(_CONE_SAMPLES)
        phi = np.linspace(0.0, 2 * math.pi, _SILHOUETTE_SAMPLES, endpoint=False)
        self._circle = np.stack([np.cos(phi), np.sin(phi)], axis=-1)
        self._lowest_object = min(s.position[2] for s in scene.beacons + scene.decoys) \
            - scene.lens_height

    # ---------------------------------------------------------------- geometry helpers
    def _lens(self, x, y, yaw):
        """Return the lens centre in map for the robot at (x, y, yaw)."""
        return np.array([x, y, self.scene.lens_height]) + _rotation(yaw) @ self.mount_offset

    def _lens_optical(self, base_vectors):
        """(N, 3) base_link vectors -> the lens's optical frame (through the mounting)."""
        return base_to_optical(np.asarray(base_vectors, dtype=float) @ self.mount_rotation)

    def _to_pixels(self, points_map, x, y, yaw):
        """(N, 3) map points -> (N, 2) pixels and (N,) incidence angles."""
        rel = (np.asarray(points_map, dtype=float) - self._lens(x, y, yaw)) @ _rotation(yaw)
        optical = self._lens_optical(rel)
        omega = np.arctan2(np.hypot(optical[:, 0], optical[:, 1]), optical[:, 2])
        return self.model.ray_to_pixel(optical), omega

    def _window(self, boundary_map, x, y, yaw):
        """Pixel slices bounding the projection of a boundary, or None if it is out of view."""
        pixels, omega = self._to_pixels(boundary_map, x, y, yaw)
        if np.all(omega > self.model.max_incidence) or not np.all(np.isfinite(pixels)):
            return None
        u0 = max(int(math.floor(pixels[:, 0].min())) - _WINDOW_MARGIN_PX, 0)
        u1 = min(int(math.ceil(pixels[:, 0].max())) + _WINDOW_MARGIN_PX + 1, self.model.width)
        v0 = max(int(math.floor(pixels[:, 1].min())) - _WINDOW_MARGIN_PX, 0)
        v1 = min(int(math.ceil(pixels[:, 1].max())) + _WINDOW_MARGIN_PX + 1, self.model.height)
        if u0 >= u1 or v0 >= v1:
            return None
        return slice(v0, v1), slice(u0, u1)

    def sphere_view(self, centre, radius, x, y, yaw):
        """Base-frame unit direction to a sphere's centre and its angular radius."""
        rel = (np.asarray(centre, dtype=float) - self._lens(x, y, yaw)) @ _rotation(yaw)
        distance = np.linalg.norm(rel)
        return rel / distance, math.asin(min(radius / distance, 1.0))

    def _cone_directions(self, direction, alpha, unit_disc_points):
        """Base-frame directions within angle alpha of ``direction`` at the given disc points."""
        first, second = _perpendicular_basis(direction)
        angle = alpha * np.hypot(unit_disc_points[:, 0], unit_disc_points[:, 1])
        azimuth = np.arctan2(unit_disc_points[:, 1], unit_disc_points[:, 0])
        return (np.cos(angle)[:, None] * direction
                + np.sin(angle)[:, None] * (np.cos(azimuth)[:, None] * first
                                            + np.sin(azimuth)[:, None] * second))

    # ---------------------------------------------------------------- drawing
    def _background(self, x, y, yaw):
        scene = self.scene
        x, y = self._lens(x, y, yaw)[:2]          # the rays start at the lens centre
        c, s = np.float32(math.cos(yaw)), np.float32(math.sin(yaw))
        ox, oy = self._ceiling_ox, self._ceiling_oy
        map_x = c * ox
        map_x -= s * oy
        map_x += np.float32(x)
        map_y = s * ox
        map_y += c * oy
        map_y += np.float32(y)
        # Ceiling coverage: signed distance (m) of the hit inside the room box, over the footprint,
        # so the ceiling/wall edge is anti-aliased like everything else.
        inside = np.minimum(map_x - self._room[0], self._room[1] - map_x)
        np.minimum(inside, map_y - self._room[2], out=inside)
        np.minimum(inside, self._room[3] - map_y, out=inside)
        inside /= self._ceiling_foot
        inside += np.float32(0.5)
        np.clip(inside, 0.0, 1.0, out=inside)
        inside *= self._up_f32
        on_ceiling = inside > 0

        # Grout: distance to the nearest tile grid line (both directions), soft over one pixel.
        grout = self._grid_distance(map_x, 0)
        np.maximum(grout, self._grid_distance(map_y, 1), out=grout)
        # grout now holds max(|frac - 1/2|) in tile units; line distance = (1/2 - that) * size.
        grout *= np.float32(scene.tile_size)
        grout += np.float32(scene.grout_width / 2 - scene.tile_size / 2)
        grout /= self._ceiling_foot
        grout += np.float32(0.5)
        np.clip(grout, 0.0, 1.0, out=grout)
        # Blend arithmetically (masked writes are slow): wall + c*(tile - wall) + c*grout*(g - t).
        ceiling = inside
        grout *= ceiling
        image = np.empty((3,) + grout.shape, dtype=np.float32)   # channel-planar B, G, R
        for channel in range(3):
            plane = image[channel]
            np.multiply(ceiling, self._tile[channel] - self._palette[0, channel], out=plane)
            plane += grout * self._grout_minus_tile[channel]
            plane += self._palette[0, channel]

        # Below the horizon (the last 2.5 degrees of the field) a ray can reach skirting or floor.
        rows, cols = self._below_horizon
        if rows.size:
            dir_x = c * self._ray_x[rows, cols] - s * self._ray_y[rows, cols]
            dir_y = s * self._ray_x[rows, cols] + c * self._ray_y[rows, cols]
            with np.errstate(divide='ignore', invalid='ignore'):
                t_x = (np.where(dir_x > 0, self._room[1], self._room[0]) - np.float32(x)) / dir_x
                t_y = (np.where(dir_y > 0, self._room[3], self._room[2]) - np.float32(y)) / dir_y
            hit_z = scene.lens_height + np.fmin(t_x, t_y) * self._ray_z[rows, cols]
            material = np.where(hit_z < 0.0, 2, np.where(hit_z < scene.skirting_height, 1, 0))
            image[:, rows, cols] = self._palette[material].T
        return image, map_x, map_y, on_ceiling

    def _grid_distance(self, coordinate, axis):
        """|frac(tile coordinate) - 1/2|: 1/2 on a grid line, 0 at a tile centre (float32)."""
        tiles = coordinate - np.float32(self.scene.tile_offset[axis])
        tiles *= np.float32(1.0 / self.scene.tile_size)
        frac = tiles - np.floor(tiles)
        frac -= np.float32(0.5)
        return np.abs(frac, out=frac)

    def _draw_rectangle(self, image, map_x, map_y, on_ceiling, rect, colour, x, y, yaw):
        """Paint the ceiling rectangle ``rect`` = (x0, y0, x1, y1) in ``colour`` (anti-aliased)."""
        x0, y0, x1, y1 = rect
        z = self.scene.ceiling_height
        edge = np.linspace(0.0, 1.0, 12)
        boundary = np.concatenate([
            np.stack([x0 + (x1 - x0) * edge, np.full_like(edge, y0)], axis=-1),
            np.stack([x0 + (x1 - x0) * edge, np.full_like(edge, y1)], axis=-1),
            np.stack([np.full_like(edge, x0), y0 + (y1 - y0) * edge], axis=-1),
            np.stack([np.full_like(edge, x1), y0 + (y1 - y0) * edge], axis=-1)])
        window = self._window(np.column_stack([boundary, np.full(len(boundary), z)]), x, y, yaw)
        if window is None:
            return
        mx, my = map_x[window], map_y[window]
        # Box signed distance (max of the two slab distances; exact near straight edges).
        distance = np.maximum(np.maximum(x0 - mx, mx - x1), np.maximum(y0 - my, my - y1))
        coverage = np.clip(0.5 - distance / self._ceiling_foot[window], 0.0, 1.0)
        coverage *= on_ceiling[window]
        patch = image[(slice(None),) + window]
        patch += coverage[None] * (colour[:, None, None] - patch)

    def _draw_ceiling_items(self, image, map_x, map_y, on_ceiling, x, y, yaw):
        scene = self.scene
        z = scene.ceiling_height
        panel_colour = scene.panel_colour.astype(np.float32)
        for rect in scene.light_panels:
            self._draw_rectangle(image, map_x, map_y, on_ceiling, rect, panel_colour, x, y, yaw)
        for rect, colour in scene.posters:
            self._draw_rectangle(image, map_x, map_y, on_ceiling, rect,
                                 colour.astype(np.float32), x, y, yaw)

        fixture_colour = scene.fixture_colour.astype(np.float32)
        for fixture in scene.fixtures:
            centre = fixture.position
            boundary = np.column_stack([centre + fixture.radius * self._circle,
                                        np.full(len(self._circle), z)])
            window = self._window(boundary, x, y, yaw)
            if window is None:
                continue
            distance = np.hypot(map_x[window] - centre[0], map_y[window] - centre[1]) \
                - fixture.radius
            coverage = np.clip(0.5 - distance / self._ceiling_foot[window], 0.0, 1.0)
            coverage *= on_ceiling[window]
            patch = image[(slice(None),) + window]
            patch += coverage[None] * (fixture_colour[:, None, None] - patch)

    def _draw_spheres(self, image, x, y, yaw):
        scene = self.scene
        lens = self._lens(x, y, yaw)
        spheres = sorted(scene.beacons + scene.decoys,
                         key=lambda sph: -np.linalg.norm(sph.position - lens))  # far first
        for sphere in spheres:
            direction, alpha = self.sphere_view(sphere.position, sphere.radius, x, y, yaw)
            first, second = _perpendicular_basis(direction)
            silhouette = (math.cos(alpha) * direction
                          + math.sin(alpha) * (self._circle[:, :1] * first
                                               + self._circle[:, 1:] * second))
            # Silhouette directions scaled to points around the sphere, then windowed.
            distance = np.linalg.norm(sphere.position - lens)
            boundary = lens + (silhouette * distance) @ _rotation(yaw).T
            window = self._window(boundary, x, y, yaw)
            if window is None:
                continue
            cosine = self.rays[window] @ direction
            angle = np.arccos(np.clip(cosine, -1.0, 1.0))
            coverage = np.clip(0.5 - (angle - alpha) / self.pixel_angle[window], 0.0, 1.0)
            patch = image[(slice(None),) + window]
            patch += coverage[None].astype(np.float32) * (
                sphere.colour.astype(np.float32)[:, None, None] - patch)

    def _draw_occluders(self, image, x, y, yaw, t):
        scene = self.scene
        for occluder in scene.occluders:
            centre = occluder.position_at(t)
            if centre is None:
                continue
            rise = occluder.height - scene.lens_height
            boundary = np.column_stack([centre + occluder.radius * self._circle,
                                        np.full(len(self._circle), occluder.height)])
            window = self._window(boundary, x, y, yaw)
            if window is None:
                continue
            lens = self._lens(x, y, yaw)
            rel = (np.array([centre[0] - lens[0], centre[1] - lens[1], 0.0])
                   @ _rotation(yaw))[:2]
            offset = rise * self.plane_offset[window]
            distance = np.hypot(offset[..., 0] - rel[0], offset[..., 1] - rel[1]) - occluder.radius
            coverage = np.clip(0.5 - distance / (rise * self.plane_footprint[window]), 0.0, 1.0)
            patch = image[(slice(None),) + window]
            patch += coverage[None].astype(np.float32) * (
                occluder.colour.astype(np.float32)[:, None, None] - patch)

    def render_radiance(self, x, y, yaw, t=0.0):
        """
        Render noise-free float32 (3, H, W) channel-planar B, G, R radiance.

        Before vignetting and exposure; planar because broadcasting an (H, W) map over interleaved
        channels is slow.
        """
        image, map_x, map_y, on_ceiling = self._background(x, y, yaw)
        self._draw_ceiling_items(image, map_x, map_y, on_ceiling, x, y, yaw)
        self._draw_spheres(image, x, y, yaw)
        self._draw_occluders(image, x, y, yaw, t)
        return image

    def blur_subframes(self, velocity):
        """How many sub-frames the exposure needs for this (vx, vy, yaw_rate) velocity."""
        scene = self.scene
        if not scene.motion_blur or scene.exposure_time <= 0:
            return 1
        vx, vy, yaw_rate = (float(v) for v in velocity)
        travel_px = scene.exposure_time * (
            abs(yaw_rate) * self.model.max_radius
            + math.hypot(vx, vy) * self.model.f / max(self._lowest_object, 0.05))
        return int(min(max(math.ceil(travel_px / scene.blur_step_px), 1),
                       scene.max_blur_subframes))

    def render(self, pose_x, pose_y, yaw, t=0.0, velocity=(0.0, 0.0, 0.0), noise=True):
        """
        bgr8 (H, W, 3) uint8 frame of the robot at (pose_x, pose_y, yaw) at time t (s).

        ``velocity`` = (vx, vy, yaw_rate) in the map frame (m/s, rad/s) drives the motion blur
        over the exposure centred on t. Noise is seeded by the scene seed and t, so rendering the
        same pose at the same time gives the same bytes.
        """
        scene = self.scene
        values = (pose_x, pose_y, yaw, t) + tuple(velocity)
        if len(velocity) != 3 or not all(math.isfinite(float(v)) for v in values):
            raise ValueError('pose, time and velocity must be finite numbers')
        count = self.blur_subframes(velocity)
        if count == 1:
            radiance = self.render_radiance(pose_x, pose_y, yaw, t)
        else:
            vx, vy, yaw_rate = (float(v) for v in velocity)
            radiance = None
            for tau in np.linspace(-0.5, 0.5, count) * scene.exposure_time:
                frame = self.render_radiance(pose_x + vx * tau, pose_y + vy * tau,
                                             yaw + yaw_rate * tau, t + tau)
                radiance = frame if radiance is None else radiance + frame
            radiance *= np.float32(1.0 / count)
        gain = self._vignette * np.float32(scene.gain_at(t))
        radiance *= gain[None]
        if noise and scene.noise_sigma > 0:
            rng = np.random.default_rng([scene.seed, int(round(abs(t) * 1e6)), int(t < 0)])
            draws = np.frombuffer(rng.bytes(2 * radiance.size), dtype='<u2').reshape(
                radiance.shape)
            radiance += self._noise_table[draws]     # the table carries the +0.5 rounding
        else:
            radiance += np.float32(0.5)
        np.clip(radiance, 0.0, 255.0, out=radiance)
        planes = radiance.astype(np.uint8)
        planes *= self._field_u8
        return cv2.merge([planes[0], planes[1], planes[2]])

    # ---------------------------------------------------------------- truth
    def beacon_truth(self, pose_x, pose_y, yaw, t=0.0):
        """
        (n_beacons, 3) [u, v, visible_fraction] in beacon order.

        (u, v) is the exact projection of the sphere centre (NaN when the centre lies outside
        the field); visible_fraction is the share of the sphere's solid-angle disc that lies in
        the field and is not hidden by an occluder.
        """
        scene = self.scene
        out = np.full((len(scene.beacons), 3), np.nan)
        lens = self._lens(pose_x, pose_y, yaw)
        rotation = _rotation(yaw)
        for i, beacon in enumerate(scene.beacons):
            direction, alpha = self.sphere_view(beacon.position, beacon.radius,
                                                pose_x, pose_y, yaw)
            optical = self._lens_optical(direction[None, :])
            if math.acos(max(-1.0, min(1.0, optical[0, 2]))) <= self.model.max_incidence:
                out[i, :2] = self.model.ray_to_pixel(optical)[0]
            samples = self._cone_directions(direction, alpha, self._cone)
            visible = np.arccos(np.clip(self._lens_optical(samples)[:, 2], -1, 1)) \
                <= self.model.max_incidence
            samples_map = samples @ rotation.T
            for occluder in scene.occluders:
                centre = occluder.position_at(t)
                if centre is None:
                    continue
                reach = (occluder.height - lens[2]) / np.maximum(samples_map[:, 2], 1e-9)
                hit = lens[:2] + reach[:, None] * samples_map[:, :2]
                visible &= np.hypot(hit[:, 0] - centre[0], hit[:, 1] - centre[1]) > occluder.radius
            out[i, 2] = float(np.mean(visible))
        return out
