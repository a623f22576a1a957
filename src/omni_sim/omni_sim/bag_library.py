"""
The bag library: named, seeded, reproducible bags rendered from the paper room.

Each bag is a rosbag2 MCAP directory (omni_common.bag_io.BagWriter: metadata version 9, zstd
chunks with CRCs) with a ``truth.yaml`` beside its data file holding what the bag cannot carry in
standard messages: the true lens, the scene, the waypoint table, dropped frames.

- ``COMMITTED`` bags are small and live in the repository's ``bags/`` (``bags/MANIFEST.sha256``
  guards the committed files' integrity); ``FULL`` bags are rendered on demand.
- Reproducible means the same content, not the same bytes: on another CPU a float's last bit
  may round differently (an edge pixel a few grey levels, a truth float 1e-14).
  ``omni_sim.bag_fingerprint`` compares bags (and fingerprints of bags) within tolerances far
  below any real change.
- ``ensure_bag(name)`` returns a cached bag under ``bags/generated/<generator hash>/<name>``,
  rendering it once if missing; the hash covers this package's sources, the camera model, the
  bag writer and the scene YAML, so a code or scene change never serves a stale bag.

No rclpy node here: messages are built as rclpy message objects and serialised by BagWriter.
"""
import contextlib
import copy
import fcntl
import hashlib
import os
import shutil
import tempfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from omni_sim.lens_families import STRESS_LENS, lens_from_dict
from omni_sim.renderer import Renderer
from omni_sim.scene import Scene, SceneError, default_scene_path, load_scene
from omni_sim.trajectories import (EXPERIMENTS, Trajectory, figure_eight, mirrored,
                                   mounting_drive)
from omni_common.ground_truth import (BEACON_PIXELS_TOPIC, IMAGE_TOPIC, POSE_TOPIC,
                                      WAYPOINT_TOPIC, beacon_pixels_message, pose_message)
from omni_common.plain_data import to_plain
from omni_common.safe_files import SafeFileError, load_yaml_file
from omni_common.stamps import ns_to_stamp

CAMERA_FRAME = 'omni_camera_optical_frame'
CALIBRATION_TOPICS = {'cylinder': '/calib/cylinder/image_raw', 'grid': '/calib/grid/image_raw',
                      'checkerboard': '/calib/checkerboard/image_raw'}
# Fixed time origin of every bag (2023-11-14T22:13:20Z): bags must not depend on the clock.
STAMP_ORIGIN_NS = 1_700_000_000 * 10**9
TRUTH_FILE = 'truth.yaml'
MANIFEST_FILE = 'MANIFEST.sha256'
# Modules of this package that never write a bag (left out of the generator hash).
READ_ONLY_MODULES = ('bag_fingerprint.py',)

# Stress runs are cut from the start of experiment 1 (waypoint 1 toward waypoint 2).
STRESS_FRAMES = 80


class LibraryError(Exception):
    """A bag cannot be generated or checked; the message is one line for the user."""


@dataclass
class BagPlan:
    """Everything needed to render one trajectory bag."""

    name: str
    purpose: str
    scene: Scene
    trajectory: Trajectory
    frames: list                       # frame indices written (images + truth)
    dropped: list = field(default_factory=list)   # frame indices whose image is missing
    extra_truth: dict = field(default_factory=dict)
    colour_noise: bool = False         # images are shuffled beacon-colour noise, no scene


# ------------------------------------------------------------------------------ scene variants
def _with_occluder(scene_dict, trajectory, beacon_index, start, end, ramp=0.3, height=1.9,
                   radius=0.15, slide=0.45):
    """
    Add a dark disc that slides onto the line of sight to a beacon and off again.

    It hides the beacon fully from ``start`` to ``end`` (s); keyframes follow the moving robot.
    """
    scene = Scene(scene_dict)
    beacon = scene.beacons[beacon_index].position
    times = np.arange(start - ramp, end + ramp + 1e-9, trajectory.dt)
    sample = trajectory.sample(times)
    lens = np.column_stack([sample.x, sample.y, np.full(times.size, scene.lens_height)])
    fraction = (height - scene.lens_height) / (beacon[2] - scene.lens_height)
    sight = lens + fraction * (beacon - lens)
    # Slide across the line of sight, perpendicular to it in the horizontal plane.
    across = np.array([-(beacon[1] - lens[0, 1]), beacon[0] - lens[0, 0]])
    across /= np.linalg.norm(across)
    offset = slide * np.clip(np.maximum(start - times, times - end) / ramp, 0.0, 1.0)
    offset *= np.where(times < start, 1.0, -1.0)
    centres = sight[:, :2] + offset[:, None] * across
    data = copy.deepcopy(scene_dict)
    data['occluders'] = list(data.get('occluders') or []) + [{
        'radius': radius, 'height': height, 'colour': [58, 60, 64],
        'keyframes': [[round(float(t), 6), round(float(x), 6), round(float(y), 6)]
                      for t, (x, y) in zip(times, centres)]}]
    return data


