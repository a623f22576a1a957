"""
One image subscription per process, shared by every node of the process that wants the frames.

In the single-process perception graph (``omni_bringup perception_graph``) the detector, the
trackers and the rectifier would otherwise each take and deserialise their own copy of every
1.9 MB frame from the middleware (rclpy has no intra-process transport). ``SharedImages`` keeps
one subscription per topic; each message it takes is handed, as the same object, to every node
registered for the topic, one after the other in the order they registered, from that one
callback: every node works on the same frames, and frames are dropped in one place only, the
subscription's queue (a node of its own could fall behind the others and drop other frames:
under overload the trackers then answered different frames and few got a pose). ``call``
runs each node's callback (the perception graph's accounts its CPU to the node). The message
info (publisher sequence numbers) goes along, so the nodes' frame counters see the frames the
queue pushed out. The subscription lives on a host node of its own when one is given.

``subscribe_image(node, source, ...)`` is what a node calls: its own subscription when
``source`` is None (a node in a process of its own), else the shared one.
"""


def subscribe_image(node, source, topic, callback, qos):
    """Subscribe ``callback(msg, info)`` to ``topic``: own subscription, or the shared source."""
    if source is None:
        from sensor_msgs.msg import Image
        return node.create_subscription(Image, topic, callback, qos)
    return source.add(node, topic, callback)


def _call(node, callback, msg, info):
    callback(msg, info)


class SharedImages:
    """Image subscriptions of one process, each handed to the nodes registered for it in turn."""

    def __init__(self, qos, node=None, call=_call):
        """Subscribe with ``qos`` on a topic's first use, on ``node`` (None: the first asking)."""
        self.node = node
        self.qos = qos
        self.call = call               # call(node, callback, msg, info)
        self.consumers = {}            # resolved topic -> [(node, callback)]
        self.subscriptions = {}
        self.frames = {}               # resolved topic -> messages taken

    def add(self, node, topic, callback):
        """Deliver ``topic`` (as ``node`` resolves it) to ``callback(msg, info)``."""
        resolved = node.resolve_topic_name(topic)
        if self.node is None:
            self.node = node
        if resolved not in self.subscriptions:
            from sensor_msgs.msg import Image
            self.consumers[resolved] = []
            self.frames[resolved] = 0
            self.subscriptions[resolved] = self.node.create_subscription(
                Image, resolved, lambda msg, info: self._deliver(resolved, msg, info), self.qos)
        self.consumers[resolved].append((node, callback))

    def _deliver(self, topic, msg, info):
        self.frames[topic] += 1
        for node, callback in self.consumers[topic]:
            self.call(node, callback, msg, info)
