"""The socket-free MAVLink node: commands/ACKs, streams, parameters, target ids, timesync, bad input."""

from __future__ import annotations

import math
import struct

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_vehicle.autopilot.mavlink_node import MavlinkNode
from sitl_vehicle.autopilot.params import ParamTable
from sitl_vehicle.autopilot.personality import Personality
from sitl_vehicle.autopilot.state_machine import Autopilot, AutopilotConfig, FlightStack
from sitl_vehicle.autopilot.telemetry import Home
from sitl_vehicle.dynamics.vehicle import Vehicle

M = mavlink
SET_INTERVAL = M.MAV_CMD_SET_MESSAGE_INTERVAL
LOCAL_POSITION_NED = M.MAVLINK_MSG_ID_LOCAL_POSITION_NED


class Gcs:
    """A GCS codec (sysid 255) wired to a node: ``send`` feeds the node, ``inbox`` decodes its output."""

    def __init__(
        self,
        personality: str = "ardupilot",
        sysid: int = 3,
        on: Gcs | None = None,
        ground_station: bool = False,
    ) -> None:
        """A vehicle of its own, or (``on``) a further client on another client's vehicle."""
        if on is not None:
            self.node, self.link = on.node, on.node.open_link(ground_station)
        else:
            params = ParamTable(personality, sysid)
            ap = Autopilot(
                Personality(personality), params, AutopilotConfig(ekf_delay_s=1.0, home_alt_amsl=488.0)
            )
            self.attach(MavlinkNode(FlightStack(Vehicle(), ap), params, Home(47.0, 8.0, 488.0), sysid))
        self.mav = M.MAVLink(None, srcSystem=255 if on is None else 254, srcComponent=190)
        self.rx = M.MAVLink(None)
        self.rx.robust_parsing = True

    def attach(self, node: MavlinkNode) -> None:
        """Talk to ``node`` over a link of its own."""
        self.node = node
        self.link = node.open_link()

    def feed(self, data: bytes) -> None:
        self.node.feed(self.link, data)

    def send(self, msg) -> None:
        self.feed(msg.pack(self.mav))

    def inbox(self) -> list:
        """What the node sent this client since the last look (other links' output stays queued)."""
        link = self.node.links[self.link]
        chunks, link.sink.chunks = link.sink.chunks, []
        return [m for c in chunks for m in (self.rx.parse_buffer(c) or [])]

    def of(self, kind: str) -> list:
        return [m for m in self.inbox() if m.get_type() == kind]

    def command(self, cmd: int, *p: float, target: int = 3):
        params = list(p) + [0.0] * (7 - len(p))
        self.send(self.mav.command_long_encode(target, M.MAV_COMP_ID_AUTOPILOT1, cmd, 0, *params))
        return [a for a in self.of("COMMAND_ACK") if a.command == cmd]

    def run(self, seconds: float, frame: float = 0.01) -> None:
        for _ in range(int(round(seconds / frame))):
            self.node.stack.step(frame)
            self.node.frame()


def test_heartbeat_identity_and_nothing_else_streamed_by_default():
    g = Gcs()
    g.run(2.5)
    msgs = g.inbox()
    assert {m.get_type() for m in msgs} == {"HEARTBEAT", "STATUSTEXT", "GPS_GLOBAL_ORIGIN", "HOME_POSITION"}
    hbs = [m for m in msgs if m.get_type() == "HEARTBEAT"]
    assert len(hbs) == 3  # 1 Hz of simulated time: t = 0.01, 1.01, 2.01
    hb = hbs[0]
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (3, M.MAV_COMP_ID_AUTOPILOT1)
    assert hb.type == M.MAV_TYPE_QUADROTOR and hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and hb.system_status == M.MAV_STATE_STANDBY


def test_set_message_interval_streams_at_the_simulated_rate_and_stops():
    g = Gcs()
    ack = g.command(SET_INTERVAL, LOCAL_POSITION_NED, 20_000)  # 50 Hz
    assert ack[0].result == M.MAV_RESULT_ACCEPTED
    assert (ack[0].target_system, ack[0].target_component) == (255, 190)
    g.run(1.0)
    assert 49 <= len(g.of("LOCAL_POSITION_NED")) <= 51
    g.command(SET_INTERVAL, LOCAL_POSITION_NED, -1)
    g.run(1.0)
    assert g.of("LOCAL_POSITION_NED") == []
    assert g.command(SET_INTERVAL, 9999, 1000)[0].result == M.MAV_RESULT_DENIED  # unknown message id


