"""
The camera node's sources and grab loop offline, then the node as its own process.

Offline: a folder and a video file deliver their frames in order at their pace; the grabber
keeps only the newest frame (the rest counted as dropped), and a device that fails is opened
again and counted. Live: the node fed by a folder of distinct images publishes them in the
folder's order (each one newer than the last: no stale frame), stamped in order, with the
calibration's camera info, reports itself in /diagnostics, and stops on SIGINT with exit 0; a
source that does not exist is refused in one line.
"""
import threading

import cv2
import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from sensor_msgs.msg import CameraInfo, Image

from omni_calib.camera_source import (DEVICE, FOLDER, FrameGrabber, open_source, PacedSource,
                                      SourceConfig, SourceError, source_kind, VIDEO,
                                      VideoFrames)
from omni_common.image_codec import image_to_bgr
from omni_common.qos import SENSOR_QOS
from omni_common.stamps import stamp_to_ns
from omni_testing.graph_probe import spin_until, wait_for_node

SIZE = 64


def distinct_frame(index, size=SIZE):
    """Return an image that tells its index: a grey level and a square at an index-wide place."""
    image = np.full((size, size, 3), 10 + 20 * index, np.uint8)
    image[4:12, 4 + 4 * index:12 + 4 * index] = (255, 255 - 20 * index, 20 * index)
    return image


def write_folder(folder, count, size=SIZE):
    folder.mkdir()
    for index in range(count):
        cv2.imwrite(str(folder / ('frame_%03d.png' % index)), distinct_frame(index, size))
    (folder / 'notes.txt').write_text('not an image')
    return folder


def index_of(image, count):
    matches = [i for i in range(count) if np.array_equal(image, distinct_frame(i, image.shape[0]))]
    assert len(matches) == 1
    return matches[0]


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now

    def sleep(self, seconds):
        self.now += seconds


def test_source_kinds(tmp_path):
    (tmp_path / 'clip.avi').write_bytes(b'')
    assert source_kind('/dev/video0') == DEVICE and source_kind('2') == DEVICE
    assert source_kind(str(tmp_path)) == FOLDER
    assert source_kind(str(tmp_path / 'clip.avi')) == VIDEO
    for bad in (str(tmp_path / 'missing'), 'camera.avi'):
        try:
            source_kind(bad)
        except SourceError as exc:
            assert bad in str(exc)
        else:
            raise AssertionError('no error for %s' % bad)


def test_a_folder_plays_in_name_order_at_its_pace_and_loops(tmp_path):
    folder = write_folder(tmp_path / 'frames', 4)
    clock = FakeClock()
    source = open_source(SourceConfig(source=str(folder), fps=20.0, loop=True), clock,
                         clock.sleep)
    assert isinstance(source, PacedSource) and source.open()
    frames = [source.read() for _ in range(9)]
    assert [index_of(f, 4) for f, _ in frames] == [0, 1, 2, 3, 0, 1, 2, 3, 0]
    times = np.array([t for _, t in frames])
    assert np.allclose(np.diff(times), 0.05)
    once = open_source(SourceConfig(source=str(folder), fps=20.0, loop=False), clock,
                       clock.sleep)
    once.open()
    assert [once.read() is None for _ in range(5)] == [False] * 4 + [True]


def test_an_empty_folder_is_refused(tmp_path):
    (tmp_path / 'empty').mkdir()
    try:
        open_source(SourceConfig(source=str(tmp_path / 'empty')))
    except SourceError as exc:
        assert 'no images' in str(exc)
    else:
        raise AssertionError('an empty folder was accepted')


def test_a_video_file_gives_its_frames_and_rate(tmp_path):
    path = str(tmp_path / 'clip.avi')
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*'MJPG'), 25.0, (SIZE, SIZE))
    assert writer.isOpened()
    for index in range(12):
        writer.write(distinct_frame(index % 4))
    writer.release()
    frames = VideoFrames(path)
    assert frames.rate == 25.0
    decoded = []
    while (frame := frames.next()) is not None:
        decoded.append(frame)
    assert len(decoded) == 12 and decoded[0].shape == (SIZE, SIZE, 3)
    # MJPG is lossy: each frame is nearest to the one written
    assert [int(np.argmin([np.abs(f.astype(int) - distinct_frame(i)).mean() for i in range(4)]))
            for f in decoded] == [i % 4 for i in range(12)]


class ScriptedDevice:
    """A device whose reads follow a script: a frame index, or None for a failure."""

    kind = DEVICE
    can_reconnect = True

    def __init__(self, script):
        self.script = list(script)
        self.opens = 0
        self.closed = 0
        self.done = threading.Event()
        self.released = threading.Event()

    def open(self):
        self.opens += 1
        return True

    def read(self):
        if not self.script:
            self.done.set()
            self.released.wait()    # until the grabber closes it
            return None
        step = self.script.pop(0)
        return None if step is None else (distinct_frame(step), float(step))

    def close(self):
        self.closed += 1
        if self.done.is_set():      # the grabber's stop, not a failure's close
            self.released.set()


