"""Time-varying digraphs D(t) and their schedules.

Convention of the paper (Section II): an edge ``(i, j)`` means information flows from node ``j`` to node
``i``; ``A_ij = 1`` and ``L = Delta - A``, ``N_i(t) = {j : (i, j) in E(t)}``.  Node ids are 1..n.

A schedule holds each digraph on a half-open interval ``[s_k, s_{k+1})``.  ``PeriodicSchedule`` cycles
through digraphs in slots of equal length (the paper's D1 -> D2 -> D3 every 0.03 s); ``TimedSchedule``
switches at listed instants.  Switch instants are computed in one way only (:meth:`Schedule.switch_time`)
so that an integrator that lands on them and a lookup at them agree exactly.  The lookups are kernels
(``network.jit``: :func:`schedule_index`, :func:`switch_instant`, :func:`digraph_slot`) on the schedule's
:meth:`Schedule.tables`, which the compiled coordination step calls too.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from network.jit import kernel

Edge = tuple[int, int]
_EPS = 1e-9
#: Kinds of :class:`ScheduleTables`.
PERIODIC, TIMED = 0, 1


@dataclass(frozen=True)
class ScheduleTables:
    """A schedule as the kernels read it: ``kind``, the slot (periodic), the change times (timed, else
    empty) and the number of digraphs."""

    kind: int
    slot_s: float
    times: np.ndarray
    n_digraphs: int


@kernel
def schedule_index(kind: int, slot_s: float, times: np.ndarray, t: float) -> int:
    """The index of the digraph holding at ``t`` (a switch within 1e-9, of a slot or of a second, counts
    as passed)."""
    if kind == PERIODIC:
        return math.floor(t / slot_s + _EPS)
    return max(0, np.searchsorted(times, t + _EPS, side="right") - 1)


@kernel
def switch_instant(kind: int, slot_s: float, times: np.ndarray, k: int) -> float:
    """When digraph ``k`` starts (``inf``: never)."""
    if kind == PERIODIC:
        return k * slot_s
    if k <= 0:
        return 0.0
    return times[k] if k < times.shape[0] else math.inf


@kernel
def digraph_slot(kind: int, n_digraphs: int, k: int) -> int:
    """The digraph (0 .. n_digraphs - 1) of index ``k``: the cycle's, or the last one held forever."""
    if kind == PERIODIC:
        return k % n_digraphs
    return min(k, n_digraphs - 1)


@dataclass(frozen=True)
class Digraph:
    """A digraph on nodes 1..n; ``edges`` holds ``(i, j)``: j sends to i."""

    n: int
    edges: frozenset[Edge]

    @staticmethod
    def of(n: int, edges: Iterable[Sequence[int]]) -> Digraph:
        es = frozenset((int(e[0]), int(e[1])) for e in edges)
        for i, j in es:
            if not (1 <= i <= n and 1 <= j <= n):
                raise ValueError(f"edge ({i}, {j}) names a node outside 1..{n}")
            if i == j:
                raise ValueError(f"edge ({i}, {j}) is a self-loop")
        return Digraph(n, es)

    def adjacency(self) -> np.ndarray:
        a = np.zeros((self.n, self.n))
        for i, j in self.edges:
            a[i - 1, j - 1] = 1.0
        return a

    def laplacian(self) -> np.ndarray:
        a = self.adjacency()
        return np.diag(a.sum(axis=1)) - a

    def in_neighbours(self, i: int) -> tuple[int, ...]:
        return tuple(sorted(j for (k, j) in self.edges if k == i))

    def out_neighbours(self, j: int) -> tuple[int, ...]:
        return tuple(sorted(i for (i, k) in self.edges if k == j))


