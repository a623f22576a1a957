"""
camera node: a V4L2 camera (or a video file, or a folder of images) -> omni/image_raw.

    ros2 run omni_calib camera --ros-args -p source:=/dev/video0 -p fourcc:=MJPG \
        -p calibration_file:=lens.yaml

Publishes ``omni/image_raw`` (bgr8) and, with ``publish_camera_info``, ``omni/camera_info``
(the calibration's equidistant approximation, as the rectifier publishes it). Always the newest
frame: a grab thread (omni_calib.camera_source) drains the driver at the device's rate, and the
node publishes each new frame (``publish_rate`` 0) or the newest one at ``publish_rate``, never
one that waited in the driver's queue. A frame's stamp is its capture time minus
``time_offset`` (the exposure-to-buffer delay of the camera, if known). A device that fails or is
unplugged is opened again every ``reconnect_period`` s; the node keeps running meanwhile.
``diagnostics`` carries the source, the measured rate, the frames grabbed, published and dropped
(replaced by a newer one before they went out), read failures and reconnects, and warns when
the frames' size differs from the calibration's (the detector and trackers drop such frames).
A video file or an image folder is delivered at ``fps`` (the file's own rate when 0) and loops
with ``loop``: how the tests drive the graph from recorded frames.
"""
import time

from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image

from omni_calib.camera_params import (CAMERA_PARAMETERS, camera_model_from_parameters,
                                      OPTICAL_FRAME)
from omni_calib.camera_source import (FrameGrabber, open_source, SOURCE_PARAMETERS,
                                      SourceConfig, SourceError)
from omni_calib.rectify import camera_info_fields
from omni_common.diagnostics import DiagnosticsReporter, ERROR, OK, WARN
from omni_common.frames import FRAME_PREFIX_PARAMETER, robot_frame
from omni_common.image_codec import bgr_to_image, camera_info_message
from omni_common.params import config_from, declare_parameters, ParameterError, ParamSpec
from omni_common.qos import SENSOR_QOS
from omni_common.stamps import ns_to_stamp

HEALTH_PERIOD_S = 1.0

PARAMS = CAMERA_PARAMETERS + SOURCE_PARAMETERS + [
    ParamSpec('publish_rate', 0.0, 'publish the newest frame at this rate (Hz); 0: every frame '
              'the source delivers', 0.0, 1000.0),
    ParamSpec('time_offset', 0.0, 'subtracted from the capture time for the stamp: the delay '
              'from exposure to the frame reaching the driver (s)', -1.0, 1.0),
    ParamSpec('frame_id', OPTICAL_FRAME, 'frame_id of the images and camera info (after '
              'frame_prefix)'),
    FRAME_PREFIX_PARAMETER,
    ParamSpec('reconnect_period', 1.0, 'how often a failed device is opened again (s)',
              0.05, 60.0),
    ParamSpec('publish_camera_info', True, 'also publish omni/camera_info with every frame'),
]


def source_config(p, model):
    """Return the SourceConfig of the node's parameters (sizes 0: the camera model's)."""
    return config_from(SourceConfig, p, width=p.width or model.width,
                       height=p.height or model.height)


class Camera(Node):
    """Frames from a device, file or folder out on omni/image_raw, newest first."""

    def __init__(self, **node_options):
        """Open the source (a device that is not there yet is waited for) and start grabbing."""
        super().__init__('camera', **node_options)
        self.p = declare_parameters(self, PARAMS)
        model = camera_model_from_parameters(self.p)
        self.expected_size = (model.width, model.height)
        self.frame_id = robot_frame(self.p.frame_prefix, self.p.frame_id)
        self.camera_info = camera_info_message(camera_info_fields(model))
        try:
            source = open_source(source_config(self.p, model))
        except SourceError as exc:
            raise ParameterError('source: %s' % exc) from None
        self.image_pub = self.create_publisher(Image, 'omni/image_raw', SENSOR_QOS)
        self.info_pub = (self.create_publisher(CameraInfo, 'omni/camera_info', SENSOR_QOS)
                         if self.p.publish_camera_info else None)
        self.diagnostics = DiagnosticsReporter(self, 'camera', hardware_id=self.p.source)
        self.diagnostics.set(WARN, 'opening %s' % self.p.source)
        self.published = 0
        self.size = None
        if self.p.publish_rate > 0:
            self.create_timer(1.0 / self.p.publish_rate, self.publish_newest)
            on_frame = None
        else:   # each frame as it comes: the grab thread wakes this node's executor
            on_frame = self.create_guard_condition(self.publish_newest).trigger
        self.create_timer(HEALTH_PERIOD_S, self.update_health)
        self.grabber = FrameGrabber(source, self.p.reconnect_period, on_frame=on_frame).start()
        self.get_logger().info('camera: %s (%s), publishing %s' % (
            self.p.source, source.kind, 'every frame' if self.p.publish_rate <= 0
            else 'the newest frame at %g Hz' % self.p.publish_rate))

    def publish_newest(self):
        """Publish the newest frame not yet published, stamped with its capture time."""
        frame = self.grabber.take()
        if frame is None:
            return
        age_ns = int((time.monotonic() - frame.captured + self.p.time_offset) * 1e9)
        stamp = ns_to_stamp(self.get_clock().now().nanoseconds - age_ns)
        try:
            msg = bgr_to_image(frame.image, stamp, self.frame_id)
        except ValueError as exc:       # a driver that hands out grey or odd frames
            self.diagnostics.bad_input('frame %d: %s' % (frame.sequence, exc))
            return
        self.image_pub.publish(msg)
        if self.info_pub is not None:
            self.camera_info.header = msg.header
            self.info_pub.publish(self.camera_info)
        self.published += 1
        self.size = (msg.width, msg.height)

    def update_health(self):
        """Put the source's state and counters into the diagnostics."""
        grabber = self.grabber
        counts = dict(source=grabber.source.kind, frames_grabbed=grabber.grabbed,
                      frames_published=self.published, frames_dropped=grabber.dropped,
                      read_failures=grabber.read_failures, reconnects=grabber.reconnects,
                      measured_fps=round(grabber.measured_rate(), 2))
        if self.size is not None:
            counts['size'] = '%dx%d' % self.size
        if grabber.finished:
            self.diagnostics.set(WARN, 'the %s ended' % grabber.source.kind, **counts)
        elif not grabber.connected:
            self.diagnostics.set(ERROR, 'no frames from %s (%s): trying again every %g s' % (
                self.p.source, grabber.last_error or 'not opened yet', self.p.reconnect_period),
                **counts)
        elif self.size is not None and self.size != self.expected_size:
            self.diagnostics.set(WARN, 'frames are %dx%d, the calibration is for %dx%d: the '
                                 'detector and trackers drop them' % (self.size
                                                                      + self.expected_size),
                                 **counts)
        else:
            self.diagnostics.set(OK, 'streaming', **counts)

    def close(self):
        """Stop grabbing and release the device (SIGINT)."""
        self.grabber.stop()


def main(args=None):
    from omni_common.node_main import run_node
    return run_node(Camera, args)


if __name__ == '__main__':
    raise SystemExit(main())