def _plan_experiment(name, base, waypoints, purpose, only_waypoints=False):
    trajectory = Trajectory(waypoints)
    frames = ([int(f) for f in trajectory.waypoint_frames] if only_waypoints
              else list(range(trajectory.frame_count)))
    return BagPlan(name, purpose, Scene(base), trajectory, frames)


def _plan_occlusion(name, base, frames, start, end, purpose, ramp=0.3):
    trajectory = Trajectory(EXPERIMENTS['experiment1'])
    data = _with_occluder(base, trajectory, 0, start, end, ramp=ramp)
    return BagPlan(name, purpose, Scene(data), trajectory, list(frames),
                   extra_truth={'occluded_beacon': 'a', 'fully_hidden': [start, end]})


def _plan_decoy(name, base):
    data = copy.deepcopy(base)
    colour = list(data['beacons'][0]['colour'])
    data['decoys'] = [{'name': 'decoy_a', 'position': [0.55, 0.80, 2.40],
                       'radius': data['beacons'][0]['radius'], 'colour': colour}]
    return BagPlan(name, 'a sphere of beacon A\'s colour and size hangs 1 m from A',
                   Scene(data), Trajectory(EXPERIMENTS['experiment1']), list(range(STRESS_FRAMES)),
                   extra_truth={'decoy_of': 'a', 'decoy_position': data['decoys'][0]['position']})


def _plan_fast(name, base):
    data = copy.deepcopy(base)
    data['sensor']['exposure_time'] = 0.03
    data['sensor']['max_blur_subframes'] = 16   # ~1.5 px per sub-frame at the image rim
    trajectory = Trajectory(EXPERIMENTS['experiment1'], speed=1.0, max_yaw_rate=2.0)
    return BagPlan(name, 'experiment 1 driven at 1 m/s and up to 2 rad/s with a 30 ms exposure '
                   '(motion blur)', Scene(data), trajectory, list(range(trajectory.frame_count)))


def _plan_lighting(name, base):
    data = copy.deepcopy(base)
    data['sensor']['exposure_gain'] = [[0.0, 1.0], [2.5, 1.0], [2.7, 0.5], [4.5, 0.5],
                                       [4.7, 1.35], [6.5, 1.35], [6.7, 1.0]]
    return BagPlan(name, 'exposure drops to 50 % at 2.5 s and jumps to 135 % at 4.5 s',
                   Scene(data), Trajectory(EXPERIMENTS['experiment1']), list(range(STRESS_FRAMES)),
                   extra_truth={'exposure_gain': data['sensor']['exposure_gain']})


def _plan_dropped(name, base):
    rng = np.random.default_rng(7)
    candidates = np.arange(5, STRESS_FRAMES)
    dropped = set(int(i) for i in rng.choice(candidates, size=8, replace=False))
    dropped.update(range(40, 45))  # a 0.5 s burst
    return BagPlan(name, '13 of 80 images missing (8 scattered, a 0.5 s burst at 4.0 s); ground '
                   'truth pose kept for every frame', Scene(base),
                   Trajectory(EXPERIMENTS['experiment1']), list(range(STRESS_FRAMES)),
                   dropped=sorted(dropped))


def _seeded_scene(base, run):
    """
    Return the base scene with a noise seed of its own per run.

    A full run and its committed excerpt share one, so their common frames are byte-identical.
    """
    data = copy.deepcopy(base)
    data['sensor']['seed'] = (int(data['sensor'].get('seed', 0)) + zlib.crc32(run.encode())) \
        % (2 ** 31 - 1)
    return data


