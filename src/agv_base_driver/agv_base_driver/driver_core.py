"""
The base driver's logic without ROS or a serial port: link state, watchdog, commands, odometry.

The node feeds it bytes and wall-clock seconds and writes the bytes it returns; everything that
decides what the robot does lives here so it can be tested offline against ``FirmwareModel``.
"""
import math
from dataclasses import dataclass

from agv_base_driver import protocol as p
from agv_base_driver.kinematics import CommandShaper, DiffDriveGeometry, WheelOdometry, tick_delta
from agv_base_driver.robot_parameters import SERVO_PARAMETERS, WHEEL_GEOMETRY_PARAMETERS
from omni_common.params import ParamSpec, defaults_from

DISCONNECTED = 'disconnected'  # port not open
HANDSHAKE = 'handshake'  # port open, waiting for the controller's Version
CONNECTED = 'connected'
SILENT = 'silent'  # handshake done once, but no valid frame for link_timeout


# The base_driver node declares these (with the robot_parameters tables); DriverConfig takes its
# defaults from them.
DRIVER_PARAMETERS = [
    ParamSpec('max_linear_velocity', 1.0, 'forward/backward speed limit (m/s)', 0.0, 10.0),
    ParamSpec('max_angular_velocity', 2.0, 'turn rate limit (rad/s)', 0.0, 20.0),
    ParamSpec('max_linear_acceleration', 1.0,
              'linear acceleration limit (m/s^2); 0 = no ramp', 0.0, 50.0),
    ParamSpec('max_angular_acceleration', 3.0,
              'angular acceleration limit (rad/s^2); 0 = no ramp', 0.0, 100.0),
    ParamSpec('max_wheel_speed', 20.0,
              'wheel speed limit, both wheels scaled to keep the curvature (rad/s)', 0.1, 1000.0),
    ParamSpec('command_rate', 20.0, 'rate wheel commands are sent to the controller (Hz)',
              5.0, 500.0),
    ParamSpec('cmd_vel_timeout', 0.5, 'send zero velocity when cmd_vel is older than this (s); '
              '0 disables the watchdog', 0.0, 60.0),
    ParamSpec('heartbeat_rate', 5.0, 'heartbeat frames per second', 0.5, 100.0),
    ParamSpec('link_timeout', 0.5,
              'no valid frame for this long = link lost, diagnostics ERROR (s)', 0.05, 10.0),
    ParamSpec('wheel_variance_per_meter', 1e-4, 'wheel travel variance per metre rolled (m^2/m), '
              'drives the odom covariance', 0.0, 1.0),
    ParamSpec('wheel_speed_variance', 1e-4, 'wheel speed measurement variance ((rad/s)^2)',
              0.0, 100.0),
    ParamSpec('auto_enable', True, 'enable the drive after each handshake'),
    ParamSpec('servo_min_angle', -0.5 * math.pi, 'servo lower limit (rad)', -math.pi, math.pi),
    ParamSpec('servo_max_angle', 0.5 * math.pi, 'servo upper limit (rad)', -math.pi, math.pi),
]


@dataclass
@defaults_from(WHEEL_GEOMETRY_PARAMETERS + DRIVER_PARAMETERS + SERVO_PARAMETERS)
class DriverConfig:
    wheel_radius: float
    track_width: float
    ticks_per_rev: int
    max_linear_velocity: float
    max_angular_velocity: float
    max_linear_acceleration: float
    max_angular_acceleration: float
    max_wheel_speed: float
    command_rate: float           # Hz
    cmd_vel_timeout: float        # 0 disables the watchdog
    heartbeat_rate: float         # Hz
    link_timeout: float
    handshake_retry: float = 0.3
    wheel_variance_per_meter: float
    wheel_speed_variance: float
    auto_enable: bool
    servo_count: int
    servo_min_angle: float
    servo_max_angle: float

    @property
    def geometry(self):
        return DiffDriveGeometry(self.wheel_radius, self.track_width, self.ticks_per_rev)

    @property
    def command_period(self):
        return 1.0 / self.command_rate

    @property
    def heartbeat_period(self):
        return 1.0 / self.heartbeat_rate


