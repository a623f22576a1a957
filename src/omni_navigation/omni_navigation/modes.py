"""
Operation modes of the navigator (paper §5) as a state machine (no ROS).

idle        robot held still
remote      teleop /cmd_vel_teleop passes through (with a watchdog)
teach       remote control while the localized path is recorded
playback    follow the taught path
autonomous  follow the given path (topic or waypoint file)

Every switch, even to the mode already active, first stops the robot: zero is commanded until it
has been held ``stop_hold_time`` and the measured speed is below ``stopped_speed`` (or
``max_stop_wait`` passed, e.g. without odometry). Only then does the new mode drive.
"""
import math
from dataclasses import dataclass

from omni_common.params import ParamSpec, defaults_from

IDLE = 'idle'
REMOTE = 'remote'
TEACH = 'teach'
PLAYBACK = 'playback'
AUTONOMOUS = 'autonomous'
MODES = (IDLE, REMOTE, TEACH, PLAYBACK, AUTONOMOUS)

# What drives the robot right now.
SOURCE_STOP = 'stop'
SOURCE_TELEOP = 'teleop'
SOURCE_FOLLOW = 'follow'


# The navigator node declares these; ModeConfig takes its defaults from them.
MODE_PARAMETERS = [
    ParamSpec('teleop_timeout', 0.5, 'teleop older than this -> zero (watchdog, s)', 0.05, 10.0),
    ParamSpec('stop_hold_time', 0.3,
              'zero command held at least this long on a mode switch (s)', 0.0, 10.0),
    ParamSpec('stopped_speed', 0.02,
              'measured speed below which the robot counts as stopped (m/s, rad/s)', 0.0, 1.0),
    ParamSpec('max_stop_wait', 3.0, 'longest wait for the robot to stop on a switch (s)',
              0.0, 60.0),
]


@dataclass
@defaults_from(MODE_PARAMETERS)
class ModeConfig:
    stop_hold_time: float
    stopped_speed: float
    max_stop_wait: float          # then go on anyway (e.g. no odometry)
    teleop_timeout: float


@dataclass
class Transition:
    ok: bool
    message: str
    left: str = None
    entered: str = None


class ModeMachine:
    def __init__(self, config=None, mode=IDLE, now=0.0):
        self.config = config or ModeConfig()
        if mode not in MODES:
            raise ValueError("unknown mode '%s' (one of %s)" % (mode, ', '.join(MODES)))
        self.mode = mode
        self.stopping = True  # start still, whatever the initial mode
        self.switch_time = now

    def request(self, mode, now, has_taught_path=False, has_path=False):
        """Switch to ``mode`` if its preconditions hold; the robot is stopped first."""
        if mode not in MODES:
            return Transition(False, "unknown mode '%s' (one of %s)" % (mode, ', '.join(MODES)))
        if mode == PLAYBACK and not has_taught_path:
            return Transition(False, 'no taught path: teach one first (or load taught_path_file)')
        if mode == AUTONOMOUS and not has_path:
            return Transition(False, 'no path: publish one on the path topic or set path_file')
        left = self.mode
        self.mode = mode
        self.stopping = True
        self.switch_time = now
        return Transition(True, '%s -> %s (stopping first)' % (left, mode),
                          left=left, entered=mode)

    def source(self, now, measured_speed=None, measured_turn_rate=0.0):
        """Which input drives the robot now: SOURCE_STOP, SOURCE_TELEOP or SOURCE_FOLLOW."""
        c = self.config
        if self.stopping:
            held = now - self.switch_time
            still = measured_speed is not None and abs(measured_speed) < c.stopped_speed \
                and abs(measured_turn_rate or 0.0) < c.stopped_speed
            if (held >= c.stop_hold_time and still) or held >= c.max_stop_wait:
                self.stopping = False
            else:
                return SOURCE_STOP
        if self.mode in (REMOTE, TEACH):
            return SOURCE_TELEOP
        if self.mode in (PLAYBACK, AUTONOMOUS):
            return SOURCE_FOLLOW
        return SOURCE_STOP

    def teleop_fresh(self, now, teleop_time):
        return teleop_time is not None and 0.0 <= now - teleop_time <= self.config.teleop_timeout \
            and math.isfinite(teleop_time)
