"""Real-time factors and per-process cost: one SITL vehicle core, the in-process fleet, the multi-process
fleet; CPU and memory of every process (agent, SITL vehicle, gate) while the mission flies.

    .venv/bin/python bench/speed.py [--speedups 1,4,5] [--scenario FILE] [--skip-processes]
                                    [--baseline REF] [--rounds N]

* one SITL vehicle core of the default flight model (``arducopter``; physics + its position control at
  400 Hz, one process): best of 3 (``bench/sitl_rtf.py``);
* the in-process paper fleet, SITL vehicle cores from the run-up (as ``etc-fleet run --inprocess``), and
  with prescribed-error vehicles (coordination alone): the best of ``--rounds`` runs, real-time factor by
  wall time and by the process's CPU time (the figure a loaded machine disturbs least);
* with ``--baseline REF`` (e.g. ``main``) every figure above is measured on that git revision too, in
  turns with the working tree, each in a fresh process (``bench/baseline.py``), and printed side by
  side with the ratio;
* the multi-process fleet (``etc_agent.fleet.supervisor.run_fleet``) at each ``--speedups`` value: the
mission clock
  runs at the speedup by construction, and the fleet *holds* it when the agents' control-loop tick gaps
  in mission time stay within 2 periods (40 ms at the agent's 50 Hz) at p99 and nothing failed; the wall
  time from the epoch until every process has ended is printed too; and CPU % of one
  core and peak RSS per process role, sampled from /proc/<pid>/stat and status (pids from run.json) over
  mission time [0, t_f].
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.baseline import Trees, side_by_side  # noqa: E402
from bench.common import (  # noqa: E402
    PAPER,
    by_role,
    fly_processes,
    load_doc,
    machine_note,
    scenario_of,
    table,
    tick_gaps,
)

AGENT_PERIOD_S = 0.02  # etc-agent --rate 50 (mission Hz)

#: One SITL vehicle core of ``M`` hovering and on the windy circle: best real-time factors.
SITL_CODE = """
import json
from bench.sitl_rtf import best_rtf, circle, hover
runs = (("hover", hover), ("circle", circle))
print(json.dumps({n: best_rtf(lambda f=f: f(M, 10.0, 400.0), 3) for n, f in runs}))
"""

#: The in-process fleet on scenario ``SC`` with ``VEH`` vehicles: a warm-up (the kernels compile or load),
#: then the best of ``R`` runs by wall and by CPU time, and the run's figures.
INPROCESS_CODE = """
import json, sys, time
from pathlib import Path
sys.path.insert(0, ".")
from bench.common import fly, load_doc, scenario_of
sc = scenario_of(load_doc(Path(SC)), "bench")
fly(sc, "etc", VEH)
best = {"rtf": 0.0, "cpu_rtf": 0.0}
for _ in range(R):
    c = time.process_time()
    r = fly(sc, "etc", VEH)
    c = time.process_time() - c
    s = r.run.summary
    best = {"rtf": max(best["rtf"], r.rtf), "cpu_rtf": max(best["cpu_rtf"], r.mission_s / c),
            "mission_s": r.mission_s, "wall_s": min(best.get("wall_s", 1e9), r.wall_s), "events": s["events"],
            "spread_ms": None if s["arrival_spread_s"] is None else 1e3 * s["arrival_spread_s"]}
