"""
The calibration file: versioned, human-readable YAML plus a sibling .npz for the SVR arrays.

Layout (``schema_version: 3``; versions 1 and 2, odd-polynomial only, still load)::

    schema_version: 3
    kind: omni_calib/fisheye_calibration
    created: '2026-...'
    camera_model: {model: odd_polynomial_equidistant, f, cx, cy, k: [...], width, height,
                   max_incidence_deg}          # the radius->incidence model (FisheyeModel)
              or {model: double_sphere, fx, fy, cx, cy, xi, alpha, width, height,
                  max_incidence_deg}           # DoubleSphereModel (checkerboard calibration)
    camera_model_covariance: {parameters: [...], matrix: [[...]]}  # optional, the fit's
                                               # (omni_calib.calibration_uncertainty)
    lens_centre: {cx, cy, sigma_px: [sx, sy], n_lines, ...}     # optional, from the cylinder
    svr: {arrays: NAME.npz, f_ideal, ideal_centre: [x, y]}    # optional, SVR as plain arrays
    figures: {...}                                             # what the calibration measured

Loading uses ``omni_common.safe_files`` (regular files only, ``yaml.safe_load`` with bounded
nesting) and ``np.load(allow_pickle=False)`` only, checks the schema, the
types, shapes and ranges, and raises ``CalibrationFileError`` whose message says what is wrong.
"""
import datetime
import math
import os

import numpy as np
import yaml

from omni_calib.calibration_uncertainty import SECTION as COVARIANCE_SECTION
from omni_calib.calibration_uncertainty import covariance_section, validate_covariance_section
from omni_calib.double_sphere import MODEL_NAME as DOUBLE_SPHERE, DoubleSphereModel
from omni_calib.fisheye_model import FisheyeModel
from omni_common.plain_data import to_plain
from omni_common.safe_files import SafeFileError, load_yaml_file, open_regular_file

SCHEMA_VERSION = 3
# 2: the SVR may learn the residual of the radial model (svr arrays carry base_model).
# 3: camera_model.model may also be double_sphere (chosen by the checkerboard calibration).
READABLE_SCHEMA_VERSIONS = (1, 2, 3)
KIND = 'omni_calib/fisheye_calibration'
MAX_FILE_BYTES = 4 * 1024 * 1024
MAX_SUPPORT_VECTORS = 200000


class CalibrationFileError(ValueError):
    """A calibration file is missing, unreadable or malformed; the message says which and why."""


def npz_path_for(path):
    root, _ = os.path.splitext(path)
    return root + '.svr.npz'


def save_calibration(path, camera_model, svr=None, lens_centre=None,
                     figures=None, overwrite=False, covariance=None):
    """
    Write the YAML (and the .npz when there is an SVR). Refuses to replace files unless told.

    ``covariance``: the (n, n) covariance of ``camera_model``'s parameters, when the fit knows it.
    """
    npz_path = npz_path_for(path) if svr is not None else None
    for target in filter(None, (path, npz_path)):
        if os.path.exists(target) and not overwrite:
            raise FileExistsError('%s exists; refusing to overwrite it (use --force)' % target)
    now = datetime.datetime.now(datetime.timezone.utc)
    document = {'schema_version': SCHEMA_VERSION, 'kind': KIND,
                'created': now.isoformat(timespec='seconds'),
                'camera_model': camera_model.to_dict()}
    if covariance is not None:
        document[COVARIANCE_SECTION] = covariance_section(camera_model, covariance)
    if lens_centre is not None:
        document['lens_centre'] = lens_centre
    if svr is not None:
        document['svr'] = {'arrays': os.path.basename(npz_path), 'f_ideal': float(svr.f_ideal),
                           'ideal_centre': [float(c) for c in svr.centre]}
        np.savez(npz_path, **svr.to_arrays())
    if figures is not None:
        document['figures'] = figures
    with open(path, 'w') as stream:
        stream.write('# omni_calib fisheye calibration (see omni_calib/calibration_file.py)\n')
        yaml.safe_dump(to_plain(document), stream, sort_keys=False, default_flow_style=None)
    return path


