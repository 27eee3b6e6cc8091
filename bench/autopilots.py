"""The paper mission on the bundled SITL, on real ArduCopter and on real PX4, side by side in one run.

    .venv/bin/python bench/autopilots.py [--speedup 1 4] [--regulation K] [--feedforward pace full]
        [--arducopter-bin PATH] [--px4-dir PATH] [--only bundled arducopter px4]

Each row is one ``etc-fleet run scenarios/paper_5uav.toml --vehicles V --speedup K`` as real processes
(five vehicles, five agents, the gate), with the real autopilots started by the launcher at the
scenario's origin (``--arducopter-bin`` / ``--px4-dir``, default the ``ETC_ARDUCOPTER`` / ``ETC_PX4``
environment variables; a vehicle kind without its autopilot is left out, with the reason).  Figures from
each run's summary.json: events per vehicle, deliveries (and against the 100 Hz baseline's on the same
digraph, counted in process), arrival spread, mean arrival - t_f, max path-following error after 5 s,
min separation, the largest commanded horizontal acceleration, clipped setpoints and the vehicles'
lowest clock ratio.  The arrival spread is split in two: ``gamma``, the spread of ``gamma_i - t`` one
mission second before t_f (the coordination's share: vehicles on ``p_d(gamma_i)`` would arrive that far
apart), and ``airframe``, the spread of what each vehicle's tracking adds to it.  The run folders are
kept under bench/out/autopilots/.  A command that prints
figures, not a test.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import OUT, PAPER, machine_note, table  # noqa: E402
from etc_agent.coordination.setpoint_limits import FEEDFORWARD_MODES  # noqa: E402
from etc_agent.fleet.inprocess import prescribed_vehicles, run_inprocess  # noqa: E402
from etc_agent.fleet.supervisor import FleetOptions, run_fleet  # noqa: E402
from network.scenario import load_scenario  # noqa: E402

HEADERS = (
    "vehicles",
    "K",
    "feed-forward",
    "events",
    "deliveries",
    "/ 100 Hz",
    "spread ms",
    "gamma ms",
    "airframe ms",
    "mean arr - t_f ms",
    "max e_PF m",
    "min sep m",
    "max acc cmd m/s^2",
    "clipped",
    "clock ratio min",
    "failures",
)


def baseline_deliveries() -> int:
    sc = load_scenario(PAPER)
    return int(run_inprocess(sc, prescribed_vehicles(sc), "periodic:100").gate.counters["delivered"])


def _spread(xs: list | None) -> float | None:
    """max - min of a per-vehicle figure (None unless every vehicle has it)."""
    if not xs or any(x is None for x in xs):
        return None
    return max(xs) - min(xs)


def row(kind: str, k: float, ff: str, s: dict, baseline: int) -> list:
    ms = lambda x: None if x is None else 1000.0 * x  # noqa: E731
    ratios = [r for r in s.get("vehicle_clock_ratio_min") or [] if r is not None]
    return [
        kind,
        k,
        ff,
        " ".join(map(str, s.get("events") or [])) or "-",
        s.get("deliveries"),
        None if s.get("deliveries") is None else f"{100.0 * s['deliveries'] / baseline:.2f}%",
        ms(s.get("arrival_spread_s")),
        ms(_spread(s.get("gamma_ahead_before_tf_s"))),
        ms(s.get("arrival_spread_airframe_s")),
        ms(s.get("mean_arrival_minus_tf_s")),
        s.get("max_path_error_m_after_5s"),
        s.get("min_separation_m"),
        s.get("max_commanded_accel_h_ms2"),
        sum(s.get("clipped_setpoints") or []),
        min(ratios) if ratios else None,
        "; ".join(s.get("failures") or [])[:80] or "none",
    ]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--speedup", type=float, nargs="+", default=[4.0])
    ap.add_argument("--regulation", type=float, default=None)
    ap.add_argument("--feedforward", nargs="+", choices=FEEDFORWARD_MODES, default=["pace"])
    ap.add_argument("--arducopter-bin", type=Path, default=os.environ.get("ETC_ARDUCOPTER"))
    ap.add_argument("--px4-dir", type=Path, default=os.environ.get("ETC_PX4"))
    ap.add_argument("--only", nargs="+", choices=("bundled", "arducopter", "px4"), default=None)
    args = ap.parse_args()
    kinds = {"bundled": {}, "arducopter": {}, "px4": {}}
    skipped = []
    if args.arducopter_bin:
        kinds["arducopter"] = {"arducopter_bin": args.arducopter_bin}
    else:
        skipped.append("arducopter (no --arducopter-bin / ETC_ARDUCOPTER)")
        kinds.pop("arducopter")
    if args.px4_dir:
        kinds["px4"] = {"px4_dir": args.px4_dir}
    else:
        skipped.append("px4 (no --px4-dir / ETC_PX4)")
        kinds.pop("px4")
    if args.only:
        kinds = {k: v for k, v in kinds.items() if k in args.only}
    baseline = baseline_deliveries()
    rows = []
    for k in args.speedup:
        for ff in args.feedforward:
            for kind, extra in kinds.items():
                name = f"{kind}-k{k:g}-{ff}" + ("" if args.regulation is None else f"-reg{args.regulation:g}")
                out = OUT / "autopilots" / name
                shutil.rmtree(out, ignore_errors=True)  # this bench's own folder: a fresh run each time
                opts = FleetOptions(
                    scenario=PAPER,
                    speedup=k,
                    out=out,
                    vehicles=kind,
                    regulation=args.regulation,
                    feedforward=ff,
                    figures=False,
                    progress=False,
                    **extra,
                )
                _, s = run_fleet(opts)
                rows.append(row(kind, k, ff, s, baseline))
                print(table(HEADERS, rows[-1:]).splitlines()[-1], file=sys.stderr, flush=True)
    reg = f", regulation k = {args.regulation}" if args.regulation is not None else ""
    print(f"The paper mission as processes{reg}; 100 Hz baseline: {baseline} deliveries {machine_note()}")
    print(table(HEADERS, rows))
    for s in skipped:
        print(f"left out: {s}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
