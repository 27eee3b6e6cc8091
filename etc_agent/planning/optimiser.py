"""Cooperative trajectory planning for N vehicles with a common arrival time.

Each vehicle ``i`` gets a Bezier curve ``p_i`` of degree ``m`` over ``[0, t_f]`` with control points
``P_i = (P_0, ..., P_m)``.  End conditions (position, velocity, zero acceleration at both ends) fix six
of them (:func:`boundary_points`):

    P_0 = start,  P_1 = P_0 + v_0 t_f / m,  P_2 = 2 P_1 - P_0,
    P_m = end,    P_{m-1} = P_m - v_1 t_f / m,  P_{m-2} = 2 P_{m-1} - P_m,

and the others are optimised (SLSQP) to minimise the integrated squared acceleration

    J = sum_i int_0^tf |p_i''(t)|^2 dt = sum_i trace(P_i^T H P_i),   H = t_f D2^T G D2,
    G_kl = C(n, k) C(n, l) / (C(2n, k + l) (2n + 1)),  n = m - 2   (Gram matrix of the Bernstein basis),

(``D_k`` maps the control points to those of the k-th derivative, :func:`accel_cost_matrix`) subject to

- separation at sample times: ``|p_i(t_k) - p_j(t_k)| >= d_min + margin`` (sampled, refined below), for
  the pairs whose curves come within ``PAIR_REACH (d_min + margin)`` of each other (at first the initial
  curves, then every pair that came within ``d_min + margin`` in an attempt);
- speed and acceleration on the hull: every control point of ``p_i'`` (rows of ``D1 P_i``) has norm
  ``<= v_max`` and every control point of ``p_i''`` (rows of ``D2 P_i``) norm ``<= a_max``
  (sufficient by the convex-hull property);
- climb and descent on the hull: the z component of every control point of ``p_i'`` lies in
  ``[-descent_max, climb_max]`` (linear in the control points; by the convex-hull property it bounds the
  vertical speed ``v_z(t)`` for all t, conservatively; the defaults are the autopilots' caps, see
  :mod:`etc_agent.planning.verify`);
- waypoints (optional): ``p_i(t_w) = w`` at given passage times ``0 < t_w < t_f``, linear equalities
  ``B(t_w) P_i = w`` in the control points (``B`` the Bernstein row at ``t_w``).  The first solve starts
  from the minimum of ``J`` under these equalities (a KKT solve, :func:`min_accel_curve`).

The hull limits are imposed 0.1 % inside the requested ones.  The result is then verified with certified
bounds (:func:`etc_agent.planning.verify.verify`).  When the separation check fails, the instants where it
fails (and 0.2 s either side) join the sample set and the margin grows by half; after ``max_refinements``
such refinements, or at once when only a limit fails (samples cannot mend it), the degree is elevated by
two, ``max_elevations`` times at most.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize
from scipy.special import comb

from etc_agent.planning.bezier import Bezier
from etc_agent.planning.verify import MAX_CLIMB, MAX_DESCENT, Verification, verify


class PlanningError(RuntimeError):
    """The planner could not produce trajectories that pass verification."""

    def __init__(self, message: str, verification: Verification | None = None) -> None:
        super().__init__(message)
        self.verification = verification


@dataclass(frozen=True)
class PlanSpec:
    """A cooperative planning problem.  Arrays are ``(N, 3)``, ENU metres and m/s."""

    starts: np.ndarray
    ends: np.ndarray
    t_f: float
    v_start: np.ndarray
    v_end: np.ndarray
    min_separation: float = 10.0
    max_speed: float = 12.0
    max_accel: float = 4.0
    max_climb: float = MAX_CLIMB
    max_descent: float = MAX_DESCENT
    degree: int = 10
    samples: int = 64
    margin: float = 0.3
    tol: float = 1e-3
    max_refinements: int = 4
    max_elevations: int = 2
    decimals: int = 4
    waypoints: tuple[tuple[tuple[float, tuple[float, float, float]], ...], ...] = ()
    """Per vehicle (all or none), its passages ``(t_w, (x, y, z))`` in time order, ``0 < t_w < t_f``."""

    def __post_init__(self) -> None:
        starts = np.asarray(self.starts, dtype=float)
        n = starts.shape[0] if starts.ndim == 2 else 0
        problems = []
        for name in ("starts", "ends", "v_start", "v_end"):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != (n, 3) or n < 1:
                problems.append(f"{name} must be an (N, 3) array with N >= 1, got shape {a.shape}")
            elif not np.all(np.isfinite(a)):
                problems.append(f"{name} must be finite")
            object.__setattr__(self, name, a)
        for name in ("t_f", "min_separation", "max_speed", "max_accel", "max_climb", "max_descent", "tol"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                problems.append(f"{name} must be finite and > 0, got {v}")
        for name in ("v_start", "v_end"):
            vz = np.asarray(getattr(self, name), dtype=float)
            if not problems and np.any((vz[:, 2] > self.max_climb) | (vz[:, 2] < -self.max_descent)):
                problems.append(
                    f"{name} has a vertical component outside [-{self.max_descent}, {self.max_climb}] m/s"
                )
        if self.degree < 6:
            problems.append(f"degree must be >= 6 (six control points are fixed), got {self.degree}")
        if self.samples < 2:
            problems.append(f"samples must be >= 2, got {self.samples}")
        if self.waypoints and len(self.waypoints) != n:
            problems.append(f"waypoints must list all {n} vehicles (or none), got {len(self.waypoints)}")
        for i, wps in enumerate(self.waypoints, start=1):
            times = [float(t) for t, _ in wps]
            finite = all(math.isfinite(x) for _, w in wps for x in w) and len(wps) == sum(
                len(w) == 3 for _, w in wps
            )
            if not finite or not all(0.0 < t < self.t_f for t in times) or times != sorted(set(times)):
                problems.append(
                    f"vehicle {i}'s waypoints need increasing times inside (0, t_f) and finite (x, y, z)"
                )
        if self.waypoints and len(self.waypoints) == n:
            most = max(len(w) for w in self.waypoints)
            if self.degree - 5 < most:
                problems.append(
                    f"degree {self.degree} has {self.degree - 5} free points for {most} waypoints"
                )
        if problems:
            raise ValueError("; ".join(problems))

    @property
    def n(self) -> int:
        return self.starts.shape[0]

    def passages(self, i: int) -> tuple[tuple[float, tuple[float, float, float]], ...]:
        """Vehicle ``i``'s (0-based) waypoint passages ``(t_w, point)``, none without waypoints."""
        return self.waypoints[i] if self.waypoints else ()


