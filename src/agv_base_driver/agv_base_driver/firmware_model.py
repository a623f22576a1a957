"""
Model of the motor/servo controller firmware, free of any I/O, so it is testable offline.

``FirmwareModel`` is what the microcontroller does: it answers host messages, runs two speed-
controlled wheel motors (first-order lag with an acceleration cap), counts encoder ticks, drains a
battery, measures ultrasonic ranges to the walls of a rectangular room and to round obstacles
(discs), closes its bumpers on contact, and stops the motors when
no wheel command arrived for ``cmd_timeout`` (200 ms, like linorobot2). It also integrates the
robot's true pose, which a real controller cannot know: that is the simulator's ground truth.

``FaultyLink`` sits between the model and the wire and injects transport faults: garbage bytes,
CRC errors, dropped and delayed frames, and a frozen (silent) controller.
"""
import math
from dataclasses import dataclass, field
import random

import numpy as np

from agv_base_driver import protocol as p
from agv_base_driver.kinematics import DiffDriveGeometry, integrate_arc
from omni_common.angles import TWO_PI, wrap_angle
from agv_base_driver.robot_parameters import (RANGE_SENSOR_PARAMETERS, SERVO_PARAMETERS,
                                              WHEEL_GEOMETRY_PARAMETERS)
from omni_common.params import ParamSpec, defaults_from

FIRMWARE_NAME = b'agv-fw-sim'
FIRMWARE_VERSION = (1, 2, 0)

# Ultrasonic sensor mounts in base_link: x, y, yaw (RANGE_SENSOR_NAMES order).
DEFAULT_SENSOR_MOUNTS = ((0.25, 0.0, 0.0), (0.0, 0.2, 0.5 * math.pi),
                         (0.0, -0.2, -0.5 * math.pi), (-0.25, 0.0, math.pi))


# The firmware_sim node declares these (with the robot_parameters tables); FirmwareConfig takes
# its defaults from them.
FIRMWARE_PARAMETERS = [
    ParamSpec('seed', 0, 'seed of every random process (noise, faults)', 0, 2 ** 31 - 1),
    ParamSpec('encoder_rate', 50.0, 'Encoders frame rate (Hz)', 1.0, 500.0),
    ParamSpec('status_rate', 5.0, 'Status frame rate (Hz)', 0.5, 100.0),
    ParamSpec('ranges_rate', 10.0, 'Ranges frame rate (Hz)', 0.5, 100.0),
    ParamSpec('motor_time_constant', 0.03, 'wheel speed loop time constant (s)', 0.001, 2.0),
    ParamSpec('max_wheel_acceleration', 200.0, 'wheel angular acceleration limit (rad/s^2)',
              0.1, 1e5),
    ParamSpec('max_wheel_speed', 30.0, 'firmware clamp on wheel set-points (rad/s)', 0.1, 1000.0),
    ParamSpec('cmd_timeout', 0.2, 'motors stop when no wheel command arrived for this long (s)',
              0.01, 10.0),
    ParamSpec('battery_full_voltage', 25.2, 'battery open-circuit voltage when full (V)',
              1.0, 100.0),
    ParamSpec('battery_empty_voltage', 21.0, 'battery open-circuit voltage when empty (V)',
              0.5, 100.0),
    ParamSpec('battery_capacity_ah', 20.0, 'battery capacity (Ah)', 0.01, 1000.0),
    ParamSpec('battery_initial_charge', 0.9, 'state of charge at start (0..1)', 0.0, 1.0),
    ParamSpec('battery_internal_resistance', 0.05, 'battery internal resistance (ohm)',
              0.0, 10.0),
    ParamSpec('idle_current', 0.8, 'electronics current draw (A)', 0.0, 100.0),
    ParamSpec('current_per_rad_s', 0.15, 'motor current per rad/s of wheel speed (A)',
              0.0, 100.0),
    ParamSpec('battery_low_voltage', 22.5, 'battery_low fault below this voltage (V)', 0.0, 100.0),
    ParamSpec('battery_critical_voltage', 21.8, 'battery_critical fault below this voltage (V)',
              0.0, 100.0),
    ParamSpec('room', [-2.0, 4.0, -1.5, 5.0], 'walls the ultrasonic sensors see: x_min, x_max, '
              'y_min, y_max in map (m)', -1000.0, 1000.0),
    ParamSpec('range_noise', 0.003, 'ultrasonic noise, 1 sigma (m)', 0.0, 1.0),
    ParamSpec('bumper_width', 0.40, 'length of the front/rear bumper bars, centred on the '
              'front/rear sensors (m)', 0.0, 5.0),
    ParamSpec('initial_pose', [0.0, 0.0, 0.0], 'true start pose x (m), y (m), yaw (rad) in map',
              -1000.0, 1000.0),
    # A ROS parameter cannot default to an empty list, so one radius-0 disc means "no obstacle".
    ParamSpec('obstacles', [0.0, 0.0, 0.0], 'obstacle discs in map seen by the ultrasonics and '
              'bumpers: x, y, radius per disc (m; radius 0 = empty slot); live',
              -1000.0, 1000.0, read_only=False),
]


