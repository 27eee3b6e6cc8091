"""The coordinator's rules on a simulated fleet: the trigger bound, exact event times, monotone virtual
time, the sending rules, and the periodic baseline on the same code path."""

import numpy as np
import pytest

from etc_agent.coordination.agent_core import AgentCore
from etc_agent.fleet.inprocess import prescribed_vehicles, run_inprocess
from network.scenario import parse_scenario
from tests.etc_agent.conftest import line_doc, line_scenario


@pytest.fixture(scope="module")
def etc_run(lines):
    """One ETC run, checking the trigger bound after every tick of every agent."""
    worst = {"excess": 0.0}

    def check(t, agents):
        for a in agents.values():
            c = a.coord
            h = c.cfg.trigger.h(t)
            worst["excess"] = max(worst["excess"], abs(c.own_error()) - h)

    run = run_inprocess(lines, prescribed_vehicles(lines), "etc", on_tick=check)
    run.worst = worst
    return run


def test_estimation_error_never_exceeds_the_threshold(etc_run):
    assert etc_run.worst["excess"] <= 1e-5


def test_samples_are_stamped_at_the_exact_event_time(lines):
    """At each event the error from the previous sample is at the threshold (to the event tolerance):
    the stamp is the crossing instant, not the end of a tick or sub-step."""
    run = run_inprocess(lines, prescribed_vehicles(lines), "etc", t_end=6.0, keep_samples=True)
    for a in run.agents.values():
        est, h = a.coord.cfg.estimator, a.coord.cfg.trigger.c1
        samples = run.samples[a.vid]
        assert len(samples) >= 3, f"vehicle {a.vid} sampled {len(samples)} times"
        for prev, s in zip(samples, samples[1:], strict=False):
            e = est.propagate(prev, s.t_k)[0] - s.gamma
            assert abs(abs(e) - h) < 1e-4, (a.vid, s.t_k, e)
        assert not all(abs(s.t_k / 0.005 - round(s.t_k / 0.005)) < 1e-6 for s in samples)


def test_virtual_time_is_nondecreasing_and_within_bounds(etc_run):
    for tr in etc_run.traces:
        g = np.array(tr.gamma)
        assert np.all(np.diff(g) >= 0.0)
        assert g.min() >= 0.0 and g.max() <= etc_run.scenario.t_f
        assert np.all(np.array(tr.gamma_dot) >= 0.0)
        assert g[-1] == etc_run.scenario.t_f


def test_vehicles_with_initial_offsets_trigger_more_often(etc_run):
    """Paper, Fig. event: 3, 4 and 5 (initial path-following errors) sample more often than 1 and 2,
    first of all while their errors are large; later events thin out."""
    early = [sum(t < 2.0 for t in tr.sample_times) for tr in etc_run.traces]
    assert min(early[2:]) > max(early[:2]), early
    ev = etc_run.summary["events"]
    assert sum(ev[2:]) / 3 > sum(ev[:2]) / 2, ev
    for tr in etc_run.traces[2:]:
        first, last = tr.sample_times[:3], tr.sample_times[-3:]
        assert np.mean(np.diff(first)) < np.mean(np.diff(last))


def test_coordination_error_settles_near_zero(etc_run):
    s = etc_run.summary
    assert s["max_gamma_spread_after_5s"] > s["max_gamma_spread_after_10s"]
    assert s["max_gamma_spread_after_10s"] < 0.1
    assert s["arrival_spread_s"] < 0.05


def test_every_sample_reaches_every_out_neighbour_whose_edge_was_active(etc_run):
    """The sending rule's invariant: a sample reaches each out-neighbour whose edge is active at some tick
    from the tick it is sent on (the first tick at or after its event time) to the tick before the next
    sample is sent; the ticks are the harness's own instants (the traces' times), the ones at which the
    agents transmit and the gate judges the edge."""
    sched = etc_run.scenario.schedule
    ticks = np.array(etc_run.traces[0].t)
    assert all(tr.t == etc_run.traces[0].t for tr in etc_run.traces)
    # Packets sent on the last tick are never delivered inside the run: the last tick is not checked.
    delivered = {(e.sender, e.dest, e.seq) for e in etc_run.gate.events if e.outcome == "delivered"}
    checked = 0
    for tr in etc_run.traces:
        j = tr.vid
        sent_on = np.searchsorted(ticks, tr.sample_times, side="left")  # tick index a sample leaves on
        nxt = [*sent_on[1:], len(ticks) - 1]
        for seq, (k0, k1) in enumerate(zip(sent_on, nxt, strict=True), start=1):
            if k0 == k1 and seq < len(sent_on):
                continue  # superseded within the same tick: only the latest sample is ever sent
            for i in etc_run.agents[j].coord.out_candidates:
                if any(sched.active(i, j, float(t)) for t in ticks[k0:k1]):
                    assert (j, i, seq) in delivered, f"sample {seq} of {j} never reached {i}"
                    checked += 1
    assert checked > 20


