"""The rectifier as its own process: rectifies live and recorded input, survives bad frames."""
import cv2
import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import CameraInfo, Image

from omni_calib.calibration_file import load_camera_model, save_calibration
from omni_calib.rectify import panorama_maps, perspective_maps, remap
from omni_common.image_codec import bgr_to_image, image_to_bgr
from omni_common.qos import SENSOR_QOS
from omni_testing.graph_probe import spin_until, wait_for_node

RECT = dict(rect_width=320, rect_height=320, rect_fov_deg=110.0, panorama_width=720,
            panorama_height=180)


@pytest.fixture
def calibration_path(tmp_path, true_lens):
    path = str(tmp_path / 'lens.yaml')
    save_calibration(path, true_lens)
    return path


class Outputs:
    def __init__(self, node):
        self.rect, self.panorama, self.info, self.diagnostics = [], [], [], []
        self.rect_info = []
        node.create_subscription(Image, '/omni/image_rect', self.rect.append, SENSOR_QOS)
        node.create_subscription(Image, '/omni/image_panorama', self.panorama.append, SENSOR_QOS)
        node.create_subscription(CameraInfo, '/omni/camera_info', self.info.append, SENSOR_QOS)
        node.create_subscription(CameraInfo, '/omni/image_rect/camera_info',
                                 self.rect_info.append, SENSOR_QOS)
        node.create_subscription(DiagnosticArray, '/diagnostics', self.diagnostics.append, 10)

    def bad_input_count(self):
        counts = [int(v.value) for msg in self.diagnostics for s in msg.status
                  if s.name == 'rectifier'
                  for v in s.values if v.key == 'bad_input_count']
        return max(counts, default=0)