class DriverCore:
    def __init__(self, config=None):
        self.config = config or DriverConfig()
        c = self.config
        self.geometry = c.geometry
        self.shaper = CommandShaper(self.geometry, c.max_linear_velocity, c.max_angular_velocity,
                                    c.max_linear_acceleration, c.max_angular_acceleration,
                                    c.max_wheel_speed)
        self.odometry = WheelOdometry(self.geometry, c.wheel_variance_per_meter,
                                      c.wheel_speed_variance)
        self.encoder = p.FrameEncoder()
        self.decoder = p.FrameDecoder()
        self.state = DISCONNECTED
        self.version = None
        self.incompatible = None  # a Version with a protocol we do not speak
        self.status = None
        self.ranges = None
        self.cmd = (0.0, 0.0)
        self.cmd_time = None
        self.wheel_command = (0.0, 0.0)
        self.estop_requested = False
        self.enabled_requested = c.auto_enable
        self.frames_sent = 0
        self.connects = 0
        self.encoder_jumps = 0
        self.invalid_telemetry = 0  # CRC-valid frames carrying NaN/inf: a firmware bug, not noise
        self._last_rx = None
        self._last_control = None
        self._last_heartbeat = -math.inf
        self._last_handshake = -math.inf
        self._last_ticks = None  # (boot_id, time_ms, left, right)
        self._pending = []
        self._start = None

    # ---- link events -------------------------------------------------------------------------
    def on_connected(self, now):
        """Port just opened: start the handshake. Returns bytes to write."""
        self.state = HANDSHAKE
        self.decoder.reset()
        self.version = None
        self._last_rx = now
        self._last_handshake = now
        return self._frame(p.VersionRequest())

    def on_disconnected(self):
        self.state = DISCONNECTED
        self.decoder.reset()
        self.version = None
        self.shaper.stop()

    def link_state(self, now):
        if self.state == CONNECTED and now - self._last_rx > self.config.link_timeout:
            self.state = SILENT
        return self.state

    def receive(self, data, now):
        """Decode incoming bytes; returns the list of decoded messages (after applying them)."""
        messages = []
        for frame in self.decoder.feed(data):
            self._last_rx = now
            message = frame.message
            if not _finite_fields(message):
                self.invalid_telemetry += 1
                continue
            if isinstance(message, p.Version):
                self._on_version(message)
            elif self.version is None:
                continue  # telemetry before the handshake: counters may be from an old boot
            elif isinstance(message, p.Encoders):
                self._on_encoders(message)
            elif isinstance(message, p.Status):
                self.status = message
                self._enforce_drive_state(message)
            elif isinstance(message, p.Ranges):
                self.ranges = message
            else:
                continue  # host->controller types echoed back: ignore
            if self.state == SILENT:
                self.state = CONNECTED
            messages.append(message)
        return messages

    def _on_version(self, version):
        if version.protocol != p.PROTOCOL_VERSION:
            self.version = None
            self.state = HANDSHAKE
            self.incompatible = version
            return
        if self._last_ticks is not None and self._last_ticks[0] != version.boot_id:
            self._last_ticks = None  # controller rebooted: its counters restarted
        self.version = version
        self.state = CONNECTED
        self.connects += 1
        self._pending.append(self._drive_state_message())

    def _on_encoders(self, enc):
        boot = self.version.boot_id
        if self._last_ticks is not None and self._last_ticks[0] == boot:
            _, last_ms, last_left, last_right = self._last_ticks
            elapsed = ((enc.time_ms - last_ms) & 0xFFFFFFFF) / 1000.0
            d_left = tick_delta(enc.left_ticks, last_left)
            d_right = tick_delta(enc.right_ticks, last_right)
            # More travel than the wheels can physically do in the elapsed time is a glitch.
            limit = 2.0 * self.config.max_wheel_speed * max(elapsed, 0.02) \
                * self.geometry.ticks_per_rev / (2.0 * math.pi) + 4
            if abs(d_left) > limit or abs(d_right) > limit or elapsed > 3600.0:
                self.encoder_jumps += 1
            else:
                self.odometry.update_ticks(d_left, d_right)
        self.odometry.set_wheel_speeds(enc.left_speed, enc.right_speed)
        self._last_ticks = (boot, enc.time_ms, enc.left_ticks, enc.right_ticks)

    def _drive_state_message(self):
        if self.estop_requested:
            return p.Enable(p.DRIVE_ESTOP)
        return p.Enable(p.DRIVE_ENABLED if self.enabled_requested else p.DRIVE_DISABLED)

    def _enforce_drive_state(self, status):
        wanted = self._drive_state_message().state
        if status.drive_state != wanted:
            self._pending.append(p.Enable(wanted))

    # ---- inputs ------------------------------------------------------------------------------
    def set_cmd_vel(self, v, w, now):
        """Take a velocity command; return False (and ignore it) for a non-finite one."""
        if not (math.isfinite(v) and math.isfinite(w)):
            return False
        self.cmd = (float(v), float(w))
        self.cmd_time = now
        return True

    def set_estop(self, active):
        if active != self.estop_requested:
            self.estop_requested = active
            self._pending.append(self._drive_state_message())

    def set_servo(self, servo_id, angle):
        """Queue a servo command; returns an error string for a bad request, else None."""
        c = self.config
        if not 0 <= servo_id < c.servo_count:
            return 'servo id %d outside 0..%d' % (servo_id, c.servo_count - 1)
        if not math.isfinite(angle):
            return 'servo angle is not finite'
        angle = min(max(angle, c.servo_min_angle), c.servo_max_angle)
        self._pending.append(p.ServoCommand(servo_id, float(angle)))
        return None

    def cmd_age(self, now):
        return math.inf if self.cmd_time is None else now - self.cmd_time

    def watchdog_tripped(self, now):
        timeout = self.config.cmd_vel_timeout
        return timeout > 0.0 and self.cmd_age(now) > timeout or self.cmd_time is None

    # ---- periodic output ---------------------------------------------------------------------
    def control_step(self, now):
        """Return the bytes to send now (called every command period)."""
        c = self.config
        dt = 0.0 if self._last_control is None else min(max(now - self._last_control, 0.0),
                                                        2.0 * c.command_period)
        self._last_control = now
        if self._start is None:
            self._start = now
        state = self.link_state(now)
        out = bytearray()
        if state == DISCONNECTED:
            self.shaper.stop()
            return bytes(out)
        if state == HANDSHAKE:
            self.shaper.stop()
            if now - self._last_handshake >= c.handshake_retry:
                self._last_handshake = now
                out += self._frame(p.VersionRequest())
            return bytes(out)
        for message in self._pending:
            out += self._frame(message)
        self._pending.clear()
        if self.watchdog_tripped(now) or self.estop_requested or not self.enabled_requested:
            left, right = self.shaper.stop()
        else:
            left, right = self.shaper.step(self.cmd[0], self.cmd[1], dt)
        self.wheel_command = (left, right)
        out += self._frame(p.WheelVelocity(left, right))
        if now - self._last_heartbeat >= c.heartbeat_period:
            self._last_heartbeat = now
            out += self._frame(p.Heartbeat(int((now - self._start) * 1000.0) & 0xFFFFFFFF))
        return bytes(out)

    def watchdog_step(self, now):
        """
        Return a zero command the moment the watchdog trips (b'' otherwise).

        Called often (every serial poll), instead of waiting up to one command period for the
        next control_step.
        """
        if self.state in (CONNECTED, SILENT) and self.wheel_command != (0.0, 0.0) \
                and self.watchdog_tripped(now):
            self.wheel_command = self.shaper.stop()
            return self._frame(p.WheelVelocity(0.0, 0.0))
        return b''

    def stop_frames(self):
        """Return what to send on shutdown: zero wheel speeds, then disable the drive."""
        self.shaper.stop()
        self.wheel_command = (0.0, 0.0)
        return self._frame(p.WheelVelocity(0.0, 0.0)) + self._frame(p.Enable(p.DRIVE_DISABLED))

    def _frame(self, message):
        self.frames_sent += 1
        return self.encoder.encode(message)


def _finite_fields(message):
    return all(math.isfinite(v) for v in vars(message).values() if isinstance(v, float))
