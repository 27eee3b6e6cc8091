"""A batch of coordinators integrated in one compiled call gives what each gives integrated alone."""

import numpy as np
import pytest

from etc_agent.coordination.agent_core import AgentCore
from etc_agent.coordination.batch import CoordinatorBatch
from network.scenario import load_scenario, parse_scenario
from tests.etc_agent.conftest import line_doc, line_scenario
from tests.paths import PAPER

DT = 0.02


def fly(scenario, comm: str, batched: bool):
    """Every agent on a prescribed wobble about its path (the same inputs either way), each tick's
    packets handed to their receivers at the next tick; a row per agent and tick (kind 0: the
    coordination state and the setpoint's acceleration) and per sample taken (kind 1)."""
    agents = {v.id: AgentCore(scenario, v.id, comm) for v in scenario.vehicles}
    batch = CoordinatorBatch([a.coord for a in agents.values()]) if batched else None
    history, inbox = [], []
    for k in range(1, int(round((scenario.t_f + 1.0) / DT)) + 1):
        t = k * DT
        for dest, data in inbox:
            agents[dest].on_packet(data, t)
        inbox = []
        measured = {}
        for vid, a in agents.items():
            wobble = 3.0 * np.sin(0.9 * t + vid) * np.array([1.0, -0.5, 0.2])
            measured[vid] = (a.path(min(t, scenario.t_f)) + wobble, np.array([0.3 * vid, 0.0, 0.1]))
        if batched:
            for vid, a in agents.items():
                a.begin(t, *measured[vid])
            pairs = zip(agents.items(), batch.integrate(t), strict=True)
            outs = [a.finish(t, *measured[vid], None, f) for (vid, a), f in pairs]
        else:
            outs = [a.step(t, *measured[vid]) for vid, a in agents.items()]
        for (vid, a), out in zip(agents.items(), outs, strict=True):
            c = a.coord
            history.append((0, vid, t, c.gamma, c.gamma_dot, c.gamma_ddot, c.alpha, *out.setpoint.acc))
            history.extend((1, vid, s.t_k, s.gamma, s.gamma_dot, s.seq, 0, 0, 0, 0) for s in out.samples)
            for p, data in zip(out.sent, out.packets, strict=True):
                receivers = c.out_candidates if p.dest == 0 else (p.dest,)
                inbox.extend((i, data) for i in receivers)
    return np.array(history)


def lines_of_many_degrees():
    """The test lines, vehicle i's of degree i + 1 (paths of different sizes in one batch)."""
    doc = line_doc()
    for v in doc["vehicles"]:
        m = v["id"] + 1
        v["control_points"] = [[10.0 * v["id"], 150.0 * k / m, 20.0 + k % 2] for k in range(m + 1)]
    return parse_scenario(doc, "lines of many degrees")


@pytest.mark.parametrize("comm", ["etc", "periodic:1000"])
@pytest.mark.parametrize("which", ["paper", "lines"])
def test_batched_and_single_agree(comm, which):
    """The same floats, through arrival (t_f + 1 s); at 1 kHz 20 samples a tick, more than the compiled
    step's buffer holds, so ``Coordinator.finish`` integrates on alone."""
    scenario = load_scenario(PAPER) if which == "paper" else lines_of_many_degrees()
    single, batched = fly(scenario, comm, False), fly(scenario, comm, True)
    assert single.shape == batched.shape
    assert np.array_equal(single, batched)
    ticks = single[single[:, 0] == 0]
    assert np.all(ticks[ticks[:, 2] > scenario.t_f + 0.5, 3] == scenario.t_f), "every agent must arrive"
    samples = single[single[:, 0] == 1]
    assert len(samples) >= 5 and len(set(samples[:, 1])) >= 3, "the run must take samples to compare"


def test_a_batch_holds_one_scenario():
    a = AgentCore(load_scenario(PAPER), 1)
    b = AgentCore(line_scenario(), 1)
    with pytest.raises(ValueError, match="one scenario"):
        CoordinatorBatch([a.coord, b.coord])
    with pytest.raises(ValueError, match="at least one"):
        CoordinatorBatch([])
