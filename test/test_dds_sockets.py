"""
Every DDS participant of a running graph binds UDP only on loopback (or the multicast group).

Sockets bound to 127.0.0.1 cannot send to another host, so this is the proof that no discovery
or data packet leaves the machine; README "DDS stays on this machine" has the interface counters.
"""
import os

from diagnostic_msgs.msg import DiagnosticArray

from omni_common.qos import RELIABLE_QOS
from omni_testing.graph_probe import spin_until
from omni_testing.sockets import outside_loopback, udp_sockets


def test_nodes_bind_udp_only_on_loopback_and_still_discover(node_processes, ros_node):
    heard = set()
    ros_node.create_subscription(
        DiagnosticArray, '/diagnostics',
        lambda msg: heard.update(status.name for status in msg.status), RELIABLE_QOS)
    tracker = node_processes.start('omni_tracker', 'beacon_tracker', node_name='beacon_tracker_a')
    localizer = node_processes.start('omni_localizer', 'localizer')
    # discovery and data across processes still work: the probe hears both nodes' diagnostics
    assert spin_until(ros_node, lambda: {'beacon_tracker_a', 'localizer'} <= heard, 60), \
        (heard, node_processes.dump_logs())
    sockets = {'test process': udp_sockets(os.getpid()),
               'beacon_tracker_a': udp_sockets(tracker.pid),
               'localizer': udp_sockets(localizer.pid)}
    assert all(sockets.values()), sockets  # every participant has its sockets: not vacuous
    leaks = {name: outside_loopback(found) for name, found in sockets.items()}
    assert not any(leaks.values()), leaks
