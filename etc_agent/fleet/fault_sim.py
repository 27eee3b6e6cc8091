"""Fault injection on the in-process fleet (tests and ``bench/faults.py``): lossy, delayed networks,
partitions, and how far the receivers' estimates drift from the senders' own.

Estimate mismatch of sender j at receiver i, at mission time t (the quantity plain ETC assumes is zero
apart from transport delay, because sender and receivers propagate the same sample with the same code):

    m_ij(t) = | ghat_j(t) at i  -  ghat_j(t) at j |

where ``ghat_j at j`` is j's own estimator, reset at every sample it takes.  A lost sample leaves
``m_ij`` at the size of the trigger threshold or more until a later sample of j reaches i.

The faults a sweep point can carry (``etc-fleet sweep --fault SPEC``, :func:`parse_fault`): ``none``, or
parts joined by ``+``:

* ``partition:VID:T0:T1``: vehicle VID has no edge in or out for ``T0 <= t < T1`` (:func:`with_partition`);
* ``push:VID:T0:T1:X,Y,Z``: a perfect path follower (``--vehicles prescribed``) displaced by (X, Y, Z) m
  ENU, ramping up over 1 s, for ``T0 <= t < T1`` (:class:`Pushed`; a SITL vehicle is pushed by the
  scenario's own ``[[wind.gusts]]`` instead).

A faulted point's row also carries what :func:`point_figures` measures on every point: the worst and mean
estimate mismatch, the gate's counters and the gamma spread's peak in each mission second.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from etc_agent.coordination.agent_core import AgentCore
from etc_agent.fleet.inprocess import (
    FleetRun,
    PrescribedErrorVehicle,
    VehicleModel,
    prescribed_vehicles,
    run_inprocess,
)
from etc_agent.records.summary import Trace
from network.scenario import Scenario
from network.topology.schedule import Digraph, TimedSchedule


@dataclass
class MismatchMeter:
    """An ``on_tick`` callback for :func:`etc_agent.fleet.inprocess.run_inprocess` recording, every tick, the
    largest estimate mismatch over all edges of the schedule (``worst``) and its time series (``series``)."""

    edges: tuple[tuple[int, int], ...] = ()
    t: list[float] = field(default_factory=list)
    series: list[float] = field(default_factory=list)

    def __call__(self, t: float, agents: dict[int, AgentCore]) -> None:
        worst = 0.0
        for i, j in self.edges:
            recv = agents[i].coord.estimate_of(j, t)
            sender = agents[j].coord
            own = sender.cfg.estimator.propagate(sender.own, t)[0]
            worst = max(worst, abs(recv - own))
        self.t.append(t)
        self.series.append(worst)

    @staticmethod
    def for_scenario(sc: Scenario) -> MismatchMeter:
        return MismatchMeter(tuple(sorted(sc.schedule.union_digraph().edges)))

    def worst(self, t0: float = 0.0) -> float:
        """Largest mismatch from mission time ``t0`` on."""
        t, s = np.array(self.t), np.array(self.series)
        return float(s[t >= t0].max()) if np.any(t >= t0) else 0.0

    def mean(self, t0: float = 0.0) -> float:
        t, s = np.array(self.t), np.array(self.series)
        return float(s[t >= t0].mean()) if np.any(t >= t0) else 0.0


def with_network(sc: Scenario, loss: float = 0.0, latency_s: float = 0.0, jitter_s: float = 0.0, seed=1):
    """The scenario with the gate's loss / delay models replaced."""
    net = dataclasses.replace(sc.network, loss=loss, latency_s=latency_s, jitter_s=jitter_s, seed=seed)
    return dataclasses.replace(sc, network=net)


