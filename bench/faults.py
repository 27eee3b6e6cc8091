"""Cost and benefit of the robust mode (refresh of the latest sample) on a lossy, delayed gate: prints a
table for plain ETC, ETC with refresh and the 100 Hz periodic baseline on the paper mission in process.

    .venv/bin/python bench/faults.py [--loss 0.2] [--latency 0.05] [--jitter 0] [--seeds 1,2,3,4]
                                     [--refresh 0.25,0.5,1.0] [--jobs N]

Columns: arrival spread (s), transmissions (packets the agents published), deliveries (packets the gate
delivered), dropped by loss, worst estimate mismatch |ghat_j at i - ghat_j at j| after t = 2 s, and its
mean after t = 1 s (see etc_agent/fleet/fault_sim.py); each the mean over the seeds.

Each refresh is one sweep, flown through the same code as (prescribed followers, 1 s past t_f)::

    etc-fleet sweep scenarios/paper_5uav.toml --set network.loss=0.2 --set network.latency_s=0.05 \
        --set network.jitter_s=0 --seeds 1,2,3,4 --vehicles prescribed --margin 1 --refresh R --comm etc
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import PAPER, load_doc  # noqa: E402
from etc_agent.fleet.sweep import Axis, Settings, default_jobs, expand_grid, per_vehicle, run_points  # noqa: E402

#: The figures averaged over seeds, and the sweep row's column each comes from.
COLUMNS = {
    "spread": "arrival_spread_s",
    "tx": "transmissions",
    "deliveries": "deliveries",
    "lost": "gate.dropped_loss",
    "mismatch_max": "estimate_mismatch_max_after_2s",
    "mismatch_mean": "estimate_mismatch_mean_after_1s",
}


def seed_means(rows: Sequence[dict]) -> dict[str, float]:
    """The means over ``rows`` (one per seed) of :data:`COLUMNS`, and ``all_arrived`` (the share of rows
    where every vehicle arrived; a figure missing from a row, such as no loss, counts as 0)."""
    out = {k: float(np.mean([r.get(col) or 0.0 for r in rows])) for k, col in COLUMNS.items()}
    out["all_arrived"] = float(np.mean([None not in per_vehicle(r, "arrival_s") for r in rows]))
    return out


def lossy_sweep(
    comms: Sequence[str],
    refresh: float,
    loss: float,
    latency: float,
    jitter: float,
    seeds: Sequence[int],
    jobs: int,
) -> dict[str, list[dict]]:
    """The sweep rows of the paper mission in process on a lossy, delayed gate, by comm (one per seed)."""
    axes = [
        Axis("network.loss", (loss,)),
        Axis("network.latency_s", (latency,)),
        Axis("network.jitter_s", (jitter,)),
    ]
    points = expand_grid(axes, comms, seeds)
    out: dict[str, list[dict]] = {c: [] for c in comms}
    for o in run_points(load_doc(PAPER), points, Settings("prescribed", 1.0, refresh), jobs, str(PAPER)):
        if o.row is None:
            raise RuntimeError(f"point {o.point.label()} failed:\n{o.error}")
        out[o.point.comm].append(o.row)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--loss", type=float, default=0.2)
    ap.add_argument("--latency", type=float, default=0.05)
    ap.add_argument("--jitter", type=float, default=0.0)
    ap.add_argument("--seeds", default="1,2,3,4")
    ap.add_argument("--refresh", default="0.25,0.5,1.0")
    ap.add_argument("--jobs", type=int, default=default_jobs(), help="worker processes (default: every core)")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    net = (args.loss, args.latency, args.jitter, seeds, args.jobs)
    rows = {(c, 0.0): rs for c, rs in lossy_sweep(["etc", "periodic:100"], 0.0, *net).items()}
    for r in args.refresh.split(","):
        rows[("etc", float(r))] = lossy_sweep(["etc"], float(r), *net)["etc"]
    modes = [("etc", 0.0)] + [("etc", float(r)) for r in args.refresh.split(",")] + [("periodic:100", 0.0)]
    print(
        f"paper mission in process, loss {args.loss}, latency {args.latency} s, jitter {args.jitter} s, "
        f"seeds {seeds}"
    )
    print(f"{'mode':<22}{'spread s':>10}{'tx':>8}{'deliv':>8}{'lost':>7}{'mm max':>9}{'mm mean':>9}")
    for comm, refresh in modes:
        m = seed_means(rows[(comm, refresh)])
        name = comm if refresh == 0 else f"{comm} refresh {refresh:g} s"
        print(
            f"{name:<22}{m['spread']:>10.4f}{m['tx']:>8.0f}{m['deliveries']:>8.0f}{m['lost']:>7.0f}"
            f"{m['mismatch_max']:>9.4f}{m['mismatch_mean']:>9.4f}"
        )


if __name__ == "__main__":
    main()
