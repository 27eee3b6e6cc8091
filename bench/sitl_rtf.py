"""Real-time factor of one SITL quadrotor's physics + flight controller in one process: prints figures.

Real-time factor = simulated seconds / wall seconds (best of ``--repeat`` runs, so other load on a shared
machine counts as little as possible); with ``--cpu``, / seconds of the measuring process's CPU time
instead (what one core gives it: less sensitive to a loaded machine than wall time, though not immune).
At ``--rate-hz`` (400 Hz default): physics alone, motors at the hover command; then for each flight
model (``sitl_vehicle.autopilot.flight_models``, default all three) ``Vehicle.step`` (physics + its
position control) hovering on a position setpoint, and flying a 7 m/s circle fed by
position+velocity+acceleration setpoints at 50 Hz, with turbulence and a steady wind (the wind model's
cost included).

    .venv/bin/python bench/sitl_rtf.py [--seconds 20] [--rate-hz 400] [--repeat 3] [--models ...]
                                       [--baseline REF] [--cpu]

``--baseline REF`` (e.g. ``main``): the same figures of git revision REF, measured in turns with the
working tree in fresh processes (``bench/baseline.py``), side by side with the ratio.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from sitl_vehicle.autopilot.flight_models import MODELS, default_vehicle
from sitl_vehicle.dynamics.physics import QuadPhysics
from sitl_vehicle.dynamics.vehicle import Setpoint
from sitl_vehicle.dynamics.wind import WindModel

#: Every figure of ``main`` for ``SECONDS``, ``RATE``, ``REPEAT``, ``MODELS``, as JSON; with ``CPU`` the
#: snippet's fresh process makes ``time.perf_counter`` its CPU clock first, so that any tree's
#: ``best_rtf`` (the baseline's too) times CPU seconds.
FIGURES_CODE = """
import json
import time
if CPU:
    time.perf_counter = time.process_time
from bench.sitl_rtf import best_rtf, circle, hover, physics_only
out = {"physics only": best_rtf(lambda: physics_only(SECONDS, RATE), REPEAT)}
for m in MODELS:
    for name, fn in (("hover", hover), ("7 m/s circle, wind", circle)):
        out[f"{m}: {name}"] = best_rtf(lambda fn=fn, m=m: fn(m, SECONDS, RATE), REPEAT)
print(json.dumps(out))
"""


def best_rtf(run: Callable[[], float], repeat: int) -> float:
    """Best simulated/wall ratio over ``repeat`` calls of ``run`` (which returns simulated seconds)."""
    best = 0.0
    for _ in range(repeat):
        t0 = time.perf_counter()
        sim = run()
        best = max(best, sim / (time.perf_counter() - t0))
    return best


def physics_only(seconds: float, rate_hz: float) -> float:
    body = QuadPhysics()
    body.set_state(position=(0.0, 0.0, -10.0))
    c = body.airframe.hover_command
    h = 1.0 / rate_hz
    for _ in range(int(seconds * rate_hz)):
        body.step(c, c, c, c, 0.0, 0.0, 0.0, h)
    return seconds


def hover(model: str, seconds: float, rate_hz: float) -> float:
    v = default_vehicle(model, rate_hz=rate_hz)
    v.physics.set_state(position=(0.0, 0.0, -10.0), motors=(v.airframe.hover_command,) * 4)
    v.set_motors_armed(True)
    v.set_setpoint(Setpoint(pos=np.array([0.0, 0.0, -10.0])))
    for _ in range(int(seconds * 50)):
        v.step(0.02)
    return seconds


def circle(model: str, seconds: float, rate_hz: float) -> float:
    wind = WindModel(steady_ned=(2.0, -1.0, 0.0), turbulence_intensity=1.0, turbulence_seed=3)
    v = default_vehicle(model, wind, rate_hz)
    radius, speed = 20.0, 7.0
    w = speed / radius
    v.physics.set_state(position=(radius, 0.0, -10.0), motors=(v.airframe.hover_command,) * 4)
    v.set_motors_armed(True)
    for k in range(int(seconds * 50)):
        t = 0.02 * k
        c, s = math.cos(w * t), math.sin(w * t)
        v.set_setpoint(
            Setpoint(
                pos=np.array([radius * c, radius * s, -10.0]),
                vel=np.array([-speed * s, speed * c, 0.0]),
                acc=np.array([-speed * w * c, -speed * w * s, 0.0]),
            )
        )
        v.step(0.02)
    return seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per run")
    ap.add_argument("--rate-hz", type=float, default=400.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--models", nargs="+", choices=tuple(MODELS), default=list(MODELS))
    ap.add_argument("--baseline", metavar="REF", help="git revision to measure too (e.g. main)")
    ap.add_argument("--cpu", action="store_true", help="time by the process's CPU time, not wall time")
    args = ap.parse_args()
    per = "CPU" if args.cpu else "wall"
    print(
        f"real-time factor ({per} time) at {args.rate_hz:g} Hz, {args.seconds:g} s simulated,"
        f" best of {args.repeat}"
    )
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from bench.baseline import Trees, side_by_side

    values = (args.seconds, args.rate_hz, args.repeat, args.models, args.cpu)
    code = "SECONDS, RATE, REPEAT, MODELS, CPU = {!r}, {!r}, {!r}, {!r}, {!r}\n".format(*values)
    code += FIGURES_CODE
    with Trees(args.baseline) as trees:
        before, after = trees.measure(code, key=lambda d: d["physics only"], rounds=2 if args.baseline else 1)
    print(f"  {'':34s} {'before (' + (args.baseline or '-') + ')':>16s} {'now':>8s} {'ratio':>6s}")
    for name, rtf in after.items():
        b, a, r = side_by_side(before and before[name], rtf, "{:.0f}x")
        print(f"  {name:34s} {b:>16s} {a:>8s} {r:>6s}  ({1e6 / (rtf * args.rate_hz):.2f} us per step now)")


if __name__ == "__main__":
    main()
