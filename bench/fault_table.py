"""The fault table of docs/results.md: each fault injected into the paper mission, what happened,
arrival spread, messages and data lost.

    .venv/bin/python bench/fault_table.py [--skip-processes]

* a lossy, delayed gate (20% loss, 50 ms delay; seeds 1-4, means), plain ETC against the robust mode
  (``--refresh 0.25``) and the 100 Hz baseline, in process: the sweeps of ``bench/faults.py``;
* vehicle 3 cut off (no edge in or out) for 3 s from t = 5 s while it is pushed 2 m back, against the
  same push without the cut, in process, every initial offset zero: the sweep (same code, same rows) ::

      etc-fleet sweep scenarios/paper_5uav.toml --vehicles prescribed --margin 1 \
          --set 'vehicles[0].initial_offset=[0,0,0]' ... --set 'vehicles[4].initial_offset=[0,0,0]' \
          --fault push:3:5:8:0,-2,0 --fault partition:3:5:8+push:3:5:8:0,-2,0

  (the peaks are those of ``gamma_spread_peak_by_s``: seconds 5-8 and 14 on);
* as real processes (etc_agent/lab/faults.py, the fault tests' own harness, at its ``SPEEDUP``, 4, the
  crashes at 2):
  agent 3 and then the gate killed with SIGKILL at t = 6 s and 12 s under ``--restart-agents
  --restart-gate --refresh 0.5``; the launcher interrupted with SIGINT (Ctrl-C) at t = 4 s.

*Data lost* is checked, not assumed: every agent log must end with its ``end`` record, every surviving
agent's ticks must have no gap over 0.3 mission s, and the summary's deliveries (summed over the gate's
lives) must cover every sample the agents took from their rx keys.  In process there are no logs to lose
("n/a"); what is checked there is that every vehicle arrives on every seed.  The vehicle link lost and a
peer that never starts are in the fault tests
(tests/integration/test_faults.py) with their own assertions.  A command that prints figures, not a test.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import PAPER, load_doc, machine_note, table  # noqa: E402
from bench.faults import lossy_sweep, seed_means  # noqa: E402
from etc_agent.fleet.sweep import Axis, Settings, default_jobs, expand_grid, run_points  # noqa: E402
from etc_agent.lab.faults import (  # noqa: E402
    fly_interrupted,
    fly_with_a_cut_link,
    fly_with_a_mute_peer,
    fly_with_crashes,
    ticks,
)
from etc_agent.records.agent_log import EndRecord, read_agent_log  # noqa: E402

HEADERS = ("fault", "what happened", "arrival spread ms", "messages (deliveries)", "data lost")


def ms(x: float | None) -> str:
    return "-" if x is None else f"{1e3 * x:.1f}"


def lossy_rows(jobs: int) -> list[list]:
    net = (0.2, 0.05, 0.0, [1, 2, 3, 4], jobs)
    plain = lossy_sweep(["etc", "periodic:100"], 0.0, *net)
    robust = lossy_sweep(["etc"], 0.25, *net)
    rows = []
    for label, seeds in (
        ("plain ETC", plain["etc"]),
        ("ETC + refresh 0.25 s", robust["etc"]),
        ("periodic 100 Hz", plain["periodic:100"]),
    ):
        m = seed_means(seeds)
        arrived = "all arrive" if m["all_arrived"] == 1.0 else "NOT ALL ARRIVE"
        rows.append(
            [
                f"20% loss + 50 ms delay, {label} (seeds 1-4)",
                f"{arrived}; worst estimate mismatch {m['mismatch_max']:.3f} (mean over seeds; h = 0.03)",
                ms(m["spread"]),
                f"{m['deliveries']:.0f}",
                "n/a",
            ]
        )
    return rows


#: The partition sweep: every initial offset zero, vehicle 3 pushed back, with and without the cut.
PUSH = "push:3:5:8:0,-2,0"
CUT = f"partition:3:5:8+{PUSH}"


def partition_row(jobs: int) -> list:
    calm = [Axis(f"vehicles[{k}].initial_offset", ([0.0, 0.0, 0.0],)) for k in range(5)]
    points = expand_grid(calm, faults=(PUSH, CUT))
    rows = {}
    for o in run_points(load_doc(PAPER), points, Settings("prescribed", 1.0), jobs, str(PAPER)):
        if o.row is None:
            raise RuntimeError(f"point {o.point.label()} failed:\n{o.error}")
        rows[o.point.fault] = o.row

    def peak(row: dict, first_s: int, last_s: int = 10**6) -> float:
        """The gamma spread's peak over mission seconds first_s..last_s (the row's per-second peaks)."""
        k, out = first_s, []
        while k <= last_s and f"gamma_spread_peak_by_s.{k}" in row:
            out.append(row[f"gamma_spread_peak_by_s.{k}"])
            k += 1
        return max(out)

    cut, connected = rows[CUT], rows[PUSH]
    return [
        "vehicle 3 cut off (no edge) for t = 5-8 s while held 2 m back",
        f"peak gamma spread {peak(cut, 5, 8):.3f} (connected: {peak(connected, 5, 8):.3f}); "
        f"its owed sample goes out on the first active edge; {peak(cut, 14):.3f} after t = 14 s",
        ms(cut["arrival_spread_s"]),
        str(cut["deliveries"]),
        "n/a",
    ]


def logs_complete(out: Path, survivors: tuple[int, ...]) -> str:
    """ "none" if every agent log ends with ``end`` and the survivors' ticks have no gap > 0.3 s."""
    problems = []
    for vid in (1, 2, 3, 4, 5):
        recs = read_agent_log(out / f"agent_{vid}.jsonl").records
        if not recs or not isinstance(recs[-1], EndRecord):
            problems.append(f"agent {vid}: no end record")
        t = np.array([r.t for r in ticks(out, vid)])
        if vid in survivors and t.size > 1 and np.diff(t).max() > 0.3:
            problems.append(f"agent {vid}: tick gap {np.diff(t).max():.2f} s")
    return "none" if not problems else "; ".join(problems)