@dataclass
@defaults_from(FIRMWARE_PARAMETERS + WHEEL_GEOMETRY_PARAMETERS + RANGE_SENSOR_PARAMETERS
               + SERVO_PARAMETERS)
class FirmwareConfig:
    wheel_radius: float
    track_width: float
    ticks_per_rev: int
    motor_time_constant: float  # speed loop response
    max_wheel_acceleration: float  # current limit
    max_wheel_speed: float
    stop_deadband: float = 0.05  # rad/s: asked to stop and slower than this -> brake to zero
    cmd_timeout: float  # without WheelVelocity -> motors stop
    stall_detect_time: float = 0.25  # s commanded but not turning -> stall fault
    battery_full_voltage: float
    battery_empty_voltage: float
    battery_capacity_ah: float
    battery_initial_charge: float
    battery_internal_resistance: float
    idle_current: float
    current_per_rad_s: float
    battery_low_voltage: float
    battery_critical_voltage: float
    room: tuple  # x_min, x_max, y_min, y_max of the walls in map (m)
    sensor_mounts: tuple = DEFAULT_SENSOR_MOUNTS
    range_min: float
    range_max: float
    range_noise: float
    range_field_of_view: float  # full cone angle in which an obstacle echoes
    bumper_travel: float = 0.01  # m: bumper closes when its sensor is this close to a wall
    bumper_width: float
    # Obstacle discs (x, y, radius rows or flat, in the same frame as the true pose); radius 0 =
    # empty slot. They echo and press bumpers but are not solid: the model never stops the wheels.
    obstacles: tuple
    servo_count: int
    servo_limit: float = 0.5 * math.pi  # rad
    servo_rate: float = 3.0  # rad/s slew
    encoder_rate: float  # Hz
    status_rate: float
    ranges_rate: float
    initial_pose: tuple
    seed: int

    @property
    def geometry(self):
        return DiffDriveGeometry(self.wheel_radius, self.track_width, self.ticks_per_rev)

    @property
    def encoder_period(self):
        return 1.0 / self.encoder_rate

    @property
    def status_period(self):
        return 1.0 / self.status_rate

    @property
    def ranges_period(self):
        return 1.0 / self.ranges_rate


def ranges_to_walls(x, y, yaw, mounts, room):
    """Distance along each sensor's axis from its mount to the room's walls (vectorised)."""
    mounts = np.asarray(mounts, dtype=float)
    c, s = math.cos(yaw), math.sin(yaw)
    px = x + c * mounts[:, 0] - s * mounts[:, 1]
    py = y + s * mounts[:, 0] + c * mounts[:, 1]
    heading = yaw + mounts[:, 2]
    dx, dy = np.cos(heading), np.sin(heading)
    x_min, x_max, y_min, y_max = room
    with np.errstate(divide='ignore', invalid='ignore'):
        tx = np.where(dx > 0, (x_max - px) / dx, np.where(dx < 0, (x_min - px) / dx, np.inf))
        ty = np.where(dy > 0, (y_max - py) / dy, np.where(dy < 0, (y_min - py) / dy, np.inf))
    return np.maximum(np.minimum(tx, ty), 0.0)


