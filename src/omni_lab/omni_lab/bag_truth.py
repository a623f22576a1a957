"""
Ground truth and frame stamps of a recorded bag, as arrays for the evaluation (no rclpy node).

Everything is keyed by header stamp (the image's stamp), never by the bag's receive time, since
that is what /agv/pose carries. Image stamps are read straight from the CDR bytes (the header is
the message's first field) so the 2 MB images are not decoded just for their stamps.
"""
import struct
from dataclasses import dataclass

import numpy as np

from omni_common.bag_io import BagError, BagReader
from omni_common.ground_truth import (BEACON_PIXELS_TOPIC, IMAGE_TOPIC, POSE_TOPIC,
                                      WAYPOINT_TOPIC, beacon_pixels, planar_pose)
from omni_common.stamps import stamp_to_ns


@dataclass
class BagGroundTruth:
    frame_stamps: np.ndarray      # (F,) int64 ns, image header stamps in bag order
    truth_stamps: np.ndarray      # (K,)
    truth: np.ndarray             # (K, 3) x, y, yaw (rad) of base_link in map
    waypoint_stamps: np.ndarray   # (W,)
    waypoints: np.ndarray         # (W, 3)
    pixel_stamps: np.ndarray      # (F',)
    beacon_pixels: np.ndarray     # (F', N, 3) u, v, visible fraction; NaN u, v outside the field

    @property
    def has_waypoints(self):
        return len(self.waypoint_stamps) > 0


def cdr_header_stamp_ns(data):
    """Header stamp (ns) of a serialised message whose first field is std_msgs/Header."""
    if len(data) < 12:
        raise ValueError('message too short for a header (%d bytes)' % len(data))
    little = data[1] & 1        # encapsulation id: CDR_LE = 0x0001, CDR_BE = 0x0000
    sec, nanosec = struct.unpack_from('<iI' if little else '>iI', data, 4)
    return sec * 1_000_000_000 + nanosec


def read_ground_truth(path, image_topic=IMAGE_TOPIC):
    """Read frame stamps, ground-truth poses, waypoints and beacon pixels; BagError if unusable."""
    with BagReader(path) as reader:
        if image_topic not in reader.topics:
            raise BagError('%s has no %s topic (topics: %s)'
                           % (path, image_topic, ', '.join(sorted(reader.topics)) or 'none'))
        if POSE_TOPIC not in reader.topics:
            raise BagError('%s has no %s topic: nothing to evaluate against' % (path, POSE_TOPIC))
        frames = []
        for _, _, data, _ in reader.messages([image_topic]):
            try:
                frames.append(cdr_header_stamp_ns(data))
            except ValueError as exc:
                raise BagError('%s: corrupt image message: %s' % (path, exc)) from None
        wanted = [t for t in (POSE_TOPIC, WAYPOINT_TOPIC, BEACON_PIXELS_TOPIC)
                  if t in reader.topics]
        rows = {POSE_TOPIC: ([], []), WAYPOINT_TOPIC: ([], []), BEACON_PIXELS_TOPIC: ([], [])}
        for topic, _, msg in reader.decoded(wanted):
            stamps, values = rows[topic]
            stamps.append(stamp_to_ns(msg.header.stamp))
            if topic == BEACON_PIXELS_TOPIC:
                values.append(beacon_pixels(msg))
            else:
                values.append(planar_pose(msg.pose))

    def arrays(topic, width):
        stamps, values = rows[topic]
        return (np.asarray(stamps, dtype=np.int64),
                np.asarray(values, dtype=float).reshape((len(stamps),) + width))

    truth_stamps, truth = arrays(POSE_TOPIC, (3,))
    waypoint_stamps, waypoints = arrays(WAYPOINT_TOPIC, (3,))
    pixel_rows = rows[BEACON_PIXELS_TOPIC][1]
    beacons = len(pixel_rows[0]) if pixel_rows else 0
    if any(len(row) != beacons for row in pixel_rows):
        raise BagError('%s: %s messages disagree on the number of beacons'
                       % (path, BEACON_PIXELS_TOPIC))
    pixel_stamps, pixels = arrays(BEACON_PIXELS_TOPIC, (beacons, 3))
    return BagGroundTruth(np.asarray(frames, dtype=np.int64), truth_stamps, truth, waypoint_stamps,
                          waypoints, pixel_stamps, pixels)
