"""Detector and trackers on the simulator's committed bags, against /ground_truth/beacon_pixels."""
import math
import os

import numpy as np
import pytest

from omni_tracker.compare_trackers import APPEARANCES, bag_frames
from omni_tracker.detector import BeaconDetector
from omni_tracker.pipeline import track_frames

BAGS = os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..', '..', 'bags'))


def load(name):
    path = os.path.join(BAGS, name)
    if not os.path.isdir(path):
        pytest.skip('bag %s not present' % path)
    return list(bag_frames(path))


def test_detector_on_experiment_waypoint_frames_is_subpixel():
    frames = load('experiment1_waypoints')
    detector = BeaconDetector(APPEARANCES)
    errors = []
    for image, _, truth in frames:
        # Waypoint frames are seconds apart: each is a cold start (no prior), like the first frame.
        detections = detector.detect(image)
        for name, (u, v, visible) in truth.items():
            if math.isfinite(u) and visible > 0.9:
                assert name in detections
                errors.append(math.hypot(detections[name].u - u, detections[name].v - v))
    assert len(errors) >= 12
    assert float(np.sqrt(np.mean(np.square(errors)))) <= 0.5, errors


def test_occlusion_bag_lost_within_3_and_reacquired_within_5():
    frames = load('stress_occlusion_short')
    outputs = list(track_frames(((img, t) for img, t, _ in frames), APPEARANCES))
    for name in ('a', 'b'):
        visible = [truth[name][2] for _, _, truth in frames]
        states = [o[name].state for o in outputs]
        hidden = [k for k, vis in enumerate(visible) if vis < 0.5]
        errors = [math.hypot(o[name].u - t[name][0], o[name].v - t[name][1])
                  for o, (_, _, t) in zip(outputs, frames) if o[name].tracking and t[name][2] >= 0.5]
        assert float(np.sqrt(np.mean(np.square(errors)))) <= 0.5, (name, errors)
        if not hidden:
            assert all(s == 'tracking' for s in states), name
            continue
        first, back = hidden[0], hidden[-1] + 1
        assert 'lost' in states[first:first + 3], (name, states)
        if back < len(frames):
            assert 'tracking' in states[back:back + 5], (name, states)
