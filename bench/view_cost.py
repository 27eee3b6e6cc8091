"""What ``--view`` costs the mission: the paper mission as processes without the view, with it, and with
it watched by a headless Chromium, side by side.

    python bench/view_cost.py [--speedup 1] [--pairs 1] [--no-browser] [--hosts]

Each flight is ``etc-fleet run`` as the command line starts it (the view is the same
:class:`etc_agent.fleet.view.LiveView`); the figures come from the agents' logs and the summary: the
gaps between each agent's consecutive ticks (mission ms: max, 99th percentile, mean; 20 ms nominal),
the events per vehicle, the deliveries and the arrival spread.  "watched" opens the view's URL in
Debian's ``chromium`` (headless, software rendering) for the whole flight: the cost of a person looking.

``--hosts``: the fleet flown host by host across network namespaces (``etc_agent.lab.netns.fly_across``,
root only) with the operator's ``etc-fleet start --wait`` on the ground host as it is ("off"), with
``--out`` (its copy of the logs the agents and the gate send over zenoh: "kept") and with ``--out
--view`` ("served").
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import PAPER, tick_gaps  # noqa: E402
from etc_agent.fleet.supervisor import FleetOptions, run_fleet  # noqa: E402
from etc_agent.fleet.view import LiveView  # noqa: E402


def fly(out: Path, speedup: float, view: str) -> dict:
    opts = FleetOptions(PAPER, speedup=speedup, out=out, figures=False, progress=False)
    live = browser = None
    try:
        if view != "off":
            live = LiveView(out, linger=0.0)
            opts.run_info = live.run_info
            if view == "watched":
                from tests.browser import Browser, chromium_or_skip

                browser = Browser(chromium_or_skip())
                browser.open(live.info.url)
        _, summary = run_fleet(opts)
        if live is not None:
            live.finish()
    finally:
        if browser is not None:
            browser.close()
        if live is not None:
            live.close()
    return figures(out, view, summary)


def fly_hosts(out: Path, speedup: float, view: str) -> dict:
    from etc_agent.lab.netns import fly_across

    operator = ("--out", str(out.parent / f"{out.name}-operator"))
    extra = {"off": (), "kept": operator, "served": (*operator, "--view", "--view-linger", "0")}[view]
    return figures(out, view, fly_across(PAPER, out, speedup=speedup, operator_args=extra))


def figures(out: Path, view: str, summary: dict) -> dict:
    gaps = np.concatenate(list(tick_gaps(out).values())) * 1000.0
    return {
        "view": view,
        "gap_max": gaps.max(),
        "gap_p99": np.percentile(gaps, 99),
        "gap_mean": gaps.mean(),
        "events": " ".join(map(str, summary.get("events", []))),
        "deliveries": summary.get("deliveries"),
        "spread_ms": 1000.0 * (summary.get("arrival_spread_s") or float("nan")),
        "failures": len(summary.get("failures", [])),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--speedup", type=float, default=1.0)
    ap.add_argument("--pairs", type=int, default=1, help="flights of each kind, interleaved")
    ap.add_argument("--no-browser", action="store_true", help="leave out the watched flights")
    ap.add_argument("--hosts", action="store_true", help="host by host across namespaces (root)")
    args = ap.parse_args()
    kinds = ["off", "served"] + ([] if args.no_browser else ["watched"])
    if args.hosts:
        kinds = ["off", "kept", "served"]
    rows = []
    with tempfile.TemporaryDirectory(prefix="view-cost-") as tmp:
        for k in range(args.pairs):
            for kind in kinds:
                t0 = time.monotonic()
                rows.append((fly_hosts if args.hosts else fly)(Path(tmp) / f"{kind}{k}", args.speedup, kind))
                print(f"{kind} flight {k + 1}: {time.monotonic() - t0:.0f} s wall", file=sys.stderr)
    print(
        f"paper mission {'host by host (namespaces)' if args.hosts else 'as processes'}, speedup "
        f"{args.speedup:g}; tick gaps over all five agents (mission ms)\n"
    )
    print("| view | tick gap max | p99 | mean | events | deliveries | arrival spread (ms) | failures |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['view']} | {r['gap_max']:.1f} | {r['gap_p99']:.1f} | {r['gap_mean']:.2f} | {r['events']} "
            f"| {r['deliveries']} | {r['spread_ms']:.0f} | {r['failures']} |"
        )


if __name__ == "__main__":
    main()
