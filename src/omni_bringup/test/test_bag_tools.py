"""replay -> record round trip across separate processes, and the tools' error handling."""
import os
import signal
import subprocess

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import PoseStamped
from rosbags.rosbag2 import Reader

from omni_common.bag_io import BagReader, BagWriter
from omni_common.image_codec import bgr_to_image
from omni_common.qos import RELIABLE_QOS, SENSOR_QOS
from omni_testing.graph_probe import wait_for_node
from omni_testing.processes import find_executable, wait_until

FRAMES = 20


@pytest.fixture(scope='module')
def source_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('bags') / 'source'
    rng = np.random.default_rng(7)
    with BagWriter(path) as bag:
        bag.add_topic('/omni/image_raw', 'sensor_msgs/msg/Image', SENSOR_QOS)
        bag.add_topic('/ground_truth/pose', PoseStamped, RELIABLE_QOS)
        for i in range(FRAMES):
            t = 1_700_000_000_000_000_000 + i * 50_000_000
            image = bgr_to_image(rng.integers(0, 256, (120, 160, 3), dtype=np.uint8),
                                 frame_id='cam')
            image.header.stamp.sec, image.header.stamp.nanosec = divmod(t, 10**9)
            bag.write('/omni/image_raw', t, image)
            pose = PoseStamped()
            pose.header.stamp = image.header.stamp
            pose.header.frame_id = 'map'
            pose.pose.position.x = i * 0.1
            bag.write('/ground_truth/pose', t, pose)
    return path


def payloads(path):
    by_topic = {}
    for topic, _, data, _ in BagReader(path).messages():
        by_topic.setdefault(topic, []).append(data)
    return by_topic


def test_replay_record_round_trip_is_byte_identical(source_bag, tmp_path, node_processes,
                                                    ros_node):
    out = tmp_path / 'recorded'
    # topics of this test only: another session that drew the same domain id cannot leak in
    prefix = '/round_trip_%d' % os.getpid()
    names = {'/omni/image_raw': prefix + '/image_raw', '/ground_truth/pose': prefix + '/pose'}
    replay = node_processes.start('omni_bringup', 'replay', [
        source_bag, '--wait-for-subscribers', '1', '--quiet',
        '--remap'] + ['%s:=%s' % pair for pair in names.items()])
    # the replay process is its own node on the graph, waiting for its audience
    assert wait_for_node(ros_node, '/omni_replay', timeout=20), node_processes.dump_logs()
    record = node_processes.start('omni_bringup', 'record',
                                  [out, '--topics'] + list(names.values()))
    # replay exits once record has acknowledged every reliable message; record, stopped then,
    # must still write all of them (it drains its queues on SIGINT)
    assert wait_until(lambda: not replay.alive(), 120), node_processes.dump_logs()
    assert replay.popen.returncode == 0, replay.log()
    assert record.stop() == 0, record.log()

    meta = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9
    recorded, original = payloads(out), payloads(source_bag)
    poses = recorded.get(names['/ground_truth/pose'], [])
    assert poses == original['/ground_truth/pose'], (len(poses), node_processes.dump_logs())
    # best effort may lose a frame on a starved machine; what arrives is byte-identical, in order
    images = iter(original['/omni/image_raw'])
    kept = recorded.get(names['/omni/image_raw'], [])
    assert all(image in images for image in kept) and len(kept) >= FRAMES // 2, len(kept)
    renamed = {names[topic]: topic for topic in names}
    with Reader(out) as plain:  # readable by stock rosbags
        qos = {renamed[c.topic]: c.ext.offered_qos_profiles for c in plain.connections}
        assert qos['/omni/image_raw'][0].reliability.name == 'BEST_EFFORT'
        assert qos['/ground_truth/pose'][0].reliability.name == 'RELIABLE'


def run_tool(name, *args):
    return subprocess.run([find_executable('omni_bringup', name)] + [str(a) for a in args],
                          capture_output=True, text=True, timeout=60)