def _trajectory_plans(base):
    def seeded(run):
        return _seeded_scene(base, run)
    e1, e2 = EXPERIMENTS['experiment1'], EXPERIMENTS['experiment2']
    return {
        'experiment1': lambda: _plan_experiment(
            'experiment1', seeded('experiment1'), e1,
            'paper experiment 1 (Table 1), full run at 10 Hz'),
        'experiment2': lambda: _plan_experiment(
            'experiment2', seeded('experiment2'), e2,
            'paper experiment 2 (Table 2), full run at 10 Hz'),
        'experiment1_mirrored': lambda: _plan_experiment(
            'experiment1_mirrored', seeded('experiment1_mirrored'), mirrored(e1),
            'experiment 1 reflected in the AB line (y < 0, heading negated)'),
        'experiment2_mirrored': lambda: _plan_experiment(
            'experiment2_mirrored', seeded('experiment2_mirrored'), mirrored(e2),
            'experiment 2 reflected in the AB line (y < 0, heading negated)'),
        'experiment1_waypoints': lambda: _plan_experiment(
            'experiment1_waypoints', seeded('experiment1'), e1,
            'only the 8 waypoint frames of experiment 1', only_waypoints=True),
        'stress_occlusion': lambda: _plan_occlusion(
            'stress_occlusion', seeded('stress_occlusion'), range(STRESS_FRAMES), 3.0, 4.0,
            'beacon A hidden by a moving disc for 1 s (3.0-4.0 s), sliding in/out over 0.3 s'),
        'stress_occlusion_short': lambda: _plan_occlusion(
            'stress_occlusion_short', seeded('stress_occlusion'), range(28, 38), 3.0, 3.5,
            '1 s excerpt (2.8-3.7 s): beacon A hidden for 0.5 s (3.0-3.5 s), sliding in/out '
            'over 0.2 s', ramp=0.2),
        'stress_decoy': lambda: _plan_decoy('stress_decoy', seeded('stress_decoy')),
        'stress_fast_blur': lambda: _plan_fast('stress_fast_blur', seeded('stress_fast_blur')),
        'stress_lighting': lambda: _plan_lighting('stress_lighting', seeded('stress_lighting')),
        'stress_dropped_frames': lambda: _plan_dropped('stress_dropped_frames',
                                                       seeded('stress_dropped_frames')),
    }


# ------------------------------------------------------------------------------ integrity bags
# Pose-integrity stress bags (issue 11): rendered through a lens of another family than the
# product's (omni_sim.lens_families.STRESS_LENS), so only a lens `calibrate` learns from
# `calibration_integrity` can localize them. Speed classes drive a figure-eight at 10 Hz with
# the scene's motion blur; (speed m/s, yaw rate rad/s, loops).
SPEED_CLASSES = {'integrity_slow': (0.3, 0.6, 1), 'integrity_medium': (1.0, 2.0, 2),
                 'integrity_fast': (2.0, 6.0, 3)}
INTEGRITY_CLIP_FRAMES = 100


def _integrity_scene(base, run):
    data = _seeded_scene(base, run)
    data['camera'] = dict(STRESS_LENS)
    return data


def _speed_trajectory(speed, yaw_rate, loops):
    return Trajectory(figure_eight(loops=loops, turn_per_metre=yaw_rate / speed), speed=speed,
                      max_yaw_rate=yaw_rate)


def _plan_speed(name, base):
    speed, yaw_rate, loops = SPEED_CLASSES[name]
    trajectory = _speed_trajectory(speed, yaw_rate, loops)
    return BagPlan(name, 'figure-eight at up to %g m/s and %g rad/s, 10 Hz, motion blur, double '
                   'sphere lens' % (speed, yaw_rate), Scene(_integrity_scene(base, name)),
                   trajectory, list(range(trajectory.frame_count)),
                   extra_truth={'speed_class': {'speed': speed, 'yaw_rate': yaw_rate}})


def _clip_trajectory():
    return _speed_trajectory(1.0, 2.0, 1)


def _plan_colour_noise(name, base):
    trajectory = _clip_trajectory()
    return BagPlan(name, 'shuffled beacon-red / beacon-blue noise, no scene: no pose may come out',
                   Scene(_integrity_scene(base, name)), trajectory, list(range(30)),
                   colour_noise=True)


def _plan_poster_lights(name, base):
    data = _integrity_scene(base, name)
    ceiling = data['ceiling']
    # a flat poster of beacon A's colour on the ceiling near the path, bright saturating lights
    ceiling['posters'] = [{'rect': [0.35, 1.05, 0.85, 1.45],
                           'colour': list(data['beacons'][0]['colour'])},
                          {'rect': [1.10, 2.10, 1.45, 2.40],
                           'colour': list(data['beacons'][1]['colour'])}]
    ceiling['panel_colour'] = [255, 255, 255]
    ceiling['light_panels'] = list(ceiling.get('light_panels') or []) + [
        [-0.30, 0.40, 0.10, 1.00], [1.20, 0.60, 1.60, 1.20], [0.60, 2.40, 1.00, 3.00]]
    data['sensor']['exposure_gain'] = [[0.0, 1.25]]
    trajectory = _clip_trajectory()
    return BagPlan(name, 'ceiling posters of the beacons\' colours and bright saturating light '
                   'panels, 1 m/s figure-eight', Scene(data), trajectory,
                   list(range(INTEGRITY_CLIP_FRAMES)),
                   extra_truth={'posters': ceiling['posters']})


