"""
Publish a recorded bag into the live graph as its recorded CDR bytes, on the recorded timing.

The engine behind ``ros2 run omni_bringup replay`` and the evaluator's replay step. rclpy publishes
serialized bytes directly, so nothing is decoded: what arrives is byte-for-byte what was recorded.
With ``lockstep`` the recorded timing is ignored: each image goes out once the graph has finished
the previous one (omni_common.lockstep), so a busy machine gives the same result as an idle one.
"""
import re
import struct
import time
from dataclasses import dataclass, field

from omni_common.bag_io import BagError, BagReader, message_class, qos_from_bag
from omni_common.process_setup import keep_large_buffers

CLOCK_PERIOD_S = 0.01  # /clock publication period between messages when use_sim_time is served
ACK_TIMEOUT_S = 5.0    # at the end: how long reliable subscribers get to acknowledge the last data
IMAGE_TOPIC = '/omni/image_raw'
# Topics the workspace's nodes subscribe with one type: replaying another type there is a mistake.
EXPECTED_TYPES = {IMAGE_TOPIC: 'sensor_msgs/msg/Image'}
_TRACKER_STATUS = re.compile(r'^omni/beacon_(\w+)/status$')   # in the node's namespace


@dataclass
class ReplayOptions:
    """How to replay; the defaults are the recorded timing, every topic, once."""

    rate: float = 1.0
    loop: bool = False
    passes: int = 0                          # with loop: stop after this many passes (0: never)
    topics: tuple = ()                       # empty: every topic in the bag
    remap: dict = field(default_factory=dict)  # recorded name -> published name
    publish_clock: bool = False
    wait_for_subscribers: int = 0            # >0: wait until each publisher has this many
    wait_timeout: float = 30.0
    settle_time: float = 0.5                 # after matching: let discovery finish both ways
    start_offset: float = 0.0                # skip this many seconds of the bag
    lockstep: bool = False                   # gate each image on the graph's per-frame status
    lockstep_topic: str = IMAGE_TOPIC        # the recorded topic whose messages are gated
    lockstep_trackers: tuple = ()            # beacon names; empty: the trackers on the graph
    lockstep_timeout: float = 10.0           # s one frame may take before it is counted late


def published_name(recorded):
    """
    Return the name a recorded topic is published under: relative to the replaying node.

    A bag holds names as they resolved where it was recorded (``/omni/image_raw`` in the root
    namespace); replayed from a node in ``/agv1`` they go to ``/agv1/omni/image_raw``, where that
    robot's graph listens, and in the root namespace to the same name as recorded.
    """
    return recorded.lstrip('/')


def header_stamp_ns(cdr):
    """Read the header stamp (ns) of a serialised message that starts with std_msgs/Header."""
    little_endian = len(cdr) > 1 and cdr[1] & 1
    sec, nanosec = struct.unpack_from('<iI' if little_endian else '>iI', cdr, 4)
    return sec * 1_000_000_000 + nanosec


