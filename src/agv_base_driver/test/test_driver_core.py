"""DriverCore against FirmwareEndpoint in simulated time: no ROS, no serial port."""
import math

import numpy as np
import pytest

from agv_base_driver import protocol as p
from agv_base_driver.driver_core import CONNECTED, DriverConfig, DriverCore, SILENT
from agv_base_driver.firmware_model import (FaultyLink, FirmwareConfig, FirmwareEndpoint,
                                            FirmwareModel,
                                            LinkFaults, ranges_to_walls)
from agv_base_driver.kinematics import twist_to_wheel_speeds

DT = 0.005  # firmware loop step


class Loop:
    """Host and firmware exchanging bytes every DT of simulated time."""

    def __init__(self, driver_config=None, firmware_config=None, faults=None):
        self.core = DriverCore(driver_config or DriverConfig())
        self.fw = FirmwareEndpoint(firmware_config or FirmwareConfig(), faults)
        self.t = 0.0
        self.plugged = True
        self.fw.receive(self.core.on_connected(self.t))
        self._next_control = 0.0

    def run(self, seconds, cmd=None, every=None):
        steps = int(round(seconds / DT))
        for _ in range(steps):
            self.t += DT
            if cmd is not None:
                self.core.set_cmd_vel(*cmd, self.t)
            wire = self.fw.advance(DT)
            if self.plugged:
                self.core.receive(wire, self.t)
            if self.t + 1e-9 >= self._next_control:
                self._next_control += self.core.config.command_period
                out = self.core.control_step(self.t)
                if self.plugged:
                    self.fw.receive(out)
            if every:
                every(self)


def test_handshake_then_connected_with_version():
    loop = Loop()
    loop.run(0.1)
    assert loop.core.state == CONNECTED
    assert loop.core.version.name_str == 'agv-fw-sim'


def test_commanded_twist_gives_matching_wheel_speeds_and_odometry_within_1_percent():
    loop = Loop()
    v, w = 0.3, 0.4
    loop.run(4.0, cmd=(v, w))
    expected = twist_to_wheel_speeds(v, w, loop.core.geometry)
    np.testing.assert_allclose(loop.fw.model.state.speed, expected, rtol=1e-3)
    loop.run(1.0)  # stop (watchdog) and let the last encoder frames in
    truth = loop.fw.model.state
    odom = loop.core.odometry
    travelled = odom.distance
    assert travelled > 1.0
    assert math.hypot(odom.x - truth.x, odom.y - truth.y) < 0.01 * travelled
    assert abs(math.remainder(odom.yaw - truth.yaw, 2 * math.pi)) < 0.01 * abs(truth.yaw) + 1e-3


def test_odometry_survives_garbage_crc_errors_and_drops():
    faults = LinkFaults(garbage_rate=20.0, crc_error_probability=0.1, drop_probability=0.1)
    loop = Loop(faults=faults)
    loop.run(4.0, cmd=(0.4, -0.3))
    loop.run(0.5)
    truth, odom, stats = loop.fw.model.state, loop.core.odometry, loop.core.decoder.stats
    assert stats.crc_errors > 5 and stats.seq_gaps > 5 and stats.skipped_bytes > 100
    assert math.hypot(odom.x - truth.x, odom.y - truth.y) < 0.01 * odom.distance


def test_watchdog_zeroes_wheels_within_timeout_plus_one_period():
    config = DriverConfig(cmd_vel_timeout=0.5, command_rate=20.0)
    loop = Loop(driver_config=config)
    loop.run(2.0, cmd=(0.5, 0.0))
    t_last = loop.t
    zero_at = []
    loop.run(1.0, every=lambda lp: zero_at.append(lp.t) if not zero_at
             and np.all(lp.fw.model.state.target == 0.0) else None)
    assert zero_at and zero_at[0] - t_last <= 0.5 + 0.05 + DT