def sensor_poses(x, y, yaw, mounts):
    """World x, y, heading of each sensor (mount x, y, yaw rows in base_link), robot at pose."""
    mounts = np.asarray(mounts, dtype=float).reshape(-1, 3)
    c, s = math.cos(yaw), math.sin(yaw)
    return (x + c * mounts[:, 0] - s * mounts[:, 1], y + s * mounts[:, 0] + c * mounts[:, 1],
            yaw + mounts[:, 2])


def obstacle_array(obstacles):
    """
    Return an (N, 3) float array of x, y, radius from rows or a flat x, y, r, ... list.

    Rows with radius <= 0 (empty slots) are dropped. Raises ValueError unless the length is a
    multiple of 3 and finite.
    """
    flat = np.asarray(obstacles if obstacles is not None else (), dtype=float).ravel()
    if flat.size % 3:
        raise ValueError('obstacles must be x, y, radius per disc (got %d numbers)' % flat.size)
    if not np.all(np.isfinite(flat)):
        raise ValueError('obstacles must be finite')
    discs = flat.reshape(-1, 3)
    return discs[discs[:, 2] > 0.0]


def ranges_to_discs(x, y, yaw, mounts, field_of_view, discs):
    """
    Return the distance from each sensor to the nearest point of any disc inside its cone.

    Vectorised over sensors x discs; +inf where no disc intersects the cone. An ultrasonic's first
    echo is the nearest reflecting point anywhere in its beam, not only on the axis.
    """
    discs = obstacle_array(discs)
    px, py, heading = sensor_poses(x, y, yaw, mounts)
    if not len(discs):
        return np.full(px.shape, np.inf)
    dx = discs[None, :, 0] - px[:, None]
    dy = discs[None, :, 1] - py[:, None]
    r = discs[None, :, 2]
    centre = np.hypot(dx, dy)
    half = 0.5 * field_of_view
    off_axis = np.abs((np.arctan2(dy, dx) - heading[:, None] + math.pi) % TWO_PI - math.pi)
    # Centre inside the cone: the nearest point lies on the line to the centre.
    inside = np.maximum(centre - r, 0.0)
    # Centre outside: the nearest point in the cone is where the nearer edge ray enters the disc.
    beyond = off_axis - half
    along = centre * np.cos(beyond)
    across = centre * np.sin(beyond)
    enters = (along > 0.0) & (across <= r)
    edge = np.where(enters, along - np.sqrt(np.maximum(r * r - across * across, 0.0)), np.inf)
    distance = np.where(centre <= r, 0.0, np.where(off_axis <= half, inside, edge))
    return distance.min(axis=1)


def bumper_contacts(x, y, yaw, bumper_mounts, width, travel, discs):
    """
    Return, per bumper, whether a disc comes within ``travel`` of its bar.

    Bumpers are mount x, y, yaw rows (bar centre and outward normal); each bar is a segment
    ``width`` long across the normal.
    """
    discs = obstacle_array(discs)
    px, py, heading = sensor_poses(x, y, yaw, bumper_mounts)
    if not len(discs):
        return np.zeros(px.shape, dtype=bool)
    dx = discs[None, :, 0] - px[:, None]
    dy = discs[None, :, 1] - py[:, None]
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    ahead = c * dx + s * dy
    lateral = np.clip(-s * dx + c * dy, -0.5 * width, 0.5 * width)
    gap = np.hypot(ahead, -s * dx + c * dy - lateral) - discs[None, :, 2]
    # Only obstacles in front of the bar (or through it) press it.
    return ((gap < travel) & (ahead > -discs[None, :, 2])).any(axis=1)


