"""How long ``sitl-vehicle`` takes to start: from the process's launch until it prints ``READY`` (imports,
the vehicle core built and its compiled kernels loaded from the cache, the sockets listening).

    .venv/bin/python bench/sitl_startup.py [--repeat 5] [--baseline REF]

Each start is ``python -m sitl_vehicle.process.cli --instance 0 --port 0 --gcs-ports none --udp none``,
ended by its pid as soon as it is ready; the median and the best of ``--repeat`` starts are printed.
The first start after a change to a kernel compiles them (seconds, once: ``network/jit.py``), so one
start is made and discarded first.  ``--baseline REF``: the same on git revision REF, in turns.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.baseline import Trees, side_by_side  # noqa: E402
from bench.common import machine_note, table  # noqa: E402

#: Start the SITL ``N`` times (after one discarded start), seconds from launch to READY each.
STARTUP_CODE = """
import json, subprocess, sys, time
cmd = [sys.executable, "-m", "sitl_vehicle.process.cli", "--instance", "0", "--port", "0", "--gcs-ports",
       "none", "--udp", "none"]
times = []
for k in range(N + 1):
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        for line in p.stdout:
            if line.startswith("READY"):
                break
        if k:
            times.append(time.perf_counter() - t0)
    finally:
        p.terminate()
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
print(json.dumps({"median": sorted(times)[len(times) // 2], "best": min(times)}))
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--baseline", metavar="REF", help="git revision to measure too (e.g. main)")
    args = ap.parse_args()
    with Trees(args.baseline) as trees:
        b, a = trees.measure(f"N = {args.repeat}\n" + STARTUP_CODE, key=lambda d: -d["median"], rounds=2)
    rows = [
        [f"sitl-vehicle launch to READY, {k} of {args.repeat}", *side_by_side(b and b[k], a[k], "{:.2f} s")]
        for k in ("median", "best")
    ]
    print(table(("what", f"before ({args.baseline or '-'})", "now", "ratio"), rows))
    print(json.dumps({"before": b, "after": a}))
    print(machine_note())
    return 0


if __name__ == "__main__":
    sys.exit(main())
