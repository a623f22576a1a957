"""
The camera model's error at a frame's beacons, jointly (issue 11.3, "the calibration's").

A lens model errs the same way for every beacon it images: an error of its parameters moves
all their images at once, and a radial model's misfit is a function of the image radius, so
two beacons imaged at similar radii are off alike. Treated as independent per beacon, such an
error is averaged down where it adds up and counted where it cancels: the pose covariance
is wrong in both directions (the map-y error, which a common radial error moves, too small;
the error along the beacon line, which it hardly moves, too large).

Two parts, as a covariance between the pixels p and q of two beacons (px^2):
- the parameter uncertainty the calibration file records (omni_calib.calibration_uncertainty):
  J_p S J_q';
- the radial model's misfit, ``pixel_sigma_radial`` along the image radius only (a radial model
  errs in radius, not in azimuth), correlated over ``pixel_sigma_radial_length``:
  sigma^2 exp(-(r_p - r_q)^2 / (2 l^2)) u_p u_q', u the unit radial direction.
The localizer adds the diagonal blocks to each track's covariance (the solver weighs each
beacon with them) and the solver passes the off-diagonal ones through its gains into the pose
covariance (PoseSolver.solve_frame's ``cross_cov``).
"""
import numpy as np


class CalibrationError:
    """The joint pixel covariance of a camera model's error at N pixels."""

    def __init__(self, camera_model, uncertainty=None, radial_sigma=0.0, radial_length=50.0):
        """
        Describe ``camera_model``'s error.

        ``uncertainty``: omni_calib's CovarianceGrid of the calibration's parameter covariance
        (None: not known); ``radial_sigma`` (px) and ``radial_length`` (px): the misfit.
        """
        self.cx, self.cy = float(camera_model.cx), float(camera_model.cy)
        self.uncertainty = uncertainty
        self.radial_sigma = float(radial_sigma)
        self.radial_length = float(radial_length)

    def between(self, first, second):
        """Return the (2, 2) covariance (px^2) of the model's errors at two pixels."""
        return self.joint([first, second])[0, 1]

    def joint(self, pixels):
        """Return the (N, N, 2, 2) covariance between every two of (N, 2) pixels (0 if NaN)."""
        pixels = np.asarray(pixels, dtype=float).reshape(-1, 2)
        n = len(pixels)
        joint = np.zeros((n, n, 2, 2))
        finite = np.flatnonzero(np.isfinite(pixels).all(axis=1))
        if not finite.size:
            return joint
        at = pixels[finite]
        block = np.zeros((len(at), len(at), 2, 2))
        if self.uncertainty is not None:
            jacobians = np.array([self.uncertainty.jacobian_at(u, v) for u, v in at])
            block += np.einsum('iak,kl,jbl->ijab', jacobians, self.uncertainty.covariance,
                               jacobians)
        if self.radial_sigma > 0.0:
            offset = at - (self.cx, self.cy)
            radius = np.hypot(offset[:, 0], offset[:, 1])
            off_centre = radius > 0.0
            unit = np.zeros_like(offset)
            unit[off_centre] = offset[off_centre] / radius[off_centre, None]
            gap = radius[:, None] - radius[None, :]
            if self.radial_length > 0.0:
                correlation = np.exp(-0.5 * (gap / self.radial_length) ** 2)
            else:
                correlation = (gap == 0.0).astype(float)
            block += self.radial_sigma ** 2 * correlation[:, :, None, None] \
                * unit[:, None, :, None] * unit[None, :, None, :]
            # at the principal point the radial direction is any: the misfit is isotropic there
            # and not shared with a beacon elsewhere (its unit direction, zero, shares nothing)
            centre = ~off_centre
            block[np.ix_(centre, centre)] += np.eye(2) * self.radial_sigma ** 2
        joint[np.ix_(finite, finite)] = block
        return joint