def test_the_grabber_keeps_the_newest_frame_and_counts_the_rest(tmp_path):
    device = ScriptedDevice(range(6))
    grabber = FrameGrabber(device, reconnect_period=0.01).start()
    assert device.done.wait(10)
    newest = grabber.take()
    assert newest.sequence == 6 and index_of(newest.image, 6) == 5
    assert grabber.take() is None
    assert (grabber.grabbed, grabber.dropped, grabber.taken) == (6, 5, 1)
    grabber.stop(timeout=0.2)       # the double blocks until closed
    assert device.closed >= 1


def test_a_failing_device_is_opened_again_and_counted():
    device = ScriptedDevice([0, 1, None, 2, 3])
    taken = []
    grabber = FrameGrabber(device, reconnect_period=0.01)
    grabber.on_frame = lambda: taken.append(grabber.take().sequence)
    grabber.start()
    assert device.done.wait(10)
    assert taken == [1, 2, 3, 4] and grabber.dropped == 0
    assert (grabber.read_failures, grabber.reconnects, device.opens) == (1, 1, 2)
    assert grabber.connected
    grabber.stop(timeout=0.2)


class CameraOutputs:
    def __init__(self, node):
        self.images, self.info, self.status = [], [], []
        node.create_subscription(Image, '/omni/image_raw', self.images.append, SENSOR_QOS)
        node.create_subscription(CameraInfo, '/omni/camera_info', self.info.append, SENSOR_QOS)
        node.create_subscription(DiagnosticArray, '/diagnostics', lambda msg: self.status.extend(
            s for s in msg.status if s.name == 'camera'), 10)

    def counter(self, key):
        values = [{v.key: v.value for v in s.values} for s in self.status]
        return max([int(v[key]) for v in values if key in v], default=0)

    def dropped(self):
        return self.counter('frames_dropped')

    def published(self):
        return self.counter('frames_published')


def test_the_node_publishes_a_folder_newest_first_and_stops_cleanly(node_processes, ros_node,
                                                                    tmp_path):
    count = 5
    folder = write_folder(tmp_path / 'frames', count, size=SIZE)
    outputs = CameraOutputs(ros_node)
    proc = node_processes.start('omni_calib', 'camera', params={
        'source': str(folder), 'fps': 20.0, 'image_width': SIZE, 'image_height': SIZE,
        'camera_cx': SIZE / 2, 'camera_cy': SIZE / 2, 'camera_f': 20.0})
    assert wait_for_node(ros_node, '/camera', timeout=60), node_processes.dump_logs()
    assert spin_until(ros_node, lambda: len(outputs.images) >= 3 * count
                      and outputs.published() > 0, 120), (len(outputs.images), proc.log())
    indices = [index_of(image_to_bgr(msg), count) for msg in outputs.images]
    # in the folder's order, looping; a frame may be missed (best effort), never repeated
    steps = np.diff(indices) % count
    assert np.all(steps >= 1), indices
    stamps = [stamp_to_ns(msg.header.stamp) for msg in outputs.images]
    assert np.all(np.diff(stamps) > 0)
    assert outputs.images[0].header.frame_id == 'omni_camera_optical_frame'
    assert outputs.info and (outputs.info[-1].width, outputs.info[-1].height) == (SIZE, SIZE)
    assert outputs.status[-1].level == DiagnosticStatus.OK, outputs.status[-1].message
    assert proc.stop() == 0, proc.log()
    assert 'Traceback' not in proc.log()


def test_a_missing_source_is_refused_in_one_line(node_processes, tmp_path):
    proc = node_processes.start('omni_calib', 'camera',
                                params={'source': str(tmp_path / 'nowhere.avi')})
    assert proc.wait_for_exit(60) == 2, proc.log()
    log = proc.log()
    assert 'source' in log and 'nowhere.avi' in log and 'Traceback' not in log


def test_a_lower_publish_rate_serves_the_newest_frame_never_a_queued_one(node_processes,
                                                                         ros_node, tmp_path):
    # 12 frames at 20 frames/s, published at 4 Hz: each published frame is about 5 frames after
    # the one before (the newest at that moment), never the next one in line, and the frames in
    # between are counted as dropped
    count = 12
    folder = write_folder(tmp_path / 'frames', count, size=SIZE)
    outputs = CameraOutputs(ros_node)
    proc = node_processes.start('omni_calib', 'camera', params={
        'source': str(folder), 'fps': 20.0, 'publish_rate': 4.0, 'image_width': SIZE,
        'image_height': SIZE, 'camera_cx': SIZE / 2, 'camera_cy': SIZE / 2, 'camera_f': 20.0})
    assert wait_for_node(ros_node, '/camera', timeout=60), node_processes.dump_logs()
    assert spin_until(ros_node, lambda: len(outputs.images) >= 8 and outputs.dropped() > 0,
                      120), (len(outputs.images), proc.log())
    indices = [index_of(image_to_bgr(msg), count) for msg in outputs.images]
    steps = np.diff(indices) % count
    assert np.all(steps >= 2), indices
    assert proc.stop() == 0, proc.log()
