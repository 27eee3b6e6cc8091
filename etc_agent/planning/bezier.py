"""Bernstein/Bezier curves of any degree and dimension, with certified bounds.

A curve of degree ``m`` over the time interval ``[t0, t1]`` with control points ``P_0..P_m`` is

    p(t) = sum_k P_k B_k^m(s),   B_k^m(s) = C(m, k) s^k (1 - s)^(m - k),   s = (t - t0) / (t1 - t0).

Facts used here (Farouki, "The Bernstein polynomial basis: a centennial retrospective", 2012):

- derivative: ``p'(t)`` is the Bezier curve of degree ``m - 1`` with control points
  ``m (P_{k+1} - P_k) / (t1 - t0)`` (the chain rule for the time scaling);
- degree elevation: ``Q_k = (k / (m + 1)) P_{k-1} + (1 - k / (m + 1)) P_k``, ``k = 0..m+1``, same curve;
- de Casteljau subdivision at ``s``: both halves are Bezier curves whose control points are the first
  and last points of the triangle of repeated linear interpolations;
- convex hull: ``p(t)`` is a convex combination of the control points for ``t`` in ``[t0, t1]``, so the
  control points' bounding box holds the curve, ``|p(t)| <= max_k |P_k|``, and for any unit vector ``u``
  ``|p(t)| >= u . p(t) >= min_k u . P_k``.

The certified extrema (``certified_min_norm``, ``certified_max_norm``, ``certified_min_distance``) are
branch-and-bound searches on these hull bounds with subdivision.  The interval they return contains the
true extremum over ``[t0, t1]`` (a proof, up to floating-point rounding), and its width is at most ``tol``.
"""

from __future__ import annotations

import heapq
import itertools
import math
from typing import NamedTuple

import numpy as np

from network.jit import kernel


def binomials(degree: int) -> np.ndarray:
    """``C(degree, k)`` for ``k = 0..degree`` as floats (exact: Python's integers, not scipy's, whose
    import costs an agent 0.4 s at start-up)."""
    return np.array([math.comb(degree, k) for k in range(degree + 1)], dtype=float)


def bernstein_basis(degree: int, s: np.ndarray | float) -> np.ndarray:
    """Bernstein basis matrix ``B[i, k] = B_k^degree(s_i)`` (shape ``(len(s), degree + 1)``)."""
    s = np.atleast_1d(np.asarray(s, dtype=float))[:, None]
    k = np.arange(degree + 1)
    return binomials(degree) * s**k * (1.0 - s) ** (degree - k)


def _de_casteljau_split(q: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray]:
    """Control points of the two halves of the normalised curve ``q`` split at parameter ``s``."""
    m = q.shape[0] - 1
    left = np.empty_like(q)
    right = np.empty_like(q)
    work = q.copy()
    left[0] = work[0]
    right[m] = work[m]
    for r in range(1, m + 1):
        work = (1.0 - s) * work[:-1] + s * work[1:]
        left[r] = work[0]
        right[m - r] = work[-1]
    return left, right


#: Scalar evaluation inside the interval uses the Taylor form about its middle up to this degree (one
#: multiply-add per coefficient, Horner's scheme, against a power and a binomial weight per control point;
#: the coefficients' rounding grows with the degree, ~1e-13 of the control points' scale at degree 10, so
#: higher degrees keep the Bernstein form).  The end points stay exact.
TAYLOR_MAX_DEGREE = 16


def _taylor_coefficients(p: np.ndarray) -> np.ndarray:
    """``T`` with ``p(s) = sum_j T_j (s - 1/2)^j`` for the normalised curve with control points ``p``:
    ``T_j = p^(j)(1/2) / j! = C(m, j) sum_k B_k^(m-j)(1/2) (Delta^j P)_k`` (the derivative rule)."""
    m = p.shape[0] - 1
    rows = []
    d, scale = p, 1.0
    for j in range(m + 1):
        rows.append(scale * (bernstein_basis(m - j, 0.5) @ d)[0])
        scale *= (m - j) / (j + 1)
        d = np.diff(d, axis=0)
    return np.array(rows)