def test_watchdog_step_sends_zero_between_command_ticks():
    loop = Loop(driver_config=DriverConfig(cmd_vel_timeout=0.5, command_rate=20.0))
    loop.run(1.0, cmd=(0.5, 0.0))
    t_last = loop.t
    assert loop.core.watchdog_step(t_last + 0.49) == b''
    frame = loop.core.watchdog_step(t_last + 0.51)
    (decoded,) = p.FrameDecoder().feed(frame)
    assert decoded.message == p.WheelVelocity(0.0, 0.0)
    assert loop.core.watchdog_step(t_last + 0.52) == b''  # once, not every poll


def test_watchdog_disabled_with_zero_timeout_keeps_driving():
    loop = Loop(driver_config=DriverConfig(cmd_vel_timeout=0.0))
    loop.run(1.0, cmd=(0.3, 0.0))
    loop.run(2.0)
    assert loop.fw.model.state.speed[0] == pytest.approx(4.0, rel=1e-3)


def test_firmware_stops_by_itself_when_host_goes_quiet():
    loop = Loop()
    loop.run(1.0, cmd=(0.3, 0.0))
    loop.plugged = False
    loop.run(0.6)  # firmware timeout (0.2 s), speed loop brakes; host link timeout (0.5 s)
    assert np.all(loop.fw.model.state.speed == 0.0)
    assert loop.fw.model.faults() & p.FAULT_CMD_TIMEOUT
    assert loop.core.link_state(loop.t) == SILENT


def test_reconnect_same_boot_keeps_odometry_continuous():
    loop = Loop(driver_config=DriverConfig(cmd_vel_timeout=0.0))
    loop.run(1.0, cmd=(0.3, 0.0))
    loop.plugged = False
    loop.core.on_disconnected()
    loop.run(0.5)  # firmware keeps rolling out for a moment, then its own timeout stops it
    loop.plugged = True
    loop.fw.receive(loop.core.on_connected(loop.t))
    loop.run(1.0, cmd=(0.3, 0.0))
    loop.run(0.5)
    assert loop.core.connects == 2
    truth, odom = loop.fw.model.state, loop.core.odometry
    assert odom.x == pytest.approx(truth.x, rel=0.01)


def test_controller_reboot_resets_baseline_without_a_jump():
    loop = Loop()
    loop.run(1.5, cmd=(0.3, 0.0))
    x_before = loop.core.odometry.x
    loop.fw = FirmwareEndpoint(FirmwareConfig(seed=99))  # new boot id, counters at zero
    loop.core.on_disconnected()
    loop.fw.receive(loop.core.on_connected(loop.t))
    loop.run(1.0)
    assert loop.core.state == CONNECTED
    assert loop.core.encoder_jumps == 0
    # The new boot's counters start at zero: odometry continues from where it was, no jump.
    moved_since_reboot = loop.fw.model.state.x
    assert moved_since_reboot > 0.05
    assert loop.core.odometry.x == pytest.approx(x_before + moved_since_reboot, abs=2e-3)


def test_estop_latches_and_release_reenables():
    loop = Loop(driver_config=DriverConfig(cmd_vel_timeout=0.0))
    loop.run(1.0, cmd=(0.3, 0.0))
    loop.core.set_estop(True)
    loop.run(0.3)
    assert loop.fw.model.state.drive_state == p.DRIVE_ESTOP
    assert np.all(loop.fw.model.state.speed == 0.0)
    assert loop.fw.model.faults() & p.FAULT_ESTOP
    loop.core.set_estop(False)
    loop.run(1.0, cmd=(0.3, 0.0))
    assert loop.fw.model.state.speed[0] == pytest.approx(4.0, rel=1e-2)


def test_servo_command_clamped_and_bad_id_refused():
    loop = Loop()
    loop.run(0.1)
    assert loop.core.set_servo(5, 0.1) is not None
    assert loop.core.set_servo(1, 3.0) is None
    loop.run(1.0)
    assert loop.fw.model.state.servo_angle[1] == pytest.approx(0.5 * math.pi)


