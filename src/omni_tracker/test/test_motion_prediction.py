"""
Prediction-gated tracking (issue 11, item 1): the robot's motion predicts both beacons' pixels.

A synthetic run at 2 m/s and 6 rad/s at 10 Hz (beacons move 60-120 px a frame, on curves): the
beacons are drawn where the nominal lens images the paper's beacons from the true pose, and a
stand-in localizer feeds the true pose of every frame both trackers tracked back to the detector
and the trackers as agv/pose messages and answers every frame on its status topic, the pose in
it (what the live localizer publishes). Seeded, count-based.
"""
import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseWithCovarianceStamped
from omni_calib.fisheye_model import FisheyeModel, NOMINAL_LENS
from omni_common.angles import set_yaw
from omni_common.beacon_map import PAPER_BEACONS, PAPER_LENS_HEIGHT
from omni_common.params import values_from_parameters
from omni_common.stamps import ns_to_stamp
from omni_tracker import detector_core, tracker_core
from omni_tracker.motion_prediction import beacon_pixels, MotionPredictor
from omni_tracker.pipeline import TrackingGraph
from omni_tracker.synthetic_scene import (BEACON_A_BGR, BEACON_B_BGR, Blob, draw_blob,
                                          textured_background)
from omni_tracker.tracker_core import TRACK

MODEL = FisheyeModel(**NOMINAL_LENS)
NAMES = list(PAPER_BEACONS)
POSITIONS = np.array(list(PAPER_BEACONS.values()))
RATE = 10.0
SPEED, YAW_RATE = 2.0, 6.0          # m/s, rad/s: the fastest class


def twist_path(n_frames, ramp_frames=10, start=(0.9, 0.5, 0.3), substeps=200):
    """
    Return (n, 3) true poses at RATE: speed and turn rate ramp up, then hold SPEED / YAW_RATE.

    Integrated finely (a constant-curvature circle of radius SPEED / YAW_RATE once at speed).
    """
    x, y, yaw = start
    poses = [(x, y, yaw)]
    dt = 1.0 / RATE / substeps
    for k in range(1, n_frames):
        for s in range(substeps):
            ramp = min((k - 1 + s / substeps) / ramp_frames, 1.0) if ramp_frames else 1.0
            x += SPEED * ramp * math.cos(yaw) * dt
            y += SPEED * ramp * math.sin(yaw) * dt
            yaw += YAW_RATE * ramp * dt
        poses.append((x, y, math.atan2(math.sin(yaw), math.cos(yaw))))
    return np.array(poses)


def render(poses, hidden=(), seed=3):
    """Yield (stamp_ns, image, truth pixels (2, 2)); ``hidden``: (name, frame) not drawn."""
    rng = np.random.default_rng(seed)
    background = textured_background(800, rng)
    for k, pose in enumerate(poses):
        pixels = beacon_pixels(MODEL, POSITIONS, PAPER_LENS_HEIGHT, pose)
        image = background.copy()
        for name, (u, v), bgr, radius in zip(NAMES, pixels, (BEACON_A_BGR, BEACON_B_BGR),
                                             (8.0, 7.0)):
            if (name, k) not in hidden:
                draw_blob(image, Blob(u, v, radius, radius, bgr))
        image += rng.normal(0.0, 2.0, image.shape).astype(np.float32)
        yield (int(round(k * 1e9 / RATE)), np.clip(image + 0.5, 0, 255).astype(np.uint8),
               pixels)


def pose_message(stamp_ns, pose):
    """Build the agv/pose message the localizer publishes for a pose."""
    msg = PoseWithCovarianceStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = 'map'
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(pose[0]), float(pose[1])
    set_yaw(msg.pose.pose.orientation, float(pose[2]))
    return msg


def pose_status(stamp_ns, beacons, pose=None):
    """Build the localizer's per-frame status (with the pose it published, if any)."""
    from omni_common.frame_status import pose_status_message
    from std_msgs.msg import Header
    return pose_status_message(Header(stamp=ns_to_stamp(stamp_ns), frame_id='map'),
                               'ok' if pose is not None else 'too_few_beacons', beacons, pose)


