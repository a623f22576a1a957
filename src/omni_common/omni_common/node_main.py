"""
The one main() of every node executable: arguments checked, clean stop, last output delivered.

``run_node(NodeClass)``:

* checks the ROS arguments before rcl sees them: each ``--params-file`` must be a regular,
  well-formed YAML file (omni_common.safe_files: no FIFO, no device, bounded nesting), each
  ``-p name:=value`` must parse; anything rcl still refuses, and a ParameterError from the
  node, ends in one ``error:`` line naming the file or argument and exit code 2;
* warns for every parameter override addressed to the node (``-p``, or its own section of a
  parameter file) that matches no declared parameter, e.g. a misspelt name; with the
  parameter ``strict_parameters`` (or ``OMNI_STRICT_PARAMETERS=1``) the node refuses to start;
  overrides from wildcard sections (``/**``) are shared by all nodes and never warned about;
* stops on SIGINT or SIGTERM with exit code 0: the signals are taken by a thread (rclpy's own
  handlers would shut the context down first), the node's ``close()`` sends its last safe
  output (zero velocity) while the context still works, and its publishers are flushed;
* keeps large buffers in the heap and OpenCV in the calling thread (omni_common.process_setup);
* polls the nodes' QoS event handlers on a hidden node of their own instead of waiting on them
  (omni_common.event_handlers: a wait on them wakes on every message).

``run_nodes(factory)`` does the same for several nodes in one process (the single-process
perception graph, omni_bringup.perception_graph): each node on an executor (LeanExecutor) of its
own in a thread of its own (or, with ``threads``, all on one MultiThreadedExecutor).
"""
import difflib
import os
import signal
import sys
import threading

from omni_common.event_handlers import EventHandlerHost, POLL_PERIOD_S as EVENTS_POLL_PERIOD_S
from omni_common.params import ParameterError, ParamSpec, declare_parameters
from omni_common.process_setup import keep_large_buffers, opencv_in_calling_thread
from omni_common.safe_files import SafeFileError, load_yaml_file, parse_yaml

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
STRICT_ENVIRONMENT = 'OMNI_STRICT_PARAMETERS'
# how long the last messages (a zero cmd_vel) may take to be acknowledged by reliable readers
FLUSH_TIMEOUT_S = 1.0

COMMON_PARAMETERS = [
    ParamSpec('strict_parameters', False,
              'refuse to start when a parameter override matches no declared parameter (also '
              'with the environment variable %s=1); false: warn only' % STRICT_ENVIRONMENT),
]


class ArgumentError(ValueError):
    """A ROS argument (parameter file or override) that cannot be used; the message says which."""


def ros_arguments(argv):
    """Return the arguments inside ``--ros-args ... [--]`` sections, in order (as rcl reads)."""
    ros, inside = [], False
    for arg in argv[1:]:
        if arg == '--ros-args':
            inside = True
        elif arg == '--' and inside:
            inside = False
        elif inside:
            ros.append(arg)
    return ros


def _flatten(prefix, mapping, out):
    for key, value in mapping.items():
        name = '%s.%s' % (prefix, key) if prefix else str(key)
        if isinstance(value, dict):
            _flatten(name, value, out)
        else:
            out[name] = value


def read_params_file(path):
    """``{node pattern: {parameter name: value}}`` of a ``--params-file``; ArgumentError if bad."""
    try:
        document = load_yaml_file(path)
    except SafeFileError as exc:
        raise ArgumentError('--params-file %s' % exc) from None
    if not isinstance(document, dict):
        raise ArgumentError('--params-file %s: the top level must map node names to '
                            'ros__parameters' % path)
    sections = {}
    _collect_sections(path, '', document, sections)
    return sections


def _collect_sections(path, namespace, mapping, sections):
    # rcl nests namespaces: {ns: {node: {ros__parameters: {...}}}} is node /ns/node
    for key, section in mapping.items():
        pattern = '%s/%s' % (namespace, str(key).strip('/')) if namespace else str(key)
        if isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict):
            flat = {}
            _flatten('', section['ros__parameters'], flat)
            sections[pattern] = flat
        elif isinstance(section, dict) and section and 'ros__parameters' not in section:
            _collect_sections(path, pattern, section, sections)
        else:
            raise ArgumentError("--params-file %s: entry '%s' needs a ros__parameters mapping"
                                % (path, pattern))


