"""
The tracker and detector cores offline: the nodes' logic without ROS, against synthetic truth.

The cores are built from the nodes' own parameter declarations (values_from_parameters), fed
frames of a seeded synthetic sequence whose beacon centres are known exactly.
"""
import math

import numpy as np
from omni_common.params import values_from_parameters
from omni_tracker import detector_core, tracker_core
from omni_tracker.detector_core import DetectorCore
from omni_tracker.synthetic_scene import make_sequence, SequenceSpec
from omni_tracker.tracker_core import TrackerCore

COLOURS = {'a': [40.0, 40.0, 220.0], 'b': [220.0, 90.0, 30.0]}


def tracker(**given):
    """Build a TrackerCore for beacon a with the declared defaults and ``given``."""
    values = dict(beacon_name='a', beacon_colour=COLOURS['a'], seed=1)
    values.update(given)
    return TrackerCore(values_from_parameters(tracker_core.PARAMS, values))


def kinds(events, kind):
    """List the stamps of the events of one kind, in order."""
    return [e.stamp_ns for e in events if e.kind == kind]


def frames(n=8, seed=5):
    """Render a short seeded synthetic sequence of both beacons."""
    return list(make_sequence(SequenceSpec(n_frames=n, seed=seed)))


def test_a_detection_for_a_buffered_frame_starts_there_and_catches_up():
    sequence = frames()
    core = tracker(backfill_frames=0)
    for frame in sequence[:4]:
        events = core.on_image(frame.stamp_ns, frame.image)
        assert [e.kind for e in events] == [tracker_core.STATUS]
        assert events[0].output.state == 'waiting'
    u, v, _ = sequence[1].truth['a']
    events = core.on_detection(sequence[1].stamp_ns, u, v, 8.0)
    # initialised on frame 1, then frames 2 and 3 tracked at once: a track for each
    assert kinds(events, tracker_core.INITIALISED) == [sequence[1].stamp_ns]
    assert kinds(events, tracker_core.TRACK) == [f.stamp_ns for f in sequence[1:4]]
    for event in events:
        if event.kind == tracker_core.TRACK and event.stamp_ns != sequence[1].stamp_ns:
            truth = next(f.truth['a'] for f in sequence if f.stamp_ns == event.stamp_ns)
            assert math.hypot(event.output.u - truth[0], event.output.v - truth[1]) < 0.5
    # tracking now: further detections are ignored, frames give tracks directly
    assert core.on_detection(sequence[3].stamp_ns, u, v, 8.0) == []
    events = core.on_image(sequence[4].stamp_ns, sequence[4].image)
    assert kinds(events, tracker_core.TRACK) == [sequence[4].stamp_ns]


def test_a_detection_before_its_frame_waits_for_it():
    sequence = frames()
    core = tracker()
    u, v, _ = sequence[0].truth['a']
    assert core.on_detection(sequence[0].stamp_ns, u, v, 8.0) == []
    events = core.on_image(sequence[0].stamp_ns, sequence[0].image)
    assert kinds(events, tracker_core.INITIALISED) == [sequence[0].stamp_ns]
    assert kinds(events, tracker_core.TRACK) == [sequence[0].stamp_ns]


def test_the_first_detection_backfills_older_frames_with_reversed_rates():
    sequence = frames()
    core = tracker(backfill_frames=3)
    for frame in sequence[:5]:
        core.on_image(frame.stamp_ns, frame.image)
    u, v, _ = sequence[4].truth['a']
    events = core.on_detection(sequence[4].stamp_ns, u, v, 8.0)
    backfilled = [e for e in events if e.detail == tracker_core.BACKFILL]
    assert [e.stamp_ns for e in backfilled] == [f.stamp_ns for f in sequence[3:0:-1]]
    for event in backfilled:
        truth = next(f.truth['a'] for f in sequence if f.stamp_ns == event.stamp_ns)
        assert math.hypot(event.output.u - truth[0], event.output.v - truth[1]) < 0.5
    # the beacon moves one way in forward time: the backfilled rates agree with the forward ones
    forward = core.on_image(sequence[5].stamp_ns, sequence[5].image)[0].output
    assert all(np.sign(e.output.du) == np.sign(forward.du) for e in backfilled
               if abs(forward.du) > 1.0)
    assert core.counts['backfilled'] == 3


