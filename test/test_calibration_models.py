"""
Issue 12.2: every node that reads a calibration file handles every model, not only the polynomial.

A double-sphere calibration file (the model ``calibrate`` picks for some lenses) goes to the
rectifier, the detector, both trackers and the localizer, started as separate processes with the
whole-graph parameters. Frames rendered by the simulator through that very lens, of the robot
standing at a known pose, go in: the localizer's /agv/pose must be that pose (the detector and
trackers found the beacons in the double-sphere image, the localizer turned their pixels into
rays with the file's model), and the rectifier unwraps the frames with it and announces the model
in /omni/camera_info.
"""
import math

import numpy as np
from geometry_msgs.msg import PoseWithCovarianceStamped
from sensor_msgs.msg import CameraInfo, Image

from omni_calib.calibration_file import save_calibration
from omni_calib.double_sphere import DoubleSphereModel
from omni_common.angles import quaternion_to_yaw, wrap_angle
from omni_common.image_codec import bgr_to_image
from omni_common.qos import RELIABLE_QOS, SENSOR_QOS
from omni_common.stamps import ns_to_stamp
from omni_testing.graph_probe import spin_until

POSE = (1.21, 0.93, 0.6)       # x, y (m), yaw (rad) in the map frame


def test_a_double_sphere_calibration_file_works_in_every_node(node_processes, ros_node, tmp_path):
    from omni_bringup import graph
    from omni_sim.lens_families import STRESS_LENS
    from omni_sim.renderer import Renderer
    from omni_sim.scene import Scene, load_scene
    model = DoubleSphereModel(STRESS_LENS['f'], STRESS_LENS['f'], STRESS_LENS['cx'],
                              STRESS_LENS['cy'], STRESS_LENS['xi'], STRESS_LENS['alpha'],
                              STRESS_LENS['width'], STRESS_LENS['height'],
                              math.radians(STRESS_LENS['max_incidence_deg']))
    calibration = str(tmp_path / 'double_sphere.yaml')
    save_calibration(calibration, model)
    scene = load_scene().to_dict()
    scene['camera'] = dict(STRESS_LENS)
    renderer = Renderer(Scene(scene))
    frames = [renderer.render(*POSE, t=0.1 * i) for i in range(4)]   # noise differs per frame

    poses, infos = [], []
    ros_node.create_subscription(PoseWithCovarianceStamped, '/agv/pose', poses.append,
                                 RELIABLE_QOS)
    ros_node.create_subscription(CameraInfo, '/omni/camera_info', infos.append, SENSOR_QOS)
    rectified = []
    for topic in ('/omni/image_rect', '/omni/image_panorama'):
        ros_node.create_subscription(Image, topic, lambda m, t=topic: rectified.append(t),
                                     SENSOR_QOS)
    images = ros_node.create_publisher(Image, '/omni/image_raw', SENSOR_QOS)
    params_file = graph.default_params_file()
    for node in graph.graph_nodes(**{graph.WITH_RECTIFIER: True}):
        node_processes.start_graph_node(node, graph.node_parameters(node, params_file,
                                                                    calibration=calibration))
    # rectifier, detector and both trackers take images
    assert spin_until(ros_node, lambda: images.get_subscription_count() >= 4, 120), \
        node_processes.dump_logs()
    start = ros_node.get_clock().now().nanoseconds
    sent = [0]

    def publish():
        stamp = ns_to_stamp(start + sent[0] * 100_000_000)
        images.publish(bgr_to_image(frames[sent[0] % len(frames)], stamp,
                                    'omni_camera_optical_frame'))
        sent[0] += 1
    ros_node.create_timer(0.2, publish)
    assert spin_until(ros_node, lambda: len(poses) >= 5 and infos and len(set(rectified)) == 2,
                      180), (
        sent, len(poses), node_processes.dump_logs())
    assert infos[-1].distortion_model == 'double_sphere'
    assert list(infos[-1].d) == [STRESS_LENS['xi'], STRESS_LENS['alpha']]
    last = poses[-3:]
    errors = [math.hypot(p.pose.pose.position.x - POSE[0], p.pose.pose.position.y - POSE[1])
              for p in last]
    headings = [abs(wrap_angle(quaternion_to_yaw(p.pose.pose.orientation) - POSE[2]))
                for p in last]
    assert max(errors) < 0.02 and math.degrees(max(headings)) < 1.0, (errors, headings)
    assert all(proc.alive() for proc in node_processes.processes), node_processes.dump_logs()
    assert np.isfinite([p.pose.covariance[0] for p in last]).all()
