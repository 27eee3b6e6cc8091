"""Faults the fleet must survive (issue 6): packet loss and delay, partitions, an agent crashing and
rejoining, the gate crashing and restarting, the vehicle link lost, a peer never starting, Ctrl-C.

The network faults run in process (deterministic, virtual clock); the process faults run the real
launcher, agents, gate and bundled SITL vehicles over loopback at speedup 2."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from etc_agent.fault_sim import run_measured, with_network, with_partition
from etc_agent.inprocess import PrescribedErrorVehicle, prescribed_vehicles, run_inprocess
from network.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "scenarios" / "paper_5uav.toml"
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
    assert all(s["arrival_spread_s"] < 0.1 for s in plain + robust)
    assert sum(s["arrival_spread_s"] for s in robust) < sum(s["arrival_spread_s"] for s in plain)
    for p, r in zip(plain, robust, strict=True):
        assert r["events"] == pytest.approx(p["events"], abs=3)
        # about one packet per out-edge and refresh period: 6 edges, 21 s, 0.25 s -> about 500
        assert 5 * p["transmissions"] < r["transmissions"] < 700
    # the 100 Hz baseline sends about 4200 on the same digraphs


# -- partitions --------------------------------------------------------------------------------------
@dataclasses.dataclass
class Headwind(PrescribedErrorVehicle):
    """A path follower pushed back along +y by up to ``lag`` metres while ``t0 <= t < t1``."""

    t0: float = 5.0
    t1: float = 8.0
    lag: float = 2.0

    def error(self):
        e, de = super().error()
        if self.t0 <= self.t < self.t1:
            e = e + np.array([0.0, -self.lag * min(1.0, self.t - self.t0), 0.0])
        return e, de


def _spread_run(sc):
    vehicles = prescribed_vehicles(sc)
    vehicles[3] = Headwind(np.zeros(3))
    run = run_inprocess(sc, vehicles)
    t = np.array(run.traces[0].t)
    g = np.array([tr.gamma for tr in run.traces])
    return run, t, g.max(axis=0) - g.min(axis=0)


def test_a_vehicle_cut_off_for_three_seconds_recoordinates_when_it_is_back():
    """Vehicle 3 has no edge during [5, 8) s while a headwind holds it back: nobody hears of it, so the
    spread grows more than in the connected fleet; once back, its owed sample goes out at the first
    active edge and the fleet closes the gap."""
    sc0 = load_scenario(PAPER)
    calm = dataclasses.replace(
        sc0, vehicles=tuple(dataclasses.replace(v, initial_offset=np.zeros(3)) for v in sc0.vehicles)
    )
    cut = with_partition(calm, 3, 5.0, 8.0)
    _, t, connected = _spread_run(calm)
    run, t, spread = _spread_run(cut)

    def peak(x, a, b):
        return float(x[(t >= a) & (t < b)].max())

    on_3 = [e for e in run.gate.events if e.outcome == "delivered" and 3 in (e.sender, e.dest)]
    assert not [e for e in on_3 if 5.0 <= e.t_arrival < 8.0 - 1e-9]
    assert min(e.t_arrival for e in on_3 if e.t_arrival >= 8.0 - 1e-9) < 8.1
    assert peak(spread, 0.0, 5.0) < 0.01
    assert peak(spread, 5.0, 8.5) > peak(connected, 5.0, 8.5) + 0.02
    assert peak(spread, 14.0, 20.0) < 0.5 * peak(spread, 5.0, 8.5)
    assert run.summary["arrival_spread_s"] < 0.1
