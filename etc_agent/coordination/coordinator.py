"""One agent's time coordination: the law, its own estimator and trigger, and the sending rules.

A :class:`Coordinator` is a deterministic step function without I/O.  The shell (agent process, or the
in-process fleet) calls

* :meth:`Coordinator.receive` with every validated sample of a peer, and
* :meth:`Coordinator.advance` with the mission time it has reached and the vehicle's latest measured state;
  it returns the transmissions to publish now.

What it implements (paper, Section IV, and the project's readings of what it leaves open):

* eq. dyn1 integrated with RK4 sub-steps of at most ``substep_s`` that land on every digraph switch, pace
  change and periodic sampling instant, so ``N_i(t)`` and ``gd'`` are constant inside a sub-step; the
  in-neighbours' estimates ``ghat_j`` are evaluated in closed form at each RK stage;
* the vehicle position inside a sub-step is the last measurement extrapolated with its velocity;
* the event trigger is checked at every sub-step end and the event instant is located by bisection on the
  RK4 flow to ``event_tol_s``, so a sample is stamped with its exact event time;
* ``gamma`` is kept nondecreasing and in ``[0, t_f]`` (``gamma' >= 0``; at ``t_f`` it stops);
* the latest sample is sent when it is taken to every active out-neighbour, and to any other
  out-neighbour as soon as its edge becomes active (one resend per activation window, until one is sent
  with the edge still active ``edge_guard_s`` later); only the latest sample is ever sent;
* the integration with the trigger is the compiled step of ``flow.py`` (the same for one agent in its
  process and for the in-process fleet); the sending rules stay here;
* robust mode (``refresh_s > 0``, beyond the paper): when the latest sample was last offered to an
  out-neighbour i more than ``refresh_s`` ago and the edge (i, me) is active, it is resent to i (one
  packet per refresh), so a receiver that lost it (gate loss, a partition, a restart) has it again within
  about ``refresh_s`` of the edge being usable.  ``refresh_s = 0`` is the paper's rule.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from etc_agent.coordination import flow
from etc_agent.coordination.estimator import EstimatorModel
from etc_agent.coordination.law import Gains
from etc_agent.coordination.trigger import Trigger
from etc_agent.planning.bezier import Bezier
from network.packet import Kind, Sample
from network.topology.schedule import Schedule

Vec3 = Sequence[float]
#: gamma -> [p_d(gamma), p_d'(gamma)] as six numbers (etc_agent.planning.bezier.stacked_derivatives(path, 1)).
PathJet = Bezier
#: Samples one call of the compiled step may take before it hands them over (it is then called again).
SAMPLE_BUFFER = 8


@dataclass(frozen=True)
class Measurement:
    """The vehicle's measured state at mission time ``t`` in the common ENU frame."""

    t: float
    position: Vec3
    velocity: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Transmission:
    """A packet to publish at ``t_send``: the latest sample, to every active out-neighbour (dest 0) or
    to one receiver."""

    sample: Sample
    t_send: float
    dest: int = 0
    kind: Kind = Kind.SAMPLE


@dataclass(frozen=True)
class CoordinatorConfig:
    vid: int
    gains: Gains
    estimator: EstimatorModel
    trigger: Trigger
    gamma0: float = 0.0
    gamma_dot0: float = 1.0
    substep_s: float = 0.005
    event_tol_s: float = 1e-6
    edge_guard_s: float = 0.005
    refresh_s: float = 0.0


@dataclass
class StepResult:
    transmissions: list[Transmission] = field(default_factory=list)
    samples: list[Sample] = field(default_factory=list)


