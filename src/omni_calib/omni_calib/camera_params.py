"""
The camera-model parameters every image-geometry node declares, and the model they give.

One table so the rectifier, the detector and the localizer agree on names, ranges and defaults
(the simulator's true lens) and a whole-graph parameter file can set them once under ``/**``;
the lens's mounting on the robot (omni_common.mounting) belongs to it.
"""
import math

from omni_common.mounting import MOUNTING_PARAMETERS, Mounting
from omni_common.params import ParameterError, ParamSpec

from omni_calib.calibration_file import load_calibration, load_camera_model
from omni_calib.fisheye_model import FULL_FIELD_DEG, NOMINAL_LENS, FisheyeModel
from omni_calib.mounted_camera import mounted

# The camera's optical frame (z up along the optical axis, image right = base +y).
OPTICAL_FRAME = 'omni_camera_optical_frame'

CAMERA_PARAMETERS = [
    ParamSpec('calibration_file', '',
              'camera calibration YAML written by `calibrate`; empty: use the camera_* '
              'parameters'),
    ParamSpec('camera_f', NOMINAL_LENS['f'], 'nominal lens focal length, px/rad', 10.0, 10000.0),
    ParamSpec('camera_cx', NOMINAL_LENS['cx'], 'nominal principal point u, px', 0.0, 20000.0),
    ParamSpec('camera_cy', NOMINAL_LENS['cy'], 'nominal principal point v, px', 0.0, 20000.0),
    ParamSpec('camera_k', list(NOMINAL_LENS['k']),
              'nominal radial coefficients k1.. of r = f w (1 + k1 w^2 + k2 w^4 + ...)',
              -10.0, 10.0),
    ParamSpec('image_width', NOMINAL_LENS['width'],
              'image width the lens model describes, px', 16, 20000),
    ParamSpec('image_height', NOMINAL_LENS['height'],
              'image height the lens model describes, px', 16, 20000),
    ParamSpec('camera_max_incidence_deg', FULL_FIELD_DEG / 2.0,
              'half field of view of the nominal lens, deg', 10.0, 179.0),
] + MOUNTING_PARAMETERS


def camera_model_from_parameters(values):
    """Return the FisheyeModel of a calibration file, or the nominal one; ParameterError if bad."""
    try:
        if values.calibration_file:
            return load_camera_model(values.calibration_file)
        return FisheyeModel(values.camera_f, values.camera_cx, values.camera_cy, values.camera_k,
                            values.image_width, values.image_height,
                            math.radians(values.camera_max_incidence_deg))
    except (OSError, ValueError) as exc:
        raise ParameterError('camera model: %s' % ' '.join(str(exc).split())) from None


def mounting_from_parameters(values):
    """Return the lens's Mounting (omni_common.mounting) from the parameter namespace."""
    try:
        return Mounting.from_parameters(values)
    except ValueError as exc:
        raise ParameterError('mounting: %s' % exc) from None


def mounted_camera_from_parameters(values):
    """
    Return the camera model seen through the mounting: rays in the levelled optical frame.

    The bare lens (camera_model_from_parameters) when the lens is not tilted or turned.
    """
    return mounted(camera_model_from_parameters(values), mounting_from_parameters(values))


def calibration_uncertainty_from_parameters(values):
    """
    Return the CovarianceGrid of the calibration file's parameter covariance, or None.

    None for the nominal lens and for a file that does not record a covariance.
    """
    from omni_calib.calibration_uncertainty import CovarianceGrid
    if not values.calibration_file:
        return None
    try:
        calibration = load_calibration(values.calibration_file, load_svr=False)
    except (OSError, ValueError) as exc:
        raise ParameterError('camera model: %s' % ' '.join(str(exc).split())) from None
    if calibration.uncertainty is None:
        return None
    model = calibration.camera_model
    return CovarianceGrid(calibration.uncertainty, model.width, model.height)


def image_size_mismatch(model, width, height):
    """Return why a ``width`` x ``height`` image cannot come from ``model``'s camera, or ''."""
    if (int(width), int(height)) == (int(model.width), int(model.height)):
        return ''
    return ('image %dx%d does not match the camera model %dx%d (image_width, image_height or '
            'the calibration file)' % (width, height, model.width, model.height))