def process_rows(tmp: Path) -> list[list]:
    out = tmp / "crash"
    s, code, _, t_a, t_g = fly_with_crashes(PAPER, out)
    taken = sum(len(read_agent_log(out / f"agent_{v}.jsonl").rx) for v in (1, 2, 3, 4, 5))
    rejoin = read_agent_log(out / "agent_3.jsonl").messages("rejoined")
    down = f"{rejoin[0].t - t_a:.1f} s" if rejoin else "never"
    lost = logs_complete(out, (1, 2, 4, 5))
    if s["deliveries"] < taken:  # the agents took more samples from rx than the gate's counts hold
        lost += f"; agents took {taken} samples, the summary counts {s['deliveries']} deliveries"
    arrived = sum(a is not None for a in s["arrival_s"])
    rows = [
        [
            f"agent 3 SIGKILLed at t = {t_a:.1f} s, gate at t = {t_g:.1f} s (restarted)",
            f"exit {code}; agent 3 rejoined after {down} from its vehicle's state; gate restarted "
            f"({len(s['restarts'])} restarts); {arrived}/5 arrived; the others flew on their estimates",
            ms(s["arrival_spread_s"]),
            str(s["deliveries"]),
            lost,
        ]
    ]
    out = tmp / "sigint"
    s, code, _, t_i = fly_interrupted(PAPER, out)
    ends = [read_agent_log(out / f"agent_{v}.jsonl").records[-1] for v in (1, 2, 3, 4, 5)]
    stopped = sum(isinstance(r, EndRecord) and r.state == "stopped" for r in ends)
    rows.append(
        [
            f"Ctrl-C (SIGINT) to the launcher at t = {t_i:.1f} s",
            f"exit {code}; summary written (interrupted {s['interrupted']}); {stopped}/5 logs end 'stopped'",
            "-",
            str(s["deliveries"]),
            logs_complete(out, (1, 2, 3, 4, 5)),
        ]
    )
    rows += link_and_peer_rows(tmp)
    return rows


def link_and_peer_rows(tmp: Path) -> list[list]:
    for sub in ("link", "peer"):
        (tmp / sub).mkdir()
    r = fly_with_a_cut_link(tmp / "link")
    log = read_agent_log(r.out / "agent_1.jsonl")
    lost = next((x.t for x in log.messages("vehicle link lost")), None)
    back = next((x.t for x in log.messages("vehicle link back")), None)
    ended = bool(log.records) and isinstance(log.records[-1], EndRecord)
    gamma_end = log.ticks[-1].gamma if log.ticks else float("nan")
    t = np.array([x.t for x in log.ticks])
    gap = float(np.diff(t).max()) if t.size > 1 else float("nan")
    held = max(r.speeds_held) if r.speeds_held else float("nan")
    rows = [
        [
            f"vehicle link cut at t = {r.t_cut:.1f} s for 10 mission s (one vehicle, TCP proxy)",
            f"exit {r.code}; noticed after {lost - r.t_cut:.2f} s (--link-timeout 1 s); the vehicle held "
            f"(speed <= {held:.2f} m/s from 8 s after the cut); agent {100 * r.agent_cpu:.0f}% of a core "
            f"meanwhile; link back at t = {back:.1f} s; gamma {gamma_end:.1f} of "
            f"{r.t_f:.0f} at the end (the law slows gamma while the vehicle is held back)",
            "-",
            "-",
            "none" if ended and gap < 0.3 else f"end record missing or tick gap {gap:.2f} s",
        ]
    ]
    p = fly_with_a_mute_peer(tmp / "peer")
    ticked = bool(read_agent_log(p.out / "agent_1.jsonl").ticks)
    rows.append(
        [
            "a peer whose vehicle never speaks (two vehicles)",
            f"exit {p.code} after {p.wall_s:.0f} s wall: {p.summary['failures'][0].split(' (see')[0]}; "
            f"nothing flew: {not ticked}",
            "-",
            "-",
            "none",
        ]
    )
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--skip-processes", action="store_true", help="only the in-process faults")
    ap.add_argument("--jobs", type=int, default=default_jobs(), help="sweep worker processes (every core)")
    args = ap.parse_args()
    rows = lossy_rows(args.jobs) + [partition_row(args.jobs)]
    if not args.skip_processes:
        with tempfile.TemporaryDirectory(prefix="bench_faults_") as tmp:
            rows += process_rows(Path(tmp))
    print(f"\nfaults on {PAPER.name}\n")
    print(table(HEADERS, rows))
    print(f"\n{machine_note()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
