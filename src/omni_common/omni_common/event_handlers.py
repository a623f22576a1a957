"""
The nodes' QoS event handlers, polled on a hidden node of their own instead of waited on.

rclpy gives every publisher and subscription handlers for incompatible QoS and types (they log
a warning). They rarely fire, but a wait set that holds them wakes on every message their
publisher sends or subscription receives (Fast DDS status conditions), and the executor then
checks them all in Python: about two dozen per node, a dozen messages a frame, more CPU than
the nodes' own work (in the single-process graph, and in each node process: README
"Throughput"). omni_common.node_main moves every node's handlers to one host node per process
(``_<first node>_events``, in the first node's namespace, hidden from ``ros2 node list``) and
polls it every POLL_PERIOD_S: the handlers still log, under their own node's logger, at most
that late, and cost next to nothing.
"""

POLL_PERIOD_S = 0.5      # how often the incompatible QoS / type events are read


class EventHandlerHost:
    """
    Holds the event handlers (waitables) of other nodes on ``host``, until ``give_back()``.

    ``give_back()`` returns them before the nodes are destroyed (a node destroying a publisher
    removes its handlers from its own waitables).
    """

    def __init__(self, host):
        """Keep the handlers on ``host``, in a callback group of their own."""
        from rclpy.callback_groups import ReentrantCallbackGroup
        self.host = host
        self.group = ReentrantCallbackGroup()
        self.adopted = []          # (node, handler, its own callback group)

    @classmethod
    def for_nodes(cls, nodes):
        """Create the process's host node beside ``nodes`` (the first names it) and adopt all."""
        import rclpy
        first = nodes[0]
        # no global arguments: the command line's `-r __node:=` would rename the host too
        host = rclpy.create_node('_%s_events' % first.get_name(),
                                 namespace=first.get_namespace(), context=first.context,
                                 use_global_arguments=False, start_parameter_services=False,
                                 enable_rosout=False)
        hosting = cls(host)
        for node in nodes:
            hosting.adopt(node)
        return hosting

    def adopt(self, node):
        """Move ``node``'s event handlers to the host."""
        from rclpy.event_handler import EventHandler
        for handler in [w for w in node.waitables if isinstance(w, EventHandler)]:
            node.remove_waitable(handler)
            self.adopted.append((node, handler, handler.callback_group))
            handler.callback_group = self.group
            self.group.add_entity(handler)
            self.host.add_waitable(handler)

    def give_back(self):
        """Return every handler to its node (once the executors have stopped)."""
        for node, handler, group in self.adopted:
            self.host.remove_waitable(handler)
            handler.callback_group = group
            node.add_waitable(handler)
        self.adopted = []
