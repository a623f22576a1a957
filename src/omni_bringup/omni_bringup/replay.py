"""
replay: publish a rosbag2 MCAP bag into the live graph (this machine has no `ros2 bag play`).

    ros2 run omni_bringup replay BAG [--rate R] [--loop [N]] [--topics T ...]
                                     [--remap FROM:=TO ...] [--clock] [--wait-for-subscribers [N]]
                                     [--lockstep [--lockstep-beacons NAME ...]] [--quiet]

``--lockstep`` ignores the recorded timing: each image goes out when every tracker, the detector
and the localizer have reported on the previous one (omni_common.lockstep), so the same bag gives
the same poses on a busy machine; frames that time out are counted and reported on stderr.
"""
import argparse
import signal
import sys
import threading

from omni_bringup.cli import fail, init_node, shutdown, split_ros_args

PROGRAM = 'replay'


def parse_args(argv):
    parser = argparse.ArgumentParser(prog=PROGRAM, description=(
        'Publish a rosbag2 MCAP bag as its recorded CDR bytes with the recorded timing and QoS.'))
    parser.add_argument('bag', help='bag folder (with metadata.yaml) or its .mcap file')
    parser.add_argument('--rate', type=float, default=1.0, help='time scale (2 = twice as fast)')
    parser.add_argument('--loop', type=int, nargs='?', const=0, default=None, metavar='N',
                        help='start again at the end: N passes in all, or until stopped')
    parser.add_argument('--topics', nargs='+', default=[], metavar='TOPIC',
                        help='only these topics (default: all)')
    parser.add_argument('--remap', nargs='+', default=[], metavar='FROM:=TO',
                        help='publish a recorded topic under another name')
    parser.add_argument('--clock', action='store_true',
                        help='publish /clock from the bag time (for nodes with use_sim_time)')
    parser.add_argument('--wait-for-subscribers', type=int, nargs='?', const=1, default=0,
                        metavar='N', help='deterministic start: wait until every topic has N '
                        'subscribers (default 1 when given)')
    parser.add_argument('--wait-timeout', type=float, default=30.0,
                        help='seconds to wait for subscribers before starting anyway')
    parser.add_argument('--start-offset', type=float, default=0.0,
                        help='skip the first seconds of the bag')
    parser.add_argument('--lockstep', action='store_true',
                        help='send each image only when the graph has finished the previous one')
    parser.add_argument('--lockstep-beacons', nargs='+', default=[], metavar='NAME',
                        help='trackers to wait on (default: every tracker status topic found)')
    parser.add_argument('--lockstep-timeout', type=float, default=10.0, metavar='S',
                        help='seconds one frame may take before it is counted as timed out')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    options = parser.parse_args(argv)
    if options.loop is not None and options.loop < 0:
        parser.error('--loop N needs N >= 1')
    if not options.lockstep_timeout > 0:
        parser.error('--lockstep-timeout must be positive')
    return options


def parse_remaps(pairs):
    remap = {}
    for pair in pairs:
        source, separator, target = pair.partition(':=')
        if not separator or not source.startswith('/') or not target.startswith('/'):
            raise ValueError("remap '%s' is not of the form /from:=/to" % pair)
        remap[source] = target
    return remap


def main(argv=None):
    argv, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    options = parse_args(argv)
    from omni_common.bag_io import BagError
    from omni_common.executor import spin_in_background
    from omni_common.replayer import Replayer, ReplayOptions
    try:
        remap = parse_remaps(options.remap)
    except ValueError as exc:
        return fail(PROGRAM, str(exc), 2)
    node = None
    spinner = None
    stop = threading.Event()
    try:
        node = init_node('omni_replay', ros_args)
        replayer = Replayer(node, options.bag, ReplayOptions(
            rate=options.rate, loop=options.loop is not None, passes=options.loop or 0,
            topics=tuple(options.topics), remap=remap,
            publish_clock=options.clock, wait_for_subscribers=options.wait_for_subscribers,
            wait_timeout=options.wait_timeout, start_offset=options.start_offset,
            lockstep=options.lockstep, lockstep_trackers=tuple(options.lockstep_beacons),
            lockstep_timeout=options.lockstep_timeout))
        playing = threading.Event()

        def on_stop_signal(*_):
            # SIGINT and SIGTERM both end the replay between two messages: rclpy's own SIGINT
            # handler shut the context down under a publish, which then raised its error
            # instead of KeyboardInterrupt (exit 1, seen under load). Before playing, stop now.
            stop.set()
            if not playing.is_set():
                raise KeyboardInterrupt
        signal.signal(signal.SIGTERM, on_stop_signal)
        signal.signal(signal.SIGINT, on_stop_signal)
        if options.lockstep:
            spinner = spin_in_background(node, stop)
        replayer.wait_for_subscribers()
        from tqdm import tqdm
        passes = 1 if options.loop is None else options.loop
        total = passes * sum(replayer.reader.topics[t].count for t in replayer.topics) or None
        with tqdm(total=total, unit='msg', desc='replay', disable=options.quiet,
                  file=sys.stderr) as bar:
            playing.set()
            replayer.play(progress=bar.update, should_stop=stop.is_set)
        replayer.close()
        if replayer.gate is not None:
            print('%s: %s' % (PROGRAM, replayer.gate.summary()), file=sys.stderr, flush=True)
        return 0
    except BagError as exc:
        return fail(PROGRAM, str(exc))
    except KeyboardInterrupt:
        return 0
    finally:
        stop.set()
        if spinner is not None:
            spinner.join(2.0)
        shutdown(node)


if __name__ == '__main__':
    sys.exit(main())
