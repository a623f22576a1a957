"""
image_stream: publish synthetic 800x800 bgr8 frames best-effort at a fixed rate (DDS checks).

    image_stream [--rate HZ] [--count N] [--width W] [--height H] [--topic T] [--wait]

SIGINT or SIGTERM ends the stream: exit code 0, no traceback.
"""
import argparse
import signal
import sys
import time

import numpy as np
import rclpy


def main(argv=None):
    parser = argparse.ArgumentParser(prog='image_stream')
    parser.add_argument('--rate', type=float, default=30.0)
    parser.add_argument('--count', type=int, default=90)
    parser.add_argument('--width', type=int, default=800)
    parser.add_argument('--height', type=int, default=800)
    parser.add_argument('--topic', default='omni/image_raw')
    parser.add_argument('--wait', action='store_true', help='wait for a subscriber first')
    options = parser.parse_args(sys.argv[1:] if argv is None else argv)
    from omni_common.image_codec import bgr_to_image
    from omni_common.qos import SENSOR_QOS
    from rclpy.signals import SignalHandlerOptions
    # rclpy's handlers would invalidate the context under a publish (a traceback, exit 1)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, lambda *_: stop.append(True))
    node = rclpy.create_node('image_stream')
    publisher = node.create_publisher(__import__('sensor_msgs.msg', fromlist=['Image']).Image,
                                      options.topic, SENSOR_QOS)
    if options.wait:
        while publisher.get_subscription_count() == 0 and not stop:
            time.sleep(0.05)
        time.sleep(0.5)
    frame = np.random.default_rng(0).integers(0, 256, (options.height, options.width, 3), np.uint8)
    start = time.monotonic()
    for i in range(options.count):
        if stop:
            break
        msg = bgr_to_image(frame, frame_id='omni_camera_optical_frame')
        msg.header.stamp.sec = i
        publisher.publish(msg)
        delay = start + (i + 1) / options.rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    if not stop:
        time.sleep(0.5)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
