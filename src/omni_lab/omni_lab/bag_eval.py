"""
bag_eval: localize a recorded bag and compare with its ground truth (paper §6, Tables 1-2).

    ros2 run omni_lab bag_eval BAG [--params FILE] [--calibration FILE] [--json FILE]
                                         [--plot FILE] [--offline | --geometry-only]
                                         [--realtime [--rate R]] [--paper-experiment {1,2}]
                                         [--overwrite] [--namespace NS]

Live (default): starts the perception graph of omni_bringup.graph (detector, one tracker per
beacon, localizer) as separate node processes with the whole-graph parameter file (``--params``,
default config/graph.yaml of omni_bringup) and ``--calibration``, replays the bag's images into
them in lockstep (each image once the graph has finished the previous one: the same result on a
busy machine; frames that time out are counted) and records /agv/pose. ``--realtime`` replays at
``--rate`` x recorded speed instead and reports the frames each node received, processed and
dropped, from the nodes' own diagnostics counters. ``--offline`` runs the same nodes' cores with
the same parameters and calibration over the bag in this process without DDS
(omni_bringup.offline_graph: deterministic, fast, the lockstep live poses); ``--geometry-only``
skips detection and tracking and solves the simulator's exact beacon pixels (isolates camera
model + solver). Live, it also counts the frames every tracker processed (their per-frame
status; JSON ``frames_received``), so frames lost on the way into the graph are told apart from
frames the localizer did not solve. Prints the paper's table layout at the waypoints (or notes
their absence), the error summary, and writes the JSON summary and the plot. ``--namespace
/agv1`` runs the live graph as that robot (``__ns``; topics relative): several bag_evals in one
DDS domain each localize their own robot.
"""
import argparse
import os
import re
import sys
import tempfile
import threading
import time

import numpy as np

from omni_bringup.offline_graph import graph_setup, run_bag
from omni_calib.camera_params import camera_model_from_parameters
from omni_common.beacon_map import beacon_map_from_parameters
from omni_common.safe_files import output_problem
from omni_lab import evaluation, fleet_eval, offline_eval
from omni_lab.bag_truth import IMAGE_TOPIC, read_ground_truth

PROGRAM = 'bag_eval'
SETTLE_S = 3.0           # after the last image: wait this long without a new pose before stopping
MAX_DRAIN_S = 20.0
DISCOVERY_SETTLE_S = 2.0
NAMESPACE = re.compile(r'(/[A-Za-z_][A-Za-z0-9_]*)+')   # --namespace: absolute, e.g. /agv1


class EvalError(Exception):
    """One line for the user on stderr, exit code 1."""


# ---------------------------------------------------------------- offline modes
def run_offline(bag_path, values, progress=True):
    """Run the graph's own cores (omni_bringup.offline_graph) over the bag, frame by frame."""
    from omni_localizer.localizer_messages import pose_message
    from omni_common.stamps import ns_to_stamp
    offline = run_bag(bag_path, values, progress)
    rows = []
    map_frame = values.localizer.map_frame
    for stamp_ns, result in sorted(offline.poses().items()):
        # through the pose message, as the live graph's poses come
        rows.append((stamp_ns,) + pose_row(pose_message(result, ns_to_stamp(stamp_ns),
                                                        map_frame)))
    rejected = {key: count for key, count in offline.localizer.rejections.items() if count}
    if not rows:
        return offline_eval.OfflineEstimates(np.zeros(0, np.int64), np.zeros((0, 3)),
                                             np.zeros((0, 3, 3)), rejected)
    return offline_eval.OfflineEstimates(
        stamps=np.array([r[0] for r in rows], dtype=np.int64),
        poses=np.array([r[1:4] for r in rows]), covariances=np.array([r[4] for r in rows]),
        rejected=rejected)


def pose_row(msg):
    """(x, y, yaw, 3x3 covariance of x, y, yaw) of a PoseWithCovarianceStamped."""
    from omni_common.angles import quaternion_to_yaw
    c = np.array(msg.pose.covariance).reshape(6, 6)[np.ix_((0, 1, 5), (0, 1, 5))]
    return (msg.pose.pose.position.x, msg.pose.pose.position.y,
            quaternion_to_yaw(msg.pose.pose.orientation), c)


def run_geometry_only(ground_truth, values):
    """Solve the bag's exact beacon pixels with the localizer's solver and camera model."""
    from omni_localizer.localizer_core import build_solver
    return offline_eval.solve_ground_truth_pixels(ground_truth, build_solver(values),
                                                  camera_model_from_parameters(values))


