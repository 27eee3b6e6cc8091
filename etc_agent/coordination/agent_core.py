"""The agent's core: what one agent does each tick, with no I/O.

The agent process (MAVLink + zenoh) and the in-process fleet both drive this same object:

* :meth:`AgentCore.on_packet` takes the raw bytes that arrived on ``rx/<id>``, validates them
  (``network.packet.SampleFilter`` plus "the sender is one of my in-neighbours in the schedule") and gives
  the sample to the coordinator;
* :meth:`AgentCore.step` advances the coordination to mission time ``now`` with the vehicle's measured
  ENU state and returns the setpoint to fly and the encoded packets to publish.

Setpoint along the desired trajectory at virtual time gamma (chain rule):
``p = pd(gamma)``, ``v = pd'(gamma) gamma'``, ``a = pd''(gamma) gamma'^2 + pd'(gamma) gamma''_ff``, with
``gamma''_ff`` the fed-forward part of the law's gamma'' and ``v``, ``a`` bounded by the vehicle's limits
(:mod:`etc_agent.coordination.setpoint_limits`; every clipped setpoint is counted in
``counters["clipped_setpoints"]``), and the airframe's drag added to ``a`` where the autopilot simulates
one its position controller leaves to its integrator (:class:`etc_agent.coordination.setpoint_limits.Drag`,
run-up included);
led by the vehicle's measured lag (:mod:`etc_agent.coordination.lead`: ``gamma`` above is ``gamma + tau
gamma'``, and ``v`` is ``pd'(gamma + tau gamma') gamma' (1 + tau')``; ``starts_off_path``, a nonzero
initial offset in the scenario, tells the lead whether the vehicle converges from one after the start);
after arrival (gamma = t_f) it holds the final point.  Before mission time 0 the agent flies the run-up
(:mod:`etc_agent.coordination.runup`) that brings it to its initial position at the trajectory's initial
velocity.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import numpy as np

from etc_agent.coordination.coordinator import Coordinator, CoordinatorConfig, Measurement
from etc_agent.coordination.estimator import EstimatorModel, Pace
from etc_agent.coordination.law import Gains
from etc_agent.coordination.lead import SetpointLead, lead_config_for
from etc_agent.coordination.runup import RunUp
from etc_agent.coordination.setpoint_limits import (
    Drag,
    Limits,
    bound,
    drag_from_params,
    feedforward_gdd,
    limits_from_params,
)
from etc_agent.coordination.trigger import Trigger, parse_comm
from etc_agent.planning.bezier import Bezier, stacked_derivatives
from network.packet import Packet, Sample, SampleFilter, encode
from network.scenario import Scenario

#: The agent's loop rate (mission Hz): etc-agent --rate, and the in-process fleet's tick.
AGENT_RATE_HZ = 50.0


def loop_period_s(trigger: Trigger, rate_hz: float = AGENT_RATE_HZ) -> float:
    """The agent's tick period: ``1 / rate_hz``, or shorter for a periodic baseline faster than that (the
    agent sends at most one packet per edge and tick, so the loop must run at least at its rate)."""
    return 1.0 / max(rate_hz, getattr(trigger, "rate_hz", 0.0))


@dataclass(frozen=True)
class SetpointENU:
    """What the vehicle is told (``pos``, ``vel``, ``acc``: led and bounded), and ``on_path``, the point
    of the plan it stands for (position and velocity without the lead: ``pd(gamma)``, ``pd'(gamma)
    gamma'``, or the run-up's), where a perfect path follower would be; ``clipped``: ``vel`` or ``acc`` was
    bounded by the vehicle's limits."""

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    on_path: tuple[np.ndarray, np.ndarray] | None = None
    clipped: bool = False


@dataclass
class TickOutput:
    setpoint: SetpointENU
    packets: list[bytes] = field(default_factory=list)
    sent: list[Packet] = field(default_factory=list)
    samples: list[Sample] = field(default_factory=list)

    def path_error(self, position: np.ndarray) -> np.ndarray:
        """e_PF = p - p_d(gamma) of the measured ``position`` (``p_d(gamma)``: the setpoint's ``on_path``
        point, the plan's point at the tick's gamma)."""
        assert self.setpoint.on_path is not None
        return np.asarray(position, dtype=float) - self.setpoint.on_path[0]


def desired_path(scenario: Scenario, vid: int) -> Bezier:
    """p_d,i over [0, t_f] from the scenario's control points."""
    return Bezier(scenario.vehicle(vid).control_points, 0.0, scenario.t_f)


def trigger_for(scenario: Scenario, comm: str) -> Trigger:
    """The trigger of ``--comm``: ``etc`` with the scenario's threshold, or ``periodic:HZ``."""
    return parse_comm(comm, scenario.coordination.threshold)


def coordinator_config(
    scenario: Scenario, vid: int, trigger: Trigger, refresh_s: float = 0.0
) -> CoordinatorConfig:
    co = scenario.coordination
    est = EstimatorModel(co.b, Pace.of(co.pace, co.gamma0), scenario.t_f, co.regulation_k)
    return CoordinatorConfig(
        vid,
        Gains(co.a, co.b, co.eta),
        est,
        trigger,
        gamma0=co.gamma0,
        gamma_dot0=co.gamma_dot0,
        refresh_s=refresh_s,
    )


