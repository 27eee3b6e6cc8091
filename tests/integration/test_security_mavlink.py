"""MAVLink 2 signing between the agent's VehicleLink and a real ``sitl-vehicle --signing-key-file``: an
unsigned client's commands are ignored and counted, the signed client arms and flies."""

from __future__ import annotations

import json
import subprocess
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from etc_agent.agent.vehicle_link import VehicleLink
from etc_agent.lab.sitl import SITL, connect, sitl_process
from network.auth import write_key_file

pytestmark = pytest.mark.integration

M = mavlink
#: DO_SET_MODE params / SET_MODE fields for ArduCopter GUIDED.
CUSTOM, GUIDED = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, M.COPTER_MODE_GUIDED
#: SET_POSITION_TARGET_LOCAL_NED type_mask: position only (velocity, acceleration, yaw and yaw rate ignored).
POS_ONLY = (
    M.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | M.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | M.POSITION_TARGET_TYPEMASK_VZ_IGNORE
    | M.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | M.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | M.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    | M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)


def _status(path) -> dict:
    time.sleep(1.1)  # rewritten every wall second
    return json.loads(path.read_text())


def test_signed_vehicle_ignores_unsigned_commands_and_flies_for_the_signed_agent(tmp_path):
    key_file = tmp_path / "vehicle.key"
    key = write_key_file(key_file)
    status = tmp_path / "status.json"
    extra = (
        "--speedup",
        "4",
        "--ekf-delay",
        "0",
        "--status",
        str(status),
        "--signing-key-file",
        str(key_file),
    )
    with sitl_process(*extra) as sitl:
        # 1. an unsigned GCS: it hears the (signed) heartbeat, but nothing it says is obeyed
        m = connect(sitl.port)
        assert m.mav.signing.sig_count > 0  # the vehicle signs what it sends
        for _ in range(3):
            m.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, CUSTOM, GUIDED, 0, 0, 0, 0, 0)
            m.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)  # arm
            m.mav.set_mode_send(1, CUSTOM, GUIDED)
            m.mav.param_set_send(1, 1, b"ANGLE_MAX", 1000.0, M.MAV_PARAM_TYPE_INT16)
            m.mav.set_position_target_local_ned_send(
                0, 1, 1, M.MAV_FRAME_LOCAL_NED, POS_ONLY, 0, 0, -10, 0, 0, 0, 0, 0, 0, 0, 0
            )
        ack = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.5)
        m.close()
        assert ack is None, f"an unsigned command was answered: {ack}"
        st = _status(status)
        assert not st["armed"] and st["mode"] != "GUIDED"
        c = st["counters"]
        assert c["rejected_commands"] == 15 and c["signature_rejected"] >= 15

        # 2. the agent's link with the key: mode, arm, takeoff
        with VehicleLink(f"tcp:127.0.0.1:{sitl.port}", signing_key=key) as veh:
            veh.connect(10.0)
            veh.request_streams()
            assert veh.set_mode((float(CUSTOM), float(GUIDED), 0.0)) == M.MAV_RESULT_ACCEPTED
            assert veh.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == M.MAV_RESULT_ACCEPTED
            assert veh.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0) == M.MAV_RESULT_ACCEPTED
            veh.wait(lambda: veh.tm.pos_ned is not None and veh.tm.pos_ned[2] < -3.0, 15.0, "climb to 3 m")
            assert np.all(np.isfinite(veh.tm.pos_ned))
            assert veh.counters["bad_signature"] == 0 and veh.counters["rx"] > 20
        st = _status(status)
        assert st["armed"] and st["counters"]["rejected_commands"] == 15


def test_bad_signing_key_file_is_a_clear_exit_2(tmp_path):
    bad = tmp_path / "bad.key"
    bad.write_text("0123")
    r = subprocess.run(
        [*SITL, "--port", "0", "--signing-key-file", str(bad)], capture_output=True, text=True, timeout=30
    )
    assert r.returncode == 2 and "bad.key" in r.stderr and "32 raw bytes" in r.stderr


def test_the_agent_installs_its_key_with_setup_signing_and_the_vehicle_signs_from_then_on(tmp_path):
    key = write_key_file(tmp_path / "vehicle.key")
    status = tmp_path / "status.json"
    with sitl_process("--speedup", "4", "--ekf-delay", "0", "--status", str(status)) as sitl:  # no key
        with VehicleLink(f"tcp:127.0.0.1:{sitl.port}", signing_key=key, setup_signing=True) as veh:
            veh.connect(10.0)  # SETUP_SIGNING, then a HEARTBEAT that verifies with the key
            assert veh.signing and veh.counters["setup_signing_sent"] == 1
            veh.request_streams()
            assert veh.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == M.MAV_RESULT_ACCEPTED
        m = connect(sitl.port)  # an unsigned GCS is now ignored
        m.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)  # disarm
        assert m.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.5) is None
        m.close()
        c = _status(status)["counters"]
    assert c["signing_key_installed"] == 1 and c["signature_rejected_unsigned"] >= 1
