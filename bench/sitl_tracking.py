"""Tracking benchmark of the SITL quadrotor's flight models side by side: prints figures, asserts nothing.

Setpoints (position + velocity + acceleration) are sampled from a reference at 50 Hz and held between
updates, as a real autopilot receives them over MAVLink; errors are against the continuous reference.

1. Straight line north at 10 m altitude: accelerate at 2 m/s^2 to 7 m/s, cruise, decelerate at 2 m/s^2
   to a stop.  Prints the cruise RMS error, the largest along-track lag while accelerating and the
   overshoot past the stopping point -- the figures real ArduCopter SITL gives as 0.10 m, 0.35 m, 0.76 m.
2. A 3-D S curve (a degree-5 Bezier in space flown at 7 m/s along its arc length, with the same
   2 m/s^2 speed ramps): prints RMS and max 3-D error.

Each flight model (``sitl_vehicle.autopilot.flight_models``: ``arducopter``, the ArduCopter default;
``px4``; ``ideal``) with its personality's default parameters, fed the same setpoints, no drag fed
forward (as an independent client flies a real autopilot).  Real PX4 SIH, flown that way, gave 1.37 m,
1.40 m and 2.53 m.

    .venv/bin/python bench/sitl_tracking.py [--rate-hz 400] [--setpoint-hz 50] [--wind N,E,D]
        [--models arducopter px4 ideal]
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

import numpy as np

from etc_agent.planning.bezier import Bezier
from sitl_vehicle.autopilot.flight_models import MODELS, default_vehicle
from sitl_vehicle.dynamics.vehicle import Setpoint
from sitl_vehicle.dynamics.wind import WindModel

Reference = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]
ALTITUDE = 10.0  # m
SPEED = 7.0  # m/s
ACCEL = 2.0  # m/s^2


def trapezoid(distance: float, speed: float, accel: float) -> tuple[Callable[[float], tuple], float]:
    """Arc length s(t), speed, acceleration of a rest-to-rest trapezoidal profile, and its duration."""
    t_a = speed / accel
    d_a = 0.5 * accel * t_a**2
    t_c = (distance - 2.0 * d_a) / speed
    if t_c < 0.0:
        raise ValueError("distance too short for the speed profile")
    total = 2.0 * t_a + t_c

    def profile(t: float) -> tuple[float, float, float]:
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        if t < t_a:
            return 0.5 * accel * t * t, accel * t, accel
        if t < t_a + t_c:
            return d_a + speed * (t - t_a), speed, 0.0
        if t < total:
            r = total - t
            return distance - 0.5 * accel * r * r, accel * r, -accel
        return distance, 0.0, 0.0

    return profile, total


def line_reference(length: float) -> tuple[Reference, float, float]:
    """Straight line north from the hover point; returns the reference, t_accel_end, t_decel_start."""
    profile, total = trapezoid(length, SPEED, ACCEL)

    def ref(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, v, a = profile(t)
        return np.array([s, 0.0, -ALTITUDE]), np.array([v, 0.0, 0.0]), np.array([a, 0.0, 0.0])

    t_a = SPEED / ACCEL
    return ref, t_a, total - t_a


def s_curve_reference() -> tuple[Reference, float]:
    """An S curve in 3-D (NED, from the hover point) flown at 7 m/s along its arc length."""
    ctrl = np.array(
        [[0, 0, 0], [25, 0, 0], [30, 30, -4], [40, -25, -8], [45, 10, -6], [75, 10, -6]], dtype=float
    ) + np.array([0.0, 0.0, -ALTITUDE])
    curve = Bezier(ctrl)
    derivs = (curve, curve.derivative(1), curve.derivative(2))
    u = np.linspace(0.0, 1.0, 20001)
    speed_u = np.linalg.norm(derivs[1](u), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(0.5 * (speed_u[1:] + speed_u[:-1]) * np.diff(u))])
    profile, total = trapezoid(float(arc[-1]), SPEED, ACCEL)

    def ref(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, v, a = profile(t)
        uu = float(np.interp(s, arc, u))
        p, dp, ddp = (d(uu) for d in derivs)
        n = float(np.linalg.norm(dp))
        tangent = dp / n
        curvature_vec = (ddp - np.dot(ddp, tangent) * tangent) / (n * n)  # d^2 p / ds^2
        return p, tangent * v, curvature_vec * v * v + tangent * a

    return ref, total


def fly(
    model: str, ref: Reference, duration: float, rate_hz: float, setpoint_hz: float, wind: WindModel | None
):
    """Hover at the reference start, then stream it; returns times, positions, reference positions."""
    vehicle = default_vehicle(model, wind, rate_hz)
    p0 = ref(0.0)[0]
    vehicle.physics.set_state(position=p0, motors=(vehicle.airframe.hover_command,) * 4)
    vehicle.set_motors_armed(True)
    vehicle.set_setpoint(Setpoint(pos=p0, vel=np.zeros(3), acc=np.zeros(3), yaw=0.0))
    vehicle.step(5.0)
    dt = 1.0 / setpoint_hz
    ts, ps, rs = [], [], []
    n = int(round(duration / dt))
    for k in range(n):
        t = k * dt
        p, v, a = ref(t)
        vehicle.set_setpoint(Setpoint(pos=p, vel=v, acc=a, yaw=0.0))
        # Record at the physics rate between setpoints, against the continuous reference.
        sub = 4
        for j in range(sub):
            vehicle.step(dt / sub)
            tt = t + (j + 1) * dt / sub
            ts.append(tt)
            ps.append(vehicle.position_ned)
            rs.append(ref(tt)[0])
    return np.array(ts), np.array(ps), np.array(rs)


def figures(model: str, args: argparse.Namespace, wind: WindModel | None) -> dict[str, float]:
    """The six figures of the module docstring for one flight model."""
    length = 100.0
    ref, t_acc_end, t_dec_start = line_reference(length)
    total = t_dec_start + t_acc_end
    ts, ps, rs = fly(model, ref, total + 6.0, args.rate_hz, args.setpoint_hz, wind)
    err = ps - rs
    cruise = (ts > t_acc_end + 1.0) & (ts < t_dec_start)
    accel = ts <= t_acc_end
    out = {
        "cruise RMS error m": math.sqrt(float(np.mean(np.sum(err[cruise] ** 2, axis=1)))),
        "lag accelerating at 2 m/s^2 m": float(np.max(-err[accel, 0])),
        "overshoot on stopping m": max(0.0, float(np.max(ps[ts >= t_dec_start, 0] - length))),
        "max cross / vertical error m": float(np.max(np.abs(err[:, 1:]))),
    }
    ref, total = s_curve_reference()
    ts, ps, rs = fly(model, ref, total + 3.0, args.rate_hz, args.setpoint_hz, wind)
    e = np.linalg.norm(ps - rs, axis=1)
    moving = ts <= total
    out["3-D S curve at 7 m/s: RMS error m"] = math.sqrt(float(np.mean(e[moving] ** 2)))
    out["3-D S curve at 7 m/s: max error m"] = float(np.max(e[moving]))
    return out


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
