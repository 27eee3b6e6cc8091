"""The estimator of a peer's coordination state (paper, eq. estimator), in closed form.

From j's latest sample ``(t_k, g_k, g'_k)`` every receiver of j, and j itself, propagate

    ghat''(t) = -b (ghat'(t) - gd'_j(t)),            t >= t_k,  ghat(t_k) = g_k, ghat'(t_k) = g'_k

where the desired pace ``gd'(t)`` is piecewise constant (:class:`Pace`).  With arrival regulation
(an extension beyond the paper, see docs/design.md) the desired pace of an agent responds to its schedule lag,
``gd'_j = gd'(t) + k (gamma_ref(t) - gamma_j)`` with ``gamma_ref(t) = gamma0 + int_0^t gd'``, and the
estimator integrates exactly that same dynamics with ``ghat`` in place of ``gamma_j``, so sender and
receivers still agree.  In the variables ``z = ghat - gamma_ref`` and ``w = ghat' - gd'`` both cases are
the linear system

    [z, w]' = M [z, w],     M = [[0, 1], [-b k, -b]]

on each piece of constant pace (``w`` jumps by ``gd'_old - gd'_new`` at a pace change, ``z`` is continuous),
so ``[z, w](t) = exp(M s) [z, w](t_k)`` exactly.  For ``k = 0`` this is the paper's closed form
``ghat' = c + (g'_k - c) e^{-bs}``, ``ghat = g_k + c s + (g'_k - c)(1 - e^{-bs})/b``.

The same function with the same inputs gives the same floats at the sender and at every receiver: the
propagation is one compiled kernel (:func:`propagate`, ``network.jit``) that the methods here and the
coordination step's kernel call alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from network.jit import kernel
from network.packet import Sample


@kernel
def pace_piece(starts: np.ndarray, t: float) -> int:
    """The piece of the pace holding at ``t``."""
    if starts.shape[0] == 1:
        return 0
    return max(0, np.searchsorted(starts, t, side="right") - 1)


@kernel
def pace_reference(starts: np.ndarray, values: np.ndarray, refs: np.ndarray, t: float) -> float:
    """gamma_ref(t) (``refs``: gamma_ref at each piece start)."""
    k = pace_piece(starts, t)
    return refs[k] + values[k] * (t - starts[k])


@kernel
def desired_pace(
    k_reg: float, starts: np.ndarray, values: np.ndarray, refs: np.ndarray, t: float, gamma: float
) -> float:
    """gd'_i(t) = gd'(t) + k (gamma_ref(t) - gamma_i): the paper's gd' when k = 0."""
    if k_reg == 0.0:
        return values[pace_piece(starts, t)]
    return values[pace_piece(starts, t)] + k_reg * (pace_reference(starts, values, refs, t) - gamma)


@dataclass(frozen=True)
class Pace:
    """Piecewise-constant desired pace ``gd'(t)``: ``value_k`` from ``start_k`` on (``start_0 = 0``)."""

    starts: tuple[float, ...] = (0.0,)
    values: tuple[float, ...] = (1.0,)
    gamma0: float = 0.0

    @staticmethod
    def of(pieces: tuple[tuple[float, float], ...], gamma0: float = 0.0) -> Pace:
        return Pace(tuple(p[0] for p in pieces), tuple(p[1] for p in pieces), gamma0)

    def __post_init__(self) -> None:
        if not self.starts or self.starts[0] != 0.0 or len(self.starts) != len(self.values):
            raise ValueError("pace pieces must start at t = 0, one value per start")
        # Reference schedule at each piece start: gamma_ref(start_k).
        refs = [self.gamma0]
        for k in range(1, len(self.starts)):
            refs.append(refs[-1] + self.values[k - 1] * (self.starts[k] - self.starts[k - 1]))
        object.__setattr__(self, "_refs", tuple(refs))
        #: starts, values, refs as the kernels read them
        arrays = tuple(np.array(x, dtype=float) for x in (self.starts, self.values, refs))
        object.__setattr__(self, "arrays", arrays)

    def piece(self, t: float) -> int:
        return int(pace_piece(self.arrays[0], float(t)))  # type: ignore[attr-defined]

    def value(self, t: float) -> float:
        """gd'(t)."""
        return self.values[self.piece(t)]

    def reference(self, t: float) -> float:
        """gamma_ref(t) = gamma0 + int_0^t gd'(s) ds: where gamma would be if all went to plan."""
        return float(pace_reference(*self.arrays, float(t)))  # type: ignore[attr-defined]

    def breaks_between(self, t0: float, t1: float) -> list[float]:
        """Pace changes in the open interval (t0, t1)."""
        return [s for s in self.starts[1:] if t0 < s < t1]


