"""Loopback: a real ``sitl-vehicle`` process flown by a plain pymavlink client, both personalities.

connect -> streams off until requested (ArduCopter) -> request streams -> mode -> arm (retrying while the
estimator is not ready) -> take off -> follow streamed setpoints -> stop streaming and see the hold ->
land -> auto-disarm -> SIGTERM -> tlog readable by pymavlink.
"""

from __future__ import annotations

import json
import math
import time

import pytest

from etc_agent.lab.sitl import (
    POS_VEL_MASK,
    command,
    connect,
    latest,
    mavutil,
    retry_command,
    send_hold,
    set_interval,
    sitl_process,
    wait_for,
)

pytestmark = pytest.mark.integration

M = mavutil.mavlink
SPEEDUP = 5.0
ARMED = M.MAV_MODE_FLAG_SAFETY_ARMED
LOCAL_POSITION_NED, EXTENDED_SYS_STATE = (
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
)
ARM_DISARM, TAKEOFF, SET_MODE = M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_DO_SET_MODE
ACCEPTED, REJECTED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_TEMPORARILY_REJECTED
AUTOPILOT1, LOCAL_NED = M.MAV_COMP_ID_AUTOPILOT1, M.MAV_FRAME_LOCAL_NED
#: PX4 custom modes (main mode in byte 2, sub mode in byte 3): AUTO.LOITER, AUTO.TAKEOFF, OFFBOARD.
PX4_LOITER, PX4_TAKEOFF, PX4_OFFBOARD, PX4_POSCTL = 0x03040000, 0x02040000, 0x00060000, 0x00030000


def _fly_north(m, alt: float, speed: float, sim_seconds: float) -> tuple[float, float, object]:
    """Stream pos+vel setpoints along +north at ``speed`` for ``sim_seconds`` (vehicle sim time).

    Returns (target x, vehicle x, last heartbeat) at the end.
    """
    t0 = latest(m, "LOCAL_POSITION_NED").time_boot_ms / 1000.0
    x_target = x = 0.0
    lp = hb = None
    while True:
        while (
            msg := m.recv_match(type=["LOCAL_POSITION_NED", "HEARTBEAT"], blocking=lp is None, timeout=2)
        ) is not None:
            if msg.get_type() == "HEARTBEAT":
                hb = msg
            else:
                lp = msg
        s = lp.time_boot_ms / 1000.0 - t0
        if s >= sim_seconds:
            return x_target, x, hb
        x_target, x = speed * s, lp.x
        m.mav.set_position_target_local_ned_send(
            0,
            m.target_system,
            AUTOPILOT1,
            LOCAL_NED,
            POS_VEL_MASK,
            x_target,
            0.0,
            -alt,
            speed,
            0.0,
            0.0,
            0,
            0,
            0,
            0,
            0,
        )
        time.sleep(0.02)


def _settled_x(m, timeout: float = 6.0) -> float:
    """North position once the vehicle has stayed within 5 cm for 2 simulated seconds."""
    deadline, ref = time.time() + timeout, None
    while time.time() < deadline:
        lp = m.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=1.0)
        if lp is None:
            continue
        if ref is None or abs(lp.x - ref.x) > 0.05 or math.hypot(lp.vx, lp.vy) > 0.1:
            ref = lp
        elif lp.time_boot_ms - ref.time_boot_ms >= 2000:
            return lp.x
    raise AssertionError("vehicle did not settle")


def _land_and_disarm(m) -> None:
    assert command(m, M.MAV_CMD_NAV_LAND) == ACCEPTED
    landing = M.MAV_LANDED_STATE_LANDING
    assert wait_for(m, lambda es: es.landed_state == landing, "EXTENDED_SYS_STATE", 5.0) is not None
    hb = wait_for(
        m, lambda hb: not hb.base_mode & ARMED and hb.get_srcComponent() == AUTOPILOT1, "HEARTBEAT", 20.0
    )
    assert hb is not None, "vehicle did not land and disarm"
    assert abs(latest(m, "LOCAL_POSITION_NED").z) < 0.05


def _check_exit_and_tlog(sitl, tlog) -> None:
    out = sitl.exit_summary()
    summary = json.loads(out.strip().splitlines()[-1].removeprefix("EXIT "))
    assert summary["rtf"] > 0.8 * SPEEDUP
    assert summary["counters"]["setpoints_accepted"] > 20
    log = mavutil.mavlink_connection(str(tlog))
    types: dict[str, int] = {}
    while (msg := log.recv_match()) is not None:
        types[msg.get_type()] = types.get(msg.get_type(), 0) + 1
    assert types["SET_POSITION_TARGET_LOCAL_NED"] > 20 and types["COMMAND_LONG"] >= 5  # client -> vehicle
    assert types["HEARTBEAT"] > 10 and types["LOCAL_POSITION_NED"] > 100  # vehicle -> client


