"""
`closed_loop`: drive a rectangle through the paper's room with the whole graph in the loop.

firmware_sim (true motion) <-pty-> base_driver (/odom, /cmd_vel) ; camera_sim renders
/omni/image_raw from the true pose -> beacon_detector + beacon_tracker a/b -> localizer
(/agv/pose) -> pose_fusion (/agv/pose_fused) -> navigator (autonomous, path_file) -> /cmd_vel.
--obstacle places a disc on the path in firmware_sim (its `obstacles` parameter): the firmware's
ultrasonics see it, the Ranges frame carries it over the pty, base_driver publishes range/front
and the navigator stops for it; ~/clear_obstacles removes it again.

Prints the cross-track error of the TRUE pose against the path, writes a path-vs-truth PNG and
a YAML of the figures. Exit code 0 when the loop was completed within the cross-track target.
"""
import argparse
import math
import os
import sys
import tempfile
import time

import numpy as np
import yaml

from omni_navigation.path_files import save_path
from omni_lab.path_tracking_eval import (format_summary, interpolate_truth, plot_tracking,
                                         position_errors, rectangle, tracking_summary)
from omni_common.stamps import stamp_to_seconds

SCENE_ROOM = [-1.5, 3.0, -3.9, 3.9]  # omni_sim paper_room walls: what the ultrasonics see


def graph_specs(workdir, waypoints, speed=0.3, camera_rate=10.0, seed=0):
    """
    (package, executable, kwargs) for every process of the closed loop, in start order.

    The simulators (firmware_sim, camera_sim) first, then the graph of omni_bringup.graph with
    the base driver and navigation, with its parameter file and this loop's overrides.
    Obstacles are placed later, live, with ``set_obstacles``.
    """
    from omni_bringup import graph
    link = os.path.join(workdir, 'ttyAGV')
    path_file = save_path(os.path.join(workdir, 'loop_path.yaml'), waypoints, overwrite=True)
    x0, y0 = waypoints[0][:2]
    heading = math.atan2(waypoints[1][1] - y0, waypoints[1][0] - x0)
    overrides = {
        'base_driver': {'port': link},
        'navigator': {'path_file': path_file, 'max_linear_speed': float(speed),
                      # ranges: base_driver's
                      'taught_path_file': os.path.join(workdir, 'taught_path.yaml')},
    }
    params_file = graph.default_params_file()
    specs = [
        ('agv_base_driver', 'firmware_sim', dict(
            args=['--link', link],
            params={'seed': seed, 'room': SCENE_ROOM,
                    'initial_pose': [float(x0), float(y0), heading], 'truth_rate': 50.0})),
        ('omni_sim', 'camera_sim', dict(params={'rate': float(camera_rate)})),
    ]
    for node in graph.graph_nodes(with_base_driver=True, with_navigation=True):
        specs.append((node.package, node.executable, dict(
            graph_node=node, parameters=graph.node_parameters(
                node, params_file, overrides=overrides.get(node.name)))))
    return specs