def test_the_gate_never_delivers_on_an_inactive_edge(etc_run):
    sched = etc_run.scenario.schedule
    for e in etc_run.gate.events:
        if e.outcome == "delivered":
            assert sched.active(e.dest, e.sender, e.t_arrival)


def test_periodic_baseline_samples_on_its_grid_through_the_same_code():
    sc = line_scenario()
    run = run_inprocess(sc, prescribed_vehicles(sc), "periodic:50", t_end=3.0)
    for tr in run.traces:
        assert len(tr.sample_times) == 150
        assert all(abs(t * 50 - round(t * 50)) < 1e-6 for t in tr.sample_times)
    assert run.summary["deliveries"] > 100


def test_arrival_regulation_brings_the_fleet_to_t_f():
    """Beyond the paper: the plain law arrives early (vehicles 3 and 5 start ahead); regulating the pace
    on the schedule lag brings the mean arrival within 10 ms of t_f at no cost in spread or messages."""
    plain_sc, reg_sc = line_scenario(0.0), line_scenario(0.5)
    plain = run_inprocess(plain_sc, prescribed_vehicles(plain_sc)).summary
    reg = run_inprocess(reg_sc, prescribed_vehicles(reg_sc)).summary
    assert plain["mean_arrival_minus_tf_s"] < -0.05
    assert abs(reg["mean_arrival_minus_tf_s"]) < 0.010
    assert reg["arrival_spread_s"] <= plain["arrival_spread_s"] + 0.005
    assert sum(reg["events"]) <= 1.5 * sum(plain["events"])


def test_refresh_resends_the_latest_sample_on_each_out_edge_every_refresh_period(lines):
    """Robust mode: from a sender's first event on, each out-neighbour gets the sender's latest sample
    at least every refresh_s (plus the wait for its edge, at most one digraph period), never an older one;
    refresh_s = 0 is the paper's rule (no periodic resends)."""
    from etc_agent.coordination.agent_core import AgentCore

    refresh, period = 0.3, 0.09
    agents = {v.id: AgentCore(lines, v.id, refresh_s=refresh) for v in lines.vehicles}
    run = run_inprocess(lines, prescribed_vehicles(lines), agents=agents, t_end=6.0, keep_samples=True)
    plain = run_inprocess(lines, prescribed_vehicles(lines), t_end=6.0)
    by_edge: dict[tuple[int, int], list] = {}
    for e in run.gate.events:
        if e.outcome == "delivered":
            by_edge.setdefault((e.sender, e.dest), []).append(e)
    assert len(by_edge) == 6
    for (j, i), evs in by_edge.items():
        ts = np.array([e.t_arrival for e in evs if e.t_arrival <= 6.0 - refresh - period])
        assert np.all(np.diff(ts) <= refresh + period + 0.011), (j, np.diff(ts).max())
        seqs = [e.seq for e in evs]
        assert seqs == sorted(seqs)
        # Never an older one: each delivery carries the latest sample j had taken when it was sent.
        taken = [(s.t_k, s.seq) for s in run.samples[j]]
        for e in evs:
            latest = max(seq for t_k, seq in taken if t_k <= e.t_send)
            assert e.seq == latest, f"{j} -> {i} at {e.t_send}: sample {e.seq}, latest {latest}"
    assert run.summary["transmissions"] - plain.summary["transmissions"] > 6 * 3.0 / (refresh + period)
    assert run.summary["events"] == plain.summary["events"]


def test_a_path_that_ends_at_rest_arrives_along_its_last_chord():
    """Lines that stop on their final point (p_d'(t_f) = 0): the arrival plane faces the way the vehicle
    comes, and the prescribed fleet arrives at t_f; a cruising end keeps p_d'(t_f) as the normal."""
    doc = line_doc()
    for v in doc["vehicles"]:
        x = v["control_points"][0][0]
        v["control_points"] = [[x, 0.0, 20.0], [x, 50.0, 20.0], [x, 150.0, 20.0], [x, 150.0, 20.0]]
        v["initial_offset"] = [0.0, 0.0, 0.0]
    sc = parse_scenario(doc, "rest")
    core = AgentCore(sc, 1)
    point, normal = core.arrival_plane()
    assert np.linalg.norm(core.vel_path(sc.t_f)) < 1e-9
    np.testing.assert_allclose(point, [10.0, 150.0, 20.0], atol=1e-9)
    assert normal[1] > 0 and abs(normal[0]) + abs(normal[2]) < 1e-9
    run = run_inprocess(sc, prescribed_vehicles(sc), margin_s=1.0)
    assert all(a == pytest.approx(sc.t_f, abs=0.05) for a in run.summary["arrival_s"]), run.summary
    cruise = AgentCore(line_scenario(), 1)
    np.testing.assert_allclose(cruise.arrival_plane()[1], cruise.vel_path(21.1))