def test_frozen_controller_goes_silent_then_recovers():
    faults = LinkFaults()
    loop = Loop(faults=faults)
    loop.run(0.2)
    faults.frozen = True
    loop.run(0.6)
    assert loop.core.link_state(loop.t) == SILENT
    faults.frozen = False
    loop.run(0.1)
    assert loop.core.link_state(loop.t) == CONNECTED


def test_stall_injection_raises_stall_fault():
    loop = Loop(driver_config=DriverConfig(cmd_vel_timeout=0.0))
    loop.fw.model.state.stalled[0] = True
    loop.run(1.0, cmd=(0.3, 0.0))
    assert loop.core.status.faults & p.FAULT_STALL_LEFT
    assert not loop.core.status.faults & p.FAULT_STALL_RIGHT


def test_bad_host_frames_counted_by_firmware():
    loop = Loop()
    loop.run(0.1)
    loop.fw.receive(b'\xAA\x55\x08\x02\x00' + bytes(8) + b'\x00\x00')  # wrong CRC
    loop.run(0.3)
    assert loop.core.status.rx_errors >= 1 and loop.core.status.faults & p.FAULT_RX_ERRORS


def test_battery_drains_and_voltage_sags_under_load():
    model = FirmwareModel(FirmwareConfig(battery_initial_charge=0.5))
    v_idle = model.battery_voltage
    model.handle(p.WheelVelocity(10.0, 10.0))
    for _ in range(100):
        model.step(0.001)
        model.handle(p.WheelVelocity(10.0, 10.0))
    assert model.battery_voltage < v_idle
    assert model.state.charge < 0.5


def test_ranges_to_walls_vectorised_ground_truth():
    room = (-2.0, 4.0, -1.5, 5.0)
    mounts = ((0.25, 0.0, 0.0), (0.0, 0.2, math.pi / 2), (0.0, -0.2, -math.pi / 2),
              (-0.25, 0.0, math.pi))
    d = ranges_to_walls(1.0, 1.0, 0.0, mounts, room)
    np.testing.assert_allclose(d, [4.0 - 1.25, 5.0 - 1.2, 1.0 + 1.5 - 0.2, 1.0 + 2.0 - 0.25])
    d = ranges_to_walls(0.0, 0.0, math.pi / 2, mounts, room)  # facing +y
    np.testing.assert_allclose(d, [5.0 - 0.25, 2.0 - 0.2, 4.0 - 0.2, 1.5 - 0.25], atol=1e-12)


def test_ranges_message_no_echo_beyond_max_range():
    model = FirmwareModel(FirmwareConfig(room=(-10.0, 10.0, -0.5, 0.5), range_max=4.0))
    ranges = model.ranges()
    assert ranges.front_mm == p.NO_ECHO_MM and ranges.rear_mm == p.NO_ECHO_MM
    assert ranges.left_mm == pytest.approx(300, abs=15)


def test_faulty_link_delay_and_drop_counts():
    link = FaultyLink(LinkFaults(delay=0.1, drop_probability=0.5), seed=3)
    for i in range(100):
        link.send(p.encode_frame(p.Heartbeat(i), i), now=0.0)
    assert link.poll(0.05) == b''
    frames = p.FrameDecoder().feed(link.poll(0.1))
    assert len(frames) == link.counts['sent'] and 20 < link.counts['dropped'] < 80


def test_telemetry_with_nan_is_dropped_and_counted():
    loop = Loop()
    loop.run(0.1)
    bad = p.encode_frame(p.Encoders(0, 10 ** 6, 10 ** 6, float('nan'), 0.0), 0)
    loop.core.receive(bad, loop.t)
    assert loop.core.invalid_telemetry == 1
    assert loop.core.odometry.x == 0.0 and math.isfinite(loop.core.odometry.v)
