"""
perception_graph: detector, trackers and localizer (optionally the rectifier) in one process.

    ros2 run omni_bringup perception_graph [--with-rectifier true|false] [--threads N]
        --ros-args --params-file <graph.yaml> [--params-file ...] [-p name:=value]

``ros2 launch omni_bringup omni_graph.launch.py single_process:=true`` starts this instead of a
process per node. The nodes are those of omni_bringup.graph with a component, under their graph
names (each gets ``-r __node:=<name>`` and the graph's remappings as its own arguments), so the
same parameter files apply: a file's section per node name, ``/**`` for all; ``-p`` on the
command line sets a parameter of every node that declares it. Each node behaves as in its own
process (topics, QoS, diagnostics, SIGINT: exit 0 after every node's last output), with two
differences: the image is taken and deserialised once per process and handed to every node
that wants it (omni_common.shared_image), and a MultiThreadedExecutor runs the nodes in
parallel, each node's callbacks one at a time. Each node's diagnostics also carry
``callback_cpu_ms``, the CPU its callbacks used (thread time), for throughput_bench.
"""
import argparse
import functools
import importlib
import inspect
import sys
import threading
import time

PROGRAM = 'perception_graph'


def node_class(component):
    """Import the node class of a graph node's ``module:Class`` component."""
    module, _, name = component.partition(':')
    return getattr(importlib.import_module(module), name)


def node_arguments(node):
    """Return the node's own ROS arguments: its graph name and remappings, as its process has."""
    args = ['--ros-args', '-r', '__node:=%s' % node.name]
    for source, target in node.remappings:
        args += ['-r', '%s:=%s' % (source, target)]
    return args


class CallbackClock:
    """CPU (thread time) a node's callbacks use, reported in the node's diagnostics."""

    def __init__(self, node):
        self.node = node
        self.seconds = 0.0
        self.lock = threading.Lock()

    def wrap_all(self):
        """Time every subscription, timer and guard condition the node has now."""
        for entity in list(self.node.subscriptions) + list(self.node.timers) \
                + list(self.node.guards):
            entity.callback = self.timed(entity.callback)

    def timed(self, callback):
        """Return ``callback`` timed; functools.wraps keeps its signature for rclpy."""
        @functools.wraps(callback)
        def timed_callback(*args):
            start = time.thread_time()
            try:
                return callback(*args)
            finally:
                self.add(time.thread_time() - start)
        return timed_callback

    def add(self, seconds):
        """Count ``seconds`` of callback CPU and put the total in the node's diagnostics."""
        with self.lock:
            self.seconds += seconds
            total = self.seconds
        diagnostics = getattr(self.node, 'diagnostics', None)
        if diagnostics is not None:
            diagnostics.update(callback_cpu_ms=round(1000.0 * total, 1))


def build_nodes(graph_nodes, nodes):
    """Create ``graph_nodes`` in order, appending each to ``nodes``; one shared image source."""
    from omni_common.qos import SENSOR_QOS
    from omni_common.shared_image import SharedImages
    images = SharedImages(SENSOR_QOS)
    for spec in graph_nodes:
        cls = node_class(spec.component)
        options = {'cli_args': node_arguments(spec)}
        if 'image_source' in inspect.signature(cls).parameters:
            options['image_source'] = images
        node = cls(**options)
        nodes.append(node)
        CallbackClock(node).wrap_all()
    return images


def parse_args(argv):
    """Parse the command line (the part outside --ros-args)."""
    parser = argparse.ArgumentParser(prog=PROGRAM, description=__doc__.split('\n\n')[0])
    parser.add_argument('--with-rectifier', default='false', choices=('true', 'false'),
                        help='also run the rectifier in this process')
    parser.add_argument('--threads', type=int, default=None,
                        help='executor worker threads (default: one per node and one for the '
                        'shared image subscription)')
    args = parser.parse_args(argv)
    if args.threads is not None and args.threads < 1:
        parser.error('--threads must be at least 1')
    return args


def main(args=None):
    """Run the perception graph in this process until SIGINT/SIGTERM (exit 0)."""
    from omni_bringup import graph
    from omni_common.node_main import run_nodes
    argv = list(sys.argv if args is None else args)
    own, inside = [], False          # the arguments outside --ros-args ... [--]
    for arg in argv[1:]:
        if arg == '--ros-args':
            inside = True
        elif arg == '--' and inside:
            inside = False
        elif not inside:
            own.append(arg)
    options = parse_args(own)
    nodes = graph.perception_nodes(**{graph.WITH_RECTIFIER: options.with_rectifier == 'true'})
    # A thread per node: with one per core (rclpy's default) a node busy on a frame holds up
    # the image subscription and the others, and at 30 Hz most frames were lost (README).
    threads = options.threads or len(nodes) + 1
    return run_nodes(lambda built: build_nodes(nodes, built), argv, threads=threads)


if __name__ == '__main__':
    raise SystemExit(main())
