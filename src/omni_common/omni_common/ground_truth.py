"""
The ground-truth topics of simulator bags, read back (the simulator writes them).

``/ground_truth/beacon_pixels`` is a PoseArray with one pose per beacon in map order: position x, y
= the beacon's pixel (u, v), z = its visible fraction (0 hidden, 1 whole).
"""
import numpy as np

BEACON_PIXELS_TOPIC = '/ground_truth/beacon_pixels'
IMAGE_TOPIC = '/omni/image_raw'


def bag_frames(path, names=('a', 'b')):
    """(image, stamp s, truth {name: (u, v, visible)}) per image of a simulator bag, by stamp."""
    from omni_common.bag_io import BagReader
    from omni_common.image_codec import image_to_bgr
    truth_by_stamp = {}
    with BagReader(path) as reader:
        for _, _, msg in reader.decoded([BEACON_PIXELS_TOPIC]):
            key = msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec
            truth_by_stamp[key] = {n: (p.position.x, p.position.y, p.position.z)
                                   for n, p in zip(names, msg.poses)}
        for _, _, msg in reader.decoded([IMAGE_TOPIC]):
            key = msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec
            if key in truth_by_stamp:
                yield np.ascontiguousarray(image_to_bgr(msg)), key * 1e-9, truth_by_stamp[key]