def parse_override(rule):
    """Split a ``-p [node:]name:=value`` rule into (node or None, name, value), checked."""
    target, separator, text = rule.partition(':=')
    node, _, name = target.rpartition(':')
    if not separator or not name:
        raise ArgumentError("-p %s: a parameter override is written name:=value" % rule)
    try:
        value = parse_yaml(text, "-p %s: the value '%s'" % (rule, text))
    except SafeFileError as exc:
        raise ArgumentError(str(exc)) from None
    return node or None, name, value


LOG_LEVELS = ('debug', 'info', 'warn', 'error', 'fatal', 'unset')


def check_log_level(rule):
    """Refuse a ``--log-level [logger:=]level`` rcl would refuse (rcl adds a second line)."""
    level = (rule or '').rpartition(':=')[2]
    if level.lower() not in LOG_LEVELS:
        raise ArgumentError("--log-level %s: the level must be one of %s"
                            % (rule or '', ', '.join(LOG_LEVELS)))


class Overrides:
    """What the command line sets: parameter-file sections and ``-p`` rules, checked."""

    def __init__(self, argv):
        self.sections = []   # (node pattern, {name: value}) in command-line order
        self.rules = []      # (node or None, name)
        ros = ros_arguments(argv)
        for i, arg in enumerate(ros):
            following = ros[i + 1] if i + 1 < len(ros) else None
            if arg == '--params-file':
                if following is None:
                    raise ArgumentError('--params-file needs a file name')
                self.sections.extend(read_params_file(following).items())
            elif arg in ('-p', '--param'):
                if following is None:
                    raise ArgumentError('%s needs name:=value' % arg)
                node, name, _ = parse_override(following)
                self.rules.append((node, name))
            elif arg == '--log-level':
                check_log_level(following)

    def addressed_to(self, node):
        """Return the parameter names set for this node by name (not by a wildcard section)."""
        names = {node.get_name(), node.get_fully_qualified_name()}
        names |= {name.lstrip('/') for name in names}
        addressed = {name for target, name in self.rules if target is None or target in names}
        # '/**/name' addresses the node by name in any namespace, as the workspace's files do
        names |= {'/**/' + node.get_name(), '**/' + node.get_name()}
        for pattern, parameters in self.sections:
            if pattern in names:
                addressed.update(parameters)
        return addressed


def unmatched_overrides(node, overrides):
    """Return the sorted names set for ``node`` by name that it never declared."""
    declared = set(node._parameters)
    return sorted(name for name in overrides.addressed_to(node) if name not in declared)


def _describe_unmatched(node, names):
    declared = sorted(node._parameters)
    parts = []
    for name in names:
        close = difflib.get_close_matches(name, declared, n=1)
        parts.append("'%s'%s" % (name, " (did you mean '%s'?)" % close[0] if close else ''))
    return 'parameter override%s %s match%s no parameter of %s' % (
        's' if len(names) > 1 else '', ', '.join(parts), '' if len(names) > 1 else 'es',
        node.get_fully_qualified_name())


def _fail(prog, message):
    print('%s: error: %s' % (prog, ' '.join(str(message).split())), file=sys.stderr, flush=True)
    return 2


def _rcl_message(exc):
    # "failed to initialize rcl: Couldn't parse ... '-p x'. Error: ..., at /project/src/...c:352"
    text = ' '.join(str(exc).split())
    text = text.split(', at /')[0]
    return text.replace('failed to initialize rcl: ', '')


