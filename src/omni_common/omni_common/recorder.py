"""
Record live topics as raw CDR bytes into a rosbag2 MCAP bag, with the publishers' QoS.

The engine behind ``ros2 run omni_bringup record`` and the evaluator's pose capture. Topics are
discovered as their publishers appear; each is subscribed with a QoS compatible with every
publisher seen (best effort if any publisher is, transient local only if all are), and the
publishers' offered profiles are stored in the bag as rosbag2 does.
"""
import time

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from omni_common.bag_io import BagError, BagWriter, message_class
from omni_common.process_setup import keep_large_buffers

DISCOVERY_PERIOD_S = 0.25
# Never record the recorder's own infrastructure chatter.
IGNORED_TOPICS = {'/rosout', '/parameter_events'}


class Recorder:
    def __init__(self, node, out_path, topics=(), record_all=False, overwrite=False):
        if not topics and not record_all:
            raise BagError('name the topics to record, or ask for all of them')
        keep_large_buffers()
        self.node = node
        self.wanted = set(topics)
        self.record_all = record_all
        self.writer = BagWriter(out_path, overwrite=overwrite)
        self.writer.open()
        self.subscriptions = {}
        self.counts = {}
        self.on_message = None  # optional callback(topic) for progress displays
        self._timer = node.create_timer(DISCOVERY_PERIOD_S, self.discover)
        self.discover()

    def discover(self):
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.subscriptions or topic in IGNORED_TOPICS:
                continue
            if not (self.record_all or topic in self.wanted):
                continue
            publishers = self.node.get_publishers_info_by_topic(topic)
            if not publishers or not types:
                continue
            msgtype = types[0]
            try:
                msg_class = message_class(msgtype)
            except (ImportError, AttributeError, ValueError):
                self.node.get_logger().warning("cannot record %s: type '%s' is not installed"
                                               % (topic, msgtype))
                self.subscriptions[topic] = None
                continue
            offered = [info.qos_profile for info in publishers]
            self.writer.add_topic(topic, msgtype, offered)
            self.counts[topic] = 0
            self.subscriptions[topic] = self.node.create_subscription(
                msg_class, topic, self._callback_for(topic), compatible_qos(offered), raw=True)

    def _callback_for(self, topic):
        def callback(data):
            self.writer.write(topic, time.time_ns(), data)
            self.counts[topic] += 1
            if self.on_message is not None:
                self.on_message(topic)
        return callback

    @property
    def total(self):
        return sum(self.counts.values())

    def close(self):
        self._timer.cancel()
        for subscription in self.subscriptions.values():
            if subscription is not None:
                self.node.destroy_subscription(subscription)
        self.writer.close()


def compatible_qos(offered):
    """Return a subscription QoS that matches every offered publisher profile."""
    # Keep all: discovery does not carry the publishers' depth, and a bounded queue would drop
    # messages already acknowledged to the publisher while the bag writer is busy.
    profile = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                         depth=max([p.depth for p in offered] + [10]) * 2)
    if any(p.reliability == ReliabilityPolicy.BEST_EFFORT for p in offered):
        profile.reliability = ReliabilityPolicy.BEST_EFFORT
    else:
        profile.reliability = ReliabilityPolicy.RELIABLE
    # Latched state is recorded with the last value sent before the recording began; a
    # per-frame topic's history (transient-local with a lifespan, omni_common.qos) is not: the
    # recording starts with the frames sent after it.
    if offered and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL
                       and not _expires(p) for p in offered):
        profile.durability = DurabilityPolicy.TRANSIENT_LOCAL
    else:
        profile.durability = DurabilityPolicy.VOLATILE
    return profile


def _expires(profile):
    """Tell whether ``profile`` has a lifespan (0 and rmw's "infinite" mean none)."""
    return 0 < profile.lifespan.nanoseconds < 10**18