def test_ardupilot_guided_flight(tmp_path):
    tlog, status = tmp_path / "v1.tlog", tmp_path / "v1.json"
    args = ["--speedup", str(SPEEDUP), "--ekf-delay", "10", "--tlog", str(tlog), "--status", str(status)]
    with sitl_process(*args, "--sysid", "7") as sitl:
        m = connect(sitl.port)
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
        assert m.target_system == 7 and hb.get_srcComponent() == AUTOPILOT1
        assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.type == M.MAV_TYPE_QUADROTOR
        assert m.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.5) is None  # streams off
        assert set_interval(m, LOCAL_POSITION_NED, 50) == ACCEPTED
        assert set_interval(m, EXTENDED_SYS_STATE, 5) == ACCEPTED
        assert command(m, ARM_DISARM, 1) == M.MAV_RESULT_FAILED  # estimator not ready yet
        assert wait_for(m, lambda st: st.text.startswith("Arm: "), "STATUSTEXT", 2.0) is not None
        guided = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, M.COPTER_MODE_GUIDED)
        assert retry_command(m, SET_MODE, *guided) == ACCEPTED  # once the EKF has a position
        assert retry_command(m, ARM_DISARM, 1) == ACCEPTED
        assert command(m, TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0) == ACCEPTED
        assert wait_for(m, lambda lp: lp.z < -4.8, "LOCAL_POSITION_NED", 6.0) is not None
        hb = latest(m, "HEARTBEAT")
        assert hb.custom_mode == M.COPTER_MODE_GUIDED and hb.base_mode & ARMED

        x_target, x, _ = _fly_north(m, 5.0, 3.0, 6.0)
        assert abs(x_target - x) < 0.6, (x_target, x)
        target = M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED
        pt = command(m, M.MAV_CMD_REQUEST_MESSAGE, target) == ACCEPTED and m.recv_match(
            type="POSITION_TARGET_LOCAL_NED", blocking=True, timeout=2
        )
        assert pt and abs(pt.vx - 3.0) < 1e-3

        # no more setpoints: the reference keeps moving for GUID_TIMEOUT (3 s), then stops; the vehicle holds
        x_stop = _settled_x(m)
        assert abs(x_stop - (x_target + 3.0 * 3.0)) < 0.5, (x_target, x_stop)

        _land_and_disarm(m)
        st = json.loads(status.read_text())
        assert st["counters"]["guided_timeout"] == 1 and st["sysid"] == 7
        m.close()
        _check_exit_and_tlog(sitl, tlog)


def test_px4_offboard_flight(tmp_path):
    tlog = tmp_path / "v2.tlog"
    home_alt = 488.0
    args = ["--speedup", str(SPEEDUP), "--ekf-delay", "8", "--tlog", str(tlog), "--personality", "px4"]
    with sitl_process(*args, "--home", f"47.397742,8.545594,{home_alt}") as sitl:
        m = connect(sitl.port)
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
        assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.get_srcComponent() == AUTOPILOT1
        assert hb.custom_mode == PX4_LOITER
        assert m.recv_match(type="ATTITUDE", blocking=True, timeout=1.0) is not None  # PX4 streams by default
        assert set_interval(m, LOCAL_POSITION_NED, 50) == ACCEPTED
        assert command(m, ARM_DISARM, 1) == REJECTED  # while the estimator is not ready
        assert retry_command(m, ARM_DISARM, 1) == ACCEPTED
        nan = math.nan
        assert command(m, TAKEOFF, 0, 0, 0, nan, nan, nan, home_alt + 5.0) == ACCEPTED  # AMSL altitude
        assert wait_for(m, lambda hb: hb.custom_mode == PX4_TAKEOFF, "HEARTBEAT", 2.0) is not None
        assert wait_for(m, lambda lp: lp.z < -4.8, "LOCAL_POSITION_NED", 6.0) is not None
        assert wait_for(m, lambda hb: hb.custom_mode == PX4_LOITER, "HEARTBEAT", 3.0) is not None

        offboard = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)  # PX4 main mode 6
        assert command(m, SET_MODE, *offboard) == REJECTED  # OFFBOARD refused: no setpoint stream yet
        for _ in range(10):
            send_hold(m)
            time.sleep(0.02)
        assert command(m, SET_MODE, *offboard) == ACCEPTED
        x_target, x, hb = _fly_north(m, 5.0, 3.0, 6.0)
        # PX4's velocity integrator holds the airframe's drag (SIH's 3 m/s^2 at 3 m/s, not fed forward
        # here): 6 s after the step to 3 m/s it is still making up the start, 0.5 m behind in process
        assert -0.3 < x_target - x < 1.2, (x_target, x)
        assert hb.custom_mode == PX4_OFFBOARD and hb.base_mode & ARMED  # still OFFBOARD

        # stop streaming: after COM_OF_LOSS_T the failsafe puts it in Position (POSCTL, COM_OBL_RC_ACT 0,
        # as PX4 v1.15 SIH does) and it brakes
        st = wait_for(m, lambda st: st.text.startswith("Failsafe"), "STATUSTEXT", 3.0)
        assert st is not None and st.text == "Failsafe: offboard signal lost, Position", st.text
        assert wait_for(m, lambda hb: hb.custom_mode == PX4_POSCTL, "HEARTBEAT", 2.0) is not None
        x_stop = _settled_x(m)
        assert x_target < x_stop < x_target + 8.0, (x_target, x_stop)

        _land_and_disarm(m)
        m.close()
        _check_exit_and_tlog(sitl, tlog)


def test_new_client_is_accepted_after_a_disconnect():
    with sitl_process("--speedup", "5") as sitl:
        first = connect(sitl.port)
        first.close()
        second = connect(sitl.port)
        assert command(second, M.MAV_CMD_SET_MESSAGE_INTERVAL, LOCAL_POSITION_NED, 1e5) == ACCEPTED
        assert second.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=2) is not None
        second.close()
        assert "tcp_connects" in sitl.exit_summary()
