"""The one-pass MAVLink 2 packer against pymavlink's own ``send``: the same bytes for every message the
vehicle sends, the same sequence numbers (through the wrap at 256), signed links left to pymavlink."""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_vehicle.autopilot import framing
from sitl_vehicle.autopilot.params import ParamTable
from sitl_vehicle.autopilot.personality import Personality
from sitl_vehicle.autopilot.state_machine import Autopilot, AutopilotConfig, FlightStack
from sitl_vehicle.autopilot.telemetry import STREAMABLE, Home, Telemetry
from sitl_vehicle.dynamics.vehicle import Setpoint, Vehicle

M = mavlink


class _Sink:
    def __init__(self) -> None:
        self.chunks: list[bytes] = []

    def write(self, buf: bytes) -> None:
        self.chunks.append(bytes(buf))


def _messages(personality: str) -> list:
    """Every streamable message of a vehicle in flight (varied values, zeros at the ends of some
    payloads), and the node's replies and notices."""
    params = ParamTable(personality, 7)
    ap = Autopilot(Personality(personality), params, AutopilotConfig(0.0, 488.0))
    vehicle = Vehicle()
    vehicle.physics.set_state(
        position=(12.5, -3.25, -20.0), velocity=(1.5, -0.5, 0.0), quaternion=(0.9, 0.1, -0.2, 0.3),
        angular_velocity=(0.01, -0.02, 0.0), motors=(0.5, 0.52, 0.49, 0.51),
    )  # fmt: skip
    vehicle.set_motors_armed(True)
    vehicle.set_setpoint(Setpoint(pos=np.array([1.0, 2.0, -3.0]), vel=np.zeros(3)))
    stack = FlightStack(vehicle, ap)
    stack.step(0.37)
    mav = M.MAVLink(None, srcSystem=7, srcComponent=1)
    tel = Telemetry(mav, stack, Home(47.397742, 8.545594, 488.0), uid=0x5E11_0007)
    msgs = [tel.build(mid) for mid in STREAMABLE]
    msgs += [
        mav.statustext_encode(M.MAV_SEVERITY_INFO, b"Arming motors"),
        mav.statustext_encode(M.MAV_SEVERITY_INFO, b"x" * 50),
        mav.command_ack_encode(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 255, 190),
        mav.param_value_encode(b"WPNAV_SPEED", 1000.0, 9, 30, 3),
        mav.message_interval_encode(M.MAVLINK_MSG_ID_ATTITUDE, 20_000),
        mav.timesync_encode(123_456_789_000, 42),
        mav.heartbeat_encode(0, 0, 0, 0, 0, 0),  # all zeros: one payload byte kept
    ]
    return [m for m in msgs if m is not None]


def test_the_same_bytes_and_sequence_numbers_as_pymavlink():
    for personality in ("ardupilot", "px4"):
        msgs = _messages(personality)
        assert len(msgs) >= len(STREAMABLE) + 5
        ours = M.MAVLink(_Sink(), srcSystem=7, srcComponent=1)
        theirs = M.MAVLink(_Sink(), srcSystem=7, srcComponent=1)
        for k in range(300):  # past the sequence number's wrap
            msg = msgs[k % len(msgs)]
            framing.send(ours, msg)
            theirs.send(msg)
            assert ours.file.chunks[-1] == theirs.file.chunks[-1], msg.get_type()
            assert ours.seq == theirs.seq
        assert ours.total_bytes_sent == theirs.total_bytes_sent


def test_a_signed_link_signs_as_pymavlink_does():
    msgs = _messages("ardupilot")
    links = [M.MAVLink(_Sink(), srcSystem=7, srcComponent=1) for _ in range(2)]
    for mav in links:
        sg = mav.signing
        sg.secret_key, sg.sign_outgoing, sg.timestamp = bytes(range(32)), True, 1000
    for msg in msgs:
        framing.send(links[0], msg)
        links[1].send(msg)
    assert links[0].file.chunks == links[1].file.chunks
    assert all(c[2] & M.MAVLINK_IFLAG_SIGNED for c in links[0].file.chunks)


def test_a_frame_decodes_to_the_message():
    msgs = _messages("ardupilot")
    rx = M.MAVLink(None)
    mav = M.MAVLink(_Sink(), srcSystem=7, srcComponent=1)
    for msg in msgs:
        framing.send(mav, msg)
        (back,) = rx.parse_buffer(mav.file.chunks[-1])
        assert back.get_type() == msg.get_type()
        for name in msg.get_fieldnames():
            a, b = getattr(msg, name), getattr(back, name)
            if isinstance(a, float):
                assert math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-6), name
