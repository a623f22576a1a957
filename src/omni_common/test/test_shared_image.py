"""The shared image source: one subscription, every frame to every node in turn, in order."""
from omni_common.shared_image import SharedImages, subscribe_image


class FakeNode:
    def __init__(self):
        self.subscriptions = []

    def resolve_topic_name(self, topic):
        return '/' + topic.lstrip('/')

    def create_subscription(self, kind, topic, callback, qos):
        self.subscriptions.append((topic, callback, qos))
        return self.subscriptions[-1]


class FakeQos:
    depth = 5


def test_one_subscription_per_topic_hands_every_frame_to_every_node_in_order():
    calls = []
    images = SharedImages(FakeQos(), call=lambda node, callback, msg, info: calls.append(node)
                          or callback(msg, info))
    detector, tracker = FakeNode(), FakeNode()
    seen = []
    subscribe_image(detector, images, 'omni/image_raw',
                    lambda msg, info: seen.append(('detector', msg, info)), FakeQos())
    images.add(tracker, '/omni/image_raw', lambda msg, info: seen.append(('tracker', msg, info)))
    # the first node that asked hosts the one subscription
    (topic, deliver, _), = detector.subscriptions
    assert topic == '/omni/image_raw' and not tracker.subscriptions
    frames = [object() for _ in range(2)]
    for sequence, frame in enumerate(frames, 1):
        deliver(frame, {'publication_sequence_number': sequence})
    assert images.frames['/omni/image_raw'] == 2
    # the same message object, with its sequence number, to each node in the order they asked
    assert seen == [(node, frame, {'publication_sequence_number': sequence})
                    for sequence, frame in enumerate(frames, 1)
                    for node in ('detector', 'tracker')]
    assert calls == [detector, tracker] * 2


def test_without_a_source_the_node_subscribes_itself():
    node = FakeNode()
    subscribe_image(node, None, '/omni/image_raw', print, FakeQos())
    (topic, callback, qos), = node.subscriptions
    assert topic == '/omni/image_raw' and callback is print and isinstance(qos, FakeQos)
