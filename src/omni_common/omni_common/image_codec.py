"""sensor_msgs/Image <-> numpy, validating everything a corrupt or foreign frame can get wrong."""
import array

import cv2
import numpy as np

# encoding -> (channels, cv2 conversion to BGR or None)
_DECODERS = {
    'bgr8': (3, None),
    'rgb8': (3, cv2.COLOR_RGB2BGR),
    'bgra8': (4, cv2.COLOR_BGRA2BGR),
    'rgba8': (4, cv2.COLOR_RGBA2BGR),
    'mono8': (1, cv2.COLOR_GRAY2BGR),
}


class ImageDecodeError(ValueError):
    """The message is not a usable 8-bit colour or mono image; the text says why."""


def image_to_bgr(msg, expected_size=None):
    """
    Return the frame as an (H, W, 3) uint8 BGR array: a read-only view on ``msg.data`` for bgr8.

    No copy is made for bgr8 (the frame stays in the message's buffer, which the view keeps
    alive), so every node in a process can share one decoded frame; the view is read-only so
    that no algorithm can change a frame another one reads. Other encodings are converted
    (a new array, read-only as well). ``expected_size``: optional (width, height) the caller
    is calibrated for.
    """
    encoding = msg.encoding.lower()
    if encoding not in _DECODERS:
        raise ImageDecodeError("unsupported encoding '%s' (expected one of %s)"
                               % (msg.encoding, ', '.join(sorted(_DECODERS))))
    channels, conversion = _DECODERS[encoding]
    width, height, step = int(msg.width), int(msg.height), int(msg.step)
    if width <= 0 or height <= 0:
        raise ImageDecodeError('empty image (%dx%d)' % (width, height))
    if expected_size is not None and (width, height) != tuple(expected_size):
        raise ImageDecodeError('image is %dx%d, expected %dx%d'
                               % ((width, height) + tuple(expected_size)))
    if step < width * channels:
        raise ImageDecodeError('row step %d is smaller than width*channels = %d'
                               % (step, width * channels))
    data = msg.data
    if isinstance(data, np.ndarray):
        buffer = data.ravel()
    else:
        buffer = np.frombuffer(data, dtype=np.uint8)
    if buffer.size < step * height:
        raise ImageDecodeError('truncated image: %d bytes, expected %d (%dx%d %s)'
                               % (buffer.size, step * height, width, height, msg.encoding))
    rows = buffer[:step * height].reshape(height, step)[:, :width * channels]
    pixels = rows.reshape(height, width, channels)
    if conversion is not None:
        pixels = cv2.cvtColor(np.ascontiguousarray(pixels), conversion)
    pixels.flags.writeable = False
    return pixels


def camera_info_message(fields):
    """Return the sensor_msgs/CameraInfo of its fields in a dict (omni_calib.rectify builds it)."""
    from sensor_msgs.msg import CameraInfo
    return CameraInfo(width=fields['width'], height=fields['height'],
                      distortion_model=fields['distortion_model'], d=fields['d'], k=fields['k'],
                      r=fields['r'], p=fields['p'])


def bgr_to_image(pixels, stamp=None, frame_id=''):
    """Build a bgr8 sensor_msgs/Image from an (H, W, 3) uint8 array."""
    from sensor_msgs.msg import Image
    pixels = np.ascontiguousarray(pixels, dtype=np.uint8)
    if pixels.ndim != 3 or pixels.shape[2] != 3:
        raise ValueError('expected an (H, W, 3) array, got shape %s' % (pixels.shape,))
    msg = Image()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(pixels.shape[0]), int(pixels.shape[1])
    msg.encoding = 'bgr8'
    msg.is_bigendian = 0
    msg.step = int(pixels.shape[1] * 3)
    # array.array from bytes is one memcpy; assigning a list or ndarray would go element-wise.
    msg.data = array.array('B', pixels.tobytes())
    return msg
