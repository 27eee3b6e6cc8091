"""The run-up before mission time 0, for trajectories that start at cruise speed.

The paper's vehicles follow ``pd`` at full pace from ``t = 0`` (``gamma'(0) = 1``), so a trajectory that
starts with velocity ``v0 = pd'(0) gamma'(0)`` needs the vehicle already moving at ``v0`` when the mission
starts.  From a hover at the *ready point* ``p0 - v0 T / 2`` the vehicle accelerates uniformly along
``v0`` during ``[-T, 0]`` (``T = |v0| / accel``) and passes its initial position ``p0`` (the trajectory's
start plus the scenario's initial offset) at ``t = 0`` with velocity ``v0``:

    s = t + T in [0, T]:   p(t) = ready + v0 s^2 / (2 T),   v(t) = v0 s / T,   a = v0 / T
    t > 0:                 p(t) = p0 + v0 t,                  v = v0,           a = 0

With ``v0 = 0`` there is no run-up: ``T = 0`` and the ready point is ``p0``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class RunUp:
    p0: np.ndarray
    v0: np.ndarray
    accel: float = 2.0

    @cached_property
    def duration(self) -> float:
        speed = float(np.linalg.norm(self.v0))
        return speed / self.accel if speed > 0 else 0.0

    @cached_property
    def ready_point(self) -> np.ndarray:
        point = self.p0 - self.v0 * self.duration / 2.0
        point.flags.writeable = False  # computed once and shared
        return point

    def setpoint(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, acceleration) at mission time ``t``: hover at the ready point before the
        run-up, and on from ``p0`` at ``v0`` after it (``t > 0``, for a setpoint led ahead in time)."""
        T = self.duration
        if T == 0.0:
            return self.p0.copy(), np.zeros(3), np.zeros(3)
        s = max(t + T, 0.0)
        if s >= T:  # past its end (a setpoint led into t > 0): on at v0
            return self.p0 + self.v0 * (s - T), self.v0.copy(), np.zeros(3)
        acc = self.v0 / T if s > 0.0 else np.zeros(3)
        return self.ready_point + self.v0 * s * s / (2 * T), self.v0 * s / T, acc