class Monitor:
    """Probe-side recorder of truth, estimates and the navigator's state (an rclpy node)."""

    def __init__(self, node):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseWithCovarianceStamped, Twist
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import Range
        from std_msgs.msg import String
        from omni_common.qos import LATCHED_QOS, RELIABLE_QOS, SENSOR_QOS
        self.node = node
        self.truth, self.fused, self.camera, self.commands = [], [], [], []
        self.front_ranges, self.bumper_contacts = [], []  # (wall time, m); times of -inf
        self.mode = None
        self.navigator = {}
        node.create_subscription(Odometry, 'firmware_sim/true_odom', self._on_truth, RELIABLE_QOS)
        node.create_subscription(PoseWithCovarianceStamped, 'agv/pose_fused',
                                 lambda m: self.fused.append(
                                     self._pose_row(m.header, m.pose.pose)),
                                 RELIABLE_QOS)
        node.create_subscription(PoseWithCovarianceStamped, 'agv/pose',
                                 lambda m: self.camera.append(
                                     self._pose_row(m.header, m.pose.pose)),
                                 RELIABLE_QOS)
        node.create_subscription(Twist, 'cmd_vel', lambda m: self.commands.append(
            (time.time(), m.linear.x, m.angular.z)), RELIABLE_QOS)
        node.create_subscription(String, 'navigator/mode',
                                 lambda m: setattr(self, 'mode', m.data),
                                 LATCHED_QOS)
        node.create_subscription(DiagnosticArray, 'diagnostics',
                                 self._on_diagnostics, RELIABLE_QOS)
        node.create_subscription(Range, 'range/front', lambda m: self.front_ranges.append(
            (time.time(), m.range)), SENSOR_QOS)
        for side in ('front', 'rear'):
            node.create_subscription(Range, 'bumper/%s' % side, lambda m, side=side: (
                self.bumper_contacts.append((time.time(), side))
                if m.range == -math.inf else None),
                SENSOR_QOS)

    @staticmethod
    def _pose_row(header, pose):
        q = pose.orientation
        return (stamp_to_seconds(header.stamp), pose.position.x, pose.position.y,
                2.0 * math.atan2(q.z, q.w))

    def _on_truth(self, msg):
        row = self._pose_row(msg.header, msg.pose.pose)
        self.truth.append(row + (msg.twist.twist.linear.x, msg.twist.twist.angular.z))

    def _on_diagnostics(self, msg):
        for status in msg.status:
            if status.name == 'navigator':
                self.navigator = dict({kv.key: kv.value for kv in status.values},
                                      level=status.level, message=status.message)

    @property
    def goal_reached(self):
        return self.navigator.get('goal_reached') == 'True'

    def arrays(self):
        return (np.array(self.truth).reshape(-1, 6), np.array(self.fused).reshape(-1, 4),
                np.array(self.camera).reshape(-1, 4))

    def summary(self, waypoints, since=None):
        truth, fused, camera = self.arrays()
        if since is not None:
            truth = truth[truth[:, 0] >= since]
            fused, camera = fused[fused[:, 0] >= since], camera[camera[:, 0] >= since]
        moving = np.abs(truth[:, 4]) > 0.02
        summary = tracking_summary(truth[:, 1:3], waypoints, moving=moving)
        for key, estimate in (('fused_rms', fused), ('camera_rms', camera)):
            if len(estimate) and len(truth) > 1:
                errors = position_errors(estimate[:, 1:3],
                                         interpolate_truth(truth[:, 0],
                                                           truth[:, 1:3], estimate[:, 0]))
                summary[key] = float(np.sqrt(np.mean(errors ** 2)))
        summary['duration'] = float(truth[-1, 0] - truth[0, 0]) if len(truth) else 0.0
        return summary


def call_trigger(node, service, timeout=10.0):
    """Call a std_srvs/Trigger service from a probe node; returns the response or None."""
    from std_srvs.srv import Trigger
    from omni_testing.graph_probe import spin_until
    client = node.create_client(Trigger, service)
    if not spin_until(node, lambda: client.service_is_ready(), timeout):
        return None
    future = client.call_async(Trigger.Request())
    spin_until(node, future.done, timeout)
    return future.result()


def set_obstacles(node, discs, timeout=10.0):
    """
    Place obstacle discs (x, y, radius rows, map) in firmware_sim via its live `obstacles`.

    Returns the SetParametersResult, or None when the service is not there.
    """
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from omni_testing.graph_probe import spin_until
    client = node.create_client(SetParameters, 'firmware_sim/set_parameters')
    if not spin_until(node, lambda: client.service_is_ready(), timeout):
        return None
    flat = [float(v) for disc in discs for v in disc]
    future = client.call_async(SetParameters.Request(parameters=[Parameter(
        name='obstacles', value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                               double_array_value=flat))]))
    spin_until(node, future.done, timeout)
    return future.result().results[0] if future.done() else None