def with_partition(sc: Scenario, vid: int, t0: float, t1: float, slot_s: float | None = None) -> Scenario:
    """The scenario with vehicle ``vid`` cut off (no edge in or out) during ``[t0, t1)``: a timed schedule
    that follows the scenario's own schedule switch by switch (``slot_s``: the switch grid to sample it
    on, default the scenario's slot) and drops vid's edges inside the window."""
    sched = sc.schedule
    step = slot_s if slot_s is not None else getattr(sched, "slot_s", None)
    if step is None:
        raise ValueError("with_partition needs slot_s for a schedule without slots")
    times: list[float] = []
    graphs: list[Digraph] = []
    n_steps = int(np.ceil((sc.t_f + 10.0) / step))
    for k in range(n_steps + 1):
        t = k * step
        g = sched.digraph_at(t)
        if t0 <= t < t1:
            g = Digraph(g.n, frozenset(e for e in g.edges if vid not in e))
        times.append(t)
        graphs.append(g)
    return dataclasses.replace(sc, schedule=TimedSchedule(sc.n, tuple(times), tuple(graphs)))


def run_measured(sc: Scenario, comm: str = "etc", refresh_s: float = 0.0, vehicles=None, **kw) -> FleetRun:
    """One in-process run with a :class:`MismatchMeter` (``run.meter``)."""
    meter = MismatchMeter.for_scenario(sc)
    agents = {v.id: AgentCore(sc, v.id, comm, refresh_s=refresh_s) for v in sc.vehicles}
    run = run_inprocess(sc, vehicles or prescribed_vehicles(sc), comm, agents=agents, on_tick=meter, **kw)
    run.meter = meter  # type: ignore[attr-defined]
    return run


# -- a vehicle pushed off its path -------------------------------------------------------------------
@dataclass
class Pushed(PrescribedErrorVehicle):
    """A path follower displaced by ``offset`` (m, ENU), ramping up over 1 s, while ``t0 <= t < t1``."""

    t0: float = 5.0
    t1: float = 8.0
    offset: np.ndarray = field(default_factory=lambda: np.array([0.0, -2.0, 0.0]))

    def error(self):
        e, de = super().error()
        if self.t0 <= self.t < self.t1:
            e = e + np.asarray(self.offset, dtype=float) * min(1.0, self.t - self.t0)
        return e, de


def calm(sc: Scenario) -> Scenario:
    """The scenario with every initial offset zero (so that only the injected fault moves gamma apart)."""
    return dataclasses.replace(
        sc, vehicles=tuple(dataclasses.replace(v, initial_offset=np.zeros(3)) for v in sc.vehicles)
    )


def held_back_run(
    sc: Scenario, vid: int, t0: float = 5.0, t1: float = 8.0
) -> tuple[FleetRun, np.ndarray, np.ndarray]:
    """Fly ``sc`` in process with vehicle ``vid`` held 2 m back along -y (:class:`Pushed`) during
    ``[t0, t1)``; returns (run, tick times, gamma spread max_i gamma_i - min_i gamma_i at those times)."""
    vehicles = prescribed_vehicles(sc)
    vehicles[vid] = Pushed(np.zeros(3), t0=t0, t1=t1)
    run = run_inprocess(sc, vehicles)
    return (run, *gamma_spread(run.traces))


def gamma_spread(traces: list[Trace]) -> tuple[np.ndarray, np.ndarray]:
    """(tick times, max_i gamma_i - min_i gamma_i at those ticks) of an in-process run's traces (they
    share their ticks)."""
    t = np.array(traces[0].t)
    g = np.array([tr.gamma for tr in traces])
    return t, g.max(axis=0) - g.min(axis=0)


# -- faults as sweep points ------------------------------------------------------------------------
#: The gate's counters a row always has (the others only when the gate counted one).
GATE_COUNTS = ("received", "delivered", "dropped_inactive_edge", "dropped_loss", "dropped_late")
FAULT_FORMS = "none, or partition:VID:T0:T1 and push:VID:T0:T1:X,Y,Z joined by +"


@dataclass(frozen=True)
class Partition:
    """Vehicle ``vehicle`` cut off (no edge in or out) for ``t0 <= t < t1``."""

    vehicle: int
    t0: float
    t1: float


@dataclass(frozen=True)
class Push:
    """Vehicle ``vehicle`` (a prescribed follower) displaced by ``offset`` m ENU for ``t0 <= t < t1``."""

    vehicle: int
    t0: float
    t1: float
    offset: tuple[float, float, float]