def _plan_crossing(name, base):
    trajectory = _clip_trajectory()
    data = _integrity_scene(base, name)
    data = _with_occluder(data, trajectory, 0, 2.5, 2.5, ramp=0.6, radius=0.1)
    data = _with_occluder(data, trajectory, 1, 6.0, 6.0, ramp=0.6, radius=0.1)
    return BagPlan(name, 'a disc crosses the line of sight of beacon A (about 2.5 s) and of B '
                   '(about 6 s), 1 m/s figure-eight', Scene(data), trajectory,
                   list(range(INTEGRITY_CLIP_FRAMES)),
                   extra_truth={'crossings': [{'beacon': 'a', 't': 2.5},
                                              {'beacon': 'b', 't': 6.0}]})


def _plan_one_beacon(name, base):
    # Looking up through 185 degrees every beacon above the lens is in view: beacon B leaves
    # the view behind a canopy that follows its line of sight for the whole clip.
    trajectory = _clip_trajectory()
    end = (INTEGRITY_CLIP_FRAMES - 1) * trajectory.dt
    data = _with_occluder(_integrity_scene(base, name), trajectory, 1, 0.0, end, ramp=0.3,
                          radius=0.3)
    return BagPlan(name, 'beacon B out of view for the whole clip (one beacon: no pose)',
                   Scene(data), trajectory, list(range(INTEGRITY_CLIP_FRAMES)),
                   extra_truth={'hidden_beacon': 'b'})


def _integrity_plans(base):
    plans = {name: (lambda name=name: _plan_speed(name, base)) for name in SPEED_CLASSES}
    plans.update({
        'integrity_noise': lambda: _plan_colour_noise('integrity_noise', base),
        'integrity_poster_lights': lambda: _plan_poster_lights('integrity_poster_lights', base),
        'integrity_crossing': lambda: _plan_crossing('integrity_crossing', base),
        'integrity_one_beacon': lambda: _plan_one_beacon('integrity_one_beacon', base),
    })
    return plans


# ------------------------------------------------------------------------------ mounting bags
# A robot whose lens is off the rotation axis and tilted (issue 17), each mounting with a
# calibration drive (a turn in place and a straight line under the beacons: what
# calibrate_mounting needs) and an evaluation run of paper experiment 1 (against `experiment1`,
# the same path with the ideal mounting). Tilts of 1-3 deg, offsets of 2-8 cm.
MOUNTINGS = {
    'mounting_a': {'offset': [0.05, -0.03], 'roll_deg': 1.5, 'pitch_deg': -2.0,
                   'image_yaw_deg': 0.6},
    'mounting_b': {'offset': [-0.02, 0.07], 'roll_deg': -0.8, 'pitch_deg': 0.7,
                   'image_yaw_deg': -1.5},
    'mounting_c': {'offset': [-0.045, -0.065], 'roll_deg': -2.1, 'pitch_deg': 1.9,
                   'image_yaw_deg': 2.4},
}
# Mountings seen through a lens of another family than the product's: localized only with the
# lens `calibrate` learns from calibration_integrity's checkerboards, as on a real robot.
MOUNTING_LENSES = {'mounting_c': STRESS_LENS}
# Each mounting's evaluation path with an ideal mounting through the same lens: the baseline.
IDEAL_BASELINE = 'experiment1_double_sphere'
MOUNTING_BASELINES = {mounting: IDEAL_BASELINE if mounting in MOUNTING_LENSES else 'experiment1'
                      for mounting in MOUNTINGS}
MOUNTING_DRIVE = dict(start=(0.35, 1.0), heading_deg=0.0, turn_deg=360.0, line=1.8)


def mounting_truth(mounting):
    """Return a scene's mounting section as the graph's parameters (omni_common.mounting's)."""
    return {'lens_offset_x': mounting['offset'][0], 'lens_offset_y': mounting['offset'][1],
            'lens_roll_deg': mounting['roll_deg'], 'lens_pitch_deg': mounting['pitch_deg'],
            'image_yaw_deg': mounting['image_yaw_deg']}


def _mounted_scene(base, run, mounting):
    data = _seeded_scene(base, run)
    data['mounting'] = copy.deepcopy(MOUNTINGS[mounting])
    if mounting in MOUNTING_LENSES:
        data['camera'] = dict(MOUNTING_LENSES[mounting])
    return data


def _plan_mounting_drive(name, base, mounting):
    trajectory = Trajectory(mounting_drive(**MOUNTING_DRIVE), stop_at_waypoints=True)
    return BagPlan(name, 'mounting calibration drive (lens %s): a full turn in place, then %g m '
                   'straight ahead' % (mounting, MOUNTING_DRIVE['line']),
                   Scene(_mounted_scene(base, name, mounting)), trajectory,
                   list(range(trajectory.frame_count)),
                   extra_truth={'mounting': mounting_truth(MOUNTINGS[mounting])})


