"""Obstacle discs in the firmware model: ultrasonic cone vs circle geometry and bumper contact."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from agv_base_driver import protocol as p
from agv_base_driver.firmware_model import (DEFAULT_SENSOR_MOUNTS, FirmwareConfig, FirmwareModel,
                                            bumper_contacts, obstacle_array, ranges_to_discs)

FOV = 0.5
FRONT = ((0.25, 0.0, 0.0),)
BUMPERS = np.asarray(DEFAULT_SENSOR_MOUNTS)[[0, 3]]


def brute_force_range(sensor, heading, fov, disc, samples=20001):
    """Nearest disc point inside the cone: the first hit of many sampled rays across the beam."""
    angles = heading + np.linspace(-0.5 * fov, 0.5 * fov, samples)
    dx, dy = disc[0] - sensor[0], disc[1] - sensor[1]
    along = np.cos(angles) * dx + np.sin(angles) * dy
    across = -np.sin(angles) * dx + np.cos(angles) * dy
    hits = (along > 0) & (np.abs(across) <= disc[2])
    if not hits.any():
        return math.inf
    return max(0.0,
               float((along - np.sqrt(np.maximum(disc[2] ** 2 - across ** 2, 0.0)))[hits].min()))


def test_disc_on_axis_and_rotated_robot():
    # Robot at (1, 2) facing +Y; sensor 0.25 ahead at (1, 2.25); disc centre 1 m further on.
    d = ranges_to_discs(1.0, 2.0, 0.5 * math.pi, DEFAULT_SENSOR_MOUNTS, FOV, [1.0, 3.25, 0.1])
    assert d[0] == pytest.approx(0.9)
    assert np.all(np.isinf(d[1:]))  # left, right and rear sensors do not see it
    # The left sensor (0, 0.2, +90 deg) of a robot facing +X sees a disc at +Y.
    d = ranges_to_discs(0.0, 0.0, 0.0, DEFAULT_SENSOR_MOUNTS, FOV, [0.0, 1.2, 0.2])
    assert d[1] == pytest.approx(0.8) and np.isinf(d[[0, 2, 3]]).all()


def test_disc_off_axis_seen_by_cone_edge_not_by_axis():
    # Disc centre 0.4 rad off axis (cone half angle 0.25) but its edge reaches into the cone.
    centre = 1.0
    disc = [0.25 + centre * math.cos(0.4), centre * math.sin(0.4), 0.2]
    d = float(ranges_to_discs(0.0, 0.0, 0.0, FRONT, FOV, disc)[0])
    beyond = 0.4 - 0.25
    expected = centre * math.cos(beyond) - math.sqrt(0.2 ** 2 - (centre * math.sin(beyond)) ** 2)
    assert d == pytest.approx(expected)
    assert d > centre - 0.2  # farther than the disc's nearest point, which is outside the beam
    # Narrower disc at the same bearing: entirely outside the cone.
    disc[2] = 0.1
    assert np.isinf(ranges_to_discs(0.0, 0.0, 0.0, FRONT, FOV, disc)[0])


def test_disc_behind_and_sensor_inside_disc():
    assert np.isinf(ranges_to_discs(0.0, 0.0, 0.0, FRONT, FOV, [-1.0, 0.0, 0.3])[0])
    assert ranges_to_discs(0.0, 0.0, 0.0, FRONT, FOV, [0.3, 0.0, 0.1])[0] == 0.0


def test_nearest_of_several_discs_and_empty_slots():
    discs = [2.0, 0.0, 0.1, 1.0, 0.05, 0.1, 0.5, 0.0, 0.0]  # last one: radius 0 = empty slot
    d = ranges_to_discs(0.0, 0.0, 0.0, FRONT, FOV, discs)[0]
    assert d == pytest.approx(math.hypot(0.75, 0.05) - 0.1)
    assert len(obstacle_array(discs)) == 2
    assert np.isinf(ranges_to_discs(0.0, 0.0, 0.0, DEFAULT_SENSOR_MOUNTS, FOV, [])).all()
    with pytest.raises(ValueError, match='x, y, radius'):
        obstacle_array([1.0, 2.0])
    with pytest.raises(ValueError, match='finite'):
        obstacle_array([1.0, math.nan, 0.1])


@settings(max_examples=40, deadline=None, derandomize=True)
@given(bearing=st.floats(-0.9, 0.9), centre=st.floats(0.3, 3.0), radius=st.floats(0.02, 0.4),
       heading=st.floats(-math.pi, math.pi))
def test_cone_range_matches_brute_force_ray_marching(bearing, centre, radius, heading):
    sensor = (0.3, -0.2)
    disc = (sensor[0] + centre * math.cos(heading + bearing),
            sensor[1] + centre * math.sin(heading + bearing), radius)
    mount = ((0.0, 0.0, 0.0),)
    d = float(ranges_to_discs(sensor[0], sensor[1], heading, mount, FOV, disc)[0])
    truth = brute_force_range(sensor, heading, FOV, disc)
    if math.isinf(truth):
        # Only a grazing disc (tangent within the sampling resolution) may differ.
        assert math.isinf(d) or abs(abs(bearing) - 0.25
                                    - math.asin(min(1.0, radius / centre))) < 1e-3
    else:
        assert d == pytest.approx(truth, abs=1e-4)


def test_bumper_contact_front_rear_and_clear():
    travel, width = 0.01, 0.40
    # Robot at origin facing +X: front bar at x = 0.25, |y| <= 0.2.
    front_touch = [0.25 + 0.1 + 0.005, 0.1, 0.1]
    assert list(bumper_contacts(0.0, 0.0, 0.0, BUMPERS, width, travel, front_touch)) == [True,
                                                                                         False]
    front_gap = [0.25 + 0.1 + 0.02, 0.1, 0.1]
    assert not bumper_contacts(0.0, 0.0, 0.0, BUMPERS, width, travel, front_gap).any()
    # Beside the bar's end: distance to the segment's end point counts.
    corner = [0.25 + 0.05, 0.2 + 0.05, 0.07]  # hypot(0.05, 0.05) = 0.0707 < r + travel
    assert bumper_contacts(0.0, 0.0, 0.0, BUMPERS, width, travel, corner)[0]
    rear = [-0.25 - 0.1, 0.0, 0.1]
    assert list(bumper_contacts(0.0, 0.0, 0.0, BUMPERS, width, travel, rear)) == [False, True]
    # Rotated robot (facing +Y): the front bar is at y = 0.25.
    assert list(bumper_contacts(0.0, 0.0, 0.5 * math.pi, BUMPERS, width, travel,
                                [0.0, 0.355, 0.1])) == [True, False]


def test_firmware_ranges_message_sees_obstacles_live():
    # Facing +X in a big room: front echo is the wall at 4.75 m (beyond range_max) -> no echo.
    model = FirmwareModel(FirmwareConfig(room=(-5.0, 5.0, -5.0, 5.0), range_noise=0.0))
    assert model.ranges().front_mm == p.NO_ECHO_MM
    model.set_obstacles([1.25, 0.0, 0.1])  # 0.9 m ahead of the front sensor
    ranges = model.ranges()
    assert ranges.front_mm == 900 and ranges.bumpers == 0
    model.set_obstacles([0.355, 0.0, 0.1])  # touching the front bumper
    ranges = model.ranges()
    # 5 mm: inside the sensor's blind zone, so no echo; the bumper tells
    assert ranges.bumpers == 1
    assert ranges.front_mm == p.NO_ECHO_MM
    model.set_obstacles([])
    assert model.ranges().front_mm == p.NO_ECHO_MM and model.ranges().bumpers == 0
    with pytest.raises(ValueError):
        model.set_obstacles([1.0])


def test_robot_driving_at_obstacle_range_decreases_with_travel():
    model = FirmwareModel(FirmwareConfig(room=(-10.0, 10.0, -10.0, 10.0), range_noise=0.0,
                                         obstacles=(2.0, 0.0, 0.1)))
    readings, xs = [], []
    for _ in range(100):  # 1 s at 0.5 m/s wheel speed ~ 6.67 rad/s
        model.handle(p.WheelVelocity(6.0, 6.0))
        model.step(0.01)
        readings.append(model.ranges().front_mm / 1000.0)
        xs.append(model.state.x)
    np.testing.assert_allclose(readings, 2.0 - 0.1 - 0.25 - np.array(xs), atol=0.0011)
