"""
perception_graph: detector, trackers and localizer (optionally the rectifier) in one process.

    ros2 run omni_bringup perception_graph [--with-rectifier true|false] [--threads N]
        --ros-args --params-file <graph.yaml> [--params-file ...] [-p name:=value]

``ros2 launch omni_bringup omni_graph.launch.py single_process:=true`` starts this instead of a
process per node. The nodes are those of omni_bringup.graph with a component, under their graph
names (each gets ``-r __node:=<name>`` and the graph's remappings as its own arguments), so the
same parameter files apply: a file's section per node name, ``/**`` for all; ``-p`` on the
command line sets a parameter of every node that declares it. Each node behaves as in its own
process (topics, QoS, diagnostics, SIGINT: exit 0 after every node's last output), except
for how a frame goes through them. The image is taken and deserialised once per process, on
a node of its own (``perception_graph``), and handed to every node that wants it, one after the
other (omni_common.shared_image); the messages the nodes send each other (detections, tracks,
statuses, poses) are handed over in-process as the same objects (omni_bringup.in_process), and
over DDS only to subscribers outside the process. Every callback takes its turn, one at a time
in the process (CallbackClock: side by side they only fought over the GIL), and the deliveries
it leads to run before the turn passes: a frame goes from the image to the pose in one pass,
in the offline graph's order, every node works on the same frames, and a frame is dropped, if
at all, before any node has seen it. Each node runs on an executor of its own in a thread of
its own (omni_common.node_main.run_nodes) for its timers, odometry and parameter services (the
image host has none); the nodes' QoS event handlers are polled on a hidden node of their own
(omni_common.event_handlers), as in every node process. ``--threads N``: one
MultiThreadedExecutor of N workers for all the nodes instead (for comparison). OpenCV runs
without its thread pool. Each node's diagnostics also carry ``callback_cpu_ms``, the CPU its
callbacks used (thread time), for throughput_bench.
"""
import argparse
import copy
import functools
import importlib
import inspect
import sys
import threading
import time

PROGRAM = 'perception_graph'

# Frames waiting for the graph: with every node on each frame in one pass, a deeper queue only
# makes a graph that cannot keep up work on older frames; one more than the newest absorbs a
# frame that came a little early.
IMAGE_DEPTH = 2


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


class TurnLock:
    """
    A lock taken in the order it was asked for (threading.Lock is not fair).

    With an unfair lock, a node whose callbacks follow each other closely took the lock again
    and again while another node's frame waited: at 30 Hz the trackers then answered frames late
    and the localizer posed 217 of 320 frames; first come, first served, 316.
    """

    def __init__(self):
        """Open: the first to ask takes it."""
        self._cond = threading.Condition()
        self._next = 0
        self._serving = 0

    def __enter__(self):
        """Wait for this caller's turn."""
        with self._cond:
            ticket = self._next
            self._next += 1
            while ticket != self._serving:
                self._cond.wait()

    def __exit__(self, *exc):
        """Hand the turn to the next in line."""
        with self._cond:
            self._serving += 1
            self._cond.notify_all()


class CallbackClock:
    """
    Runs a node's callbacks one process-wide callback at a time, and counts their CPU.

    The nodes' executors wait in parallel, but their callbacks are Python and numpy on small
    crops, serialised by the GIL anyway: run side by side, two trackers' callbacks each took
    about 45 % more CPU (the GIL handed back and forth at every numpy and OpenCV call) and
    finished no sooner than one after the other. Holding ``turn`` (one TurnLock for the
    process: first come, first served) through a callback removes that; ``after()`` runs at
    the end of each, still in turn (the in-process topics' deliveries). The CPU (thread time)
    goes into the node's diagnostics as ``callback_cpu_ms``, for throughput_bench; ``call``
    runs one of the node's callbacks for a caller that already holds the turn.
    """

    def __init__(self, node, turn, after=None):
        self.node = node
        self.turn = turn
        self.after = after
        self.seconds = 0.0
        self.lock = threading.Lock()

    def wrap_all(self):
        """Take turns and time every subscription, timer and guard condition the node has now."""
        for entity in list(self.node.subscriptions) + list(self.node.timers) \
                + list(self.node.guards):
            entity.callback = self.timed(entity.callback)

    def timed(self, callback):
        """Return ``callback`` in turn and timed; functools.wraps keeps its signature for rclpy."""
        @functools.wraps(callback)
        def timed_callback(*args):
            with self.turn:
                try:
                    return self.call(callback, *args)
                finally:
                    if self.after is not None:
                        self.after()
        return timed_callback

    def call(self, callback, *args):
        """Run ``callback(*args)`` and count its CPU as this node's."""
        start = time.thread_time()
        try:
            return callback(*args)
        finally:
            self.add(time.thread_time() - start)

    def add(self, seconds):
        """Count ``seconds`` of callback CPU and put the total in the node's diagnostics."""
        with self.lock:
            self.seconds += seconds
            total = self.seconds
        diagnostics = getattr(self.node, 'diagnostics', None)
        if diagnostics is not None:
            diagnostics.update(callback_cpu_ms=round(1000.0 * total, 1))


def build_nodes(graph_nodes, nodes):
    """
    Create the image host, then ``graph_nodes`` in order, appending to ``nodes``.

    Their topics among themselves are handed over in-process (InProcessTopics); every callback
    takes its turn (CallbackClock), and so do the in-process deliveries it leads to, before
    the turn goes to the next.
    """
    import rclpy
    from omni_bringup.in_process import InProcessTopics
    from omni_common.qos import SENSOR_QOS
    from omni_common.shared_image import SharedImages
    host = rclpy.create_node(PROGRAM, start_parameter_services=False, enable_rosout=False)
    nodes.append(host)
    clocks = {}
    image_qos = copy.copy(SENSOR_QOS)
    image_qos.depth = IMAGE_DEPTH
    images = SharedImages(image_qos, host, call=lambda node, callback, *args:
                          clocks[node].call(callback, *args))
    turn = TurnLock()           # the graph nodes' callbacks, one at a time (CallbackClock)
    topics = InProcessTopics(lambda node, callback, msg: clocks[node].call(callback, msg))
    graph = []
    for spec in graph_nodes:
        cls = node_class(spec.component)
        options = {'cli_args': node_arguments(spec)}
        if 'image_source' in inspect.signature(cls).parameters:
            options['image_source'] = images
        graph.append(cls(**options))
        nodes.append(graph[-1])
    topics.hand_over(graph)
    for node in [host] + graph:
        clocks[node] = CallbackClock(node, turn, after=topics.deliver)
        clocks[node].wrap_all()
    return images


def parse_args(argv):
    """Parse the command line (the part outside --ros-args)."""
    parser = argparse.ArgumentParser(prog=PROGRAM, description=__doc__.split('\n\n')[0])
    parser.add_argument('--with-rectifier', default='false', choices=('true', 'false'),
                        help='also run the rectifier in this process')
    parser.add_argument('--threads', type=int, default=None,
                        help='all nodes on one MultiThreadedExecutor with this many workers '
                        '(default: an executor and a thread per node)')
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
    # An executor per node: one shared by all rebuilt its wait set over every node's entities
    # for each callback, 15-20 ms a frame (README "Throughput").
    return run_nodes(lambda built: build_nodes(nodes, built), argv, threads=options.threads)


if __name__ == '__main__':
    raise SystemExit(main())
