"""
Planar angles: wrapping, and yaw <-> quaternion for rotations about +z (no ROS).

One helper each for the whole workspace, so every node, tool and test wraps and converts the
same way (the results are bit-identical whether a number or an array goes in).
"""
import math

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap_angle(angle, half_turn=math.pi):
    """
    Wrap ``angle`` to [-half_turn, half_turn): radians by default, ``half_turn=180.0`` for deg.

    A number gives a number (plain float arithmetic: the one-frame paths call this often), an
    array or list gives an array.
    """
    if isinstance(angle, (int, float)):
        return (angle + half_turn) % (2.0 * half_turn) - half_turn
    return (np.asarray(angle, dtype=float) + half_turn) % (2.0 * half_turn) - half_turn


def yaw_to_quaternion(yaw):
    """Return (x, y, z, w) of a rotation by ``yaw`` (rad) about +z."""
    half = 0.5 * yaw
    return 0.0, 0.0, math.sin(half), math.cos(half)


def quaternion_to_yaw(q):
    """Return the yaw (rad) of a quaternion with x, y, z, w attributes (e.g. a ROS message)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def set_yaw(orientation, yaw):
    """Set a geometry_msgs Quaternion (or anything with x, y, z, w) to a rotation about +z."""
    orientation.x, orientation.y, orientation.z, orientation.w = yaw_to_quaternion(yaw)
