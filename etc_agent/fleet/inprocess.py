"""The fleet in one process on a virtual clock: the same agent, gate and vehicle cores as the
multi-process fleet, stepped in lockstep, deterministic and fast (tests, sweeps, large fleets).

One tick of ``dt`` mission seconds:

1. every vehicle model advances to ``t`` following the setpoint it was last given;
2. the gate's deliveries due by ``t`` are handed to their receivers (``AgentCore.on_packet``);
3. every agent steps to ``t`` with its vehicle's measured state (``AgentCore.begin``, every coordinator
   integrated in one compiled call, ``CoordinatorBatch``, then ``AgentCore.finish``), the packets it
   publishes go to the gate (``GateCore.on_packet`` at arrival time ``t``) and its setpoint to its
   vehicle.

A packet is thus seen by its receiver at the next tick: the in-process fleet has a transport delay of one
tick (the agent's loop period, 20 ms at 50 Hz, by default) on top of the gate's own models, like a
real hop.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from etc_agent.coordination.agent_core import AgentCore, SetpointENU, loop_period_s
from etc_agent.coordination.batch import CoordinatorBatch
from etc_agent.coordination.setpoint_limits import drag_param_names, param_names
from etc_agent.records.agent_log import AgentLog, EndRecord
from etc_agent.records.summary import Trace, summarize
from network.gate.rules import GateCore
from network.geo import LocalFrame
from network.packet import Sample
from network.scenario import Scenario
from sitl_vehicle.autopilot.flight_models import build_vehicle, flight_model, param_table
from sitl_vehicle.dynamics.vehicle import Setpoint as VSetpoint
from sitl_vehicle.dynamics.vehicle import Vehicle, VehicleBatch
from sitl_vehicle.dynamics.wind import WindModel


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
    simulation.  It takes ``pd(gamma)`` from the setpoint's ``on_path`` (the plan's point, not the led
    setpoint: it has no lag to lead).  Between setpoints it moves with that point's velocity, as a
    follower of the continuous reference would."""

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
        pos, vel = self.sp.on_path if self.sp.on_path is not None else (self.sp.pos, self.sp.vel)
        return pos + vel * (self.t - self.t_sp) + e, vel + de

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
    dt: float | None = None,
    t_end: float | None = None,
    margin_s: float = 1.0,
    on_tick: Callable[[float, dict[int, AgentCore]], None] | None = None,
    keep_samples: bool = False,
    t_start: float = 0.0,
    agents: dict[int, AgentCore] | None = None,
    logs: dict[int, AgentLog] | None = None,
) -> FleetRun:
    """Fly ``scenario`` with the given vehicle models from ``t_start`` (negative: fly the run-up first)
    until ``t_end`` (default t_f + margin); ``keep_samples`` keeps every sample taken (with the plan's
    initial sample first) in ``FleetRun.samples``.  Traces are recorded from mission time 0; ``logs``
    (one per vehicle) receive the same records as the agent processes write.  The agents tick every
    ``dt`` (default: the agent process's loop period,
    :func:`etc_agent.coordination.agent_core.loop_period_s`), the
    vehicle models integrate their own physics in between."""
    if agents is None:
        agents = {v.id: AgentCore(scenario, v.id, comm) for v in scenario.vehicles}
    if dt is None:
        dt = min(loop_period_s(a.coord.cfg.trigger) for a in agents.values())
    gate = GateCore(scenario.schedule, scenario.network, scenario.t_f, scenario.ids)
    traces = {vid: Trace(vid) for vid in agents}
    samples = {vid: [a.coord.own] for vid, a in agents.items()} if keep_samples else {}
    t_stop = scenario.t_f + margin_s if t_end is None else t_end
    k0 = int(round(t_start / dt))
    for vid, a in agents.items():
        vehicles[vid].command(a.setpoint(k0 * dt), k0 * dt)
    steps = int(round(t_stop / dt))
    advance = advance_all(vehicles)
    batch = CoordinatorBatch([a.coord for a in agents.values()])
    models = [vehicles[vid] for vid in agents]
    before_zero = [None] * len(models)
    for k in range(k0 + 1, steps + 1):
        t = k * dt
        advance(t)
        for d in gate.due(t):
            agents[d.dest].on_packet(d.data, t)
        states = [m.state() for m in models]
        integrated = before_zero
        if t >= 0.0:
            for a, (pos, vel) in zip(agents.values(), states, strict=True):
                a.begin(t, pos, vel)
            integrated = batch.integrate(t)
        ticks = zip(agents.items(), models, states, integrated, strict=True)
        for (vid, a), model, (pos, vel), flows in ticks:
            out = a.finish(t, pos, vel, None, flows)
            model.command(out.setpoint, t)
            for data in out.packets:
                gate.on_packet(vid, data, t)
            if logs is not None:
                logs[vid].tick(a, t, pos, out)
            if t < 0.0:
                continue
            tr = traces[vid]
            tr.sample_times.extend(s.t_k for s in out.samples)
            if keep_samples:
                samples[vid].extend(out.samples)
            c = a.coord
            tr.add(t, c.gamma, c.gamma_dot, pos, out.path_error(pos), out.setpoint.acc)
        if on_tick is not None:
            on_tick(t, agents)
    for vid, a in agents.items():
        traces[vid].transmissions = a.counters["transmissions"]
        traces[vid].rejected = a.rejected
        traces[vid].clipped_setpoints = a.counters["clipped_setpoints"]
        if logs is not None:
            logs[vid].record(
                EndRecord(
                    t=steps * dt,
                    state="arrived" if a.coord.arrived else "stopped",
                    samples=a.counters["samples"],
                    transmissions=a.counters["transmissions"],
                    clipped_setpoints=a.counters["clipped_setpoints"],
                    rejected=a.rejected,
                )
            )
    planes = {vid: a.arrival_plane() for vid, a in agents.items()}
    summary = summarize(
        list(traces.values()),
        scenario.t_f,
        {vid: point for vid, (point, _) in planes.items()},
        {vid: normal for vid, (_, normal) in planes.items()},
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


class SitlVehicleModel:
    """A bundled SITL vehicle core (6-DOF physics + its position control, ``sitl_vehicle.Vehicle``, as
    ``sitl_vehicle.autopilot.flight_models.build_vehicle`` makes it) flying in guided mode from a hover at
    ``start_enu``; its local NED origin is ``home_enu``."""

    def __init__(
        self, vehicle: Vehicle, home_enu: np.ndarray, start_enu: np.ndarray, t0: float = 0.0
    ) -> None:
        self.frame = LocalFrame(np.asarray(home_enu, dtype=float))
        self._origin = tuple(self.frame.origin_enu.tolist())
        self.v = vehicle
        self.v.wind_time_offset = t0
        a = self.v.airframe
        self.v.physics.set_state(
            position=self.frame.position_to_ned(start_enu), motors=(a.hover_command,) * 4
        )
        self.v.set_motors_armed(True)
        self.v.set_setpoint(VSetpoint(pos=self.frame.position_to_ned(start_enu), vel=np.zeros(3)))
        self.t = t0

    def advance(self, t: float) -> None:
        if t > self.t:
            self.v.step(t - self.t)
            self.t = t

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        # LocalFrame's conversions on plain floats (the same arithmetic; a tick's hot path)
        oe, on, ou = self._origin
        pn, pe, pd = self.v.position_ned.tolist()
        vn, ve, vd = self.v.velocity_ned.tolist()
        return np.array((oe + pe, on + pn, ou + -pd)), np.array((ve, vn, -vd))

    def command(self, sp: SetpointENU, t: float) -> None:
        # LocalFrame's conversions on plain floats (the same arithmetic; a tick's hot path)
        oe, on, ou = self._origin
        pe, pn, pu = sp.pos.tolist()
        ve, vn, vu = sp.vel.tolist()
        ae, an, au = sp.acc.tolist()
        self.v.set_setpoint(
            VSetpoint(pos=(pn - on, pe - oe, -(pu - ou)), vel=(vn, ve, -vu), acc=(an, ae, -au))
        )


def advance_all(vehicles: dict[int, VehicleModel]) -> Callable[[float], None]:
    """``advance(t)`` for every vehicle model: SITL vehicle cores in one batch (``VehicleBatch``: one
    compiled call per tick for the fleet, the floats of each stepped alone), other models one by one."""
    models = list(vehicles.values())
    if not models or not all(isinstance(m, SitlVehicleModel) for m in models):

        def each(t: float) -> None:
            for m in models:
                m.advance(t)

        return each
    batch = VehicleBatch([m.v for m in models])

    def batched(t: float) -> None:
        batch.step([t - m.t if t > m.t else 0.0 for m in models])
        for m in models:
            m.t = max(m.t, t)

    return batched


def sitl_vehicles(
    scenario: Scenario,
    agents: dict[int, AgentCore],
    t0: float,
    controller: str | None = None,
    personality: str = "ardupilot",
) -> dict[int, VehicleModel]:
    """SITL vehicle cores hovering at each agent's ready point at mission time ``t0``, with the
    scenario's wind; home (local origin) on the ground below the vehicle's initial position.  The
    vehicles are ``sitl-vehicle --personality P --controller M``'s (``flight_models``), and each
    agent is fitted to its vehicle's parameters as an ``etc-agent`` is at connect
    (``AgentCore.fit_autopilot``: limits, simulated drag, lead)."""
    model = flight_model(controller, personality)
    names = param_names(personality) + drag_param_names(personality)
    out: dict[int, VehicleModel] = {}
    for vid, a in agents.items():
        params = param_table(model, personality, vid)
        a.fit_autopilot(personality, {n: params.get(n) for n in names if params.has(n)})
        p0 = a.runup.p0
        vehicle = build_vehicle(model, params, WindModel.from_spec(scenario.wind_for(vid)))
        out[vid] = SitlVehicleModel(vehicle, np.array([p0[0], p0[1], 0.0]), a.runup.ready_point, t0)
    return out
