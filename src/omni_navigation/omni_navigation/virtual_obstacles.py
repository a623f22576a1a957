"""Ranges a cone sensor on the robot would measure to round obstacles (simulation, no ROS).

A stand-in until firmware_sim's ultrasonic model knows obstacles besides its room walls.
"""
import math

import numpy as np


def cone_range_to_discs(pose, mount, field_of_view, discs, max_range):
    """Nearest distance from a sensor (mount x, y, yaw in base_link) on the robot at ``pose``
    (x, y, yaw in map) to any disc (x, y, radius rows) inside its cone; +inf if none in range."""
    discs = np.asarray(discs, dtype=float).reshape(-1, 3)
    if not len(discs):
        return math.inf
    x, y, yaw = pose
    mx, my, myaw = mount
    c, s = math.cos(yaw), math.sin(yaw)
    sx, sy, heading = x + c * mx - s * my, y + s * mx + c * my, yaw + myaw
    dx, dy = discs[:, 0] - sx, discs[:, 1] - sy
    centre = np.hypot(dx, dy)
    bearing = np.abs((np.arctan2(dy, dx) - heading + math.pi) % (2 * math.pi) - math.pi)
    half_width = np.arcsin(np.clip(discs[:, 2] / np.maximum(centre, 1e-9), 0.0, 1.0))
    seen = bearing <= 0.5 * field_of_view + half_width
    distance = np.where(seen, np.maximum(centre - discs[:, 2], 0.0), np.inf)
    nearest = float(distance.min())
    return nearest if nearest <= max_range else math.inf
