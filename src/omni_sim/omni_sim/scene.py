"""
The simulated room as data: loaded from a YAML scene file and validated with clear messages.

A Scene holds the true lens (omni_calib FisheyeModel, or another family from
omni_sim.lens_families), the lens height, the room box, ceiling
tiles / light panels / round fixtures, the beacons, decoys, moving occluders and the sensor
effects. ``Scene.to_dict()`` gives back the plain mapping (safe to dump as YAML), and
``Scene.from_dict(modified)`` builds a variant (the stress scenes are made that way).
No rclpy here.
"""
import copy
import math
import os
from dataclasses import dataclass

import numpy as np

from omni_common.safe_files import SafeFileError, load_yaml_file
from omni_sim.lens_families import lens_from_dict

DEFAULT_SCENE_PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'config',
                                  'paper_room.yaml')


class SceneError(ValueError):
    """The scene file or mapping cannot be used; the message says which field and why."""


def default_scene_path():
    """Return the paper room YAML: source tree config/ or the installed share/omni_sim/config/."""
    path = os.path.abspath(DEFAULT_SCENE_PATH)
    if os.path.isfile(path):
        return path
    try:
        from ament_index_python.packages import get_package_share_directory
        return os.path.join(get_package_share_directory('omni_sim'), 'config', 'paper_room.yaml')
    except Exception:  # noqa: BLE001 - no ament index: report the source-tree path
        return path


@dataclass(frozen=True)
class Sphere:
    name: str
    position: np.ndarray      # (3,) map
    radius: float
    colour: np.ndarray        # (3,) BGR float


@dataclass(frozen=True)
class CeilingDisc:
    position: np.ndarray      # (2,) map x, y on the ceiling
    radius: float


@dataclass(frozen=True)
class Occluder:
    radius: float
    height: float
    colour: np.ndarray
    keyframes: np.ndarray     # (K, 3) [t, x, y]

    def position_at(self, t):
        """(x, y) at time t, or None outside the keyframes' span."""
        times = self.keyframes[:, 0]
        if t < times[0] or t > times[-1]:
            return None
        return np.array([np.interp(t, times, self.keyframes[:, 1]),
                         np.interp(t, times, self.keyframes[:, 2])])


def _number(data, key, where, low=-math.inf, high=math.inf):
    if key not in data:
        raise SceneError('%s lacks required field %r' % (where, key))
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SceneError('%s.%s must be a finite number, got %r' % (where, key, value))
    if not low <= value <= high:
        raise SceneError('%s.%s = %r is outside [%g, %g]' % (where, key, value, low, high))
    return float(value)


def _vector(data, key, where, length, low=-math.inf, high=math.inf):
    if key not in data:
        raise SceneError('%s lacks required field %r' % (where, key))
    value = data[key]
    if not isinstance(value, (list, tuple)) or len(value) != length:
        raise SceneError('%s.%s must be a list of %d numbers, got %r'
                         % (where, key, length, value))
    out = []
    for element in value:
        if isinstance(element, bool) or not isinstance(element, (int, float)) \
                or not math.isfinite(element) or not low <= element <= high:
            raise SceneError('%s.%s has a bad element %r (need finite numbers in [%g, %g])'
                             % (where, key, element, low, high))
        out.append(float(element))
    return np.array(out)


def _mapping(data, key, where):
    value = data.get(key)
    if not isinstance(value, dict):
        raise SceneError('%s.%s must be a mapping' % (where, key))
    return value


def _list(data, key, where):
    value = data.get(key, [])
    if value is None:
        return []
    if not isinstance(value, list):
        raise SceneError('%s.%s must be a list' % (where, key))
    return value


def _colour(data, key, where):
    return _vector(data, key, where, 3, 0.0, 255.0)


_KNOWN_KEYS = {
    'scene': {'camera', 'lens_height', 'mounting', 'room', 'ceiling', 'beacons', 'decoys',
              'occluders', 'sensor'},
    'mounting': {'offset', 'roll_deg', 'pitch_deg', 'image_yaw_deg'},
    'room': {'x_range', 'y_range', 'ceiling_height', 'wall_colour', 'skirting_colour',
             'skirting_height', 'floor_colour'},
    'ceiling': {'tile_size', 'tile_offset', 'tile_colour', 'grout_colour', 'grout_width',
                'panel_colour', 'light_panels', 'fixture_colour', 'fixtures', 'posters'},
    'sensor': {'noise_sigma', 'vignetting', 'exposure_time', 'motion_blur', 'blur_step_px',
               'max_blur_subframes', 'exposure_gain', 'seed'},
}


def _reject_unknown(data, section):
    # A misspelt key would otherwise be ignored silently and its default used.
    unknown = sorted(set(data) - _KNOWN_KEYS[section])
    if unknown:
        raise SceneError('unknown key(s) %s in %s (known: %s)'
                         % (', '.join(map(str, unknown)), section,
                            ', '.join(sorted(_KNOWN_KEYS[section]))))


