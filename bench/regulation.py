"""Arrival regulation against the plain law: the paper scenario, a 1 s gust on one vehicle, and a
persistent headwind that vehicle cannot fully beat.

    .venv/bin/python bench/regulation.py [--k 0.5] [--vehicle 4] [--gust 8] [--headwind 14]

In process on the SITL vehicle cores.  The gust is one 1-cosine gust (scenario ``wind.gusts``) of
``--gust`` m/s against the direction of flight (-y, ENU) for 1 s from t = 8 s.  The scenario format has
no per-vehicle steady wind, so the persistent headwind is a train of 1-cosine gusts of amplitude A/2 and
duration D starting every D/2 (``A/2 (1 - cos x) + A/2 (1 - cos(x - pi)) = A``): it ramps up over D/2 from
t = 2 s and then holds ``--headwind`` m/s to the end of the mission.  Prints, per case and law: mean arrival
- t_f, arrival spread, the slowed vehicle's arrival, gate deliveries and the largest path error.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import PAPER, fly, load_doc, machine_note, scenario_of, table, with_gust  # noqa: E402


def headwind_doc(doc: dict, vehicle: int, speed: float, t_start: float, t_end: float, ramp: float) -> dict:
    """``doc`` with a headwind (-y) of ``speed`` m/s on ``vehicle``, held from ``t_start + ramp`` on."""
    d, t = 2.0 * ramp, t_start
    while t < t_end:
        doc = with_gust(doc, vehicle, t, d, (0.0, -0.5 * speed, 0.0))
        t += ramp
    return doc


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", type=Path, default=PAPER)
    ap.add_argument("--k", type=float, default=0.5, help="regulation gain (regulation_k)")
    ap.add_argument("--vehicle", type=int, default=4, help="the vehicle the wind slows")
    ap.add_argument("--gust", type=float, default=8.0, help="1 s gust peak, m/s against the flight")
    ap.add_argument("--headwind", type=float, default=14.0, help="persistent headwind, m/s")
    args = ap.parse_args()
    doc = load_doc(args.scenario)
    t_f = float(doc["mission"]["t_f"])
    cases = {
        "paper": doc,
        f"1 s gust {args.gust:g} m/s on {args.vehicle}": with_gust(
            doc, args.vehicle, 8.0, 1.0, (0.0, -args.gust, 0.0)
        ),
        f"headwind {args.headwind:g} m/s on {args.vehicle}": headwind_doc(
            doc, args.vehicle, args.headwind, 2.0, t_f + 5.0, 2.0
        ),
    }
    rows = []
    for name, d in cases.items():
        for law, k in (("plain", 0.0), (f"regulated k={args.k:g}", args.k)):
            run = fly(scenario_of(d, name, regulation_k=k), "etc").run
            s = run.summary
            idx = run.scenario.ids.index(args.vehicle)
            arr = s["arrival_s"]
            others = [a for i, a in enumerate(arr) if i != idx and a is not None]
            ms = lambda x: None if x is None else 1e3 * x  # noqa: E731
            rows.append(
                [
                    name,
                    law,
                    ms(s["mean_arrival_minus_tf_s"]),
                    ms(s["arrival_spread_s"]),
                    ms(None if arr[idx] is None else arr[idx] - t_f),
                    ms(None if not others else sum(others) / len(others) - t_f),
                    s["deliveries"],
                    s["max_path_error_m_after_5s"],
                ]
            )
            print(f"  {name}, {law}: {s['events']} events", file=sys.stderr, flush=True)
    print(f"\n{args.scenario.name}: arrival regulation vs the plain law, in process (SITL vehicle cores)\n")
    print(
        table(
            (
                "case",
                "law",
                "mean arrival - t_f ms",
                "arrival spread ms",
                f"vehicle {args.vehicle} arrival - t_f ms",
                "others' mean arrival - t_f ms",
                "deliveries",
                "max path error m",
            ),
            rows,
        )
    )
    print(f"\n{machine_note()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
