"""
throughput_bench: how fast the live perception graph keeps up (issue 13, benchmarks).

    ros2 run omni_lab throughput_bench [BAG] [--rates 10 30 60] [--loads idle hog]
        [--graphs multi single] [--single-rates 120] [--json FILE]

Starts the detector, both trackers and the localizer as separate processes (``multi``) or in
one ``perception_graph`` process (``single``), then replays the bag's images: once in lockstep
(one frame in flight: the frames/s the graph sustains with no frame dropped, by construction)
and at each rate on real time (after an unmeasured lockstep pass: a running graph is
measured, not its start). For every run it reports the frames each node received and
dropped (their own diagnostics counters), the CPU each node spent per replayed frame (utime +
stime from /proc/<pid>/stat over the replay; in the single process a node's share is the thread
time of its callbacks, its diagnostics' ``callback_cpu_ms``, and "all" is the whole process),
the load average, and the latency from publishing an image to receiving its /agv/pose (mean,
p95). ``hog`` runs the same with a busy loop taking one core. The tables go to stdout as
Markdown (the README's "Throughput" section), with the SHA-256 of each lockstep run's /agv/pose
messages (sorted), which must depend neither on the load nor on the graph's processes.
"""
import argparse
import hashlib
import os
import subprocess
import sys
import threading
import time

import numpy as np

PROGRAM = 'throughput_bench'
BAG_RATE_HZ = 10.0          # the simulator bags' frame rate
DRAIN_QUIET_S = 2.0         # real time: the run is over when no outcome came for this long
MAX_DRAIN_S = 30.0
NODES = ('beacon_detector', 'beacon_tracker_a', 'beacon_tracker_b', 'localizer')


def cpu_seconds(pid):
    """CPU time (user + system, s) the process ``pid`` has used so far, from /proc."""
    with open('/proc/%d/stat' % pid) as f:
        fields = f.read().rsplit(')', 1)[1].split()
    # after the command: state is field 3, utime 14 and stime 15 (1-based, man 5 proc)
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def cpu_hog():
    """Start a busy loop that takes one core (the caller kills it)."""
    return subprocess.Popen([sys.executable, '-c', 'while True: pass'])


GRAPHS = ('multi', 'single')