def clear_obstacles(node, timeout=10.0):
    """Remove every firmware_sim obstacle (std_srvs/Trigger); returns the response or None."""
    return call_trigger(node, 'firmware_sim/clear_obstacles', timeout)


def start_graph(processes, specs):
    from omni_testing.processes import wait_until
    started = {}
    for package, executable, kwargs in specs:
        if 'graph_node' in kwargs:
            node = kwargs['graph_node']
            name = node.name
            started[name] = processes.start_graph_node(node, kwargs['parameters'])
        else:
            name = kwargs.get('node_name') or executable
            started[name] = processes.start(package, executable, **kwargs)
        if executable == 'firmware_sim':  # the driver needs the pty link to exist
            proc = started[name]
            wait_until(lambda: 'link' in proc.log() or not proc.alive(), 20.0)
    return started


def wait_for_localization(node, monitor, timeout):
    from omni_testing.graph_probe import spin_until
    return spin_until(node, lambda: len(monitor.fused) > 20 and len(monitor.camera) > 5, timeout)


def run(args):
    from omni_testing.graph_probe import make_probe_node, spin_until
    from omni_testing.processes import NodeProcesses
    from tqdm import tqdm

    os.makedirs(args.output_dir, exist_ok=True)
    workdir = tempfile.mkdtemp(prefix='closed-loop-')
    waypoints = rectangle(args.x0, args.y0, args.width, args.height)
    obstacle = None
    if args.obstacle:
        # On the second side, three quarters along: the robot meets it heading +Y.
        obstacle = (args.x0 + args.width, args.y0 + 0.75 * args.height, 0.1)
    specs = graph_specs(workdir, waypoints, args.speed, args.camera_rate, args.seed)
    processes = NodeProcesses(log_dir=workdir)
    node, context, executor = make_probe_node('closed_loop_probe')
    try:
        monitor = Monitor(node)
        print('starting %d processes (logs in %s)' % (len(specs), workdir), flush=True)
        start_graph(processes, specs)
        if not wait_for_localization(node, monitor, args.startup_timeout):
            print('closed_loop: error: no localized pose within %.0f s (see logs in %s)'
                  % (args.startup_timeout, workdir), file=sys.stderr)
            return 1
        response = call_trigger(node, 'navigator/mode/autonomous')
        if response is None or not response.success:
            print('closed_loop: error: navigator refused autonomous mode: %s'
                  % (response.message if response else 'no service'), file=sys.stderr)
            return 1
        started = monitor.truth[-1][0] if monitor.truth else time.time()
        length = float(np.hypot(*np.diff(waypoints, axis=0).T).sum())
        placed = cleared = False
        with tqdm(total=100, desc='rectangle', unit='%') as bar:
            deadline = time.monotonic() + args.timeout
            while time.monotonic() < deadline and not monitor.goal_reached:
                spin_until(node, lambda: False, 0.25)
                segment = int(monitor.navigator.get('segment', 0) or 0)
                driven = np.hypot(*np.diff(waypoints[:segment + 1], axis=0).T).sum()
                progress = min(100, int(100 * driven / length)) if segment else 0
                if progress > bar.n:
                    bar.update(progress - bar.n)
                if obstacle is not None and not placed and segment == 1:
                    result = set_obstacles(node, [obstacle])
                    if result is None or not result.successful:
                        print('closed_loop: error: firmware_sim refused the obstacle: %s'
                              % (result.reason if result else 'no service'), file=sys.stderr)
                        return 1
                    placed, placed_at = True, time.monotonic()
                    obstacle_span = [monitor.truth[-1][0], math.inf]
                if placed and not cleared and time.monotonic() - placed_at > args.obstacle_hold:
                    clear_obstacles(node)
                    cleared = True
                    obstacle_span[1] = monitor.truth[-1][0]
            bar.update(100 - bar.n)
        summary = monitor.summary(waypoints, since=started)
        summary['goal_reached'] = monitor.goal_reached
        truth, fused, camera = monitor.arrays()
        if placed:
            present = (truth[:, 0] >= obstacle_span[0]) & (truth[:, 0] <= obstacle_span[1])
            ahead = truth[present]
            front = ahead[:, 1:3] + 0.25 * np.stack([np.cos(ahead[:, 3]), np.sin(ahead[:, 3])],
                                                    axis=1)
            summary['obstacle_clearance'] = float((np.hypot(*(front - obstacle[:2]).T)
                                                   - obstacle[2]).min())
            ranges = np.array(monitor.front_ranges).reshape(-1, 2)
            during = (ranges[:, 0] >= obstacle_span[0]) & (ranges[:, 0] <= obstacle_span[1])
            seen = ranges[during, 1]
            summary['obstacle_min_range'] = float(seen.min()) if len(seen) else None
            summary['bumper_contacts'] = len(monitor.bumper_contacts)
        print(format_summary(summary))
        if placed:
            print('front range at the stop: %s, bumper contacts: %d' % (
                '%.1f cm' % (100 * summary['obstacle_min_range'])
                if summary['obstacle_min_range'] is not None else '-', summary['bumper_contacts']))
        png = plot_tracking(os.path.join(args.output_dir, 'closed_loop.png'), waypoints,
                            truth[truth[:, 0] >= started, 1:3], fused[:, 1:3], camera[:, 1:3],
                            obstacles=[obstacle] if obstacle else ())
        results = os.path.join(args.output_dir, 'closed_loop.yaml')
        with open(results, 'w') as f:
            yaml.safe_dump({k: (float(v) if isinstance(v, (float, np.floating)) else v)
                            for k, v in summary.items()}, f, sort_keys=False)
        print('plot: %s\nfigures: %s' % (png, results))
        ok = summary['loop_completed'] and summary['cross_track_rms'] <= args.target_rms \
            and not summary.get('bumper_contacts')
        return 0 if ok else 1
    finally:
        processes.stop_all()
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()


