"""
The per-frame profiles: a node that subscribes late still gets the first frames; nobody else does.

The publisher and the subscriber are two participants (two rclpy contexts), as two node
processes are: the subscription matches the publisher through discovery, after the publisher's
first message went out.
"""
import time

import pytest
from omni_common.qos import (LATCHED_QOS, PER_FRAME_LIFESPAN, PER_FRAME_PUBLISHER_QOS,
                             PER_FRAME_SUBSCRIBER_QOS, RELIABLE_QOS)
from omni_common.recorder import compatible_qos
from omni_testing.graph_probe import make_probe_node, spin_until
from rclpy.qos import DurabilityPolicy
from std_msgs.msg import String

TOPIC = '/qos_test/per_frame'
DEADLINE_S = 30.0          # generous: discovery on a loaded machine


@pytest.fixture
def participants():
    """Yield (publishing node, subscribing node), each a participant of its own."""
    made = [make_probe_node('qos_test_publisher'), make_probe_node('qos_test_subscriber')]
    yield made[0][0], made[1][0]
    for node, context, executor in made:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()


def subscribe(node, profile):
    """Subscribe to TOPIC with ``profile``; return (subscription, the list it fills)."""
    received = []
    subscription = node.create_subscription(String, TOPIC, lambda m: received.append(m.data),
                                            profile)
    return subscription, received


def test_a_subscription_that_matches_after_the_first_frame_still_gets_it(participants):
    publishing, subscribing = participants
    publisher = publishing.create_publisher(String, TOPIC, PER_FRAME_PUBLISHER_QOS)
    publisher.publish(String(data='first'))
    publisher.publish(String(data='second'))
    _, received = subscribe(subscribing, PER_FRAME_SUBSCRIBER_QOS)
    assert spin_until(subscribing, lambda: len(received) >= 2, DEADLINE_S), received
    assert received == ['first', 'second']


def test_an_observer_subscribing_late_gets_no_history(participants):
    publishing, subscribing = participants
    publisher = publishing.create_publisher(String, TOPIC, PER_FRAME_PUBLISHER_QOS)
    publisher.publish(String(data='before'))
    observer, received = subscribe(subscribing, RELIABLE_QOS)
    assert spin_until(subscribing, lambda: observer.get_publisher_count() >= 1
                      and publisher.get_subscription_count() >= 1, DEADLINE_S)
    publisher.publish(String(data='after'))
    assert spin_until(subscribing, lambda: 'after' in received, DEADLINE_S), received
    assert received == ['after']


def test_history_older_than_the_lifespan_is_not_delivered_but_a_queued_frame_is_kept(
        participants):
    publishing, subscribing = participants
    publisher = publishing.create_publisher(String, TOPIC, PER_FRAME_PUBLISHER_QOS)
    # matched before 'old' goes out, and not spun until after the lifespan: the frame waits in
    # its queue (a busy node) and must still be there
    busy, kept = subscribe(subscribing, PER_FRAME_SUBSCRIBER_QOS)
    assert spin_until(subscribing, lambda: busy.get_publisher_count() >= 1
                      and publisher.get_subscription_count() >= 1, DEADLINE_S)
    publisher.publish(String(data='old'))
    expired = time.monotonic() + PER_FRAME_LIFESPAN.nanoseconds * 1e-9 + 0.5
    assert publisher.wait_for_all_acked()
    # the lifespan is time by nature: wait it out (nothing is spun meanwhile)
    time.sleep(max(0.0, expired - time.monotonic()))
    publisher.publish(String(data='new'))
    _, late = subscribe(subscribing, PER_FRAME_SUBSCRIBER_QOS)
    # history arrives in order: had 'old' been delivered it would come before 'new'
    assert spin_until(subscribing, lambda: 'new' in late and 'new' in kept, DEADLINE_S), (
        late, kept)
    assert late == ['new']
    assert kept == ['old', 'new']


def test_a_recording_of_a_per_frame_topic_starts_now_latched_state_keeps_its_last_value():
    assert compatible_qos([PER_FRAME_PUBLISHER_QOS]).durability == DurabilityPolicy.VOLATILE
    assert compatible_qos([LATCHED_QOS]).durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert compatible_qos([LATCHED_QOS, RELIABLE_QOS]).durability == DurabilityPolicy.VOLATILE