def frame(image, sec, encoding=None, truncate=False, frame_id='omni_camera_optical_frame'):
    from builtin_interfaces.msg import Time
    msg = bgr_to_image(image, Time(sec=sec, nanosec=0), frame_id)
    if encoding:
        msg.encoding = encoding
    if truncate:
        msg.data = bytes(msg.data)[:len(msg.data) // 3]
    return msg


def start_rectifier(node_processes, ros_node, calibration_path):
    proc = node_processes.start('omni_calib', 'rectifier',
                                params=dict(RECT, calibration_file=calibration_path))
    assert wait_for_node(ros_node, '/rectifier', timeout=30), node_processes.dump_logs()
    return proc


def publish_one_by_one(ros_node, publisher, outputs, messages, good, timeout=30):
    """
    Publish each frame only once the rectifier has answered the previous one.

    A good frame is answered by its rectified image, a bad one by a higher bad-input count in
    /diagnostics: on a busy machine best-effort frames sent faster than the node takes them
    would be dropped by design (depth-1 queue), which is not what these tests are about.
    """
    for msg in messages:
        sec, bad_before = msg.header.stamp.sec, outputs.bad_input_count()
        publisher.publish(msg)
        if sec in good:
            answered = spin_until(
                ros_node, lambda: sec in {m.header.stamp.sec for m in outputs.rect}, timeout)
        else:
            answered = spin_until(ros_node, lambda: outputs.bad_input_count() > bad_before,
                                  timeout)
        assert answered, 'frame %d got no answer from the rectifier' % sec


def wait_matched(ros_node, topic_counts, timeout=20):
    return spin_until(ros_node,
                      lambda: all(ros_node.count_publishers(t) >= 1 for t in topic_counts),
                      timeout)


def test_rectifies_live_frames_and_survives_bad_ones(node_processes, ros_node, calibration_path,
                                                     grid_image, true_lens):
    outputs = Outputs(ros_node)
    publisher = ros_node.create_publisher(Image, '/omni/image_raw', SENSOR_QOS)
    proc = start_rectifier(node_processes, ros_node, calibration_path)
    assert spin_until(ros_node, lambda: publisher.get_subscription_count() >= 1, 20)
    assert wait_matched(ros_node,
                        ['/omni/image_rect', '/omni/image_panorama', '/omni/camera_info'])
    image = grid_image[0]
    sequence = [frame(image, 1), frame(image, 2, encoding='32FC1'), frame(image, 3, truncate=True),
                frame(np.ascontiguousarray(image[:400, :400]), 4),
                frame(image, 5, encoding='rgb16'),
                frame(image, 6)]
    publish_one_by_one(ros_node, publisher, outputs, sequence, good={1, 6})
    assert spin_until(ros_node,
                      lambda: {m.header.stamp.sec for m in outputs.panorama} >= {1, 6}, 30)
    assert outputs.bad_input_count() >= 4, node_processes.dump_logs()
    assert proc.alive()
    # Only the good frames were rectified, and the output equals the offline remap.
    assert {m.header.stamp.sec for m in outputs.rect} == {1, 6}
    assert {m.header.stamp.sec for m in outputs.panorama} == {1, 6}
    rect = image_to_bgr(outputs.rect[0])
    expected = remap(image, perspective_maps(true_lens, 320, 320, 110.0))
    assert rect.shape == (320, 320, 3)
    assert np.mean(np.abs(rect.astype(int) - expected)) < 0.5
    panorama = image_to_bgr(outputs.panorama[0])
    expected = remap(image, panorama_maps(true_lens, 720, 180))
    assert np.mean(np.abs(panorama.astype(int) - expected)) < 0.5
    assert outputs.rect[0].header.frame_id == 'omni_camera_optical_frame'
    # CameraInfo: consistent with the calibration file.
    assert spin_until(ros_node, lambda: len(outputs.info) >= 2, 5)
    info = outputs.info[0]
    model = load_camera_model(calibration_path)
    assert info.distortion_model == 'equidistant'
    assert (info.width, info.height) == (800, 800)
    np.testing.assert_allclose(np.array(info.k).reshape(3, 3),
                               [[model.f, 0, model.cx], [0, model.f, model.cy], [0, 0, 1]])
    np.testing.assert_allclose(list(info.d), list(model.k) + [0.0, 0.0])
    assert info.header.stamp.sec in (1, 6) and info.header.frame_id == 'omni_camera_optical_frame'
    # The rectified view's CameraInfo is its pinhole: the rays its K gives each pixel, imaged
    # through the true lens, rebuild the rectified frame that came out.
    assert spin_until(ros_node, lambda: len(outputs.rect_info) >= 1, 5)
    rect_info = outputs.rect_info[0]
    assert (rect_info.width, rect_info.height) == (320, 320) and not any(rect_info.d)
    assert rect_info.header.stamp == outputs.rect[0].header.stamp
    u, v = np.meshgrid(np.arange(320.0), np.arange(320.0))
    rays = np.stack([u, v, np.ones_like(u)], axis=-1) @ np.linalg.inv(
        np.array(rect_info.k).reshape(3, 3)).T
    pixels = true_lens.ray_to_pixel(rays.reshape(-1, 3)).reshape(320, 320, 2).astype(np.float32)
    rebuilt = cv2.remap(image, pixels[..., 0], pixels[..., 1], cv2.INTER_LINEAR)
    assert np.mean(np.abs(rect.astype(int) - rebuilt)) < 0.5


def test_rectifies_a_replayed_bag_with_corrupt_frames(node_processes, ros_node, calibration_path,
                                                      grid_image, tmp_path):
    from omni_common.bag_io import BagReader, BagWriter
    from omni_common.qos import SENSOR_QOS as qos
    bag = str(tmp_path / 'bag')
    image = grid_image[0]
    with BagWriter(bag) as writer:
        writer.add_topic('/omni/image_raw', 'sensor_msgs/msg/Image', qos)
        for sec in range(1, 9):
            msg = frame(image, sec, truncate=(sec % 3 == 0))
            writer.write('/omni/image_raw', sec * 200_000_000, msg)
    outputs = Outputs(ros_node)
    publisher = ros_node.create_publisher(Image, '/omni/image_raw', qos)
    proc = start_rectifier(node_processes, ros_node, calibration_path)
    assert spin_until(ros_node, lambda: publisher.get_subscription_count() >= 1, 20)
    assert wait_matched(ros_node, ['/omni/image_rect', '/omni/camera_info'])
    # the bag's frames in its order, each once the rectifier answered the one before
    with BagReader(bag) as reader:
        messages = [msg for _, _, msg in reader.decoded(['/omni/image_raw'])]
    good = {1, 2, 4, 5, 7, 8}
    publish_one_by_one(ros_node, publisher, outputs, messages, good)
    assert {m.header.stamp.sec for m in outputs.rect} == good
    assert outputs.bad_input_count() >= 2, node_processes.dump_logs()
    assert proc.alive()


def test_bad_calibration_file_is_one_clear_line(node_processes, tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text(
        'schema_version: 1\ncamera_model: {model: odd_polynomial_equidistant, f: -4}\n')
    proc = node_processes.start('omni_calib', 'rectifier', params={'calibration_file': str(path)})
    assert proc.wait_for_exit(30) == 2
    log = proc.log()
    assert 'calibration_file' in log and 'Traceback' not in log