@dataclass(frozen=True)
class Plan:
    """Verified trajectories (or the last attempt, if not ``require_verified``) and how they were found:
    ``method``: ``"slsqp"`` (:func:`plan`) or ``"lattice"`` (:func:`etc_agent.planning.lattice.generate`)."""

    curves: tuple[Bezier, ...]
    verification: Verification
    solve_time_s: float
    rounds: int  # optimisation rounds (solve + verify)
    method: str

    @property
    def control_points(self) -> list[np.ndarray]:
        return [c.control_points for c in self.curves]


# -- the quadratic cost and the linear structure of the control points ----------------------------------
def _diff_matrix(m: int, k: int, t_f: float) -> np.ndarray:
    """``D`` with ``D @ P`` = control points of the ``k``-th derivative of a degree-``m`` curve, [0, t_f]."""
    d = np.eye(m + 1)
    for r in range(k):
        size = m + 1 - r
        step = np.zeros((size - 1, size))
        idx = np.arange(size - 1)
        step[idx, idx] = -1.0
        step[idx, idx + 1] = 1.0
        d = (size - 1) / t_f * step @ d
    return d


def accel_cost_matrix(m: int, t_f: float) -> np.ndarray:
    """``H`` such that ``int_0^tf |p''|^2 dt = trace(P^T H P)`` for a degree-``m`` curve on [0, t_f]."""
    n = m - 2
    k = np.arange(n + 1)
    g = comb(n, k)[:, None] * comb(n, k)[None, :] / (comb(2 * n, k[:, None] + k[None, :]) * (2 * n + 1))
    d2 = _diff_matrix(m, 2, t_f)
    return t_f * d2.T @ g @ d2


