"""
The beacon map: the paper's setup (§6) and the parameters that describe any map.

Shared by the detector (decoy rejection) and the localizer (pose solving) so that one
whole-graph parameter file sets the map once.
"""
import numpy as np

from omni_common.params import ParameterError, ParamSpec

# Paper §6: beacon A at the map origin, B 1.67 m along +X, heights 2.43 / 2.46 m; lens 0.88 m.
PAPER_BEACONS = {'a': (0.0, 0.0, 2.43), 'b': (1.67, 0.0, 2.46)}
PAPER_LENS_HEIGHT = 0.88
# Beacon spheres of 16 cm diameter (the simulator's paper room).
BEACON_RADIUS = 0.08

BEACON_MAP_PARAMETERS = [
    ParamSpec('beacon_names', list(PAPER_BEACONS),
              'beacon names, in beacon order; beacon <name> uses /omni/beacon_<name>/* topics'),
    ParamSpec('beacon_positions', [c for p in PAPER_BEACONS.values() for c in p],
              'beacon centres in map (x, y, z per beacon, in beacon_names order), m',
              -1000.0, 1000.0),
    ParamSpec('lens_height', PAPER_LENS_HEIGHT,
              'height of the lens above the floor, m', 0.05, 10.0),
]

# Declared by the localizer, the one node that uses the beacons' size.
BEACON_RADII_PARAMETER = ParamSpec(
    'beacon_radii', [BEACON_RADIUS],
    'radius of the beacon spheres, one for all or one per beacon in beacon_names order (0: a '
    'point): the image of a sphere is centred off the image of its centre, which the '
    'localizer takes out, m', 0.0, 10.0)


def beacon_map_from_parameters(values, min_beacons=2):
    """(names, (N, 3) positions) from the parameter namespace; ParameterError when inconsistent."""
    names = list(values.beacon_names)
    flat = list(values.beacon_positions)
    if len(names) < min_beacons:
        raise ParameterError('beacon_names needs at least %d beacons, got %r'
                             % (min_beacons, names))
    if len(set(names)) != len(names) or not all(names):
        raise ParameterError('beacon_names must be unique and non-empty, got %r' % (names,))
    if len(flat) != 3 * len(names):
        raise ParameterError('beacon_positions must hold x, y, z for each of the %d beacons '
                             '(%d numbers), got %d' % (len(names), 3 * len(names), len(flat)))
    return names, np.asarray(flat, dtype=float).reshape(-1, 3)


def beacon_radii_from_parameters(values):
    """(N,) beacon sphere radii in beacon_names order; ParameterError when inconsistent."""
    names = list(values.beacon_names)
    radii = np.asarray(list(values.beacon_radii), dtype=float)
    if radii.size == 1:
        return np.full(len(names), radii[0])
    if radii.size != len(names):
        raise ParameterError('beacon_radii must hold one radius for all beacons or one for each '
                             'of the %d, got %d' % (len(names), radii.size))
    return radii
