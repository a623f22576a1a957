"""The robot's own frame names: a prefix per robot, so robots share ``map`` but not ``odom``."""
from omni_common.params import ParamSpec

# Declared by the nodes that name frames of their robot (odometry, sensors, camera).
FRAME_PREFIX_PARAMETER = ParamSpec(
    'frame_prefix', '', "prefix of this robot's own frames, e.g. 'agv1/' for agv1/odom, "
    'agv1/base_link and the camera and sensor frames (tf2 style); map stays shared')


def robot_frame(prefix, name):
    """Return the frame ``name`` of the robot with ``prefix``: agv1 or agv1/ -> agv1/name."""
    if not prefix:
        return name
    return (prefix if prefix.endswith('/') else prefix + '/') + name
