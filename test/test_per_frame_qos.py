"""
Issue 13: the perception graph's nodes never miss each other's first per-frame messages.

The detector, both trackers and the localizer run as separate processes. Every per-frame topic
between them is published with a history for late-matching subscriptions (transient-local,
with a lifespan: omni_common.qos.PER_FRAME_PUBLISHER_QOS) and every node that reads one
subscribes transient-local; /agv/pose stays volatile (its poses reach the detector and the
trackers in the localizer's per-frame status, and a navigator must get no old pose).
"""
from omni_common.qos import PER_FRAME_LIFESPAN
from omni_lab.perception_graph import start_perception_graph
from omni_testing.graph_probe import spin_until
from rclpy.qos import DurabilityPolicy

DETECTOR, LOCALIZER = 'beacon_detector', 'localizer'
TRACKERS = {name: 'beacon_tracker_%s' % name for name in 'ab'}
EVERY_NODE = {DETECTOR, LOCALIZER, *TRACKERS.values()}


def per_frame_readers():
    """{topic: (its publishing node, the nodes that read it)} between the graph's nodes."""
    # a node's own statuses reach its lockstep feedback directly, not over DDS
    topics = {'/omni/detector/status': (DETECTOR, set(TRACKERS.values())),
              '/agv/pose_status': (LOCALIZER, EVERY_NODE - {LOCALIZER})}
    for name, tracker in TRACKERS.items():
        topics['/omni/beacon_%s/detection' % name] = (DETECTOR, {tracker})
        topics['/omni/beacon_%s/track' % name] = (tracker, {LOCALIZER, DETECTOR})
        topics['/omni/beacon_%s/status' % name] = (tracker, EVERY_NODE - {tracker})
    return topics


def test_per_frame_topics_keep_a_history_for_late_subscribing_nodes(node_processes, ros_node):
    start_perception_graph(node_processes)
    topics = per_frame_readers()

    def endpoints():
        return {topic: ([p for p in ros_node.get_publishers_info_by_topic(topic)],
                        [s for s in ros_node.get_subscriptions_info_by_topic(topic)
                         if s.node_name in EVERY_NODE])
                for topic in topics}

    def discovered():
        found = endpoints()
        return all({p.node_name for p in found[topic][0]} == {publisher}
                   and {s.node_name for s in found[topic][1]} >= readers
                   for topic, (publisher, readers) in topics.items())
    assert spin_until(ros_node, discovered, 120), node_processes.dump_logs()
    for topic, (publishers, subscriptions) in endpoints().items():
        for publisher in publishers:
            assert publisher.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL, topic
            assert publisher.qos_profile.lifespan == PER_FRAME_LIFESPAN, topic
        for subscription in subscriptions:
            assert subscription.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL, (
                topic, subscription.node_name)
        # each reading is a wake-up of the node's executor: once per node, never its own topic
        readers = [s.node_name for s in subscriptions]
        assert len(readers) == len(set(readers)), (topic, readers)
        assert topics[topic][0] not in readers, (topic, readers)
    poses = ros_node.get_publishers_info_by_topic('/agv/pose')
    assert poses and all(p.qos_profile.durability == DurabilityPolicy.VOLATILE for p in poses)