class _SignalWatcher:
    """
    Take SIGINT/SIGTERM without rclpy's handlers; wake the executor through a guard condition.

    Python's C-level handler writes each signal to the wakeup pipe at once, whichever thread
    the kernel picked (numpy's threads exist before us, so a signal mask cannot steer it); a
    thread reading the pipe sets ``stop`` and triggers the guard condition. A signal already
    ignored at start (a background job of a script) stays ignored, as for any program.
    """

    def __init__(self):
        self.stop = threading.Event()
        self._guards = []
        read_end, write_end = os.pipe()
        os.set_blocking(write_end, False)
        for number in STOP_SIGNALS:
            if signal.getsignal(number) != signal.SIG_IGN:
                # later signals (a second Ctrl-C) land here too and cannot cut close() short
                signal.signal(number, lambda *_: None)
        signal.set_wakeup_fd(write_end, warn_on_full_buffer=False)
        threading.Thread(target=self._wait, args=(read_end,), name='stop-signals',
                         daemon=True).start()

    def attach(self, node):
        """Wake ``node``'s executor on the stop (a guard condition of the node's own)."""
        guard = node.create_guard_condition(lambda: None)
        self._guards.append(guard)
        if self.stop.is_set():
            guard.trigger()

    def wake(self):
        """Set ``stop`` and wake every attached node's executor."""
        self.stop.set()
        for guard in list(self._guards):
            guard.trigger()

    def _wait(self, read_end):
        while True:
            received = os.read(read_end, 1)
            if received and received[0] in STOP_SIGNALS:
                break
        self.wake()


def _flush(node):
    from rclpy.duration import Duration
    for publisher in list(node.publishers):
        try:
            publisher.wait_for_all_acked(Duration(seconds=FLUSH_TIMEOUT_S))
        except Exception:  # noqa: B902 - a publisher already gone has nothing left to flush
            pass


def _strict(node):
    values = declare_parameters(node, COMMON_PARAMETERS)
    return values.strict_parameters or os.environ.get(STRICT_ENVIRONMENT, '') in ('1', 'true')


def run_node(node_factory, args=None):
    """
    Run one node until SIGINT/SIGTERM; return the exit code (0 stopped, 2 refused to start).

    ``args`` is the full argv (``sys.argv`` when None). A node's ``close()`` (if it has one)
    runs while the context is still up, so what it publishes is delivered. A refusal to start
    destroys the nodes built, the refusing one too, shuts rclpy down and, with ``args`` None
    (the executable's own command line), ends the process with 2 at once, skipping the
    interpreter's teardown.
    """
    return run_nodes(lambda nodes: nodes.append(node_factory()), args)


def run_nodes(nodes_factory, args=None, threads=None):
    """
    Run in one process the nodes ``nodes_factory(nodes)`` appends to ``nodes``; as run_node.

    Each node runs on a LeanExecutor of its own, in a thread of its own (one node:
    the main thread), so a node sees one callback at a time while the nodes work in parallel,
    and each executor waits on its own node's entities only: an executor shared by several
    nodes rebuilds its wait set over all their entities for every callback it hands out, which
    in the single-process perception graph cost more CPU than the nodes' own work. With
    ``threads`` the nodes share one MultiThreadedExecutor of that many workers instead (each
    node's callbacks in its own mutually exclusive group). Every node is checked for unmatched
    overrides and closed (``close()``, publishers flushed) at the stop, in order.
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    argv = list(sys.argv if args is None else args)
    prog = os.path.basename(argv[0]) if argv else 'node'
    try:
        overrides = Overrides(argv)
    except ArgumentError as exc:
        return _fail(prog, exc)
    watcher = _SignalWatcher()
    keep_large_buffers()
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: B902 - rclpy raises RCLError for what it refuses
        return _fail(prog, _rcl_message(exc))
    nodes = []
    try:
        nodes_factory(nodes)      # appends as it goes: a refusal destroys what was built
        opencv_in_calling_thread()
        for node in nodes:
            strict = _strict(node)
            unmatched = unmatched_overrides(node, overrides)
            if unmatched and strict:
                raise ParameterError(_describe_unmatched(node, unmatched)
                                     + ' (strict_parameters)')
            if unmatched:
                node.get_logger().warning(_describe_unmatched(node, unmatched))
    except (ParameterError, SafeFileError) as exc:
        for node in nodes + _nodes_refusing(exc, nodes):
            _destroy_quietly(node)
        rclpy.try_shutdown()
        code = _fail(prog, exc)
        if args is None:      # the process's own command line: it is the executable
            _end_refused_process(code)
        return code
    events = EventHandlerHost.for_nodes(nodes)
    setattr(events.host, POLL_ATTRIBUTE, EVENTS_POLL_PERIOD_S)
    executors = _executors(nodes, threads) + [_polled_executor(events.host)]
    for node in nodes + [events.host]:
        watcher.attach(node)
    failures = []
    workers = [threading.Thread(target=_spin, args=(executor, watcher, failures),
                                name='executor-%d' % i, daemon=True)
               for i, executor in enumerate(executors[1:], 1)]
    try:
        for worker in workers:
            worker.start()
        _spin(executors[0], watcher, failures)
    finally:
        watcher.wake()
        for worker in workers:
            worker.join()
        _stop(executors, nodes, events)
        rclpy.try_shutdown()
    if failures:
        # a node's callback failed (its traceback follows): as a node process would, fail
        raise failures[0]
    return 0


def _nodes_refusing(exc, built):
    """Return the nodes whose constructor raised ``exc`` (never appended): its frames' ``self``."""
    from rclpy.node import Node
    refusing, frame = [], exc.__traceback__
    while frame is not None:
        candidate = frame.tb_frame.f_locals.get('self')
        if isinstance(candidate, Node) and not any(candidate is n for n in built + refusing):
            refusing.append(candidate)
        frame = frame.tb_next
    return refusing


