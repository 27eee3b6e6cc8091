"""Tracking benchmark of the SITL quadrotor's flight models side by side: prints figures, asserts nothing.

Setpoints (position + velocity + acceleration) are sampled from a reference at 50 Hz and held between
updates, as a real autopilot receives them over MAVLink; errors are against the continuous reference.

1. Straight line north at 10 m altitude: accelerate at 2 m/s^2 to 7 m/s, cruise, decelerate at 2 m/s^2
   to a stop.  Prints the cruise RMS error, the largest along-track lag while accelerating and the
   overshoot past the stopping point -- the figures real ArduCopter SITL gives as 0.10 m, 0.35 m, 0.76 m.
2. A 3-D S curve (a degree-5 Bezier in space flown at 7 m/s along its arc length, with the same
   2 m/s^2 speed ramps): prints RMS and max 3-D error.

The manoeuvres and figures are those of :mod:`etc_agent.lab.manoeuvres` (``bench/fidelity.py`` flies
them over MAVLink against the real autopilots).  Each flight model
(``sitl_vehicle.autopilot.flight_models``: ``arducopter``, the ArduCopter default; ``px4``; ``ideal``)
with its personality's default parameters, fed the same setpoints, no drag fed forward (as an
independent client flies a real autopilot).  Real PX4 SIH, flown that way, gave 1.37 m,
1.40 m and 2.53 m.

    .venv/bin/python bench/sitl_tracking.py [--rate-hz 400] [--setpoint-hz 50] [--wind N,E,D]
        [--models arducopter px4 ideal]
"""

from __future__ import annotations

import argparse

import numpy as np

from etc_agent.lab import manoeuvres as mv
from sitl_vehicle.autopilot.flight_models import MODELS, default_vehicle
from sitl_vehicle.dynamics.vehicle import Setpoint
from sitl_vehicle.dynamics.wind import WindModel

LINE = mv.Trapezoid.over(100.0)  # the line's speed profile: 100 m


def fly(model: str, m: mv.Manoeuvre, rate_hz: float, setpoint_hz: float, wind: WindModel | None) -> mv.Track:
    """Hover at the start (the origin at ALTITUDE), then stream ``m`` (setpoints held between updates),
    recording 4 times per setpoint period against the continuous reference."""
    vehicle = default_vehicle(model, wind, rate_hz)
    p0 = np.array([0.0, 0.0, -mv.ALTITUDE])
    vehicle.physics.set_state(position=p0, motors=(vehicle.airframe.hover_command,) * 4)
    vehicle.set_motors_armed(True)
    vehicle.set_setpoint(Setpoint(pos=p0, vel=np.zeros(3), acc=np.zeros(3), yaw=0.0))
    vehicle.step(5.0)
    dt, sub = 1.0 / setpoint_hz, 4
    tr = mv.Track(m.name)
    for k in range(int(round(m.record_s / dt))):
        c = m.command(k * dt)
        vehicle.set_setpoint(
            Setpoint(pos=p0 + np.array(c.pos), vel=np.array(c.vel), acc=np.array(c.acc), yaw=0.0)
        )
        for j in range(sub):
            vehicle.step(dt / sub)
            tr.t.append(k * dt + (j + 1) * dt / sub)
            tr.pos.append(tuple(vehicle.position_ned - p0))
    return tr


def figures(model: str, args: argparse.Namespace, wind: WindModel | None) -> dict[str, float]:
    """The six figures of the module docstring for one flight model."""
    line = mv.line_figures(fly(model, mv.line(1.0, LINE), args.rate_hz, args.setpoint_hz, wind), 1.0, LINE)
    curve = mv.s_curve()
    moving = mv.s_curve_reference()[1]
    s = mv.curve_figures(fly(model, curve, args.rate_hz, args.setpoint_hz, wind), curve, moving)
    return {
        "cruise RMS error m": line["cruise_rms"],
        "lag accelerating at 2 m/s^2 m": line["lag_max"],
        "overshoot on stopping m": line["overshoot"],
        "max cross / vertical error m": max(line["cross_max"], line["vertical_max"]),
        "3-D S curve at 7 m/s: RMS error m": s["rms"],
        "3-D S curve at 7 m/s: max error m": s["max"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate-hz", type=float, default=400.0)
    ap.add_argument("--setpoint-hz", type=float, default=50.0)
    ap.add_argument("--wind", type=str, default=None, help="steady wind N,E,D m/s")
    ap.add_argument("--models", nargs="+", choices=tuple(MODELS), default=["arducopter", "px4", "ideal"])
    args = ap.parse_args()
    wind = WindModel(steady_ned=[float(x) for x in args.wind.split(",")]) if args.wind else None
    results = {m: figures(m, args, wind) for m in args.models}
    print(f"straight line and S curve at 7 m/s, setpoints p+v+a at {args.setpoint_hz:g} Hz, physics"
          f" {args.rate_hz:g} Hz")  # fmt: skip
    print("| figure | " + " | ".join(args.models) + " |")
    print("|---|" + "---:|" * len(args.models))
    for name in results[args.models[0]]:
        print(f"| {name} | " + " | ".join(f"{results[m][name]:.3f}" for m in args.models) + " |")


if __name__ == "__main__":
    main()
