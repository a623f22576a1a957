"""
A camera model seen through its mounting: rays in the levelled optical frame (no rclpy).

``MountedCamera(model, mounting)`` has the camera-model interface (``pixel_to_ray``,
``ray_to_pixel``; everything else is the lens's own), but its rays are in the optical frame of
an ideally mounted lens: the contract's axes on base_link (z straight up, image right = base +y).
So everything that turns pixels into directions on the robot (the solver's observations, the
detector's geometry check, the motion prediction, the rectified views) sees a levelled lens
that looks exactly along base_link's axes, and only the lens offset is left for the solver.
Properties of the lens itself (its principal point, radial model, field) stay the lens's: the
blob-centroid correction and the calibration's error model use the bare model.
"""
import numpy as np

from omni_calib.fisheye_model import BASE_FROM_OPTICAL, OPTICAL_FROM_BASE


class MountedCamera:
    """``model``'s pixels <-> rays in the levelled optical frame of ``mounting``."""

    def __init__(self, model, mounting):
        self.lens = model
        self.mounting = mounting
        # levelled_from_lens in optical axes: optical <- base <- lens(base axes) <- optical
        self.rotation = OPTICAL_FROM_BASE @ mounting.rotation() @ BASE_FROM_OPTICAL

    def __getattr__(self, name):
        # the lens's own properties (f, cx, cy, width, height, max_incidence, in_field, ...)
        if name in ('lens', 'mounting', 'rotation'):
            raise AttributeError(name)
        return getattr(self.lens, name)

    def pixel_to_ray(self, pixels):
        """(..., 2) pixels -> (..., 3) unit rays in the levelled optical frame."""
        return self.lens.pixel_to_ray(pixels) @ self.rotation.T

    def ray_to_pixel(self, rays):
        """(..., 3) rays in the levelled optical frame -> (..., 2) pixels."""
        return self.lens.ray_to_pixel(np.asarray(rays, dtype=float) @ self.rotation)

    def __repr__(self):
        return 'MountedCamera(%r, %r)' % (self.lens, self.mounting)


def mounted(model, mounting):
    """Return ``model`` seen through ``mounting``: the bare model when the lens is not turned."""
    if mounting is None or not mounting.tilted:
        return model
    return MountedCamera(model, mounting)


def bare_lens(model):
    """Return the lens model under a MountedCamera (or ``model`` itself)."""
    return model.lens if isinstance(model, MountedCamera) else model
