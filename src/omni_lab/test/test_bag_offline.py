"""Ground truth read back from a synthetic bag, and the offline geometry evaluation over it."""
import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseArray, PoseStamped
from sensor_msgs.msg import Image

from omni_common.bag_io import BagError, BagWriter
from omni_lab import evaluation, offline_eval
from omni_lab.bag_truth import cdr_header_stamp_ns, read_ground_truth
from omni_common.angles import yaw_to_quaternion
from omni_localizer.pose_solver import PoseSolver
from synthetic import LENS_HEIGHT, PAPER_BEACONS, lens_model, render_pixels


def _waypoint_trajectory(experiment, mirror=False, steps=6):
    """Straight segments through the paper's waypoints (heading interpolated), 10 Hz."""
    actual = np.array(evaluation.PAPER_TABLES[experiment]['actual'], dtype=float)
    actual[:, 2] = np.radians(actual[:, 2])
    poses, waypoint_index = [], []
    for i in range(len(actual) - 1):
        turn = (actual[i + 1, 2] - actual[i, 2] + math.pi) % (2 * math.pi) - math.pi
        for s in range(steps):
            f = s / steps
            if s == 0:
                waypoint_index.append(len(poses))
            poses.append([*(actual[i, :2] + f * (actual[i + 1, :2] - actual[i, :2])),
                          actual[i, 2] + f * turn])
    waypoint_index.append(len(poses))
    poses.append(actual[-1])
    poses = np.array(poses)
    poses[:, 2] = (poses[:, 2] + math.pi) % (2 * math.pi) - math.pi
    if mirror:
        poses = poses * [1.0, -1.0, -1.0]
    return poses, waypoint_index


def _stamp(ns):
    return Time(sec=int(ns // 10**9), nanosec=int(ns % 10**9))


def _pose_stamped(stamp, pose):
    msg = PoseStamped()
    msg.header.stamp, msg.header.frame_id = stamp, 'map'
    msg.pose.position.x, msg.pose.position.y = float(pose[0]), float(pose[1])
    q = msg.pose.orientation
    q.x, q.y, q.z, q.w = yaw_to_quaternion(pose[2])
    return msg


def write_bag(path, poses, waypoint_index, drop_pixels_at=()):
    pixels = render_pixels(lens_model(), poses)
    stamps = 5_000_000_000 + np.arange(len(poses), dtype=np.int64) * 100_000_000
    with BagWriter(path) as bag:
        for i, (ns, pose) in enumerate(zip(stamps, poses)):
            stamp = _stamp(ns)
            image = Image(height=2, width=2, encoding='bgr8', step=6, data=bytes(12))
            image.header.stamp, image.header.frame_id = stamp, 'omni_camera_optical_frame'
            bag.write('/omni/image_raw', int(ns), image)
            bag.write('/ground_truth/pose', int(ns), _pose_stamped(stamp, pose))
            if i in waypoint_index:
                bag.write('/ground_truth/waypoint', int(ns), _pose_stamped(stamp, pose))
            array = PoseArray()
            array.header = image.header
            for u, v in pixels[i]:
                p = Pose()
                p.position.x, p.position.y = float(u), float(v)
                p.position.z = 0.0 if i in drop_pixels_at else 1.0
                array.poses.append(p)
            bag.write('/ground_truth/beacon_pixels', int(ns), array)
    return stamps


def test_cdr_header_stamp():
    from rclpy.serialization import serialize_message
    image = Image()
    image.header.stamp = Time(sec=1234, nanosec=5678)
    assert cdr_header_stamp_ns(serialize_message(image)) == 1234 * 10**9 + 5678
    with pytest.raises(ValueError):
        cdr_header_stamp_ns(b'\x00\x01')


@pytest.mark.parametrize('mirror', [False, True])
def test_offline_geometry_evaluation_on_a_synthetic_bag(tmp_path, mirror):
    poses, waypoint_index = _waypoint_trajectory(1, mirror=mirror)
    stamps = write_bag(tmp_path / 'bag', poses, waypoint_index, drop_pixels_at=(3,))
    truth = read_ground_truth(tmp_path / 'bag')
    np.testing.assert_array_equal(truth.frame_stamps, stamps)
    np.testing.assert_allclose(truth.truth, poses, atol=1e-12)
    assert truth.has_waypoints and len(truth.waypoints) == 8
    assert truth.beacon_pixels.shape == (len(poses), 2, 3)

    solver = PoseSolver(PAPER_BEACONS, LENS_HEIGHT)
    model = lens_model()
    exact = offline_eval.solve_ground_truth_pixels(truth, solver, model)
    assert len(exact.stamps) == len(poses) - 1 and exact.rejected == {'too_few_beacons': 1}
    summary, actual, localized = offline_eval.evaluate(truth, exact)
    assert summary['frames'] == len(poses) and summary['poses'] == len(poses) - 1
    assert summary['position_error_max_m'] < 1e-6 and summary['heading_error_max_deg'] < 1e-5
    np.testing.assert_allclose(localized, actual, atol=1e-5)

    noisy = offline_eval.solve_ground_truth_pixels(truth, solver, model, pixel_sigma=0.3, seed=1)
    summary, actual, localized = offline_eval.evaluate(truth, noisy)
    # errors follow the propagated covariance: mean squared Mahalanobis distance ~ 3 (x, y, yaw)
    index = np.searchsorted(truth.truth_stamps, noisy.stamps)
    error = noisy.poses - truth.truth[index]
    error[:, 2] = (error[:, 2] + math.pi) % (2 * math.pi) - math.pi
    mahalanobis2 = np.einsum('pi,pij,pj->p', error, np.linalg.inv(noisy.covariances), error)
    tolerance = 3.0 * math.sqrt(6.0 / len(mahalanobis2))     # 3 sigma of a chi2(3) sample mean
    assert abs(mahalanobis2.mean() - 3.0) < tolerance
    # far from the beacons 0.3 px of centre noise is already ~1 cm: the trackers must do better
    assert 0.004 < summary['position_error_mean_m'] < 0.025
    assert summary['heading_error_mean_deg'] < 0.5
    table = evaluation.format_paper_table(actual, localized, 'Experiment 1')
    assert table.count('Actual Coordinates') == 2


def test_bag_without_ground_truth_is_refused(tmp_path):
    with BagWriter(tmp_path / 'bag') as bag:
        image = Image(height=1, width=1, encoding='bgr8', step=3, data=bytes(3))
        bag.write('/omni/image_raw', 1, image)
    with pytest.raises(BagError, match='/ground_truth/pose'):
        read_ground_truth(tmp_path / 'bag')
    with pytest.raises(BagError, match='no such file'):
        read_ground_truth(tmp_path / 'missing')
