"""The shared image source: one subscription, a keep-last mailbox per node, one frame a wake-up."""
from omni_common.shared_image import SharedImages, subscribe_image


class FakeGuard:
    def __init__(self, callback):
        self.callback = callback
        self.triggered = 0

    def trigger(self):
        self.triggered += 1

    def fire(self):
        """Run the callback once for however many triggers were pending, as the executor does."""
        self.triggered = 0
        self.callback()


class FakeNode:
    def __init__(self):
        self.guards, self.subscriptions = [], []

    def resolve_topic_name(self, topic):
        return '/' + topic.lstrip('/')

    def create_guard_condition(self, callback):
        self.guards.append(FakeGuard(callback))
        return self.guards[-1]

    def create_subscription(self, kind, topic, callback, qos, callback_group=None):
        self.subscriptions.append((topic, callback, qos, callback_group))
        return self.subscriptions[-1]


class FakeQos:
    depth = 5


def test_one_subscription_per_topic_fans_out_the_same_message(monkeypatch):
    images = SharedImages(FakeQos())
    detector, tracker = FakeNode(), FakeNode()
    seen = {'detector': [], 'tracker': []}
    subscribe_image(detector, images, 'omni/image_raw',
                    lambda msg, info: seen['detector'].append((msg, info)), FakeQos())
    mailbox = images.add(tracker, '/omni/image_raw',
                         lambda msg, info: seen['tracker'].append((msg, info)), 5)
    # the first node that asked hosts the one subscription, in a group of its own
    (topic, deliver, _, group), = detector.subscriptions
    assert topic == '/omni/image_raw' and group is images.group and not tracker.subscriptions
    frames = [object() for _ in range(3)]
    for sequence, frame in enumerate(frames, 1):
        deliver(frame, {'publication_sequence_number': sequence})
    assert images.frames['/omni/image_raw'] == 3
    tracker_guard, = tracker.guards
    assert tracker_guard is mailbox.guard and tracker_guard.triggered == 3
    # one frame per wake-up, in order, and a wake-up again while frames are left
    tracker_guard.fire()
    assert [msg for msg, _ in seen['tracker']] == frames[:1] and tracker_guard.triggered == 1
    tracker_guard.fire()
    tracker_guard.fire()
    tracker_guard.fire()          # nothing left: nothing happens
    assert [msg for msg, _ in seen['tracker']] == frames
    assert [info['publication_sequence_number'] for _, info in seen['tracker']] == [1, 2, 3]


def test_a_depth_one_mailbox_keeps_the_newest_frame_and_its_sequence_number():
    images = SharedImages(FakeQos())
    detector = FakeNode()
    seen = []
    images.add(detector, '/omni/image_raw', lambda msg, info: seen.append((msg, info)), 1)
    (_, deliver, _, _), = detector.subscriptions
    for sequence in (1, 2, 3):
        deliver('frame %d' % sequence, {'publication_sequence_number': sequence})
    detector.guards[0].fire()
    detector.guards[0].fire()
    # frames 1 and 2 were pushed out, as by a depth-1 queue: the gap shows in the sequence
    assert seen == [('frame 3', {'publication_sequence_number': 3})]


def test_without_a_source_the_node_subscribes_itself():
    node = FakeNode()
    subscribe_image(node, None, '/omni/image_raw', print, FakeQos())
    (topic, callback, qos, _), = node.subscriptions
    assert topic == '/omni/image_raw' and callback is print and isinstance(qos, FakeQos)
