"""
The robot's hardware parameters, declared by both base_driver and firmware_sim.

One table each, so the driver and the simulated firmware agree on names, ranges and defaults
(the config dataclasses of both take their defaults from here). No ROS here.
"""
from omni_common.params import ParamSpec

WHEEL_GEOMETRY_PARAMETERS = [
    ParamSpec('wheel_radius', 0.075, 'wheel radius (m)', 0.01, 1.0),
    ParamSpec('track_width', 0.40, 'distance between the wheel contact points (m)', 0.05, 5.0),
    ParamSpec('ticks_per_rev', 4096, 'encoder ticks per wheel revolution (after quadrature)',
              1, 10 ** 7),
]

SERVO_PARAMETERS = [
    ParamSpec('servo_count', 2, 'servo channels the controller has', 0, 16),
]

RANGE_SENSOR_PARAMETERS = [
    ParamSpec('range_min', 0.02, 'ultrasonic minimum range (m)', 0.0, 10.0),
    ParamSpec('range_max', 4.0, 'ultrasonic maximum range (m)', 0.05, 60.0),
    ParamSpec('range_field_of_view', 0.5,
              'ultrasonic cone full angle in which obstacles echo (rad)', 0.01, 3.14),
]
