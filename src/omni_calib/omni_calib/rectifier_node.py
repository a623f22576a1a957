"""
rectifier node: /omni/image_raw -> rectified images and camera info.

Publishes /omni/image_rect (perspective) with /omni/image_rect/camera_info (its pinhole model),
/omni/image_panorama (cylindrical unwrap) and /omni/camera_info (the raw image's). Maps are
built once at start, through the lens's mounting (a tilted lens's views come out levelled: the
perspective view looks straight up with its top toward robot forward, the panorama's horizon is
the robot's); each frame is a remap.

Bad frames (wrong encoding, size not matching the calibration, truncated data) are reported on
/diagnostics with a throttled log line and skipped.
"""
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image

from omni_calib.calibration_file import CalibrationFileError, load_calibration
from omni_calib.camera_params import (CAMERA_PARAMETERS, camera_model_from_parameters,
                                      mounting_from_parameters, OPTICAL_FRAME)
from omni_calib.mounted_camera import mounted
from omni_calib.rectify import (camera_info_fields, panorama_maps,
                                perspective_camera_info_fields, perspective_maps, remap)
from omni_common.diagnostics import OK, DiagnosticsReporter
from omni_common.image_codec import (ImageDecodeError, bgr_to_image, camera_info_message,
                                     image_to_bgr)
from omni_common.params import ParameterError, ParamSpec, declare_parameters
from omni_common.qos import SENSOR_QOS
from omni_common.shared_image import subscribe_image

PARAMS = CAMERA_PARAMETERS + [
    ParamSpec('use_svr', False, 'build the maps from the SVR mapping in the calibration file '
              'instead of its radius->angle model'),
    ParamSpec('rect_width', 640, 'perspective image width, px', 16, 8000),
    ParamSpec('rect_height', 640, 'perspective image height, px', 16, 8000),
    ParamSpec('rect_fov_deg', 120.0, 'perspective horizontal field of view, deg', 1.0, 170.0),
    ParamSpec('panorama_width', 1440, 'panorama width, px (360 deg of azimuth)', 16, 16000),
    ParamSpec('panorama_height', 360, 'panorama height, px', 8, 8000),
    ParamSpec('panorama_min_elevation_deg', -2.5,
              'panorama bottom edge, deg above the lens horizon',
              -60.0, 80.0),
    ParamSpec('panorama_max_elevation_deg', 60.0, 'panorama top edge, deg above the lens horizon',
              -50.0, 85.0),
]


class Rectifier(Node):
    """Fisheye frames in; perspective, panorama and camera info out."""

    def __init__(self, image_source=None, **node_options):
        """Start; ``image_source``: the process's shared images (omni_common.shared_image)."""
        super().__init__('rectifier', **node_options)
        self.p = declare_parameters(self, PARAMS)
        if self.p.panorama_max_elevation_deg <= self.p.panorama_min_elevation_deg:
            raise ParameterError(
                'panorama_max_elevation_deg must exceed panorama_min_elevation_deg')
        self.model, mapper = self._load_model()
        self.rect_maps = perspective_maps(mapper, self.p.rect_width, self.p.rect_height,
                                          self.p.rect_fov_deg)
        self.panorama_maps = panorama_maps(mapper, self.p.panorama_width, self.p.panorama_height,
                                           self.p.panorama_min_elevation_deg,
                                           self.p.panorama_max_elevation_deg)
        self.camera_info = camera_info_message(camera_info_fields(self.model))
        self.rect_info = camera_info_message(perspective_camera_info_fields(
            self.p.rect_width, self.p.rect_height, self.p.rect_fov_deg))
        self.expected_size = (self.model.width, self.model.height)
        self.diagnostics = DiagnosticsReporter(self, 'rectifier')
        self.diagnostics.set(OK, 'waiting for images', frames=0)
        self.frames = 0
        self.rect_pub = self.create_publisher(Image, 'omni/image_rect', SENSOR_QOS)
        self.panorama_pub = self.create_publisher(Image, 'omni/image_panorama', SENSOR_QOS)
        self.info_pub = self.create_publisher(CameraInfo, 'omni/camera_info', SENSOR_QOS)
        self.rect_info_pub = self.create_publisher(CameraInfo, 'omni/image_rect/camera_info',
                                                   SENSOR_QOS)
        subscribe_image(self, image_source, 'omni/image_raw', self.on_image, SENSOR_QOS)
        self.get_logger().info('rectifier ready: %r, maps %dx%d and %dx%d' % (
            self.model, self.p.rect_width, self.p.rect_height, self.p.panorama_width,
            self.p.panorama_height))

    def _load_model(self):
        """Return the lens model and what the maps are built from: levelled by the mounting."""
        mounting = mounting_from_parameters(self.p)
        model, mapper = self._lens_and_mapper()
        return model, mounted(mapper, mounting)

    def _lens_and_mapper(self):
        if not (self.p.calibration_file and self.p.use_svr):
            model = camera_model_from_parameters(self.p)
            return model, model
        try:
            calibration = load_calibration(self.p.calibration_file, load_svr=True)
        except CalibrationFileError as exc:
            raise ParameterError('calibration_file: %s' % exc) from None
        if calibration.svr is None:
            raise ParameterError('use_svr is set but %s has no SVR mapping'
                                 % self.p.calibration_file)
        return calibration.camera_model, calibration.svr.tabulated()

    def on_image(self, msg, info=None):
        """Rectify one frame (``info``: the shared image source passes rclpy's message info)."""
        try:
            image = image_to_bgr(msg, expected_size=self.expected_size)
        except ImageDecodeError as exc:
            self.diagnostics.bad_input(str(exc))
            return
        header = msg.header
        # the camera's own views: in the image's frame (a robot's frame_prefix included)
        frame = header.frame_id or OPTICAL_FRAME
        self.rect_pub.publish(bgr_to_image(remap(image, self.rect_maps), header.stamp, frame))
        self.panorama_pub.publish(bgr_to_image(remap(image, self.panorama_maps),
                                               header.stamp, frame))
        self.camera_info.header = header
        self.info_pub.publish(self.camera_info)
        self.rect_info.header.stamp, self.rect_info.header.frame_id = header.stamp, frame
        self.rect_info_pub.publish(self.rect_info)
        self.frames += 1
        self.diagnostics.set(OK, 'rectifying', frames=self.frames)


def main(args=None):
    from omni_common.node_main import run_node
    return run_node(Rectifier, args)


if __name__ == '__main__':
    raise SystemExit(main())
