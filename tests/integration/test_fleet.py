"""The paper's mission end to end: gate, five bundled SITL vehicles and five agents as real processes
over loopback MAVLink and zenoh, and the same mission in process."""

from __future__ import annotations

import json
import os
import signal
import time

import pytest

from etc_agent.fleet.supervisor import FleetOptions, run_fleet
from etc_agent.lab.faults import SPEEDUP, gone, launcher
from etc_agent.records.agent_log import read_agent_log
from network.scenario import load_scenario
from tests.integration.fleet_checks import deliveries_on_inactive_edges, missing_samples
from tests.paths import PAPER

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def process_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("fleet") / "run"
    opts = FleetOptions(PAPER, speedup=SPEEDUP, out=out, figures=False, progress=False)
    folder, summary = run_fleet(opts)
    return folder, summary


@pytest.fixture(scope="module")
def inprocess_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("fleet_ip") / "run"
    return run_fleet(FleetOptions(PAPER, inprocess=True, out=out, figures=False, progress=False))


@pytest.mark.timeout(240)
def test_the_paper_mission_flies_as_real_processes(process_run):
    run, s = process_run
    assert s["failures"] == [], s["failures"]
    assert s["mode"] == "processes"
    assert all(a is not None for a in s["arrival_s"]), s["arrival_s"]
    assert s["arrival_spread_s"] < 0.1, s["arrival_spread_s"]
    assert abs(s["mean_arrival_minus_tf_s"]) < 0.1, s["mean_arrival_minus_tf_s"]
    ev = s["events"]
    assert sum(ev[2:]) / 3 > sum(ev[:2]) / 2, ev
    assert s["min_separation_m"] >= 10.0 - s["max_path_error_m_after_5s"] - 0.5
    assert s["deliveries"] > 0 and s["rejected_packets"] == 0
    # each vehicle booted at its ground point: all took off at once and kept apart before the start
    assert s["min_separation_before_start_m"] >= 10.0, s["min_separation_before_start_m"]
    for vid in range(1, 6):
        assert not read_agent_log(run / f"agent_{vid}.jsonl").messages("shared home: taking off in turn")


@pytest.mark.timeout(240)
def test_the_run_folder_holds_logs_tlogs_and_run_json(process_run):
    run, s = process_run
    info = json.loads((run / "run.json").read_text())
    assert info["zenoh_endpoint"].startswith("tcp/127.0.0.1:")
    assert [v["id"] for v in info["vehicles"]] == [1, 2, 3, 4, 5]
    assert all(v["mavlink"].startswith("tcp:127.0.0.1:") for v in info["vehicles"])
    for v in info["vehicles"]:  # each bundled vehicle's two ground-station ports beside the agent's
        assert len(v["gcs"]) == 2 and all(u.startswith("tcp:127.0.0.1:") for u in v["gcs"]), v
        assert v["mavlink"] not in v["gcs"]
    for vid in range(1, 6):
        assert (run / f"agent_{vid}.jsonl").stat().st_size > 10_000
        assert (run / f"vehicle_{vid}.tlog").stat().st_size > 10_000
    for key in (
        "t_f",
        "arrival_s",
        "arrival_spread_s",
        "events",
        "transmissions",
        "deliveries",
        "max_gamma_spread_after_5s",
        "max_gamma_spread_after_10s",
        "max_gamma_dot_error_after_5s",
        "max_path_error_m_after_5s",
        "min_separation_m",
        "dropped_packets",
        "rejected_packets",
        "mission_wall_s",
        "speedup",
        "mode",
        "comm",
    ):
        assert key in s, key
    assert all(gone(pid) for pid in info["pids"].values()), "a child outlived the run"
    # the bundled vehicles took the announced epoch: their mission time (wind) is the agents'
    epoch = float((run / "epoch").read_text())
    for vid in range(1, 6):
        st = json.loads((run / f"vehicle_{vid}_status.json").read_text())
        assert st["counters"].get("bad_epoch_file", 0) == 0
        assert st["mission_time"] == pytest.approx(SPEEDUP * (st["wall"] - epoch), abs=0.3), st


@pytest.mark.timeout(240)
def test_the_gate_follows_the_digraph_and_no_owed_sample_is_missing(process_run):
    run, _ = process_run
    sc = load_scenario(run / "scenario.toml")
    assert deliveries_on_inactive_edges(run, sc) == []
    assert missing_samples(run, sc) == []


def test_the_inprocess_mission_matches_the_paper_shape(inprocess_run):
    run, s = inprocess_run
    assert s["mode"] == "inprocess" and s["failures"] == []
    assert s["arrival_spread_s"] < 0.1 and abs(s["mean_arrival_minus_tf_s"]) < 0.1
    ev = s["events"]
    assert min(ev[2:]) > max(ev[:2]), ev
    sc = load_scenario(run / "scenario.toml")
    assert deliveries_on_inactive_edges(run, sc) == []
    assert missing_samples(run, sc) == []


@pytest.mark.timeout(240)
def test_inprocess_and_processes_agree(process_run, inprocess_run):
    (_, p), (_, i) = process_run, inprocess_run
    assert sum(p["events"]) == pytest.approx(sum(i["events"]), abs=12)
    for a, b in zip(p["arrival_s"], i["arrival_s"], strict=True):
        assert a == pytest.approx(b, abs=0.08)


@pytest.mark.timeout(240)
def test_a_killed_agent_ends_the_run_cleanly_with_a_report(tmp_path):
    out = tmp_path / "run"
    with launcher(out, PAPER) as proc:
        deadline = time.monotonic() + 150
        victim = None
        while time.monotonic() < deadline and victim is None:
            time.sleep(0.2)
            log = out / "agent_3.jsonl"
            if log.exists() and '"k":"tick"' in log.read_text(errors="replace"):
                victim = json.loads((out / "run.json").read_text())["pids"]["agent_3"]
        assert victim is not None, "the mission never started"
        time.sleep(1.0)
        os.kill(victim, signal.SIGKILL)
        text, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1
    summary = json.loads((out / "summary.json").read_text())
    assert any("agent_3" in f and "-9" in f for f in summary["failures"]), summary["failures"]
    info = json.loads((out / "run.json").read_text())
    assert all(gone(pid) for pid in info["pids"].values())
    assert b"agent_3" in text
