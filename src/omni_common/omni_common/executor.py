"""
A SingleThreadedExecutor whose wake-up for a message costs a small fraction of rclpy's.

rclpy's executor rebuilds its wait set in Python for every wake-up (every entity filtered,
entered, counted, a new rcl wait set made) and runs each callback through a Task and a
coroutine: about 400-500 µs of CPU per small message received in a node process, most of it in
the interpreter (perf), and a graph node takes half a dozen messages a frame. ``LeanExecutor``
keeps one wait set per set of entities (rebuilt when the node's entities change), and takes and
calls the ready subscriptions itself, in the order rclpy does (each node's subscriptions in
creation order, everything one wait found before the next wait). Everything else that is ready
(timers, guard conditions, services, clients, waitables: a few a second) goes to rclpy's own
wait and handlers, unchanged. One thread only: the callbacks run in the thread that spins.
"""
import contextlib
import inspect
import itertools
import threading

from rclpy.exceptions import InvalidHandle
from rclpy.executors import (ExternalShutdownException, ShutdownException,
                             SingleThreadedExecutor, TimeoutException)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription

# what a waitable adds to a wait set, in _rclpy.WaitSet's order
_WAIT_SET_COUNTS = ('num_subscriptions', 'num_guard_conditions', 'num_timers', 'num_clients',
                    'num_services', 'num_events')
# ready entities of these kinds go to rclpy's own wait and handlers (besides guard conditions)
_OTHER_KINDS = ('timer', 'client', 'service')


class _Plan:
    """
    The entities of the executor's nodes, in use while planned, and a wait set sized for them.

    Each entity's handle is entered for as long as the plan lives, as rclpy enters them for
    each wait: an entity destroyed meanwhile (by a callback, or by another thread) is destroyed
    only once the plan is released, never under a wait. An entity already destroyed is left out.
    """

    def __init__(self, key, nodes, guards, context):
        self.key = key
        self.in_use = contextlib.ExitStack()
        self.subscriptions = self._usable(sub for node in nodes for sub in node.subscriptions)
        self.timers = self._usable(timer for node in nodes for timer in node.timers)
        self.clients = self._usable(client for node in nodes for client in node.clients)
        self.services = self._usable(service for node in nodes for service in node.services)
        self.waitables = self._usable((waitable for node in nodes for waitable in node.waitables),
                                      handle=False)
        self.node_guards = self._usable(guard for node in nodes for guard in node.guards)
        self.guards = self.node_guards + self._usable(guards)
        counts = [len(self.subscriptions), len(self.guards), len(self.timers),
                  len(self.clients), len(self.services), 0]
        for waitable in self.waitables:
            more = waitable.get_num_entities()
            for i, name in enumerate(_WAIT_SET_COUNTS):
                counts[i] += getattr(more, name)
        self.in_use.enter_context(context.handle)
        self.wait_set = _rclpy.WaitSet(*counts, context.handle)

    def _usable(self, entities, handle=True):
        usable = []
        for entity in entities:
            try:
                self.in_use.enter_context(entity.handle if handle else entity)
            except InvalidHandle:
                continue
            usable.append(entity)
        return usable

    def release(self):
        """Let the planned entities go (a destroyed one is destroyed now)."""
        self.in_use.close()

    def fill(self):
        """Put every entity into the wait set (rcl_wait leaves only the ready ones in it)."""
        wait_set = self.wait_set
        wait_set.clear_entities()
        for sub in self.subscriptions:
            wait_set.add_subscription(sub.handle)
        for guard in self.guards:
            wait_set.add_guard_condition(guard.handle)
        for timer in self.timers:
            wait_set.add_timer(timer.handle)
        for client in self.clients:
            wait_set.add_client(client.handle)
        for service in self.services:
            wait_set.add_service(service.handle)
        for waitable in self.waitables:
            waitable.add_to_wait_set(wait_set)


