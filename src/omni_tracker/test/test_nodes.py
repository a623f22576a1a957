"""
Detector + two trackers as separate processes, frames published from the test process.

Covers: frames before initialisation (status 'waiting', no track), a track for every frame once
detected, sub-pixel accuracy against the synthetic truth, bad input (wrong encoding, truncated
frame) without a crash, a tracker killed and restarted mid-run resuming, and a beacon leaving the
image being declared lost while the other keeps tracking.
"""
import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Image

from omni_common.image_codec import bgr_to_image
from omni_common.qos import PER_FRAME_PUBLISHER_QOS, RELIABLE_QOS, SENSOR_QOS
from omni_testing.bags import committed_bag
from omni_testing.graph_probe import spin_for, spin_until, wait_for_node
from omni_tracker.synthetic_scene import SequenceSpec, make_sequence

BASE_NS = 1_000_000_000_000
TRACKER_PARAMS = {
    'a': {'beacon_name': 'a', 'beacon_colour': [40.0, 40.0, 220.0], 'seed': 1},
    'b': {'beacon_name': 'b', 'beacon_colour': [220.0, 90.0, 30.0], 'seed': 2},
}


def stamp_of(ns):
    from builtin_interfaces.msg import Time
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def key(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


class Graph:
    def __init__(self, node):
        self.node = node
        self.pub = node.create_publisher(Image, '/omni/image_raw', SENSOR_QOS)
        self.tracks = {n: {} for n in 'ab'}
        self.status = {n: {} for n in 'ab'}
        for n in 'ab':
            node.create_subscription(Odometry, '/omni/beacon_%s/track' % n,
                                     lambda m,
                                     n=n: self.tracks[n].__setitem__(key(m.header), m),
                                     RELIABLE_QOS)
            node.create_subscription(DiagnosticArray, '/omni/beacon_%s/status' % n,
                                     lambda m, n=n: self.status[n].__setitem__(
                                         key(m.header),
                                         {kv.key: kv.value for kv in m.status[0].values}),
                                     RELIABLE_QOS)
        self.detector_status = set()      # stamps the detector has said its word on
        node.create_subscription(DiagnosticArray, '/omni/detector/status',
                                 lambda m: self.detector_status.add(key(m.header)), RELIABLE_QOS)

    def send(self, frame, names, expect_track=()):
        """Publish one frame; wait for the named trackers' status (and tracks) for its stamp."""
        ns = BASE_NS + frame.stamp_ns
        self.pub.publish(bgr_to_image(frame.image, stamp_of(ns), 'omni_camera_optical_frame'))
        ok = spin_until(self.node, lambda: all(ns in self.status[n] for n in names)
                        and all(ns in self.tracks[n] for n in expect_track), 8.0)
        spin_for(self.node, 0.05)  # roughly a camera's pace, so the detector keeps up
        return ns, ok


def error(track, truth):
    p = track.pose.pose.position
    return math.hypot(p.x - truth[0], p.y - truth[1])


@pytest.mark.timeout(180) if hasattr(pytest.mark, 'timeout') else (lambda f: f)
def test_detector_and_two_trackers_as_processes(node_processes, ros_node):
    frames = list(make_sequence(SequenceSpec(n_frames=56, leave_image=True,
                                             leave_from=30, seed=4)))
    procs = {n: node_processes.start('omni_tracker', 'beacon_tracker', params=TRACKER_PARAMS[n],
                                     node_name='beacon_tracker_%s' % n) for n in 'ab'}
    graph = Graph(ros_node)
    for n in 'ab':
        assert wait_for_node(ros_node, '/beacon_tracker_%s' % n, 20.0), node_processes.dump_logs()
    assert spin_until(ros_node, lambda: graph.pub.get_subscription_count() >= 2, 10.0)

    # Bad input first: wrong encoding and a truncated frame; nobody may crash.
    bad = Image(encoding='yuv422', width=8, height=8, step=16, data=bytes(128))
    truncated = bgr_to_image(frames[0].image, stamp_of(BASE_NS - 1), 'omni_camera_optical_frame')
    truncated.data = bytes(truncated.data[:1000])
    graph.pub.publish(bad)
    graph.pub.publish(truncated)
    spin_for(ros_node, 0.5)

    # Frames before any detection: status 'waiting', no track.
    for frame in frames[:3]:
        ns, ok = graph.send(frame, 'ab')
        assert ok, node_processes.dump_logs()
        assert all(graph.status[n][ns]['state'] == 'waiting' for n in 'ab')
        assert not graph.tracks['a'] and not graph.tracks['b']

    # The synthetic frames do not follow the beacon map: colour and last positions only.
    detector = node_processes.start('omni_tracker', 'beacon_detector',
                                    params={'use_geometry': False})
    assert wait_for_node(ros_node, '/beacon_detector', 20.0), node_processes.dump_logs()
    assert spin_until(ros_node, lambda: graph.pub.get_subscription_count() >= 3, 10.0)

    errors = {'a': [], 'b': []}
    # The first detection can go out before the trackers' subscriptions have matched the
    # detector's publisher; the next frame brings another. From then on: a track every frame.
    started = None
    for frame in frames[3:14]:
        ns, ok = graph.send(frame, 'ab', expect_track='ab' if started is not None else '')
        assert ok, node_processes.dump_logs()
        if started is None:
            spin_until(ros_node, lambda: all(ns in graph.tracks[n] for n in 'ab'), 1.0)
            if not all(ns in graph.tracks[n] for n in 'ab'):
                continue
            started = frame.index
        for n in 'ab':
            errors[n].append(error(graph.tracks[n][ns], frame.truth[n]))

    assert started is not None and started <= 5, node_processes.dump_logs()

    # Kill tracker b mid-run; a keeps tracking every frame.
    procs['b'].kill()
    for frame in frames[14:17]:
        ns, ok = graph.send(frame, 'a', expect_track='a')
        assert ok, node_processes.dump_logs()
        errors['a'].append(error(graph.tracks['a'][ns], frame.truth['a']))

    procs['b'] = node_processes.start('omni_tracker', 'beacon_tracker', params=TRACKER_PARAMS['b'],
                                      node_name='beacon_tracker_b')
    assert wait_for_node(ros_node, '/beacon_tracker_b', 20.0)
    assert spin_until(ros_node, lambda: graph.pub.get_subscription_count() >= 3, 10.0)
    # The count below measures the tracker resuming, not DDS discovery: wait until the new
    # process's detection subscription and track publisher are on the graph (slow under load).
    assert spin_until(ros_node, lambda: ros_node.count_subscribers('/omni/beacon_b/detection') >= 1
                      and ros_node.count_publishers('/omni/beacon_b/track') >= 1
                      and ros_node.count_publishers('/omni/beacon_b/status') >= 1, 10.0)
    spin_for(ros_node, 0.5)
    resumed_at = None
    for frame in frames[17:]:
        # Discovery may still count the killed subscriber, so b's first frames can be missed.
        ns, ok = graph.send(frame, 'a', expect_track='a')
        assert ok, node_processes.dump_logs()
        spin_until(ros_node, lambda: ns in graph.status['b'], 2.0)
        errors['a'].append(error(graph.tracks['a'][ns], frame.truth['a']))
    # b answers every frame it received, late on a busy machine: judge it once it answered
    # the last frame (a track goes out before its frame's status)
    last_ns = BASE_NS + frames[-1].stamp_ns
    assert spin_until(ros_node, lambda: last_ns in graph.status['b'], 30.0), \
        node_processes.dump_logs()
    for frame in frames[17:]:
        ns = BASE_NS + frame.stamp_ns
        if ns in graph.tracks['b']:
            if resumed_at is None:
                resumed_at = frame.index
            if not np.isnan(frame.truth['b'][0]) and frame.truth['b'][2] > 0.9:
                errors['b'].append(error(graph.tracks['b'][ns], frame.truth['b']))
    b_states = [(f.index, graph.status['b'].get(BASE_NS + f.stamp_ns, {}).get('state'),
                 graph.status['b'].get(BASE_NS + f.stamp_ns, {}).get('confidence'),
                 BASE_NS + f.stamp_ns in graph.tracks['b']) for f in frames[17:]]
    # How soon b resumes is how soon the detector's publisher discovers the new process's
    # subscription (seen: 3 to 7 frames under load), so only that it resumes is asserted here;
    # re-acquisition on the first delivered detection is tracker_core's (test_cores.py).
    assert resumed_at is not None, (b_states, node_processes.dump_logs())

    # b drifted out of the image: it must have been declared lost, with no track for the frames
    # where it is outside.
    outside = [BASE_NS + f.stamp_ns for f in frames if np.isnan(f.truth['b'][0])]
    assert outside, 'the sequence must take beacon b out of the image'
    assert all(graph.status['b'][ns]['state'] != 'tracking' for ns in outside
               if ns in graph.status['b'])
    assert any(ns in graph.status['b'] for ns in outside)
    assert not any(ns in graph.tracks['b'] for ns in outside)

    for n in 'ab':
        rms = float(np.sqrt(np.mean(np.square(errors[n]))))
        assert rms <= 0.5, (n, rms, errors[n])
    for proc in list(procs.values()) + [detector]:
        assert proc.alive(), node_processes.dump_logs()


@pytest.mark.timeout(180) if hasattr(pytest.mark, 'timeout') else (lambda f: f)
def test_processes_with_the_beacon_map_on_the_occlusion_bag(node_processes, ros_node):
    """
    Detector (beacon map on, the default) + two trackers on the committed occlusion bag.

    B is tracked on every frame, A is declared lost behind the occluder and re-detected (checked
    against B's live track) when it comes back; no track is ever off its beacon.
    """
    from omni_common.ground_truth import bag_frames
    frames = list(bag_frames(committed_bag('stress_occlusion_short')))
    for n in 'ab':
        node_processes.start('omni_tracker', 'beacon_tracker', params=TRACKER_PARAMS[n],
                             node_name='beacon_tracker_%s' % n)
    node_processes.start('omni_tracker', 'beacon_detector')
    graph = Graph(ros_node)
    for name in ('/beacon_tracker_a', '/beacon_tracker_b', '/beacon_detector'):
        assert wait_for_node(ros_node, name, 20.0), node_processes.dump_logs()
    assert spin_until(ros_node, lambda: graph.pub.get_subscription_count() >= 3 and all(
        ros_node.count_subscribers('/omni/beacon_%s/detection' % n) >= 1 for n in 'ab'), 10.0)
    spin_for(ros_node, 1.0)   # let the detector <-> tracker endpoints match
    stamps = []
    for image, stamp, truth in frames:
        ns = int(round(stamp * 1e9))
        stamps.append(ns)
        graph.pub.publish(bgr_to_image(image, stamp_of(ns), 'omni_camera_optical_frame'))
        # each frame has the trackers' and the detector's word before the next goes out (the
        # detector keeps only the newest frame: sent faster than it works, it skips frames)
        assert spin_until(ros_node, lambda: all(ns in graph.status[n] for n in 'ab')
                          and ns in graph.detector_status, 60.0), node_processes.dump_logs()
        spin_for(ros_node, 0.1)
    spin_for(ros_node, 0.5)
    for n in 'ab':
        for ns, (_, _, truth) in zip(stamps, frames):
            if ns in graph.tracks[n]:
                u, v, visible = truth[n]
                # Coasting through the first hidden frame (lost needs two misses) stays near it.
                limit = 1.0 if visible >= 0.5 else 8.0
                assert error(graph.tracks[n][ns], truth[n]) < limit, (n, ns, visible)
    # B: a track for every frame after the first detection (frame 0, or 1 if it raced).
    assert all(ns in graph.tracks['b'] for ns in stamps[1:]), node_processes.dump_logs()
    states_a = [graph.status['a'][ns]['state'] for ns in stamps]
    hidden = [k for k, (_, _, t) in enumerate(frames) if t['a'][2] < 0.05]
    assert hidden and 'lost' in states_a[hidden[0]:hidden[0] + 3], states_a
    back = hidden[-1] + 1
    assert any(stamps[k] in graph.tracks['a'] for k in range(back, len(frames))), states_a


def test_a_late_detection_backfills_the_frames_before_it(node_processes, ros_node):
    """
    A late first detection: the tracker tracks backwards so the frames before it get tracks.

    The detector may skip the first frames (busy, or a best-effort frame lost at start-up).
    """
    from geometry_msgs.msg import PoseWithCovarianceStamped
    frames = list(make_sequence(SequenceSpec(n_frames=8, seed=5)))
    node_processes.start('omni_tracker', 'beacon_tracker',
                         params=dict(TRACKER_PARAMS['a'], backfill_frames=5),
                         node_name='beacon_tracker_a')
    graph = Graph(ros_node)
    detection_pub = ros_node.create_publisher(PoseWithCovarianceStamped,
                                              '/omni/beacon_a/detection',
                                              PER_FRAME_PUBLISHER_QOS)
    assert wait_for_node(ros_node, '/beacon_tracker_a', 20.0), node_processes.dump_logs()
    assert spin_until(ros_node, lambda: graph.pub.get_subscription_count() >= 1
                      and detection_pub.get_subscription_count() >= 1, 10.0)
    stamps = []
    for frame in frames[:6]:
        ns, ok = graph.send(frame, 'a')
        assert ok and graph.status['a'][ns]['state'] == 'waiting', node_processes.dump_logs()
        stamps.append(ns)
    detection = PoseWithCovarianceStamped()
    detection.header.stamp = stamp_of(stamps[-1])
    u, v, _ = frames[5].truth['a']
    detection.pose.pose.position.x, detection.pose.pose.position.y = float(u), float(v)
    detection.pose.pose.position.z = 8.0
    detection_pub.publish(detection)
    assert spin_until(ros_node, lambda: all(ns in graph.tracks['a'] for ns in stamps), 10.0), \
        (sorted(graph.tracks['a']), node_processes.dump_logs())
    for ns, frame in zip(stamps, frames):
        assert error(graph.tracks['a'][ns], frame.truth['a']) < 0.5


def test_a_tracker_holds_a_frame_for_the_localizer_word_on_the_previous_one(
        node_processes, ros_node):
    """
    A tracking tracker predicts a frame from the previous frame's pose: it waits for its status.

    The test is the localizer (it publishes /agv/pose_status). Tracker a waits up to 10 s,
    tracker b 0.5 s: b answers frame 1 after its timeout while a still holds it. Frame 2 comes:
    a answers frame 1 late (it waits no longer once a newer frame is in) and holds frame 2 for
    the word on frame 1; b, timed out with no word since, takes frame 2 at once. a answers
    frame 2 once the status of frame 1 comes.
    """
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from omni_common.frame_status import POSE_STATUS_TOPIC, pose_status_message
    from std_msgs.msg import Header
    frames = list(make_sequence(SequenceSpec(n_frames=3, seed=5)))
    timeouts = {'a': 10.0, 'b': 0.5}
    for n in 'ab':
        node_processes.start('omni_tracker', 'beacon_tracker', node_name='beacon_tracker_%s' % n,
                             params=dict(TRACKER_PARAMS[n], feedback_timeout=timeouts[n]))
    graph = Graph(ros_node)
    localizer = ros_node.create_publisher(DiagnosticArray, POSE_STATUS_TOPIC,
                                          PER_FRAME_PUBLISHER_QOS)
    detections = {n: ros_node.create_publisher(PoseWithCovarianceStamped,
                                               '/omni/beacon_%s/detection' % n,
                                               PER_FRAME_PUBLISHER_QOS)
                  for n in 'ab'}
    diagnostics = {}
    ros_node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diagnostics.update(
        {s.name: {kv.key: kv.value for kv in s.values} for s in m.status}), RELIABLE_QOS)
    for n in 'ab':
        assert wait_for_node(ros_node, '/beacon_tracker_%s' % n, 20.0), node_processes.dump_logs()
    assert spin_until(ros_node, lambda: graph.pub.get_subscription_count() >= 2
                      and localizer.get_subscription_count() >= 2
                      and all(d.get_subscription_count() >= 1 for d in detections.values()),
                      10.0), node_processes.dump_logs()
    ns0, ok = graph.send(frames[0], 'ab')
    assert ok, node_processes.dump_logs()
    for n in 'ab':
        detection = PoseWithCovarianceStamped()
        detection.header.stamp = stamp_of(ns0)
        u, v, _ = frames[0].truth[n]
        detection.pose.pose.position.x, detection.pose.pose.position.y = float(u), float(v)
        detection.pose.pose.position.z = 8.0
        detections[n].publish(detection)
    assert spin_until(ros_node, lambda: all(ns0 in graph.tracks[n] for n in 'ab'), 10.0), \
        node_processes.dump_logs()
    stamps = []
    for frame in frames[1:]:
        # both trackers hold frame 1; b gives up on it after 0.5 s and, with no word from the
        # localizer since, takes frame 2 at once
        ns = BASE_NS + frame.stamp_ns
        stamps.append(ns)
        graph.pub.publish(bgr_to_image(frame.image, stamp_of(ns), 'omni_camera_optical_frame'))
        assert spin_until(ros_node, lambda: ns in graph.status['b'], 20.0), \
            node_processes.dump_logs()
    # a took frame 1 late when frame 2 came, and holds frame 2 for the word on frame 1
    assert spin_until(ros_node, lambda: stamps[0] in graph.status['a'], 20.0), \
        node_processes.dump_logs()
    assert stamps[1] not in graph.status['a']
    localizer.publish(pose_status_message(Header(stamp=stamp_of(stamps[0]), frame_id='map'),
                                          'unconfirmed', 2))
    assert spin_until(ros_node, lambda: stamps[1] in graph.status['a'], 20.0), \
        node_processes.dump_logs()
    assert all(graph.status[n][ns]['state'] == 'tracking' for n in 'ab' for ns in stamps)
    expected = {'a': ('2', '0', '1'), 'b': ('1', '1', '0')}    # held, timed out, went on late

    def counted():
        return all(tuple(diagnostics.get('beacon_tracker_%s' % n, {}).get('feedback_' + key)
                         for key in ('waits', 'timeouts', 'late')) == expected[n]
                   for n in 'ab')
    assert spin_until(ros_node, counted, 10.0), diagnostics