@kernel(inline=True)
def bezier_into(
    p: np.ndarray, taylor: np.ndarray, comb_k: np.ndarray, k: np.ndarray, mk: np.ndarray, t0: float,
    inv_dt: float, t: float, out: np.ndarray,
) -> None:  # fmt: skip
    """``out = p(t)`` for the curve with control points ``p`` over ``[t0, t0 + 1 / inv_dt]``: the end points
    exactly, the Taylor form about the middle with coefficients ``taylor`` by Horner's scheme (when it
    has rows), else the Bernstein form (``comb_k`` = C(m, k), ``k`` = 0..m, ``mk`` = m - k, as floats)."""
    s = (t - t0) * inv_dt
    d = p.shape[1]
    if s == 0.0 or s == 1.0:  # the end points exactly, as the Bernstein form gives them
        row = 0 if s == 0.0 else p.shape[0] - 1
        for c in range(d):
            out[c] = p[row, c]
        return
    if taylor.shape[0] > 0:  # Horner's scheme in x = s - 1/2
        x = s - 0.5
        top = taylor.shape[0] - 1
        for c in range(d):
            acc = taylor[top, c]
            for j in range(top - 1, -1, -1):
                acc = acc * x + taylor[j, c]
            out[c] = acc
        return
    out[:d] = 0.0
    for j in range(p.shape[0]):
        w = comb_k[j] * s ** k[j] * (1.0 - s) ** mk[j]
        for c in range(d):
            out[c] += w * p[j, c]


