"""
One image subscription per process, shared by every node of the process that wants the frames.

In the single-process perception graph (``omni_bringup perception_graph``) the detector, the
trackers and the rectifier would otherwise each take and deserialise their own copy of every
1.9 MB frame from the middleware (rclpy has no intra-process transport). ``SharedImages`` keeps
one subscription per topic; each message it takes is handed, as the same object, to a mailbox
per node that behaves like that node's own subscription queue would (keep-last, the node's
depth: the detector keeps only the newest frame), and the node's callback runs from a guard
condition of the node's own, so with an executor per node (omni_common.node_main.run_nodes)
the nodes work on the frame in parallel and each node still sees its callbacks one at a time.
The subscription lives on a host node of its own when one is given (the perception graph's,
on an executor of its own: taking a frame never waits for a busy node). The message info
(publisher sequence numbers) goes along, so the nodes' frame counters still see every frame a
full mailbox pushed out.

``subscribe_image(node, source, ...)`` is what a node calls: its own subscription when
``source`` is None (a node in a process of its own), else the shared one.
"""
import threading
from collections import deque


def subscribe_image(node, source, topic, callback, qos):
    """Subscribe ``callback(msg, info)`` to ``topic``: own subscription, or the shared source."""
    if source is None:
        from sensor_msgs.msg import Image
        return node.create_subscription(Image, topic, callback, qos)
    return source.add(node, topic, callback, qos.depth)


class _Mailbox:
    """The frames one node has not handled yet (keep-last ``depth``), and its wake-up."""

    def __init__(self, node, callback, depth):
        self.callback = callback
        self.items = deque(maxlen=max(1, int(depth)))
        self.lock = threading.Lock()
        self.guard = node.create_guard_condition(self._handle_one)

    def put(self, msg, info):
        with self.lock:
            self.items.append((msg, info))
        self.guard.trigger()

    def _handle_one(self):
        # one frame per wake-up, so the node's other callbacks (detections, statuses) interleave
        # as they do with a subscription of its own
        with self.lock:
            if not self.items:
                return
            msg, info = self.items.popleft()
            more = bool(self.items)
        if more:
            self.guard.trigger()
        self.callback(msg, info)


class SharedImages:
    """Image subscriptions of one process, each fanned out to the nodes registered for it."""

    def __init__(self, qos, node=None):
        """Subscribe with ``qos`` on a topic's first use, on ``node`` (None: the first asking)."""
        from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
        self.node = node
        self.qos = qos
        # taking a frame never waits for a node that is busy with the previous one
        self.group = MutuallyExclusiveCallbackGroup()
        self.mailboxes = {}            # resolved topic -> [_Mailbox]
        self.subscriptions = {}
        self.frames = {}               # resolved topic -> messages taken

    def add(self, node, topic, callback, depth):
        """Deliver ``topic`` (as ``node`` resolves it) to ``callback(msg, info)``."""
        resolved = node.resolve_topic_name(topic)
        if self.node is None:
            self.node = node
        if resolved not in self.subscriptions:
            from sensor_msgs.msg import Image
            self.mailboxes[resolved] = []
            self.frames[resolved] = 0
            self.subscriptions[resolved] = self.node.create_subscription(
                Image, resolved, lambda msg, info: self._deliver(resolved, msg, info), self.qos,
                callback_group=self.group)
        mailbox = _Mailbox(node, callback, depth)
        self.mailboxes[resolved].append(mailbox)
        return mailbox

    def _deliver(self, topic, msg, info):
        self.frames[topic] += 1
        for mailbox in self.mailboxes[topic]:
            mailbox.put(msg, info)
