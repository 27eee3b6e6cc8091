"""N coordinators of one fleet integrated by one compiled call (the in-process fleet's tick).

Each :class:`etc_agent.coordination.coordinator.Coordinator` keeps its compiled step's arrays (state,
measurement, estimates, in-neighbours, constants, trigger, work space); a :class:`CoordinatorBatch` makes
them rows of shared arrays (the coordinator goes on working on its row: ``begin``, ``receive``,
``finish``), and the paths one table with row offsets, so that :meth:`CoordinatorBatch.integrate` runs
:func:`etc_agent.coordination.flow.advance` for every coordinator in one call of
:func:`etc_agent.coordination.flow.advance_rows`: the same kernel, the same floats, without N calls'
worth of argument passing.  The fleet's tick is then ``begin`` for each, ``integrate`` once, ``finish``
for each (``Coordinator.advance`` is those three for one).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from etc_agent.coordination import flow
from etc_agent.coordination.coordinator import Coordinator


class CoordinatorBatch:
    """The coordinators of one scenario (one schedule, one pace), integrated together."""

    def __init__(self, coordinators: Sequence[Coordinator]) -> None:
        self.coordinators = list(coordinators)
        if not self.coordinators:
            raise ValueError("a batch needs at least one coordinator")
        first = self.coordinators[0]
        for c in self.coordinators[1:]:
            same_pace = all(np.array_equal(a, b) for a, b in zip(c._pace, first._pace, strict=True))
            if c.schedule is not first.schedule or not same_pace or c._est.shape != first._est.shape:
                raise ValueError("a batch holds the coordinators of one scenario (one schedule and pace)")
        n = len(self.coordinators)
        cols = max(c._nbrs.shape[1] for c in self.coordinators)
        self.nbrs = np.zeros((n, first._nbrs.shape[0], cols), dtype=np.int64)
        for i, c in enumerate(self.coordinators):
            self.nbrs[i, :, : c._nbrs.shape[1]] = c._nbrs
            c._nbrs = self.nbrs[i]
        self.states = self._rehome("_state")
        self.meas = self._rehome("_meas_arr")
        self.est = self._rehome("_est")
        self.n_nbrs = self._rehome("_n_nbrs")
        self.law = self._rehome("_law")
        self.trig = self._rehome("_trig")
        self.jet = self._rehome("_jet")
        self.samples = self._rehome("_samples")
        paths = [c._path for c in self.coordinators]
        self.p, self.taylor, self.comb, self.k, self.mk = (
            np.ascontiguousarray(np.concatenate([path[x] for path in paths])) for x in range(5)
        )
        self.p_at = np.cumsum([0] + [path[0].shape[0] for path in paths]).astype(np.int64)
        self.taylor_at = np.cumsum([0] + [path[1].shape[0] for path in paths]).astype(np.int64)
        self.t0 = np.array([path[5] for path in paths], dtype=float)
        self.inv_dt = np.array([path[6] for path in paths], dtype=float)
        self.pace, self.sched = first._pace, first._sched
        self.n_out = np.zeros(n, dtype=np.int64)
        self.done_out = np.zeros(n, dtype=np.bool_)

    def _rehome(self, name: str) -> np.ndarray:
        """Stack every coordinator's array ``name`` into one and point each at its row."""
        stacked = np.stack([getattr(c, name) for c in self.coordinators])
        for i, c in enumerate(self.coordinators):
            setattr(c, name, stacked[i])
        return stacked

    def integrate(self, t_end: float) -> list[tuple[int, bool]]:
        """Every coordinator's :meth:`Coordinator.integrate` to ``t_end`` (each ``begin`` first), in one
        compiled call: ``(n, done)`` of each, to hand to its ``finish``."""
        flow.advance_rows(
            self.states, float(t_end), self.meas, self.est, self.nbrs, self.n_nbrs, self.law, self.pace,
            self.trig, self.sched, self.p, self.taylor, self.comb, self.k, self.mk, self.p_at, self.taylor_at,
            self.t0, self.inv_dt, self.jet, self.samples, self.n_out, self.done_out,
        )  # fmt: skip
        return list(zip(self.n_out.tolist(), self.done_out.tolist(), strict=True))
