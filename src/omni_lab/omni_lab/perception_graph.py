"""
The perception graph (detector, one tracker per beacon, localizer): a process each, or one.

For the graph tests and the throughput benchmark: start the nodes with the whole-graph parameter
file, and watch what comes out (/agv/pose as raw bytes, the per-frame pose status).
"""
from omni_common.frame_status import POSE_STATUS_NAME, POSE_STATUS_TOPIC, status_values


def start_perception_graph(processes, params_file=None, single_process=False, args=()):
    """
    Start the nodes of omni_bringup.graph; returns {node name: NodeProcess}.

    ``single_process``: all of them in one ``perception_graph`` process (every name maps to
    it; ``args`` go to its command line, e.g. ``--threads``), else a process per node.
    """
    from omni_bringup import graph
    params_file = params_file or graph.default_params_file()
    if single_process:
        process = processes.start(graph.PACKAGE, graph.PERCEPTION_EXECUTABLE, args=args,
                                  ros_args=['--params-file', params_file])
        return {node.name: process for node in graph.perception_nodes()}
    return {node.name: processes.start_graph_node(node, graph.node_parameters(node, params_file))
            for node in graph.graph_nodes()}


class PoseCollector:
    """/agv/pose as raw CDR bytes (in arrival order) and the localizer's per-frame outcomes."""

    def __init__(self, node):
        """Subscribe on ``node`` (spun by the caller)."""
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseWithCovarianceStamped

        from omni_common.qos import RELIABLE_QOS
        self.poses = []
        self.outcomes = []          # (stamp_ns, result, beacons)
        self.subscriptions = [
            node.create_subscription(PoseWithCovarianceStamped, 'agv/pose', self.poses.append,
                                     RELIABLE_QOS, raw=True),
            node.create_subscription(DiagnosticArray, POSE_STATUS_TOPIC, self._on_status,
                                     RELIABLE_QOS)]

    def connected(self):
        """Tell whether both subscriptions have matched the localizer (nothing is missed)."""
        return all(s.get_publisher_count() >= 1 for s in self.subscriptions)

    def _on_status(self, msg):
        from omni_common.stamps import stamp_to_ns
        values = status_values(msg, POSE_STATUS_NAME) or {}
        self.outcomes.append((stamp_to_ns(msg.header.stamp), values.get('result'),
                              values.get('beacons')))

    @property
    def solved(self):
        """Count the frame outcomes that were poses (each pose is followed by its outcome)."""
        return sum(1 for _, result, _ in self.outcomes if result == 'ok')

    def complete(self):
        """Tell whether every pose announced by an outcome has arrived."""
        return len(self.poses) == self.solved