def test_request_message_and_data_stream():
    g = Gcs()
    version = M.MAVLINK_MSG_ID_AUTOPILOT_VERSION
    g.send(g.mav.command_long_encode(3, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, version, 0, 0, 0, 0, 0, 0))
    msgs = g.inbox()
    assert [m.get_type() for m in msgs] == ["COMMAND_ACK", "AUTOPILOT_VERSION"]
    assert msgs[1].capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert msgs[1].capabilities & M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    # HOME_POSITION before the EKF has an origin
    assert (
        g.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)[0].result == M.MAV_RESULT_FAILED
    )
    g.send(g.mav.request_data_stream_encode(3, 1, M.MAV_DATA_STREAM_POSITION, 10, 1))  # at 10 Hz
    g.run(1.0)
    kinds = [m.get_type() for m in g.inbox()]
    assert 9 <= kinds.count("GLOBAL_POSITION_INT") <= 11 and 9 <= kinds.count("LOCAL_POSITION_NED") <= 11
    g.send(g.mav.request_data_stream_encode(3, 1, M.MAV_DATA_STREAM_POSITION, 10, 0))
    g.run(0.5)
    assert "GLOBAL_POSITION_INT" not in [m.get_type() for m in g.inbox()]


def test_global_position_is_home_on_the_ground():
    g = Gcs()
    g.command(SET_INTERVAL, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 100_000)
    g.run(0.2)
    gp = g.of("GLOBAL_POSITION_INT")[-1]
    assert (gp.lat, gp.lon, gp.alt, gp.relative_alt) == (470_000_000, 80_000_000, 488_000, 0)


def test_messages_for_another_system_or_component_are_ignored_and_counted():
    g = Gcs()
    assert g.command(SET_INTERVAL, LOCAL_POSITION_NED, 20_000, target=9) == []
    g.send(g.mav.command_long_encode(3, 42, SET_INTERVAL, 0, LOCAL_POSITION_NED, 20_000, 0, 0, 0, 0, 0))
    assert g.of("COMMAND_ACK") == []
    assert g.node.counters["wrong_target"] == 2
    # broadcast is for us
    assert g.command(SET_INTERVAL, LOCAL_POSITION_NED, 20_000, target=0)[0].result == M.MAV_RESULT_ACCEPTED


def test_unknown_command_is_unsupported_and_nan_params_are_safe():
    g = Gcs()
    assert g.command(31337)[0].result == M.MAV_RESULT_UNSUPPORTED
    arm = g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, math.nan, math.nan)
    assert arm[0].result in (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_FAILED)
    assert g.command(M.MAV_CMD_DO_SET_MODE, math.nan, math.nan)[0].result == M.MAV_RESULT_FAILED
    assert g.node.counters.get("handler_errors", 0) == 0


def test_set_mode_message_is_acked_with_command_11():
    g = Gcs()
    g.run(1.1)
    g.send(g.mav.set_mode_encode(3, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, M.COPTER_MODE_GUIDED))
    acks = g.of("COMMAND_ACK")
    assert (acks[0].command, acks[0].result) == (M.MAVLINK_MSG_ID_SET_MODE, M.MAV_RESULT_ACCEPTED)
    assert g.node.autopilot.custom_mode == M.COPTER_MODE_GUIDED


def test_timesync_answers_requests_only():
    g = Gcs()
    g.run(0.5)
    g.send(g.mav.timesync_encode(0, 123456789))
    ts = g.of("TIMESYNC")
    assert len(ts) == 1 and ts[0].ts1 == 123456789 and ts[0].tc1 == pytest.approx(0.5e9, rel=1e-6)
    g.send(g.mav.timesync_encode(5, 1))  # a reply, not a request
    assert g.of("TIMESYNC") == []


