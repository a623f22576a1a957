"""
Frame sources for the camera node and the grab loop that keeps only the newest frame (no rclpy).

A source is a V4L2 device (OpenCV ``VideoCapture`` with the V4L2 back end: size, rate, FOURCC,
exposure and gain where the driver takes them), a video file or a folder of images; files and
folders are paced at ``fps`` (their own rate when 0), as a device would deliver them, and loop
when asked. ``FrameGrabber`` reads the source in a thread of its own as fast as it delivers:
a driver's queue that nobody drains serves frames that are seconds old, which is the delay users
of camera nodes complain about most. It keeps the newest frame with its capture time; a frame
replaced before anyone took it is counted as dropped. A device that fails (unplugged) is closed
and opened again every ``reconnect_period`` seconds until it delivers.
"""
import os
import threading
import time
from dataclasses import dataclass

import cv2
import numpy as np

from omni_common.params import defaults_from, ParamSpec

IMAGE_SUFFIXES = ('.png', '.jpg', '.jpeg', '.bmp', '.tif', '.tiff', '.ppm', '.pgm')
DEVICE = 'device'
VIDEO = 'video file'
FOLDER = 'image folder'


class SourceError(ValueError):
    """A source that cannot be used as configured (missing file, empty folder, bad FOURCC)."""


# The camera node declares these; SourceConfig takes its defaults from them.
SOURCE_PARAMETERS = [
    ParamSpec('source', '/dev/video0', 'V4L2 device (/dev/videoN or its index), a video file or '
              'a folder of images'),
    ParamSpec('width', 0, 'frame width asked of the device, px (0: the calibration\'s '
              'image_width)', 0, 16384),
    ParamSpec('height', 0, 'frame height asked of the device, px (0: the calibration\'s '
              'image_height)', 0, 16384),
    ParamSpec('fps', 30.0, 'frame rate asked of the device; for a file or folder the rate it is '
              'delivered at (0: the file\'s own, 10 for a folder)', 0.0, 1000.0),
    ParamSpec('fourcc', 'MJPG', 'pixel format asked of the device (four characters; empty: the '
              'driver default)'),
    ParamSpec('exposure', -1.0, 'manual exposure in the driver\'s units (negative: automatic)',
              -1.0, 1.0e6),
    ParamSpec('gain', -1.0, 'gain in the driver\'s units (negative: the driver\'s)', -1.0, 1.0e6),
    ParamSpec('loop', True, 'a video file or image folder starts again at its end'),
]


@dataclass
@defaults_from(SOURCE_PARAMETERS)
class SourceConfig:
    """What to open and how; sizes and rates 0 (and exposure, gain < 0) leave the driver's own."""

    source: str
    width: int
    height: int
    fps: float
    fourcc: str
    exposure: float
    gain: float
    loop: bool


def source_kind(source):
    """Return DEVICE, VIDEO or FOLDER for a source: '/dev/video0' or '0', a file, a folder."""
    if source.isdigit() or source.startswith('/dev/'):
        return DEVICE
    if os.path.isdir(source):
        return FOLDER
    if os.path.isfile(source):
        return VIDEO
    raise SourceError('source %r is neither a device (/dev/videoN or an index), a video file nor '
                      'an image folder' % source)


def open_source(config, clock=time.monotonic, sleep=time.sleep):
    """Return the FrameSource for ``config``; SourceError when it cannot be one."""
    kind = source_kind(config.source)
    if kind == DEVICE:
        return DeviceSource(config)
    if kind == FOLDER:
        return PacedSource(FolderFrames(config.source), config, clock, sleep)
    return PacedSource(VideoFrames(config.source), config, clock, sleep)