class Coordinator:
    """Coordination state of vehicle ``cfg.vid`` following the path whose position and derivative
    ``pd_jet`` gives (``[p_d(gamma), p_d'(gamma)]``, one evaluation for both)."""

    def __init__(self, cfg: CoordinatorConfig, schedule: Schedule, pd_jet: PathJet, ids: Sequence[int]):
        self.cfg = cfg
        self.schedule = schedule
        self.pd_jet = pd_jet
        self.t = 0.0
        self.gamma = cfg.gamma0
        self.gamma_dot = cfg.gamma_dot0
        self.gamma_ddot = 0.0
        self.alpha = 0.0
        self.seq = 0
        plan = Sample(cfg.vid, 0, 0.0, cfg.gamma0, cfg.gamma_dot0)
        self.own = plan
        # Initial estimates come from the mission plan: no packet is needed at t = 0.
        self.estimates: dict[int, Sample] = {j: Sample(j, 0, 0.0, cfg.gamma0, cfg.gamma_dot0) for j in ids}
        self.estimates.pop(cfg.vid, None)
        self.out_candidates = self._out_candidates(ids)
        self._owed: set[int] = set()
        self._fresh = False
        self._offered_window: dict[int, int] = {}
        self._offered_at: dict[int, float] = {}  # when the latest sample was last offered to i
        self._meas = Measurement(0.0, tuple(pd_jet(cfg.gamma0)[:3].tolist()), (0.0, 0.0, 0.0))
        # The compiled step's arrays (flow.py): state, measurement, estimates by id, in-neighbours per
        # digraph, constants, path, work space.
        self._state = np.zeros(flow.STATE_SIZE)
        self._meas_arr = np.zeros(7)
        self._est = np.zeros((max([cfg.vid, *ids]) + 1, 3))
        for j, e in self.estimates.items():
            self._est[j] = e.t_k, e.gamma, e.gamma_dot
        tb = schedule.tables()
        held = [d.in_neighbours(cfg.vid) for d in schedule.digraphs_held()]
        self._nbrs = np.zeros((len(held), max([1, *map(len, held)])), dtype=np.int64)
        for d, ns in enumerate(held):
            self._nbrs[d, : len(ns)] = ns
        self._n_nbrs = np.array([len(ns) for ns in held], dtype=np.int64)
        est = cfg.estimator
        self._law = np.array(
            [cfg.gains.a, cfg.gains.b, cfg.gains.eta, est.k, est.t_f, cfg.substep_s, cfg.event_tol_s]
        )
        self._pace = est.pace.arrays
        self._trig = cfg.trigger.params()
        self._sched = (tb.kind, tb.slot_s, tb.times, tb.n_digraphs)
        self._path = pd_jet.kernel_arrays()
        self._jet = np.zeros(pd_jet.dim)
        self._samples = np.zeros((SAMPLE_BUFFER, 3))

    # -- inputs -----------------------------------------------------------------------------------
    def receive(self, s: Sample) -> bool:
        """Take a peer's sample if it is newer than the one in use; True if it replaced it."""
        prev = self.estimates.get(s.sender)
        if prev is None or s.seq <= prev.seq:
            return False
        self.estimates[s.sender] = s
        self._est[s.sender] = s.t_k, s.gamma, s.gamma_dot
        return True

    def reset_to(self, t: float, gamma: float, gamma_dot: float, seq: int) -> None:
        """Restart from a known state (an agent rejoining mid-mission): its next sample is ``seq + 1``."""
        self.t, self.gamma, self.gamma_dot, self.seq = t, gamma, gamma_dot, seq
        self._take_sample(t)

    # -- queries ----------------------------------------------------------------------------------
    def estimate_of(self, j: int, t: float) -> float:
        return self.cfg.estimator.propagate(self.estimates[j], t)[0]

    def own_error(self, t: float | None = None) -> float:
        """e_i = ghat_i - gamma_i (at the current time)."""
        return self.cfg.estimator.propagate(self.own, self.t if t is None else t)[0] - self.gamma

    @property
    def arrived(self) -> bool:
        return self.gamma >= self.cfg.estimator.t_f

    def next_deadline(self) -> float:
        """The next instant the shell must call :meth:`advance` for a resend on an edge that activates
        (or for a refresh that falls due)."""
        best = math.inf
        me = self.cfg.vid
        for i in self._owed:
            ta = self.schedule.next_activation(i, me, self.t)
            if ta is not None and self._offered_window.get(i) != self.schedule.index_at(ta):
                best = min(best, ta)
        if self._refreshing():
            for i in self.out_candidates:
                due = max(self.t, self._offered_at.get(i, -math.inf) + self.cfg.refresh_s)
                ta = self.schedule.next_activation(i, me, due)
                if ta is not None:
                    best = min(best, ta)
        return best

    # -- the step ---------------------------------------------------------------------------------
    def advance(self, t_end: float, meas: Measurement) -> StepResult:
        """Integrate to ``t_end`` with the measurement ``meas`` (``flow.advance``); return the samples
        taken and the transmissions to publish at ``t_end``.  The same as :meth:`begin`, :meth:`integrate`
        and :meth:`finish` in turn (a :class:`etc_agent.coordination.batch.CoordinatorBatch` integrates
        many coordinators between their ``begin`` and ``finish`` in one compiled call)."""
        self.begin(t_end, meas)
        return self.finish(t_end, *self.integrate(t_end))

    def begin(self, t_end: float, meas: Measurement) -> None:
        """Load the compiled step's arrays with the state and ``meas`` for a step to ``t_end``."""
        self._meas = meas
        st, m, own = self._state, self._meas_arr, self.own
        st[flow.S_T], st[flow.S_GAMMA], st[flow.S_GAMMA_DOT] = self.t, self.gamma, self.gamma_dot
        st[flow.S_OWN], st[flow.S_OWN + 1], st[flow.S_OWN + 2] = own.t_k, own.gamma, own.gamma_dot
        m[0] = meas.t
        m[1:4] = meas.position
        m[4:7] = meas.velocity

    def integrate(self, t_end: float) -> tuple[int, bool]:
        """``flow.advance`` on the loaded arrays: (samples written, reached ``t_end``)."""
        return flow.advance(
            self._state, float(t_end), self._meas_arr, self._est, self._nbrs, self._n_nbrs, self._law,
            self._pace, self._trig, self._sched, self._path, self._jet, self._samples,
        )  # fmt: skip

    def finish(self, t_end: float, n: int, done: bool) -> StepResult:
        """Take the ``n`` samples the compiled step wrote (integrating on while it stopped with its buffer
        full, ``done`` False), read the state back, and return the step's samples and transmissions."""
        out = StepResult()
        while True:
            for k in range(n):
                self.t, self.gamma, self.gamma_dot = (float(x) for x in self._samples[k])
                out.samples.append(self._take_sample(self.t))
            if done:
                break
            n, done = self.integrate(t_end)
        st = self._state
        self.t, self.gamma, self.gamma_dot = (
            float(st[flow.S_T]),
            float(st[flow.S_GAMMA]),
            float(st[flow.S_GAMMA_DOT]),
        )
        self.gamma_ddot, self.alpha = float(st[flow.S_GAMMA_DDOT]), float(st[flow.S_ALPHA])
        out.transmissions = self._transmissions(t_end)
        return out

    # -- internals --------------------------------------------------------------------------------
    def _out_candidates(self, ids: Sequence[int]) -> tuple[int, ...]:
        """The fleet's out-neighbours of this agent in the schedule's union digraph (every i it ever
        sends to), in increasing order: the receivers the sending rule may owe a sample to."""
        outs = self.schedule.union_digraph().out_neighbours(self.cfg.vid)
        return tuple(i for i in outs if i in ids)

    def _take_sample(self, t: float) -> Sample:
        self.seq += 1
        self.own = Sample(self.cfg.vid, self.seq, t, self.gamma, self.gamma_dot)
        self._owed = set(self.out_candidates)
        self._fresh = True
        self._offered_window.clear()
        self._offered_at.clear()
        return self.own

    def _refreshing(self) -> bool:
        # the plan's sample (seq 0) is known to every receiver: nothing to refresh before the first event
        return self.cfg.refresh_s > 0.0 and self.own.seq > 0 and not self.arrived

    def _transmissions(self, t_send: float) -> list[Transmission]:
        txs = self._owed_transmissions(t_send)
        for tx in txs:
            for i in self.out_candidates if tx.dest == 0 else (tx.dest,):
                if self.schedule.active(i, self.cfg.vid, t_send):
                    self._offered_at[i] = t_send
        if self._refreshing():
            for i in self.out_candidates:
                stale = t_send - self._offered_at.get(i, -math.inf) > self.cfg.refresh_s - 1e-9
                if stale and self.schedule.active(i, self.cfg.vid, t_send):
                    txs.append(Transmission(self.own, t_send, i, Kind.RESEND))
                    self._offered_at[i] = t_send
        return txs

    def _owed_transmissions(self, t_send: float) -> list[Transmission]:
        if not self._owed:
            return []
        sched, me, guard = self.schedule, self.cfg.vid, self.cfg.edge_guard_s
        window = sched.index_at(t_send)
        active = [
            i
            for i in sorted(self._owed)
            if sched.active(i, me, t_send) and self._offered_window.get(i) != window
        ]
        if not active:
            return []
        if self._fresh:
            txs = [Transmission(self.own, t_send, 0, Kind.SAMPLE)]
            self._fresh = False
        else:
            txs = [Transmission(self.own, t_send, i, Kind.RESEND) for i in active]
        for i in active:
            if sched.active(i, me, t_send + guard):
                self._owed.discard(i)
            else:
                self._offered_window[i] = window
        return txs