class Scene:
    """Validated scene. Attributes are numpy arrays / floats; see config/paper_room.yaml."""

    def __init__(self, data):
        if not isinstance(data, dict):
            raise SceneError('scene must be a mapping at the top level')
        _reject_unknown(data, 'scene')
        for section in ('room', 'ceiling', 'sensor', 'mounting'):
            if isinstance(data.get(section), dict):
                _reject_unknown(data[section], section)
        self._data = copy.deepcopy(data)
        try:
            self.model = lens_from_dict(_mapping(data, 'camera', 'scene'))
        except ValueError as exc:
            raise SceneError('scene.camera: %s' % exc) from None
        self.lens_height = _number(data, 'lens_height', 'scene', 0.0, 10.0)
        # How the lens sits on the robot (omni_common.mounting's convention): offset (x, y) of the
        # lens centre in base_link, m; tilt of the optical axis about base x (roll) and y
        # (pitch) and the image's turn about it, deg. Absent: centred and vertical.
        mounting = data.get('mounting') or {}
        if not isinstance(mounting, dict):
            raise SceneError('scene.mounting must be a mapping')
        self.lens_offset = (_vector(mounting, 'offset', 'mounting', 2, -2.0, 2.0)
                            if 'offset' in mounting else np.zeros(2))
        self.lens_tilt_deg = tuple(
            _number(mounting, key, 'mounting', -30.0, 30.0) if key in mounting else 0.0
            for key in ('roll_deg', 'pitch_deg'))
        self.image_yaw_deg = (_number(mounting, 'image_yaw_deg', 'mounting', -180.0, 180.0)
                              if 'image_yaw_deg' in mounting else 0.0)

        room = _mapping(data, 'room', 'scene')
        self.x_range = _vector(room, 'x_range', 'room', 2)
        self.y_range = _vector(room, 'y_range', 'room', 2)
        if not (self.x_range[0] < self.x_range[1] and self.y_range[0] < self.y_range[1]):
            raise SceneError('room.x_range / y_range must be [min, max] with min < max')
        self.ceiling_height = _number(room, 'ceiling_height', 'room', 0.5, 20.0)
        if self.ceiling_height <= self.lens_height:
            raise SceneError('room.ceiling_height must be above lens_height')
        self.wall_colour = _colour(room, 'wall_colour', 'room')
        self.skirting_colour = _colour(room, 'skirting_colour', 'room')
        self.skirting_height = _number(room, 'skirting_height', 'room', 0.0, 2.0)
        self.floor_colour = _colour(room, 'floor_colour', 'room')

        ceiling = _mapping(data, 'ceiling', 'scene')
        self.tile_size = _number(ceiling, 'tile_size', 'ceiling', 0.05, 10.0)
        self.tile_offset = _vector(ceiling, 'tile_offset', 'ceiling', 2)
        self.tile_colour = _colour(ceiling, 'tile_colour', 'ceiling')
        self.grout_colour = _colour(ceiling, 'grout_colour', 'ceiling')
        self.grout_width = _number(ceiling, 'grout_width', 'ceiling', 0.0, self.tile_size / 2)
        self.panel_colour = _colour(ceiling, 'panel_colour', 'ceiling')
        panels = []
        for i, panel in enumerate(_list(ceiling, 'light_panels', 'ceiling')):
            rect = _vector({'p': panel}, 'p', 'ceiling.light_panels[%d]' % i, 4)
            if not (rect[0] < rect[2] and rect[1] < rect[3]):
                raise SceneError('ceiling.light_panels[%d] must be [x0, y0, x1, y1] with '
                                 'x0 < x1 and y0 < y1' % i)
            panels.append(rect)
        self.light_panels = np.array(panels).reshape(-1, 4)
        # posters: flat coloured rectangles on the ceiling, [(rect (4,), colour (3,)), ...]
        self.posters = []
        for i, poster in enumerate(_list(ceiling, 'posters', 'ceiling')):
            where = 'ceiling.posters[%d]' % i
            if not isinstance(poster, dict):
                raise SceneError('%s must be a mapping' % where)
            rect = _vector(poster, 'rect', where, 4)
            if not (rect[0] < rect[2] and rect[1] < rect[3]):
                raise SceneError('%s.rect must be [x0, y0, x1, y1] with x0 < x1 and y0 < y1'
                                 % where)
            self.posters.append((rect, _colour(poster, 'colour', where)))
        self.fixture_colour = _colour(ceiling, 'fixture_colour', 'ceiling')
        self.fixtures = []
        for i, fixture in enumerate(_list(ceiling, 'fixtures', 'ceiling')):
            where = 'ceiling.fixtures[%d]' % i
            if not isinstance(fixture, dict):
                raise SceneError('%s must be a mapping' % where)
            self.fixtures.append(CeilingDisc(_vector(fixture, 'position', where, 2),
                                             _number(fixture, 'radius', where, 0.001, 2.0)))

        self.beacons = self._spheres(data, 'beacons', require_name=True)
        if not self.beacons:
            raise SceneError('scene.beacons must list at least one beacon')
        names = [b.name for b in self.beacons]
        if len(set(names)) != len(names):
            raise SceneError('scene.beacons names must be unique, got %s' % names)
        self.decoys = self._spheres(data, 'decoys', require_name=False)
        for sphere in self.beacons + self.decoys:
            if not (sphere.radius < sphere.position[2] <= self.ceiling_height - sphere.radius):
                raise SceneError('sphere %r must hang between the floor and the ceiling (z=%g)'
                                 % (sphere.name, sphere.position[2]))

        self.occluders = []
        for i, occ in enumerate(_list(data, 'occluders', 'scene')):
            where = 'occluders[%d]' % i
            if not isinstance(occ, dict):
                raise SceneError('%s must be a mapping' % where)
            keyframes = occ.get('keyframes')
            if not isinstance(keyframes, list) or not keyframes:
                raise SceneError('%s.keyframes must be a non-empty list of [t, x, y]' % where)
            rows = [_vector({'k': k}, 'k', '%s.keyframes' % where, 3) for k in keyframes]
            rows = np.array(rows)
            if np.any(np.diff(rows[:, 0]) < 0):
                raise SceneError('%s.keyframes times must not decrease' % where)
            height = _number(occ, 'height', where, 0.0, 20.0)
            if not self.lens_height < height < min(s.position[2] - s.radius for s in self.beacons):
                raise SceneError('%s.height must lie between the lens and the lowest beacon'
                                 % where)
            self.occluders.append(Occluder(_number(occ, 'radius', where, 0.001, 5.0), height,
                                           _colour(occ, 'colour', where), rows))

        sensor = _mapping(data, 'sensor', 'scene')
        self.noise_sigma = _number(sensor, 'noise_sigma', 'sensor', 0.0, 50.0)
        self.vignetting = _number(sensor, 'vignetting', 'sensor', 0.0, 0.95)
        self.exposure_time = _number(sensor, 'exposure_time', 'sensor', 0.0, 1.0)
        self.motion_blur = bool(sensor.get('motion_blur', True))
        self.blur_step_px = _number(sensor, 'blur_step_px', 'sensor', 0.05, 100.0)
        self.max_blur_subframes = int(_number(sensor, 'max_blur_subframes', 'sensor', 1, 64))
        gains = sensor.get('exposure_gain', [[0.0, 1.0]])
        if not isinstance(gains, list) or not gains:
            raise SceneError('sensor.exposure_gain must be a non-empty list of [t, gain]')
        gains = np.array([_vector({'g': g}, 'g', 'sensor.exposure_gain', 2) for g in gains])
        if np.any(np.diff(gains[:, 0]) < 0) or np.any(gains[:, 1] < 0):
            raise SceneError('sensor.exposure_gain times must not decrease and gains must be >= 0')
        self.exposure_gain = gains
        self.seed = int(_number(sensor, 'seed', 'sensor', 0, 2 ** 31 - 1))

    def _spheres(self, data, key, require_name):
        spheres = []
        for i, item in enumerate(_list(data, key, 'scene')):
            where = '%s[%d]' % (key, i)
            if not isinstance(item, dict):
                raise SceneError('%s must be a mapping' % where)
            name = item.get('name', '%s_%d' % (key, i))
            if require_name and not (isinstance(name, str) and name.isidentifier()):
                raise SceneError('%s.name must be a plain identifier like "a", got %r'
                                 % (where, name))
            spheres.append(Sphere(str(name), _vector(item, 'position', where, 3),
                                  _number(item, 'radius', where, 0.001, 2.0),
                                  _colour(item, 'colour', where)))
        return spheres

    def gain_at(self, t):
        """Exposure gain at time t (piecewise linear in the schedule)."""
        return float(np.interp(t, self.exposure_gain[:, 0], self.exposure_gain[:, 1]))

    def beacon_names(self):
        return [b.name for b in self.beacons]

    def to_dict(self):
        """Return the mapping this scene was built from (a deep copy, to edit for variants)."""
        return copy.deepcopy(self._data)

    @classmethod
    def from_dict(cls, data):
        return cls(data)


def load_scene(path=None):
    """Read and validate a scene YAML; raises SceneError with a one-line reason."""
    path = path or default_scene_path()
    try:
        data = load_yaml_file(path)
    except SafeFileError as exc:
        raise SceneError('scene file %s' % exc) from None
    try:
        return Scene(data)
    except SceneError as exc:
        raise SceneError('%s: %s' % (path, exc)) from None
