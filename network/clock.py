"""The one mission clock every process shares.

Mission time is ``t = speedup * (wall - epoch)`` (docs/DESIGN.md): the fleet announces ``epoch``
(wall-clock seconds, ``time.time()``) and ``speedup`` at the start, and every agent, vehicle and the gate
reads its time from that.  A ``VirtualClock`` stands in for it in the in-process mode.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field


@dataclass(frozen=True)
class MissionClock:
    """Wall-clock-driven mission time ``t = speedup * (wall - epoch)``."""

    epoch: float
    speedup: float = 1.0

    def __post_init__(self) -> None:
        if not self.speedup > 0.0:
            raise ValueError(f"speedup must be > 0, got {self.speedup!r}")

    def now(self) -> float:
        """Mission time now (negative before the epoch)."""
        return self.speedup * (time.time() - self.epoch)

    def wall_of(self, t_mission: float) -> float:
        """Wall-clock instant (``time.time()`` scale) at which mission time reaches ``t_mission``."""
        return self.epoch + t_mission / self.speedup

    def sleep_until(self, t_mission: float) -> None:
        """Sleep until mission time ``t_mission`` (returns at once if it has passed)."""
        delay = self.wall_of(t_mission) - time.time()
        if delay > 0.0:
            time.sleep(delay)


@dataclass
class VirtualClock:
    """A clock that only moves when told to: the in-process mode's mission clock."""

    t: float = 0.0
    speedup: float = field(default=float("inf"))

    def now(self) -> float:
        return self.t

    def advance_to(self, t: float) -> None:
        if t < self.t:
            raise ValueError(f"virtual clock cannot go back from {self.t} to {t}")
        self.t = t
