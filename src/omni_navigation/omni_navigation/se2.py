"""Planar poses (x, y, yaw) as arrays: composition and inverse (no ROS)."""
import math

import numpy as np

from omni_common.angles import wrap_angle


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
