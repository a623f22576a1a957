"""
record: write live topics into a rosbag2 MCAP bag (this machine has no `ros2 bag record`).

    ros2 run omni_bringup record OUT (--topics T ... | --all) [--duration S] [--max-messages N]
                                     [--overwrite] [--quiet]
Stops on Ctrl-C / SIGTERM, after --duration seconds or --max-messages messages; on a signal it
first writes every message already received (drained from the subscriptions' queues), and it
always closes the bag properly (metadata.yaml version 9). An existing OUT is never replaced
unless --overwrite is given, and then only if it is a bag: only that bag's files are removed.
"""
import argparse
import signal
import sys
import time

import rclpy

from omni_bringup.cli import fail, init_node, shutdown, split_ros_args

PROGRAM = 'record'


def parse_args(argv):
    parser = argparse.ArgumentParser(prog=PROGRAM, description=(
        'Record topics as raw CDR bytes into a rosbag2 MCAP bag with the publishers\' QoS.'))
    parser.add_argument('out', help='bag folder to create')
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument('--topics', nargs='+', default=[], metavar='TOPIC')
    group.add_argument('--all', action='store_true', help='every topic that appears')
    parser.add_argument('--duration', type=float, default=0.0, help='stop after S seconds')
    parser.add_argument('--max-messages', type=int, default=0, help='stop after N messages')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace OUT if it is an existing bag')
    parser.add_argument('--quiet', action='store_true', help='no progress display')
    return parser.parse_args(argv)


def drain(node, recorder, idle_spins=3):
    """Write what the subscriptions already hold: spin without waiting until nothing comes."""
    idle = 0
    while idle < idle_spins:
        before = recorder.total
        rclpy.spin_once(node, timeout_sec=0.0)
        idle = idle + 1 if recorder.total == before else 0


def main(argv=None):
    argv, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    options = parse_args(argv)
    from omni_common.bag_io import BagError
    from omni_common.recorder import Recorder
    node = None
    recorder = None
    stopping = []
    try:
        node = init_node('omni_record', ros_args)
        recorder = Recorder(node, options.out, topics=options.topics, record_all=options.all,
                            overwrite=options.overwrite)
        signal.signal(signal.SIGTERM, lambda *_: stopping.append('SIGTERM'))
        signal.signal(signal.SIGINT, lambda *_: stopping.append('SIGINT'))
        from tqdm import tqdm
        bar = tqdm(unit='msg', desc='record', disable=options.quiet, file=sys.stderr)
        recorder.on_message = lambda topic: bar.update(1)
        deadline = time.monotonic() + options.duration if options.duration > 0 else None
        while not stopping:
            rclpy.spin_once(node, timeout_sec=0.05)
            if deadline is not None and time.monotonic() >= deadline:
                break
            if options.max_messages and recorder.total >= options.max_messages:
                break
        if stopping:
            drain(node, recorder)
        bar.close()
        recorder.close()
        total, recorder = recorder.total, None
        if not options.quiet:
            print('record: wrote %d messages to %s' % (total, options.out), file=sys.stderr)
        return 0
    except BagError as exc:
        return fail(PROGRAM, str(exc))
    finally:
        if recorder is not None:
            recorder.close()
        shutdown(node)


if __name__ == '__main__':
    sys.exit(main())
