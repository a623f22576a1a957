"""Exact beacon pixels for known robot poses, through the shared camera model (test helper)."""
import numpy as np

from omni_calib.fisheye_model import FisheyeModel, base_to_optical

LENS = dict(f=236.0, cx=403.7, cy=396.2, k=[0.018, -0.0021])
PAPER_BEACONS = np.array([[0.0, 0.0, 2.43], [1.67, 0.0, 2.46]])
LENS_HEIGHT = 0.88


def lens_model():
    return FisheyeModel(**LENS)


def beacon_rays_base(poses, beacons, lens_height):
    """Map poses (P, 3) of (x, y, yaw) to (P, N, 3) rays lens -> beacon in base_link."""
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    d = beacons[None, :, :] - np.stack([poses[:, 0], poses[:, 1],
                                        np.full(len(poses), lens_height)],
                                       axis=-1)[:, None, :]
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    # map -> base: rotate by -yaw
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1], d[..., 2]], -1)


def render_pixels(model, poses, beacons=PAPER_BEACONS, lens_height=LENS_HEIGHT):
    """(P, N, 2) exact pixels of each beacon centre seen from each pose."""
    return model.ray_to_pixel(base_to_optical(beacon_rays_base(poses, beacons, lens_height)))


def isotropic_cov(frames, beacons, sigma):
    return np.broadcast_to(np.eye(2) * sigma ** 2, (frames, beacons, 2, 2)).copy()
