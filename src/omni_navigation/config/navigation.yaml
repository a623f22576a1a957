# omni_navigation defaults (the paper's setup); each line: value  # description [range].
#   navigator --ros-args --params-file config/navigation.yaml  (same for pose_fusion)
/**/pose_fusion:
  ros__parameters:
    odom_topic: odom  # wheel odometry input (nav_msgs/Odometry, frame odom)
    pose_topic: agv/pose  # beacon localizer pose input (PoseWithCovarianceStamped, map)
    fused_topic: agv/pose_fused  # fused pose output (PoseWithCovarianceStamped, map)
    correction_topic: agv/map_to_odom  # map->odom correction (TransformStamped)
    map_frame: map  # global frame of the localizer pose
    odom_frame: odom  # frame of the odometry
    frame_prefix: ''  # prefix of this robot's own frames (agv1/ -> agv1/odom); map stays shared
    translation_variance_per_m: 0.0001  # odometry position variance per metre travelled (m^2/m) [range 0.0 .. 1.0]
    rotation_variance_per_rad: 0.0001  # odometry yaw variance per radian turned (rad^2/rad) [range 0.0 .. 1.0]
    yaw_variance_per_m: 0.0001  # odometry yaw variance per metre travelled (rad^2/m) [range 0.0 .. 1.0]
    position_random_walk: 1.0e-05  # position variance growth per second, even standing (m^2/s) [range 0.0 .. 1.0]
    yaw_random_walk: 1.0e-05  # yaw variance growth per second (rad^2/s) [range 0.0 .. 1.0]
    measurement_variance_floor: 1.0e-05  # variance added to every localizer pose (m^2, rad^2) [range 0.0 .. 1.0]
    default_position_variance: 0.0025  # localizer position variance when its covariance is unusable (m^2) [range 1e-08 .. 10.0]
    default_yaw_variance: 0.0012  # localizer yaw variance when its covariance is unusable (rad^2) [range 1e-08 .. 10.0]
    gate_chi2: 16.27  # Mahalanobis gate on the pose innovation (chi-square, 3 dof) [range 0.1 .. 1000000.0]
    reinit_after_rejections: 10  # consecutive gated poses after which the filter restarts from the pose [range 1 .. 1000]
    history_seconds: 2.0  # odometry history kept to apply late poses (s) [range 0.1 .. 30.0]
    max_odom_step: 0.5  # larger jumps between odometry messages are resets, not motion (m) [range 0.01 .. 100.0]
    camera_timeout: 1.0  # no accepted pose for this long -> diagnostics WARN (s) [range 0.05 .. 60.0]
    camera_only_publish_age: 0.5  # publish on pose updates when odometry is older than this (s) [range 0.01 .. 60.0]

/**/navigator:
  ros__parameters:
    initial_mode: idle  # mode at start: one of idle, remote, teach, playback, autonomous
    path_file: ''  # waypoint YAML followed in autonomous mode (empty: wait for the path topic)
    taught_path_file: taught_path.yaml  # taught path YAML: loaded at start if it exists; saves go to the next free name-N.yaml
    auto_save_taught_path: true  # save the taught path when teach mode ends
    teach_spacing: 0.05  # distance between recorded teach points (m) [range 0.005 .. 5.0]
    teach_smoothing_window: 7  # moving-average window over taught points (points, odd) [range 1 .. 101]
    pose_topic: agv/pose_fused  # robot pose in map (PoseWithCovarianceStamped)
    odom_topic: odom  # odometry, for the measured speed
    teleop_topic: cmd_vel_teleop  # hand-driving input (geometry_msgs/Twist)
    cmd_vel_topic: cmd_vel  # velocity command output (geometry_msgs/Twist)
    path_topic: navigator/path  # path input for autonomous mode (nav_msgs/Path, map)
    front_range_topics: [range/front]  # forward-looking range sensors (sensor_msgs/Range)
    rear_range_topics: [range/rear]  # backward-looking range sensors (sensor_msgs/Range)
    front_bumper_topics: [bumper/front]  # front bumpers (Range, -inf = contact)
    rear_bumper_topics: [bumper/rear]  # rear bumpers (Range, -inf = contact)
    range_timeout: 1.0  # range readings older than this are ignored (s) [range 0.05 .. 60.0]
    map_frame: map  # frame of the pose and the paths
    control_rate: 20.0  # command rate (Hz) [range 1.0 .. 200.0]
    pose_timeout: 0.5  # following stops when the pose is older than this (s) [range 0.05 .. 10.0]
    controller: pid  # path controller: pid or pure_pursuit
    max_linear_speed: 0.3  # forward speed limit while following (m/s) [range 0.01 .. 5.0]
    min_linear_speed: 0.03  # creep speed when braking for a corner or the goal (m/s) [range 0.0 .. 1.0]
    max_angular_speed: 1.0  # turn rate limit (rad/s) [range 0.05 .. 10.0]
    linear_acceleration: 0.5  # speed-up ramp and braking curve (m/s^2) [range 0.01 .. 10.0]
    kp_heading: 2.0  # heading error gain (rad/s per rad) [range 0.0 .. 50.0]
    kp_cross: 3.0  # cross-track error gain (rad/s per m) [range 0.0 .. 100.0]
    ki_cross: 0.0  # cross-track integral gain (rad/s per m s) [range 0.0 .. 100.0]
    integral_limit: 0.1  # cross-track integral clamp (m s) [range 0.0 .. 10.0]
    max_cross_correction: 0.6  # limit of the cross-track term (rad/s) [range 0.0 .. 10.0]
    lookahead: 0.3  # pure pursuit lookahead distance (m) [range 0.02 .. 5.0]
    turn_in_place_angle: 0.6  # heading error above which the robot turns on the spot (rad) [range 0.05 .. 3.2]
    corner_angle: 0.3  # path turns sharper than this are stop-and-turn corners (rad) [range 0.0 .. 3.2]
    corner_tolerance: 0.02  # a corner counts as reached this close (m) [range 0.001 .. 1.0]
    goal_tolerance: 0.05  # the goal counts as reached this close (m) [range 0.005 .. 2.0]
    stop_distance: 0.3  # obstacle nearer than this stops the robot (m) [range 0.0 .. 10.0]
    slowdown_distance: 0.8  # obstacle nearer than this slows the robot (m) [range 0.0 .. 20.0]
    teleop_max_linear_speed: 0.5  # teleop speed limit (m/s) [range 0.0 .. 5.0]
    teleop_max_angular_speed: 1.5  # teleop turn rate limit (rad/s) [range 0.0 .. 10.0]
    teleop_timeout: 0.5  # teleop older than this -> zero (watchdog, s) [range 0.05 .. 10.0]
    stop_hold_time: 0.3  # zero command held at least this long on a mode switch (s) [range 0.0 .. 10.0]
    stopped_speed: 0.02  # measured speed below which the robot counts as stopped (m/s, rad/s) [range 0.0 .. 1.0]
    max_stop_wait: 3.0  # longest wait for the robot to stop on a switch (s) [range 0.0 .. 60.0]
