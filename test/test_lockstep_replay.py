"""
Lockstep replay (issue 13.1, 14.3): the same bag gives the same poses on a busy machine.

The detector, both trackers and the localizer run as separate processes; ``replay --lockstep``
(another process) sends each image only when all of them have reported on the previous one. The
/agv/pose messages of a run on an idle machine and of a run with a CPU hog beside the graph
must be byte-identical, with no frame timed out; a bag looped three times gives its poses three
times over (the trackers and the localizer's synchroniser restart on the backward stamp jump).
"""
import collections
import subprocess
import sys
from pathlib import Path

from omni_testing.graph_probe import spin_until
from omni_lab.perception_graph import PoseCollector, start_perception_graph

BAGS = Path(__file__).resolve().parents[1] / 'bags'


def lockstep_run(bag, node_processes, ros_node, passes=None):
    """Start the graph, replay ``bag`` in lockstep; (pose bytes in arrival order, replay log)."""
    collector = PoseCollector(ros_node)
    start_perception_graph(node_processes)
    assert spin_until(ros_node, collector.connected, 120), node_processes.dump_logs()
    args = [bag, '--topics', '/omni/image_raw', '--lockstep', '--wait-for-subscribers', '3',
            '--wait-timeout', '120', '--lockstep-timeout', '60', '--quiet']
    args += ['--loop', passes] if passes else []
    replay = node_processes.start('omni_bringup', 'replay', args)
    # the replay exits after the localizer reported on the last frame; then the last pose is due
    finished = spin_until(ros_node, lambda: not replay.alive() and collector.complete(), 300)
    assert finished, node_processes.dump_logs()
    assert replay.popen.returncode == 0, replay.log()
    for subscription in collector.subscriptions:   # the next run is not this one's business
        ros_node.destroy_subscription(subscription)
    return collector, replay.log()


def assert_no_timeouts(log):
    assert '0 timed out' in log, log


def test_lockstep_poses_are_identical_idle_and_with_a_cpu_hog(node_processes, ros_node):
    bag = str(BAGS / 'stress_occlusion_short')
    idle, log = lockstep_run(bag, node_processes, ros_node, passes=3)
    assert_no_timeouts(log)
    node_processes.stop_all()
    node_processes.processes.clear()
    hog = subprocess.Popen([sys.executable, '-c', 'while True: pass'])
    try:
        loaded, log = lockstep_run(bag, node_processes, ros_node)
    finally:
        hog.kill()
        hog.wait()
    assert_no_timeouts(log)
    frames = 10
    # every frame of every pass got its outcome from the localizer
    assert len({stamp for stamp, _, _ in loaded.outcomes}) == frames, loaded.outcomes
    assert loaded.poses, 'no pose at all'
    # three passes: each pose of the single loaded pass three times, nothing else
    looped = collections.Counter(bytes(p) for p in idle.poses)
    single = collections.Counter(bytes(p) for p in loaded.poses)
    assert looped == collections.Counter({pose: 3 * n for pose, n in single.items()}), (
        len(idle.poses), len(loaded.poses))
