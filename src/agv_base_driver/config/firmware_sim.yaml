# Default parameters of firmware_sim; each line: value  # description [range].
# Load with: firmware_sim --ros-args --params-file config/firmware_sim.yaml
/**/firmware_sim:
  ros__parameters:
    link_path: ''  # symlink created to the pty slave (the driver's port); empty: none
    seed: 0  # seed of every random process (noise, faults) [range 0 .. 2147483647]
    loop_rate: 200.0  # firmware main loop rate (Hz) [range 20.0 .. 2000.0]
    truth_rate: 50.0  # rate of the ground-truth topics (Hz) [range 1.0 .. 500.0]
    encoder_rate: 50.0  # Encoders frame rate (Hz) [range 1.0 .. 500.0]
    status_rate: 5.0  # Status frame rate (Hz) [range 0.5 .. 100.0]
    ranges_rate: 10.0  # Ranges frame rate (Hz) [range 0.5 .. 100.0]
    wheel_radius: 0.075  # wheel radius (m) [range 0.01 .. 1.0]
    track_width: 0.4  # distance between the wheel contact points (m) [range 0.05 .. 5.0]
    ticks_per_rev: 4096  # encoder ticks per wheel revolution (after quadrature) [range 1 .. 10000000]
    motor_time_constant: 0.03  # wheel speed loop time constant (s) [range 0.001 .. 2.0]
    max_wheel_acceleration: 200.0  # wheel angular acceleration limit (rad/s^2) [range 0.1 .. 100000.0]
    max_wheel_speed: 30.0  # firmware clamp on wheel set-points (rad/s) [range 0.1 .. 1000.0]
    cmd_timeout: 0.2  # motors stop when no wheel command arrived for this long (s) [range 0.01 .. 10.0]
    battery_full_voltage: 25.2  # battery open-circuit voltage when full (V) [range 1.0 .. 100.0]
    battery_empty_voltage: 21.0  # battery open-circuit voltage when empty (V) [range 0.5 .. 100.0]
    battery_capacity_ah: 20.0  # battery capacity (Ah) [range 0.01 .. 1000.0]
    battery_initial_charge: 0.9  # state of charge at start (0..1) [range 0.0 .. 1.0]
    battery_internal_resistance: 0.05  # battery internal resistance (ohm) [range 0.0 .. 10.0]
    idle_current: 0.8  # electronics current draw (A) [range 0.0 .. 100.0]
    current_per_rad_s: 0.15  # motor current per rad/s of wheel speed (A) [range 0.0 .. 100.0]
    battery_low_voltage: 22.5  # battery_low fault below this voltage (V) [range 0.0 .. 100.0]
    battery_critical_voltage: 21.8  # battery_critical fault below this voltage (V) [range 0.0 .. 100.0]
    room: [-2.0, 4.0, -1.5, 5.0]  # walls the ultrasonic sensors see: x_min, x_max, y_min, y_max in map (m) [range -1000.0 .. 1000.0]
    range_min: 0.02  # ultrasonic minimum range (m) [range 0.0 .. 10.0]
    range_max: 4.0  # ultrasonic maximum range (m) [range 0.05 .. 60.0]
    range_noise: 0.003  # ultrasonic noise, 1 sigma (m) [range 0.0 .. 1.0]
    range_field_of_view: 0.5  # ultrasonic cone full angle in which obstacles echo (rad) [range 0.01 .. 3.14]
    bumper_width: 0.4  # length of the front/rear bumper bars, centred on the front/rear sensors (m) [range 0.0 .. 5.0]
    obstacles: [0.0, 0.0, 0.0]  # obstacle discs in map seen by the ultrasonics and bumpers: x, y, radius per disc (m; radius 0 = empty slot); live [range -1000.0 .. 1000.0]
    servo_count: 2  # number of servo channels [range 0 .. 16]
    initial_pose: [0.0, 0.0, 0.0]  # true start pose x (m), y (m), yaw (rad) in map [range -1000.0 .. 1000.0]
    fault.garbage_rate: 0.0  # random garbage bursts per second on the wire [range 0.0 .. 1000.0]
    fault.crc_error_probability: 0.0  # probability an outgoing frame gets a byte flipped [range 0.0 .. 1.0]
    fault.drop_probability: 0.0  # probability an outgoing frame is dropped [range 0.0 .. 1.0]
    fault.delay: 0.0  # extra latency of every outgoing frame (s) [range 0.0 .. 10.0]
    fault.frozen: false  # firmware stops talking (hung) while true
    fault.stall_left: false  # left wheel mechanically blocked while true
    fault.stall_right: false  # right wheel mechanically blocked while true
    plugged: true  # false = cable pulled: pty closed and symlink removed
