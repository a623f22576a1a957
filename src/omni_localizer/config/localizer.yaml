# Default parameters of the `localizer` node: the paper's setup (§6).
#   install/omni_localizer/lib/omni_localizer/localizer --ros-args --params-file <this file>
/**/localizer:
  ros__parameters:
    beacon_names: [a, b]
    # x, y, z per beacon in map (m): A at the origin, B 1.67 m along +X
    beacon_positions: [0.0, 0.0, 2.43, 1.67, 0.0, 2.46]
    # beacon sphere radius (m; one for all or one per beacon): their images are centred off
    # the images of their centres
    beacon_radii: [0.08]
    lens_height: 0.88
    # empty: the camera_* values below (the simulator's true lens) until a calibration exists
    calibration_file: ''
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
    pixel_sigma_floor: 0.005                # px, every direction: the pixel grid
    pixel_sigma_radial: 0.010               # px, along the image radius: the lens model's error
    pixel_sigma_radial_length: 50.0         # px: radii this far apart err alike by exp(-1/2)
    exposure_time: 0.010                    # s: an accelerating image is centred a T^2/24 off
    pixel_sigma_per_acceleration: 4.2e-6    # s^2: what is left of that correction, T^2 / 24
    pixel_sigma_per_speed: 5.0e-5           # s, along the image velocity: 0.5 % of the streak
    max_track_sigma: 1.0                    # px: a less precise track is not solved with
    default_pixel_sigma: 1.0
    min_incidence_deg: 2.0
    max_incidence_deg: 80.0
    range_gap_tolerance: 0.05
    consistency_p_value: 1.0e-06
    max_position_std: 0.25
    max_yaw_std_deg: 5.0
    sync_timeout: 0.3
    sync_max_pending: 50
    path_max_length: 2000
    path_period: 1.0
    path_jump_back: 1.0
    max_stamp_future: 60.0
    map_frame: map
    integrity_p_value: 0.001
    max_speed: 2.5
    max_yaw_rate: 7.0
    motion_gap: 0.5
    min_track_confidence: 0.0
    publish_rejected: false
