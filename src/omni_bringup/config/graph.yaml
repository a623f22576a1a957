# Whole-graph parameters of the omni-vision localization graph (the paper's setup, §6).
#   ros2 launch omni_bringup omni_graph.launch.py params_file:=<this file>
#   ros2 run omni_lab bag_eval BAG --params <this file>
# The /** section is read by every node that declares those names, so the beacon map, the lens
# height and the camera model are set once. Each package's config/*.yaml lists every parameter
# of its nodes with its default; only what a deployment usually changes is repeated here.
/**:
  ros__parameters:
    beacon_names: [a, b]
    beacon_positions: [0.0, 0.0, 2.43, 1.67, 0.0, 2.46]   # m, x y z per beacon in map
    beacon_radii: [0.08]                                   # m, one for all or one per beacon
    lens_height: 0.88                                      # m above the floor
    # how the lens sits on the robot (calibrate_mounting estimates them from a short drive)
    lens_offset_x: 0.0                                     # m, lens centre ahead of base_link
    lens_offset_y: 0.0                                     # m, lens centre left of base_link
    lens_roll_deg: 0.0                                     # optical axis tilt about base +x
    lens_pitch_deg: 0.0                                    # optical axis tilt about base +y
    image_yaw_deg: 0.0                                     # image up direction from base +x
    calibration_file: ''                                   # from `calibrate`; empty: camera_* below
    camera_f: 236.0                                        # px/rad
    camera_cx: 403.7
    camera_cy: 396.2
    camera_k: [0.018, -0.0021]
    image_width: 800
    image_height: 800
    beacon_colours: [40.0, 40.0, 220.0, 220.0, 90.0, 30.0]   # BGR per beacon: A red, B blue
    frame_prefix: ''                                       # the robot's frames: 'agv1/' -> agv1/base_link

/**/beacon_detector:
  ros__parameters:
    use_geometry: true

/**/beacon_tracker_a:
  ros__parameters:
    beacon_name: a
    beacon_colour: [40.0, 40.0, 220.0]
    n_particles: 500
    seed: 0

/**/beacon_tracker_b:
  ros__parameters:
    beacon_name: b
    beacon_colour: [220.0, 90.0, 30.0]
    n_particles: 500
    seed: 1

/**/localizer:
  ros__parameters:
    map_frame: map
    path_max_length: 2000
    path_period: 1.0

/**/rectifier:
  ros__parameters:
    rect_width: 640
    rect_height: 640
    rect_fov_deg: 120.0
