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


def shutdown(node):
    if node is not None:
        node.destroy_node()
    rclpy.try_shutdown()
