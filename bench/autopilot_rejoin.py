"""A crashed agent restarted mid-mission (``--restart-agents``) on the bundled SITL, on real ArduCopter and
on real PX4, side by side in one run.

    .venv/bin/python bench/autopilot_rejoin.py [--hang 0 2] [--arducopter-bin PATH] [--px4-dir PATH]
        [--only bundled arducopter px4]

Each row is the paper mission as real processes (``etc-fleet run scenarios/paper_5uav.toml --vehicles V
--restart-agents --refresh 0.5 --margin 4``, the bundled SITL and ArduCopter at speedup 2, PX4 SIH at 1:
what five instances hold on two cores) with agent 3 killed (SIGKILL) at mission t = 6 s, after hanging
``--hang`` wall seconds (SIGSTOP) first: 2 s is longer than any setpoint timeout, so its vehicle leaves
the stream (ArduCopter brakes and holds in GUIDED; PX4's offboard-loss failsafe leaves OFFBOARD, which the
rejoining agent takes back).  The harness is the fault tests' own (:func:`etc_agent.lab.faults.
fly_with_crashes`, without the gate's crash).  Figures: the restart's mission time, how agent 3 rejoined
(``OFFBOARD taken back`` when it met PX4's failsafe), vehicles arrived, arrival spread, mean arrival -
t_f, min separation, deliveries, exit code and failures.  Run folders under bench/out/rejoin/.  A command
that prints figures, not a test.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import OUT, PAPER, machine_note, table  # noqa: E402
from etc_agent.lab.faults import fly_with_crashes  # noqa: E402
from etc_agent.records.agent_log import read_agent_log  # noqa: E402

HEADERS = ("vehicles", "K", "hang s", "restarted at t", "rejoined", "arrived", "spread ms", "mean - t_f ms",
           "min sep m", "deliveries", "exit", "failures")  # fmt: skip
SPEEDUP = {"bundled": 2.0, "arducopter": 2.0, "px4": 1.0}


def rejoin_note(out: Path) -> str:
    log = read_agent_log(out / "agent_3.jsonl")
    rejoined = log.messages("rejoined")
    if not rejoined:
        return "never"
    back = log.messages("rejoining: back in OFFBOARD")
    return f"t = {rejoined[0].t:.2f}" + (", OFFBOARD taken back" if back else "")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hang", type=float, nargs="+", default=[0.0, 2.0], help="wall s agent 3 hangs first")
    ap.add_argument("--arducopter-bin", type=Path, default=os.environ.get("ETC_ARDUCOPTER"))
    ap.add_argument("--px4-dir", type=Path, default=os.environ.get("ETC_PX4"))
    ap.add_argument("--only", nargs="+", choices=tuple(SPEEDUP), default=None)
    args = ap.parse_args()
    kinds: dict[str, tuple[str, ...]] = {"bundled": ()}
    if args.arducopter_bin:
        kinds["arducopter"] = ("--vehicles", "arducopter", "--arducopter-bin", str(args.arducopter_bin))
    else:
        print("left out: arducopter (no --arducopter-bin / ETC_ARDUCOPTER)")
    if args.px4_dir:
        kinds["px4"] = ("--vehicles", "px4", "--px4-dir", str(args.px4_dir))
    else:
        print("left out: px4 (no --px4-dir / ETC_PX4)")
    rows = []
    for hang in args.hang:
        for kind, flags in kinds.items():
            if args.only and kind not in args.only:
                continue
            out = OUT / "rejoin" / f"{kind}-hang{hang:g}"
            shutil.rmtree(out, ignore_errors=True)
            out.parent.mkdir(parents=True, exist_ok=True)
            s, code, _, _, _ = fly_with_crashes(
                PAPER, out, t_gate=None, vehicles=flags, speedup=SPEEDUP[kind], hang_s=hang
            )
            restarts = [r["t"] for r in s.get("restarts") or [] if r["process"] == "agent_3"]
            arrivals = s.get("arrival_s") or []
            ms = lambda x: None if x is None else 1000.0 * x  # noqa: E731
            rows.append([
                kind, SPEEDUP[kind], hang, restarts[0] if restarts else None, rejoin_note(out),
                f"{sum(a is not None for a in arrivals)}/{len(arrivals)}", ms(s.get("arrival_spread_s")),
                ms(s.get("mean_arrival_minus_tf_s")), s.get("min_separation_m"), s.get("deliveries"), code,
                "; ".join(s.get("failures") or [])[:90] or "none",
            ])  # fmt: skip
            print(table(HEADERS, rows[-1:]), flush=True)
    print()
    print(table(HEADERS, rows))
    print(machine_note())
    return 0


if __name__ == "__main__":
    sys.exit(main())
