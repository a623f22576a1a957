"""
The navigator core offline: modes, teleop limits, the obstacle stop and path following.

Driven with explicit times (s), without ROS: what the node would do each control period.
"""
import math

from omni_common.params import values_from_parameters
from omni_navigation.modes import AUTONOMOUS, REMOTE, TEACH
from omni_navigation.navigator_core import NavigatorCore, PARAMETERS

PATH = [(0.0, 0.0), (2.0, 0.0)]


def core(path=None, **given):
    """Build a NavigatorCore from the declared defaults and ``given``."""
    return NavigatorCore(values_from_parameters(PARAMETERS, given), given_path=path)


def settled(navigator, mode, now):
    """Switch to ``mode`` and let the stop-before-switch pass (robot measured still)."""
    assert navigator.switch(mode, now).result.ok
    navigator.on_odometry(0.0, 0.0)
    control = navigator.control(now + 0.1)
    assert (control.v, control.w) == (0.0, 0.0) and 'stopping' in control.message
    navigator.control(now + 0.5)       # held stop_hold_time: the new mode drives
    return now + 0.5


def test_teleop_is_limited_and_stopped_by_an_obstacle_ahead():
    navigator = core()
    now = settled(navigator, REMOTE, 0.0)
    navigator.on_teleop(2.0, -5.0, now)
    control = navigator.control(now)
    assert (control.v, control.w) == (0.5, -1.5)          # teleop_max_* limits
    navigator.on_range('range/front', 0.2, now)          # nearer than stop_distance
    control = navigator.control(now)
    assert control.v == 0.0 and 'obstacle' in control.message
    assert navigator.control(now + 1.0).message.endswith('no teleop (watchdog)')


def test_following_needs_a_path_and_a_fresh_pose_and_reaches_the_goal():
    assert not core().switch(AUTONOMOUS, 0.0).result.ok   # no path yet
    navigator = core(PATH)
    switch = navigator.switch(AUTONOMOUS, 0.0)
    assert switch.result.ok and switch.active_path == PATH
    navigator.on_odometry(0.0, 0.0)
    now = 0.5
    assert 'no pose' in navigator.control(now).message
    for k in range(3):                 # on the path: speeding up along it, no turn
        navigator.on_pose(now + 0.05 * k, (0.5, 0.0, 0.0))
        control = navigator.control(now + 0.05 * k)
    assert control.v > 0.0 and control.w == 0.0 and abs(control.values['cross_track']) < 1e-9
    now += 0.1
    navigator.on_pose(now + 0.05, (2.0, 0.0, 0.0))
    control = navigator.control(now + 0.05)
    assert control.goal_reached_now and control.values['goal_reached']
    assert not navigator.control(now + 0.1).goal_reached_now   # said once


def test_teach_records_the_driven_path():
    navigator = core()
    now = settled(navigator, TEACH, 0.0)
    for k in range(41):
        navigator.on_pose(now + 0.1 * k, (0.025 * k, 0.0, 0.0))
    switch = navigator.switch(REMOTE, now + 5.0)
    taught = switch.taught
    assert taught.path is not None and navigator.taught_path is taught.path
    assert math.isclose(taught.length, 1.0, abs_tol=0.06)
    assert abs(taught.path[-1][0] - 1.0) < 0.06
