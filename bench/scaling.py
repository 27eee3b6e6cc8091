"""How the cost grows with the number of vehicles: N in process, and the largest N the multi-process
fleet holds at speedup 1 with its loop deadlines met.

    .venv/bin/python bench/scaling.py [--n 5,10,20,50] [--process-n 5,8,10,12] [--quick] [--baseline REF]

Scenarios come from ``etc-plan generate --n N`` (planned, separated trajectories, a switching digraph
that meets Assumption 3), written to a temporary folder.  In process: SITL vehicle cores from the run-up,
wall time, real-time factor and vehicle-seconds per wall second; the growth exponent is the slope of
log(wall) against log(N).  Processes: each N in turn at speedup 1 until the agents' tick gaps exceed 2
periods (40 ms mission) at p99 or the run fails; with the share of gaps over 2 periods and the lowest
vehicle clock ratio any agent measured (the SITL's simulated time against the mission clock).
``--quick``: N = 5, 10, 20 in process, 5 and 8 as processes.  ``--baseline REF``: the in-process figures
of git revision REF too, measured in turns with the working tree (``bench/baseline.py``, ``--rounds``
turns, the best of each side kept), side by side with the ratio; real-time factors by CPU time (the
figure a loaded machine disturbs least) beside the wall-time ones.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.baseline import Trees, side_by_side  # noqa: E402
from bench.common import by_role, fly_processes, machine_note, table, tick_gaps  # noqa: E402
from bench.speed import AGENT_PERIOD_S, gap_stats, inprocess  # noqa: E402


def generated(n: int, folder: Path) -> Path:
    path = folder / f"gen_{n}uav.toml"
    if not path.exists():
        cmd = [sys.executable, "-m", "etc_agent.planning.cli", "generate", "--n", str(n), "--out", str(path)]
        subprocess.run(cmd, check=True, capture_output=True, text=True)
    return path


def ints(text: str) -> list[int]:
    return [int(x) for x in text.split(",") if x]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", default="5,10,20,50", help="fleet sizes flown in process")
    ap.add_argument("--process-n", default="5,8,10,12", help="fleet sizes tried as processes, in order")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument(
        "--baseline", metavar="REF", help="in-process figures of git revision REF too (e.g. main)"
    )
    ap.add_argument("--skip-processes", action="store_true")
    ap.add_argument(
        "--rounds", type=int, default=2, help="turns of baseline and tree per N in process (best kept)"
    )
    args = ap.parse_args()
    n_in = [5, 10, 20] if args.quick else ints(args.n)
    n_proc = [] if args.skip_processes else ([5, 8] if args.quick else ints(args.process_n))
    rows, walls = [], []
    with tempfile.TemporaryDirectory(prefix="bench_scaling_") as tmp, Trees(args.baseline) as trees:
        folder = Path(tmp)
        for n in n_in:
            b, a = inprocess(trees, generated(n, folder), "sitl", args.rounds, repeat=1)
            walls.append(a["wall_s"])
            rows.append(
                [
                    n,
                    f"{a['wall_s']:.2f}",
                    *side_by_side(b and b["rtf"], a["rtf"], "{:.2f}x"),
                    *side_by_side(b and b["cpu_rtf"], a["cpu_rtf"], "{:.2f}x"),
                    f"{n * a['cpu_rtf']:.0f}",
                    f"{1e6 / (n * a['cpu_rtf']):.0f}",
                    None
                    if a["spread_ms"] is None
                    else f"{a['spread_ms']:.1f}"
                    + ("" if b is None or b["spread_ms"] is None else f" ({b['spread_ms']:.1f})"),
                ]
            )
            print(f"  in process N = {n}: {a['wall_s']:.1f} s", file=sys.stderr, flush=True)
        print("\nin process, SITL vehicle cores, ETC, generated scenarios (t_f 21.1 s, run-up included)\n")
        print(
            table(
                (
                    "N",
                    "wall s",
                    f"wall RTF before ({args.baseline or '-'})",
                    "wall RTF",
                    "ratio",
                    "CPU RTF before",
                    "CPU RTF",
                    "ratio",
                    "vehicle-s per CPU s",
                    "us CPU per vehicle per mission s",
                    "arrival spread ms (before)",
                ),
                rows,
            )
        )
        if len(n_in) >= 2:
            slope = np.polyfit(np.log(n_in), np.log(walls), 1)[0]
            print(f"\nwall time grows as N^{slope:.2f}")
        if not n_proc:
            print(machine_note())
            return 0
        prow, held = [], None
        for n in n_proc:
            path = generated(n, folder)
            summary, usage = fly_processes(path, 1.0, folder / f"run_{n}")
            p50, p99, mx = gap_stats(folder / f"run_{n}")
            gaps = np.concatenate([g for g in tick_gaps(folder / f"run_{n}").values() if g.size] or [[0.0]])
            late = 100.0 * float(np.mean(gaps > 2 * AGENT_PERIOD_S))
            ratios = [r for r in summary.get("vehicle_clock_ratio_min") or [] if r is not None]
            fails = summary.get("failures") or []
            ok = not fails and p99 <= 2e3 * AGENT_PERIOD_S
            roles = by_role(usage)
            prow.append(
                [
                    n,
                    2 * n + 1,
                    f"{p50:.1f}",
                    f"{p99:.1f}",
                    f"{mx:.1f}",
                    f"{late:.2f}",
                    f"{min(ratios):.3f}" if ratios else "-",
                    " ".join(f"{r} {c:.1f}%" for r, (c, _, _) in sorted(roles.items())),
                    "yes" if ok else ("failed: " + "; ".join(fails)[:80] if fails else "no"),
                ]
            )
            print(f"  processes N = {n}: p99 tick gap {p99:.1f} ms, ok {ok}", file=sys.stderr, flush=True)
            if not ok:
                break
            held = n
        print("\nmulti-process fleet at speedup 1 (agent loop 50 Hz: period 20 ms)\n")
        print(
            table(
                (
                    "N",
                    "processes",
                    "tick gap p50 ms",
                    "p99 ms",
                    "max ms",
                    "gaps > 2 periods %",
                    "vehicle clock ratio (lowest)",
                    "CPU % per process (mean)",
                    "deadlines met",
                ),
                prow,
            )
        )
        print(f"\nlargest N held at speedup 1 with deadlines met: {held if held is not None else 'none'}")
    print(machine_note())
    return 0


if __name__ == "__main__":
    sys.exit(main())
