# Default parameters of base_driver; each line: value  # description [range].
# Load with: base_driver --ros-args --params-file config/base_driver.yaml
/**/base_driver:
  ros__parameters:
    port: /dev/ttyACM0  # serial device of the motor controller (a stable symlink is best)
    baudrate: 115200  # serial baud rate [range 1200 .. 4000000]
    wheel_radius: 0.075  # wheel radius (m) [range 0.01 .. 1.0]
    track_width: 0.4  # distance between the wheel contact points (m) [range 0.05 .. 5.0]
    ticks_per_rev: 4096  # encoder ticks per wheel revolution (after quadrature) [range 1 .. 10000000]
    max_linear_velocity: 1.0  # forward/backward speed limit (m/s) [range 0.0 .. 10.0]
    max_angular_velocity: 2.0  # turn rate limit (rad/s) [range 0.0 .. 20.0]
    max_linear_acceleration: 1.0  # linear acceleration limit (m/s^2); 0 = no ramp [range 0.0 .. 50.0]
    max_angular_acceleration: 3.0  # angular acceleration limit (rad/s^2); 0 = no ramp [range 0.0 .. 100.0]
    max_wheel_speed: 20.0  # wheel speed limit, both wheels scaled to keep the curvature (rad/s) [range 0.1 .. 1000.0]
    command_rate: 20.0  # rate wheel commands are sent to the controller (Hz) [range 5.0 .. 500.0]
    cmd_vel_timeout: 0.5  # send zero velocity when cmd_vel is older than this (s); 0 disables the watchdog [range 0.0 .. 60.0]
    use_stamped_cmd_vel: false  # subscribe geometry_msgs/TwistStamped instead of Twist
    heartbeat_rate: 5.0  # heartbeat frames per second [range 0.5 .. 100.0]
    link_timeout: 0.5  # no valid frame for this long = link lost, diagnostics ERROR (s) [range 0.05 .. 10.0]
    silent_reopen_timeout: 3.0  # reopen the port after the controller was silent this long (s) [range 0.1 .. 60.0]
    reconnect_initial_backoff: 0.1  # first reopen delay after a failure (s), doubled per failure [range 0.01 .. 10.0]
    reconnect_max_backoff: 1.0  # longest reopen delay (s) [range 0.01 .. 60.0]
    poll_rate: 100.0  # serial read rate (Hz) [range 10.0 .. 1000.0]
    odom_frame_id: odom  # frame of the odometry pose
    base_frame_id: base_link  # child frame of the odometry
    frame_prefix: ''  # prefix of this robot's own frames, e.g. 'agv1/' for agv1/odom, agv1/base_link and the camera and sensor frames (tf2 style); map stays shared
    wheel_variance_per_meter: 0.0001  # wheel travel variance per metre rolled (m^2/m), drives the odom covariance [range 0.0 .. 1.0]
    wheel_speed_variance: 0.0001  # wheel speed measurement variance ((rad/s)^2) [range 0.0 .. 100.0]
    auto_enable: true  # enable the drive after each handshake
    servo_count: 2  # servo channels the controller has [range 0 .. 16]
    servo_min_angle: -1.5707963267948966  # servo lower limit (rad) [range -3.141592653589793 .. 3.141592653589793]
    servo_max_angle: 1.5707963267948966  # servo upper limit (rad) [range -3.141592653589793 .. 3.141592653589793]
    range_min: 0.02  # ultrasonic minimum range (m) [range 0.0 .. 10.0]
    range_max: 4.0  # ultrasonic maximum range (m) [range 0.05 .. 60.0]
    range_field_of_view: 0.5  # ultrasonic cone full angle (rad) [range 0.01 .. 3.14]
    bumper_distance: 0.01  # bumper switch travel, a fixed-distance Range (m) [range 0.0 .. 1.0]
    battery_warn_voltage: 22.5  # diagnostics WARN below this battery voltage (V) [range 0.0 .. 100.0]
    battery_error_voltage: 21.8  # diagnostics ERROR below this battery voltage (V) [range 0.0 .. 100.0]
    diagnostics_period: 0.25  # /diagnostics publish period (s); link changes publish at once [range 0.05 .. 10.0]
