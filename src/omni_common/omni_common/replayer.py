"""
Publish a recorded bag into the live graph as its recorded CDR bytes, on the recorded timing.

The engine behind ``ros2 run omni_bringup replay`` and the evaluator's replay step. rclpy publishes
serialized bytes directly, so nothing is decoded: what arrives is byte-for-byte what was recorded.
"""
import time
from dataclasses import dataclass, field

from omni_common.bag_io import BagError, BagReader, message_class, qos_from_bag

CLOCK_PERIOD_S = 0.01  # /clock publication period between messages when use_sim_time is served


@dataclass
class ReplayOptions:
    rate: float = 1.0
    loop: bool = False
    topics: tuple = ()                       # empty: every topic in the bag
    remap: dict = field(default_factory=dict)  # recorded name -> published name
    publish_clock: bool = False
    wait_for_subscribers: int = 0            # >0: wait until each publisher has this many
    wait_timeout: float = 30.0
    settle_time: float = 0.5                 # after matching: let discovery finish both ways
    start_offset: float = 0.0                # skip this many seconds of the bag


class Replayer:
    """Create publishers for a bag's topics on ``node`` and play it out."""

    def __init__(self, node, bag_path, options=None):
        self.node = node
        self.options = options or ReplayOptions()
        if not self.options.rate > 0:
            raise BagError('--rate must be positive, got %r' % self.options.rate)
        self.reader = BagReader(bag_path)
        wanted = set(self.options.topics) or set(self.reader.topics)
        missing = wanted - set(self.reader.topics)
        if missing:
            raise BagError('topic(s) not in the bag: %s (it has: %s)'
                           % (', '.join(sorted(missing)), ', '.join(sorted(self.reader.topics))))
        self.topics = sorted(wanted)
        self.publishers = {}
        for topic in self.topics:
            info = self.reader.topics[topic]
            try:
                msg_class = message_class(info.msgtype)
            except (ImportError, AttributeError, ValueError):
                raise BagError("message type '%s' of %s is not installed"
                               % (info.msgtype, topic)) from None
            qos = qos_from_bag(info.qos[0]) if info.qos else _default_qos()
            name = self.options.remap.get(topic, topic)
            self.publishers[topic] = node.create_publisher(msg_class, name, qos)
        self.clock_publisher = None
        if self.options.publish_clock:
            from rosgraph_msgs.msg import Clock
            from omni_common.qos import RELIABLE_QOS
            self.clock_publisher = node.create_publisher(Clock, '/clock', RELIABLE_QOS)
        self.published = 0

    def wait_for_subscribers(self):
        """Block until every publisher has the requested number of subscribers. Returns success."""
        needed = self.options.wait_for_subscribers
        if needed <= 0:
            return True
        deadline = time.monotonic() + self.options.wait_timeout
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() >= needed for p in self.publishers.values()):
                time.sleep(self.options.settle_time)
                return True
            time.sleep(0.05)
        lacking = [t for t, p in self.publishers.items() if p.get_subscription_count() < needed]
        self.node.get_logger().warning('gave up waiting for subscribers on: %s'
                                       % ', '.join(lacking))
        return False

    def _publish_clock(self, bag_time_ns):
        from rosgraph_msgs.msg import Clock
        from omni_common.stamps import ns_to_stamp
        self.clock_publisher.publish(Clock(clock=ns_to_stamp(bag_time_ns)))

    def play(self, progress=None, should_stop=lambda: False):
        """Play the bag (again and again with loop). ``progress``: callable(n) per message."""
        while True:
            self._play_once(progress, should_stop)
            if not self.options.loop or should_stop():
                return self.published

    def _play_once(self, progress, should_stop):
        start_ns = self.reader.start_time_ns + int(self.options.start_offset * 1e9)
        wall_start = time.monotonic()
        last_clock = None
        for topic, stamp_ns, data, _ in self.reader.messages(self.topics):
            if stamp_ns < start_ns:
                continue
            due = wall_start + (stamp_ns - start_ns) / 1e9 / self.options.rate
            while True:
                if should_stop():
                    return
                now = time.monotonic()
                if self.clock_publisher is not None:
                    # advance /clock smoothly up to the message's time
                    bag_now = start_ns + int((now - wall_start) * self.options.rate * 1e9)
                    if last_clock is None or now - last_clock >= CLOCK_PERIOD_S:
                        self._publish_clock(min(bag_now, stamp_ns))
                        last_clock = now
                if now >= due:
                    break
                time.sleep(min(due - now, CLOCK_PERIOD_S))
            if self.clock_publisher is not None:
                self._publish_clock(stamp_ns)
            self.publishers[topic].publish(data)
            self.published += 1
            if progress is not None:
                progress(1)

    def close(self):
        self.reader.close()


def _default_qos():
    from omni_common.qos import RELIABLE_QOS
    return RELIABLE_QOS