class LeanExecutor(SingleThreadedExecutor):
    """SingleThreadedExecutor with a lean path for subscriptions (see the module)."""

    def __init__(self, *, context=None):
        """Create the executor (rclpy's, on ``context``)."""
        super().__init__(context=context)
        self._plan = None
        self._plan_lock = threading.Lock()
        self._spinning = False       # a pass of spin_once is under way (in the spinning thread)
        self._plan_stale = False     # its plan is to be let go when it ends

    def _current_plan(self):
        nodes = self.get_nodes()
        own = [g for g in (self._guard, self._sigint_gc) if g is not None]
        key = tuple(id(entity) for entity in itertools.chain(own, *(
            itertools.chain(node.subscriptions, node.timers, node.guards, node.clients,
                            node.services, node.waitables) for node in nodes)))
        if self._plan is None or self._plan.key != key:
            if self._plan is not None:
                self._plan.release()
            self._plan = _Plan(key, nodes, own, self._context)
        return self._plan

    def _release_plan(self):
        # Another thread (add_node, remove_node, shutdown) must not let the entities go under
        # a wait: the spinning thread does it when its pass ends.
        with self._plan_lock:
            if self._spinning:
                self._plan_stale = True
                return
            plan, self._plan = self._plan, None
        if plan is not None:
            plan.release()

    def add_node(self, node):
        """Add ``node`` (rclpy's); the next wait plans its entities."""
        self._release_plan()
        return super().add_node(node)

    def remove_node(self, node):
        """Remove ``node`` and let its entities go, so that it can be destroyed."""
        self._release_plan()
        super().remove_node(node)

    def shutdown(self, timeout_sec=None):
        """Let every planned entity go, then shut down as rclpy's executor does."""
        self._release_plan()
        return super().shutdown(timeout_sec)

    def spin_once(self, timeout_sec=None):
        """Wait for work (at most ``timeout_sec``; None: until there is some) and do it."""
        with self._plan_lock:
            if self._is_shutdown:
                return
            self._spinning = True
        try:
            self._spin_once_lean(timeout_sec)
        finally:
            with self._plan_lock:
                self._spinning = False
                stale, self._plan_stale = self._plan_stale, False
            if stale:
                self._release_plan()

    def _spin_once_lean(self, timeout_sec):
        plan = self._current_plan()
        for guard in plan.node_guards:
            # rclpy's rule: a guard its executor saw triggered but did not handle fires again
            if guard._executor_triggered:
                guard.trigger()
        plan.fill()
        timeout_ns = -1 if timeout_sec is None else max(0, int(timeout_sec * 1e9))
        plan.wait_set.wait(timeout_ns)
        if self._is_shutdown:
            return
        if not self._context.ok():
            raise ExternalShutdownException()
        wait_set = plan.wait_set
        ready = set(wait_set.get_ready_entities('subscription'))
        guards = set(wait_set.get_ready_entities('guard_condition'))
        others = bool(guards) or any(wait_set.get_ready_entities(kind) for kind in _OTHER_KINDS) \
            or any(waitable.is_ready(wait_set) for waitable in plan.waitables)
        if others:
            for guard in plan.guards:
                if guard.handle.pointer in guards:
                    guard.trigger()      # taken by this wait: rclpy's own must see it too
        slow = False
        for sub in plan.subscriptions:
            if sub.handle.pointer not in ready:
                continue
            if inspect.iscoroutinefunction(sub.callback):
                slow = True      # a coroutine needs rclpy's Task
                continue
            try:
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
            except InvalidHandle:
                continue         # destroyed by a callback of this pass
            if taken is None:
                continue
            if sub._callback_type is Subscription.CallbackType.MessageOnly:
                sub.callback(taken[0])
            else:
                sub.callback(*taken)
        if others or slow:
            self._spin_rclpy_once()

    def _spin_rclpy_once(self):
        """Do all that one wait of rclpy's own finds, as its spin_once calls would in turn."""
        try:
            for handler, _, _ in self._wait_for_ready_callbacks(0):
                handler()
                if handler.exception() is not None:
                    raise handler.exception()
        except (ShutdownException, TimeoutException):
            pass


def spin_in_background(node, stop, context=None, period_s=0.05):
    """
    Spin ``node`` on a LeanExecutor in a daemon thread until ``stop`` (threading.Event) is set.

    Returns the thread. It ends at the stop (within ``period_s``) or when the context goes
    down, and lets the node's entities go as it ends, so the node can then be destroyed.
    """
    executor = LeanExecutor(context=context)
    executor.add_node(node)

    def spin():
        try:
            while not stop.is_set():
                executor.spin_once(timeout_sec=period_s)
        except Exception:  # noqa: B902 - the context is going down: nothing left to spin
            pass
        finally:
            try:
                executor.shutdown(timeout_sec=0)
            except Exception:  # noqa: B902 - a context already down has nothing to let go
                pass
    thread = threading.Thread(target=spin, name='spin-%s' % node.get_name(), daemon=True)
    thread.start()
    return thread
