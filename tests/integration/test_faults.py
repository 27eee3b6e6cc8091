"""Faults the fleet must survive: packet loss and delay, partitions, an agent crashing and
rejoining, the gate crashing and restarting, the vehicle link lost, a peer never starting, Ctrl-C.

The network faults run in process (deterministic, virtual clock); the process faults run the real
launcher, agents, gate and bundled SITL vehicles over loopback at speedup 4 (the crashes at 2)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from etc_agent.fleet.fault_sim import calm, held_back_run, run_measured, with_network, with_partition
from etc_agent.lab.faults import (
    SPEEDUP,
    fly_interrupted,
    fly_with_a_cut_link,
    fly_with_a_mute_peer,
    fly_with_crashes,
    gone,
    pids,
    ticks,
)
from etc_agent.records.agent_log import EndRecord, read_agent_log
from etc_agent.records.gate_log import read_gate_log
from network.scenario import load_scenario
from tests.paths import PAPER

pytestmark = pytest.mark.integration


# -- packet loss and delay -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def lossy_runs():
    """Plain ETC and ETC with a 0.25 s refresh on a gate that loses 20% and delays 50 ms, four seeds."""
    sc0 = load_scenario(PAPER)
    runs = {}
    for seed in (1, 2, 3, 4):
        sc = with_network(sc0, loss=0.2, latency_s=0.05, seed=seed)
        runs[seed] = (run_measured(sc, "etc"), run_measured(sc, "etc", refresh_s=0.25))
    return runs


def test_refresh_keeps_the_receivers_estimates_on_the_senders(lossy_runs):
    """Plain ETC: a lost sample leaves a receiver's estimate off the sender's own by more than twice the
    threshold for a long while; with the refresh the mismatch after the start-up transient stays
    within the threshold plus what 50 ms of delay and one digraph period add."""
    for plain, robust in lossy_runs.values():
        assert plain.gate.counters["dropped_loss"] > 3
        assert plain.meter.worst(2.0) > 0.065, plain.meter.worst(2.0)
        assert robust.meter.worst(2.0) < 0.045, robust.meter.worst(2.0)
        assert robust.meter.mean(1.0) < 0.6 * plain.meter.mean(1.0)


def test_refresh_improves_the_arrival_and_costs_a_fraction_of_the_periodic_baseline(lossy_runs):
    plain = [p.summary for p, _ in lossy_runs.values()]
    robust = [r.summary for _, r in lossy_runs.values()]
    assert all(s["arrival_spread_s"] < 0.2 for s in plain)  # plain ETC degrades: one seed passes 0.1 s
    assert all(s["arrival_spread_s"] < 0.05 for s in robust)
    assert sum(s["arrival_spread_s"] for s in robust) < sum(s["arrival_spread_s"] for s in plain)
    for p, r in zip(plain, robust, strict=True):
        assert r["events"] == pytest.approx(p["events"], abs=3)
        # about one packet per out-edge and refresh period: 6 edges, 21 s, 0.25 s -> about 500
        assert 5 * p["transmissions"] < r["transmissions"] < 700
    # the 100 Hz baseline sends about 4200 on the same digraphs


# -- partitions --------------------------------------------------------------------------------------
def test_a_vehicle_cut_off_for_three_seconds_recoordinates_when_it_is_back():
    """Vehicle 3 has no edge during [5, 8) s while a headwind holds it back: nobody hears of it, so the
    spread grows more than in the connected fleet; once back, its owed sample goes out at the first
    active edge and the fleet closes the gap."""
    still = calm(load_scenario(PAPER))
    _, t, connected = held_back_run(still, 3)
    run, t, spread = held_back_run(with_partition(still, 3, 5.0, 8.0), 3)

    def peak(x, a, b):
        return float(x[(t >= a) & (t < b)].max())

    on_3 = [e for e in run.gate.events if e.outcome == "delivered" and 3 in (e.sender, e.dest)]
    assert not [e for e in on_3 if 5.0 <= e.t_arrival < 8.0 - 1e-9]
    assert min(e.t_arrival for e in on_3 if e.t_arrival >= 8.0 - 1e-9) < 8.1
    assert peak(spread, 0.0, 5.0) < 0.01
    assert peak(spread, 5.0, 8.5) > peak(connected, 5.0, 8.5) + 0.02
    assert peak(spread, 14.0, 20.0) < 0.5 * peak(spread, 5.0, 8.5)
    assert run.summary["arrival_spread_s"] < 0.1


# -- an agent crashing, the gate crashing ------------------------------------------------------------
@pytest.fixture(scope="module")
def crash_run(tmp_path_factory):
    """Paper mission at speedup 2 with supervision and a 0.5 s refresh: agent 3 is killed at t = 6 s,
    the gate at t = 12 s or once agent 3 has rejoined (SIGKILL, no chance to clean up)."""
    out = tmp_path_factory.mktemp("crash") / "run"
    summary, code, text, t_agent, t_gate = fly_with_crashes(PAPER, out)
    return out, summary, code, text, t_agent, t_gate


@pytest.mark.timeout(240)
def test_a_crashed_agent_rejoins_and_all_five_arrive(crash_run):
    out, s, code, text, t_kill, _ = crash_run
    assert code == 0, text[-2000:]
    assert s["failures"] == [] and s["interrupted"] is None
    agent = [r for r in s["restarts"] if r["process"] == "agent_3"]
    assert len(agent) == 1 and agent[0]["code"] == -9 and agent[0]["t"] >= t_kill
    assert all(a is not None for a in s["arrival_s"]), s["arrival_s"]
    assert s["arrival_spread_s"] < 0.6, s["arrival_spread_s"]
    log = read_agent_log(out / "agent_3.jsonl")
    rejoined = log.messages("rejoined")
    assert len(rejoined) == 1
    t_rejoin, base = rejoined[0].t, rejoined[0].extra["seq_base"]
    t3 = [r.t for r in log.ticks]
    assert min(t3) < 1.0 and any(t_kill - 0.5 < t <= t_kill + 0.3 for t in t3)  # first life
    assert max(t3) > s["t_f"] and t_rejoin < t_kill + 10.0  # second life
    assert not [t for t in t3 if t_kill + 0.3 < t < t_rejoin - 1e-6]
    new = [r.seq for r in log.samples if r.t_k >= t_rejoin]
    old = [r.seq for r in log.samples if r.t_k < t_rejoin]
    assert new and min(new) == base + 1 > max(old)
    assert abs(rejoined[0].extra["gamma"] - t_kill) < 5.0
    gate_ev = read_gate_log(out / "gate" / "gate_events.jsonl").decisions
    assert any(e.sender == 3 and e.seq > base and e.outcome == "delivered" for e in gate_ev)
    last = log.records[-1]
    assert isinstance(last, EndRecord) and last.state == "arrived"
    for vid in (1, 2, 4, 5):  # the others kept flying: a tick every 50 Hz period, no gap
        t = np.array([r.t for r in ticks(out, vid)])
        assert np.diff(t).max() < 0.3, (vid, np.diff(t).max())
        assert s["exit_codes"][f"agent_{vid}"] == 0


@pytest.mark.timeout(240)
def test_a_crashed_gate_restarts_and_the_fleet_flies_on(crash_run):
    out, s, code, text, _, t_gate = crash_run
    gate = [r for r in s["restarts"] if r["process"] == "gate"]
    assert len(gate) == 1 and gate[0]["code"] == -9
    ev = read_gate_log(out / "gate" / "gate_events.jsonl")
    assert sum(m.outcome == "mission_start" for m in ev.missions) == 2  # the new life got the announcement
    after = [e for e in ev.decisions if e.outcome == "delivered" and e.t > t_gate + 1.0]
    assert len({e.sender for e in after}) >= 3, after
    assert (out / "gate" / "status_life1.json").exists()
    # every sample an agent took from rx was a delivery the summary counts (the killed life's included)
    taken = sum(len(read_agent_log(out / f"agent_{v}.jsonl").rx) for v in range(1, 6))
    assert 0 < taken <= s["deliveries"], (taken, s["deliveries"])
    for vid in s["exit_codes"]:
        if vid.startswith("agent_") and "~" not in vid:
            assert s["exit_codes"][vid] == 0
    assert all(gone(pid) for pid in pids(out).values())


# -- Ctrl-C --------------------------------------------------------------------------------------------
@pytest.mark.timeout(240)
def test_ctrl_c_mid_mission_ends_every_log_and_process_and_writes_the_summary(tmp_path):
    out = tmp_path / "run"
    s, code, text, t_int = fly_interrupted(PAPER, out)
    assert code == 1, text[-2000:]
    assert s["interrupted"] == "SIGINT"
    assert any("interrupted by SIGINT" in f for f in s["failures"]), s["failures"]
    for vid in range(1, 6):
        last = read_agent_log(out / f"agent_{vid}.jsonl").records[-1]
        assert isinstance(last, EndRecord) and last.state == "stopped", last
        assert last.t >= t_int - 0.1
    assert all(gone(pid) for pid in pids(out).values())
    ev = (out / "gate" / "status.json").read_text()
    assert json.loads(ev)["stopped"] is True


# -- a peer that never gets ready ----------------------------------------------------------------------
@pytest.mark.timeout(240)
def test_a_peer_that_never_gets_ready_stops_the_start_with_its_id(tmp_path):
    """Vehicle 2's URL is a socket that accepts and never speaks (a vehicle that does not boot): the
    launcher waits --ready-timeout mission s, names vehicle 2 only, and nothing flies or is left over."""
    r = fly_with_a_mute_peer(tmp_path)
    assert r.code == 1
    msg = "; ".join(r.summary["failures"])
    assert "vehicles [2] not ready after 60 mission s" in msg, msg
    assert 60.0 / SPEEDUP <= r.wall_s < 60.0 / SPEEDUP + 40.0
    assert not read_agent_log(r.out / "agent_1.jsonl").ticks
    assert all(gone(pid) for pid in pids(r.out).values())


# -- the vehicle link lost -----------------------------------------------------------------------------
@pytest.mark.timeout(240)
def test_a_lost_vehicle_link_is_noticed_the_vehicle_holds_and_the_agent_recovers(tmp_path):
    r = fly_with_a_cut_link(tmp_path)
    assert r.code == 0, r.text[-2000:]
    log = read_agent_log(r.out / "agent_1.jsonl")
    lost = log.messages("vehicle link lost")
    back = log.messages("vehicle link back")
    assert len(lost) == 1 and r.t_cut < lost[0].t < r.t_cut + 1.0 + 0.5, lost  # --link-timeout 1 s
    assert len(back) == 1 and back[0].t > lost[0].t + 4.0
    assert r.agent_cpu < 0.4, f"the agent used {r.agent_cpu:.0%} of a core on a dead link"
    assert r.proxy_connections >= 2  # pymavlink reconnected
    tick_t = [x.t for x in log.ticks]
    assert max(tick_t) > r.t_f and np.diff(tick_t).max() < 0.3  # it kept its loop, and finished
    # the vehicle held: its own telemetry (tlog) shows it at rest once GUID_TIMEOUT has passed
    assert r.speeds_held and max(r.speeds_held) < 0.5, r.speeds_held[-5:]
