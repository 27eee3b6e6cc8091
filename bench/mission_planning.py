"""Planning time of ``etc-plan mission`` for N vehicles on one core: the cooperative plan at a given t_f,
the search for the shortest certified t_f, and routes with a waypoint each.

    .venv/bin/python bench/mission_planning.py [--n 10] [--repeats 1]

The process pins itself to one core (``os.sched_setaffinity``) and the planner runs BLAS on one thread.
The missions: N vehicles start on a line 15 m apart at 20-30 m, fly 150 m north and arrive on a line
with each neighbouring pair exchanging places (every pair's paths cross; "swap"), or straight on,
"lanes"; "waypoints" gives each lane vehicle a waypoint 8 m east at mid-route.  Prints one row per
mission: the t_f, the plans tried, the certified minimum separation and maximum speed, and the wall time
(best of ``--repeats``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import machine_note, table  # noqa: E402
from etc_agent.planning.mission import MissionRequest, Route, plan_mission  # noqa: E402


def routes(n: int, kind: str) -> tuple[Route, ...]:
    """The bench's missions (module docstring)."""
    x = 15.0 * np.arange(n)
    start = np.stack([x, np.zeros(n), 20.0 + 5.0 * (np.arange(n) % 3)], axis=1)
    target = np.arange(n) ^ 1 if kind == "swap" else np.arange(n)
    target = np.where(target < n, target, np.arange(n))  # an odd n: the last one flies straight on
    goal = np.stack([15.0 * target, np.full(n, 150.0), 25.0 + 5.0 * (np.arange(n) % 2)], axis=1)
    if kind == "waypoints":
        mid = np.stack([x + 8.0, np.full(n, 75.0), np.full(n, 25.0)], axis=1)
        return tuple(Route(np.array([s, w, g])) for s, w, g in zip(start, mid, goal, strict=True))
    return tuple(Route(np.array([s, g])) for s, g in zip(start, goal, strict=True))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=10)
    p.add_argument("--repeats", type=int, default=1)
    args = p.parse_args()
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    cases = [
        ("lanes, t_f = 25 s", "lanes", 25.0),
        ("swap, t_f = 25 s", "swap", 25.0),
        ("waypoints, t_f = 25 s", "waypoints", 25.0),
        ("lanes, shortest t_f", "lanes", None),
        ("swap, shortest t_f", "swap", None),
    ]
    rows = []
    total = 0.0
    for label, kind, t_f in cases:
        best = None
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            mp = plan_mission(MissionRequest(routes(args.n, kind), t_f=t_f))
            wall = time.perf_counter() - t0
            best = wall if best is None else min(best, wall)
        total += best
        v = mp.plan.verification
        rows.append(
            [
                label,
                f"{mp.t_f:g}",
                len(mp.tries),
                f"{v.min_separation.lower:.2f}",
                f"{v.max_speed.upper:.2f}",
                f"{best:.1f}",
            ]
        )
    print(f"N = {args.n} vehicles, one core {machine_note()}")
    print(table(["mission", "t_f s", "plans tried", "min sep m", "max speed m/s", "wall s"], rows))
    print(f"all {len(cases)} missions: {total:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