def corrupt_copy(source, tmp_path, how):
    target = tmp_path / how
    target.mkdir()
    for f in source.iterdir():
        data = f.read_bytes()
        if f.suffix == '.mcap':
            data = data[:len(data) // 3] if how == 'truncated' else bytes(len(data))
        (target / f.name).write_bytes(data)
    return target


@pytest.mark.parametrize('case', ['missing', 'folder', 'truncated', 'zeroed', 'plain_file'])
def test_replay_bad_input_is_one_line_and_nonzero(case, source_bag, tmp_path):
    if case == 'missing':
        path = tmp_path / 'missing'
    elif case == 'folder':
        path = tmp_path
    elif case == 'plain_file':
        path = tmp_path / 'notes.txt'
        path.write_text('hello')
    else:
        path = corrupt_copy(source_bag, tmp_path, case)
    result = run_tool('replay', path, '--quiet')
    assert result.returncode != 0
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith('replay: error:'), result.stderr
    assert 'Traceback' not in result.stderr


def test_replay_unknown_topic_is_reported(source_bag):
    result = run_tool('replay', source_bag, '--topics', '/nope', '--quiet')
    assert result.returncode != 0 and 'not in the bag' in result.stderr


def test_record_never_overwrites(source_bag, tmp_path):
    before = payloads(source_bag)
    result = run_tool('record', source_bag, '--topics', '/x', '--duration', '0.1', '--quiet')
    assert result.returncode != 0
    assert 'not overwriting' in result.stderr and 'Traceback' not in result.stderr
    assert payloads(source_bag) == before
    missing_parent = run_tool('record', tmp_path / 'no' / 'such' / 'bag', '--all', '--quiet')
    assert missing_parent.returncode != 0 and 'does not exist' in missing_parent.stderr


def test_replay_loop_clock_remap_and_rate(source_bag, node_processes, ros_node):
    from rosgraph_msgs.msg import Clock
    clock, poses = [], []
    ros_node.create_subscription(Clock, '/clock', lambda m: clock.append(
        m.clock.sec * 10**9 + m.clock.nanosec), RELIABLE_QOS)
    ros_node.create_subscription(PoseStamped, '/replayed/pose', lambda m: poses.append(
        m.pose.position.x), RELIABLE_QOS)
    replay = node_processes.start('omni_bringup', 'replay', [
        source_bag, '--topics', '/ground_truth/pose',
        '--remap', '/ground_truth/pose:=/replayed/pose',
        '--loop', '--clock', '--rate', '4', '--wait-for-subscribers', '--quiet'])
    from omni_testing.graph_probe import spin_until
    # 20 poses span 0.95 s of bag time; at rate 4 a pass is ~0.24 s: several passes soon.
    assert spin_until(ros_node, lambda: len(poses) >= 2 * FRAMES + 5, 30), replay.log()
    assert replay.alive()  # --loop keeps going until stopped
    assert replay.stop() == 0
    first_pass = poses[:FRAMES]
    assert first_pass == pytest.approx([i * 0.1 for i in range(FRAMES)])
    assert poses[FRAMES:2 * FRAMES] == first_pass
    start = 1_700_000_000_000_000_000
    assert clock and all(start <= t <= start + 19 * 50_000_000 for t in clock)
    # within a pass the clock never runs backwards
    backwards = sum(1 for a, b in zip(clock, clock[1:]) if b < a)
    assert backwards <= len(poses) // FRAMES + 1


def test_record_writes_every_message_received_before_sigint(tmp_path, node_processes, ros_node):
    """Issue 13.4: messages acknowledged to record are in the bag, however soon SIGINT comes."""
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String
    count = 300
    qos = QoSProfile(depth=count, reliability=ReliabilityPolicy.RELIABLE)
    topic = '/notes_%d' % os.getpid()   # nothing from another session on this topic
    publisher = ros_node.create_publisher(String, topic, qos)
    out = tmp_path / 'notes_bag'
    record = node_processes.start('omni_bringup', 'record', [out, '--topics', topic])
    assert wait_until(lambda: publisher.get_subscription_count() >= 1, 60), record.log()
    for i in range(count):
        publisher.publish(String(data='note %d' % i))
    # acknowledged = in record's subscription queue, whether or not its callback ran yet
    assert publisher.wait_for_all_acked(Duration(seconds=60)), record.log()
    assert record.stop(signal.SIGINT) == 0, record.log()
    assert 'wrote %d messages' % count in record.log(), record.log()
    with BagReader(out) as bag:
        assert bag.topics[topic].count == count
        data = [m.data for _, _, m in bag.decoded([topic])]
    assert data == ['note %d' % i for i in range(count)]


def test_record_overwrite_keeps_the_users_other_files(source_bag, tmp_path):
    """Issue 14.1: --overwrite replaces the bag, never the notes beside it."""
    import shutil
    target = tmp_path / 'session'
    shutil.copytree(source_bag, target)
    (target / 'notes.txt').write_text('lens cleaned before this run')
    result = run_tool('record', target, '--topics', '/x', '--duration', '0.1', '--overwrite',
                      '--quiet')
    assert result.returncode == 0, result.stderr
    assert (target / 'notes.txt').read_text() == 'lens cleaned before this run'
    with BagReader(target) as bag:
        assert bag.message_count == 0
    plain = tmp_path / 'plain'
    plain.mkdir()
    (plain / 'notes.txt').write_text('mine')
    refused = run_tool('record', plain, '--all', '--duration', '0.1', '--overwrite', '--quiet')
    assert refused.returncode != 0 and 'not a rosbag2 bag' in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1 and 'Traceback' not in refused.stderr
    assert (plain / 'notes.txt').read_text() == 'mine'


def test_replay_refuses_an_image_topic_of_the_wrong_type(tmp_path):
    """Issue 14.8: one clear line instead of publishing what no node can read."""
    path = tmp_path / 'wrong_type'
    with BagWriter(path) as bag:
        bag.add_topic('/omni/image_raw', PoseStamped, RELIABLE_QOS)
        bag.write('/omni/image_raw', 1, PoseStamped())
    result = run_tool('replay', path, '--quiet')
    lines = result.stderr.strip().splitlines()
    assert result.returncode != 0 and len(lines) == 1 and 'Traceback' not in result.stderr
    assert 'geometry_msgs/msg/PoseStamped, not sensor_msgs/msg/Image' in lines[0], lines
