"""Ground stations beside the agent on a real ``sitl-vehicle`` process: one attaches mid-flight on a
ground-station port and one more on the agent's port, they see heartbeat, mode and position and may
command, and the agent's link keeps its message rate and has every setpoint taken; a client that never
reads does not slow the vehicle's loop; the PX4 personality's UDP ground-station link streams unasked."""

from __future__ import annotations

import json
import socket
import time

import pytest

from etc_agent.lab.sitl import (
    command,
    connect,
    mavutil,
    retry_command,
    send_hold,
    set_interval,
    sitl_process,
    wait_for,
)
from network.zenoh_config import free_tcp_port

pytestmark = pytest.mark.integration

M = mavutil.mavlink
SPEEDUP = 5.0
CUSTOM, GUIDED = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, M.COPTER_MODE_GUIDED
ARMED = M.MAV_MODE_FLAG_SAFETY_ARMED
LOCAL_POSITION_NED = M.MAVLINK_MSG_ID_LOCAL_POSITION_NED


def exit_counters(sitl) -> dict:
    return json.loads(sitl.exit_summary().removeprefix("EXIT "))["counters"]


def fly(agent, wall_s: float, north0: float, speed: float = 2.0) -> tuple[float, int, float]:
    """Stream setpoints north at ``speed`` (sim m/s) at 50 Hz of wall time for ``wall_s``, reading the
    agent's LOCAL_POSITION_NED: (its rate per simulated second, setpoints sent, north target at the end)."""
    stamps: list[int] = []
    sent, north = 0, north0
    end = next_sp = time.time()
    end += wall_s
    while time.time() < end:
        if time.time() >= next_sp:
            next_sp += 0.02
            north += speed * 0.02 * SPEEDUP
            send_hold(agent, north)
            sent += 1
        msg = agent.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.005)
        if msg is not None:
            stamps.append(msg.time_boot_ms)
    span = (stamps[-1] - stamps[0]) / 1000.0
    return (len(stamps) - 1) / span, sent, north


