"""ArduCopter SITL's own dataflash log against the bundled ArduCopter model: prints figures, asserts nothing.

Flies the 7 m/s line of :mod:`etc_agent.lab.manoeuvres` on ArduPilot's ArduCopter SITL (GUIDED, through
:class:`etc_agent.lab.flight.FlightClient`, as ``bench/fidelity.py`` does), keeps the instance's
``logs/*.BIN`` and reads it with pymavlink:

1. the target latency: for each GUIP record of the cruise (the guided target as ArduCopter took it, at its
   own log time) the reference time whose position it carries; the lateness is the log time minus that
   (the client sends the reference at each LOCAL_POSITION_NED's ``time_boot_ms``);
2. the replay: the same GUIP targets, at their log times, set on the bundled model's vehicle core in
   memory (``sitl_vehicle.autopilot.flight_models.default_vehicle("arducopter")``, its own 10 ms target
   delay taken off, so that both follow the same targets); the line's figures of both.

    .venv/bin/python bench/arducopter_log.py [--arducopter-bin PATH] [--speedup 5] [--keep DIR]

The instance runs in a temporary folder (``--keep DIR``: that folder, kept) and is ended by its pid.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from pymavlink import mavutil  # noqa: E402

from etc_agent.fleet import autopilot_sitl  # noqa: E402
from etc_agent.lab import manoeuvres as mv  # noqa: E402
from etc_agent.lab.flight import FlightClient  # noqa: E402
from sitl_vehicle.autopilot.flight_models import default_vehicle  # noqa: E402
from sitl_vehicle.dynamics.vehicle import Setpoint  # noqa: E402

HOME = (47.397742, 8.545594, 488.0)
#: GUIP Type: position only, velocity only (3: position + velocity + acceleration)
GUIP_POS_ONLY, GUIP_VEL_ONLY = 2, 4


def fly(binary: Path, speedup: float, work: Path) -> tuple[mv.Track, float]:
    """The line on one ArduCopter SITL instance in ``work``; its track and the boot time (s) of its tau 0."""
    (lock,) = autopilot_sitl.reserve_instances(autopilot_sitl.ARDUCOPTER, 1)
    inst = autopilot_sitl.SitlInstance(autopilot_sitl.ARDUCOPTER, lock.instance, 1, speedup, HOME, work,
                                       binary=binary)  # fmt: skip
    sp = autopilot_sitl.start(inst, lock)
    try:
        autopilot_sitl.wait_listening(sp)
        with FlightClient(sp.spec.url, "real ArduCopter") as f:
            f.take_off()
            tr = f.fly(mv.line(1.0))
            return tr, f.boot_ms / 1000.0 - tr.t[-1]
    finally:
        autopilot_sitl.stop(sp)


def read_log(work: Path) -> dict[str, list[dict]]:
    (path,) = sorted((work / "logs").glob("*.BIN"))[-1:]
    log = mavutil.mavlink_connection(str(path))
    out: dict[str, list[dict]] = {"GUIP": [], "PSCN": []}
    while (msg := log.recv_match(type=list(out))) is not None:
        out[msg.get_type()].append(msg.to_dict())
    return out


def latency_ms(guip: list[dict], t0: float) -> np.ndarray:
    """Of every cruise GUIP record: its log time minus the reference time of the position it carries."""
    prof = mv.Trapezoid()
    rows = [r for r in guip if prof.t_accel + 0.5 < r["TimeUS"] / 1e6 - t0 < prof.t_brake]
    x0 = min(guip, key=lambda r: abs(r["TimeUS"] / 1e6 - t0))["pX"]  # the commanded start
    s_a = 0.5 * prof.speed * prof.t_accel
    tau = np.array([prof.t_accel + (r["pX"] - x0 - s_a) / prof.speed for r in rows])
    return 1000.0 * (np.array([r["TimeUS"] / 1e6 - t0 for r in rows]) - tau)


def replay(log: dict[str, list[dict]], t0: float, end: float, rate_hz: float = 400.0) -> mv.Track:
    """The GUIP targets set on the model at their log times, from a hover where ArduCopter started."""
    v = default_vehicle("arducopter", rate_hz=rate_hz)
    psc = v.controller.psc
    psc.params = dataclasses.replace(psc.params, target_delay=0.0)  # ArduCopter's lateness is in the log
    start = min(log["PSCN"], key=lambda r: abs(r["TimeUS"] / 1e6 - t0))
    guip = [r for r in log["GUIP"] if t0 - 0.5 <= r["TimeUS"] / 1e6 <= t0 + end]
    first = guip[0]
    p0 = np.array([start["PN"], first["pY"], -first["pZ"]])
    v.physics.set_state(position=p0, motors=(v.airframe.hover_command,) * 4)
    v.set_motors_armed(True)
    v.set_setpoint(Setpoint(pos=np.array([first["pX"], first["pY"], -first["pZ"]]), vel=np.zeros(3)))
    v.step(6.0)
    tr, h, k = mv.Track("line replayed"), 1.0 / rate_hz, 0
    for i in range(int((end + 0.5) * rate_hz)):
        tau = -0.5 + i * h
        while k < len(guip) and guip[k]["TimeUS"] / 1e6 - t0 <= tau + 1e-9:
            r, k = guip[k], k + 1
            pos = np.array([r["pX"], r["pY"], -r["pZ"]])
            vel, acc = np.array([r["vX"], r["vY"], -r["vZ"]]), np.array([r["aX"], r["aY"], -r["aZ"]])
            if r["Type"] == GUIP_POS_ONLY:
                v.set_setpoint(Setpoint(pos=pos))
            elif r["Type"] == GUIP_VEL_ONLY:
                v.set_setpoint(Setpoint(vel=vel, acc=acc))
            else:
                v.set_setpoint(Setpoint(pos=pos, vel=vel, acc=acc))
        if tau >= 0.0 and i % 8 == 0:
            tr.t.append(tau)
            tr.pos.append(tuple(v.position_ned - p0))
            tr.vel.append(tuple(v.velocity_ned))
        v.step(h)
    return tr


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arducopter-bin", type=Path, default=Path(os.environ.get("ETC_ARDUCOPTER", "")))
    ap.add_argument("--speedup", type=float, default=5.0)
    ap.add_argument("--keep", type=Path, default=None, help="run in DIR and keep it (its logs/*.BIN)")
    args = ap.parse_args()
    problem = autopilot_sitl.check_install(autopilot_sitl.ARDUCOPTER, args.arducopter_bin)
    if problem:
        print(f"--arducopter-bin: {problem}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="arducopter-log-") as tmp:
        work = args.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        load = os.getloadavg()[0]
        real, t0 = fly(args.arducopter_bin, args.speedup, work)
        log = read_log(work)
    lat = latency_ms(log["GUIP"], t0)
    model = replay(log, t0, real.t[-1])
    print(f"ArduCopter SITL, speedup {args.speedup:g}, load average {load:.1f}")
    print(f"target latency over the cruise ({lat.size} GUIP records): median {np.median(lat):.1f} ms, "
          f"10-90 % {np.percentile(lat, 10):.1f}-{np.percentile(lat, 90):.1f} ms")  # fmt: skip
    print("| line figure | real ArduCopter | model on its GUIP targets |\n|---|---:|---:|")
    a, b = mv.line_figures(real), mv.line_figures(model)
    for key in ("cruise_rms", "lag", "overshoot", "cross_max"):
        print(f"| {key} | {a[key]:.3f} m | {b[key]:.3f} m |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
