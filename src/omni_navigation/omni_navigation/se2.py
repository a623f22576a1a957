"""Planar poses (x, y, yaw) as arrays: composition, inverse, angle wrapping (no ROS)."""
import math

import numpy as np


def wrap_angle(angle):
    """Angle(s) wrapped to [-pi, pi)."""
    return (np.asarray(angle) + math.pi) % (2.0 * math.pi) - math.pi


def compose(a, b):
    """Compose a ∘ b: the pose b (expressed in frame a) in a's parent frame."""
    ax, ay, ayaw = a
    bx, by, byaw = b
    c, s = math.cos(ayaw), math.sin(ayaw)
    return np.array([ax + c * bx - s * by, ay + s * bx + c * by, float(wrap_angle(ayaw + byaw))])


def inverse(a):
    ax, ay, ayaw = a
    c, s = math.cos(ayaw), math.sin(ayaw)
    return np.array([-c * ax - s * ay, s * ax - c * ay, float(wrap_angle(-ayaw))])


def between(a, b):
    """Return the pose b expressed in frame a: inverse(a) ∘ b (e.g. an odometry increment)."""
    return compose(inverse(a), b)


def yaw_from_quaternion(q):
    """Heading of a geometry_msgs Quaternion-like (x, y, z, w attributes), planar or not."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