@kernel
def _expm2(b: float, k: float, s: float) -> tuple[float, float, float, float]:
    """exp(M s) for M = [[0, 1], [-b k, -b]], as (m00, m01, m10, m11), stable for large s."""
    if k == 0.0:
        e = math.exp(-b * s)
        return 1.0, (1.0 - e) / b, 0.0, e
    disc = 0.25 * b * b - b * k
    half = -0.5 * b
    if disc > 1e-12:
        q = math.sqrt(disc)
        r1, r2 = half + q, half - q
        e1, e2 = math.exp(r1 * s), math.exp(r2 * s)
        d = r1 - r2
        # exp(Ms) = (e1 (M - r2 I) - e2 (M - r1 I)) / (r1 - r2)
        return (
            (e1 * -r2 - e2 * -r1) / d,
            (e1 - e2) / d,
            (-b * k) * (e1 - e2) / d,
            (e1 * (-b - r2) - e2 * (-b - r1)) / d,
        )
    if disc < -1e-12:
        om = math.sqrt(-disc)
        e = math.exp(half * s)
        c, sn = math.cos(om * s), math.sin(om * s) / om
        # exp(Ms) = e^{half s} (cos I + sin/om (M - half I))
        return e * (c - half * sn), e * sn, e * (-b * k) * sn, e * (c + (-b - half) * sn)
    e = math.exp(half * s)
    return e * (1.0 - half * s), e * s, e * (-b * k) * s, e * (1.0 + (-b - half) * s)


@kernel
def propagate(
    b: float, k: float, t_f: float, starts: np.ndarray, values: np.ndarray, refs: np.ndarray, t0: float,
    g0: float, gd0: float, t: float,
) -> tuple[float, float]:  # fmt: skip
    """(ghat(t), ghat'(t)) from the sample ``(t0, g0, gd0)`` (the module docstring's closed form, piece
    by piece across the pace changes in (t0, t), held at ``t_f``); ``t <= t0`` returns the sample."""
    if t <= t0:
        return g0, gd0
    k0 = pace_piece(starts, t0)
    c = values[k0]
    z = g0 - (refs[k0] + c * (t0 - starts[k0]))
    w = gd0 - c
    if k0 + 1 == starts.shape[0] or starts[k0 + 1] >= t:  # one piece: no pace change inside
        if k == 0.0:  # exp(M s) = [[1, (1 - e)/b], [0, e]], e = exp(-b s)
            e = math.exp(-b * (t - t0))
            z, w = z + (1.0 - e) / b * w, e * w
        else:
            m00, m01, m10, m11 = _expm2(b, k, t - t0)
            z, w = m00 * z + m01 * w, m10 * z + m11 * w
        g = z + pace_reference(starts, values, refs, t)
        gd = w + c
    else:
        ta = t0
        for i in range(1, starts.shape[0] + 1):
            if i < starts.shape[0] and not (t0 < starts[i] < t):
                continue
            tb = starts[i] if i < starts.shape[0] else t
            m00, m01, m10, m11 = _expm2(b, k, tb - ta)
            z, w = m00 * z + m01 * w, m10 * z + m11 * w
            if tb < t:  # a pace change: w is relative to the new pace
                c_new = values[pace_piece(starts, tb)]
                w += c - c_new
                c = c_new
            ta = tb
        g = z + pace_reference(starts, values, refs, t)
        gd = w + c
    if g >= t_f:
        return t_f, 0.0
    return g, gd


@dataclass(frozen=True)
class EstimatorModel:
    """The dynamics every agent propagates from a sample: gain ``b``, regulation gain ``k``, the pace,
    and the clamp of virtual time to ``[0, t_f]``."""

    b: float
    pace: Pace
    t_f: float
    k: float = 0.0

    def desired_pace(self, t: float, gamma: float) -> float:
        """gd'_i(t) = gd'(t) + k (gamma_ref(t) - gamma_i): the paper's gd' when k = 0."""
        return float(desired_pace(float(self.k), *self.pace.arrays, float(t), float(gamma)))  # type: ignore[attr-defined]

    def propagate(self, s: Sample, t: float) -> tuple[float, float]:
        """(ghat(t), ghat'(t)) from sample ``s``; ``t >= s.t_k`` (earlier t returns the sample)."""
        return propagate(
            float(self.b), float(self.k), float(self.t_f), *self.pace.arrays,  # type: ignore[attr-defined]
            float(s.t_k), float(s.gamma), float(s.gamma_dot), float(t),
        )  # fmt: skip