class GraphBench:
    """One perception graph (a process per node, or one), watched from a node in this process."""

    def __init__(self, log_dir, graph='multi', threads=None):
        """Start the nodes and the watching node; ``close()`` stops them."""
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from omni_common.executor import spin_in_background
        from omni_common.frame_status import POSE_STATUS_TOPIC
        from omni_common.qos import RELIABLE_QOS
        from omni_common.stamps import stamp_to_ns
        from omni_lab.perception_graph import start_perception_graph
        from omni_testing.processes import NodeProcesses
        self.processes = NodeProcesses(log_dir)
        self.single = graph == 'single'
        self.nodes = start_perception_graph(
            self.processes, single_process=self.single,
            args=['--threads', str(threads)] if self.single and threads else ())
        self.pids = sorted({process.pid for process in self.nodes.values()})
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('throughput_bench', context=self.context)
        self.pose_times = {}       # stamp ns -> monotonic arrival of its pose
        self.pose_bytes = []       # every /agv/pose as CDR bytes (lockstep runs are compared)
        self.outcome_time = [0.0]
        self.counters = {}         # node -> (monotonic arrival, key-values)

        def on_pose(msg):
            self.pose_times.setdefault(stamp_to_ns(msg.header.stamp), time.monotonic())

        def on_outcome(_):
            self.outcome_time[0] = time.monotonic()

        def on_diagnostics(msg):
            for status in msg.status:
                if status.name in self.nodes:
                    self.counters[status.name] = (time.monotonic(),
                                                  {kv.key: kv.value for kv in status.values})
        self.watched = [
            self.node.create_subscription(PoseWithCovarianceStamped, 'agv/pose', on_pose,
                                          RELIABLE_QOS),
            self.node.create_subscription(PoseWithCovarianceStamped, 'agv/pose',
                                          lambda data: self.pose_bytes.append(bytes(data)),
                                          RELIABLE_QOS, raw=True),
            self.node.create_subscription(DiagnosticArray, POSE_STATUS_TOPIC, on_outcome,
                                          RELIABLE_QOS)]
        self.node.create_subscription(DiagnosticArray, 'diagnostics', on_diagnostics,
                                      RELIABLE_QOS)
        self.stop = threading.Event()
        self.spinner = spin_in_background(self.node, self.stop, context=self.context)

    def counts(self, after):
        """Each node's frame counters from its first diagnostics message after ``after``."""
        deadline = time.monotonic() + MAX_DRAIN_S
        while time.monotonic() < deadline and not all(
                self.counters.get(n, (0.0,))[0] > after for n in self.nodes):
            time.sleep(0.05)
        result = {}
        for name in self.nodes:
            values = self.counters.get(name, (0.0, {}))[1]
            result[name] = {key: int(values.get('frames_' + key, -1))
                            for key in ('received', 'processed', 'dropped')}
            result[name]['callback_cpu_ms'] = float(values.get('callback_cpu_ms', 0.0))
        return result

    def _replayer(self, bag, rate_hz):
        from omni_common.replayer import IMAGE_TOPIC, ReplayOptions, Replayer
        lockstep = rate_hz is None
        return Replayer(self.node, bag, ReplayOptions(
            rate=1.0 if lockstep else rate_hz / BAG_RATE_HZ, topics=(IMAGE_TOPIC,),
            # the single process takes the images with one subscription for all its nodes
            wait_for_subscribers=1 if self.single else 3, wait_timeout=120.0,
            lockstep=lockstep,
            lockstep_trackers=('a', 'b')))

    def _drain(self, expected, since):
        """Wait for ``expected`` poses, or until no outcome came for DRAIN_QUIET_S."""
        deadline = time.monotonic() + MAX_DRAIN_S
        while time.monotonic() < deadline and len(self.pose_times) < expected and \
                time.monotonic() - max(self.outcome_time[0], since) < DRAIN_QUIET_S:
            time.sleep(0.05)

    def warm_up(self, bag):
        """
        Play the bag once in lockstep, unmeasured, before the measured run.

        The benchmark measures a running graph, not its start: every edge discovered and every
        code path run once (a graph a few frames old under load dropped a short bag's every
        frame before its first pose in real time). It also once covered a fresh multi-process
        graph losing a tracker's first track to a localizer subscription not yet matched (that
        frame timed out in lockstep and the poses differed); the per-frame topics now keep a
        history for such a subscription (omni_common.qos). The measured pass then starts the
        bag again, which every node takes as a restart.
        """
        replayer = self._replayer(bag, None)
        replayer.wait_for_subscribers()
        replayer.play()
        replayer.close()
        self._drain(replayer.published, time.monotonic())
        for publisher in replayer.publishers.values():
            self.node.destroy_publisher(publisher)

    def run(self, bag, stamps, rate_hz=None):
        """Replay ``bag`` once (lockstep when ``rate_hz`` is None); the run's figures."""
        lockstep = rate_hz is None
        deadline = time.monotonic() + 120.0
        while not all(s.get_publisher_count() >= 1 for s in self.watched):
            if time.monotonic() > deadline:
                raise RuntimeError('the graph did not come up (logs in %s)'
                                   % self.processes.log_dir)
            time.sleep(0.05)
        self.warm_up(bag)
        replayer = self._replayer(bag, rate_hz)
        replayer.wait_for_subscribers()
        before_counts = self.counts(time.monotonic())
        self.pose_times.clear()
        self.pose_bytes.clear()
        published_at = {}
        cpu_before = {pid: cpu_seconds(pid) for pid in self.pids}

        def on_published(_):
            published_at[stamps[len(published_at)]] = time.monotonic()
        start = time.monotonic()
        replayer.play(progress=on_published)
        wall = time.monotonic() - start
        replayer.close()
        self._drain(len(published_at), start + wall)
        cpu = {pid: cpu_seconds(pid) - cpu_before[pid] for pid in self.pids}
        after_counts = self.counts(time.monotonic())
        frames = len(published_at)
        latencies = np.array([arrival - published_at[stamp]
                              for stamp, arrival in self.pose_times.items()
                              if stamp in published_at])
        nodes = {}
        for name, process in self.nodes.items():
            delta = {key: after_counts[name][key] - max(before_counts[name][key], 0)
                     for key in after_counts[name]}
            node_cpu_ms = delta.pop('callback_cpu_ms') if self.single \
                else 1000.0 * cpu[process.pid]
            delta['cpu_ms_per_frame'] = node_cpu_ms / max(frames, 1)
            nodes[name] = delta
        digest = hashlib.sha256(b''.join(sorted(self.pose_bytes))).hexdigest()
        return {'graph': 'single' if self.single else 'multi',
                'mode': 'lockstep' if lockstep else '%g Hz' % rate_hz, 'frames': frames,
                'cpu_ms_per_frame_all': 1000.0 * sum(cpu.values()) / max(frames, 1),
                'load_average': os.getloadavg(),
                'poses_sha256': digest,
                'wall_s': wall, 'frames_per_s': frames / wall if wall > 0 else 0.0,
                'poses': len(latencies), 'nodes': nodes,
                # where the frames without a pose are: the run's start, or all along
                'frames_without_pose': [index for index, stamp in enumerate(stamps)
                                        if stamp in published_at
                                        and stamp not in self.pose_times],
                'lockstep_timeouts': len(replayer.gate.timeouts) if lockstep else None,
                'latency_mean_ms': 1000.0 * float(latencies.mean()) if len(latencies) else None,
                'latency_p95_ms': (1000.0 * float(np.percentile(latencies, 95))
                                   if len(latencies) else None)}

    def close(self):
        """Stop the watching node and the graph."""
        self.stop.set()
        self.spinner.join(2.0)
        self.node.destroy_node()
        self.context.try_shutdown()
        self.processes.stop_all()