def test_stale_detections_and_backward_stamps():
    sequence = frames(n=4)
    core = tracker(buffer_frames=2, backfill_frames=0)
    for frame in sequence:
        core.on_image(frame.stamp_ns, frame.image)
    u, v, _ = sequence[0].truth['a']
    assert kinds(core.on_detection(sequence[0].stamp_ns, u, v, 8.0),
                 tracker_core.STALE_DETECTION) == [sequence[0].stamp_ns]
    u, v, _ = sequence[3].truth['a']
    assert kinds(core.on_detection(sequence[3].stamp_ns, u, v, 8.0),
                 tracker_core.TRACK) == [sequence[3].stamp_ns]
    # the bag again: the tracker starts afresh, waiting for a detection
    events = core.on_image(sequence[0].stamp_ns, sequence[0].image)
    assert [e.kind for e in events] == [tracker_core.RESTARTED, tracker_core.STATUS]
    assert events[1].output.state == 'waiting' and core.counts['restarts'] == 1


def detector(**given):
    """Build a DetectorCore (colour and priors only: synthetic frames follow no map)."""
    values = dict(use_geometry=False)
    values.update(given)
    return DetectorCore(values_from_parameters(detector_core.PARAMS, values))


def test_the_detector_judges_a_frame_by_earlier_frames_only():
    core = detector()
    assert core.wanted(100, now=0.0) == ['a', 'b']
    core.on_status('a', 100, 'tracking', 10.0, 20.0, now=0.0)
    core.on_status('b', 100, 'waiting', math.nan, math.nan, now=0.0)
    # what the trackers said about frame 100 does not change frame 100's detections
    assert core.wanted(100, now=0.0) == ['a', 'b']
    assert core.wanted(101, now=0.0) == ['b']
    # two statuses for one frame (waiting, then tracking after a detection): the last counts
    core.on_status('b', 100, 'tracking', 30.0, 40.0, now=0.0)
    assert core.wanted(101, now=0.0) == []
    # a tracker silent for status_timeout s is detected anyway
    assert core.wanted(101, now=5.0) == ['a', 'b']
    core.on_status('a', 150, 'lost', 11.0, 21.0, now=0.0)
    assert core.priors(101) == {'a': (10.0, 20.0), 'b': (30.0, 40.0)}
    assert core.priors(151)['a'] == (11.0, 21.0)


def test_anchors_are_earlier_tracks_moved_to_the_frame():
    core = detector()
    core.on_track('a', 1_000_000_000, 100.0, 200.0, 10.0, -20.0)
    core.on_track('a', 2_000_000_000, 300.0, 300.0, 0.0, 0.0)   # the frame itself: not used
    anchors = core.anchors(1_100_000_000, wanted=['b'])
    assert np.allclose(anchors['a'], (101.0, 198.0))
    assert core.anchors(1_100_000_000, wanted=['a', 'b']) == {}
    assert core.anchors(1_700_000_000, wanted=['b']) == {}      # older than anchor_max_age


def test_the_detector_finds_both_beacons_and_restarts_on_backward_stamps():
    sequence = frames(n=2)
    core = detector(initial_pixels=[1.0, 2.0, -1.0, -1.0])
    frame = sequence[1]
    assert not core.begin_frame(frame.stamp_ns)
    wanted = core.wanted(frame.stamp_ns, now=0.0)
    found = core.detect(frame.image, frame.stamp_ns, wanted)
    for name in 'ab':
        u, v, _ = frame.truth[name]
        assert math.hypot(found[name].u - u, found[name].v - v) < 0.5
    assert core.summary(wanted, found) == (True, 'detected a, b')
    core.on_status('a', frame.stamp_ns, 'tracking', 5.0, 5.0, now=0.0)
    assert core.begin_frame(sequence[0].stamp_ns)          # stamps went back
    assert core.priors(10 ** 12) == {'a': (1.0, 2.0)}       # back to the initial pixels


def test_a_refused_detection_is_answered_with_a_refused_status():
    core = tracker()
    noise = np.random.default_rng(0).integers(0, 256, (800, 800, 3), np.uint8)
    core.on_image(100, noise)
    events = core.on_detection(100, 400.0, 400.0, 1.0)
    assert [e.kind for e in events] == [tracker_core.REFUSED_DETECTION, tracker_core.STATUS]
    assert events[1].output.state == 'refused' and not core.tracking


