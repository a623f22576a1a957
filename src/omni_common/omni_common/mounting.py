"""
How the lens sits on the robot: its offset from base_link, its tilt and its image yaw (no rclpy).

The lens frame has base_link's axes when the lens is mounted ideally (the paper's setup: on the
rotation axis, optical axis straight up, image top = robot forward); the optical frame is the
lens frame with the contract's axis swap (omni_calib.fisheye_model.optical_to_base). A real
mounting turns the lens frame by

    base_from_lens = R_y(pitch) R_x(roll) R_z(image_yaw)

so the optical axis points along R_y(pitch) R_x(roll) e_z (pitch > 0 leans it toward base +x,
roll > 0 toward base -y: the tilt is told in base_link's axes whatever the image yaw), and the
image's up direction turns by image_yaw counter-clockwise from base +x. The lens centre is at
(lens_offset_x, lens_offset_y, lens_height) in base_link.
"""
import math
from dataclasses import dataclass

import numpy as np

from omni_common.params import ParamSpec

MOUNTING_PARAMETERS = [
    ParamSpec('lens_offset_x', 0.0, "the lens centre's offset from base_link's origin along "
              'base +x (forward), m', -2.0, 2.0),
    ParamSpec('lens_offset_y', 0.0, "the lens centre's offset from base_link's origin along "
              'base +y (left), m', -2.0, 2.0),
    ParamSpec('lens_roll_deg', 0.0, 'tilt of the optical axis about base +x (positive leans it '
              'toward base -y), deg', -30.0, 30.0),
    ParamSpec('lens_pitch_deg', 0.0, 'tilt of the optical axis about base +y (positive leans it '
              'toward base +x), deg', -30.0, 30.0),
    ParamSpec('image_yaw_deg', 0.0, "turn of the image's up direction from base +x, "
              'counter-clockwise seen from above, deg', -180.0, 180.0),
]
MOUNTING_NAMES = tuple(spec.name for spec in MOUNTING_PARAMETERS)


def _rotation_x(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rotation_y(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rotation_z(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Mounting:
    """The lens's offset (m) in base_link and its tilt and image yaw (deg)."""

    lens_offset_x: float = 0.0
    lens_offset_y: float = 0.0
    lens_roll_deg: float = 0.0
    lens_pitch_deg: float = 0.0
    image_yaw_deg: float = 0.0

    def __post_init__(self):
        for name in MOUNTING_NAMES:
            if not math.isfinite(getattr(self, name)):
                raise ValueError('mounting %s must be a finite number' % name)

    @classmethod
    def from_parameters(cls, values):
        """Read the MOUNTING_PARAMETERS of a value namespace (absent ones: ideal)."""
        return cls(**{name: float(getattr(values, name, 0.0)) for name in MOUNTING_NAMES})

    def to_parameters(self):
        """Return {parameter name: value}, as a parameter file holds them."""
        return {name: float(getattr(self, name)) for name in MOUNTING_NAMES}

    @property
    def offset(self):
        """Return the lens centre's (x, y) in base_link, m."""
        return (self.lens_offset_x, self.lens_offset_y)

    @property
    def tilted(self):
        """Whether the lens frame is turned at all (tilt or image yaw)."""
        return any((self.lens_roll_deg, self.lens_pitch_deg, self.image_yaw_deg))

    @property
    def ideal(self):
        """Whether this is the paper's mounting: centred and vertical, image top forward."""
        return not self.tilted and self.offset == (0.0, 0.0)

    def rotation(self):
        """Return base_from_lens (3, 3): lens-frame vectors to base_link."""
        return (_rotation_y(math.radians(self.lens_pitch_deg))
                @ _rotation_x(math.radians(self.lens_roll_deg))
                @ _rotation_z(math.radians(self.image_yaw_deg)))

    def lens_pose(self, x, y, yaw):
        """Return the lens centre's map (x, y) and the heading for a base_link pose (arrays ok)."""
        cos_yaw, sin_yaw = np.cos(yaw), np.sin(yaw)
        ox, oy = self.offset
        return x + cos_yaw * ox - sin_yaw * oy, y + sin_yaw * ox + cos_yaw * oy, yaw

    def base_pose(self, lens_x, lens_y, yaw):
        """Return base_link's map (x, y) and heading from the lens centre's (lens_pose undone)."""
        cos_yaw, sin_yaw = np.cos(yaw), np.sin(yaw)
        ox, oy = self.offset
        return lens_x - cos_yaw * ox + sin_yaw * oy, lens_y - sin_yaw * ox - cos_yaw * oy, yaw

    def base_from_lens_jacobian(self, yaw):
        """d(base x, y, yaw) / d(lens x, y, yaw) at heading ``yaw``: (..., 3, 3) for (...)."""
        yaw = np.asarray(yaw, dtype=float)
        cos_yaw, sin_yaw = np.cos(yaw), np.sin(yaw)
        ox, oy = self.offset
        jacobian = np.broadcast_to(np.eye(3), yaw.shape + (3, 3)).copy()
        jacobian[..., 0, 2] = sin_yaw * ox + cos_yaw * oy
        jacobian[..., 1, 2] = -cos_yaw * ox + sin_yaw * oy
        return jacobian


IDEAL_MOUNTING = Mounting()