class Bezier:
    """A Bezier curve ``p: [t0, t1] -> R^d`` (see the module docstring for the formulas).

    Immutable: the control points are stored as a read-only ``(m + 1, d)`` array.  Evaluation outside
    ``[t0, t1]`` extrapolates the polynomial; the bounds hold on ``[t0, t1]`` only.
    """

    __slots__ = ("_p", "t0", "t1", "_inv_dt", "_comb", "_k", "_mk", "_taylor")

    def __init__(self, control_points: np.ndarray, t0: float = 0.0, t1: float = 1.0) -> None:
        p = np.array(control_points, dtype=float)
        if p.ndim == 1:
            p = p[:, None]
        if p.ndim != 2 or p.shape[0] < 1 or p.shape[1] < 1:
            raise ValueError(f"control points must be an (m+1, d) array, got shape {p.shape}")
        if not np.all(np.isfinite(p)):
            raise ValueError("control points must be finite")
        if not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0):
            raise ValueError(f"need finite t0 < t1, got [{t0}, {t1}]")
        p.flags.writeable = False
        self._p = p
        self.t0 = float(t0)
        self.t1 = float(t1)
        self._inv_dt = 1.0 / (self.t1 - self.t0)
        m = p.shape[0] - 1
        self._k = np.arange(m + 1, dtype=float)
        self._mk = m - self._k
        self._comb = binomials(m)
        self._taylor: np.ndarray | None = None

    # -- basic properties --------------------------------------------------------------------------
    @property
    def control_points(self) -> np.ndarray:
        return self._p

    @property
    def degree(self) -> int:
        return self._p.shape[0] - 1

    @property
    def dim(self) -> int:
        return self._p.shape[1]

    @property
    def duration(self) -> float:
        return self.t1 - self.t0

    def __repr__(self) -> str:
        return f"Bezier(degree={self.degree}, dim={self.dim}, t=[{self.t0}, {self.t1}])"

    # -- evaluation --------------------------------------------------------------------------------
    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        """``p(t)``: shape ``(d,)`` for a scalar ``t``, ``(len(t), d)`` for a vector of times."""
        if isinstance(t, float | int) or np.ndim(t) == 0:
            out = np.empty(self._p.shape[1])
            bezier_into(*self.kernel_arrays(), float(t), out)
            return out
        s = (np.asarray(t, dtype=float) - self.t0) * self._inv_dt
        return bernstein_basis(self.degree, s) @ self._p

    def kernel_arrays(
        self,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, float]:
        """The arguments of :func:`bezier_into` before ``t`` (the scalar evaluation)."""
        if self._taylor is None:
            low = self._mk.shape[0] <= TAYLOR_MAX_DEGREE + 1
            self._taylor = _taylor_coefficients(self._p) if low else np.zeros((0, self._p.shape[1]))
        return self._p, self._taylor, self._comb, self._k, self._mk, self.t0, self._inv_dt

    def basis(self, t: float | np.ndarray) -> np.ndarray:
        """The Bernstein basis matrix at times ``t``, so that ``self(t) == self.basis(t) @ P``."""
        return bernstein_basis(self.degree, (np.asarray(t, dtype=float) - self.t0) * self._inv_dt)

    # -- constructions -----------------------------------------------------------------------------
    def derivative(self, k: int = 1) -> Bezier:
        """The ``k``-th time derivative as a Bezier curve over the same interval."""
        if k < 0:
            raise ValueError(f"derivative order must be >= 0, got {k}")
        p = self._p
        for _ in range(k):
            m = p.shape[0] - 1
            p = np.zeros_like(p) if m == 0 else m * np.diff(p, axis=0) * self._inv_dt
        return Bezier(p, self.t0, self.t1)

    def elevate(self, r: int = 1) -> Bezier:
        """The same curve with its degree raised by ``r``."""
        if r < 0:
            raise ValueError(f"cannot elevate by {r}")
        p = self._p
        for _ in range(r):
            n = p.shape[0]  # new degree = n
            a = (np.arange(1, n) / n)[:, None]
            q = np.empty((n + 1, p.shape[1]))
            q[0] = p[0]
            q[n] = p[-1]
            q[1:n] = a * p[:-1] + (1.0 - a) * p[1:]
            p = q
        return Bezier(p, self.t0, self.t1)

    def elevate_to(self, degree: int) -> Bezier:
        if degree < self.degree:
            raise ValueError(f"cannot elevate degree {self.degree} to {degree}")
        return self.elevate(degree - self.degree)

    def split(self, t: float) -> tuple[Bezier, Bezier]:
        """De Casteljau subdivision at ``t`` (strictly inside): the pieces on ``[t0, t]`` and ``[t, t1]``."""
        if not self.t0 < t < self.t1:
            raise ValueError(f"split time {t} is not inside ({self.t0}, {self.t1})")
        left, right = _de_casteljau_split(self._p, (t - self.t0) * self._inv_dt)
        return Bezier(left, self.t0, t), Bezier(right, t, self.t1)

    def segment(self, ta: float, tb: float) -> Bezier:
        """The same polynomial restricted to ``[ta, tb]`` inside ``[t0, t1]``, as a Bezier curve."""
        if not self.t0 <= ta < tb <= self.t1:
            raise ValueError(f"[{ta}, {tb}] is not a sub-interval of [{self.t0}, {self.t1}]")
        curve = self
        if ta > curve.t0:
            curve = curve.split(ta)[1]
        if tb < curve.t1:
            curve = curve.split(tb)[0]
        return curve

    def _matched(self, other: Bezier) -> tuple[np.ndarray, np.ndarray]:
        if (self.t0, self.t1) != (other.t0, other.t1):
            raise ValueError(
                f"curves have different intervals [{self.t0}, {self.t1}] and [{other.t0}, {other.t1}]"
            )
        if self.dim != other.dim:
            raise ValueError(f"curves have different dimensions {self.dim} and {other.dim}")
        m = max(self.degree, other.degree)
        return self.elevate_to(m)._p, other.elevate_to(m)._p

    def __sub__(self, other: Bezier) -> Bezier:
        a, b = self._matched(other)
        return Bezier(a - b, self.t0, self.t1)

    def __add__(self, other: Bezier) -> Bezier:
        a, b = self._matched(other)
        return Bezier(a + b, self.t0, self.t1)

    # -- convex-hull bounds ------------------------------------------------------------------------
    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned box ``(lo, hi)`` holding the curve on ``[t0, t1]`` (box of the control points)."""
        return self._p.min(axis=0), self._p.max(axis=0)

    def norm_bound(self) -> float:
        """An upper bound of ``|p(t)|`` on ``[t0, t1]``: ``max_k |P_k|``."""
        return float(np.sqrt((self._p**2).sum(axis=1).max()))

    def speed_bound(self) -> float:
        """Convex-hull upper bound of ``|p'(t)|`` on ``[t0, t1]``."""
        return self.derivative(1).norm_bound()

    def accel_bound(self) -> float:
        """Convex-hull upper bound of ``|p''(t)|`` on ``[t0, t1]``."""
        return self.derivative(2).norm_bound()


def stacked_derivatives(curve: Bezier, order: int) -> Bezier:
    """One curve whose value is ``[p(t), p'(t), ..., p^(order)(t)]`` concatenated (dimension
    ``d (order + 1)``): the k-th derivative, of degree max(m - k, 0), is elevated back to degree m, so that a
    single evaluation gives them all (the agent's hot path needs p and its derivatives at one gamma)."""
    parts = [curve.derivative(k).elevate_to(curve.degree) for k in range(order + 1)]
    return Bezier(np.hstack([c.control_points for c in parts]), curve.t0, curve.t1)