def published(msg):
    """Return (x, y, yaw) of an agv/pose message as a subscriber parses it."""
    from omni_tracker.messages import parse_robot_pose
    return parse_robot_pose(msg)[1:]


def run(poses, use_prediction=True, hidden=(), statuses=True):
    """
    Run detector + both trackers; return per frame {name: (u, v) tracked} and truth pixels.

    ``statuses``: the stand-in localizer also answers every frame on its status topic, the pose
    in it (the nodes then predict from the previous frame's pose); else agv/pose only.
    """
    common = dict(use_prediction=use_prediction)
    graph = TrackingGraph(
        values_from_parameters(detector_core.PARAMS, dict(common)),
        [values_from_parameters(tracker_core.PARAMS, dict(
            common, beacon_name=name, beacon_colour=list(map(float, bgr)), seed=i))
         for i, (name, bgr) in enumerate(zip(NAMES, (BEACON_A_BGR, BEACON_B_BGR)))])
    tracked, truths = [], []
    for k, (stamp_ns, image, truth) in enumerate(render(poses, hidden)):
        events = graph.process(stamp_ns, image)
        frame = {}
        for name, name_events in events.items():
            for event in name_events:
                if event.kind == TRACK and event.stamp_ns == stamp_ns:
                    frame[name] = (event.output.u, event.output.v)
        tracked.append(frame)
        truths.append(truth)
        pose = None
        if len(frame) == len(NAMES):
            # the localizer solves a frame both beacons were tracked in: its pose comes back
            msg = pose_message(stamp_ns, poses[k])
            graph.on_robot_pose(msg)
            pose = published(msg)
        if statuses:
            graph.on_localizer_status(pose_status(stamp_ns, len(frame), pose))
    return tracked, truths, graph


def errors(frame, truth):
    """Return {name: px error} of the beacons tracked on a frame."""
    return {n: math.hypot(frame[n][0] - truth[i][0], frame[n][1] - truth[i][1])
            for i, n in enumerate(NAMES) if n in frame}


def test_a_constant_twist_is_predicted_exactly_from_two_poses():
    poses = twist_path(4, ramp_frames=0)
    predictor = MotionPredictor(MODEL, NAMES, POSITIONS, PAPER_LENS_HEIGHT, max_age=0.35)
    stamps = [int(k * 1e8) for k in range(4)]
    assert predictor.pixels_at(stamps[1]) == {}               # nothing yet
    predictor.on_pose(stamps[0], *poses[0])
    assert predictor.pixels_at(stamps[1]) == {}               # one pose gives no velocity
    predictor.on_pose(stamps[1], *poses[1])
    assert predictor.pixels_at(stamps[1]) == {}               # a frame's own pose is not used
    assert np.allclose(predictor.pose_at(stamps[2]), poses[2], atol=1e-6)
    pixels = predictor.pixels_at(stamps[2])
    expected = beacon_pixels(MODEL, POSITIONS, PAPER_LENS_HEIGHT, poses[2])
    for name, (u, v) in zip(NAMES, expected):
        assert math.hypot(pixels[name][0] - u, pixels[name][1] - v) < 1e-3
    # the beacons really move far: a constant pixel-velocity guess would be tens of px off
    before = beacon_pixels(MODEL, POSITIONS, PAPER_LENS_HEIGHT, poses[1])
    assert np.hypot(*(expected - before).T).min() > 40.0
    # poses from the caller's previous frame on are left out (lockstep-safe): one pose is left
    assert predictor.pixels_at(stamps[2], before_ns=stamps[1]) == {}
    # ... unless the localizer's word on that frame is in: then its pose predicts too
    assert predictor.pixels_at(stamps[2], stamps[1], poses_through_ns=stamps[1]) == pixels
    # the same pose again (agv/pose and the status both carry it) changes nothing
    predictor.on_pose(stamps[1], *poses[1])
    predictor.mark_answered(stamps[1])
    assert len(predictor.poses) == 2 and predictor.has_answer(stamps[1])
    assert predictor.pixels_at(stamps[2]) == pixels
    assert not predictor.has_answer(stamps[0]) and not predictor.has_answer(None)
    # too old: nothing predicted
    assert predictor.pixels_at(stamps[1] + int(0.4e9)) == {}