class Replayer:
    """Create publishers for a bag's topics on ``node`` and play it out."""

    def __init__(self, node, bag_path, options=None):
        """Open the bag and create one publisher per replayed topic with its recorded QoS."""
        keep_large_buffers()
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
        self._check_types()
        if self.options.lockstep and self.options.lockstep_topic not in self.topics:
            raise BagError('lockstep replay needs %s, which is not among the replayed topics'
                           % self.options.lockstep_topic)
        self.publishers = {}
        for topic in self.topics:
            info = self.reader.topics[topic]
            try:
                msg_class = message_class(info.msgtype)
            except (ImportError, AttributeError, ValueError):
                raise BagError("message type '%s' of %s is not installed"
                               % (info.msgtype, topic)) from None
            qos = qos_from_bag(info.qos[0]) if info.qos else _default_qos()
            name = self.options.remap.get(topic, published_name(topic))
            self.publishers[topic] = node.create_publisher(msg_class, name, qos)
        self.clock_publisher = None
        if self.options.publish_clock:
            from rosgraph_msgs.msg import Clock

            from omni_common.qos import RELIABLE_QOS
            self.clock_publisher = node.create_publisher(Clock, '/clock', RELIABLE_QOS)
        self.gate = None
        self.published = 0
        self.passes = 0

    def _check_types(self):
        for topic in self.topics:
            expected = EXPECTED_TYPES.get(self.options.remap.get(topic, topic))
            actual = self.reader.topics[topic].msgtype
            if expected is not None and actual != expected:
                raise BagError('%s in %s is %s, not %s: the nodes would ignore it (leave it out '
                               'with --topics or remap it)'
                               % (topic, self.reader.path, actual, expected))

    def wait_for_subscribers(self):
        """
        Block until every publisher has the requested number of subscribers; True on success.

        With lockstep, then also until the per-frame status topics it waits on are connected.
        """
        needed = self.options.wait_for_subscribers
        deadline = time.monotonic() + self.options.wait_timeout
        ok = True
        if needed > 0:
            ok = self._poll(lambda: all(p.get_subscription_count() >= needed
                                        for p in self.publishers.values()), deadline)
            if not ok:
                lacking = [t for t, p in self.publishers.items()
                           if p.get_subscription_count() < needed]
                self.node.get_logger().warning('gave up waiting for subscribers on: %s'
                                               % ', '.join(lacking))
        if self.options.lockstep:
            ok = self._connect_gate(deadline) and ok
        if ok and needed > 0:
            time.sleep(self.options.settle_time)
        return ok

    @staticmethod
    def _poll(predicate, deadline):
        # graph discovery has no event to wait on in rclpy: poll the matched counts
        while not predicate():
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.05)
        return True

    def trackers_on_graph(self):
        """List the beacon names of the tracker status topics that have a publisher."""
        names = []
        prefix = self.node.get_namespace().rstrip('/') + '/'
        for topic, _ in self.node.get_topic_names_and_types():
            match = topic.startswith(prefix) and _TRACKER_STATUS.match(topic[len(prefix):])
            if match and self.node.count_publishers(topic) > 0:
                names.append(match.group(1))
        return sorted(names)

    def _connect_gate(self, deadline):
        from omni_common.frame_status import DETECTOR_STATUS_TOPIC, POSE_STATUS_TOPIC
        from omni_common.lockstep import GraphGate
        trackers = list(self.options.lockstep_trackers)
        if not trackers:
            self._poll(lambda: self.trackers_on_graph(), deadline)
            trackers = self.trackers_on_graph()
        if not trackers:
            raise BagError('lockstep: no tracker status topic (omni/beacon_<name>/status) on '
                           'the graph to wait on')
        self.gate = GraphGate(
            self.node, trackers, detector=self.node.count_publishers(DETECTOR_STATUS_TOPIC) > 0,
            localizer=self.node.count_publishers(POSE_STATUS_TOPIC) > 0,
            timeout=self.options.lockstep_timeout)
        if not self._poll(self.gate.connected, deadline):
            self.node.get_logger().warning('lockstep: no publisher matched on %s'
                                           % ', '.join(self.gate.unconnected_topics()))
            return False
        return True

    def _publish_clock(self, bag_time_ns):
        from rosgraph_msgs.msg import Clock

        from omni_common.stamps import ns_to_stamp
        self.clock_publisher.publish(Clock(clock=ns_to_stamp(bag_time_ns)))

    def play(self, progress=None, should_stop=lambda: False):
        """Play the bag (again and again with loop). ``progress``: callable(n) per message."""
        if self.options.lockstep and self.gate is None:
            self._connect_gate(time.monotonic() + self.options.wait_timeout)
        while True:
            self._play_once(progress, should_stop)
            self.passes += 1
            if not self.options.loop or should_stop() or \
                    0 < self.options.passes <= self.passes:
                return self.published

    def _play_once(self, progress, should_stop):
        if self.gate is not None:
            return self._play_lockstep(progress, should_stop)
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
            self._publish(topic, stamp_ns, data, progress)

    def _play_lockstep(self, progress, should_stop):
        start_ns = self.reader.start_time_ns + int(self.options.start_offset * 1e9)
        gated = self.options.lockstep_topic
        for topic, stamp_ns, data, _ in self.reader.messages(self.topics):
            if should_stop():
                return
            if stamp_ns < start_ns:
                continue
            if topic != gated:
                self._publish(topic, stamp_ns, data, progress)
                continue
            self.gate.expect(header_stamp_ns(data))
            self._publish(topic, stamp_ns, data, progress)
            self.gate.wait(should_stop)

    def _publish(self, topic, stamp_ns, data, progress):
        if self.clock_publisher is not None:
            self._publish_clock(stamp_ns)
        self.publishers[topic].publish(data)
        self.published += 1
        if progress is not None:
            progress(1)

    def close(self):
        """Give reliable subscribers time to acknowledge the last messages, then close the bag."""
        from rclpy.duration import Duration
        for publisher in self.publishers.values():
            publisher.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
        self.reader.close()


def _default_qos():
    from omni_common.qos import RELIABLE_QOS
    return RELIABLE_QOS
