"""
Beacon-map consistency of image candidates: which (A, B) pixel pair can be the two beacons.

Colour alone cannot tell a beacon from a same-hue decoy. The geometry can: a candidate pixel gives
a ray (the camera model's pixel_to_ray, any family), the ray's incidence angle omega and the
beacon's known height above the lens give its horizontal range rho = (h - v) tan(omega) (paper
§4.3, eq. 10 with the NOTES.md correction), and two ranges with the azimuth difference dphi
between the rays imply the horizontal distance between the two beacons,

    d^2 = rho_A^2 + rho_B^2 - 2 rho_A rho_B cos(dphi),

which must match the map's spacing whatever the robot's pose. The mismatch is scored against its
own uncertainty: a pixel error of ``pixel_sigma`` along the image radius moves rho by
(h - v) / cos^2(omega) * domega/dr, which grows fast toward the rim, so the same tolerance in
metres would be far too strict there and far too loose near the centre. Everything is vectorised
over all candidate pairs. No rclpy here.
"""
from dataclasses import dataclass

import numpy as np

from omni_calib.fisheye_model import NOMINAL_LENS, FisheyeModel
from omni_common.beacon_map import PAPER_BEACONS, PAPER_LENS_HEIGHT
from omni_common.params import ParamSpec, default_values

# Rays this close to the horizon (or above it) cannot see a ceiling beacon with a finite range.
MAX_USABLE_INCIDENCE = np.radians(88.0)

# The beacon_detector node declares these; PairConsistency takes its defaults from them.
GEOMETRY_PARAMETERS = [
    ParamSpec('geometry_pixel_sigma', 1.5, 'pixel error assumed along the image radius when '
              'checking the beacon spacing (detection + calibration), px', 0.01, 50.0),
    ParamSpec('geometry_distance_sigma', 0.05, 'spacing error assumed besides the pixel error '
              '(beacon positions, lens height), m', 0.001, 5.0),
    ParamSpec('geometry_gate', 3.0,
              'spacing mismatch, in sigmas, beyond which a pairing is rejected', 0.5, 100.0),
]
_GEOMETRY_DEFAULTS = default_values(GEOMETRY_PARAMETERS)


def nominal_camera_model():
    return FisheyeModel(**NOMINAL_LENS)


@dataclass
class BeaconMap:
    """Beacon positions in the map (m) by name, and the lens height above the floor (m)."""

    positions: dict            # name -> (x, y, z)
    lens_height: float

    def __post_init__(self):
        positions = {}
        for name, xyz in self.positions.items():
            xyz = np.asarray(xyz, dtype=float).ravel()
            if xyz.size != 3 or not np.all(np.isfinite(xyz)):
                raise ValueError('beacon %r position must be three finite numbers (x, y, z) in m'
                                 % name)
            positions[name] = xyz
        self.positions = positions
        if not np.isfinite(self.lens_height) or self.lens_height < 0:
            raise ValueError('lens_height must be a finite non-negative number of metres')
        for name, xyz in positions.items():
            if xyz[2] <= self.lens_height:
                raise ValueError('beacon %r (z = %.3f m) must be above the lens (%.3f m)'
                                 % (name, xyz[2], self.lens_height))

    def spacing(self, name_a, name_b):
        """Known horizontal distance between two beacons (m)."""
        return float(np.hypot(*(self.positions[name_b][:2] - self.positions[name_a][:2])))

    def height_above_lens(self, name):
        return float(self.positions[name][2] - self.lens_height)


class PairConsistency:
    """Scores candidate pixel pairs against the beacon map through the camera model."""

    def __init__(self, camera_model, beacon_map,
                 pixel_sigma=_GEOMETRY_DEFAULTS.geometry_pixel_sigma,
                 distance_sigma=_GEOMETRY_DEFAULTS.geometry_distance_sigma,
                 gate=_GEOMETRY_DEFAULTS.geometry_gate):
        if not (pixel_sigma > 0 and distance_sigma > 0 and gate > 0):
            raise ValueError('pixel_sigma, distance_sigma and gate must be positive')
        self.model = camera_model
        self.map = beacon_map
        self.pixel_sigma = float(pixel_sigma)
        self.distance_sigma = float(distance_sigma)
        self.gate = float(gate)

    def knows(self, name):
        return name in self.map.positions

    def ranges(self, name, pixels):
        """
        Map (N, 2) pixels of beacon ``name`` to horizontal range rho (m), sigma (m), azimuth (rad).

        rho is NaN where the ray cannot reach a ceiling beacon.
        """
        pixels = np.asarray(pixels, dtype=float).reshape(-1, 2)
        du, dv = pixels[:, 0] - self.model.cx, pixels[:, 1] - self.model.cy
        radius = np.hypot(du, dv)
        # Incidence from the model's own unprojection (any model family), and d omega / d r by
        # a central difference along the radial direction.
        step = 0.25
        direction = np.where((radius > 1e-9)[:, None],
                             np.stack([du, dv], -1) / np.maximum(radius, 1e-9)[:, None],
                             np.array([1.0, 0.0]))
        inward = np.minimum(step, radius)          # one-sided at the principal point
        probes = np.concatenate([pixels, pixels + step * direction,
                                 pixels - inward[:, None] * direction])
        rays = self.model.pixel_to_ray(probes)
        incidences = np.arccos(np.clip(rays[:, 2], -1.0, 1.0))
        omega, outer, inner = incidences.reshape(3, -1)
        domega_dr = np.abs(outer - inner) / (step + inward)
        height = self.map.height_above_lens(name)
        usable = np.isfinite(omega) & (omega < MAX_USABLE_INCIDENCE)
        safe = np.where(usable, omega, 0.0)
        rho = np.where(usable, height * np.tan(safe), np.nan)
        rho_sigma = height / np.cos(safe) ** 2 * domega_dr * self.pixel_sigma
        # The azimuth in the optical frame: a rotation of base_link's, so differences are kept.
        azimuth = np.arctan2(rays[:len(pixels), 1], rays[:len(pixels), 0])
        return rho, rho_sigma, azimuth

    def normalised_errors(self, name_a, pixels_a, name_b, pixels_b):
        """(Na, Nb) |implied - known spacing| / sigma for every pair; inf where unusable."""
        rho_a, sig_a, az_a = self.ranges(name_a, pixels_a)
        rho_b, sig_b, az_b = self.ranges(name_b, pixels_b)
        ra, rb = rho_a[:, None], rho_b[None, :]
        cos_dphi = np.cos(az_a[:, None] - az_b[None, :])
        implied = np.sqrt(np.maximum(ra ** 2 + rb ** 2 - 2.0 * ra * rb * cos_dphi, 0.0))
        safe = np.maximum(implied, 1e-6)
        # First-order propagation of the two range errors into the implied distance.
        dd_da = (ra - rb * cos_dphi) / safe
        dd_db = (rb - ra * cos_dphi) / safe
        sigma = np.sqrt((dd_da * sig_a[:, None]) ** 2 + (dd_db * sig_b[None, :]) ** 2
                        + self.distance_sigma ** 2)
        error = np.abs(implied - self.map.spacing(name_a, name_b)) / sigma
        return np.where(np.isfinite(error), error, np.inf)

    def consistent(self, normalised_error):
        return np.asarray(normalised_error) <= self.gate


def paper_consistency(**kwargs):
    """Build the PairConsistency of the paper's setup (beacons a, b; nominal lens)."""
    return PairConsistency(nominal_camera_model(),
                           BeaconMap(PAPER_BEACONS, PAPER_LENS_HEIGHT), **kwargs)
