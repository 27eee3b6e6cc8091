"""What the paper's initial offsets do to the fleet's mean arrival, on each personality of the bundled
vehicle: the paper mission in process with its offsets (+3, -4, +5 m along y for vehicles 3-5) and with
none, side by side.

    .venv/bin/python bench/offset_arrival.py [--personalities ardupilot,px4]

A vehicle that starts ahead of ``pd(gamma)`` drives gamma faster through ``alpha`` (eq. alpha) until it
has closed its offset, and nothing brings gamma back without arrival regulation: the sum of the offsets
(+4 m ahead) is integrated for as long as the autopilot takes to close them.  Prints per personality and
case: mean arrival - t_f, spread, the mean of ``gamma - t`` one second before t_f (the gammas' share), the
events.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import PAPER, fly, load_doc, machine_note, scenario_of, table  # noqa: E402


def without_offsets(sc):  # noqa: ANN001, ANN201
    """``sc`` with every vehicle starting on its path."""
    vehicles = tuple(dataclasses.replace(v, initial_offset=np.zeros(3)) for v in sc.vehicles)
    return dataclasses.replace(sc, vehicles=vehicles)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--personalities", default="ardupilot,px4")
    args = ap.parse_args()
    sc = scenario_of(load_doc(PAPER), str(PAPER))
    rows = []
    for personality in [p for p in args.personalities.split(",") if p]:
        for case, scenario in (("paper offsets", sc), ("no offsets", without_offsets(sc))):
            s = fly(scenario, personality=personality).run.summary
            ahead = [g for g in s["gamma_ahead_before_tf_s"] if g is not None]
            rows.append(
                [
                    personality,
                    case,
                    f"{1e3 * s['mean_arrival_minus_tf_s']:+.1f}",
                    f"{1e3 * s['arrival_spread_s']:.1f}",
                    f"{1e3 * float(np.mean(ahead)):+.1f}",
                    " ".join(map(str, s["events"])),
                ]
            )
    print("\nthe paper mission in process, SITL vehicle cores of each personality\n")
    heads = ("personality", "start", "mean - t_f ms", "spread ms", "gamma - t at t_f - 1 s, ms", "events")
    print(table(heads, rows))
    print(machine_note())
    return 0


if __name__ == "__main__":
    sys.exit(main())