def boundary_points(start, end, v0, v1, m: int, t_f: float) -> dict[int, np.ndarray]:
    """The six fixed control points: position, velocity and zero acceleration at both ends."""
    h = t_f / m
    p1 = start + v0 * h
    q1 = end - v1 * h
    return {0: start, 1: p1, 2: 2 * p1 - start, m: end, m - 1: q1, m - 2: 2 * q1 - end}


def min_accel_curve(start, end, v0, v1, t_f: float, m: int, passages: Sequence = ()) -> Bezier:
    """The minimum of ``int |p''|^2`` with the boundary conditions, and through the ``passages``
    ``(t_w, point)`` if any: a linear solve, the KKT system ``[[2 H_ff, E^T], [E, 0]]`` of the free
    points under the equalities ``E P_free = w - B_fixed(t_w) P_fixed``."""
    fixed = boundary_points(np.asarray(start, float), np.asarray(end, float), v0, v1, m, t_f)
    free = [k for k in range(m + 1) if k not in fixed]
    h = accel_cost_matrix(m, t_f)
    p = np.zeros((m + 1, np.size(start)))
    for k, v in fixed.items():
        p[k] = v
    fx = sorted(fixed)
    rhs = -h[np.ix_(free, fx)] @ p[fx]
    if not passages:
        p[free] = np.linalg.solve(h[np.ix_(free, free)], rhs)
        return Bezier(p, 0.0, t_f)
    rows = Bezier(np.zeros((m + 1, 1)), 0.0, t_f).basis([t for t, _ in passages])
    e = rows[:, free]
    w = np.array([pt for _, pt in passages], dtype=float) - rows[:, fx] @ p[fx]
    f, c = len(free), len(passages)
    kkt = np.block([[h[np.ix_(free, free)], e.T], [e, np.zeros((c, c))]])
    p[free] = np.linalg.solve(kkt, np.vstack([rhs, w]))[:f]
    return Bezier(p, 0.0, t_f)


#: Pairs whose curves come within this many times ``d_min + margin`` at a sample carry separation
#: constraints (the others are far apart throughout; verification still checks every pair).
PAIR_REACH = 2.0


def close_pairs(curves: Sequence[Bezier], times: np.ndarray, reach: float) -> set[tuple[int, int]]:
    """The pairs ``(i, j)``, ``i < j`` (0-based), whose curves come within ``reach`` at one of ``times``."""
    pos = np.stack([c(times) for c in curves])  # (n, K, 3)
    n = len(curves)
    out = set()
    for i in range(n - 1):
        d = np.linalg.norm(pos[i + 1 :] - pos[i], axis=2).min(axis=1)
        out |= {(i, i + 1 + k) for k in np.nonzero(d < reach)[0]}
    return out


