"""LeanExecutor does what rclpy's SingleThreadedExecutor does, for every kind of entity."""
import rclpy
from rcl_interfaces.srv import GetParameters
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import String

from omni_common.executor import LeanExecutor
from omni_common.qos import RELIABLE_QOS


def spin_until(executors, condition, rounds=400):
    """Spin each executor in turn (0.05 s at most each) until ``condition()``."""
    for _ in range(rounds):
        if condition():
            return True
        for executor in executors:
            executor.spin_once(timeout_sec=0.05)
    return condition()


def test_messages_timers_guards_services_and_late_entities():
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('lean', context=context)
        node.declare_parameter('answer', 42)
        peer = rclpy.create_node('lean_peer', context=context)
        lean = LeanExecutor(context=context)
        lean.add_node(node)
        plain = SingleThreadedExecutor(context=context)
        plain.add_node(peer)
        received = []
        node.create_subscription(String, 'first', lambda m: received.append(('first', m.data)),
                                 RELIABLE_QOS)
        node.create_subscription(String, 'second',
                                 lambda m, info: received.append(('second', m.data)),
                                 RELIABLE_QOS)
        ticks, guarded = [], []
        node.create_timer(0.01, lambda: ticks.append(1))
        guard = node.create_guard_condition(lambda: guarded.append(1))
        first = peer.create_publisher(String, 'first', RELIABLE_QOS)
        second = peer.create_publisher(String, 'second', RELIABLE_QOS)
        assert spin_until([lean, plain], lambda: first.get_subscription_count()
                          and second.get_subscription_count())
        for i in range(3):
            first.publish(String(data=str(i)))
            second.publish(String(data=str(i)))
        assert spin_until([lean, plain], lambda: len(received) == 6)
        for topic in ('first', 'second'):
            assert [m for m in received if m[0] == topic] == [(topic, str(i)) for i in range(3)]
        assert spin_until([lean, plain], lambda: len(ticks) >= 3)
        guard.trigger()
        assert spin_until([lean, plain], lambda: guarded == [1])
        # the node's parameter services answer through the lean executor
        client = peer.create_client(GetParameters, '/lean/get_parameters')
        assert spin_until([lean, plain], client.service_is_ready)
        future = client.call_async(GetParameters.Request(names=['answer']))
        assert spin_until([lean, plain], future.done)
        assert future.result().values[0].integer_value == 42
        # a subscription created while spinning (a coroutine callback: rclpy's own path)
        late = []

        async def on_late(msg):
            late.append(msg.data)
        node.create_subscription(String, 'late', on_late, RELIABLE_QOS)
        late_pub = peer.create_publisher(String, 'late', RELIABLE_QOS)
        assert spin_until([lean, plain], late_pub.get_subscription_count)
        late_pub.publish(String(data='x'))
        assert spin_until([lean, plain], lambda: late == ['x'])
        # a callback destroys a subscription, its own and the next one ready in the same pass
        doomed = []

        def destroy_both(msg):
            doomed.append(msg.data)
            node.destroy_subscription(own)
            node.destroy_subscription(other)
        own = node.create_subscription(String, 'doom', destroy_both, RELIABLE_QOS)
        other = node.create_subscription(String, 'doom', lambda m: doomed.append('other'),
                                         RELIABLE_QOS)
        doom = peer.create_publisher(String, 'doom', RELIABLE_QOS)
        assert spin_until([lean, plain], lambda: doom.get_subscription_count() == 2)
        doom.publish(String(data='d'))
        assert spin_until([lean, plain], lambda: doomed and doom.get_subscription_count() == 0)
        assert doomed == ['d']       # the other, destroyed in the same pass, is not called
        for _ in range(5):
            lean.spin_once(timeout_sec=0.01)      # the plan without them
        lean.remove_node(node)
        lean.shutdown()
        plain.shutdown()
        node.destroy_node()
        peer.destroy_node()
    finally:
        context.try_shutdown()