def test_odometry_twist_replaces_the_pose_difference():
    predictor = MotionPredictor(MODEL, NAMES, POSITIONS, PAPER_LENS_HEIGHT, max_age=0.35)
    predictor.on_pose(0, 0.5, 0.5, 0.0)
    assert predictor.pose_at(100_000_000) is None
    predictor.on_odometry(50_000_000, 1.0, 0.0, 0.0)
    assert np.allclose(predictor.pose_at(100_000_000), (0.6, 0.5, 0.0))
    predictor.restart()
    assert predictor.pose_at(100_000_000) is None


def test_prediction_gated_tracking_holds_2_m_s_and_6_rad_s():
    poses = twist_path(30)
    tracked, truths, graph = run(poses)
    for k, (frame, truth) in enumerate(zip(tracked, truths)):
        assert set(frame) == set(NAMES), 'frame %d: tracked only %s' % (k, sorted(frame))
        worst = max(errors(frame, truth).values())
        assert worst < 0.5, 'frame %d: %.2f px off' % (k, worst)
    for tracker in graph.trackers.values():
        assert tracker.counts['losses'] == 0
        assert tracker.counts['initialisations'] == 1
        assert tracker.counts['predicted_frames'] >= 25
    steps = [np.hypot(*(b - a).T).max() for a, b in zip(truths, truths[1:])]
    assert max(steps) > 90.0          # the beacons did move that far between frames


def test_the_localizer_word_on_the_previous_frame_predicts_one_frame_ahead():
    poses = twist_path(24)
    hidden = {('a', 16), ('a', 17)}
    ahead_one = run(poses, hidden=hidden)
    ahead_two = run(poses, hidden=hidden, statuses=False)
    for name in NAMES:
        one = ahead_one[2].trackers[name].counts['predicted_frames']
        two = ahead_two[2].trackers[name].counts['predicted_frames']
        # from the previous frame's pose the prediction starts a frame sooner, and comes back
        # a frame sooner after the two frames without a pose
        assert one == two + 2, (name, one, two)
    tracked, truths, _ = ahead_one
    for k, (frame, truth) in enumerate(zip(tracked, truths)):
        if frame:
            assert max(errors(frame, truth).values()) < 0.5, k


def test_without_prediction_the_same_run_loses_the_beacons():
    tracked, truths, graph = run(twist_path(30), use_prediction=False)
    assert sum(t.counts['losses'] for t in graph.trackers.values()) >= 3


@pytest.mark.parametrize('hidden_frames', [(16,), (16, 17)])
def test_a_beacon_that_reappears_is_reacquired_within_two_frames(hidden_frames):
    poses = twist_path(24)
    tracked, truths, graph = run(poses, hidden={('a', k) for k in hidden_frames})
    first, last = hidden_frames[0], hidden_frames[-1]
    assert 'a' not in tracked[first]                     # no track of a beacon not there
    back = next(k for k in range(last + 1, len(tracked)) if 'a' in tracked[k])
    assert back - last <= 2
    assert back == last + 1                              # in fact at once
    assert errors(tracked[back], truths[back])['a'] < 0.5
    if len(hidden_frames) == 1:
        for k in range(back, len(tracked)):
            assert set(tracked[k]) == set(NAMES)
            assert max(errors(tracked[k], truths[k]).values()) < 0.5
        for k in range(len(tracked)):
            assert 'b' in tracked[k], 'frame %d: beacon b lost while a was hidden' % k
        assert graph.trackers['a'].counts['losses'] == 1
    # Longer: no pose while a is hidden, so the prediction lapses for a frame after the return;
    # the detector re-acquires both and the prediction holds again at the end.
    for k in range(len(tracked) - 3, len(tracked)):
        assert set(tracked[k]) == set(NAMES)
        assert max(errors(tracked[k], truths[k]).values()) < 0.5