_NUM = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
_PARTITION = re.compile(rf"partition:(\d+):({_NUM}):({_NUM})")
_PUSH = re.compile(rf"push:(\d+):({_NUM}):({_NUM}):({_NUM}),({_NUM}),({_NUM})")


def parse_fault(text: str) -> tuple[Partition | Push, ...]:
    """The parts of a fault spec (see the module docstring); ``none`` is no part.  Raises ValueError naming
    the part it cannot read or a window that is not ``0 <= T0 < T1``."""
    if text.strip() == "none":
        return ()
    parts: list[Partition | Push] = []
    for part in text.split("+"):
        part = part.strip()
        m, n = _PARTITION.fullmatch(part), _PUSH.fullmatch(part)
        if m is not None:
            f: Partition | Push = Partition(int(m[1]), float(m[2]), float(m[3]))
        elif n is not None:
            f = Push(int(n[1]), float(n[2]), float(n[3]), (float(n[4]), float(n[5]), float(n[6])))
        else:
            raise ValueError(f"--fault {text!r}: cannot read {part!r}; expected {FAULT_FORMS}")
        if not (0.0 <= f.t0 < f.t1 and math.isfinite(f.t1)):
            raise ValueError(f"--fault {text!r}: {part!r} needs a window 0 <= T0 < T1")
        parts.append(f)
    return tuple(parts)


def fault_problems(faults: tuple[Partition | Push, ...], sc: Scenario, vehicles: str) -> list[str]:
    """What keeps ``faults`` from flying on ``sc`` with ``--vehicles vehicles`` (empty: nothing)."""
    out = []
    for f in faults:
        name = "partition" if isinstance(f, Partition) else "push"
        if f.vehicle not in sc.ids:
            out.append(f"--fault {name} of vehicle {f.vehicle}: the fleet is {list(sc.ids)}")
        if isinstance(f, Push) and vehicles != "prescribed":
            out.append("--fault push: only with --vehicles prescribed (a SITL vehicle: [[wind.gusts]])")
        if isinstance(f, Partition) and getattr(sc.schedule, "slot_s", None) is None:
            out.append("--fault partition: needs a periodic topology (one with slot_s)")
    return out


def with_faults(sc: Scenario, faults: tuple[Partition | Push, ...]) -> Scenario:
    """The scenario with every partition of ``faults`` applied to its schedule."""
    for f in faults:
        if isinstance(f, Partition):
            sc = with_partition(sc, f.vehicle, f.t0, f.t1)
    return sc


def pushed_vehicles(
    sc: Scenario, models: dict[int, VehicleModel], faults: tuple[Partition | Push, ...]
) -> dict[int, VehicleModel]:
    """``models`` (prescribed followers) with each pushed vehicle replaced by a :class:`Pushed` one."""
    out = dict(models)
    for f in faults:
        if isinstance(f, Push):
            v = sc.vehicle(f.vehicle)
            e0 = np.array(v.initial_offset, dtype=float)
            out[f.vehicle] = Pushed(e0, t0=f.t0, t1=f.t1, offset=np.array(f.offset))
    return out


def point_figures(run: FleetRun, meter: MismatchMeter) -> dict[str, Any]:
    """What a sweep row adds to the run's summary: ``estimate_mismatch_max_after_2s`` and
    ``estimate_mismatch_mean_after_1s`` (:class:`MismatchMeter`), ``gate`` (the gate's counters, those of
    :data:`GATE_COUNTS` even when 0) and
    ``gamma_spread_peak_by_s`` (``{"k": peak of the gamma spread over the ticks in [k, k + 1) s}``)."""
    t, spread = gamma_spread(run.traces)
    by_s = {}
    for k in range(int(math.floor(t[-1])) + 1):
        sel = (t >= k) & (t < k + 1)
        if np.any(sel):
            by_s[str(k)] = float(spread[sel].max())
    return {
        "estimate_mismatch_max_after_2s": meter.worst(2.0),
        "estimate_mismatch_mean_after_1s": meter.mean(1.0),
        "gate": {
            k: int(v) for k, v in sorted({**dict.fromkeys(GATE_COUNTS, 0), **run.gate.counters}.items())
        },
        "gamma_spread_peak_by_s": by_s,
    }
