import math

import numpy as np
import pytest
import yaml

from omni_navigation.modes import (AUTONOMOUS, IDLE, PLAYBACK, REMOTE, SOURCE_FOLLOW, SOURCE_STOP,
                                   SOURCE_TELEOP, TEACH, ModeConfig, ModeMachine)
from omni_navigation.path_files import (PathFileError, TeachRecorder, load_path, parse_path,
                                        save_path, smooth_path)
from omni_navigation.path_following import FollowerConfig, PathFollower, distance_to_polyline
from simulation import run_follower, unicycle_step


def test_every_switch_stops_the_robot_first():
    machine = ModeMachine(ModeConfig(stop_hold_time=0.3, stopped_speed=0.02, max_stop_wait=3.0))
    assert machine.source(0.0, measured_speed=0.0) == SOURCE_STOP  # idle
    assert machine.request(REMOTE, 1.0).ok
    assert machine.source(1.1, measured_speed=0.0) == SOURCE_STOP    # hold time not over
    assert machine.source(1.4, measured_speed=0.0) == SOURCE_TELEOP
    # Driving at 0.3 m/s, switch to autonomous: zero until the robot has actually stopped.
    assert machine.request(AUTONOMOUS, 2.0, has_path=True).ok
    assert machine.source(2.5, measured_speed=0.3) == SOURCE_STOP
    assert machine.source(2.9, measured_speed=0.05) == SOURCE_STOP
    assert machine.source(3.0, measured_speed=0.01, measured_turn_rate=0.3) == SOURCE_STOP
    assert machine.source(3.1, measured_speed=0.01) == SOURCE_FOLLOW
    # No odometry at all: the wait ends after max_stop_wait.
    assert machine.request(TEACH, 4.0).ok
    assert machine.source(6.9, measured_speed=None) == SOURCE_STOP
    assert machine.source(7.0, measured_speed=None) == SOURCE_TELEOP
    assert machine.request(IDLE, 8.0).ok
    assert machine.source(20.0, measured_speed=0.0) == SOURCE_STOP


def test_switch_preconditions_and_unknown_modes():
    machine = ModeMachine()
    result = machine.request(PLAYBACK, 0.0)
    assert not result.ok and 'taught' in result.message and machine.mode == IDLE
    assert not machine.request(AUTONOMOUS, 0.0).ok
    assert not machine.request('warp', 0.0).ok
    result = machine.request(PLAYBACK, 0.0, has_taught_path=True)
    assert result.ok and result.left == IDLE and result.entered == PLAYBACK
    with pytest.raises(ValueError):
        ModeMachine(mode='warp')


def test_teleop_watchdog():
    machine = ModeMachine(ModeConfig(teleop_timeout=0.5))
    assert machine.teleop_fresh(10.0, 9.6)
    assert not machine.teleop_fresh(10.0, 9.4)
    assert not machine.teleop_fresh(10.0, None)


def test_path_yaml_round_trip_never_overwrites(tmp_path):
    target = tmp_path / 'taught.yaml'
    first = save_path(str(target), [[0.0, 0.0, 0.0], [1.0, 0.5, 0.3]], metadata={'points': 2})
    second = save_path(str(target), [[0.0, 0.0], [2.0, 0.0]])
    assert first == str(target) and second == str(tmp_path / 'taught-1.yaml')
    np.testing.assert_allclose(load_path(first), [[0.0, 0.0, 0.0], [1.0, 0.5, 0.3]])
    assert load_path(second)[1, 0] == 2.0 and math.isnan(load_path(second)[1, 2])
    assert yaml.safe_load(target.read_text())['taught']['points'] == 2


def test_closed_path_and_validation(tmp_path):
    loop = parse_path({'closed': True, 'waypoints': [[0, 0], [1, 0], [1, 1]]})
    assert loop.shape == (4, 3) and np.allclose(loop[-1, :2], [0, 0])
    bad = [
        ('[1, 2', 'not valid YAML'),
        ('waypoints: [[0, 0]]', 'at least two'),
        ('waypoints: [[0, 0], [1, "a"]]', 'waypoint 1'),
        ('waypoints: [[0, 0], [.nan, 1]]', 'not finite'),
        ('frame_id: odom\nwaypoints: [[0, 0], [1, 1]]', "frame_id must be 'map'"),
        ('- 1\n- 2', 'mapping'),
        ('waypoints: [[1, 1], [1, 1]]', 'same place'),
    ]
    for i, (text, reason) in enumerate(bad):
        path = tmp_path / ('bad%d.yaml' % i)
        path.write_text(text)
        with pytest.raises(PathFileError, match=reason):
            load_path(str(path))
    with pytest.raises(PathFileError, match='cannot read'):
        load_path(str(tmp_path / 'missing.yaml'))


def hand_driven_run(seed=0, noise=0.01):
    """Drive an S-curve by hand, as a teacher; return true poses and noisy localized poses."""
    rng = np.random.default_rng(seed)
    pose = np.array([0.0, 0.5, 0.0])
    truth, localized = [], []
    for i in range(int(20.0 / 0.05)):
        t = i * 0.05
        w = 0.5 * math.sin(0.4 * t) if t > 1.0 else 0.0
        pose = unicycle_step(pose, 0.25, w, 0.05)
        truth.append(pose.copy())
        localized.append(pose + rng.normal(0.0, noise, 3) * np.array([1.0, 1.0, 0.5]))
    return np.array(truth), np.array(localized)


def test_teach_then_playback_reproduces_the_path(tmp_path):
    truth, localized = hand_driven_run()
    recorder = TeachRecorder(spacing=0.05)
    for pose in localized:
        recorder.add(*pose)
    recorder.finish(*localized[-1])
    assert 80 < len(recorder.points) < 110 and recorder.length > 4.5
    saved = save_path(str(tmp_path / 'taught.yaml'), smooth_path(recorder.points, 7))
    follower = PathFollower(FollowerConfig())
    follower.set_path(load_path(saved))
    _, played, commands = run_follower(follower, truth[0], 60.0, pose_noise=0.005)
    assert commands[-1].done
    # Playback (true poses) against the taught path (true poses of the teacher): RMS <= 5 cm.
    errors = distance_to_polyline(played, truth)
    assert np.sqrt(np.mean(errors ** 2)) < 0.02
    assert errors.max() < 0.05
    assert np.hypot(*(played[-1, :2] - truth[-1, :2])) < 0.08
    assert len(commands) * 0.05 < 25.0  # no stop-and-go at every taught point


def test_teach_recorder_spacing_and_bad_values():
    recorder = TeachRecorder(spacing=0.1)
    assert recorder.add(0.0, 0.0, 0.0)
    assert not recorder.add(0.05, 0.0, 1.0)   # turning on the spot adds nothing
    assert not recorder.add(float('nan'), 0.0, 0.0)
    assert recorder.add(0.11, 0.0, 0.0)
    recorder.finish(0.15, 0.0, 0.0)
    assert len(recorder.points) == 3


def test_smoothing_keeps_the_ends_and_straight_lines():
    line = np.stack([np.linspace(0, 1, 11), np.zeros(11), np.zeros(11)], axis=1)
    np.testing.assert_allclose(smooth_path(line, 7), line, atol=1e-12)
    noisy = line.copy()
    noisy[1:-1, 1] = np.random.default_rng(0).normal(0, 0.01, 9)
    smoothed = smooth_path(noisy, 7)
    assert np.allclose(smoothed[[0, -1]], noisy[[0, -1]])
    assert np.abs(smoothed[:, 1]).max() < np.abs(noisy[:, 1]).max()