# ---------------------------------------------------------------- live graph
def run_live(bag_path, ground_truth, params_file, overrides, values, calibration, rate,
             progress=True, log_dir=None, realtime=False, namespace=None):
    """
    Start the graph, replay the images, record /agv/pose.

    ``namespace`` (``/agv1``): the graph runs there, as one robot of a fleet (``__ns``), and
    the images go to it, the poses come from it; nothing outside it is read.

    Lockstep (default): each image goes out once the graph has finished the previous one, so the
    result does not depend on the machine's load; ``realtime``: at ``rate`` x recorded speed.
    Returns (estimates, latencies, received, live): received = how many replayed frames every
    tracker processed (its status); live = the nodes' own frame counters and the lockstep record.
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from omni_common.executor import spin_in_background
    from tqdm import tqdm

    from omni_common.frame_status import POSE_STATUS_NAME, POSE_STATUS_TOPIC, status_values
    from omni_common.qos import RELIABLE_QOS
    from omni_common.replayer import ReplayOptions, Replayer
    from omni_common.stamps import stamp_to_ns
    from omni_testing.processes import NodeProcesses

    from omni_bringup import graph
    names = [v.beacon_name for v in values.trackers]
    if log_dir:
        os.makedirs(log_dir, exist_ok=True)
    else:
        log_dir = tempfile.mkdtemp(prefix='bag_eval-')
    print('node logs: %s' % log_dir, flush=True)
    processes = NodeProcesses(log_dir)
    received = []        # (stamp_ns, x, y, yaw, cov3x3, monotonic receive time)
    published_at = {}    # image stamp ns -> monotonic publish time
    processed = {name: set() for name in names}     # image stamps each tracker processed
    solved = [0]         # frames the localizer reported solved (each after its pose)
    counters = {}        # node name -> (monotonic arrival, its diagnostics key-values)
    nodes = ['beacon_detector'] + ['beacon_tracker_%s' % n for n in names] + ['localizer']
    context = None
    node = None
    spinner = None
    replayer = None
    stop = threading.Event()
    try:
        for graph_node in graph.graph_nodes():
            processes.start_graph_node(graph_node, graph.node_parameters(
                graph_node, params_file, calibration, overrides.get(graph_node.name)),
                namespace=namespace)

        context = rclpy.Context()
        rclpy.init(context=context)
        node = rclpy.create_node('bag_eval', context=context, namespace=namespace)

        def on_pose(msg):
            received.append((stamp_to_ns(msg.header.stamp),) + pose_row(msg)
                            + (time.monotonic(),))

        def on_pose_status(msg):
            if (status_values(msg, POSE_STATUS_NAME) or {}).get('result') == 'ok':
                solved[0] += 1

        def on_diagnostics(msg):
            for status in msg.status:
                if status.name in nodes:
                    counters[status.name] = (time.monotonic(),
                                             {kv.key: kv.value for kv in status.values})
        watched = [node.create_subscription(PoseWithCovarianceStamped, 'agv/pose', on_pose,
                                            RELIABLE_QOS),
                   node.create_subscription(DiagnosticArray, POSE_STATUS_TOPIC, on_pose_status,
                                            RELIABLE_QOS)]
        node.create_subscription(DiagnosticArray, 'diagnostics', on_diagnostics, RELIABLE_QOS)
        # each tracker publishes one status per image it processed: which frames reached the graph
        for name in names:
            node.create_subscription(
                DiagnosticArray, 'omni/beacon_%s/status' % name,
                lambda msg, name=name: processed[name].add(stamp_to_ns(msg.header.stamp)),
                RELIABLE_QOS)
        spinner = spin_in_background(node, stop, context=context)

        # every image subscriber (detector + trackers) must be there before the first frame
        replayer = Replayer(node, bag_path, ReplayOptions(
            rate=rate, topics=(IMAGE_TOPIC,), wait_for_subscribers=1 + len(names),
            wait_timeout=60.0, lockstep=not realtime, lockstep_trackers=tuple(names)))

        def graph_ready():
            return (_subscriber_count(replayer) >= 1 + len(names)
                    and all(s.get_publisher_count() >= 1 for s in watched)
                    and all(node.count_subscribers('omni/beacon_%s/detection' % n) >= 1
                            and node.count_subscribers('omni/beacon_%s/track' % n) >= 1
                            and node.count_publishers('omni/beacon_%s/track' % n) >= 1
                            for n in names))
        if not _wait_for(graph_ready, 60.0, processes):
            raise EvalError('the graph did not come up within 60 s (logs in %s)' % log_dir)
        # this process seeing every endpoint does not mean the nodes have matched each other yet;
        # reliable-volatile messages sent before they match are lost
        time.sleep(DISCOVERY_SETTLE_S)
        replayer.wait_for_subscribers()
        frame_stamps = list(ground_truth.frame_stamps)
        bar = tqdm(total=len(frame_stamps), desc='replay', unit='frame', disable=not progress,
                   leave=False)
        counter = [0]

        def on_published(_):
            if counter[0] < len(frame_stamps):
                published_at.setdefault(int(frame_stamps[counter[0]]), time.monotonic())
            counter[0] += 1
            bar.update(1)
        replayer.play(progress=on_published, should_stop=lambda: _dead(processes) is not None)
        replayer.close()
        bar.close()
        dead = _dead(processes)
        if dead is not None:
            raise EvalError('node %s exited during the replay (rc %s); log: %s'
                            % (dead.name, dead.popen.returncode, dead.log_path))
        if realtime:
            _drain_realtime(received, published_at, len(frame_stamps))
        else:
            # the localizer has reported on the last frame; its poses are counted in
            _wait_for(lambda: len(received) >= solved[0], MAX_DRAIN_S, processes)
        # the nodes' frame counters as they stand now: their next diagnostics message
        done = time.monotonic()
        _wait_for(lambda: all(counters.get(n, (0.0,))[0] > done for n in nodes), MAX_DRAIN_S,
                  processes)
    finally:
        stop.set()
        if spinner is not None:
            spinner.join(2.0)
        if node is not None:
            node.destroy_node()
        if context is not None:
            context.try_shutdown()
        processes.stop_all()
    replayed = {int(stamp) for stamp in list(published_at)}
    frames_received = len(set.intersection(replayed, *processed.values()))
    live = {'nodes': {n: _frame_counters(counters.get(n, (0.0, {}))[1]) for n in nodes},
            'frames_published': len(published_at)}
    if replayer is not None and replayer.gate is not None:
        live['lockstep_timeouts'] = len(replayer.gate.timeouts)
        live['lockstep'] = replayer.gate.summary()
    rejected = _rejections(counters.get('localizer'))
    if not received:
        return (offline_eval.OfflineEstimates(np.zeros(0, np.int64), np.zeros((0, 3)),
                                              np.zeros((0, 3, 3)), rejected),
                [], frames_received, live)
    stamps = np.array([r[0] for r in received], dtype=np.int64)
    poses = np.array([r[1:4] for r in received])
    covariances = np.array([r[4] for r in received])
    latencies = [r[5] - published_at[r[0]] for r in received if r[0] in published_at]
    return (offline_eval.OfflineEstimates(stamps, poses, covariances, rejected), latencies,
            frames_received, live)


def _rejections(localizer_counters):
    """{reason: count} of the localizer's last diagnostics (``rejected_<reason>`` values)."""
    values = localizer_counters[1] if localizer_counters else {}
    rejected = {}
    for key, value in values.items():
        try:
            count = int(float(value))
        except ValueError:
            continue
        if key.startswith('rejected_') and count:
            rejected[key[len('rejected_'):]] = count
    return rejected