def _plan_mounting_eval(name, base, mounting):
    trajectory = Trajectory(EXPERIMENTS['experiment1'])
    return BagPlan(name, 'paper experiment 1 with lens %s (offset and tilted)' % mounting,
                   Scene(_mounted_scene(base, name, mounting)), trajectory,
                   list(range(trajectory.frame_count)),
                   extra_truth={'mounting': mounting_truth(MOUNTINGS[mounting])})


def _plan_ideal_baseline(name, base):
    data = _seeded_scene(base, name)
    data['camera'] = dict(STRESS_LENS)
    trajectory = Trajectory(EXPERIMENTS['experiment1'])
    return BagPlan(name, 'paper experiment 1, ideal mounting, double sphere lens', Scene(data),
                   trajectory, list(range(trajectory.frame_count)))


def _mounting_plans(base):
    plans = {IDEAL_BASELINE: lambda: _plan_ideal_baseline(IDEAL_BASELINE, base)}
    for mounting in MOUNTINGS:
        drive, evaluation = mounting + '_drive', mounting + '_experiment1'
        plans[drive] = lambda d=drive, m=mounting: _plan_mounting_drive(d, base, m)
        plans[evaluation] = lambda e=evaluation, m=mounting: _plan_mounting_eval(e, base, m)
    return plans


MOUNTING_BAGS = tuple(name for mounting in MOUNTINGS
                      for name in (mounting + '_drive', mounting + '_experiment1')) \
    + (IDEAL_BASELINE,)


COMMITTED = ('calibration', 'experiment1_waypoints', 'stress_occlusion_short')
FULL = ('calibration_full', 'experiment1', 'experiment2', 'experiment1_mirrored',
        'experiment2_mirrored', 'stress_occlusion', 'stress_decoy', 'stress_fast_blur',
        'stress_lighting', 'stress_dropped_frames') + MOUNTING_BAGS
# Rendered on demand only (not by --warm-cache): the integrity stress bags and their lens's
# calibration images.
INTEGRITY = tuple(SPEED_CLASSES) + ('integrity_noise', 'integrity_poster_lights',
                                    'integrity_crossing', 'integrity_one_beacon',
                                    'calibration_integrity')
# What the tests and the demo use, rendered by generate_bags --warm-cache (the mounting tests
# calibrate the double sphere lens from calibration_integrity).
WARM = FULL + ('calibration_integrity',)
# Committed calibration keeps 6 checkerboard views: noisy 800x800 images cost ~1 MB each.
CALIBRATION_VIEWS = {'calibration': 6, 'calibration_full': 20, 'calibration_integrity': 20}
# Calibration bags through another lens than the scene's.
CALIBRATION_LENSES = {'calibration_integrity': STRESS_LENS}


def bag_names():
    return COMMITTED + FULL + INTEGRITY


# ------------------------------------------------------------------------------ files
def _write_truth(path, truth):
    with open(Path(path) / TRUTH_FILE, 'w', encoding='utf-8') as stream:
        yaml.safe_dump(to_plain(truth), stream, sort_keys=True, default_flow_style=None, width=100)


def _progress(total, desc, enabled):
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit='frame', disable=not enabled, leave=False)


