"""Real-time factor of one SITL quadrotor's physics + flight controller in one process: prints figures.

Real-time factor = simulated seconds / wall seconds (best of ``--repeat`` runs, so other load on a shared
machine counts as little as possible); with ``--cpu``, / seconds of this process's CPU time instead (what
one core gives it, less sensitive to a loaded machine than wall time, though not immune).
At ``--rate-hz`` (400 Hz default): physics alone, motors at the hover command; then for each flight model
(``sitl_vehicle.autopilot.flight_models``, default all three) ``Vehicle.step`` (physics + its position
control) hovering on a position setpoint, and flying a 7 m/s circle fed by position+velocity+acceleration
setpoints at 50 Hz, with turbulence and a steady wind (the wind model's cost included).

    .venv/bin/python bench/sitl_rtf.py [--seconds 20] [--rate-hz 400] [--repeat 3] [--models ...] [--cpu]
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable

import numpy as np

from sitl_vehicle.autopilot.flight_models import MODELS, default_vehicle
from sitl_vehicle.dynamics.physics import QuadPhysics
from sitl_vehicle.dynamics.vehicle import Setpoint
from sitl_vehicle.dynamics.wind import WindModel


def best_rtf(run: Callable[[], float], repeat: int, clock: Callable[[], float] = time.perf_counter) -> float:
    """Best simulated/elapsed ratio over ``repeat`` calls of ``run`` (which returns simulated seconds),
    elapsed by ``clock`` (wall time by default)."""
    best = 0.0
    for _ in range(repeat):
        t0 = clock()
        sim = run()
        best = max(best, sim / (clock() - t0))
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
    ap.add_argument("--cpu", action="store_true", help="time by this process's CPU time, not wall time")
    args = ap.parse_args()
    clock = time.process_time if args.cpu else time.perf_counter
    per = "CPU" if args.cpu else "wall"
    print(
        f"real-time factor ({per} time) at {args.rate_hz:g} Hz, {args.seconds:g} s simulated,"
        f" best of {args.repeat}"
    )

    def show(name: str, rtf: float) -> None:
        print(f"  {name:34s} {rtf:7.0f}x  ({1e6 / (rtf * args.rate_hz):.1f} us per step)")

    show("physics only", best_rtf(lambda: physics_only(args.seconds, args.rate_hz), args.repeat, clock))
    for m in args.models:
        for name, fn in (("hover", hover), ("7 m/s circle, wind", circle)):
            rtf = best_rtf(lambda fn=fn, m=m: fn(m, args.seconds, args.rate_hz), args.repeat, clock)
            show(f"{m}: {name}", rtf)


if __name__ == "__main__":
    main()
