import numpy as np
import pytest
from sensor_msgs.msg import Image

from omni_common.image_codec import ImageDecodeError, bgr_to_image, image_to_bgr


def frame(h=6, w=5, seed=0):
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def test_bgr_round_trip():
    pixels = frame()
    msg = bgr_to_image(pixels, frame_id='cam')
    assert msg.encoding == 'bgr8' and msg.step == 15 and msg.header.frame_id == 'cam'
    np.testing.assert_array_equal(image_to_bgr(msg), pixels)


def test_rgb_and_mono_and_padded_rows():
    pixels = frame()
    rgb = bgr_to_image(pixels[:, :, ::-1])
    rgb.encoding = 'rgb8'
    np.testing.assert_array_equal(image_to_bgr(rgb), pixels)
    mono = Image(height=2, width=3, encoding='mono8', step=4, data=bytes([1, 2, 3, 0, 4, 5, 6, 0]))
    out = image_to_bgr(mono)
    assert out.shape == (2, 3, 3) and out[1, 2].tolist() == [6, 6, 6]


@pytest.mark.parametrize('mutate, reason', [
    (lambda m: setattr(m, 'encoding', '16UC1'), 'unsupported encoding'),
    (lambda m: setattr(m, 'data', bytes(m.data)[:-7]), 'truncated'),
    (lambda m: setattr(m, 'step', 2), 'row step'),
    (lambda m: setattr(m, 'width', 0), 'empty image'),
])
def test_bad_frames_are_explained(mutate, reason):
    msg = bgr_to_image(frame())
    mutate(msg)
    with pytest.raises(ImageDecodeError, match=reason):
        image_to_bgr(msg)


def test_expected_size_is_checked():
    with pytest.raises(ImageDecodeError, match='expected 800x800'):
        image_to_bgr(bgr_to_image(frame()), expected_size=(800, 800))