def test_param_protocol_list_read_set_and_reject():
    g = Gcs()
    g.send(g.mav.param_request_list_encode(3, 1))
    values = g.of("PARAM_VALUE")
    assert len(values) == values[0].param_count == len(g.node.params)
    assert {v.param_id for v in values} >= {"SYSID_THISMAV", "GUID_TIMEOUT", "WPNAV_SPEED", "ANGLE_MAX"}
    g.send(g.mav.param_set_encode(3, 1, b"GUID_TIMEOUT", 1.5, M.MAV_PARAM_TYPE_REAL32))
    (pv,) = g.of("PARAM_VALUE")
    assert pv.param_id == "GUID_TIMEOUT" and pv.param_value == 1.5
    assert g.node.params.limits().guided_timeout_s == 1.5
    g.send(g.mav.param_set_encode(3, 1, b"GUID_TIMEOUT", math.nan, M.MAV_PARAM_TYPE_REAL32))
    assert g.of("PARAM_VALUE")[0].param_value == 1.5 and g.node.counters["param_rejected"] == 1
    g.send(g.mav.param_request_read_encode(3, 1, b"NO_SUCH_PARAM", -1))
    assert g.of("PARAM_VALUE") == [] and g.node.counters["param_unknown"] == 1
    g.send(g.mav.param_request_read_encode(3, 1, b"", 2))
    assert g.of("PARAM_VALUE")[0].param_id == g.node.params.name_at(2)


def test_px4_integer_params_are_bytewise():
    g = Gcs("px4")
    g.send(g.mav.param_request_read_encode(3, 1, b"MAV_SYS_ID", -1))
    (pv,) = g.of("PARAM_VALUE")
    assert (
        pv.param_type == M.MAV_PARAM_TYPE_INT32
        and struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 3
    )
    wire = struct.unpack("<f", struct.pack("<i", 4))[0]
    g.send(g.mav.param_set_encode(3, 1, b"COM_OBL_RC_ACT", wire, M.MAV_PARAM_TYPE_INT32))
    assert g.node.params.get("COM_OBL_RC_ACT") == 4.0


def test_px4_streams_by_default():
    g = Gcs("px4")
    g.run(1.0)
    kinds = [m.get_type() for m in g.inbox()]
    assert kinds.count("ATTITUDE") >= 15 and "SYS_STATUS" in kinds and "EXTENDED_SYS_STATE" in kinds


def test_time_boot_ms_is_simulated_time_whatever_the_wall_clock():
    g = Gcs()
    for msg_id in (LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_SYSTEM_TIME):
        g.command(SET_INTERVAL, msg_id, 20_000)
    g.inbox()
    t0 = g.node.stack.t
    g.run(4.0)  # as fast as the host goes: no pacing at all
    msgs = g.inbox()
    for kind in ("LOCAL_POSITION_NED", "ATTITUDE", "SYSTEM_TIME"):
        ms = [m.time_boot_ms for m in msgs if m.get_type() == kind][1:]  # the first: when enabled
        assert len(ms) >= 198
        assert ms[-1] - ms[0] == pytest.approx(1000.0 * (g.node.stack.t - t0), abs=30.0)
        assert {b - a for a, b in zip(ms, ms[1:], strict=False)} <= {19, 20, 21}


def test_garbage_and_unknown_messages_are_counted_not_raised():
    g = Gcs()
    g.feed(bytes(range(256)) * 4)
    g.feed(b"\xfd\x09\x00\x00\x00\xff\xbe\x39\x30\x00" + b"\x00" * 20)  # unknown msg id 12345
    assert g.node.counters.get("bad_data", 0) + g.node.counters.get("unknown_msgs", 0) > 0
    assert (
        g.command(SET_INTERVAL, LOCAL_POSITION_NED, 20_000)[0].result == M.MAV_RESULT_ACCEPTED
    )  # still working


def test_the_endpoint_adopts_the_epoch_from_its_file_and_keeps_its_pacing(tmp_path):
    """Mission time (and with it the scenario's wind) moves to the announced epoch; the wall time each
    simulated instant is due at does not; junk in the file is counted and ignored."""
    from sitl_vehicle.process.endpoint import Endpoint, EndpointConfig

    gcs = Gcs()
    f = tmp_path / "epoch"
    ep = Endpoint(gcs.node, EndpointConfig(port=0, speedup=2.0, epoch_file=str(f)))
    try:
        assert ep.mission_time() == pytest.approx(0.0) and not ep.epoch_known
        due = ep.wall_of_sim(5.0)
        ep.check_epoch_file()  # not written yet
        f.write_text("soon")
        ep.check_epoch_file()
        assert gcs.node.counters["bad_epoch_file"] == 1 and not ep.epoch_known
        f.write_text(repr(ep.wall_start + 3.0))  # mission t = 0 comes 3 wall s after boot
        ep.check_epoch_file()
        assert ep.epoch_known
        assert ep.mission_time() == pytest.approx(-6.0)  # speedup 2
        assert gcs.node.stack.vehicle.wind_time_offset == pytest.approx(-6.0)
        assert ep.wall_of_sim(5.0) == pytest.approx(due)
    finally:
        ep.close()