class DeviceSource:
    """A V4L2 camera through OpenCV; ``read()`` blocks until the driver delivers a frame."""

    kind = DEVICE
    can_reconnect = True

    def __init__(self, config):
        if config.fourcc and len(config.fourcc) != 4:
            raise SourceError('fourcc must be four characters (e.g. MJPG), got %r'
                              % config.fourcc)
        self.config = config
        self.capture = None

    @property
    def device(self):
        return int(self.config.source) if self.config.source.isdigit() else self.config.source

    def open(self):
        """Open the device and ask for the configured settings; False when it is not there."""
        self.close()
        capture = cv2.VideoCapture(self.device, cv2.CAP_V4L2)
        if not capture.isOpened():
            capture.release()
            return False
        cfg = self.config
        # FOURCC first: many drivers offer the full size and rate only compressed (MJPG)
        if cfg.fourcc:
            capture.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*cfg.fourcc))
        for prop, value in ((cv2.CAP_PROP_FRAME_WIDTH, cfg.width),
                            (cv2.CAP_PROP_FRAME_HEIGHT, cfg.height), (cv2.CAP_PROP_FPS, cfg.fps)):
            if value > 0:
                capture.set(prop, value)
        if cfg.exposure >= 0:
            capture.set(cv2.CAP_PROP_AUTO_EXPOSURE, 1)     # V4L2: 1 = manual
            capture.set(cv2.CAP_PROP_EXPOSURE, cfg.exposure)
        if cfg.gain >= 0:
            capture.set(cv2.CAP_PROP_GAIN, cfg.gain)
        capture.set(cv2.CAP_PROP_BUFFERSIZE, 1)           # where the driver allows it
        self.capture = capture
        return True

    def read(self):
        """Return (frame, capture time) or None when the device failed."""
        if self.capture is None:
            return None
        ok, frame = self.capture.read()
        captured = time.monotonic()
        return (frame, captured) if ok and frame is not None else None

    def close(self):
        if self.capture is not None:
            self.capture.release()
            self.capture = None


class FolderFrames:
    """The images of a folder in name order; an unreadable file is skipped."""

    def __init__(self, folder):
        self.paths = sorted(os.path.join(folder, name) for name in os.listdir(folder)
                            if name.lower().endswith(IMAGE_SUFFIXES))
        if not self.paths:
            raise SourceError('image folder %s holds no images (%s)'
                              % (folder, ' '.join(IMAGE_SUFFIXES)))
        self.index = 0
        self.rate = 0.0           # a folder has no rate of its own

    def rewind(self):
        self.index = 0

    def next(self):
        """Return the next image, or None at the end."""
        while self.index < len(self.paths):
            path = self.paths[self.index]
            self.index += 1
            frame = cv2.imread(path, cv2.IMREAD_COLOR)
            if frame is not None:
                return frame
        return None

    def close(self):
        pass


class VideoFrames:
    """The frames of a video file (OpenCV's decoders)."""

    def __init__(self, path):
        self.path = path
        self.capture = cv2.VideoCapture(path)
        if not self.capture.isOpened():
            raise SourceError('%s is not a video OpenCV can read' % path)
        self.rate = float(self.capture.get(cv2.CAP_PROP_FPS) or 0.0)

    def rewind(self):
        self.capture.release()
        self.capture = cv2.VideoCapture(self.path)

    def next(self):
        ok, frame = self.capture.read()
        return frame if ok else None

    def close(self):
        self.capture.release()


DEFAULT_FILE_RATE = 10.0     # frames/s of a folder (or a video without a rate) when fps is 0


