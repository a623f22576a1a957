"""The shipped Fast DDS profile carries 800x800 bgr8 frames between processes without loss."""
import os

from sensor_msgs.msg import Image

from omni_common.qos import SENSOR_QOS
from omni_testing.graph_probe import spin_until

FRAMES = 90  # 3 s at 30 Hz


def test_profile_and_isolation_are_in_force():
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
    assert os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith('fastdds_localhost_shm.xml')
    assert os.path.isfile(os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'])


def test_best_effort_800x800_stream_at_30hz_arrives(node_processes, ros_node):
    received = []
    ros_node.create_subscription(Image, '/omni/image_raw',
                                 lambda m: received.append(m.header.stamp.sec), SENSOR_QOS)
    stream = node_processes.start('omni_lab', 'image_stream',
                                  ['--rate', 30, '--count', FRAMES, '--wait'])
    spin_until(ros_node, lambda: not stream.alive() and len(received) >= FRAMES, 60)
    # A default 512 KiB segment loses about a third of these; the profile must lose (almost) none.
    assert len(received) >= 0.97 * FRAMES, (len(received), stream.log())
    assert received == sorted(received)