def _drain_realtime(received, published_at, frames):
    """Wait until every frame has a pose, or no new pose came for SETTLE_S."""
    deadline = time.monotonic() + MAX_DRAIN_S
    last_published = max(published_at.values()) if published_at else 0.0
    while time.monotonic() < deadline:
        last = received[-1][5] if received else 0.0
        if len({r[0] for r in received}) >= frames or \
                time.monotonic() - max(last, last_published) > SETTLE_S:
            return
        time.sleep(0.05)


def _frame_counters(values):
    """Read a node's frames received / processed / dropped from its diagnostics key-values."""
    counts = {}
    for key in ('received', 'processed', 'dropped'):
        try:
            counts[key] = int(values['frames_' + key])
        except (KeyError, ValueError):
            counts[key] = None
    return counts


def _subscriber_count(replayer):
    return min(p.get_subscription_count() for p in replayer.publishers.values())


def _dead(processes):
    return next((p for p in processes.processes if not p.alive()), None)


def _wait_for(predicate, timeout, processes):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        dead = _dead(processes)
        if dead is not None:
            tail = dead.log().strip().splitlines()[-1:] or ['(no output)']
            raise EvalError('node %s exited at start (rc %s): %s'
                            % (dead.name, dead.popen.returncode, tail[0]))
        time.sleep(0.1)
    return False