def scenario_kinematic_limits(scenario: Scenario) -> Limits:
    """The scenario's ``[limits]`` that bound the setpoints (the fields the two tables share)."""
    return Limits(**{f.name: getattr(scenario.limits, f.name) for f in fields(Limits)})


class AgentCore:
    """Coordination, validation and setpoints of vehicle ``vid`` in ``scenario``."""

    def __init__(
        self,
        scenario: Scenario,
        vid: int,
        comm: str = "etc",
        max_future_s: float = 0.5,
        runup_accel: float = 2.0,
        refresh_s: float = 0.0,
        feedforward: str = "pace",
        lead: bool = True,
    ):
        feedforward_gdd(feedforward, 0.0, 0.0)  # an unknown mode is a ValueError here, not mid-flight
        self.feedforward = feedforward
        self.lead = SetpointLead() if lead else None
        self._t_last: float | None = None
        self.limits = scenario_kinematic_limits(scenario)
        self.drag = Drag()
        self.scenario = scenario
        self.vid = vid
        self.path = desired_path(scenario, vid)
        self.vel_path = self.path.derivative(1)
        self.jet = stacked_derivatives(self.path, 2)  # [p_d, p_d', p_d''] in one evaluation
        self.coord = Coordinator(
            coordinator_config(scenario, vid, trigger_for(scenario, comm), refresh_s),
            scenario.schedule,
            stacked_derivatives(self.path, 1),
            scenario.ids,
        )
        self.in_candidates = self._in_candidates()
        co = scenario.coordination
        self.runup = RunUp(
            self.path(0.0) + scenario.vehicle(vid).initial_offset,
            self.vel_path(co.gamma0) * co.gamma_dot0,
            runup_accel,
        )
        self.starts_off_path = bool(np.any(scenario.vehicle(vid).initial_offset != 0.0))
        self.filter = SampleFilter(t_f=scenario.t_f, max_future_s=max_future_s, receiver=vid)
        self.counters: Counter = Counter()

    def _in_candidates(self) -> frozenset[int]:
        """This vehicle's in-neighbours in the schedule's union digraph: every peer it ever hears."""
        return frozenset(self.scenario.schedule.union_digraph().in_neighbours(self.vid))

    def on_packet(self, data: bytes, now: float) -> Sample | None:
        """Validate raw bytes that arrived on rx/<vid> (mission time ``now``) and use them."""
        pkt = self.filter.accept(data, None, now)
        return None if pkt is None else self.use(pkt)

    def use(self, pkt: Packet) -> Sample | None:
        """Use a packet that passed ``self.filter``: a new sample of an in-neighbour reaches the
        coordinator; a sender that is never an in-neighbour of this vehicle is rejected."""
        s = pkt.sample
        if s.sender not in self.in_candidates:
            self.filter.counts["rejected"] += 1
            self.filter.counts["rejected_not_in_neighbour"] += 1
            return None
        if self.coord.receive(s):
            self.counters["samples_used"] += 1
        return s

    def step(
        self, now: float, position: np.ndarray, velocity: np.ndarray, t_meas: float | None = None
    ) -> TickOutput:
        """Advance to mission time ``now`` with the vehicle's ENU position/velocity measured at mission
        time ``t_meas`` (default ``now``; the coordinator extrapolates it with the velocity).  Before
        mission time 0: the run-up, no coordination.  The same as :meth:`begin`, the coordinator's
        ``integrate`` and :meth:`finish` in turn (the in-process fleet integrates every agent's
        coordinator in one batch between the two)."""
        if now < 0.0:
            return self.finish(now, position, velocity, t_meas)
        self.begin(now, position, velocity, t_meas)
        return self.finish(now, position, velocity, t_meas, self.coord.integrate(now))

    def begin(
        self, now: float, position: np.ndarray, velocity: np.ndarray, t_meas: float | None = None
    ) -> None:
        """From mission time 0 on, the first half of :meth:`step`: the coordinator loaded for a step to
        ``now`` with the measurement."""
        t_m = now if t_meas is None else t_meas
        p, v = np.asarray(position, dtype=float).tolist(), np.asarray(velocity, dtype=float).tolist()
        self.coord.begin(now, Measurement(t_m, tuple(p), tuple(v)))

    def finish(
        self,
        now: float,
        position: np.ndarray,
        velocity: np.ndarray,
        t_meas: float | None = None,
        integrated: tuple[int, bool] | None = None,
    ) -> TickOutput:
        """The rest of :meth:`step`, the coordinator's ``integrate`` having returned ``integrated``
        (from mission time 0 on): the setpoint, the lead's learning, the packets to publish."""
        t_m = now if t_meas is None else t_meas
        if now < 0.0:
            out = TickOutput(self.setpoint(now))
        else:
            if integrated is None:
                raise ValueError(f"finish at mission time {now} needs the coordinator's integrate")
            res = self.coord.finish(now, *integrated)
            out = TickOutput(self.setpoint(), samples=res.samples)
        lead, c = self.lead, self.coord
        learns = lead is not None and lead.cfg.learns_at(now, self.starts_off_path)
        if learns and self._t_last is not None and not c.arrived and not out.setpoint.clipped:
            p_plan, v_plan = out.setpoint.on_path  # pd(gamma), pd'(gamma) gamma' (or the run-up's)
            s = now - t_m  # the measurement extrapolated to now, against the plan (plain floats)
            e_pf = [
                p + v * s - q
                for p, v, q in zip(
                    np.asarray(position, dtype=float).tolist(),
                    np.asarray(velocity, dtype=float).tolist(),
                    p_plan.tolist(),
                    strict=True,
                )
            ]
            lead.update(now - self._t_last, e_pf, v_plan.tolist(), 1.0)
        elif lead is not None:
            lead.hold()
        self._t_last = now
        if now < 0.0:
            return out
        if res.samples:
            self.counters["samples"] += len(res.samples)
        for tx in res.transmissions:
            p = Packet(tx.sample, tx.t_send, tx.dest, tx.kind)
            out.sent.append(p)
            out.packets.append(encode(p))
            self.counters["transmissions"] += 1
        return out

    def setpoint(self, now: float | None = None) -> SetpointENU:
        """The setpoint for the coordination state now (the run-up's when ``now`` < 0)."""
        lead_s = 0.0 if self.lead is None else self.lead.lead_s
        if now is not None and now < 0.0:
            p0, v0, _ = self.runup.setpoint(now)
            p, v, a = self.runup.setpoint(now + lead_s)
            return SetpointENU(p, v, np.array(self.drag.compensate(v, a)), on_path=(p0, v0))
        c = self.coord
        g, gd, gdd = c.gamma, c.gamma_dot, c.gamma_ddot
        if c.arrived:
            end = self.path(self.scenario.t_f)
            return SetpointENU(end, np.zeros(3), np.zeros(3), on_path=(end, np.zeros(3)))
        here = self.jet(g)
        j = self.jet(min(g + lead_s * gd, self.scenario.t_f)) if lead_s else here
        ve, vn, vu, ae, an, au = j[3:9].tolist()  # pd', pd'' (a tick's hot path: plain floats)
        gdd_ff = feedforward_gdd(self.feedforward, gdd, c.alpha)
        rate = 0.0 if self.lead is None else self.lead.rate  # tau': the lead moves the setpoint too
        vel, acc, clipped = bound(
            (ve * gd * (1.0 + rate), vn * gd * (1.0 + rate), vu * gd * (1.0 + rate)),
            (ae * gd * gd + ve * gdd_ff, an * gd * gd + vn * gdd_ff, au * gd * gd + vu * gdd_ff),
            self.limits,
        )
        if clipped:
            self.counters["clipped_setpoints"] += 1
        acc = self.drag.compensate(vel, acc)
        on_path = (here[0:3], here[3:6] * gd)
        return SetpointENU(j[0:3], np.array(vel), np.array(acc), on_path=on_path, clipped=clipped)

    def arrival_plane(self) -> tuple[np.ndarray, np.ndarray]:
        """(point, normal) of the arrival plane: through ``p_d(t_f)``, normal to ``p_d'(t_f)``; for a path
        that ends at rest, to the direction it arrives from (its last chord, ``p_d(t_f) - p_d(0.99
        t_f)``, else its whole one), so a vehicle that stops on its final point arrives there too."""
        t_f = self.scenario.t_f
        end = self.path(t_f)
        for normal in (self.vel_path(t_f), end - self.path(0.99 * t_f), end - self.path(0.0)):
            if float(np.linalg.norm(normal)) > 1e-9:
                return end, normal
        return end, np.array([0.0, 0.0, 1.0])  # a path that never moves: arrived once at its height

    def tighten_limits(self, limits: Limits) -> None:
        """Bound the setpoints by ``limits`` too (a connected autopilot's own, read at connect)."""
        self.limits = self.limits.tighter(limits)

    def compensate_drag(self, drag: Drag) -> None:
        """Add ``drag`` (the connected autopilot's simulated airframe's) to the acceleration setpoints."""
        self.drag = drag

    def fit_autopilot(self, kind: str, params: Mapping[str, float]) -> None:
        """Fit the setpoints to a connected autopilot of ``kind`` ("ardupilot" | "px4") from the
        parameters it answered: its own limits bound them too (``limits_from_params``), the drag of the
        airframe it simulates, if it names one, is fed forward (``drag_from_params``), and the lead
        starts and learns as measured for that kind (``lead_config_for``)."""
        self.tighten_limits(limits_from_params(kind, params))
        self.compensate_drag(drag_from_params(kind, params))
        if self.lead is not None:
            self.lead.configure(lead_config_for(kind, self.drag.per_mass > 0.0))

    @property
    def rejected(self) -> int:
        return self.filter.rejected
