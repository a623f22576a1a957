"""
Issue 14.10: DDS stays on this machine, for a running graph of every executable kind.

One process of every executable that is a DDS participant (the perception graph with both
trackers, the rectifier, the simulated firmware and the base driver, pose fusion, the navigator,
the camera node on a folder of images, the debug view, the camera simulator, replay, record,
image_stream) talks: the replayed bag becomes /agv/pose, the driver's odometry, the camera's,
the debug view's, the simulator's and the stream's images and every node's diagnostics reach
the probe. Meanwhile

- every participant (and the probe in this process) binds UDP only on 127.0.0.1 or the
  discovery multicast group (``/proc/<pid>/net/udp{,6}``), so nothing can be sent to, or received
  from, another host;
- the transmit packet counters of every interface but loopback (``/proc/net/dev``) move by less
  than one packet per participant from before the first node starts until the graph has talked.
  A participant that leaked would send at least Fast DDS's five initial discovery announcements,
  then one every 3 s, on every interface it bound. Measured here with one participant for 4 s:
  0 packets out of eth0 with the profile, 7 with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, 11
  with neither. Other programs on a shared machine (a package download) send packets too: when
  the counters moved, the graph keeps running and windows of two announcement periods are
  watched; a leaking graph sends at least two packets per participant in every such window, so
  the check passes only on a window with less than one per participant.

The executables not started here either hold no DDS participant or drive a graph of these same
executables from a probe like this test's (``DRIVERS``); a new executable fails
``test_every_executable_is_covered`` until it is sorted into one of the lists.
"""
import os

import cv2
import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Image

from omni_common.bag_io import BagReader
from omni_common.qos import RELIABLE_QOS, SENSOR_QOS
from omni_lab.perception_graph import start_perception_graph
from omni_testing.graph_probe import node_names, spin_for, spin_until
from omni_testing.processes import wait_until
from omni_testing.sockets import outside_loopback, udp_sockets
from test_workspace import PACKAGES, console_scripts

BAG = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'bags',
                   'stress_occlusion_short')
# started by the test below (the perception graph: detector, trackers a and b, localizer)
PARTICIPANTS = {'beacon_detector', 'beacon_tracker', 'localizer', 'rectifier', 'firmware_sim',
                'base_driver', 'pose_fusion', 'navigator', 'camera_sim', 'replay', 'record',
                'image_stream', 'perception_graph', 'camera', 'debug_view'}
# start the executables above as separate processes plus an rclpy probe in their own process
DRIVERS = {'bag_eval', 'demo', 'closed_loop', 'throughput_bench'}
NO_DDS = {'calibrate', 'calibrate_mounting', 'generate_bags', 'parameter_docs',
          'bench_calibration', 'compare_trackers', 'evaluate_tracking'}
ANNOUNCEMENT_PERIOD = 3.0    # s, Fast DDS's participant announcement period (default)
WINDOWS = 6                  # quiet windows tried when other programs' traffic moved the counters


def transmitted_packets():
    """``{interface: packets sent}`` of every interface but loopback, from /proc/net/dev."""
    with open('/proc/net/dev') as f:
        rows = f.read().splitlines()[2:]
    counters = {}
    for row in rows:
        name, _, fields = row.partition(':')
        if name.strip() != 'lo':
            counters[name.strip()] = int(fields.split()[9])
    return counters


def packets_sent_since(before):
    return sum(packets - before.get(name, 0) for name, packets in transmitted_packets().items())


def test_every_executable_is_covered():
    scripts = {script for package in PACKAGES for script in console_scripts(package)}
    assert scripts, 'workspace not built'
    assert scripts == PARTICIPANTS | DRIVERS | NO_DDS, (
        'sort into PARTICIPANTS / DRIVERS / NO_DDS: %s' % sorted(
            scripts ^ (PARTICIPANTS | DRIVERS | NO_DDS)))


class TalkProbe:
    """What the graph says to the probe: poses, odometry, images and diagnostics names."""

    def __init__(self, node):
        self.counts = {'pose': 0, 'odom': 0, 'camera_sim': 0, 'image_stream': 0, 'camera': 0,
                       'debug_view': 0}
        self.diagnostics = set()

        def count(key):
            return lambda msg: self.counts.__setitem__(key, self.counts[key] + 1)
        node.create_subscription(PoseWithCovarianceStamped, '/agv/pose', count('pose'),
                                 RELIABLE_QOS)
        node.create_subscription(Odometry, '/odom', count('odom'), RELIABLE_QOS)
        node.create_subscription(Image, '/dds_check/camera_sim', count('camera_sim'), SENSOR_QOS)
        node.create_subscription(Image, '/dds_check_camera/omni/image_raw', count('camera'),
                                 SENSOR_QOS)
        node.create_subscription(Image, '/omni/image_debug', count('debug_view'), SENSOR_QOS)
        node.create_subscription(Image, '/dds_check/image_stream', count('image_stream'),
                                 SENSOR_QOS)
        node.create_subscription(DiagnosticArray, '/diagnostics', lambda msg: self.diagnostics
                                 .update(status.name for status in msg.status), RELIABLE_QOS)

    def talked(self):
        return all(n >= 3 for n in self.counts.values()) and {
            'beacon_detector', 'beacon_tracker_a', 'beacon_tracker_b', 'localizer', 'rectifier',
            'base_driver', 'pose_fusion', 'navigator', 'camera_sim'} <= self.diagnostics


