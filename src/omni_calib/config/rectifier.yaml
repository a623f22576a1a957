# Default parameters of the rectifier node (paper setup; the simulator's true lens as fallback).
/**/rectifier:
  ros__parameters:
    calibration_file: ''          # calibration YAML from `calibrate`; empty = camera_* below
    use_svr: false                # maps from the SVR mapping instead of the radius->angle model
    camera_f: 236.0               # px / rad
    camera_cx: 403.7              # px
    camera_cy: 396.2              # px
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
    rect_width: 640
    rect_height: 640
    rect_fov_deg: 120.0
    panorama_width: 1440
    panorama_height: 360
    panorama_min_elevation_deg: -2.5
    panorama_max_elevation_deg: 60.0