class Bound(NamedTuple):
    """A certified enclosure ``lower <= extremum <= upper``; ``t_at`` is where ``upper`` (or ``lower``
    for a maximum) is attained by the curve."""

    lower: float
    upper: float
    t_at: float


def _min_norm_lower(q: np.ndarray) -> float:
    """A lower bound of ``|p|`` over a piece with control points ``q`` (hull distance bounds)."""
    lo = q.min(axis=0)
    hi = q.max(axis=0)
    box = float(np.sqrt((np.maximum(np.maximum(lo, -hi), 0.0) ** 2).sum()))
    c = q.mean(axis=0)
    nc = float(np.sqrt(c @ c))
    if nc > 0.0:
        return max(box, float((q @ (c / nc)).min()))
    return box


def certified_min_norm(curve: Bezier, tol: float = 1e-3, max_pieces: int = 200_000) -> Bound:
    """Enclose ``min_t |p(t)|`` over ``[t0, t1]`` within ``tol`` by branch and bound on hull bounds."""
    if tol <= 0.0:
        raise ValueError(f"tol must be > 0, got {tol}")
    q0 = curve.control_points
    n0, n1 = float(np.linalg.norm(q0[0])), float(np.linalg.norm(q0[-1]))
    best_u, best_s = (n0, 0.0) if n0 <= n1 else (n1, 1.0)
    counter = itertools.count()
    heap = [(_min_norm_lower(q0), next(counter), 0.0, 1.0, q0)]
    discarded = np.inf
    pieces = 0
    while heap and heap[0][0] < best_u - tol and pieces < max_pieces:
        _, _, sa, sb, q = heapq.heappop(heap)
        pieces += 1
        sm = 0.5 * (sa + sb)
        left, right = _de_casteljau_split(q, 0.5)
        nm = float(np.linalg.norm(left[-1]))
        if nm < best_u:
            best_u, best_s = nm, sm
        for child, ca, cb in ((left, sa, sm), (right, sm, sb)):
            lb = _min_norm_lower(child)
            if lb < best_u - tol:
                heapq.heappush(heap, (lb, next(counter), ca, cb, child))
            else:
                discarded = min(discarded, lb)
    lower = min(best_u, discarded, heap[0][0] if heap else np.inf)
    return Bound(lower, best_u, curve.t0 + best_s * curve.duration)


def certified_max_norm(curve: Bezier, tol: float = 1e-3, max_pieces: int = 200_000) -> Bound:
    """Enclose ``max_t |p(t)|`` over ``[t0, t1]`` within ``tol``; ``t_at`` attains ``lower``."""
    if tol <= 0.0:
        raise ValueError(f"tol must be > 0, got {tol}")

    def upper_of(q: np.ndarray) -> float:
        return float(np.sqrt((q**2).sum(axis=1).max()))

    q0 = curve.control_points
    n0, n1 = float(np.linalg.norm(q0[0])), float(np.linalg.norm(q0[-1]))
    best_l, best_s = (n0, 0.0) if n0 >= n1 else (n1, 1.0)
    counter = itertools.count()
    heap = [(-upper_of(q0), next(counter), 0.0, 1.0, q0)]
    discarded = -np.inf
    pieces = 0
    while heap and -heap[0][0] > best_l + tol and pieces < max_pieces:
        _, _, sa, sb, q = heapq.heappop(heap)
        pieces += 1
        sm = 0.5 * (sa + sb)
        left, right = _de_casteljau_split(q, 0.5)
        nm = float(np.linalg.norm(left[-1]))
        if nm > best_l:
            best_l, best_s = nm, sm
        for child, ca, cb in ((left, sa, sm), (right, sm, sb)):
            ub = upper_of(child)
            if ub > best_l + tol:
                heapq.heappush(heap, (-ub, next(counter), ca, cb, child))
            else:
                discarded = max(discarded, ub)
    upper = max(best_l, discarded, -heap[0][0] if heap else -np.inf)
    return Bound(best_l, upper, curve.t0 + best_s * curve.duration)


def certified_min_distance(a: Bezier, b: Bezier, tol: float = 1e-3) -> Bound:
    """Enclose ``min_t |a(t) - b(t)|`` over their common interval (the difference is a Bezier curve)."""
    return certified_min_norm(a - b, tol)
