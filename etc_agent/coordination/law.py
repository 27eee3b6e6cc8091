"""The time-coordination law of the paper.

    alpha_i   = pd'(gamma_i) . e_PF,i / (|pd'(gamma_i)| + eta)                             (eq. alpha)
    gamma_i'' = -b (gamma_i' - gd'_i) - a sum_{j in N_i(t)} (gamma_i - ghat_j) + alpha_i     (eq. dyn1)

``gd'_i`` is the desired pace (the paper's gd'(t), or its regulated version, see ``estimator``).  Both
are kernels (``network.jit``) on floats, which the compiled coordination step (``flow.py``) calls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from network.jit import kernel


@dataclass(frozen=True)
class Gains:
    """``a``, ``b`` of eq. dyn1 and ``eta`` of eq. alpha; no defaults here: the paper's values are
    :class:`network.scenario.CoordinationSpec`'s."""

    a: float
    b: float
    eta: float


@kernel
def alpha(dx: float, dy: float, dz: float, ex: float, ey: float, ez: float, eta: float) -> float:
    """Path-following coupling (eq. alpha) of ``pd' = (dx, dy, dz)`` and ``e_PF = (ex, ey, ez)``: positive
    when the vehicle is ahead of its desired point."""
    dot = dx * ex + dy * ey + dz * ez
    norm = math.sqrt(dx**2 + dy**2 + dz**2)
    return dot / (norm + eta)


@kernel
def gamma_ddot(gamma_dot: float, pace_i: float, coupling: float, alpha_i: float, a: float, b: float) -> float:
    """Right-hand side of eq. dyn1 given ``coupling = sum_{j in N_i} (gamma_i - ghat_j)``."""
    return -b * (gamma_dot - pace_i) - a * coupling + alpha_i
