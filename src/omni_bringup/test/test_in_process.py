"""In-process topics: a process's nodes hand each other their messages directly, in order."""
import rclpy
from std_msgs.msg import String

from omni_bringup.in_process import InProcessTopics


def test_messages_between_the_nodes_are_handed_over_in_order_and_dds_only_serves_others():
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        source = rclpy.create_node('source', context=context, start_parameter_services=False)
        relay = rclpy.create_node('relay', context=context, start_parameter_services=False)
        outsider = rclpy.create_node('outsider', context=context, start_parameter_services=False)
        words = source.create_publisher(String, 'words', 10)
        echoes = relay.create_publisher(String, 'echoes', 10)
        heard = []
        relay.create_subscription(String, 'words', lambda msg: (
            heard.append(('relay', msg.data)), echoes.publish(String(data=msg.data + '!'))), 10)
        source.create_subscription(String, 'echoes',
                                   lambda msg: heard.append(('source', msg.data)), 10)
        # a callback with the middleware's message info keeps its DDS subscription
        with_info = relay.create_subscription(String, 'echoes', lambda msg, info: None, 10)
        calls = []
        topics = InProcessTopics(lambda node, callback, msg: (calls.append(node.get_name()),
                                                              callback(msg)))
        assert topics.hand_over([source, relay]) == ['/echoes', '/words']
        assert list(source.subscriptions) == [] and list(relay.subscriptions) == [with_info]
        # nothing in DDS reads /words now: the publisher does not serialise for nobody
        assert words.get_subscription_count() == 0
        words.publish(String(data='a'))
        words.publish(String(data='b'))
        assert heard == []                       # delivered once the publishing callback is done
        topics.deliver()
        assert heard == [('relay', 'a'), ('relay', 'b'), ('source', 'a!'), ('source', 'b!')]
        assert calls == ['relay', 'relay', 'source', 'source']
        # a subscription outside the process still gets the topic over DDS
        outside = []
        outsider.create_subscription(String, 'words', lambda msg: outside.append(msg.data), 10)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(outsider)
        for _ in range(200):
            if words.get_subscription_count():
                break
            executor.spin_once(timeout_sec=0.05)
        words.publish(String(data='c'))
        for _ in range(200):
            if outside:
                break
            executor.spin_once(timeout_sec=0.05)
        topics.deliver()
        assert outside == ['c'] and heard[-2:] == [('relay', 'c'), ('source', 'c!')]
        # the nodes still see the topic's publishers
        assert relay.count_publishers('/words') == 1
        executor.shutdown()
        for node in (source, relay, outsider):
            node.destroy_node()
    finally:
        context.try_shutdown()