@dataclass
class FirmwareState:
    time: float = 0.0
    drive_state: int = p.DRIVE_ENABLED
    target: np.ndarray = field(default_factory=lambda: np.zeros(2))  # rad/s, left/right
    speed: np.ndarray = field(default_factory=lambda: np.zeros(2))
    wheel_angle: np.ndarray = field(default_factory=lambda: np.zeros(2))  # rad, unwrapped
    last_cmd_time: float = -1e9
    stall_timer: np.ndarray = field(default_factory=lambda: np.zeros(2))
    stalled: np.ndarray = field(default_factory=lambda: np.zeros(2, dtype=bool))  # injected
    charge: float = 0.9
    current: float = 0.0
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    rx_errors: int = 0
    servo_target: np.ndarray = None
    servo_angle: np.ndarray = None


class FirmwareModel:
    def __init__(self, config=None):
        self.config = config or FirmwareConfig()
        c = self.config
        self.geometry = c.geometry
        self.rng = np.random.default_rng(c.seed)
        self.boot_id = random.Random(c.seed).getrandbits(32)
        self.state = FirmwareState(charge=c.battery_initial_charge,
                                   servo_target=np.zeros(c.servo_count),
                                   servo_angle=np.zeros(c.servo_count))
        self.state.x, self.state.y, self.state.yaw = c.initial_pose
        self.obstacles = obstacle_array(c.obstacles)
        self._next_due = {p.Encoders: 0.0, p.Status: 0.0, p.Ranges: 0.0}
        self._periods = {p.Encoders: c.encoder_period, p.Status: c.status_period,
                         p.Ranges: c.ranges_period}

    # ---- host messages ----------------------------------------------------------------------
    def handle(self, message):
        """Apply one host message; returns the messages the firmware answers with."""
        st, c = self.state, self.config
        if isinstance(message, p.WheelVelocity):
            target = np.array([message.left, message.right], dtype=float)
            if not np.all(np.isfinite(target)):
                st.rx_errors += 1
                return []
            st.last_cmd_time = st.time
            if st.drive_state == p.DRIVE_ENABLED:
                st.target = np.clip(target, -c.max_wheel_speed, c.max_wheel_speed)
        elif isinstance(message, p.Enable):
            if message.state in (p.DRIVE_DISABLED, p.DRIVE_ENABLED, p.DRIVE_ESTOP):
                st.drive_state = message.state
                if message.state != p.DRIVE_ENABLED:
                    st.target = np.zeros(2)
            else:
                st.rx_errors += 1
        elif isinstance(message, p.ServoCommand):
            if message.servo_id < c.servo_count and math.isfinite(message.angle):
                st.servo_target[message.servo_id] = np.clip(message.angle, -c.servo_limit,
                                                            c.servo_limit)
            else:
                st.rx_errors += 1
        elif isinstance(message, p.VersionRequest):
            return [self.version()]
        return []

    def set_obstacles(self, obstacles):
        """Replace the obstacle discs (rows or flat x, y, r, ...); ValueError if malformed."""
        self.obstacles = obstacle_array(obstacles)

    def count_rx_error(self, n=1):
        self.state.rx_errors += n

    def version(self):
        return p.Version(p.PROTOCOL_VERSION, *FIRMWARE_VERSION, boot_id=self.boot_id,
                         name=FIRMWARE_NAME)

    # ---- physics -----------------------------------------------------------------------------
    @property
    def cmd_timed_out(self):
        return self.state.time - self.state.last_cmd_time > self.config.cmd_timeout

    def step(self, dt):
        st, c = self.state, self.config
        if dt <= 0.0:
            return
        st.time += dt
        if self.cmd_timed_out or st.drive_state != p.DRIVE_ENABLED:
            st.target = np.zeros(2)
        # Speed loop: exact first-order response, then the current limit caps the change.
        desired = st.target + (st.speed - st.target) * math.exp(-dt / c.motor_time_constant)
        cap = c.max_wheel_acceleration * dt
        speed = st.speed + np.clip(desired - st.speed, -cap, cap)
        speed[(st.target == 0.0) & (np.abs(speed) < c.stop_deadband)] = 0.0
        speed[st.stalled] = 0.0
        if st.drive_state == p.DRIVE_ESTOP:
            speed[:] = 0.0  # brakes engaged
        mean_speed = 0.5 * (st.speed + speed)
        st.speed = speed
        d_angle = mean_speed * dt
        st.wheel_angle += d_angle
        d_left, d_right = d_angle * c.wheel_radius
        ds, dyaw = 0.5 * (d_left + d_right), (d_right - d_left) / c.track_width
        st.x, st.y, yaw = integrate_arc(st.x, st.y, st.yaw, ds, dyaw)
        st.yaw = wrap_angle(yaw)
        trying = np.abs(st.target) > 0.5
        not_turning = np.abs(st.speed) < 0.1 * np.abs(st.target)
        st.stall_timer = np.where(trying & not_turning, st.stall_timer + dt, 0.0)
        st.current = c.idle_current + c.current_per_rad_s * float(np.abs(st.speed).sum())
        st.charge = max(0.0, st.charge - st.current * dt / (3600.0 * c.battery_capacity_ah))
        step = c.servo_rate * dt
        st.servo_angle += np.clip(st.servo_target - st.servo_angle, -step, step)

    # ---- telemetry ---------------------------------------------------------------------------
    @property
    def time_ms(self):
        return int(self.state.time * 1000.0) & 0xFFFFFFFF

    @property
    def ticks(self):
        raw = np.floor(self.state.wheel_angle * self.config.ticks_per_rev
                       / TWO_PI).astype(np.int64)
        return [int(((t + 2 ** 31) % 2 ** 32) - 2 ** 31) for t in raw]  # int32 wrap

    @property
    def battery_voltage(self):
        c, st = self.config, self.state
        open_circuit = (c.battery_empty_voltage
                        + (c.battery_full_voltage - c.battery_empty_voltage) * st.charge)
        return open_circuit - st.current * c.battery_internal_resistance

    def faults(self):
        st, c = self.state, self.config
        faults = 0
        if st.drive_state == p.DRIVE_ESTOP:
            faults |= p.FAULT_ESTOP
        if self.cmd_timed_out:
            faults |= p.FAULT_CMD_TIMEOUT
        stall = st.stall_timer > c.stall_detect_time
        faults |= p.FAULT_STALL_LEFT if stall[0] else 0
        faults |= p.FAULT_STALL_RIGHT if stall[1] else 0
        voltage = self.battery_voltage
        if voltage < c.battery_low_voltage:
            faults |= p.FAULT_BATTERY_LOW
        if voltage < c.battery_critical_voltage:
            faults |= p.FAULT_BATTERY_CRITICAL
        if st.rx_errors:
            faults |= p.FAULT_RX_ERRORS
        return faults

    def encoders(self):
        left, right = self.ticks
        return p.Encoders(self.time_ms, left, right, float(self.state.speed[0]),
                          float(self.state.speed[1]))

    def status(self):
        return p.Status(self.time_ms, float(self.battery_voltage), self.faults(),
                        self.state.drive_state, self.config.servo_count,
                        self.state.rx_errors & 0xFFFF)

    def ranges(self):
        st, c = self.state, self.config
        walls = ranges_to_walls(st.x, st.y, st.yaw, c.sensor_mounts, c.room)
        discs = ranges_to_discs(st.x, st.y, st.yaw, c.sensor_mounts, c.range_field_of_view,
                                self.obstacles)
        distance = np.minimum(walls, discs)
        bumper_mounts = np.asarray(c.sensor_mounts, dtype=float)[[0, 3]]  # front, rear
        bumper_hit = walls[[0, 3]] < c.bumper_travel
        bumper_hit |= bumper_contacts(st.x, st.y, st.yaw, bumper_mounts, c.bumper_width,
                                      c.bumper_travel, self.obstacles)
        bumpers = int(bumper_hit[0]) | (int(bumper_hit[1]) << 1)  # front, rear
        measured = distance + self.rng.normal(0.0, c.range_noise, distance.shape)
        mm = np.where((measured < c.range_min) | (measured > c.range_max), p.NO_ECHO_MM,
                      np.clip(np.round(measured * 1000.0), 0, p.NO_ECHO_MM - 1)).astype(int)
        return p.Ranges(self.time_ms, bumpers, *[int(v) for v in mm])

    def telemetry(self):
        """Messages whose period has elapsed at the current model time."""
        out = []
        builders = {p.Encoders: self.encoders, p.Status: self.status, p.Ranges: self.ranges}
        for kind, due in self._next_due.items():
            if self.state.time + 1e-9 >= due:
                out.append(builders[kind]())
                period = self._periods[kind]
                # Skip ahead rather than burst if the host loop was late.
                self._next_due[kind] = max(due + period, self.state.time)
        return out


