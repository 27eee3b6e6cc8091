"""An agent's tick rehearsed before the mission, so that no compiled kernel loads in flight.

numba compiles a kernel, or loads its machine code from the disk cache, at its first call: about 10 ms
each from the cache on an idle core, several times that with the fleet's other processes starting.
An agent that met those first calls in flight met them at t = 0 (the coordination's first step, its
first neighbour's estimate read for the log) and at its first packet, all five agents at once: the
paper mission at speedup 4 on two cores stalled every agent by 200-500 mission ms at t = 0, when the
paper's initial offsets make the law work hardest.  So an agent rehearses before it reports ready
(:func:`rehearse`): two throwaway cores of its scenario ticked from the run-up across t = 0, one of them
ahead on its path so that it triggers, its samples delivered to the other, and every in-neighbour's
estimate read as the agent's log reads it.  The launcher calls the same before it starts the fleet, to
compile the kernels once for every process.
"""

from __future__ import annotations

import numpy as np

from etc_agent.coordination.agent_core import AgentCore
from network.scenario import Scenario

#: Mission seconds rehearsed after t = 0 at most (the off-path core triggers well before).
REHEARSAL_S = 2.0


def rehearse(scenario: Scenario, dt: float = 0.02) -> None:
    """Tick two throwaway cores of ``scenario`` (its first vehicle and one it hears, else its last)
    from ``-dt`` until the first has used a sample of the second (or :data:`REHEARSAL_S`), reading
    every in-neighbour's estimate at each tick."""
    receiver = AgentCore(scenario, scenario.ids[0])
    heard = sorted(receiver.in_candidates)
    sender = AgentCore(scenario, heard[0] if heard else scenario.ids[-1])
    ahead = sender.vel_path(0.0)
    offset = 4.0 * ahead / max(float(np.linalg.norm(ahead)), 1e-9)  # 4 m ahead along its path
    schedule = scenario.schedule
    for k in range(-1, int(REHEARSAL_S / dt) + 1):
        t = k * dt
        out = sender.step(t, sender.path(max(t, 0.0)) + offset, np.zeros(3))
        used = [receiver.on_packet(p, t) for p in out.packets]
        receiver.step(t, receiver.path(max(t, 0.0)), np.zeros(3))
        if t >= 0.0:
            for core in (receiver, sender):
                for j in schedule.in_neighbours(core.vid, t):
                    core.coord.estimate_of(j, t)
        if any(s is not None for s in used):
            return
