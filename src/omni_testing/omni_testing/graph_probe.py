"""An rclpy node living in the test process, to watch and poke the graph under test."""
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor


def make_probe_node(name='omni_test_probe'):
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node(name, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    node.executor_for_tests = executor
    return node, context, executor


def spin_until(node, predicate, timeout, period=0.05):
    """Spin the probe node until ``predicate()`` is truthy or ``timeout`` seconds pass."""
    deadline = time.monotonic() + timeout
    value = predicate()
    while not value and time.monotonic() < deadline:
        node.executor_for_tests.spin_once(timeout_sec=period)
        value = predicate()
    return value


def spin_for(node, seconds):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        node.executor_for_tests.spin_once(timeout_sec=0.05)


def node_names(node):
    return {(ns.rstrip('/') + '/' + name) for name, ns in node.get_node_names_and_namespaces()}


def wait_for_node(node, full_name, timeout=15.0):
    """Wait until a node named like '/rectifier' is visible on the graph."""
    return spin_until(node, lambda: full_name in node_names(node), timeout)