class Calibration:
    def __init__(self, camera_model, svr=None, lens_centre=None, figures=None, document=None,
                 uncertainty=None):
        self.camera_model = camera_model
        self.uncertainty = uncertainty      # PixelUncertainty, or None when the file has none
        self.svr = svr
        self.lens_centre = lens_centre
        self.figures = figures or {}
        self.document = document or {}


def _number(mapping, key, where, low, high, integer=False):
    if key not in mapping:
        raise CalibrationFileError('%s: missing field %r' % (where, key))
    value = mapping[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CalibrationFileError('%s.%s must be a number, got %r' % (where, key, value))
    if integer and int(value) != value:
        raise CalibrationFileError('%s.%s must be an integer, got %r' % (where, key, value))
    if not (math.isfinite(value) and low <= value <= high):
        raise CalibrationFileError('%s.%s = %r is outside [%g, %g]'
                                   % (where, key, value, low, high))
    return int(value) if integer else float(value)


def _validate_odd_polynomial(data, where, width, height, max_incidence):
    f = _number(data, 'f', where, 1.0, 1e5)
    cx = _number(data, 'cx', where, 0.0, width)
    cy = _number(data, 'cy', where, 0.0, height)
    k = data.get('k', [])
    if not isinstance(k, list) or len(k) > 8 or not all(
            isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c)
            and abs(c) < 10 for c in k):
        raise CalibrationFileError('%s.k must be a list of at most 8 finite numbers below 10 in '
                                   'magnitude' % where)
    return FisheyeModel(f, cx, cy, k=k, width=width, height=height,
                        max_incidence=math.radians(max_incidence))


def _validate_double_sphere(data, where, width, height, max_incidence):
    fx = _number(data, 'fx', where, 1.0, 1e5)
    fy = _number(data, 'fy', where, 1.0, 1e5)
    cx = _number(data, 'cx', where, 0.0, width)
    cy = _number(data, 'cy', where, 0.0, height)
    xi = _number(data, 'xi', where, -0.99, 2.99)
    alpha = _number(data, 'alpha', where, 0.01, 0.99)
    return DoubleSphereModel(fx, fy, cx, cy, xi, alpha, width=width, height=height,
                             max_incidence=math.radians(max_incidence))


CAMERA_MODELS = {'odd_polynomial_equidistant': _validate_odd_polynomial,
                 DOUBLE_SPHERE: _validate_double_sphere}


def validate_camera_model(data, where='camera_model'):
    """
    Build the camera model of a YAML mapping, every field checked.

    ``model`` says which: FisheyeModel or DoubleSphereModel.
    """
    if not isinstance(data, dict):
        raise CalibrationFileError('%s must be a mapping' % where)
    validate = CAMERA_MODELS.get(data.get('model'))
    if validate is None:
        raise CalibrationFileError('%s.model must be one of %s, got %r' % (
            where, ', '.join(repr(m) for m in CAMERA_MODELS), data.get('model')))
    width = _number(data, 'width', where, 16, 20000, integer=True)
    height = _number(data, 'height', where, 16, 20000, integer=True)
    max_incidence = _number(data, 'max_incidence_deg', where, 1.0, 179.0)
    try:
        return validate(data, where, width, height, max_incidence)
    except ValueError as exc:
        if isinstance(exc, CalibrationFileError):
            raise
        raise CalibrationFileError('%s: %s' % (where, exc)) from None