def measure(bag, rates=(10.0, 30.0, 60.0), loads=('idle', 'hog'), log_dir=None,
            progress=print, graphs=('multi',), single_rates=(), threads=None):
    """
    Every run (lockstep, then each rate) under each load and graph, one fresh graph per run.

    ``single_rates``: rates run by the single-process graph only, after ``rates``.
    """
    import tempfile

    from omni_lab.bag_truth import read_ground_truth
    stamps = [int(s) for s in read_ground_truth(bag).frame_stamps]
    log_dir = log_dir or tempfile.mkdtemp(prefix='throughput-')
    results = []
    runs = [(kind, load, rate) for kind in graphs for load in loads
            for rate in (None,) + tuple(rates) + (tuple(single_rates) if kind == 'single'
                                                  else ())]
    for kind, load, rate in runs:
        hog = cpu_hog() if load == 'hog' else None
        run_dir = os.path.join(log_dir, '%s-%s-%s' % (kind, load, rate or 'lockstep'))
        os.makedirs(run_dir, exist_ok=True)
        graph = GraphBench(run_dir, kind, threads)
        try:
            result = graph.run(bag, stamps, rate)
        finally:
            graph.close()
            if hog is not None:
                hog.kill()
                hog.wait()
        result['load'] = load
        results.append(result)
        progress('%s graph, %s, %s: %d frames, %d poses, load average %.1f'
                 % (kind, load, result['mode'], result['frames'], result['poses'],
                    result['load_average'][0]))
    return results


def _ms(value):
    return '–' if value is None else '%.1f' % value


