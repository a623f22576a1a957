"""
The single-process perception graph (issue 13.2) gives the multi-process graph's poses.

Both are started from omni_bringup.graph with the same parameter file: the detector, both
trackers and the localizer once as a process each, once inside one ``perception_graph``
process (one image subscription shared by the nodes, an executor per node). The committed
occlusion excerpt is replayed in lockstep into each; the /agv/pose messages must be
byte-identical, every frame must get its outcome from the localizer (the same last outcome in
both graphs), and the single process must stop on SIGINT with exit code 0. The single process
hands a frame from node to node in one pass, in the offline graph's order: its poses are also
those of the graph's cores run offline (omni_bringup.offline_graph), byte for byte.
"""
import collections
import signal
from pathlib import Path

from omni_bringup.offline_graph import run_bag
from omni_common.stamps import ns_to_stamp
from omni_lab import bag_eval
from omni_lab.perception_graph import PoseCollector, start_perception_graph
from omni_localizer.localizer_messages import pose_message
from omni_testing.graph_probe import spin_until
from rclpy.serialization import serialize_message

BAGS = Path(__file__).resolve().parents[1] / 'bags'
FRAMES = 10


def lockstep_poses(bag, node_processes, ros_node, single_process):
    """Start the graph, replay ``bag`` in lockstep; the collector once every pose is in."""
    collector = PoseCollector(ros_node)
    nodes = start_perception_graph(node_processes, single_process=single_process)
    assert spin_until(ros_node, collector.connected, 120), node_processes.dump_logs()
    # one image subscription in the single process (shared by its nodes), three otherwise
    replay = node_processes.start('omni_bringup', 'replay', [
        bag, '--topics', '/omni/image_raw', '--lockstep', '--wait-for-subscribers',
        '1' if single_process else '3', '--wait-timeout', '120', '--lockstep-timeout', '60',
        '--quiet'])
    finished = spin_until(ros_node, lambda: not replay.alive() and collector.complete(), 300)
    assert finished, node_processes.dump_logs()
    assert replay.popen.returncode == 0, replay.log()
    assert '0 timed out' in replay.log(), replay.log()
    for subscription in collector.subscriptions:
        ros_node.destroy_subscription(subscription)
    return collector, nodes


def final_outcomes(collector):
    """{stamp: the localizer's last (result, beacons) for the frame}."""
    return {stamp: (result, beacons) for stamp, result, beacons in collector.outcomes}


def offline_poses(bag):
    """Return the /agv/pose messages (CDR bytes) of the graph's cores run offline on ``bag``."""
    values = bag_eval.graph_setup()[2]
    offline = run_bag(bag, values, progress=False)
    return [serialize_message(pose_message(r.result, ns_to_stamp(r.stamp_ns),
                                           values.localizer.map_frame))
            for r in offline.results if r.ok]


def test_single_process_graph_gives_the_multi_process_poses(node_processes, ros_node):
    bag = str(BAGS / 'stress_occlusion_short')
    multi, _ = lockstep_poses(bag, node_processes, ros_node, single_process=False)
    node_processes.stop_all()
    node_processes.processes.clear()
    single, nodes = lockstep_poses(bag, node_processes, ros_node, single_process=True)
    (process,) = set(nodes.values())
    assert len({stamp for stamp, _, _ in single.outcomes}) == FRAMES, single.outcomes
    assert single.poses, 'no pose at all'
    assert collections.Counter(bytes(p) for p in single.poses) == \
        collections.Counter(bytes(p) for p in multi.poses), (len(single.poses), len(multi.poses))
    assert [bytes(p) for p in single.poses] == offline_poses(bag)
    # A frame's last outcome is the one the graph acts on. The earlier ones may differ: a
    # localizer whose subscriptions matched a tracker only after that tracker's first frame
    # gets the frame's messages from their history (omni_common.qos), tracks and statuses in
    # either order, and may answer with every beacon at once.
    assert final_outcomes(single) == final_outcomes(multi), (single.outcomes, multi.outcomes)
    assert process.stop(signal.SIGINT) == 0, process.log()
    log = process.log()
    assert 'localizer stopping: %d poses published' % len(single.poses) in log, log
    assert 'Traceback' not in log and 'never retrieved' not in log, log