# ------------------------------------------------------------------------------ writers
def _colour_noise(scene, field_mask, frame):
    """
    Seeded shuffled noise of the beacons' colours over the image circle.

    Blocks of 1-16 px (16 at the coarsest, beacon-sized): what trackers must not take for a
    beacon.
    """
    rng = np.random.default_rng([scene.seed, frame])
    block = int(2 ** (frame % 5))
    height, width = field_mask.shape
    rows, cols = -(-height // block), -(-width // block)
    colours = np.array([b.colour for b in scene.beacons])
    choice = rng.integers(0, len(colours), size=(rows, cols))
    image = np.repeat(np.repeat(colours[choice], block, axis=0), block, axis=1)[:height, :width]
    image = image + rng.normal(0.0, scene.noise_sigma, image.shape)
    image = np.clip(image + 0.5, 0, 255).astype(np.uint8)
    return image * field_mask[..., None].astype(np.uint8)


def write_trajectory_bag(path, plan, progress=True):
    """Render ``plan`` into a bag directory at ``path`` (must not exist)."""
    from omni_common.bag_io import BagWriter
    from omni_common.image_codec import bgr_to_image
    from omni_common.qos import RELIABLE_QOS, SENSOR_QOS
    from geometry_msgs.msg import PoseArray, PoseStamped
    from sensor_msgs.msg import Image

    renderer = Renderer(plan.scene)
    trajectory = plan.trajectory
    frame_ns = int(round(1e9 / trajectory.rate_hz))
    waypoint_of = {int(f): i for i, f in enumerate(trajectory.waypoint_frames)}
    dropped = set(plan.dropped)
    frames = sorted(plan.frames)
    sample = trajectory.sample(np.array(frames) * trajectory.dt)
    with BagWriter(path) as writer, _progress(len(frames), plan.name, progress) as bar:
        writer.add_topic(IMAGE_TOPIC, Image, SENSOR_QOS)
        writer.add_topic(POSE_TOPIC, PoseStamped, RELIABLE_QOS)
        writer.add_topic(WAYPOINT_TOPIC, PoseStamped, RELIABLE_QOS)
        writer.add_topic(BEACON_PIXELS_TOPIC, PoseArray, RELIABLE_QOS)
        for i, frame in enumerate(frames):
            t = frame * trajectory.dt
            ns = STAMP_ORIGIN_NS + frame * frame_ns
            stamp = ns_to_stamp(ns)
            x, y, yaw = sample.x[i], sample.y[i], sample.yaw[i]
            pose = pose_message(stamp, x, y, yaw)
            if frame not in dropped:
                if plan.colour_noise:
                    image = _colour_noise(plan.scene, renderer.field, frame)
                    beacons = np.tile([np.nan, np.nan, 0.0], (len(plan.scene.beacons), 1))
                else:
                    image = renderer.render(x, y, yaw, t, (sample.vx[i], sample.vy[i],
                                                           sample.yaw_rate[i]))
                    beacons = renderer.beacon_truth(x, y, yaw, t)
                writer.write(IMAGE_TOPIC, ns, bgr_to_image(image, stamp, CAMERA_FRAME))
                writer.write(BEACON_PIXELS_TOPIC, ns,
                             beacon_pixels_message(stamp, beacons, CAMERA_FRAME))
            writer.write(POSE_TOPIC, ns, pose)
            if frame in waypoint_of:
                writer.write(WAYPOINT_TOPIC, ns, pose)
            bar.update(1)
    table = trajectory.waypoints
    truth = {
        'bag': plan.name, 'purpose': plan.purpose,
        'camera': plan.scene.model.to_dict(), 'lens_height': plan.scene.lens_height,
        'beacons': [{'name': b.name, 'position': b.position, 'radius': b.radius,
                     'colour_bgr': b.colour} for b in plan.scene.beacons],
        'rate_hz': trajectory.rate_hz, 'stamp_origin_ns': STAMP_ORIGIN_NS,
        'frames': {'first': frames[0], 'last': frames[-1], 'count': len(frames)},
        'dropped_frames': sorted(dropped),
        'waypoints': [{'index': i + 1, 'x': row[0], 'y': row[1], 'heading_deg': row[2],
                       'frame': int(trajectory.waypoint_frames[i]),
                       'stamp_ns': STAMP_ORIGIN_NS + int(trajectory.waypoint_frames[i]) * frame_ns,
                       'in_bag': int(trajectory.waypoint_frames[i]) in set(frames)}
                      for i, row in enumerate(table)],
        'scene': plan.scene.to_dict(),
    }
    truth.update(plan.extra_truth)
    _write_truth(path, truth)
    return Path(path)


def write_calibration_bag(path, model, n_views, progress=True, seed=0):
    """Calibration images (omni_sim.calibration_scenes) through the true lens, with truth.yaml."""
    from omni_common.bag_io import BagWriter
    from omni_common.image_codec import bgr_to_image
    from omni_common.qos import SENSOR_QOS
    from sensor_msgs.msg import Image
    from omni_sim import calibration_scenes

    with _progress(2 + n_views, Path(path).name, progress) as bar:
        cylinder, cylinder_truth = calibration_scenes.render_cylinder(model, seed=seed)
        bar.update(1)
        grid, grid_truth = calibration_scenes.render_grid_target(model, seed=seed)
        bar.update(1)
        views = calibration_scenes.render_checkerboard_views(model, n_views=n_views, seed=seed)
        bar.update(n_views)
    frame_ns = 100_000_000
    with BagWriter(path) as writer:
        for topic in CALIBRATION_TOPICS.values():
            writer.add_topic(topic, Image, SENSOR_QOS)
        stamps = {}
        images = [('cylinder', 0, cylinder), ('grid', 1, grid)] + [
            ('checkerboard', 2 + i, view[0]) for i, view in enumerate(views)]
        for kind, index, image in images:
            ns = STAMP_ORIGIN_NS + index * frame_ns
            stamps.setdefault(kind, []).append(ns)
            writer.write(CALIBRATION_TOPICS[kind], ns,
                         bgr_to_image(image, ns_to_stamp(ns), CAMERA_FRAME))
    truth = {
        'bag': Path(path).name,
        'purpose': 'calibration targets through the true lens (paper sections 2-3 + '
                   'checkerboards)',
        'camera': model.to_dict(),
        'topics': dict(CALIBRATION_TOPICS),
        'cylinder': dict(cylinder_truth, stamp_ns=stamps['cylinder'][0]),
        'grid': dict(grid_truth, stamp_ns=stamps['grid'][0]),
        'checkerboard': [dict(view[1], stamp_ns=ns)
                         for view, ns in zip(views, stamps['checkerboard'])],
    }
    _write_truth(path, truth)
    return Path(path)


def generate_bag(name, path, scene_path=None, progress=True):
    """Render the named bag into ``path`` (which must not exist yet)."""
    base = load_scene(scene_path).to_dict()
    if name in CALIBRATION_VIEWS:
        model = (lens_from_dict(CALIBRATION_LENSES[name]) if name in CALIBRATION_LENSES
                 else Scene(base).model)
        return write_calibration_bag(path, model, CALIBRATION_VIEWS[name], progress)
    plans = _trajectory_plans(base)
    plans.update(_integrity_plans(base))
    plans.update(_mounting_plans(base))
    if name not in plans:
        raise LibraryError('unknown bag %r; known: %s' % (name, ', '.join(bag_names())))
    return write_trajectory_bag(path, plans[name](), progress)


# ------------------------------------------------------------------------------ hashes, manifest
def file_sha256(path):
    digest = hashlib.sha256()
    with open(path, 'rb') as stream:
        for block in iter(lambda: stream.read(1 << 20), b''):
            digest.update(block)
    return digest.hexdigest()


def bag_hashes(root, names):
    """{relative path: sha256} for every file of the named bags under ``root``."""
    root = Path(root)
    hashes = {}
    for name in names:
        bag = root / name
        if not bag.is_dir():
            raise LibraryError('%s: bag folder missing' % bag)
        for entry in sorted(bag.iterdir()):
            if entry.is_file():
                hashes['%s/%s' % (name, entry.name)] = file_sha256(entry)
    return hashes


def write_manifest(root, hashes):
    lines = ['%s  %s\n' % (digest, rel) for rel, digest in sorted(hashes.items())]
    with open(Path(root) / MANIFEST_FILE, 'w', encoding='utf-8') as stream:
        stream.writelines(lines)


def read_manifest(root):
    path = Path(root) / MANIFEST_FILE
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as exc:
        raise LibraryError('cannot read %s: %s' % (path, exc.strerror or exc)) from None
    hashes = {}
    for number, line in enumerate(text.splitlines(), start=1):
        parts = line.split()
        if not line.strip():
            continue
        if len(parts) != 2 or len(parts[0]) != 64:
            raise LibraryError('%s line %d is not "<sha256>  <path>"' % (path, number))
        hashes[parts[1]] = parts[0]
    return hashes


# ------------------------------------------------------------------------------ read-back
def verify_bag(path):
    """
    Read a bag back completely and check it against its truth.yaml; returns a summary dict.

    Raises LibraryError (one line) on any mismatch: missing topics, counts, image size/encoding,
    undecodable messages, metadata version or compression.
    """
    from omni_common.bag_io import BagError, BagReader
    from omni_common.image_codec import ImageDecodeError, image_to_bgr
    path = Path(path)
    try:
        truth = load_yaml_file(path / TRUTH_FILE)
        metadata = load_yaml_file(path / 'metadata.yaml')['rosbag2_bagfile_information']
    except (SafeFileError, KeyError, TypeError) as exc:
        raise LibraryError('%s: unreadable truth or metadata: %s' % (path, exc)) from None
    if metadata.get('version') != 9 or metadata.get('storage_identifier') != 'mcap':
        raise LibraryError('%s: expected rosbag2 metadata version 9 with mcap storage' % path)
    camera = truth['camera']
    counts = {}
    try:
        with BagReader(path) as reader:
            for topic, _, msg in reader.decoded():
                counts[topic] = counts.get(topic, 0) + 1
                if hasattr(msg, 'encoding'):
                    image = image_to_bgr(msg)
                    if image.shape != (camera['height'], camera['width'], 3):
                        raise LibraryError('%s: %s image has shape %s'
                                           % (path, topic, image.shape))
    except (BagError, ImageDecodeError) as exc:
        raise LibraryError('%s: %s' % (path, exc)) from None
    if 'frames' in truth:
        expected = {POSE_TOPIC: truth['frames']['count'],
                    IMAGE_TOPIC: truth['frames']['count'] - len(truth['dropped_frames']),
                    BEACON_PIXELS_TOPIC: truth['frames']['count'] - len(truth['dropped_frames']),
                    WAYPOINT_TOPIC: sum(1 for w in truth['waypoints'] if w['in_bag'])}
    else:
        expected = {CALIBRATION_TOPICS['cylinder']: 1, CALIBRATION_TOPICS['grid']: 1,
                    CALIBRATION_TOPICS['checkerboard']: len(truth['checkerboard'])}
    for topic, count in expected.items():
        if counts.get(topic, 0) != count:
            raise LibraryError('%s: %s has %d messages, truth says %d'
                               % (path, topic, counts.get(topic, 0), count))
    return {'path': str(path), 'counts': counts, 'bytes': sum(
        f.stat().st_size for f in path.iterdir() if f.is_file())}


# ------------------------------------------------------------------------------ cache
def _source_files():
    """
    List everything whose change can change a bag's bytes.

    That is this package, the camera model, the calibration targets the calibration scenes draw,
    the bag writer, the ground-truth messages and the image codec.
    """
    import importlib
    package = Path(__file__).resolve().parent
    # Node modules (*_node.py) only wire topics and bag_fingerprint only reads bags: neither can
    # change a bag's bytes.
    files = sorted(f for f in package.glob('*.py')
                   if not f.name.endswith('_node.py') and f.name not in READ_ONLY_MODULES)
    for module in ('omni_calib.fisheye_model', 'omni_calib.targets', 'omni_common.angles',
                   'omni_common.bag_io', 'omni_common.ground_truth', 'omni_common.image_codec',
                   'omni_common.plain_data', 'omni_common.stamps'):
        try:
            files.append(Path(importlib.import_module(module).__file__).resolve())
        except ImportError:
            continue
    return files


def generator_hash(scene_path=None):
    """16 hex digits over the generator's sources and the scene file: the cache key."""
    digest = hashlib.sha256()
    for path in _source_files() + [Path(scene_path or default_scene_path()).resolve()]:
        digest.update(path.name.encode() + b'\0' + path.read_bytes() + b'\0')
    return digest.hexdigest()[:16]


def bags_root():
    """
    Return the workspace's bags/ folder (``OMNI_BAGS_DIR`` overrides).

    Found by walking up from this file to the folder holding both src/ and bags/ (works from the
    source tree and install/).
    """
    override = os.environ.get('OMNI_BAGS_DIR')
    if override:
        return Path(override)
    for parent in Path(__file__).resolve().parents:
        if (parent / 'src').is_dir() and (parent / 'bags').is_dir():
            return parent / 'bags'
    return Path.home() / '.cache' / 'omni_sim' / 'bags'


@contextlib.contextmanager
def _locked(lock_path):
    with open(lock_path, 'w') as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def is_cached(name, scene_path=None):
    """Tell whether ensure_bag(name) would return at once, without rendering."""
    return (bags_root() / 'generated' / generator_hash(scene_path) / name / TRUTH_FILE).is_file()


def ensure_bag(name, scene_path=None, progress=True):
    """
    Path (str) of the named bag in the cache, rendering it once (tqdm bar) if missing.

    Safe under concurrent callers: one renders while the others wait on a lock; the bag appears
    by an atomic rename, so a half-written bag is never returned.
    """
    if name not in bag_names():
        raise LibraryError('unknown bag %r; known: %s' % (name, ', '.join(bag_names())))
    cache = bags_root() / 'generated' / generator_hash(scene_path)
    target = cache / name
    if (target / TRUTH_FILE).is_file():
        return str(target)
    cache.mkdir(parents=True, exist_ok=True)
    with _locked(cache / ('.%s.lock' % name)):
        if (target / TRUTH_FILE).is_file():
            return str(target)
        staging = Path(tempfile.mkdtemp(prefix='.%s.' % name, dir=cache))
        try:
            generate_bag(name, staging / name, scene_path, progress)
            os.rename(staging / name, target)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
    return str(target)


def prune_cache(scene_path=None):
    """
    Delete cached bag folders of other generator hashes; returns the removed paths.

    Only ``bags/generated/<16 hex digits>`` folders are touched, never anything else there.
    """
    generated = bags_root() / 'generated'
    keep = generator_hash(scene_path)
    removed = []
    if generated.is_dir():
        for entry in sorted(generated.iterdir()):
            name = entry.name
            if entry.is_dir() and name != keep and len(name) == 16 \
                    and all(c in '0123456789abcdef' for c in name):
                shutil.rmtree(entry)
                removed.append(str(entry))
    return removed


def load_truth(bag_path):
    """Load the bag's truth.yaml as plain data (validated to be a mapping)."""
    path = Path(bag_path) / TRUTH_FILE
    try:
        truth = load_yaml_file(path)
    except SafeFileError as exc:
        raise LibraryError(str(exc)) from None
    if not isinstance(truth, dict) or 'camera' not in truth:
        raise LibraryError('%s is not a bag truth file (no camera entry)' % path)
    return truth


__all__ = ['COMMITTED', 'FULL', 'LibraryError', 'SceneError', 'bag_names', 'bags_root',
           'ensure_bag', 'generate_bag', 'generator_hash', 'load_truth', 'prune_cache',
           'verify_bag',
           'read_manifest', 'write_manifest', 'bag_hashes']