def markdown_tables(results):
    """Format the runs as two Markdown tables: frames and latency; CPU per frame per node."""
    lines = ['| graph | load | replay | frames/s | frames kept by the detector / trackers / '
             'localizer | poses | latency mean / p95 (ms) | load average |',
             '|---|---|---|---|---|---|---|---|']
    for r in results:
        kept = ' / '.join('%d' % r['nodes'][n]['received'] for n in NODES if n in r['nodes'])
        if r['lockstep_timeouts'] is not None:
            kept += ' (%d timed out)' % r['lockstep_timeouts']
        lines.append('| %s | %s | %s | %.1f | %s of %d | %d | %s / %s | %.1f |' % (
            r['graph'], r['load'], r['mode'], r['frames_per_s'], kept, r['frames'], r['poses'],
            _ms(r['latency_mean_ms']), _ms(r['latency_p95_ms']), r['load_average'][0]))
    lines += ['', '| graph | load | replay | CPU ms per frame: detector | tracker a | tracker b | '
              'localizer | all |', '|---|---|---|---|---|---|---|---|']
    for r in results:
        cpu = [r['nodes'][n]['cpu_ms_per_frame'] for n in NODES if n in r['nodes']]
        lines.append('| %s | %s | %s | %s | %s |' % (
            r['graph'], r['load'], r['mode'], ' | '.join(_ms(c) for c in cpu),
            _ms(r['cpu_ms_per_frame_all'])))
    lines.append('')
    lines += ['lockstep %s graph, %s: /agv/pose sha256 %s'
              % (r['graph'], r['load'], r['poses_sha256'])
              for r in results if r['mode'] == 'lockstep']
    return '\n'.join(lines) + '\n'


def parse_args(argv):
    """Command line of throughput_bench."""
    parser = argparse.ArgumentParser(prog=PROGRAM, description=__doc__.split('\n\n')[0])
    parser.add_argument('bag', nargs='?', help='image bag (default: the cached experiment 1)')
    parser.add_argument('--rates', nargs='*', type=float, default=[10.0, 30.0, 60.0],
                        metavar='HZ', help='real-time replay rates (none: lockstep only)')
    parser.add_argument('--loads', nargs='+', choices=('idle', 'hog'), default=['idle', 'hog'])
    parser.add_argument('--graphs', nargs='+', choices=GRAPHS, default=['multi', 'single'],
                        help='a process per node (multi), or one perception_graph (single)')
    parser.add_argument('--single-rates', nargs='*', type=float, default=[120.0], metavar='HZ',
                        help='further rates for the single-process graph only')
    parser.add_argument('--threads', type=int, help='the single process on one shared '
                        'MultiThreadedExecutor of N workers (default: an executor per node)')
    parser.add_argument('--json', help='write the runs here (JSON)')
    parser.add_argument('--log-dir', help='keep the node logs here')
    args = parser.parse_args(argv)
    if any(not rate > 0 for rate in args.rates + args.single_rates):
        parser.error('rates must be positive')
    return args


def main(argv=None):
    """Run the benchmark and print its tables."""
    args = parse_args(sys.argv[1:] if argv is None else argv)
    from omni_common.bag_io import BagError
    try:
        bag = args.bag
        if bag is None:
            from omni_sim.bag_library import ensure_bag
            bag = ensure_bag('experiment1')
        results = measure(bag, args.rates, args.loads, args.log_dir, graphs=args.graphs,
                          single_rates=args.single_rates, threads=args.threads)
    except (BagError, FileNotFoundError, RuntimeError) as exc:
        print('%s: error: %s' % (PROGRAM, exc), file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        # a stop the user asked for, like every executable's: nodes stopped, exit 0
        print('%s: interrupted; nodes stopped' % PROGRAM, file=sys.stderr, flush=True)
        return 0
    print(markdown_tables(results), end='')
    if args.json:
        import json
        with open(args.json, 'w') as f:
            json.dump(results, f, indent=2)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