@dataclass(frozen=True)
class Schedule:
    """Base of the schedules: digraph ``k`` holds on ``[switch_time(k), switch_time(k + 1))``."""

    n: int

    # -- to be provided by subclasses -------------------------------------------------------------
    def tables(self) -> ScheduleTables:
        raise NotImplementedError

    def digraphs_held(self) -> tuple[Digraph, ...]:
        """The digraphs, in the order :func:`digraph_slot` numbers them."""
        raise NotImplementedError

    def max_lookahead(self) -> int:
        """How many consecutive digraphs to scan before an edge is known never to come back."""
        return len(self.digraphs_held()) + 1

    # -- the lookups ------------------------------------------------------------------------------
    def index_at(self, t: float) -> int:
        tb = self.tables()
        return int(schedule_index(tb.kind, tb.slot_s, tb.times, float(t)))

    def switch_time(self, k: int) -> float:
        tb = self.tables()
        return float(switch_instant(tb.kind, tb.slot_s, tb.times, int(k)))

    def digraph_of(self, k: int) -> Digraph:
        tb = self.tables()
        return self.digraphs_held()[digraph_slot(tb.kind, tb.n_digraphs, int(k))]

    # -- derived ----------------------------------------------------------------------------------
    def digraph_at(self, t: float) -> Digraph:
        return self.digraph_of(self.index_at(t))

    def next_switch(self, t: float) -> float:
        """The first switch instant strictly after ``t`` (``inf`` if none)."""
        return self.switch_time(self.index_at(t) + 1)

    def switches_between(self, t0: float, t1: float) -> list[float]:
        """Switch instants in the open interval ``(t0, t1)``, in order."""
        out = []
        s = self.next_switch(t0)
        while s < t1 - _EPS:
            out.append(s)
            s = self.next_switch(s)
        return out

    def active(self, i: int, j: int, t: float) -> bool:
        return (i, j) in self.digraph_at(t).edges

    def in_neighbours(self, i: int, t: float) -> tuple[int, ...]:
        return self.digraph_at(t).in_neighbours(i)

    def out_neighbours(self, j: int, t: float) -> tuple[int, ...]:
        return self.digraph_at(t).out_neighbours(j)

    def adjacency(self, t: float) -> np.ndarray:
        return self.digraph_at(t).adjacency()

    def laplacian(self, t: float) -> np.ndarray:
        return self.digraph_at(t).laplacian()

    def union_digraph(self) -> Digraph:
        """The union digraph ``D_U = (V, E_0 U E_1 U ...)`` of every digraph the schedule holds at some
        ``t >= 0``: edge ``(i, j)`` is in it iff it is ever active, so ``union_digraph().out_neighbours(j)``
        is every receiver j ever sends to and ``union_digraph().in_neighbours(i)`` every sender i ever
        hears.  By :meth:`max_lookahead`'s contract, an edge active at some digraph ``k >= 0`` is active
        at one of ``digraph_of(0 .. max_lookahead() - 1)``, so that union is the union over all t."""
        edges: frozenset[Edge] = frozenset()
        for k in range(self.max_lookahead()):
            edges = edges | self.digraph_of(k).edges
        return Digraph(self.n, edges)

    def next_activation(self, i: int, j: int, t: float, horizon: float = math.inf) -> float | None:
        """Earliest ``t' >= t`` (before ``t + horizon``) at which edge ``(i, j)`` is active, or None."""
        k = self.index_at(t)
        start = t
        limit = t + horizon
        for _ in range(self.max_lookahead()):
            if start >= limit:
                return None
            if (i, j) in self.digraph_of(k).edges:
                return start
            k += 1
            start = self.switch_time(k)
            if math.isinf(start):
                return None
        return None


_NO_TIMES = np.zeros(0)


@dataclass(frozen=True)
class PeriodicSchedule(Schedule):
    """``digraphs[0] -> digraphs[1] -> ... -> digraphs[0]``, each held ``slot_s`` seconds from t = 0."""

    slot_s: float
    digraphs: tuple[Digraph, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if not self.slot_s > 0:
            raise ValueError(f"slot_s must be > 0, got {self.slot_s}")
        if not self.digraphs:
            raise ValueError("a periodic schedule needs at least one digraph")
        for d in self.digraphs:
            if d.n != self.n:
                raise ValueError(f"digraph on {d.n} nodes in a schedule of {self.n}")

        object.__setattr__(
            self, "_tables", ScheduleTables(PERIODIC, float(self.slot_s), _NO_TIMES, len(self.digraphs))
        )

    @property
    def period(self) -> float:
        return self.slot_s * len(self.digraphs)

    def tables(self) -> ScheduleTables:
        return self._tables  # type: ignore[attr-defined]

    def digraphs_held(self) -> tuple[Digraph, ...]:
        return self.digraphs


@dataclass(frozen=True)
class TimedSchedule(Schedule):
    """Digraph ``digraphs[k]`` from ``times[k]`` on (``times[0]`` must be 0; the last one holds forever)."""

    times: tuple[float, ...] = field(default_factory=tuple)
    digraphs: tuple[Digraph, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if len(self.times) != len(self.digraphs) or not self.times:
            raise ValueError("a timed schedule needs as many times as digraphs, at least one")
        if self.times[0] != 0.0:
            raise ValueError(f"the first change must be at t = 0, got {self.times[0]}")
        if any(b <= a for a, b in zip(self.times, self.times[1:], strict=False)):
            raise ValueError("change times must increase strictly")
        for d in self.digraphs:
            if d.n != self.n:
                raise ValueError(f"digraph on {d.n} nodes in a schedule of {self.n}")
        times = np.array(self.times, dtype=float)
        object.__setattr__(self, "_tables", ScheduleTables(TIMED, 0.0, times, len(self.digraphs)))

    def tables(self) -> ScheduleTables:
        return self._tables  # type: ignore[attr-defined]

    def digraphs_held(self) -> tuple[Digraph, ...]:
        return self.digraphs