class _Problem:
    """The SLSQP formulation for one degree, one sample set and the pairs that carry separation
    constraints (see the module docstring)."""

    def __init__(
        self, spec: PlanSpec, m: int, times: np.ndarray, margin: float, pairs: Sequence[tuple[int, int]]
    ) -> None:
        self.spec, self.m = spec, m
        n = spec.n
        self.fixed = [
            boundary_points(spec.starts[i], spec.ends[i], spec.v_start[i], spec.v_end[i], m, spec.t_f)
            for i in range(n)
        ]
        self.free = [k for k in range(m + 1) if k not in self.fixed[0]]
        f = len(self.free)
        self.f = f
        self.base = np.zeros((n, m + 1, 3))
        for i in range(n):
            for k, v in self.fixed[i].items():
                self.base[i, k] = v
        e = np.zeros((m + 1, f))
        e[self.free, np.arange(f)] = 1.0
        self.h = accel_cost_matrix(m, spec.t_f)
        self.hf = self.h[self.free]  # rows of H at the free points
        self.b = Bezier(np.zeros((m + 1, 1)), 0.0, spec.t_f).basis(times)
        self.be = self.b @ e
        d1, d2 = _diff_matrix(m, 1, spec.t_f), _diff_matrix(m, 2, spec.t_f)
        # only derivative control points that depend on a free point are constraints
        self.d1 = d1[np.abs(d1 @ e).sum(axis=1) > 0]
        self.d2 = d2[np.abs(d2 @ e).sum(axis=1) > 0]
        self.d1e, self.d2e = self.d1 @ e, self.d2 @ e
        self.pairs = sorted(pairs)
        self.sep2 = (spec.min_separation + margin) ** 2
        self.v2 = (spec.max_speed * (1 - 1e-3)) ** 2
        self.a2 = (spec.max_accel * (1 - 1e-3)) ** 2
        self.up = spec.max_climb * (1 - 1e-3)
        self.dn = spec.max_descent * (1 - 1e-3)
        self.scale = 1.0
        self.eq_a, self.eq_c = self._passage_equalities()

    def _passage_equalities(self) -> tuple[np.ndarray, np.ndarray]:
        """``A x = c``: every waypoint passage ``B(t_w) P_i = w`` in the free variables ``x``."""
        n, f, m = self.spec.n, self.f, self.m
        fx = sorted(self.fixed[0])
        rows, rhs = [], []
        for i in range(n):
            for t, w in self.spec.passages(i):
                b = Bezier(np.zeros((m + 1, 1)), 0.0, self.spec.t_f).basis(t)[0]
                for c in range(3):
                    r = np.zeros((n, f, 3))
                    r[i, :, c] = b[self.free]
                    rows.append(r.ravel())
                    rhs.append(float(w[c]) - float(b[fx] @ self.base[i, fx, c]))
        return np.array(rows).reshape(len(rows), n * f * 3), np.array(rhs)

    def constraints(self) -> list[dict]:
        """SLSQP's constraint list: the inequalities, and the passages when there are any."""
        out = [{"type": "ineq", "fun": self.cons, "jac": self.cons_jac}]
        if len(self.eq_c):
            out.append({"type": "eq", "fun": lambda x: self.eq_a @ x - self.eq_c, "jac": lambda x: self.eq_a})
        return out

    def set_scale(self, x: np.ndarray) -> None:
        """Normalise the cost to about 1 at ``x`` (SLSQP is sensitive to scaling)."""
        self.scale = 1.0 / max(self.cost(x), 1e-9)

    def points(self, x: np.ndarray) -> np.ndarray:
        p = self.base.copy()
        p[:, self.free] = x.reshape(self.spec.n, self.f, 3)
        return p

    def x_of(self, p: np.ndarray) -> np.ndarray:
        return p[:, self.free].ravel()

    def cost(self, x: np.ndarray) -> float:
        p = self.points(x)
        return float(np.einsum("ikc,kl,ilc->", p, self.h, p))

    def cost_grad(self, x: np.ndarray) -> np.ndarray:
        p = self.points(x)
        return 2.0 * np.einsum("kl,ilc->ikc", self.hf, p).ravel()

    def fun(self, x):
        return self.cost(x) * self.scale

    def jac(self, x):
        return self.cost_grad(x) * self.scale

    def cons(self, x: np.ndarray) -> np.ndarray:
        p = self.points(x)
        out = []
        pos = np.einsum("kl,ilc->ikc", self.b, p)
        for i, j in self.pairs:
            dlt = pos[i] - pos[j]
            out.append(((dlt**2).sum(axis=1) - self.sep2) / self.sep2)
        for i in range(self.spec.n):
            v = self.d1 @ p[i]
            a = self.d2 @ p[i]
            out.append((self.v2 - (v**2).sum(axis=1)) / self.v2)
            out.append((self.a2 - (a**2).sum(axis=1)) / self.a2)
            out.append((self.up - v[:, 2]) / self.up)
            out.append((self.dn + v[:, 2]) / self.dn)
        return np.concatenate(out)

    def cons_jac(self, x: np.ndarray) -> np.ndarray:
        n, f = self.spec.n, self.f
        p = self.points(x)
        pos = np.einsum("kl,ilc->ikc", self.b, p)
        rows = []
        k = self.b.shape[0]
        for i, j in self.pairs:
            dlt = pos[i] - pos[j]
            g = 2.0 * self.be[:, :, None] * dlt[:, None, :] / self.sep2  # (K, f, 3)
            r = np.zeros((k, n, f, 3))
            r[:, i] = g
            r[:, j] = -g
            rows.append(r.reshape(k, -1))
        for i in range(n):
            for dm, dme, lim in ((self.d1, self.d1e, self.v2), (self.d2, self.d2e, self.a2)):
                y = dm @ p[i]
                r = np.zeros((dm.shape[0], n, f, 3))
                r[:, i] = -2.0 * dme[:, :, None] * y[:, None, :] / lim
                rows.append(r.reshape(dm.shape[0], -1))
            for sign, lim in ((-1.0, self.up), (1.0, self.dn)):
                r = np.zeros((self.d1.shape[0], n, f, 3))
                r[:, i, :, 2] = sign * self.d1e / lim
                rows.append(r.reshape(self.d1.shape[0], -1))
        return np.vstack(rows)


