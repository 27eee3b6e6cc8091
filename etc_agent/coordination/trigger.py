"""When an agent samples and transmits its coordination state.

* :class:`EventTrigger` (the paper): sample when ``|e_j(t)| > h(t) = c1 + c2 exp(-lambda_h t)`` with
  ``e_j = ghat_j - gamma_j`` (paper, event-triggering function delta_j).  The paper writes the decay rate
  of h as ``a``; here it is ``lambda_h``, its own parameter.
* :class:`PeriodicTrigger` (the continuous-communication baseline): sample at every ``k / rate_hz``.

Both go through the same coordinator: a trigger says whether a sample is due given the estimation error
(``fires``), and which instants the integrator must land on (``next_forced``).  Both rules are kernels
(:func:`trigger_fires`, :func:`trigger_next_forced`, ``network.jit``) on the trigger's :meth:`params`,
which the compiled coordination step calls too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from network.jit import kernel
from network.scenario import Threshold

#: ``params()``: kind (EVENT or PERIODIC), c1, c2, lambda_h, rate_hz.
EVENT, PERIODIC = 0.0, 1.0


@kernel
def threshold(c1: float, c2: float, lambda_h: float, t: float) -> float:
    """h(t) = c1 + c2 exp(-lambda_h t)."""
    return c1 + c2 * math.exp(-lambda_h * t) if c2 else c1


@kernel
def trigger_fires(params: np.ndarray, e: float, t: float) -> bool:
    """The event rule ``|e| > h(t)``; never for the periodic baseline."""
    if params[0] != EVENT:
        return False
    return abs(e) > threshold(params[1], params[2], params[3], t)


@kernel
def trigger_next_forced(params: np.ndarray, t: float) -> float:
    """The first sampling instant ``k / rate_hz`` strictly after t (periodic); ``inf`` for events."""
    if params[0] != PERIODIC:
        return math.inf
    rate = params[4]
    return (math.floor(t * rate + 1e-9) + 1) / rate


@dataclass(frozen=True)
class EventTrigger:
    """``|e_j(t)| > h(t) = c1 + c2 exp(-lambda_h t)``; no defaults here: the paper's values are
    :class:`network.scenario.Threshold`'s (use :meth:`of`)."""

    c1: float
    c2: float
    lambda_h: float

    @staticmethod
    def of(threshold: Threshold) -> EventTrigger:
        """The trigger of a scenario's ``[coordination.threshold]``."""
        return EventTrigger(threshold.c1, threshold.c2, threshold.lambda_h)

    def h(self, t: float) -> float:
        """Threshold h(t) = c1 + c2 exp(-lambda_h t)."""
        return float(threshold(float(self.c1), float(self.c2), float(self.lambda_h), float(t)))

    def params(self) -> np.ndarray:
        return np.array([EVENT, self.c1, self.c2, self.lambda_h, 0.0])

    def fires(self, e: float, t: float) -> bool:
        return bool(trigger_fires(self.params(), float(e), float(t)))

    def next_forced(self, t: float) -> float:
        return math.inf

    @property
    def event_driven(self) -> bool:
        return True


@dataclass(frozen=True)
class PeriodicTrigger:
    rate_hz: float

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise ValueError(f"periodic rate must be > 0 Hz, got {self.rate_hz}")

    def params(self) -> np.ndarray:
        return np.array([PERIODIC, 0.0, 0.0, 0.0, self.rate_hz])

    def fires(self, e: float, t: float) -> bool:
        return False

    def next_forced(self, t: float) -> float:
        """The first sampling instant k / rate_hz strictly after t."""
        return float(trigger_next_forced(self.params(), float(t)))

    @property
    def event_driven(self) -> bool:
        return False


Trigger = EventTrigger | PeriodicTrigger


def parse_comm(spec: str, threshold: Threshold) -> Trigger:
    """``etc`` (default: the event trigger of ``threshold``, the scenario's) or ``periodic:HZ``; raises
    ValueError with the rule."""
    if spec == "etc":
        return EventTrigger.of(threshold)
    if spec.startswith("periodic:"):
        try:
            hz = float(spec.split(":", 1)[1])
        except ValueError:
            hz = math.nan
        if math.isfinite(hz) and hz > 0:
            return PeriodicTrigger(hz)
    raise ValueError(f"--comm {spec!r}: expected 'etc' or 'periodic:HZ' with HZ > 0, e.g. periodic:100")
