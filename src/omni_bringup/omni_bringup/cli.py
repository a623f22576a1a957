"""What the bag tools share: one-line errors, ROS argument splitting, a node that stops cleanly."""
import sys

import rclpy


def split_ros_args(argv):
    """Return argv without '--ros-args ...' (which goes to rclpy.init)."""
    argv = list(argv)
    if '--ros-args' in argv:
        index = argv.index('--ros-args')
        return argv[:index], argv[index:]
    return argv, []


def fail(program, message, code=1):
    print('%s: error: %s' % (program, message), file=sys.stderr, flush=True)
    return code


def init_node(name, ros_args):
    rclpy.init(args=[name] + ros_args)
    return rclpy.create_node(name)


def spin_in_background(node, stop):
    """Spin ``node`` on a daemon thread until ``stop`` (a threading.Event) is set."""
    import threading

    from rclpy.executors import SingleThreadedExecutor
    executor = SingleThreadedExecutor()
    executor.add_node(node)

    def spin():
        while not stop.is_set():
            try:
                executor.spin_once(timeout_sec=0.05)
            except Exception:  # the context is going down
                return
    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    return thread


def shutdown(node):
    if node is not None:
        node.destroy_node()
    rclpy.try_shutdown()
