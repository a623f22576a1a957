"""
The perception graph's own topics, handed from node to node inside its one process.

rclpy has no intra-process transport: each message from one node of the perception_graph
process to another was serialised, passed through Fast DDS, woke the receiving node's executor
and was deserialised again. A frame makes about a dozen of them (detections, tracks, statuses,
the pose and the localizer's status to the detector and both trackers), and that cost more CPU
than the nodes' own work. ``InProcessTopics`` hands a message that a node of the process
publishes to the process's subscriptions of its topic as the same Python object, first in
first out, once the callback that published it is done (``deliver``, which CallbackClock runs
while it still holds the process's turn): a frame then goes from the image to the pose in one
pass of callbacks, as in the offline graph (omni_bringup.offline_graph), and nothing is lost or
reordered however busy the machine is.

The subscriptions handed over are destroyed in DDS, so a publisher sends over DDS only while a
subscription outside the process is matched (a recorder, the lockstep gate, ``ros2 topic
echo``); such a topic's messages from other processes are not read by the process's nodes.
A subscription whose callback takes the message info stays in DDS (that info is the
middleware's). Nodes count a topic's publishers with ``count_publishers``: it still sees them.
"""
import inspect
from collections import deque


def takes_message_only(callback):
    """Whether ``callback`` is called with the message alone (as rclpy decides it)."""
    try:
        inspect.signature(callback).bind(object())
        return True
    except TypeError:
        return False


class InProcessTopics:
    """The topics both published and subscribed to by nodes of one process, delivered directly."""

    def __init__(self, call):
        """``call(node, callback, msg)`` runs a subscriber's callback (the CPU is its node's)."""
        self.call = call
        self.routes = {}             # topic -> [(node, callback)]
        self.pending = deque()       # (routes, message), in the order they were published

    def hand_over(self, nodes):
        """
        Route every topic that one of ``nodes`` publishes and another subscribes to.

        Call after the nodes are built, before anything waits on them. Returns the topics.
        """
        types = {}
        for node in nodes:
            for publisher in node.publishers:
                types.setdefault(publisher.topic_name, set()).add(publisher.msg_type)
        for node in nodes:
            for subscription in list(node.subscriptions):
                topic = subscription.topic_name
                if subscription.msg_type not in types.get(topic, ()) \
                        or not takes_message_only(subscription.callback):
                    continue
                self.routes.setdefault(topic, []).append((node, subscription.callback))
                node.destroy_subscription(subscription)
        for node in nodes:
            for publisher in node.publishers:
                if publisher.topic_name in self.routes:
                    publisher.publish = self._publisher(publisher)
        return sorted(self.routes)

    def _publisher(self, publisher):
        to_dds = publisher.publish
        routes = self.routes[publisher.topic_name]

        def publish(msg):
            # serialised only for subscriptions outside the process
            if publisher.get_subscription_count() > 0:
                to_dds(msg)
            self.pending.append((routes, msg))
        return publish

    def deliver(self):
        """Hand every pending message to its subscribers, and what they publish meanwhile."""
        while self.pending:
            routes, msg = self.pending.popleft()
            for node, callback in routes:
                self.call(node, callback, msg)