def _destroy_quietly(node):
    try:
        node.destroy_node()
    except Exception:  # noqa: B902 - a node refused inside Node.__init__ is missing parts
        pass


def _end_refused_process(code):
    """
    End the process at once with ``code``: a refused start has nothing left to deliver.

    Once, in a fresh-clone run under load, a refusing node printed its line and then never
    ended in the interpreter's teardown (DDS); rclpy's shutdown has already closed the logs.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _executors(nodes, threads):
    """Return the executors, the first for the main thread: one per node, or one shared."""
    from omni_common.executor import LeanExecutor
    from rclpy.executors import MultiThreadedExecutor
    if threads is not None and len(nodes) > 1:
        executors = [MultiThreadedExecutor(num_threads=threads)]
        for node in nodes:
            executors[0].add_node(node)
        return executors
    executors = []
    for node in nodes:
        executors.append(LeanExecutor())
        executors[-1].add_node(node)
    return executors


def _polled_executor(node):
    # rclpy's own: the event host holds only waitables, which a LeanExecutor hands to it anyway
    from rclpy.executors import SingleThreadedExecutor
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    return executor


POLL_ATTRIBUTE = 'poll_period_s'


def _spin(executor, watcher, failures):
    """
    Spin ``executor`` until the stop (which wakes it), rclpy's shutdown or a failure.

    A node with a ``poll_period_s`` attribute is polled that often instead of waited on: its
    executor takes what is ready then, without waiting (the QoS event handlers' host, whose
    wait would wake on every message of their publishers and subscriptions).
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    periods = [getattr(node, POLL_ATTRIBUTE, None) for node in executor.get_nodes()]
    period = periods[0] if len(periods) == 1 else None
    try:
        while not watcher.stop.is_set() and rclpy.ok():
            if period is None:
                executor.spin_once()
            else:
                executor.spin_once(timeout_sec=0)
                watcher.stop.wait(period)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # noqa: B902 - a node's error stops every node of the process
        failures.append(exc)
    finally:
        watcher.wake()


def _stop(executors, nodes, events):
    for executor in executors:
        if isinstance(executor, _multi_threaded()):
            # Callbacks handed to the worker threads before the stop finish first: rclpy's
            # shutdown() does not wait for them, and one still running when it destroys the
            # executor's guard condition fails on it ("exception was never retrieved"). The
            # pool is the MultiThreadedExecutor's own, not public API: looked up.
            pool = getattr(executor, '_executor', None)
            if pool is not None:
                pool.shutdown(wait=True)
            executor.shutdown(timeout_sec=FLUSH_TIMEOUT_S)
    for node in nodes:
        close = getattr(node, 'close', None)
        if callable(close):
            close()
    for node in nodes:
        _flush(node)
    for executor in executors:
        if not isinstance(executor, _multi_threaded()):
            for node in executor.get_nodes():
                executor.remove_node(node)
    events.give_back()
    for node in nodes + [events.host]:
        node.destroy_node()


def _multi_threaded():
    from rclpy.executors import MultiThreadedExecutor
    return MultiThreadedExecutor