def test_a_frame_to_predict_waits_for_the_localizer_word_on_the_previous_frame():
    sequence = frames()
    core = tracker(backfill_frames=0)
    first = sequence[0]
    # not tracking: nothing to predict, nothing to wait for
    assert core.awaits_feedback(first.stamp_ns) is None
    core.on_image(first.stamp_ns, first.image)
    assert core.awaits_feedback(sequence[1].stamp_ns) is None
    u, v, _ = first.truth['a']
    core.on_detection(first.stamp_ns, u, v, 8.0)
    assert core.tracking
    # tracking since frame 0: frame 1 waits for the word on frame 0, which the answer gives
    assert core.awaits_feedback(sequence[1].stamp_ns) == first.stamp_ns
    core.on_feedback(first.stamp_ns, (0.5, 0.5, 0.0))     # a status: not yet the last word
    assert core.awaits_feedback(sequence[1].stamp_ns) == first.stamp_ns
    core.on_final(first.stamp_ns)
    assert core.awaits_feedback(sequence[1].stamp_ns) is None
    # a frame older than the newest (stamps went back: the core restarts) never waits
    assert core.awaits_feedback(first.stamp_ns) is None
    # a frame finished without a pose is a word all the same
    core.on_image(sequence[1].stamp_ns, sequence[1].image)
    assert core.awaits_feedback(sequence[2].stamp_ns) == sequence[1].stamp_ns
    core.on_final(sequence[1].stamp_ns)
    assert core.awaits_feedback(sequence[2].stamp_ns) is None
    # without prediction nothing waits
    plain = tracker(use_prediction=False)
    plain.on_image(first.stamp_ns, first.image)
    plain.on_detection(first.stamp_ns, u, v, 8.0)
    assert plain.tracking and plain.awaits_feedback(sequence[1].stamp_ns) is None


def test_the_detector_waits_only_when_it_has_beacons_to_detect():
    sequence = frames()
    core = DetectorCore(values_from_parameters(detector_core.PARAMS, {}))
    assert core.awaits_feedback(sequence[0].stamp_ns, 0.0) is None     # no previous frame
    core.begin_frame(sequence[0].stamp_ns)
    # nobody tracks yet: both beacons are wanted on frame 1, it waits for the word on frame 0
    assert core.awaits_feedback(sequence[1].stamp_ns, 0.0) == sequence[0].stamp_ns
    core.on_final(sequence[0].stamp_ns)
    assert core.awaits_feedback(sequence[1].stamp_ns, 0.0) is None
    core.begin_frame(sequence[1].stamp_ns)
    for name in ('a', 'b'):
        core.on_status(name, sequence[1].stamp_ns, 'tracking', 1.0, 10.0, 10.0)
    # both tracking on frame 1: nothing to detect on frame 2, no wait
    assert core.awaits_feedback(sequence[2].stamp_ns, 0.0) is None


def test_a_held_frame_goes_on_with_the_answer_the_timeout_or_the_next_frame():
    from omni_tracker.motion_prediction import FeedbackWait
    wait = FeedbackWait(0.5)
    assert not wait.should_hold(None, True)            # the core lacks nothing
    assert not wait.should_hold(10, False)             # no localizer publishes statuses
    assert not FeedbackWait(0.0).should_hold(10, True)  # waiting switched off
    assert wait.should_hold(10, True)
    wait.hold(10, 'frame 11')                          # the wait starts
    assert wait.on_answer(9) is None                   # an older frame's word releases nothing
    assert wait.release_late() == 'frame 11'           # a newer frame came: it goes on late
    assert wait.release_late() is None
    wait.hold(11, 'frame 12')
    assert wait.on_answer(11) == 'frame 12'
    assert wait.pending is None and wait.time_out() is None
    wait.hold(12, 'frame 13')
    assert wait.time_out() == 'frame 13'
    # after a timeout nothing is held until the localizer answers again
    assert not wait.should_hold(13, True)
    wait.on_answer(13)
    assert wait.should_hold(14, True)
    wait.hold(14, 'frame 15')
    assert wait.release_late() == 'frame 15'
    assert wait.counts == {'feedback_waits': 4, 'feedback_timeouts': 1, 'feedback_late': 2}