@dataclass
class LinkFaults:
    garbage_rate: float = 0.0  # random garbage bursts per second
    crc_error_probability: float = 0.0  # per outgoing frame: one byte flipped
    drop_probability: float = 0.0  # per outgoing frame: never sent
    delay: float = 0.0  # s added to every outgoing frame
    frozen: bool = False  # controller stops talking (hung firmware) but keeps running


class FaultyLink:
    """Outgoing byte scheduler applying ``LinkFaults``; ``poll(now)`` returns bytes due now."""

    def __init__(self, faults=None, seed=0):
        self.faults = faults or LinkFaults()
        self.rng = np.random.default_rng(seed)
        self._queue = []  # (due_time, bytes), kept in due order
        self._last_poll = None
        self.counts = {'sent': 0, 'dropped': 0, 'corrupted': 0, 'garbage_bursts': 0}

    def send(self, frame, now):
        f = self.faults
        if f.frozen:
            return
        if self.rng.random() < f.drop_probability:
            self.counts['dropped'] += 1
            return
        if self.rng.random() < f.crc_error_probability:
            # keep the sync so the decoder must use the CRC
            i = int(self.rng.integers(2, len(frame)))
            frame = frame[:i] + bytes((frame[i] ^ int(self.rng.integers(1, 256)),)) + frame[i + 1:]
            self.counts['corrupted'] += 1
        self.counts['sent'] += 1
        self._queue.append((now + f.delay, frame))

    def poll(self, now):
        out = bytearray()
        if self._last_poll is not None and self.faults.garbage_rate > 0.0 \
                and not self.faults.frozen:
            bursts = self.rng.poisson(self.faults.garbage_rate * max(0.0, now - self._last_poll))
            for _ in range(int(bursts)):
                out += self.rng.integers(0, 256, int(self.rng.integers(1, 32)),
                                         dtype=np.uint8).tobytes()
                self.counts['garbage_bursts'] += 1
        self._last_poll = now
        while self._queue and self._queue[0][0] <= now:
            out += self._queue.pop(0)[1]
        return bytes(out)

    def clear(self):
        self._queue.clear()


class FirmwareEndpoint:
    """The firmware as seen from its serial port: bytes in, bytes out, no I/O of its own."""

    def __init__(self, config=None, faults=None):
        self.model = FirmwareModel(config)
        self.link = FaultyLink(faults, seed=self.model.config.seed + 1)
        self.decoder = p.FrameDecoder()
        self.encoder = p.FrameEncoder()
        self._rx_errors_seen = 0

    def receive(self, data):
        for frame in self.decoder.feed(data):
            for reply in self.model.handle(frame.message):
                self.link.send(self.encoder.encode(reply), self.model.state.time)
        errors = self.decoder.stats.errors
        self.model.count_rx_error(errors - self._rx_errors_seen)
        self._rx_errors_seen = errors

    def advance(self, dt):
        """Run the firmware for ``dt`` seconds; returns the bytes it puts on the wire."""
        self.model.step(dt)
        now = self.model.state.time
        for message in self.model.telemetry():
            self.link.send(self.encoder.encode(message), now)
        return self.link.poll(now)