# ---------------------------------------------------------------- report
def report(bag_path, ground_truth, estimates, latencies, mode, paper_experiment=None,
           frames_received=None, live=None):
    summary, actual, localized = offline_eval.evaluate(ground_truth, estimates, latencies or None)
    summary.update({'bag': os.path.abspath(str(bag_path)), 'mode': mode})
    if live:
        summary.update(live)
    if frames_received is not None:
        # live: frames lost before the trackers (under load) are told apart from unsolved ones
        summary['frames_received'] = int(frames_received)
    lines = []
    if len(actual):
        extra = []
        if paper_experiment is not None:
            paper = evaluation.PAPER_TABLES[paper_experiment]['localized']
            if len(paper) == len(actual):
                extra = [('Paper localization', paper)]
        title = 'Localization at the waypoints of %s (%s)' % (
            os.path.basename(str(bag_path).rstrip('/')), mode)
        lines.append(evaluation.format_paper_table(actual, localized, title, extra_rows=extra))
        waypoint_error, waypoint_heading = evaluation.pose_errors(
            np.c_[localized[:, :2], np.radians(localized[:, 2])],
            np.c_[actual[:, :2], np.radians(actual[:, 2])])
        finite = np.isfinite(waypoint_error)
        if finite.any():
            summary['waypoint_position_error_mean_m'] = float(np.mean(waypoint_error[finite]))
            summary['waypoint_position_error_max_m'] = float(np.max(waypoint_error[finite]))
            summary['waypoint_heading_error_mean_deg'] = float(np.mean(waypoint_heading[finite]))
            summary['waypoint_heading_error_max_deg'] = float(np.max(waypoint_heading[finite]))
    else:
        lines.append('(no waypoint marks in this bag: evaluated over all %d frames)\n'
                     % len(ground_truth.frame_stamps))
    text = evaluation.format_summary(summary)
    if frames_received is not None:
        text += 'frames processed by every tracker: %d of %d replayed\n' % (
            frames_received, summary['frames'])
    if live:
        text += _live_text(live)
    lines.append(text)
    if summary.get('rejected'):
        lines.append('frames without a pose by reason: %s\n' % ', '.join(
            '%s %d' % item for item in sorted(summary['rejected'].items())))
    return summary, '\n'.join(lines)


def _live_text(live):
    """Format the nodes' own frame counters (and the lockstep record) as report lines."""
    lines = []
    if 'lockstep' in live:
        lines.append(live['lockstep'])
    for name, counts in live['nodes'].items():
        shown = ['%s %s' % (key, '?' if value is None else value) for key, value in counts.items()]
        lines.append('%s: frames %s' % (name, ', '.join(shown)))
    return ''.join(line + '\n' for line in lines)


def _check_output(path, overwrite):
    problem = output_problem(path, overwrite, '--overwrite')
    if problem:
        raise EvalError(problem)