print(json.dumps(best))
"""


def inprocess(
    trees: Trees, scenario: Path, vehicles: str, rounds: int, repeat: int = 2
) -> tuple[dict | None, dict]:
    """The in-process figures of ``scenario`` (before, after)."""
    code = f"SC, VEH, R = {str(scenario)!r}, {vehicles!r}, {repeat}\n" + INPROCESS_CODE
    return trees.measure(code, key=lambda d: d["cpu_rtf"], rounds=rounds)


def gap_stats(out: Path) -> tuple[float, float, float]:
    """(p50, p99, max) of every agent's tick gaps, ms of mission time."""
    g = np.concatenate([v for v in tick_gaps(out).values() if v.size] or [np.zeros(1)])
    return 1e3 * np.percentile(g, 50), 1e3 * np.percentile(g, 99), 1e3 * g.max()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", type=Path, default=PAPER)
    ap.add_argument("--speedups", default="1,4,5", help="comma-separated speedups of the process fleet")
    ap.add_argument("--skip-processes", action="store_true")
    ap.add_argument(
        "--baseline", metavar="REF", help="measure git revision REF too, side by side (e.g. main)"
    )
    ap.add_argument("--rounds", type=int, default=2, help="turns of baseline and working tree per figure")
    args = ap.parse_args()
    speedups = [float(x) for x in args.speedups.split(",") if x]
    rows = []
    with Trees(args.baseline) as trees:
        b, a = trees.measure('M = "arducopter"\n' + SITL_CODE, key=lambda d: d["hover"], rounds=args.rounds)
        for name, label in (("hover", "hover"), ("circle", "7 m/s circle, wind")):
            rows.append(
                [f"one SITL vehicle core (arducopter), 400 Hz, {label}",
                 *side_by_side(b and b[name], a[name], "{:.0f}x"), "", ">= 200x"]
            )  # fmt: skip
        sc = scenario_of(load_doc(args.scenario), str(args.scenario))
        for vehicles in ("sitl", "prescribed"):
            b, a = inprocess(trees, args.scenario.resolve(), vehicles, args.rounds)
            for key, what in (("rtf", "wall"), ("cpu_rtf", "CPU")):
                rows.append(
                    [
                        f"in-process fleet, {sc.n} UAVs, {vehicles} vehicles ({what} time)",
                        *side_by_side(b and b[key], a[key]),
                        f"{a['mission_s']:.1f} mission s in {a['wall_s']:.2f} s; events {a['events']}"
                        + ("" if b is None else f" (before {b['events']})"),
                        ">= 50x" if vehicles == "sitl" else "",
                    ]
                )
    usage_rows = []
    if not args.skip_processes:
        for s in speedups:
            with tempfile.TemporaryDirectory(prefix="bench_speed_") as tmp:
                out = Path(tmp) / "run"
                summary, usage = fly_processes(args.scenario, s, out)
                wall = summary.get("mission_wall_s")
                p50, p99, mx = gap_stats(out)
                met = p99 <= 2e3 * AGENT_PERIOD_S and not summary.get("failures")
                fails = summary.get("failures") or []
                rows.append(
                    [
                        f"multi-process fleet, {2 * sc.n + 1} processes, speedup {s:g}",
                        "",
                        f"{s:g}x " + ("held" if met else "NOT held"),
                        "",
                        f"tick gaps p50 {p50:.1f} / p99 {p99:.1f} / max {mx:.1f} ms (mission); "
                        f"epoch to every process ended {wall:.2f} s wall for {sc.t_f + 2.0:.1f} mission s"
                        + (f"; failures: {fails}" if fails else ""),
                        ">= 4x" if s >= 4 else "",
                    ]
                )
                for role, (cpu, rss, n) in sorted(by_role(usage).items()):
                    usage_rows.append([f"{s:g}", role, n, f"{cpu:.1f}", f"{cpu / s:.1f}", f"{rss:.0f}"])
    print(f"\nreal-time factors ({args.scenario.name})\n")
    print(
        table(
            ("what", f"before ({args.baseline or '-'})", "real-time factor", "ratio", "detail", "target"),
            rows,
        )
    )
    if usage_rows:
        print("\nper process, mission t in [0, t_f] (CPU % of one core; RSS = peak resident memory)\n")
        print(
            table(("speedup", "process", "count", "CPU %", "CPU % per unit speedup", "RSS MiB"), usage_rows)
        )
    print(f"\n{machine_note()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
