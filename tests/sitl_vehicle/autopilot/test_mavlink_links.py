"""Several MAVLink links on one vehicle: each its own stream rates, replies to the asker, heartbeat and
STATUSTEXT to all, commands from any, a signed message not replayable across links."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from network.mavlink_signing import signing_timestamp
from sitl_vehicle.autopilot.mavlink_node import MavlinkNode
from sitl_vehicle.autopilot.telemetry import StreamSchedule
from tests.sitl_vehicle.autopilot.test_mavlink_node import Gcs

M = mavlink
SET_INTERVAL = M.MAV_CMD_SET_MESSAGE_INTERVAL
LOCAL_POSITION_NED = M.MAVLINK_MSG_ID_LOCAL_POSITION_NED
KEY = bytes(range(32))


def kinds(msgs: list) -> list[str]:
    return [m.get_type() for m in msgs]


def test_a_stream_request_changes_only_the_link_it_came_on():
    agent = Gcs()
    gcs = Gcs(on=agent)
    assert agent.command(SET_INTERVAL, LOCAL_POSITION_NED, 20_000)[0].result == M.MAV_RESULT_ACCEPTED
    assert gcs.inbox() == []  # the ACK went to the agent only
    agent.run(1.0)
    assert 49 <= kinds(agent.inbox()).count("LOCAL_POSITION_NED") <= 51
    assert "LOCAL_POSITION_NED" not in kinds(gcs.inbox())
    # what MAVProxy sends on connect (all streams at 4 Hz), and a stop of the agent's 50 Hz message
    gcs.send(gcs.mav.request_data_stream_encode(3, 1, M.MAV_DATA_STREAM_ALL, 4, 1))
    assert gcs.command(SET_INTERVAL, LOCAL_POSITION_NED, -1)[0].result == M.MAV_RESULT_ACCEPTED
    gcs.send(gcs.mav.request_data_stream_encode(3, 1, M.MAV_DATA_STREAM_POSITION, 2, 1))
    agent.run(1.0)
    seen = kinds(agent.inbox())
    assert 49 <= seen.count("LOCAL_POSITION_NED") <= 51 and "GLOBAL_POSITION_INT" not in seen
    theirs = kinds(gcs.inbox())
    assert 1 <= theirs.count("LOCAL_POSITION_NED") <= 3 and 3 <= theirs.count("ATTITUDE") <= 5
    assert theirs.count("HEARTBEAT") == seen.count("HEARTBEAT") == 1


def test_commands_from_any_link_reach_the_vehicle_and_what_it_says_reaches_all():
    agent = Gcs()
    gcs = Gcs(on=agent)
    agent.run(1.5)  # past the estimator delay: home and origin announced to both
    assert {"HOME_POSITION", "GPS_GLOBAL_ORIGIN"} <= set(kinds(gcs.inbox()))
    agent.inbox()
    gcs.send(gcs.mav.set_mode_encode(3, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, M.COPTER_MODE_GUIDED))
    assert agent.node.autopilot.custom_mode == M.COPTER_MODE_GUIDED
    assert [a.command for a in gcs.of("COMMAND_ACK")] == [M.MAVLINK_MSG_ID_SET_MODE]
    assert agent.of("COMMAND_ACK") == []
    gcs.send(gcs.mav.param_set_encode(3, 1, b"GUID_TIMEOUT", 2.5, M.MAV_PARAM_TYPE_REAL32))
    assert [p.param_value for p in agent.of("PARAM_VALUE")] == [2.5]  # a change is told to every link
    assert [p.param_value for p in gcs.of("PARAM_VALUE")] == [2.5]
    gcs.send(gcs.mav.param_request_read_encode(3, 1, b"GUID_TIMEOUT", -1))
    assert agent.of("PARAM_VALUE") == [] and len(gcs.of("PARAM_VALUE")) == 1  # a read: the asker only
    agent.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    agent.run(0.1)
    texts = [m.text for m in gcs.of("STATUSTEXT")]
    assert texts, "the ground station hears the vehicle's STATUSTEXT"


def test_a_link_nobody_listens_to_is_not_fed_and_px4_ground_station_links_stream_as_px4_sitl():
    agent = Gcs("px4")
    idle = Gcs(on=agent)
    agent.node.set_producing(idle.link, False)
    gcs = Gcs(on=agent, ground_station=True)
    agent.run(1.0)
    assert idle.inbox() == []
    onboard, ground = kinds(agent.inbox()), kinds(gcs.inbox())
    assert 29 <= onboard.count("LOCAL_POSITION_NED") <= 31  # PX4's default set
    assert ground.count("LOCAL_POSITION_NED") >= 49 and ground.count("ATTITUDE_QUATERNION") >= 49
    assert "ATTITUDE_QUATERNION" not in onboard


def test_a_signed_command_captured_on_one_link_is_refused_on_another():
    agent = Gcs()
    agent.attach(MavlinkNode(agent.node.stack, agent.node.params, agent.node.home, 3, signing_key=KEY))
    other = Gcs(on=agent)
    agent.mav.signing.secret_key, agent.mav.signing.sign_outgoing = KEY, True
    agent.mav.signing.timestamp = signing_timestamp(time.time())
    signed = agent.mav.command_long_encode(3, 1, SET_INTERVAL, 0, 32, 20_000, 0, 0, 0, 0, 0).pack(agent.mav)
    agent.feed(signed)
    assert [a.result for a in agent.of("COMMAND_ACK")] == [M.MAV_RESULT_ACCEPTED]
    other.feed(signed)  # the same bytes on the ground-station link
    assert other.of("COMMAND_ACK") == [] and agent.node.counters["signature_rejected_replayed"] == 1
    other.send(other.mav.command_long_encode(3, 1, SET_INTERVAL, 0, 32, 20_000, 0, 0, 0, 0, 0))  # unsigned
    assert other.of("COMMAND_ACK") == [] and agent.node.counters["rejected_commands"] == 2
    other.rx.signing.secret_key = KEY
    other.run(1.1)
    hb = [m for m in other.inbox() if m.get_type() == "HEARTBEAT"]
    assert hb and hb[0].get_signed() and hb[0].get_link_id() == other.link  # signed, with its link id


def test_streams_of_one_rate_fall_due_in_the_same_frames_whenever_each_was_asked_for():
    s = StreamSchedule()
    frames = [round(0.01 * k, 2) for k in range(1, 61)]
    sent: dict[int, list[float]] = {1: [], 2: [], 3: []}
    for t in frames:
        if t == 0.01:
            s.set_rate(1, 50.0, t)
        if t == 0.03:
            s.set_rate(2, 50.0, t)
            s.set_rate(3, 10.0, t)
        for mid in s.due(t):
            sent[mid].append(t)
    assert sent[1][:3] == [0.01, 0.02, 0.04] and sent[2][:2] == [0.03, 0.04]  # first at once, then the grid
    assert set(sent[1][2:]) == set(sent[2][1:]) == {round(0.02 * k, 2) for k in range(2, 31)}
    assert sent[3] == [0.03, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6]  # 10 Hz on the 50 Hz frames
    assert s.next_time() == pytest.approx(0.62)
    assert s.due(1.005) == [1, 2, 3] and s.due(1.01) == [] and s.due(1.02) == [1, 2]  # late: skips ahead
