"""GUIDED / OFFBOARD response over MAVLink, on the bundled SITL vehicle and on real ArduCopter and PX4 SITL.

One pymavlink client per vehicle (:class:`etc_agent.lab.flight.FlightClient`): arm, GUIDED, take off to
10 m (ArduCopter), or stream a hold, OFFBOARD, arm and climb to 10 m (PX4); hover, then stream
SET_POSITION_TARGET_LOCAL_NED (position + velocity + acceleration, LOCAL_NED) at 50 Hz of the vehicle's
own clock (one setpoint per LOCAL_POSITION_NED for the reference at its
``time_boot_ms``), the manoeuvres of :mod:`etc_agent.lab.manoeuvres`:

1. ``line``: 7 m/s north at 10 m: accelerate at 2 m/s^2, cruise 6 s, brake at 2 m/s^2 to a stop, hold;
2. ``stream_stop``: back south to 7 m/s, cruise 2 s, then the stream stops (nothing more is sent);
3. ``gap_step``: north again to 7 m/s, cruise 3 s, then the commanded position jumps 2 m ahead (its
   velocity and acceleration unchanged) and the cruise goes on for 8 s.

Figures (``line_figures``, ``stop_time``, ``gap_figures``; errors against the continuous reference at the
position's own ``time_boot_ms``): the cruise RMS error, the mean lag while accelerating (+ = behind), the
overshoot past the stopping point, the vehicle seconds from the last setpoint of run 2 until below
0.5 m/s (ArduCopter holds the last velocity for GUID_TIMEOUT, 3 s, then brakes), and the seconds after
run 3's step until half / 90 % of the 2 m gap is closed: the rate at which the position controller makes
up a position error while the velocity is followed (the coordination moves the commanded position off
the commanded velocity's integral).  ``bench/fidelity.py`` flies these and more against both autopilots.
With ``--drag-ff`` each acceleration setpoint also carries the drag of the airframe the autopilot
simulates, as the agent feeds it forward (``FlightClient.feed_drag_forward``: PX4 SIH's SIH_KDV /
SIH_MASS; nothing for ArduCopter).

    .venv/bin/python bench/guided_response.py
        [--targets bundled bundled-ideal arducopter px4 bundled-px4 bundled-px4-ideal]
        [--url NAME=URL ...] [--speedup 5] [--arducopter-bin PATH] [--px4-dir PATH] [--drag-ff]
        [--save DIR]

``bundled`` starts ``sitl-vehicle --personality ardupilot --speedup K --port 0`` (its default flight
model, ``--controller arducopter``), ``bundled-ideal`` the same with ``--controller ideal``,
``bundled-px4`` ``sitl-vehicle --personality px4`` (its default flight model, ``--controller px4``),
``bundled-px4-ideal`` that with ``--controller ideal``; ``arducopter`` starts ArduPilot's own ArduCopter
SITL (``--arducopter-bin``, default the ``ETC_ARDUCOPTER`` environment variable, with ``copter.parm``
beside it) and ``px4`` PX4 SITL with its SIH quadrotor (``--px4-dir``, default ``ETC_PX4``), each in a
temporary folder on a free instance (:func:`etc_agent.lab.sitl.autopilot_instance`); ``--url NAME=URL``
flies a vehicle that is already running (for instance ``tcp:127.0.0.1:5760``; its kind from its
HEARTBEAT).  Every process the bench starts is ended by its pid.  ``--save DIR`` writes each vehicle's
tracks as ``DIR/NAME.json`` (and a real PX4's own flight logs, ULog, into ``DIR/px4-logs``).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.fidelity import bundled, client  # noqa: E402
from etc_agent.fleet import autopilot_sitl  # noqa: E402
from etc_agent.lab import manoeuvres as mv  # noqa: E402
from etc_agent.lab.sitl import autopilot_instance  # noqa: E402

HOME = (47.397742, 8.545594, 488.0)
#: The bundled targets: personality and flight model (None: the personality's default).
BUNDLED = {
    "bundled": ("ardupilot", "arducopter"),
    "bundled-ideal": ("ardupilot", "ideal"),
    "bundled-px4": ("px4", None),
    "bundled-px4-ideal": ("px4", "ideal"),
}


@dataclass(frozen=True)
class Figures:
    cruise_rms: float
    lag_accel: float
    overshoot: float
    stopped_s: float
    gap_half_s: float
    gap_90_s: float


def fly(name: str, url: str, drag_ff: bool = False) -> dict[str, mv.Track]:
    """Take off and fly the three runs on the vehicle at ``url`` (with ``drag_ff`` the drag fed forward)."""
    with client(url, name, drag_ff) as f:
        f.take_off()
        return {
            "line": f.fly(mv.line(1.0)),
            "stop": f.fly(mv.stream_stop(-1.0)),
            "gap": f.fly(mv.gap_step(1.0)),
        }


def figures(tracks: dict[str, mv.Track]) -> Figures:
    line, gap = mv.line_figures(tracks["line"]), mv.gap_figures(tracks["gap"])
    return Figures(
        line["cruise_rms"],
        line["lag"],
        line["overshoot"],
        mv.stop_time(tracks["stop"]),
        gap["half"],
        gap["ninety"],
    )


def table(results: dict[str, Figures]) -> str:
    names = list(results)
    rows = [
        ("cruise RMS error", "m", lambda f: f.cruise_rms),
        ("mean lag while accelerating (+ = behind)", "m", lambda f: f.lag_accel),
        ("overshoot past the stopping point", "m", lambda f: f.overshoot),
        ("stopped (< 0.5 m/s) after the stream stops at 7 m/s", "s", lambda f: f.stopped_s),
        ("2 m gap ahead at cruise: half closed", "s", lambda f: f.gap_half_s),
        ("2 m gap ahead at cruise: 90 % closed", "s", lambda f: f.gap_90_s),
    ]
    out = ["| figure | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
    for label, unit, get in rows:
        cells = [f"{get(results[n]):+.3f} {unit}" if "lag" in label else f"{get(results[n]):.3f} {unit}"
                 for n in names]  # fmt: skip
        out.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--targets",
        nargs="*",
        default=["bundled", "bundled-ideal", "arducopter"],
        choices=tuple(BUNDLED) + ("arducopter", "px4"),
    )
    ap.add_argument("--url", action="append", default=[], metavar="NAME=URL", help="a running vehicle")
    ap.add_argument("--speedup", type=float, default=5.0)
    ap.add_argument("--arducopter-bin", type=Path, default=os.environ.get("ETC_ARDUCOPTER"))
    ap.add_argument("--px4-dir", type=Path, default=os.environ.get("ETC_PX4"))
    ap.add_argument("--drag-ff", action="store_true", help="feed the simulated drag forward, as the agent")
    ap.add_argument("--save", type=Path, default=None, help="write each trace as DIR/NAME.json")
    args = ap.parse_args(argv)
    results: dict[str, Figures] = {}
    jobs: list[tuple[str, contextlib.AbstractContextManager[str]]] = []
    for t in args.targets:
        if t == "arducopter":
            if args.arducopter_bin is None:
                ap.error("the arducopter target needs --arducopter-bin or ETC_ARDUCOPTER")
            jobs.append(
                (t, autopilot_instance(autopilot_sitl.ARDUCOPTER, args.arducopter_bin, args.speedup, HOME))
            )
        elif t == "px4":
            if args.px4_dir is None:
                ap.error("the px4 target needs --px4-dir or ETC_PX4")
            logs = args.save / "px4-logs" if args.save is not None else None
            real = autopilot_instance(autopilot_sitl.PX4, args.px4_dir, args.speedup, HOME, logs_to=logs)
            jobs.append((t, real))
        else:
            personality, controller = BUNDLED[t]
            jobs.append((t, bundled(personality, args.speedup, controller, windy=False)))
    for spec in args.url:
        name, _, url = spec.partition("=")
        jobs.append((name, contextlib.nullcontext(url)))
    for name, ctx in jobs:
        with ctx as url:
            tracks = fly(name, url, args.drag_ff)
        results[name] = figures(tracks)
        print(f"{name}: {results[name]}", file=sys.stderr, flush=True)
        if args.save is not None:
            args.save.mkdir(parents=True, exist_ok=True)
            (args.save / f"{name}.json").write_text(json.dumps({k: asdict(t) for k, t in tracks.items()}))
    ff = ", drag fed forward" if args.drag_ff else ""
    print(f"speedup {args.speedup:g}, setpoints p+v+a at {mv.SETPOINT_HZ:g} Hz of vehicle time{ff}")
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