def test_a_talking_graph_binds_only_loopback_and_sends_nothing_out(node_processes, ros_node,
                                                                   tmp_path):
    before = transmitted_packets()
    probe = TalkProbe(ros_node)
    started = dict(start_perception_graph(node_processes))
    link = str(tmp_path / 'ttyAGV')
    started['firmware_sim'] = node_processes.start('agv_base_driver', 'firmware_sim',
                                                   args=['--link', link])
    assert wait_until(lambda: os.path.exists(link) or not started['firmware_sim'].alive(), 60), \
        started['firmware_sim'].log()
    started['base_driver'] = node_processes.start('agv_base_driver', 'base_driver',
                                                  params={'port': link})
    started['navigator'] = node_processes.start(
        'omni_navigation', 'navigator',
        params={'initial_mode': 'remote', 'taught_path_file': str(tmp_path / 'taught.yaml')})
    started['pose_fusion'] = node_processes.start('omni_navigation', 'pose_fusion')
    started['rectifier'] = node_processes.start('omni_calib', 'rectifier')
    started['debug_view'] = node_processes.start('omni_tracker', 'debug_view',
                                                 params={'rate': 5.0})
    # the camera node on a folder of images, in a namespace of its own (its images are not the
    # replayed ones the perception graph localizes)
    frames = tmp_path / 'frames'
    frames.mkdir()
    for index in range(3):
        cv2.imwrite(str(frames / ('%d.png' % index)), np.full((32, 32, 3), 50 * index, np.uint8))
    started['camera'] = node_processes.start(
        'omni_calib', 'camera', params={'source': str(frames), 'fps': 5.0},
        ros_args=['-r', '__ns:=/dds_check_camera'])
    started['camera_sim'] = node_processes.start(
        'omni_sim', 'camera_sim', params={'rate': 2.0, 'image_topic': '/dds_check/camera_sim'})
    started['image_stream'] = node_processes.start(
        'omni_lab', 'image_stream', ['--rate', '5', '--count', '100000', '--width', '64',
                                     '--height', '64', '--topic', '/dds_check/image_stream'])
    started['record'] = node_processes.start('omni_bringup', 'record',
                                             [str(tmp_path / 'poses'), '--topics', '/agv/pose',
                                              '--quiet'])
    # the one-process perception graph too, in a namespace of its own (no second /localizer)
    started['perception_graph'] = node_processes.start(
        'omni_bringup', 'perception_graph', ros_args=['-r', '__ns:=/dds_check_single'])
    started['replay'] = node_processes.start('omni_bringup', 'replay',
                                             [BAG, '--loop', '--quiet',
                                              '--topics', '/omni/image_raw'])
    # discovery across processes works, and data flows from every node to another process
    assert spin_until(ros_node, probe.talked, 180), (probe.counts, probe.diagnostics,
                                                     node_processes.dump_logs())
    # the one-process graph, started last, may still be starting its nodes: wait for them
    expected = {'/omni_replay', '/omni_record', '/image_stream', '/dds_check_single/localizer'}
    assert spin_until(ros_node, lambda: expected <= node_names(ros_node), 120), \
        (sorted(node_names(ros_node)), node_processes.dump_logs())
    sockets = {name: udp_sockets(proc.pid) for name, proc in started.items()}
    sockets['test process'] = udp_sockets(os.getpid())
    assert all(sockets.values()), sockets  # every participant has its sockets: not vacuous
    leaks = {name: outside_loopback(found) for name, found in sockets.items()}
    assert not any(leaks.values()), leaks
    assert all(proc.alive() for proc in started.values()), node_processes.dump_logs()
    # every participant leaking would send more than one packet each in any window
    allowance = len(sockets)
    windows = [packets_sent_since(before)]
    while windows[-1] >= allowance and len(windows) <= WINDOWS:
        start = transmitted_packets()
        spin_for(ros_node, 2 * ANNOUNCEMENT_PERIOD + 0.5)
        windows.append(packets_sent_since(start))
    assert windows[-1] < allowance, ('packets sent out per window', windows, allowance)
    node_processes.stop_all()
    with BagReader(tmp_path / 'poses') as bag:    # record heard the localizer too
        assert bag.topics['/agv/pose'].count >= 1