class PacedSource:
    """A file or folder delivered at a camera's pace: one frame every 1 / rate seconds."""

    can_reconnect = False

    def __init__(self, frames, config, clock=time.monotonic, sleep=time.sleep):
        self.frames = frames
        self.kind = FOLDER if isinstance(frames, FolderFrames) else VIDEO
        self.loop = config.loop
        self.rate = config.fps or frames.rate or DEFAULT_FILE_RATE
        self.clock, self.sleep = clock, sleep
        self.next_time = None

    def open(self):
        self.next_time = self.clock()
        return True

    def read(self):
        """Return (frame, capture time), or None at the end (looping: the first frame again)."""
        frame = self.frames.next()
        if frame is None and self.loop:
            self.frames.rewind()
            frame = self.frames.next()
        if frame is None:
            return None
        wait = self.next_time - self.clock()
        if wait > 0:
            self.sleep(wait)
        captured = self.clock()
        # the schedule, not the wake-up: a late frame does not delay the next
        self.next_time = max(self.next_time + 1.0 / self.rate, captured - 1.0 / self.rate)
        return frame, captured

    def close(self):
        self.frames.close()


@dataclass
class GrabbedFrame:
    """The newest frame: its number (1, 2, ...), capture time (the grabber's clock) and pixels."""

    sequence: int
    captured: float
    image: np.ndarray


class FrameGrabber:
    """
    Reads a source in a thread of its own and keeps only the newest frame.

    ``on_frame()`` (optional) is called from the grab thread after each frame (the node wakes
    its executor with it). ``take()`` returns the newest frame not yet taken, or None. Counts:
    ``grabbed``, ``dropped`` (replaced before taken), ``read_failures``, ``reconnects``;
    ``connected`` tells whether the source delivers now, ``finished`` that a file ended;
    ``reconnects`` counts the times a source that had failed delivered again.
    """

    def __init__(self, source, reconnect_period=1.0, on_frame=None):
        self.source = source
        self.reconnect_period = reconnect_period
        self.on_frame = on_frame
        self.grabbed = 0
        self.dropped = 0
        self.taken = 0
        self.read_failures = 0
        self.reconnects = 0
        self.connected = False
        self.finished = False
        self.last_error = ''
        self._failed = False        # the source failed since it last delivered
        self._newest = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = None
        self._rate_window = []      # capture times of the last frames, for the measured rate

    def start(self):
        self._thread = threading.Thread(target=self._run, name='frame-grabber', daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout=2.0):
        """Stop the grab thread and close the source."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
        self.source.close()

    def take(self):
        """Return the newest GrabbedFrame not taken yet, or None."""
        with self._lock:
            frame, self._newest = self._newest, None
            if frame is not None:
                self.taken += 1
            return frame

    def measured_rate(self):
        """Frames per second the source delivered over its last frames (0 before two)."""
        with self._lock:
            times = list(self._rate_window)
        if len(times) < 2 or times[-1] <= times[0]:
            return 0.0
        return (len(times) - 1) / (times[-1] - times[0])

    def _run(self):
        opened = False
        while not self._stop.is_set():
            if not opened:
                opened = self._open()
                if not opened:
                    if not self.source.can_reconnect:
                        return
                    self._stop.wait(self.reconnect_period)
                    continue
            grabbed = self.source.read()
            if grabbed is None:
                if not self.source.can_reconnect:
                    self.finished = True        # the file ended (not looping)
                    self.connected = False
                    return
                self.read_failures += 1
                self.connected = False
                self._failed = True
                self.last_error = 'the device delivered no frame'
                self.source.close()
                opened = False
                self._stop.wait(self.reconnect_period)
                continue
            self._keep(*grabbed)

    def _open(self):
        try:
            opened = self.source.open()
        except cv2.error as exc:
            opened, self.last_error = False, 'OpenCV: %s' % str(exc).strip().splitlines()[-1]
        if opened:
            self.last_error = ''
        elif not self.last_error:
            self.last_error = 'cannot open the source'
        return opened

    def _keep(self, image, captured):
        with self._lock:
            self.grabbed += 1
            if self._newest is not None:
                self.dropped += 1
            self._newest = GrabbedFrame(self.grabbed, captured, image)
            self._rate_window.append(captured)
            del self._rate_window[:-30]
        if self._failed:
            self.reconnects += 1
            self._failed = False
        self.connected = True
        if self.on_frame is not None and not self._stop.is_set():   # not after the node closed
            self.on_frame()
