"""Launch to exit of the paper mission as processes, phase by phase: when the gate, the vehicles and the
agents were up, when the start was announced, when the agents were gone after the mission and when the
launcher exited (wall seconds from the launch), with the mission's own share beside them.

    python bench/fleet_startup.py [--speedup 4] [--rounds 3] [--baseline REF]

Each round runs ``etc-fleet run scenarios/paper_5uav.toml --speedup K --no-figures --quiet`` in a fresh
run folder and reads the phases from it while it flies (the children's logs, the epoch file, the pids in
``run.json``).  ``--baseline REF``: the launcher of git revision REF too, in turns with the working
tree's (``bench/baseline.py``); each side's fastest round is printed, side by side with the ratio.  The
first round of a freshly exported tree loads cold kernels: take at least two rounds.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from etc_agent.lab.faults import gone  # noqa: E402

#: Phase names in the order they happen, with what marks each in the run folder.
PHASES = (
    ("gate listening", "READY in the gate's log"),
    ("vehicles listening", "READY in every vehicle's log"),
    ("agents ready", "'ready; waiting' in every agent's log"),
    ("start announced", "the epoch file written"),
    ("mission start", "the announced epoch"),
    ("agents gone", "every agent's pid gone (reaped)"),
    ("launcher exited", "etc-fleet's exit"),
)

FIGURES_CODE = """
import importlib.util, json
spec = importlib.util.spec_from_file_location("fleet_startup_bench", BENCH)
bench = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bench)
print(json.dumps(bench.phases(SPEEDUP)))
"""


def _logs_with(logs: Path, prefix: str, text: str, n: int) -> bool:
    files = list(logs.glob(f"{prefix}_*.log")) if prefix != "gate" else [logs / "gate.log"]
    hits = 0
    for f in files:
        with contextlib.suppress(FileNotFoundError):
            hits += text in f.read_text(errors="replace")
    return hits >= n


def phases(speedup: float) -> dict:
    """One launch of the paper mission in this tree (cwd): each phase's wall seconds from the launch."""
    n, t_f = 5, 21.1
    with tempfile.TemporaryDirectory(prefix="bench_fleet_startup_") as tmp:
        out = Path(tmp) / "run"
        cmd = [sys.executable, "-m", "etc_agent.fleet.cli", "run", "scenarios/paper_5uav.toml"]
        cmd += ["--speedup", repr(speedup), "--out", str(out), "--no-figures", "--quiet"]
        t0 = time.time()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        seen: dict[str, float] = {}
        pids: dict[str, int] = {}
        logs = out / "logs"
        marks = {
            "gate listening": lambda: _logs_with(logs, "gate", "READY", 1),
            "vehicles listening": lambda: _logs_with(logs, "vehicle", "READY", n),
            "agents ready": lambda: _logs_with(logs, "agent", "ready; waiting", n),
            "start announced": lambda: (out / "epoch").exists(),
        }
        while proc.poll() is None:
            now = time.time() - t0
            for name, check in marks.items():
                if name not in seen and check():
                    seen[name] = now
            if not pids and (out / "run.json").exists():
                try:
                    pids = json.loads((out / "run.json").read_text())["pids"]
                except (ValueError, KeyError):
                    pids = {}
            agents = [pid for name, pid in pids.items() if name.startswith("agent_")]
            if "agents gone" not in seen and len(agents) == n and all(gone(p) for p in agents):
                seen["agents gone"] = now
            time.sleep(0.02)
        seen["launcher exited"] = time.time() - t0
        seen["mission start"] = float((out / "epoch").read_text()) - t0
        summary = json.loads((out / "summary.json").read_text())
    return {
        "phases": seen,
        "mission_wall": t_f / speedup,
        "code": proc.returncode,
        "failures": summary["failures"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--speedup", type=float, default=4.0)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--baseline", metavar="REF", help="git revision whose launcher to measure too")
    args = ap.parse_args()
    from bench.baseline import Trees, side_by_side
    from bench.common import machine_note

    code = f"BENCH, SPEEDUP = {str(Path(__file__).resolve())!r}, {args.speedup!r}\n" + FIGURES_CODE
    with Trees(args.baseline) as trees:
        before, now = trees.measure(code, key=lambda d: -d["phases"]["launcher exited"], rounds=args.rounds)
    for side, d in (("before", before), ("now", now)):
        if d is not None and (d["code"] != 0 or d["failures"]):
            print(f"{side}: the run failed (exit {d['code']}): {d['failures']}")
    print(f"paper mission as processes, speedup {args.speedup:g}; wall s from the launch, fastest of")
    print(f"{args.rounds} rounds; the mission itself is {now['mission_wall']:.2f} wall s")
    ref = f"before ({args.baseline})" if args.baseline else "before"
    print(f"{'phase':22s} {'marked by':40s} {ref:>18s} {'now':>7s} {'ratio':>6s}")
    for name, mark in PHASES:
        cells = side_by_side(before and before["phases"].get(name), now["phases"].get(name), "{:.2f}")
        print(f"{name:22s} {mark:40s} {cells[0]:>18s} {cells[1]:>7s} {cells[2]:>6s}")
    print(machine_note())


if __name__ == "__main__":
    main()
