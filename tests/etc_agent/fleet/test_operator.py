"""``etc-fleet status`` / ``start`` against a real etc-gate process (a zenoh router on loopback) with fake
agents: real PeerLink sessions that report what a real agent would."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest

from etc_agent.agent.peer_link import PeerLink
from etc_agent.fleet.operator_cli import (
    AgentRow,
    Follow,
    finished,
    fleet_rows,
    main,
    readiness_problems,
    start,
    start_lead,
    status,
)
from etc_agent.lab.faults import gone
from etc_agent.lab.sitl import gate_process
from etc_agent.records.agent_log import AgentLog, read_agent_log
from etc_agent.records.gate_log import read_gate_log
from network.mission import AgentStatus
from network.packet import SampleFilter
from network.scenario import load_scenario
from network.zenoh_config import ZenohSettings, free_tcp_port
from tests.paths import PAPER

SCENARIO = """
format = 1
[mission]
name = "op_test"
fleet = "optest{port}"
t_f = 2.0
[topology]
kind = "periodic"
slot_s = 0.03
digraphs = [[[2, 1], [3, 2], [1, 3]]]
[[vehicles]]
id = 1
control_points = [[0.0, 0.0, 10.0], [0.0, 0.0, 10.0], [4.0, 0.0, 10.0], [4.0, 0.0, 10.0]]
[[vehicles]]
id = 2
control_points = [[0.0, 5.0, 10.0], [0.0, 5.0, 10.0], [4.0, 5.0, 10.0], [4.0, 5.0, 10.0]]
[[vehicles]]
id = 3
control_points = [[0.0, 9.0, 10.0], [0.0, 9.0, 10.0], [4.0, 9.0, 10.0], [4.0, 9.0, 10.0]]
"""


@pytest.fixture
def fleet(tmp_path: Path):
    """(client settings, endpoint, scenario path, scenario) with etc-gate running (killed after)."""
    port = free_tcp_port()
    scen = tmp_path / "op_test.toml"
    scen.write_text(SCENARIO.format(port=port))
    with gate_process(scen, tmp_path, port=port) as (_, ep):
        yield ZenohSettings("client", connect=(ep,)), ep, scen, load_scenario(scen)


def agent(settings: ZenohSettings, sc, vid: int) -> PeerLink:
    return PeerLink(sc.fleet, vid, settings, SampleFilter(t_f=sc.t_f))


@pytest.mark.integration  # a real etc-gate process
def test_status_lists_alive_agents_with_their_reports(fleet, capsys):
    settings, ep, scen, sc = fleet
    with agent(settings, sc, 1) as a1, agent(settings, sc, 2) as a2:
        a1.report("ready", (1.0, 2.0, 10.0), detail="ardupilot sys 1")
        a2.report("starting")
        rows = status(settings, sc.fleet, sc.ids, settle_s=1.0)
        assert [(r.id, r.alive, r.state) for r in rows] == [
            (1, True, "ready"),
            (2, True, "starting"),
            (3, False, "-"),
        ]
        assert rows[0].position_enu == (1.0, 2.0, 10.0) and rows[0].detail == "ardupilot sys 1"
        assert rows[0].pid > 0
        code = main(["status", "--zenoh", ep, "--scenario", str(scen), "--json", "--settle", "1"])
        doc = json.loads(capsys.readouterr().out)
    assert code == 1  # agent 3 is missing
    assert doc["fleet"] == sc.fleet
    assert [(r["id"], r["alive"], r["state"]) for r in doc["agents"]][:2] == [
        (1, True, "ready"),
        (2, True, "starting"),
    ]


@pytest.mark.integration  # a real etc-gate process
def test_start_refuses_naming_the_missing_and_the_failed_agent(fleet):
    settings, _, _, sc = fleet
    lines: list[str] = []
    with agent(settings, sc, 1) as a1, agent(settings, sc, 2) as a2:
        a1.report("ready", (0.0, 0.0, 10.0))
        a2.report("failed", detail="arming refused for 120 mission s (PreArm: GPS)")
        t0 = time.monotonic()
        code = start(settings, sc, speedup=4.0, ready_timeout_s=5.0, out=lines.append)
        took = time.monotonic() - t0
        time.sleep(0.3)
        assert a1.mission() is None  # nothing was announced
    assert code == 1
    text = "\n".join(lines)
    assert "agent 2: state failed (arming refused for 120 mission s (PreArm: GPS)), not ready" in text
    assert "agent 3: not alive" in text
    assert "agent 1" not in "\n".join(ln for ln in lines if ln.startswith("  agent"))
    assert took < 3.0  # a failed agent ends the wait at once


@pytest.mark.integration  # a real etc-gate process
def test_start_refuses_an_agent_that_never_gets_ready(fleet):
    settings, _, _, sc = fleet
    lines: list[str] = []
    with agent(settings, sc, 1) as a1, agent(settings, sc, 2) as a2, agent(settings, sc, 3) as a3:
        for a in (a1, a2):
            a.report("ready")
        a3.report("starting")
        assert start(settings, sc, speedup=4.0, ready_timeout_s=1.5, out=lines.append) == 1
    assert [ln.strip() for ln in lines if ln.startswith("  agent")] == ["agent 3: state starting, not ready"]


@pytest.mark.integration  # a real etc-gate process
def test_start_announces_the_epoch_and_follows_the_agents_to_arrival(fleet):
    settings, _, _, sc = fleet
    lines: list[str] = []
    result: dict = {}
    speedup = 4.0
    with agent(settings, sc, 1) as a1, agent(settings, sc, 2) as a2, agent(settings, sc, 3) as a3:
        links = (a1, a2, a3)
        for a in links:
            a.report("ready")
        t_call = time.time()
        th = threading.Thread(
            target=lambda: result.update(code=start(settings, sc, speedup, wait=True, out=lines.append))
        )
        th.start()
        try:
            got = [a.wait_mission(10.0) for a in links]
            assert all(m is not None for m in got)
            assert len({m.epoch for m in got}) == 1
            m = got[0]
            assert (m.speedup, m.t_f, m.kind) == (speedup, sc.t_f, "start")
            lead = start_lead(sc, speedup, None)
            assert t_call < m.epoch - lead + 0.5 and m.epoch > time.time()
            assert t_call <= m.sent <= m.epoch - lead + 0.5  # the wall time of sending
            for a in links:
                a.report("running")
            time.sleep(max(0.0, m.epoch - time.time()) + 0.3)
            for a in links:
                a.report("arrived", (4.0, 0.0, 10.0))
        finally:
            th.join(timeout=30)
    assert result["code"] == 0, lines
    assert f"EPOCH {m.epoch:.6f}" in lines
    assert "all 3 agents arrived" in lines
    assert any("agent 2: running" in ln for ln in lines)


@pytest.mark.integration  # a real etc-gate process
def test_start_out_keeps_the_logs_the_agents_and_the_gate_send(fleet, tmp_path):
    """Each fake agent's AgentLog streams through its PeerLink as a real agent's does; the operator copies
    the lines into its run folder with the gate's and serves its view (``--view``), and writes the
    summary and the recording once the agents are gone."""
    settings, _, _, sc = fleet
    run = tmp_path / "followed"
    lines: list[str] = []
    result: dict = {}
    follow = Follow(run, view=True, linger=0.0)
    th = threading.Thread(
        target=lambda: result.update(code=start(settings, sc, 4.0, out=lines.append, follow=follow))
    )
    links = [agent(settings, sc, vid) for vid in sc.ids]
    logs = [AgentLog(tmp_path / "agents" / f"agent_{vid}.jsonl") for vid in sc.ids]
    try:
        for a, log in zip(links, logs, strict=True):
            a.__enter__()
            log.stream_to(a.put_log)
            a.report("ready")
        th.start()
        m = links[0].wait_mission(10.0)
        assert m is not None
        for k in range(50):  # 1 mission s of ticks at 50 Hz
            for vid, log in zip(sc.ids, logs, strict=True):
                log.write("tick", t=0.02 * k, g=0.02 * k, gd=1.0, pos=[0.0, 5.0 * vid, 10.0], epf=[0, 0, 0])
        for a, log in zip(links, logs, strict=True):
            log.write("end", t=1.0, state="arrived")
            log.stream_to(None)
            a.report("arrived", (4.0, 0.0, 10.0))
        time.sleep(0.5)
    finally:
        for a, log in zip(links, logs, strict=True):
            log.close()
            a.__exit__(None, None, None)  # gone: the operator stops waiting for the logs
        th.join(timeout=40)
    assert result["code"] == 0, lines
    for vid in sc.ids:
        copy = read_agent_log(run / f"agent_{vid}.jsonl")
        assert [round(t.t, 2) for t in copy.ticks] == [round(0.1 * k + 0.08, 2) for k in range(10)]  # thinned
        assert copy.ends[-1].state == "arrived" and copy.skipped == 0
    gate = read_gate_log(run / "gate" / "gate_events.jsonl")
    assert [r.outcome for r in gate.missions] == ["mission_start"] and gate.skipped == 0  # the gate's log
    info = json.loads((run / "run.json").read_text())
    assert info["mode"] == "hosts" and float((run / "epoch").read_text()) == m.epoch
    assert info["view"]["url"].startswith("http://127.0.0.1:") and gone(info["view"]["pid"])
    assert (run / "recording.rrd").stat().st_size > 0
    summary = json.loads((run / "summary.json").read_text())
    assert summary["logs_received"]["rejected_name"] == 0 and summary["logs_received"]["lines"] >= 3 * 11
    assert any(ln.startswith(f"run folder {run}") for ln in lines)


@pytest.mark.integration  # a real etc-gate process
def test_start_out_refused_or_on_a_used_folder_flies_nothing(fleet, tmp_path, capsys):
    settings, ep, scen, sc = fleet
    run = tmp_path / "refused"
    with agent(settings, sc, 1) as a1:
        a1.report("ready")
        assert start(settings, sc, 4.0, ready_timeout_s=1.0, out=print, follow=Follow(run)) == 1
        mine = tmp_path / "mine"
        mine.mkdir()
        assert start(settings, sc, 4.0, ready_timeout_s=1.0, out=print, follow=Follow(mine)) == 1
    assert not run.exists()  # nothing flew: the folder it made is gone, free for the next try
    assert list(mine.iterdir()) == []  # a folder of the user's: only what it wrote there is gone
    used = tmp_path / "used"
    used.mkdir()
    (used / "agent_1.jsonl").write_text("")
    assert main(["start", "--zenoh", ep, "--scenario", str(scen), "--out", str(used)]) == 2
    assert "already holds a run" in capsys.readouterr().err


def test_the_rules_of_readiness_rows_and_lead():
    st = {1: AgentStatus("f", 1, "ready"), 4: AgentStatus("f", 4, "running", None, 7, "x")}
    rows = fleet_rows([1, 2], alive=[1, 4], statuses=st)
    assert [r.id for r in rows] == [1, 2, 4]  # an unexpected agent is shown too
    assert rows[2] == AgentRow(4, True, "running", None, 7, "x")
    assert readiness_problems(rows, [1, 2]) == [
        "agent 2: not alive (no liveliness token: not started, crashed or unreachable)"
    ]
    assert readiness_problems(rows, [1]) == []
    gone = fleet_rows([1], alive=[], statuses={1: AgentStatus("f", 1, "ready")})
    assert readiness_problems(gone, [1])[0].startswith("agent 1: not alive")  # a report of a dead agent
    assert not finished(rows, [1]) and finished(gone, [1])
    sc = load_scenario(PAPER)
    runup = 150.0 / 21.1 / 2.0  # cruise speed / run-up acceleration
    assert start_lead(sc, 2.0, None) == pytest.approx((runup + 1.0) / 2.0 + 0.3)
    assert start_lead(sc, 2.0, 5.0) == 5.0
    with pytest.raises(ValueError, match="shorter than the run-up"):
        start_lead(sc, 1.0, 1.0)


def test_main_names_a_bad_endpoint_and_a_missing_scenario(capsys):
    assert main(["start", "--zenoh", "tcp/10.1.2.3:7447", "--scenario", "x.toml"]) == 2
    assert "not a loopback address" in capsys.readouterr().err
    assert main(["start", "--zenoh", "tcp/127.0.0.1:7447"]) == 2
    assert "--scenario" in capsys.readouterr().err


def test_the_fleet_key_gives_the_operator_the_fleets_credentials(tmp_path, capsys):
    from etc_agent.fleet.operator_cli import _resolve, build_parser
    from network.auth import FleetSecret, client_auth, write_key_file

    key = tmp_path / "fleet.key"
    write_key_file(key)
    args = build_parser().parse_args(
        ["status", "--zenoh", "tcp/127.0.0.1:7447", "--fleet-key-file", str(key)]
    )
    settings, _, _ = _resolve(args)
    assert settings.auth == client_auth(FleetSecret.load(key))
    (tmp_path / "bad.key").write_text("00")
    assert (
        main(
            [
                "status",
                "--zenoh",
                "tcp/127.0.0.1:7447",
                "--fleet",
                "f",
                "--fleet-key-file",
                str(tmp_path / "bad.key"),
            ]
        )
        == 2
    )
    assert "bad.key" in capsys.readouterr().err


@pytest.mark.integration  # a real etc-gate process
def test_an_operator_without_the_fleet_key_is_refused_by_a_keyed_router_with_a_message(tmp_path, capsys):
    from network.auth import write_key_file

    port = free_tcp_port()
    scen = tmp_path / "op_test.toml"
    scen.write_text(SCENARIO.format(port=port))
    key = tmp_path / "fleet.key"
    write_key_file(key)
    with gate_process(scen, tmp_path, "--fleet-key-file", str(key), port=port) as (_, ep):
        argv = ["status", "--zenoh", ep, "--scenario", str(scen), "--settle", "0.2"]
        assert main(argv) == 1
        err = capsys.readouterr().err
        assert "cannot join the fleet's router" in err and "fleet key" in err
        assert main([*argv, "--fleet-key-file", str(key)]) == 1  # joined; no agent alive
        assert "optest" in capsys.readouterr().out
