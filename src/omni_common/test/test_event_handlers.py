"""The event-handler host: the nodes' QoS event handlers move there and back."""
import rclpy
from rclpy.event_handler import EventHandler
from std_msgs.msg import String

from omni_common.event_handlers import EventHandlerHost


def test_event_handlers_wait_on_the_host_and_go_back_before_the_node_is_destroyed():
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('adopted', context=context)
        node.create_publisher(String, 'chatter', 10)
        node.create_subscription(String, 'chatter', lambda msg: None, 10)
        host_node = rclpy.create_node('events', context=context,
                                      start_parameter_services=False)
        own = [w for w in node.waitables if isinstance(w, EventHandler)]
        hosts_own = list(host_node.waitables)     # its own publishers' handlers
        assert own
        host = EventHandlerHost(host_node)
        host.adopt(node)
        assert not [w for w in node.waitables if isinstance(w, EventHandler)]
        assert set(host_node.waitables) >= set(own)
        assert all(w.callback_group is host.group for w in own)
        host.give_back()
        assert [w for w in node.waitables if isinstance(w, EventHandler)] == own
        assert list(host_node.waitables) == hosts_own
        # destroying a publisher removes its handlers from the node's own waitables
        node.destroy_node()
        host_node.destroy_node()
    finally:
        context.try_shutdown()