def _load_svr(section, yaml_path):
    from omni_calib.svr_mapping import SvrMapping
    if not isinstance(section, dict):
        raise CalibrationFileError('svr must be a mapping')
    name = section.get('arrays')
    if not isinstance(name, str) or os.path.basename(name) != name or not name.endswith('.npz'):
        raise CalibrationFileError(
            'svr.arrays must be a bare .npz file name next to the YAML, got %r' % (name,))
    npz_path = os.path.join(os.path.dirname(os.path.abspath(yaml_path)), name)
    try:
        with open_regular_file(npz_path) as stream, np.load(stream, allow_pickle=False) as archive:
            arrays = {key: archive[key] for key in archive.files}
    except SafeFileError as exc:
        raise CalibrationFileError('SVR arrays file %s' % exc) from None
    except (ValueError, OSError, EOFError) as exc:
        raise CalibrationFileError('SVR arrays file %s is unreadable or holds non-numeric data: %s'
                                   % (npz_path, exc)) from None
    for direction in ('forward_', 'inverse_'):
        for axis in 'xy':
            sv = arrays.get(direction + 'support_vectors_' + axis)
            dual = arrays.get(direction + 'dual_coef_' + axis)
            if sv is None or dual is None:
                raise CalibrationFileError('%s lacks %ssupport_vectors_%s / dual_coef_%s'
                                           % (npz_path, direction, axis, axis))
            if sv.ndim != 2 or sv.shape[1] != 2 or not (0 < sv.shape[0] <= MAX_SUPPORT_VECTORS):
                raise CalibrationFileError('%s: %ssupport_vectors_%s must be (n, 2), got %s'
                                           % (npz_path, direction, axis, sv.shape))
            if dual.size != sv.shape[0]:
                raise CalibrationFileError('%s: %sdual_coef_%s has %d entries for %d support '
                                           'vectors'
                                           % (npz_path, direction, axis, dual.size, sv.shape[0]))
        for key, size in (('intercept', 2), ('gamma', 2), ('offset', 2), ('scale', 1)):
            value = arrays.get(direction + key)
            if value is None or value.size != size:
                raise CalibrationFileError('%s: %s%s must hold %d numbers'
                                           % (npz_path, direction, key, size))
    for key, value in arrays.items():
        if value.dtype.kind not in 'fiu' or not np.all(np.isfinite(value)):
            raise CalibrationFileError('%s: array %s must be finite numbers' % (npz_path, key))
    if np.any(arrays['forward_gamma'] <= 0) or np.any(arrays['inverse_gamma'] <= 0) or \
            arrays['forward_scale'][0] <= 0 or arrays['inverse_scale'][0] <= 0:
        raise CalibrationFileError('%s: gamma and scale must be positive' % npz_path)
    arrays['f_ideal'] = np.array([_number(section, 'f_ideal', 'svr', 1.0, 1e5)])
    centre = section.get('ideal_centre')
    if not (isinstance(centre, list) and len(centre) == 2
            and all(isinstance(c, (int, float)) for c in centre)):
        raise CalibrationFileError('svr.ideal_centre must be a list [x, y]')
    arrays['ideal_centre'] = np.array(centre, float)
    try:
        return SvrMapping.from_arrays(arrays)
    except ValueError as exc:
        raise CalibrationFileError('%s: %s' % (npz_path, ' '.join(str(exc).split()))) from None


def load_calibration(path, load_svr=True):
    """Read and validate a calibration file. Raises CalibrationFileError with the reason."""
    try:
        document = load_yaml_file(path, max_bytes=MAX_FILE_BYTES)
    except SafeFileError as exc:
        raise CalibrationFileError('calibration file %s' % exc) from None
    if not isinstance(document, dict):
        raise CalibrationFileError('%s: top level must be a mapping with schema_version, got %s'
                                   % (path, type(document).__name__))
    version = document.get('schema_version')
    if version not in READABLE_SCHEMA_VERSIONS:
        raise CalibrationFileError('%s: schema_version must be one of %s, got %r'
                                   % (path,
                                      ', '.join(map(str, READABLE_SCHEMA_VERSIONS)), version))
    if document.get('kind', KIND) != KIND:
        raise CalibrationFileError('%s: kind must be %r, got %r'
                                   % (path, KIND, document.get('kind')))
    if 'camera_model' not in document:
        raise CalibrationFileError('%s: missing section camera_model' % path)
    try:
        model = validate_camera_model(document['camera_model'])
        uncertainty = None
        if document.get(COVARIANCE_SECTION) is not None:
            try:
                uncertainty = validate_covariance_section(document[COVARIANCE_SECTION], model)
            except ValueError as exc:
                raise CalibrationFileError(str(exc)) from None
        svr = None
        if load_svr and document.get('svr') is not None:
            svr = _load_svr(document['svr'], path)
    except CalibrationFileError as exc:
        raise CalibrationFileError('%s: %s' % (path, exc)) from None
    return Calibration(model, svr, document.get('lens_centre'), document.get('figures'), document,
                       uncertainty)


def load_camera_model(path):
    """Read the camera model (pixel_to_ray / ray_to_pixel) of a calibration file, any family."""
    return load_calibration(path, load_svr=False).camera_model