def main(argv=None):
    parser = argparse.ArgumentParser(prog='closed_loop',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--output-dir', default='closed_loop_results',
                        help='where the PNG and YAML go')
    parser.add_argument('--x0', type=float, default=-0.2, help='rectangle start x (m)')
    parser.add_argument('--y0', type=float, default=0.6, help='rectangle start y (m)')
    parser.add_argument('--width', type=float, default=2.0, help='rectangle side along X (m)')
    parser.add_argument('--height', type=float, default=1.5, help='rectangle side along Y (m)')
    parser.add_argument('--speed', type=float, default=0.3, help='cruise speed (m/s)')
    parser.add_argument('--camera-rate', type=float, default=10.0, help='camera frame rate (Hz)')
    parser.add_argument('--obstacle', action='store_true',
                        help='place an obstacle on side 2, then clear it')
    parser.add_argument('--obstacle-hold', type=float, default=8.0,
                        help='seconds the obstacle stays')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--timeout', type=float, default=120.0, help='give up after this long (s)')
    parser.add_argument('--startup-timeout', type=float, default=60.0)
    parser.add_argument('--target-rms', type=float, default=0.05,
                        help='cross-track RMS target (m)')
    import rclpy.utilities
    argv = rclpy.utilities.remove_ros_args(sys.argv if argv is None else argv)[1:]
    args = parser.parse_args(argv)
    if args.width <= 0 or args.height <= 0 or args.speed <= 0 or args.camera_rate <= 0:
        print('closed_loop: error: width, height, speed and camera rate must be positive',
              file=sys.stderr)
        return 2
    try:
        return run(args)
    except KeyboardInterrupt:
        # a stop the user asked for, like every executable's: nodes stopped, exit 0
        print('closed_loop: interrupted; nodes stopped', file=sys.stderr, flush=True)
        return 0
    except FileNotFoundError as exc:
        print('closed_loop: error: %s' % exc, file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
