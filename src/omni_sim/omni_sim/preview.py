"""
PNG previews of library bags: the driven path in the room plus sample frames with the truth.

``preview_bag(bag_path, png_path)`` reads the bag and its truth.yaml; used by
``generate_bags --preview DIR``. Matplotlib with the Agg backend (no display needed).
"""
import math
from pathlib import Path

import numpy as np

from omni_common.ground_truth import BEACON_PIXELS_TOPIC, POSE_TOPIC, beacon_pixels, planar_pose
from omni_sim.bag_library import load_truth

_SAMPLE_FRAMES = 4


def _read(bag_path):
    from omni_common.bag_io import BagReader
    from omni_common.image_codec import image_to_bgr
    poses, images, pixels = [], {}, {}
    with BagReader(bag_path) as reader:
        for topic, stamp, msg in reader.decoded():
            if topic == POSE_TOPIC:
                poses.append((stamp,) + planar_pose(msg.pose))
            elif topic == BEACON_PIXELS_TOPIC:
                pixels[stamp] = np.array(beacon_pixels(msg))
            elif hasattr(msg, 'encoding'):
                images.setdefault(topic, []).append((stamp, image_to_bgr(msg)))
    return np.array(poses).reshape(-1, 4), images, pixels


def preview_bag(bag_path, png_path):
    """Write a PNG summarising the bag; returns the PNG path."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    truth = load_truth(bag_path)
    poses, images, pixels = _read(bag_path)
    frames = [item for topic in sorted(images) for item in images[topic]]
    picks = np.unique(np.linspace(0, len(frames) - 1,
                                  min(_SAMPLE_FRAMES, len(frames))).astype(int))
    columns = 1 + len(picks) if len(poses) else len(picks)
    figure, axes = plt.subplots(1, columns, figsize=(4.2 * columns, 4.4), squeeze=False)
    axes = list(axes[0])
    if len(poses):
        plan = axes.pop(0)
        scene = truth['scene']
        (x0, x1), (y0, y1) = scene['room']['x_range'], scene['room']['y_range']
        plan.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], 'k-', lw=1)
        plan.plot(poses[:, 1], poses[:, 2], '-', color='0.4', lw=1, label='path (10 Hz)')
        for beacon in truth['beacons']:
            colour = np.array(beacon['colour_bgr'][::-1]) / 255.0
            plan.plot(beacon['position'][0], beacon['position'][1], 'o', color=colour, ms=9)
            plan.annotate(beacon['name'].upper(), beacon['position'][:2], xytext=(5, 5),
                          textcoords='offset points')
        for waypoint in truth['waypoints']:
            heading = math.radians(waypoint['heading_deg'])
            plan.arrow(waypoint['x'], waypoint['y'], 0.25 * math.cos(heading),
                       0.25 * math.sin(heading), head_width=0.08, color='tab:green')
            plan.annotate(str(waypoint['index']), (waypoint['x'], waypoint['y']), xytext=(-10, 4),
                          textcoords='offset points', fontsize=8)
        plan.set_aspect('equal')
        plan.set_xlabel('map x [m]')
        plan.set_ylabel('map y [m]')
        plan.set_title('%s: path, waypoints, beacons' % truth['bag'], fontsize=9)
    for axis, index in zip(axes, picks):
        stamp, image = frames[index]
        axis.imshow(image[..., ::-1])
        truth_pixels = pixels.get(stamp)
        if truth_pixels is not None:
            for (u, v, visible), beacon in zip(truth_pixels, truth['beacons']):
                if np.isfinite(u):
                    axis.plot(u, v, '+', color='yellow' if visible > 0.5 else 'magenta', ms=14)
        offset = (stamp - truth.get('stamp_origin_ns', stamp)) / 1e9
        axis.set_title('t = %.1f s' % offset if 'stamp_origin_ns' in truth else 'image %d' % index,
                       fontsize=9)
        axis.axis('off')
    figure.tight_layout()
    png_path = Path(png_path)
    figure.savefig(png_path, dpi=80)
    plt.close(figure)
    return png_path