def parse_args(argv):
    parser = argparse.ArgumentParser(prog=PROGRAM, description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('bag', help='bag folder (with metadata.yaml) or its .mcap file; or a '
                        'folder of bags: each evaluated, one table (omni_lab.fleet_eval)')
    parser.add_argument('--params',
                        help='whole-graph parameter file (node name -> ros__parameters)')
    parser.add_argument('--calibration', help='camera calibration YAML for every node')
    parser.add_argument('--json', help='write the summary here (JSON)')
    parser.add_argument('--plot', help='write the trajectory plot here (PNG)')
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument('--offline', action='store_true',
                      help='run the detector, trackers and solver objects in-process, without DDS')
    mode.add_argument('--geometry-only', action='store_true',
                      help="solve the simulator's exact beacon pixels (no detection or tracking)")
    parser.add_argument('--realtime', action='store_true',
                        help='live: replay on the recorded timing (x --rate) instead of lockstep, '
                        'and report the frames each node dropped')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='with --realtime: replay speed factor (default 1)')
    parser.add_argument('--paper-experiment', type=int, choices=(1, 2),
                        help="add the paper's published localization (Table 1 or 2) to the table")
    parser.add_argument('--overwrite', action='store_true',
                        help='replace existing --json / --plot files')
    parser.add_argument('--log-dir',
                        help='live mode: keep the node logs here (default: a new temp folder)')
    parser.add_argument('--namespace', metavar='NS',
                        help='live mode: run the graph in this namespace (e.g. /agv1, one robot '
                        'of a fleet sharing the DDS domain)')
    parser.add_argument('--jobs', type=int, default=1, metavar='N',
                        help='a folder of bags: evaluate N at once (each live graph in a '
                        'namespace of its own)')
    parser.add_argument('--markdown', metavar='FILE',
                        help='a folder of bags: write the table here (Markdown)')
    parser.add_argument('--quiet', action='store_true', help='no progress bars')
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error('--jobs must be at least 1')
    if not args.rate > 0:
        parser.error('--rate must be positive')
    if args.namespace is not None and not NAMESPACE.fullmatch(args.namespace):
        parser.error('--namespace must be an absolute ROS namespace such as /agv1, got %r'
                     % args.namespace)
    return args


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    from omni_common.bag_io import BagError
    from omni_common.params import ParameterError
    bags = fleet_eval.find_bags(args.bag) if os.path.isdir(args.bag) \
        and not fleet_eval.is_bag(args.bag) else []
    if bags:
        return main_folder(args, bags)  # a folder of bags (else: this one is not a bag)
    try:
        _check_output(args.json, args.overwrite)
        _check_output(args.plot, args.overwrite)
        params_file, overrides, values = graph_setup(args.params, args.calibration)
        _, positions = beacon_map_from_parameters(values.localizer)
        from omni_localizer.localizer_core import LocalizerCore
        LocalizerCore(values.localizer)   # fail early on a bad map or calibration file
        ground_truth = read_ground_truth(args.bag)
        latencies = frames_received = live = None
        if args.geometry_only:
            mode = 'geometry only'
            estimates = run_geometry_only(ground_truth, values.localizer)
        elif args.offline:
            mode = 'offline'
            estimates = run_offline(args.bag, values, progress=not args.quiet)
        else:
            mode = 'live graph, rate %g' % args.rate if args.realtime else 'live graph, lockstep'
            estimates, latencies, frames_received, live = run_live(
                args.bag, ground_truth, params_file, overrides, values, args.calibration,
                args.rate, progress=not args.quiet, log_dir=args.log_dir, realtime=args.realtime,
                namespace=args.namespace)
        summary, text = report(args.bag, ground_truth, estimates, latencies, mode,
                               args.paper_experiment, frames_received, live)
        print(text, end='', flush=True)
        if args.json:
            evaluation.write_json(args.json, summary, overwrite=True)
            print('summary: %s' % args.json)
        if args.plot:
            order = np.argsort(ground_truth.truth_stamps)
            evaluation.plot_trajectory(
                args.plot, ground_truth.truth[order], estimates.poses, positions,
                waypoints=ground_truth.waypoints if ground_truth.has_waypoints else None,
                title='%s (%s)' % (os.path.basename(str(args.bag).rstrip('/')), mode),
                truth_stamps=ground_truth.truth_stamps[order], estimate_stamps=estimates.stamps)
            print('plot: %s' % args.plot)
    except (EvalError, BagError, ParameterError, FileNotFoundError, ValueError) as exc:
        return _failed(exc)
    except KeyboardInterrupt:
        return _interrupted()
    return 0


def _failed(exc):
    print('%s: error: %s' % (PROGRAM, exc), file=sys.stderr, flush=True)
    return 1


def _interrupted():
    # a stop the user asked for, like every executable's: nodes stopped, exit 0
    print('%s: interrupted; nodes stopped, no results written' % PROGRAM, file=sys.stderr,
          flush=True)
    return 0


# the options every bag of a folder is evaluated with (omni_lab.fleet_eval)
PASSED_ON = (('params', '--params'), ('calibration', '--calibration'), ('rate', '--rate'))
PASSED_FLAGS = (('offline', '--offline'), ('geometry_only', '--geometry-only'),
                ('realtime', '--realtime'))


def main_folder(args, bags):
    """Evaluate ``bags``, found under the folder ``args.bag``; print and write the one table."""
    try:
        for path in (args.json, args.markdown):
            _check_output(path, args.overwrite)
        if args.plot or args.namespace or args.paper_experiment:
            raise EvalError('--plot, --namespace and --paper-experiment are per bag: not with a '
                            'folder of bags')
        passed = [item for key, flag in PASSED_ON if getattr(args, key) is not None
                  for item in (flag, str(getattr(args, key)))]
        passed += [flag for key, flag in PASSED_FLAGS if getattr(args, key)]
        rows, total = fleet_eval.evaluate_folder(
            args.bag, passed, jobs=args.jobs, offline=args.offline or args.geometry_only,
            progress=not args.quiet, bags=bags)
    except (EvalError, ValueError) as exc:
        return _failed(exc)
    except KeyboardInterrupt:
        return _interrupted()
    table = fleet_eval.markdown(rows, total)
    print(table, end='', flush=True)
    if args.json:
        evaluation.write_json(args.json, {'bags': rows, 'totals': total}, overwrite=True)
        print('summary: %s' % args.json)
    if args.markdown:
        with open(args.markdown, 'w') as f:
            f.write(table)
        print('table: %s' % args.markdown)
    return 1 if total['failed'] else 0


if __name__ == '__main__':
    raise SystemExit(main())