def plan(spec: PlanSpec, initial: Sequence[Bezier] | None = None, require_verified: bool = True) -> Plan:
    """Optimise and verify (see the module docstring).  ``initial`` curves (any degree <= spec.degree)
    seed the first solve; by default each vehicle starts from its unconstrained minimum-acceleration curve.
    Raises :class:`PlanningError` if no verified plan was found and ``require_verified``."""
    t_start = time.perf_counter()
    m = spec.degree
    times = np.linspace(0.0, spec.t_f, spec.samples)
    margin = spec.margin
    if initial is None:
        curves = [
            min_accel_curve(
                spec.starts[i], spec.ends[i], spec.v_start[i], spec.v_end[i], spec.t_f, m, spec.passages(i)
            )
            for i in range(spec.n)
        ]
    else:
        if len(initial) != spec.n:
            raise ValueError(f"{len(initial)} initial curves for {spec.n} vehicles")
        curves = [c.elevate_to(m) for c in initial]
    p0 = np.stack([c.control_points for c in curves])
    dense = np.linspace(0.0, spec.t_f, 4 * spec.samples)
    pairs = close_pairs(curves, dense, PAIR_REACH * (spec.min_separation + margin))
    rounds = 0
    verification = None
    for _elevation in range(spec.max_elevations + 1):
        for _refinement in range(spec.max_refinements + 1):
            rounds += 1
            prob = _Problem(spec, m, times, margin, pairs)
            x0 = prob.x_of(p0)
            prob.set_scale(x0)
            res = minimize(
                prob.fun,
                x0,
                jac=prob.jac,
                method="SLSQP",
                constraints=prob.constraints(),
                options={"maxiter": 300, "ftol": 1e-9},
            )
            if not np.all(np.isfinite(res.x)):
                raise PlanningError(f"the optimiser diverged (degree {m}): {res.message}", verification)
            p0 = np.round(prob.points(res.x), spec.decimals)
            curves = [Bezier(p, 0.0, spec.t_f) for p in p0]
            verification = verify(
                curves,
                spec.min_separation,
                spec.max_speed,
                spec.max_accel,
                spec.tol,
                max_climb=spec.max_climb,
                max_descent=spec.max_descent,
            )
            if verification.ok:
                return Plan(tuple(curves), verification, time.perf_counter() - t_start, rounds, "slsqp")
            if not verification.failing_times:
                break  # the separation holds: more samples and margin cannot mend a limit, a degree may
            extra = [t for t in verification.failing_times]
            extra += [min(max(t + dt, 0.0), spec.t_f) for t in extra for dt in (-0.2, 0.2)]
            times = np.unique(np.concatenate([times, extra]))
            margin *= 1.5
            pairs |= close_pairs(
                curves, np.unique(np.concatenate([dense, times])), spec.min_separation + margin
            )
        p0 = np.stack([Bezier(p, 0.0, spec.t_f).elevate(2).control_points for p in p0])
        m += 2
    assert verification is not None
    if require_verified:
        raise PlanningError("no verified plan:\n" + verification.summary(), verification)
    return Plan(tuple(curves), verification, time.perf_counter() - t_start, rounds, "slsqp")
