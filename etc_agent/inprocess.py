"""The fleet in one process on a virtual clock: the same agent, gate and vehicle cores as the
multi-process fleet, stepped in lockstep, deterministic and fast (tests, sweeps, large fleets).

One tick of ``dt`` mission seconds:

1. every vehicle model advances to ``t`` following the setpoint it was last given;
2. the gate's deliveries due by ``t`` are handed to their receivers (``AgentCore.on_packet``);
3. every agent steps to ``t`` with its vehicle's measured state, the packets it publishes go to the
   gate (``GateCore.on_packet`` at arrival time ``t``) and its setpoint to its vehicle.

A packet is thus seen by its receiver at the next tick: the in-process fleet has a transport delay of one
tick (5 ms by default) on top of the gate's own models, like a real hop.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from etc_agent.agent_core import AgentCore, SetpointENU
from etc_agent.summary import Trace, summarize
from network.gate_rules import GateCore
from network.packet import Sample
from network.scenario import Scenario


class VehicleModel(Protocol):
    """What the in-process fleet needs of a vehicle: ENU state and a setpoint input."""

    def advance(self, t: float) -> None: ...

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """(position, velocity) in the common ENU frame."""
        ...

    def command(self, sp: SetpointENU, t: float) -> None: ...


@dataclass
class PrescribedErrorVehicle:
    """A perfect path follower with a prescribed path-following error: the vehicle is at
    ``pd(gamma(t)) + e0 exp(-t / tau)`` (the initial offset decaying), the model of the pure coordination
    simulation (issue 2).  Between setpoints it moves with the setpoint's velocity, as a follower of the
    continuous reference would."""

    e0: np.ndarray
    tau: float = 2.0
    sp: SetpointENU | None = None
    t_sp: float = 0.0
    t: float = 0.0

    def advance(self, t: float) -> None:
        self.t = t

    def error(self) -> tuple[np.ndarray, np.ndarray]:
        f = np.exp(-self.t / self.tau)
        return self.e0 * f, -self.e0 * f / self.tau

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        e, de = self.error()
        assert self.sp is not None
        return self.sp.pos + self.sp.vel * (self.t - self.t_sp) + e, self.sp.vel + de

    def command(self, sp: SetpointENU, t: float) -> None:
        self.sp, self.t_sp = sp, t


@dataclass
class FleetRun:
    """The outcome of an in-process run."""

    scenario: Scenario
    comm: str
    traces: list[Trace]
    gate: GateCore
    summary: dict
    agents: dict[int, AgentCore] = field(repr=False, default_factory=dict)
    samples: dict[int, list[Sample]] = field(repr=False, default_factory=dict)


def run_inprocess(
    scenario: Scenario,
    vehicles: dict[int, VehicleModel],
    comm: str = "etc",
    dt: float = 0.005,
    t_end: float | None = None,
    margin_s: float = 1.0,
    on_tick: Callable[[float, dict[int, AgentCore]], None] | None = None,
    keep_samples: bool = False,
) -> FleetRun:
    """Fly ``scenario`` with the given vehicle models until ``t_end`` (default t_f + margin);
    ``keep_samples`` keeps every sample taken (with its first own plan sample) in ``FleetRun.samples``."""
    agents = {v.id: AgentCore(scenario, v.id, comm) for v in scenario.vehicles}
    gate = GateCore(scenario.schedule, scenario.network, scenario.t_f, scenario.ids)
    traces = {vid: Trace(vid) for vid in agents}
    samples = {vid: [a.coord.own] for vid, a in agents.items()} if keep_samples else {}
    t_stop = scenario.t_f + margin_s if t_end is None else t_end
    for vid, a in agents.items():
        vehicles[vid].command(a.setpoint(), 0.0)
    steps = int(round(t_stop / dt))
    for k in range(1, steps + 1):
        t = k * dt
        for veh in vehicles.values():
            veh.advance(t)
        for d in gate.due(t):
            agents[d.dest].on_packet(d.data, t)
        for vid, a in agents.items():
            pos, vel = vehicles[vid].state()
            out = a.step(t, pos, vel)
            vehicles[vid].command(out.setpoint, t)
            for data in out.packets:
                gate.on_packet(vid, data, t)
            tr = traces[vid]
            tr.sample_times.extend(s.t_k for s in out.samples)
            if keep_samples:
                samples[vid].extend(out.samples)
            c = a.coord
            tr.add(t, c.gamma, c.gamma_dot, pos, pos - a.path(c.gamma))
        if on_tick is not None:
            on_tick(t, agents)
    for vid, a in agents.items():
        traces[vid].transmissions = a.counters["transmissions"]
        traces[vid].rejected = a.rejected
    summary = summarize(
        list(traces.values()),
        scenario.t_f,
        {vid: a.path(scenario.t_f) for vid, a in agents.items()},
        {vid: a.vel_path(scenario.t_f) for vid, a in agents.items()},
        dict(gate.counters),
        gamma_dot_d=scenario.coordination.pace[-1][1],
    )
    summary.update(mode="inprocess", comm=comm)
    return FleetRun(scenario, comm, list(traces.values()), gate, summary, agents, samples)


def prescribed_vehicles(scenario: Scenario, tau: float = 2.0) -> dict[int, VehicleModel]:
    """Perfect path followers starting at their initial offsets (the pure coordination simulation)."""
    return {
        v.id: PrescribedErrorVehicle(np.array(v.initial_offset, dtype=float), tau) for v in scenario.vehicles
    }
