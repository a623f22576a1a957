"""
The simulator's mounted lens (issue 17): the truth it renders and the product's geometry agree.

The renderer ray-traces through its own rotation (scipy Euler angles) and lever arm; the
product's MountedCamera and lens offset must put the beacons exactly where the renderer's truth
says, and the rendered beacon blobs must sit there too (the truth is the picture, not a number
the product computed).
"""
import math

import numpy as np
import pytest

from omni_calib.mounted_camera import MountedCamera
from omni_common.mounting import Mounting
from omni_sim.renderer import Renderer
from omni_sim.scene import load_scene, Scene
from omni_sim.trajectories import mounting_drive, Trajectory
from omni_tracker.motion_prediction import beacon_pixels

MOUNTING = {'offset': [0.06, -0.04], 'roll_deg': 2.5, 'pitch_deg': -1.2, 'image_yaw_deg': 4.0}
POSES = [(0.4, 1.1, 0.3), (1.2, -0.8, 2.2), (-0.3, 0.6, -1.4)]


@pytest.fixture(scope='module')
def renderers():
    base = load_scene().to_dict()
    mounted = dict(base, mounting=MOUNTING)
    return Renderer(Scene(base)), Renderer(Scene(mounted))


def _blob_centroid(image, colour, near):
    """Centroid of the pixels within 40 px of ``near`` closest to the beacon's colour."""
    v, u = np.mgrid[0:image.shape[0], 0:image.shape[1]]
    close = np.hypot(u - near[0], v - near[1]) < 40
    distance = np.linalg.norm(image.astype(float) - np.asarray(colour, float), axis=-1)
    mask = close & (distance < 60)
    weight = mask.astype(float)
    return np.array([(u * weight).sum(), (v * weight).sum()]) / weight.sum()


def test_the_product_sees_the_beacons_where_the_mounted_renderer_puts_them(renderers):
    ideal, renderer = renderers
    scene = renderer.scene
    mounting = Mounting(lens_offset_x=MOUNTING['offset'][0], lens_offset_y=MOUNTING['offset'][1],
                        lens_roll_deg=MOUNTING['roll_deg'], lens_pitch_deg=MOUNTING['pitch_deg'],
                        image_yaw_deg=MOUNTING['image_yaw_deg'])
    camera = MountedCamera(scene.model, mounting)
    positions = np.array([beacon.position for beacon in scene.beacons])
    for pose in POSES:
        truth = renderer.beacon_truth(*pose)[:, :2]
        predicted = beacon_pixels(camera, positions, scene.lens_height, pose, mounting.offset)
        np.testing.assert_allclose(predicted, truth, atol=1e-6)
        # the mounting matters: the ideal lens sees the beacons elsewhere
        assert np.min(np.hypot(*(ideal.beacon_truth(*pose)[:, :2] - truth).T)) > 5.0
        image = renderer.render(*pose, noise=False)
        for beacon, pixel in zip(scene.beacons, truth):
            colour = beacon.colour
            centroid = _blob_centroid(image, colour, pixel)
            assert np.hypot(*(centroid - pixel)) < 1.0, (pose, beacon.name, centroid, pixel)


def test_the_calibration_drive_turns_in_place_then_drives_straight_stopping_between():
    waypoints = mounting_drive(start=(0.35, 1.0), heading_deg=20.0, turn_deg=360.0, line=1.5)
    trajectory = Trajectory(waypoints, stop_at_waypoints=True)
    t = np.arange(trajectory.frame_count) * trajectory.dt
    sample = trajectory.sample(t)
    turning = (t > trajectory.waypoint_frames[0] * trajectory.dt) \
        & (t < trajectory.waypoint_frames[1] * trajectory.dt)
    assert np.allclose(sample.x[turning], 0.35) and np.allclose(sample.y[turning], 1.0)
    assert math.degrees(sample.yaw[turning].max() - sample.yaw[turning].min()) > 340.0
    straight = t > trajectory.waypoint_frames[1] * trajectory.dt
    assert np.allclose(sample.yaw[straight], math.radians(380.0))
    travelled = np.hypot(sample.x[straight] - 0.35, sample.y[straight] - 1.0)
    direction = np.arctan2(sample.y[straight] - 1.0, sample.x[straight] - 0.35)
    moved = travelled > 1e-6
    assert np.allclose(direction[moved], math.radians(20.0))
    assert travelled.max() == pytest.approx(1.5)
    # at rest at the waypoint between the turn and the line
    middle = trajectory.sample(np.array([trajectory.waypoint_frames[1] * trajectory.dt]))
    assert abs(float(middle.yaw_rate[0])) < 1e-9 and abs(float(middle.vx[0])) < 1e-9