def ardupilot_in_the_air(sitl):
    agent = connect(sitl.port)
    assert set_interval(agent, LOCAL_POSITION_NED, 50.0) == M.MAV_RESULT_ACCEPTED
    assert retry_command(agent, M.MAV_CMD_DO_SET_MODE, CUSTOM, GUIDED) == M.MAV_RESULT_ACCEPTED
    assert retry_command(agent, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert command(agent, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0) == M.MAV_RESULT_ACCEPTED
    assert wait_for(agent, lambda lp: lp.z < -4.5, "LOCAL_POSITION_NED", 10.0) is not None
    return agent


def ground_station(url: str):
    """A MAVProxy-like GCS (sysid 254): all streams at 4 Hz asked for, and the agent's message stopped."""
    g = mavutil.mavlink_connection(url, source_system=254, source_component=M.MAV_COMP_ID_MISSIONPLANNER)
    assert g.wait_heartbeat(timeout=5.0) is not None, url
    g.mav.request_data_stream_send(g.target_system, 1, M.MAV_DATA_STREAM_ALL, 4, 1)
    assert command(g, M.MAV_CMD_SET_MESSAGE_INTERVAL, LOCAL_POSITION_NED, -1) == M.MAV_RESULT_ACCEPTED
    return g


@pytest.mark.timeout(60)
def test_ground_stations_attach_mid_flight_and_the_agents_link_is_unaffected():
    with sitl_process("--speedup", str(SPEEDUP), "--ekf-delay", "0.5") as sitl:
        assert len(sitl.gcs) == 2 and all(u.startswith("tcp:127.0.0.1:") for u in sitl.gcs)
        agent = ardupilot_in_the_air(sitl)
        rate_alone, sent1, north = fly(agent, 1.5, 0.0)
        gcs = [ground_station(sitl.gcs[0]), ground_station(f"tcp:127.0.0.1:{sitl.port}")]
        rate_watched, sent2, north = fly(agent, 1.5, north)
        for g in gcs:  # heartbeat and mode, position, and the streams it asked for
            hb = wait_for(g, lambda h: h.get_srcComponent() == 1, "HEARTBEAT", 3.0)
            assert hb.custom_mode == GUIDED and hb.base_mode & ARMED
            gp = wait_for(g, lambda p: True, "GLOBAL_POSITION_INT", 3.0)
            assert gp.relative_alt == pytest.approx(5000, abs=500)
            assert wait_for(g, lambda p: True, "LOCAL_POSITION_NED", 0.6) is None  # it stopped it
            assert command(g, M.MAV_CMD_DO_SET_MODE, CUSTOM, GUIDED) == M.MAV_RESULT_ACCEPTED
        lp = wait_for(agent, lambda p: True, "LOCAL_POSITION_NED", 2.0)
        assert lp.x > 10.0  # it followed the agent's setpoints north
        third = connect(int(sitl.gcs[1].rsplit(":", 1)[1]))  # the second ground-station port
        third.close()
        for g in gcs:
            g.close()
        time.sleep(0.2)  # the last setpoints in
        counters = exit_counters(sitl)
    assert rate_alone == pytest.approx(50.0, abs=1.5) and rate_watched == pytest.approx(50.0, abs=1.5)
    assert counters["setpoints_accepted"] == sent1 + sent2
    assert counters["tcp_connects"] == 4 and counters.get("tx_dropped_slow_client", 0) == 0


@pytest.mark.timeout(60)
def test_a_client_that_never_reads_does_not_slow_the_vehicle(tmp_path):
    """PX4 personality: its ground-station port streams ~260 messages per simulated second unasked; a
    client that never reads fills its 16 kB (and its socket's), the rest is dropped."""
    status = tmp_path / "status.json"
    args = ("--personality", "px4", "--speedup", str(SPEEDUP), "--ekf-delay", "0.5", "--status", str(status))
    with sitl_process(*args, "--client-buffer", "16384") as sitl:
        agent = connect(sitl.port)
        rate_alone, _, _ = fly(agent, 1.0, 0.0)
        stalled = socket.create_connection(("127.0.0.1", int(sitl.gcs[0].rsplit(":", 1)[1])))
        stalled.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        try:
            time.sleep(2.0)  # its queue fills
            t0, m0 = time.time(), wait_for(agent, lambda p: True, "LOCAL_POSITION_NED", 1.0)
            rate_stalled, _, _ = fly(agent, 1.5, 0.0)
            t1, m1 = time.time(), wait_for(agent, lambda p: True, "LOCAL_POSITION_NED", 1.0)
            time.sleep(1.2)  # a status written while it is stalled
            queued = [c["queued"] for c in json.loads(status.read_text())["clients"]]
        finally:
            stalled.close()
        counters = exit_counters(sitl)
    assert rate_alone == pytest.approx(30.0, abs=1.0) and rate_stalled == pytest.approx(30.0, abs=1.0)
    rtf = (m1.time_boot_ms - m0.time_boot_ms) / 1000.0 / (t1 - t0)
    assert rtf > 0.8 * SPEEDUP, rtf
    assert counters["tx_dropped_slow_client"] > 0
    assert len(queued) == 2 and max(queued) <= 16384


@pytest.mark.timeout(30)
def test_the_px4_personality_sends_its_ground_station_link_over_udp():
    port = free_tcp_port()  # a number no one uses (here for UDP)
    url = f"udpin:127.0.0.1:{port}"
    listener = mavutil.mavlink_connection(url, source_system=254)
    try:
        with sitl_process("--personality", "px4", "--speedup", str(SPEEDUP), "--udp", str(port)) as sitl:
            assert sitl.gcs[-1] == url
            assert listener.wait_heartbeat(timeout=5.0) is not None
            stamps = [
                listener.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=2.0) for _ in range(60)
            ]
            assert all(stamps)
            span = (stamps[-1].time_boot_ms - stamps[0].time_boot_ms) / 1000.0
            assert 59 / span == pytest.approx(50.0, abs=3.0)  # PX4 SITL's GCS link: 50 Hz, asked by nobody
            assert (
                command(listener, M.MAV_CMD_SET_MESSAGE_INTERVAL, LOCAL_POSITION_NED, -1) == 0
            )  # it answers
    finally:
        listener.close()
