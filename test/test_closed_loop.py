"""
Closed loop as separate processes: simulator -> tracker -> localizer -> fusion -> navigator.

One lap of a shortened rectangle (1.4 m x 1.0 m at 0.3 m/s, camera at 10 Hz). On the way an
obstacle is placed on side 2 in firmware_sim, so the base's own ultrasonic sees it and base_driver
publishes it as range/front over the serial link (the robot must stop before contact, its bumper
never pressed, and resume when it is cleared), and the camera is blacked out for 2 s on side 3
(the fused pose must drift <= 5 cm).
"""
import time

import numpy as np
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

from omni_lab.closed_loop import (Monitor, call_trigger, clear_obstacles, graph_specs,
                                  set_obstacles, start_graph, wait_for_localization)
from omni_lab.path_tracking_eval import interpolate_truth, position_errors, rectangle
from omni_testing.graph_probe import spin_for, spin_until

WIDTH, HEIGHT, SPEED = 1.4, 1.0, 0.3
X0, Y0 = 0.0, 0.6
OBSTACLE = (X0 + WIDTH, Y0 + 0.75, 0.1)  # on side 2 (heading +Y)
SENSOR_AHEAD = 0.25                        # front range sensor mount, m ahead of base_link


def set_blackout(node, value):
    client = node.create_client(SetParameters, '/camera_sim/set_parameters')
    assert spin_until(node, client.service_is_ready, 10.0)
    request = SetParameters.Request(parameters=[Parameter(
        name='blackout',
        value=ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value))])
    future = client.call_async(request)
    assert spin_until(node, future.done, 10.0) and future.result().results[0].successful


def test_closed_loop_rectangle_obstacle_stop_and_camera_blackout(
        node_processes, ros_node, tmp_path):
    waypoints = rectangle(X0, Y0, WIDTH, HEIGHT)
    monitor = Monitor(ros_node)
    start_graph(node_processes, graph_specs(str(tmp_path), waypoints, SPEED, 10.0))
    assert wait_for_localization(ros_node, monitor, 90.0), node_processes.dump_logs()[-20000:]
    assert spin_until(ros_node, lambda: monitor.mode == 'idle', 10.0)
    response = call_trigger(ros_node, '/navigator/mode/autonomous')
    assert response is not None and response.success, response
    assert spin_until(ros_node, lambda: monitor.mode == 'autonomous', 5.0)
    started = monitor.truth[-1][0]

    events = {}
    deadline = time.monotonic() + 150.0
    while time.monotonic() < deadline and not monitor.goal_reached:
        spin_for(ros_node, 0.2)
        segment = int(monitor.navigator.get('segment', 0) or 0)
        now = monitor.truth[-1][0]
        if segment >= 1 and 'placed' not in events:
            result = set_obstacles(ros_node, [OBSTACLE])
            assert result is not None and result.successful, result
            events['placed'] = now
        if 'placed' in events and 'cleared' not in events and now - events['placed'] > 6.0:
            response = clear_obstacles(ros_node)
            assert response is not None and response.success, response
            events['cleared'] = monitor.truth[-1][0]
        if segment >= 2 and 'blackout' not in events:
            spin_for(ros_node, 1.0)  # well into side 3, moving
            set_blackout(ros_node, True)
            events['blackout'] = monitor.truth[-1][0]
        if 'blackout' in events and 'restored' not in events \
                and monitor.truth[-1][0] - events['blackout'] >= 2.0:
            set_blackout(ros_node, False)
            events['restored'] = monitor.truth[-1][0]
    logs = node_processes.dump_logs()[-20000:]
    assert monitor.goal_reached, (monitor.navigator, events, logs)
    assert {'placed', 'cleared', 'blackout', 'restored'} <= set(events), events

    truth, fused, camera = monitor.arrays()
    truth = truth[truth[:, 0] >= started]
    summary = monitor.summary(waypoints, since=started)
    print('closed loop:', summary, events)
    assert summary['loop_completed'], summary
    assert summary['cross_track_rms'] <= 0.05, summary
    assert summary['cross_track_max'] <= 0.10, summary  # no oscillation / wide swing
    assert summary['final_error'] <= 0.08, summary

    # Obstacle: stopped before contact, stood still, resumed once cleared.
    front = truth[:, 1:3] + SENSOR_AHEAD * np.stack([np.cos(truth[:, 3]), np.sin(truth[:, 3])],
                                                    axis=1)
    present = (truth[:, 0] >= events['placed']) & (truth[:, 0] <= events['cleared'])
    clearance = np.hypot(*(front[present] - np.array(OBSTACLE[:2])).T) - OBSTACLE[2]
    assert clearance.min() > 0.15, clearance.min()
    assert not monitor.bumper_contacts, monitor.bumper_contacts  # stopped before any contact
    # The stop came from the base's own sensor: range/front (via firmware_sim and the serial
    # link) read the obstacle, and agreed with the true gap.
    ranges = np.array(monitor.front_ranges).reshape(-1, 2)
    seen = ranges[(ranges[:, 0] > events['placed'] + 4.0) & (ranges[:, 0] < events['cleared']), 1]
    assert len(seen) > 10 and np.all(np.isfinite(seen)), seen
    assert np.abs(seen - clearance[-1]).max() < 0.03, (seen, clearance[-1])
    blocked = truth[(truth[:, 0] > events['placed'] + 4.0) & (truth[:, 0] < events['cleared'])]
    assert len(blocked) and np.abs(blocked[:, 4]).max() < 0.02, 'robot moved while blocked'
    after = truth[truth[:, 0] > events['cleared'] + 2.0]
    assert np.abs(after[:, 4]).max() > 0.2, 'run did not resume after clearing'

    # Camera blackout: the localizer is silent, odometry carries the fused pose.
    during = fused[(fused[:, 0] >= events['blackout']) & (fused[:, 0] <= events['restored'])]
    dark = (camera[:, 0] > events['blackout'] + 0.3) & (camera[:, 0] < events['restored'])
    silent = camera[dark]
    assert len(silent) == 0
    assert len(during) > 50
    drift = position_errors(during[:, 1:3],
                            interpolate_truth(truth[:, 0], truth[:, 1:3], during[:, 0]))
    print('obstacle clearance %.3f m (range/front %.3f m at the stop), blackout drift max %.4f m'
          % (clearance.min(), np.median(seen), drift.max()))
    assert drift.max() <= 0.05, drift.max()
