"""The pure autopilot: modes, arming refusals, takeoff/land, setpoint rules, timeouts, PX4 offboard."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_vehicle.autopilot.params import ParamTable
from sitl_vehicle.autopilot.personality import (
    Mode,
    Personality,
    px4_custom_mode,
    px4_offboard_loss_mode,
    px4_split,
)
from sitl_vehicle.autopilot.state_machine import (
    Autopilot,
    AutopilotConfig,
    FlightStack,
    TargetOutcome,
    VehicleState,
)
from sitl_vehicle.autopilot.telemetry import Home, Telemetry
from sitl_vehicle.dynamics.vehicle import Vehicle

DT = 0.02
ARM = (1.0, 0, 0, 0, 0, 0, 0)
ACCEPTED, FAILED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_FAILED
TEMPORARILY_REJECTED, UNSUPPORTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED, mavlink.MAV_RESULT_UNSUPPORTED
ARM_DISARM, TAKEOFF, LAND = (
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
    mavlink.MAV_CMD_NAV_TAKEOFF,
    mavlink.MAV_CMD_NAV_LAND,
)
LOCAL_NED, LOCAL_OFFSET_NED = mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_OFFSET_NED
BODY_NED, BODY_OFFSET_NED = mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED

# SET_POSITION_TARGET_LOCAL_NED type_mask: the ignore bits of each group.
IGNORE_POS = (
    mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
IGNORE_VEL = (
    mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
IGNORE_ACC = (
    mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)
IGNORE_YAW, IGNORE_RATE = (
    mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE,
    mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
)
POS_ONLY = IGNORE_VEL | IGNORE_ACC | IGNORE_YAW | IGNORE_RATE  # position used
VEL_ONLY = IGNORE_POS | IGNORE_ACC | IGNORE_YAW | IGNORE_RATE  # velocity used
POS_VEL_ACC = IGNORE_YAW | IGNORE_RATE  # position, velocity and acceleration used
VEL_YAW = IGNORE_POS | IGNORE_ACC | IGNORE_RATE  # velocity and yaw used
POS_ACC = IGNORE_VEL | IGNORE_YAW | IGNORE_RATE  # position and acceleration without velocity: invalid
NOTHING = IGNORE_POS | IGNORE_VEL | IGNORE_ACC | IGNORE_YAW | IGNORE_RATE  # everything ignored: invalid


class Sim:
    """An autopilot flying a real simulated vehicle, stepped in 50 Hz frames."""

    def __init__(self, personality: str = "ardupilot", ekf_delay: float = 1.0, home_alt: float = 0.0) -> None:
        self.params = ParamTable(personality, 1)
        self.ap = Autopilot(Personality(personality), self.params, AutopilotConfig(ekf_delay, home_alt))
        self.stack = FlightStack(Vehicle(), self.ap)

    @property
    def t(self) -> float:
        return self.stack.t

    @property
    def pos(self) -> np.ndarray:
        return self.stack.vehicle.position_ned

    def run(self, seconds: float) -> None:
        for _ in range(int(round(seconds / DT))):
            self.stack.step(DT)

    def cmd(self, command: int, *params: float) -> int:
        p = tuple(params) + (0.0,) * (7 - len(params))
        return self.ap.command(self.t, command, p, self.stack.state())

    def mode(self, mode: Mode) -> int:
        return self.ap.set_mode(self.t, mode, self.ap.personality.encode(mode), self.stack.state())

    def target(
        self, mask: int, pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0), acc=(0.0, 0.0, 0.0), frame: int = LOCAL_NED
    ):
        return self.ap.position_target(self.t, frame, mask, pos, vel, acc, 0.0, 0.0, self.stack.state())

    def texts(self) -> list[str]:
        out = [t for _, t in self.ap.outbox]
        self.ap.outbox.clear()
        return out

    def airborne_guided(self, alt: float = 10.0) -> None:
        self.run(1.1)
        assert self.mode(Mode.GUIDED) == ACCEPTED
        assert self.cmd(ARM_DISARM, 1) == ACCEPTED
        assert self.cmd(TAKEOFF, 0, 0, 0, 0, 0, 0, alt) == ACCEPTED
        self.run(alt / 2.5 + 3.0)
        assert abs(self.pos[2] + alt) < 0.3


def test_px4_custom_mode_encoding():
    assert px4_custom_mode(6) == 0x0006_0000  # OFFBOARD: main mode in byte 2
    assert px4_custom_mode(4, 3) == 0x0304_0000  # AUTO.LOITER: sub mode in byte 3
    px4 = Personality("px4")
    assert px4.decode(px4_custom_mode(4, 6)) is Mode.LAND
    assert px4_split(px4.encode(Mode.TAKEOFF)) == (4, 2)
    assert px4.decode_do_set_mode(1, 6, 0) == (Mode.GUIDED, 0x60000)
    ac = Personality("ardupilot")
    assert ac.decode(4) is Mode.GUIDED and ac.decode(9) is Mode.LAND and ac.decode(6) is Mode.RTL
    assert ac.decode(0) is Mode.MANUAL and ac.decode(5) is Mode.HOLD and ac.decode(99) is None
    assert ac.decode_do_set_mode(float("nan"), 4, 0) == (None, 0)
    with pytest.raises(ValueError):
        Personality("betaflight")


def test_arming_refused_until_estimator_ready_then_accepted():
    sim = Sim(ekf_delay=3.0)
    assert sim.cmd(ARM_DISARM, 1) == FAILED
    assert "Arm: Need Position Estimate" in sim.texts()
    assert sim.mode(Mode.GUIDED) == FAILED  # GUIDED needs a position too
    assert any("requires position" in t for t in sim.texts())
    sim.run(3.1)
    assert sim.ap.estimator_ready
    assert sim.mode(Mode.GUIDED) == ACCEPTED
    assert sim.cmd(ARM_DISARM, 1) == ACCEPTED and sim.ap.armed
    assert sim.ap.counters["arm_refused"] == 1


def test_arming_refused_on_bad_vehicle_state_with_reason():
    ap = Autopilot(Personality("ardupilot"), ParamTable("ardupilot", 1), AutopilotConfig(0.0))
    bad = VehicleState(np.zeros(3), np.zeros(3), 0.0, True, health=lambda: (False, "crashed: touched down"))
    assert ap.command(1.0, ARM_DISARM, ARM, bad) == FAILED
    assert ap.outbox[-1][1] == "Arm: crashed: touched down"
    px4 = Autopilot(Personality("px4"), ParamTable("px4", 1), AutopilotConfig(0.0))
    assert px4.command(1.0, ARM_DISARM, ARM, bad) == TEMPORARILY_REJECTED
    assert px4.outbox[-1][1].startswith("Arming denied: crashed")


def test_takeoff_needs_guided_and_armed_then_climbs_to_param7():
    sim = Sim()
    sim.run(1.1)
    assert sim.cmd(TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == FAILED  # disarmed
    assert sim.cmd(ARM_DISARM, 1) == ACCEPTED  # armed in STABILIZE
    assert sim.cmd(TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == FAILED  # not GUIDED
    assert sim.mode(Mode.GUIDED) == ACCEPTED
    assert sim.cmd(TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == ACCEPTED
    assert sim.ap.landed_state == mavlink.MAV_LANDED_STATE_TAKEOFF
    sim.run(2.0)
    assert 3.0 < -sim.pos[2] < 6.5  # climbing at WPNAV_SPEED_UP = 2.5 m/s
    sim.run(6.0)
    assert abs(sim.pos[2] + 10.0) < 0.2 and sim.ap.landed_state == mavlink.MAV_LANDED_STATE_IN_AIR
    assert sim.cmd(TAKEOFF, 0, 0, 0, 0, 0, 0, 20) == FAILED  # already flying


def test_auto_disarm_when_not_taken_off_within_disarm_delay():
    sim = Sim()
    sim.run(1.1)
    sim.mode(Mode.GUIDED)
    sim.cmd(ARM_DISARM, 1)
    sim.run(9.5)
    assert sim.ap.armed
    sim.run(1.0)
    assert not sim.ap.armed and sim.ap.counters["auto_disarm"] == 1


def test_streamed_pos_vel_acc_setpoints_are_followed():
    sim = Sim()
    sim.airborne_guided()
    for i in range(150):  # 3 s at 50 Hz, 3 m/s north
        s = i * DT
        assert sim.target(POS_VEL_ACC, (3.0 * s, 0.0, -10.0), (3.0, 0.0, 0.0)) is TargetOutcome.ACCEPTED
        sim.run(DT)
    assert abs(sim.pos[0] - 3.0 * 149 * DT) < 0.5
    assert abs(sim.stack.vehicle.velocity_ned[0] - 3.0) < 0.3


def test_guid_timeout_zeroes_velocity_and_holds():
    sim = Sim()
    sim.airborne_guided()
    for _ in range(50):
        sim.target(VEL_ONLY, vel=(2.0, 0.0, 0.0))
        sim.run(DT)
    sim.run(2.5)  # within GUID_TIMEOUT the velocity target is kept
    assert sim.stack.vehicle.velocity_ned[0] > 1.5
    sim.run(4.0)
    assert sim.ap.counters["guided_timeout"] == 1
    x = sim.pos[0]
    sim.run(3.0)
    assert abs(sim.pos[0] - x) < 0.1 and np.linalg.norm(sim.stack.vehicle.velocity_ned) < 0.1


def test_position_target_timeout_holds_the_propagated_position():
    sim = Sim()
    sim.airborne_guided()
    sim.target(POS_VEL_ACC, (0.0, 0.0, -10.0), (1.0, 0.0, 0.0))
    sim.run(10.0)  # reference runs 3 s (GUID_TIMEOUT) at 1 m/s, then stops at x = 3
    assert abs(sim.pos[0] - 3.0) < 0.3
    assert np.linalg.norm(sim.stack.vehicle.velocity_ned) < 0.1


@pytest.mark.parametrize(
    ("mask", "frame", "outcome"),
    [
        (POS_ONLY, LOCAL_NED, TargetOutcome.ACCEPTED),
        (VEL_ONLY, LOCAL_NED, TargetOutcome.ACCEPTED),
        (POS_VEL_ACC, LOCAL_NED, TargetOutcome.ACCEPTED),
        # velocity + yaw, body-offset frame (FORCE_SET: the acceleration fields would be a force)
        (VEL_YAW | mavlink.POSITION_TARGET_TYPEMASK_FORCE_SET, BODY_OFFSET_NED, TargetOutcome.ACCEPTED),
        (VEL_YAW, BODY_NED, TargetOutcome.ACCEPTED),
        (POS_ACC, LOCAL_NED, TargetOutcome.INVALID),
        (NOTHING, LOCAL_NED, TargetOutcome.INVALID),
        # a global frame is not a local target
        (POS_ONLY, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, TargetOutcome.INVALID),
    ],
)
def test_type_mask_and_frame_rules(mask, frame, outcome):
    sim = Sim()
    sim.airborne_guided()
    assert sim.target(mask, (1.0, 0.0, -10.0), (1.0, 0.0, 0.0), frame=frame) is outcome


def test_invalid_target_makes_the_vehicle_hold():
    sim = Sim()
    sim.airborne_guided()
    for _ in range(50):
        sim.target(VEL_ONLY, vel=(3.0, 0.0, 0.0))
        sim.run(DT)
    assert sim.target(POS_ACC, (50.0, 0.0, -10.0)) is TargetOutcome.INVALID
    sim.run(5.0)
    x = sim.pos[0]
    sim.run(2.0)
    assert abs(sim.pos[0] - x) < 0.05 and sim.pos[0] < 10.0


def test_targets_ignored_outside_guided_and_out_of_range_rejected():
    sim = Sim()
    sim.run(1.1)
    assert sim.target(POS_ONLY, (1.0, 0.0, -5.0)) is TargetOutcome.IGNORED  # STABILIZE
    sim.airborne_guided()
    assert sim.target(POS_ONLY, (math.nan, 0.0, -5.0)) is TargetOutcome.OUT_OF_RANGE
    assert sim.target(POS_ONLY, (2e4, 0.0, -5.0)) is TargetOutcome.OUT_OF_RANGE
    assert sim.target(VEL_ONLY, vel=(80.0, 0.0, 0.0)) is TargetOutcome.OUT_OF_RANGE
    # a NaN in an ignored field is fine (MAVSDK sends those)
    assert sim.target(POS_ONLY, (1.0, 0.0, -10.0), vel=(math.nan,) * 3) is TargetOutcome.ACCEPTED


def test_body_frames_rotate_by_yaw_and_offset_by_position():
    ap = Autopilot(Personality("ardupilot"), ParamTable("ardupilot", 1), AutopilotConfig(0.0))
    s = VehicleState(np.array([10.0, 5.0, -10.0]), np.zeros(3), math.pi / 2, False)
    ap.step(0.1, s)
    ap.set_mode(0.1, Mode.GUIDED, 4, s)
    ap.armed, ap._flying = True, True  # airborne state without simulating a flight
    assert (
        ap.position_target(
            0.2, BODY_OFFSET_NED, POS_ONLY, (2.0, 0.0, 0.0), (0, 0, 0), (0, 0, 0), 0.0, 0.0, s
        ).value
        == "accepted"
    )
    out = ap.step(0.2, s)
    np.testing.assert_allclose(out.setpoint.pos, [10.0, 7.0, -10.0], atol=1e-9)  # 2 m forward = east
    ap.position_target(0.3, LOCAL_OFFSET_NED, POS_ONLY, (2.0, 0.0, 0.0), (0, 0, 0), (0, 0, 0), 0.0, 0.0, s)
    np.testing.assert_allclose(ap.step(0.3, s).setpoint.pos, [12.0, 5.0, -10.0], atol=1e-9)
    ap.position_target(0.4, BODY_NED, VEL_ONLY, (0, 0, 0), (1.0, 0.0, 0.0), (0, 0, 0), 0.0, 0.0, s)
    np.testing.assert_allclose(ap.step(0.4, s).setpoint.vel, [0.0, 1.0, 0.0], atol=1e-9)


def test_land_then_auto_disarm():
    sim = Sim()
    sim.airborne_guided(alt=5.0)
    assert sim.cmd(LAND) == ACCEPTED and sim.ap.mode is Mode.LAND
    assert sim.ap.custom_mode == 9
    sim.run(4.0)
    assert 1.0 < -sim.pos[2] < 4.5  # descending at LAND_SPEED 0.5 m/s below 10 m
    sim.run(12.0)
    assert sim.stack.vehicle.landed and not sim.ap.armed
    assert "Disarming: landed" in sim.texts()


def test_rtl_returns_home_and_lands():
    sim = Sim()
    sim.airborne_guided(alt=5.0)
    sim.target(POS_ONLY, (20.0, 0.0, -5.0))
    sim.run(10.0)
    assert sim.mode(Mode.RTL) == ACCEPTED and sim.ap.custom_mode == 6
    sim.run(45.0)
    assert np.hypot(sim.pos[0], sim.pos[1]) < 0.5 and not sim.ap.armed


def test_unknown_command_and_disarm_in_flight():
    sim = Sim()
    sim.airborne_guided(alt=5.0)
    assert sim.cmd(31000) == UNSUPPORTED
    assert sim.cmd(ARM_DISARM, 0) == FAILED and sim.ap.armed  # no disarm in flight without force
    assert sim.cmd(ARM_DISARM, 0, 21196) == ACCEPTED  # 21196: force and not sim.ap.armed


def test_px4_offboard_needs_a_setpoint_stream_and_fails_safe_when_it_stops():
    sim = Sim("px4", home_alt=488.0)
    sim.run(1.1)
    assert sim.ap.mode is Mode.HOLD and sim.ap.custom_mode == px4_custom_mode(4, 3)
    assert sim.cmd(ARM_DISARM, 1) == ACCEPTED
    assert sim.cmd(TAKEOFF, 0, 0, 0, 0, math.nan, math.nan, math.nan) == ACCEPTED  # MIS_TAKEOFF_ALT
    assert sim.ap.mode is Mode.TAKEOFF and sim.ap.custom_mode == px4_custom_mode(4, 2)
    sim.run(6.0)
    assert abs(sim.pos[2] + 2.5) < 0.2 and sim.ap.mode is Mode.HOLD
    assert sim.cmd(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0) == TEMPORARILY_REJECTED  # no setpoints yet
    assert "Switching to Offboard is currently not available" in sim.texts()
    for _ in range(10):  # 10 Hz for 1 s
        sim.target(POS_ONLY, (0.0, 0.0, -2.5))
        sim.run(0.1)
    assert sim.cmd(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0) == ACCEPTED and sim.ap.custom_mode == 0x60000
    for i in range(50):
        sim.target(POS_ONLY, (i * 0.05, 0.0, -2.5))
        sim.run(0.1)
    assert sim.ap.mode is Mode.GUIDED and sim.pos[0] > 1.5
    sim.run(0.35)
    assert sim.ap.mode is Mode.GUIDED  # COM_OF_LOSS_T = 0.5 s (PX4 SITL's) not yet over
    sim.run(0.3)
    # COM_OBL_RC_ACT 0 (PX4's default): Position, a hold in POSCTL, as PX4 v1.15 SIH leaves OFFBOARD
    assert sim.ap.mode is Mode.HOLD and sim.ap.counters["offboard_lost"] == 1
    assert sim.ap.custom_mode == px4_custom_mode(3, 0)
    assert "Failsafe: offboard signal lost, Position" in sim.texts()
    # the failsafe's hold says CRITICAL, as PX4's does; a commanded one (a pilot's Hold) ACTIVE again
    telemetry = Telemetry(mavlink.MAVLink(None), sim.stack, Home(47.0, 8.0, 488.0), uid=1)
    assert sim.ap.failsafe and telemetry.heartbeat().system_status == mavlink.MAV_STATE_CRITICAL
    assert sim.cmd(mavlink.MAV_CMD_DO_SET_MODE, 1, 4, 3) == ACCEPTED and sim.ap.mode is Mode.HOLD
    assert not sim.ap.failsafe and telemetry.heartbeat().system_status == mavlink.MAV_STATE_ACTIVE
    assert sim.ap.custom_mode == px4_custom_mode(4, 3) and "Mode Hold" in sim.texts()
    # a Position commanded is reported as one (it holds as the Hold does); the same again is no change
    assert sim.cmd(mavlink.MAV_CMD_DO_SET_MODE, 1, 3, 0) == ACCEPTED and sim.ap.mode is Mode.HOLD
    assert sim.ap.custom_mode == px4_custom_mode(3, 0) and "Mode Position" in sim.texts()
    assert sim.cmd(mavlink.MAV_CMD_DO_SET_MODE, 1, 3, 0) == ACCEPTED and sim.texts() == []


@pytest.mark.parametrize(
    ("action", "mode", "main", "sub"),
    [(0, Mode.HOLD, 3, 0), (1, Mode.HOLD, 4, 3), (2, Mode.HOLD, 4, 3), (3, Mode.RTL, 4, 5),
     (4, Mode.LAND, 4, 6), (5, Mode.HOLD, 4, 3), (7, Mode.HOLD, 4, 3)],
)  # fmt: skip
def test_px4_offboard_loss_goes_where_com_obl_rc_act_says(action, mode, main, sub):
    assert px4_offboard_loss_mode(action) == (mode, px4_custom_mode(main, sub))


def test_px4_hold_entered_at_speed_holds_where_the_position_loop_asks_that_speed():
    sim = Sim("px4", home_alt=488.0)
    sim.run(1.1)
    sim.cmd(ARM_DISARM, 1)
    sim.cmd(TAKEOFF, 0, 0, 0, 0, math.nan, math.nan, math.nan)
    sim.run(6.0)
    for i in range(200):  # 4 s at 50 Hz, 5 m/s north
        sim.target(POS_VEL_ACC, (5.0 * i * DT, 0.0, -2.5), (5.0, 0.0, 0.0))
        if i == 20:
            assert sim.cmd(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0) == ACCEPTED
        sim.run(DT)
    while sim.ap.mode is Mode.GUIDED:  # until the offboard loss switches to hold
        before = sim.stack.state()
        sim.stack.step(DT)
    assert sim.ap.mode is Mode.HOLD and before.velocity[0] > 3.0
    lead = 1.0 / sim.params.get("MPC_XY_P")
    hold = before.position + lead * np.array([before.velocity[0], before.velocity[1], 0.0])
    assert np.allclose(sim.ap._setpoint.pos, hold) and not sim.ap._setpoint.vel.any()
    sim.run(12.0)
    assert np.linalg.norm(sim.pos[:2] - hold[:2]) < 0.3 and abs(sim.pos[2] - before.position[2]) < 0.3
    assert np.linalg.norm(sim.stack.vehicle.velocity_ned) < 0.1


def test_px4_takeoff_altitude_is_amsl_and_land_disarms_after_com_disarm_land():
    sim = Sim("px4", home_alt=488.0)
    sim.run(1.1)
    sim.cmd(ARM_DISARM, 1)
    assert sim.cmd(TAKEOFF, 0, 0, 0, 0, 0, 0, 492.0) == ACCEPTED
    sim.run(5.0)
    assert abs(sim.pos[2] + 4.0) < 0.2
    assert sim.cmd(LAND) == ACCEPTED and sim.ap.custom_mode == px4_custom_mode(4, 6)
    sim.run(8.0)
    assert sim.stack.vehicle.landed and sim.ap.armed is False
    texts = sim.texts()
    assert texts.index("Landing detected") < texts.index("Disarming: landed")
    assert sim.ap.counters["auto_disarm"] == 1
