"""Checks of a run folder shared by the fleet tests: the gate's topology rule, the sending rule and the
view's recording."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import psutil
from rerun.chunk import RrdReader

from etc_agent.records.agent_log import read_agent_log
from etc_agent.records.gate_log import read_gate_log
from etc_agent.records.recording import FRAME_S
from network.gate.rules import GateEvent
from network.scenario import Scenario, load_scenario


def deliveries_on_inactive_edges(run: Path, sc: Scenario) -> list[GateEvent]:
    """Deliveries whose edge was inactive in the slot the packet was sent in (a gate log without
    ``t_send`` is judged at arrival)."""
    return [
        e
        for e in read_gate_log(run / "gate" / "gate_events.jsonl").decisions
        if e.outcome == "delivered"
        and not sc.schedule.active(e.dest, e.sender, e.t_arrival if e.t_send is None else e.t_send)
    ]


def missing_samples(run: Path, sc: Scenario, slack: float = 0.01) -> list[tuple[int, int, int]]:
    """(sender, seq, receiver) for every sample that the rules say must arrive but never did: the
    receiver's edge was active for a whole slot after the sample was first sent and before the next
    sample was."""
    delivered = {
        (e.sender, e.seq, e.dest)
        for e in read_gate_log(run / "gate" / "gate_events.jsonl").decisions
        if e.outcome == "delivered"
    }
    missing = []
    sched = sc.schedule
    for j in sc.ids:
        first_tx: dict[int, float] = {}
        for r in read_agent_log(run / f"agent_{j}.jsonl").tx:
            first_tx.setdefault(r.seq, r.t)
        seqs = sorted(first_tx)
        outs = {i for k in range(sched.max_lookahead()) for i in sched.digraph_of(k).out_neighbours(j)}
        for n, seq in enumerate(seqs):
            t0 = first_tx[seq] + slack
            t1 = first_tx[seqs[n + 1]] - slack if n + 1 < len(seqs) else sc.t_f
            for i in outs:
                s = sched.next_switch(t0)  # whole slots only
                while s < t1 and not math.isinf(s):
                    s_end = sched.next_switch(s)
                    if s_end <= t1 and sched.active(i, j, s) and (j, seq, i) not in delivered:
                        missing.append((j, seq, i))
                        break
                    s = s_end
    return missing


def recording_problems(run: Path, ids: tuple[int, ...]) -> list[str]:
    """What the run's ``recording.rrd`` lacks: each vehicle's positions (10 frames per mission s), one
    event marker per sample its agent took, the digraph's edges at every slot, and one deliveries row per
    delivery the gate logged (plus the static series style)."""
    rows: Counter = Counter()
    for chunk in RrdReader(run / "recording.rrd").stream():
        rows[str(chunk.entity_path)] += chunk.num_rows
    problems = []
    for vid in ids:
        if rows[f"/world/vehicles/{vid}"] <= 200:  # 10 frames per mission s over 23 s
            problems.append(f"vehicle {vid}: {rows[f'/world/vehicles/{vid}']} position rows")
        samples = read_agent_log(run / f"agent_{vid}.jsonl").samples
        if not rows[f"/world/events/{vid}"] == len(samples) > 0:
            problems.append(
                f"vehicle {vid}: {rows[f'/world/events/{vid}']} event rows for {len(samples)} samples"
            )
    sc = load_scenario(run / "scenario.toml")
    # a row at every frame of the mission and at every switch of its schedule between two frames,
    # however short its slot (a switch at a frame's instant is that frame's row)
    between = [
        x for x in sc.schedule.switches_between(0.0, sc.t_f) if abs(x / FRAME_S - round(x / FRAME_S)) > 1e-6
    ]
    need = int(sc.t_f / FRAME_S + 1e-6) + len(between)
    if rows["/world/edges"] < need:
        problems.append(f"{rows['/world/edges']} edge rows, {need} needed")
    delivered = read_gate_log(run / "gate" / "gate_events.jsonl").counts()["delivered"]
    if not rows["/plots/deliveries"] - 1 == delivered > 0:
        problems.append(f"{rows['/plots/deliveries']} deliveries rows for {delivered} deliveries")
    return problems


def listeners(pid: int) -> list[tuple[str, int]]:
    """(address, port) of every listening socket of a process and its descendants."""
    root = psutil.Process(pid)
    out = []
    for p in [root, *root.children(recursive=True)]:
        out += [c.laddr for c in p.net_connections(kind="inet") if c.status == psutil.CONN_LISTEN]
    return [(a.ip, a.port) for a in out]
