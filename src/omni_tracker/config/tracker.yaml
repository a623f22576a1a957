# omni_tracker defaults: the paper's two beacons (A red, B blue). Load with
#   beacon_detector --ros-args --params-file config/tracker.yaml
#   beacon_tracker --ros-args -r __node:=beacon_tracker_a --params-file config/tracker.yaml
/**/beacon_detector:
  ros__parameters:
    beacon_names: [a, b]
    beacon_colours: [40.0, 40.0, 220.0, 220.0, 90.0, 30.0]   # BGR per beacon
    initial_pixels: [-1.0, -1.0, -1.0, -1.0]                 # unknown
    image_topic: omni/image_raw
    min_radius: 2.0
    max_radius: 30.0
    mask_threshold: 0.35
    hough_accumulator: 8.0
    hough_canny: 100.0
    min_score: 0.3
    prior_sigma: 60.0
    status_timeout: 1.0
    use_geometry: true                 # candidates must fit the beacon map (decoy rejection)
    require_geometry: true
    beacon_positions: [0.0, 0.0, 2.43, 1.67, 0.0, 2.46]      # m, x y z per beacon
    lens_height: 0.88
    calibration_file: ''               # empty: the camera_* values below
    camera_f: 236.0
    camera_cx: 403.7
    camera_cy: 396.2
    camera_k: [0.018, -0.0021]
    image_width: 800
    image_height: 800
    camera_max_incidence_deg: 92.5
    # the lens's mounting (calibrate_mounting measures it): offset in base_link (m), the
    # optical axis's roll/pitch and the image top's yaw from base +x (deg); 0 = centred, vertical
    lens_offset_x: 0.0
    lens_offset_y: 0.0
    lens_roll_deg: 0.0
    lens_pitch_deg: 0.0
    image_yaw_deg: 0.0
    geometry_pixel_sigma: 1.5
    geometry_distance_sigma: 0.05
    geometry_gate: 3.0
    anchor_max_age: 0.5
    use_prediction: true               # beacons' pixels from agv/pose (and odom)
    prediction_max_age: 0.35
    prediction_sigma: 3.0
    prediction_gate: 20.0
    prediction_gate_growth: 0.5

/**/beacon_tracker_a:
  ros__parameters:
    beacon_name: a
    beacon_colour: [40.0, 40.0, 220.0]
    image_topic: omni/image_raw
    publish_particles: false
    backfill_frames: 3
    buffer_frames: 20
    seed: 0
    n_particles: 500
    sigma_position: 1.0
    sigma_acceleration: 500.0
    sigma_scale: 0.03
    max_speed: 600.0
    likelihood_sigma: 0.12
    ring_weight: 0.5
    adapt_rate: 0.1
    adapt_threshold: 0.8
    lost_confidence: 0.5
    lost_after_frames: 2
    refine: true
    refine_feedback: 0.5
    velocity_feedback: 0.3
    motion_gate_growth: 0.5
    reinit_max_gap: 0.5
    nominal_dt: 0.1
    max_dt: 1.0
    max_stamp_future: 60.0
    beacon_names: [a, b]               # the beacon map, for the motion prediction
    beacon_positions: [0.0, 0.0, 2.43, 1.67, 0.0, 2.46]
    lens_height: 0.88
    lens_offset_x: 0.0                 # the mounting (calibrate_mounting), for the prediction
    lens_offset_y: 0.0
    lens_roll_deg: 0.0
    lens_pitch_deg: 0.0
    image_yaw_deg: 0.0
    use_prediction: true               # beacons' pixels from agv/pose (and odom)
    prediction_max_age: 0.35
    prediction_sigma: 3.0
    prediction_gate: 20.0
    prediction_gate_growth: 0.5

/**/beacon_tracker_b:
  ros__parameters:
    beacon_name: b
    beacon_colour: [220.0, 90.0, 30.0]
    image_topic: omni/image_raw
    publish_particles: false
    backfill_frames: 3
    buffer_frames: 20
    seed: 1
    n_particles: 500
    sigma_position: 1.0
    sigma_acceleration: 500.0
    sigma_scale: 0.03
    max_speed: 600.0
    likelihood_sigma: 0.12
    ring_weight: 0.5
    adapt_rate: 0.1
    adapt_threshold: 0.8
    lost_confidence: 0.5
    lost_after_frames: 2
    refine: true
    refine_feedback: 0.5
    velocity_feedback: 0.3
    motion_gate_growth: 0.5
    reinit_max_gap: 0.5
    nominal_dt: 0.1
    max_dt: 1.0
    max_stamp_future: 60.0
    beacon_names: [a, b]               # the beacon map, for the motion prediction
    beacon_positions: [0.0, 0.0, 2.43, 1.67, 0.0, 2.46]
    lens_height: 0.88
    lens_offset_x: 0.0                 # the mounting (calibrate_mounting), for the prediction
    lens_offset_y: 0.0
    lens_roll_deg: 0.0
    lens_pitch_deg: 0.0
    image_yaw_deg: 0.0
    use_prediction: true               # beacons' pixels from agv/pose (and odom)
    prediction_max_age: 0.35
    prediction_sigma: 3.0
    prediction_gate: 20.0
    prediction_gate_growth: 0.5
