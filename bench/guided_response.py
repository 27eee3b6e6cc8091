"""GUIDED / OFFBOARD response over MAVLink, on the bundled SITL vehicle and on real ArduCopter and PX4 SITL.

One pymavlink client per vehicle: arm, GUIDED and take off to 10 m (ArduCopter), or stream a hold setpoint
10 m up, OFFBOARD and arm (PX4); hover, then stream SET_POSITION_TARGET_LOCAL_NED (position + velocity +
acceleration, LOCAL_NED) at 50 Hz of the vehicle's own clock (one setpoint per LOCAL_POSITION_NED, asked
for at 50 Hz, for the reference at that message's ``time_boot_ms``):

1. a 7 m/s straight line north at 10 m: accelerate at 2 m/s^2, cruise 6 s, brake at 2 m/s^2 to a stop,
   then hold the end point for 5 s;
2. back south: accelerate at 2 m/s^2 to 7 m/s, cruise 2 s, then the stream stops (nothing more is sent);
3. north again from where run 2 stopped (PX4: back in OFFBOARD first, which its offboard-loss failsafe
   left): accelerate to 7 m/s, cruise 3 s, then the commanded position jumps 2 m ahead (its velocity and
   acceleration unchanged) and the cruise goes on for 8 s.

With ``--drag-ff`` each acceleration setpoint also carries the drag of the airframe the autopilot
simulates, as the agent feeds it forward (``etc_agent.coordination.setpoint_limits.Drag``, from the
parameters the agent reads at connect: PX4 SIH's SIH_KDV / SIH_MASS; nothing for ArduCopter).

Figures (errors against the continuous reference at the position's own ``time_boot_ms``):

* cruise RMS error: 3-D, from 1 s after the end of the acceleration to the start of the braking;
* mean lag while accelerating: the along-track distance the vehicle is behind the reference, mean over
  the acceleration (+ = behind);
* overshoot past the stopping point, after the braking started;
* stopped: vehicle seconds from the last setpoint of run 2 until the horizontal speed is below 0.5 m/s
  (ArduCopter holds the last velocity for GUID_TIMEOUT, 3 s, then brakes; PX4 flies on the last setpoint
  for COM_OF_LOSS_T, then its failsafe holds);
* gap closed half / 90 %: seconds after run 3's step until the vehicle has closed half / 90 % of the
  2 m gap (its along-track error against the stepped reference, from the mean over the second before the
  step), the rate at which the position controller makes up a position error while the velocity is
  followed (the coordination moves the commanded position off the commanded velocity's integral).

    .venv/bin/python bench/guided_response.py [--targets bundled bundled-ideal arducopter px4 bundled-px4]
        [--url NAME=URL ...] [--speedup 5] [--arducopter-bin PATH] [--px4-dir PATH] [--drag-ff]
        [--save DIR]

``bundled`` starts ``sitl-vehicle --personality ardupilot --speedup K --port 0`` (its default flight
model, ``--controller arducopter``), ``bundled-ideal`` the same with ``--controller ideal``,
``bundled-px4`` ``sitl-vehicle --personality px4 --controller px4``; ``arducopter`` starts ArduPilot's
own ArduCopter SITL (``--arducopter-bin``, default the ``ETC_ARDUCOPTER`` environment variable, with
``copter.parm`` beside it) and ``px4`` PX4 SITL with its SIH quadrotor (``--px4-dir``, default
``ETC_PX4``), each in a temporary folder on a free instance; ``--url NAME=URL`` flies a vehicle that is
already running (for instance ``tcp:127.0.0.1:5760``; its kind from its HEARTBEAT).  Every process the
bench starts is ended by its pid.  ``--save DIR`` writes each trace as ``DIR/NAME.json`` (and a real
PX4's own flight log as ``DIR/NAME.ulg``).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from etc_agent.agent.flight_modes import PX4_MAIN_OFFBOARD, autopilot_kind  # noqa: E402
from etc_agent.agent.vehicle_link import param_value  # noqa: E402
from etc_agent.coordination.setpoint_limits import (  # noqa: E402
    Drag,
    drag_from_params,
    drag_param_names,
    param_names,
)
from etc_agent.fleet import autopilot_sitl  # noqa: E402
from etc_agent.lab.sitl import command, sitl_process  # noqa: E402

M = mavutil.mavlink
ALTITUDE = 10.0  # m
SPEED = 7.0  # m/s
ACCEL = 2.0  # m/s^2
CRUISE_S = 6.0  # run 1 cruise
HOLD_S = 5.0  # run 1: the end point held
CRUISE2_S = 2.0  # run 2 cruise before the stream stops
AFTER_S = 10.0  # run 2: recorded after the last setpoint
CRUISE3_S = 3.0  # run 3 cruise before the step
GAP_M = 2.0  # run 3: the step ahead in the commanded position
GAP_AFTER_S = 8.0  # run 3: cruise after the step
STOPPED_SPEED = 0.5  # m/s
SETPOINT_HZ = 50.0
HOME = (47.397742, 8.545594, 488.0)
PX4_ENGAGE_S = 1.5  # PX4: wall seconds of hold setpoints before the switch to OFFBOARD
NO_DRAG = Drag()  # nothing fed forward for drag
TYPE_MASK_PVA = M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE  # position, velocity, acceleration and yaw


def profile(t: float, cruise_s: float | None) -> tuple[float, float, float]:
    """Along-track (s, v, a) at ``t`` of the line: accelerate, cruise ``cruise_s``, brake (None: never)."""
    t_a = SPEED / ACCEL
    d_a = 0.5 * ACCEL * t_a * t_a
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t < t_a:
        return 0.5 * ACCEL * t * t, ACCEL * t, ACCEL
    if cruise_s is None or t < t_a + cruise_s:
        return d_a + SPEED * (t - t_a), SPEED, 0.0
    total = 2.0 * t_a + cruise_s
    length = 2.0 * d_a + SPEED * cruise_s
    if t < total:
        r = total - t
        return length - 0.5 * ACCEL * r * r, ACCEL * r, -ACCEL
    return length, 0.0, 0.0


@dataclass
class Trace:
    """What one vehicle did: per LOCAL_POSITION_NED, (run, reference time s, north, east, down, vn, ve, vd);
    the hover point; the vehicle time of run 2's last setpoint."""

    name: str
    rows: list[tuple[int, float, float, float, float, float, float, float]] = field(default_factory=list)
    hover: tuple[float, float, float] = (0.0, 0.0, 0.0)
    last_setpoint_s: float = 0.0
    start3: tuple[float, float, float] = (0.0, 0.0, 0.0)
    notes: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Figures:
    cruise_rms: float
    lag_accel: float
    overshoot: float
    stopped_s: float
    gap_half_s: float
    gap_90_s: float


def figures(tr: Trace) -> Figures:
    """The four figures of the module docstring from a trace."""
    t_a = SPEED / ACCEL
    t_dec = t_a + CRUISE_S
    length = 2.0 * 0.5 * ACCEL * t_a * t_a + SPEED * CRUISE_S
    n0, e0, d0 = tr.hover
    sq, lags, along_after = [], [], []
    for run, tau, n, e, d, *_ in tr.rows:
        if run != 1:
            continue
        s = profile(tau, CRUISE_S)[0]
        en, ee, ed = n - (n0 + s), e - e0, d - d0
        if t_a + 1.0 < tau < t_dec:
            sq.append(en * en + ee * ee + ed * ed)
        if 0.0 <= tau <= t_a:
            lags.append(-en)
        if tau >= t_dec:
            along_after.append(n - n0)
    gap_half, gap_90 = _gap_closing(tr)
    stopped = math.nan
    for run, tau, _n, _e, _d, vn, ve, _vd in tr.rows:
        if run == 2 and tau > tr.last_setpoint_s and math.hypot(vn, ve) < STOPPED_SPEED:
            stopped = tau - tr.last_setpoint_s
            break
    return Figures(
        math.sqrt(sum(sq) / len(sq)) if sq else math.nan,
        sum(lags) / len(lags) if lags else math.nan,
        max(0.0, max(along_after) - length) if along_after else math.nan,
        stopped,
        gap_half,
        gap_90,
    )


def _gap_closing(tr: Trace) -> tuple[float, float]:
    """Run 3's two gap figures (module docstring) from its rows."""
    t_step = SPEED / ACCEL + CRUISE3_S
    n0 = tr.start3[0]
    err = [
        (tau, n - (n0 + profile(tau, None)[0] + (GAP_M if tau >= t_step else 0.0)))
        for run, tau, n, *_ in tr.rows
        if run == 3
    ]
    before = [e for tau, e in err if t_step - 1.0 <= tau < t_step]
    if not before:
        return math.nan, math.nan
    base = sum(before) / len(before)
    out = []
    for frac in (0.5, 0.9):
        hit = next((tau for tau, e in err if tau >= t_step and e - base >= GAP_M * (frac - 1.0)), None)
        out.append(math.nan if hit is None else hit - t_step)
    return out[0], out[1]


def _send(m: mavutil.mavfile, t_boot_ms: int, p, v, a, drag: Drag = NO_DRAG) -> None:
    """One setpoint (local NED), its acceleration with ``drag`` fed forward as the agent does (the
    agent's ``Drag`` works in ENU)."""
    e, n, u = drag.compensate((v[1], v[0], -v[2]), (a[1], a[0], -a[2]))
    m.mav.set_position_target_local_ned_send(
        t_boot_ms, m.target_system, 1, M.MAV_FRAME_LOCAL_NED, TYPE_MASK_PVA, *p, *v, n, e, -u, 0.0, 0.0
    )


def _read_params(m: mavutil.mavfile, kind, names, wall_s: float = 10.0) -> dict[str, float]:
    """PARAM_REQUEST_READ for each of ``names`` (asked again each second); the ones answered."""
    got: dict[str, float] = {}
    deadline = time.time() + wall_s
    while time.time() < deadline and len(got) < len(names):
        for name in names:
            if name not in got:
                m.mav.param_request_read_send(m.target_system, 1, name.encode(), -1)
        until = min(deadline, time.time() + 1.0)
        while time.time() < until and len(got) < len(names):
            msg = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
            if msg is not None and msg.param_id in names:
                got[msg.param_id] = param_value(kind, msg.param_value, msg.param_type)
    return got


def _wait(m: mavutil.mavfile, pred, types, wall_s: float, what: str):
    deadline = time.time() + wall_s
    while time.time() < deadline:
        msg = m.recv_match(type=types, blocking=True, timeout=0.2)
        if msg is not None and pred(msg):
            return msg
    raise TimeoutError(f"timed out waiting for {what}")


def _takeoff(m: mavutil.mavfile, px4: bool) -> None:
    """Arm (retried while the autopilot is not ready), GUIDED, take off to ALTITUDE, settle; PX4: hold
    setpoints, OFFBOARD, arm (:func:`_px4_engage`)."""
    command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 1e6 / SETPOINT_HZ)
    if px4:
        _px4_engage(m, arm=True)
        return
    deadline = time.time() + 240.0
    while True:  # ArduCopter arms once its EKF uses GPS; then GUIDED and the takeoff right away
        if time.time() > deadline:
            raise TimeoutError("the vehicle did not arm and take off")
        if command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) != M.MAV_RESULT_ACCEPTED:
            time.sleep(0.5)
            continue
        guided = command(m, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)
        took_off = command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, ALTITUDE)
        if guided == took_off == M.MAV_RESULT_ACCEPTED:
            break
        time.sleep(0.5)
    _wait(m, lambda p: -p.z > ALTITUDE - 0.15, "LOCAL_POSITION_NED", 120.0, "the takeoff altitude")
    first = _wait(m, lambda p: True, "LOCAL_POSITION_NED", 10.0, "a position")
    _wait(m, lambda p: p.time_boot_ms - first.time_boot_ms > 4000, "LOCAL_POSITION_NED", 60.0, "the hover")


def _px4_engage(m: mavutil.mavfile, arm: bool) -> None:
    """PX4: stream a hold setpoint ALTITUDE up over the vehicle (20 Hz of wall time), ask for OFFBOARD
    after PX4_ENGAGE_S and to arm if ``arm`` (each asked again every half second while the HEARTBEAT
    does not show it, without waiting for the answer: the stream must not pause), until the vehicle has
    hovered there in OFFBOARD for 4 s of its own clock."""
    hold = None
    start = time.time()
    deadline = start + 600.0
    last_send = last_ask = 0.0
    settled_from = None
    while True:
        now = time.time()
        if now > deadline:
            raise TimeoutError("PX4 did not take OFFBOARD and arm")
        msg = m.recv_match(type=["LOCAL_POSITION_NED", "HEARTBEAT"], blocking=True, timeout=0.05)
        hb = m.messages.get("HEARTBEAT")
        offboard = hb is not None and (hb.custom_mode >> 16) & 0xFF == PX4_MAIN_OFFBOARD
        armed = hb is not None and bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        if msg is not None and msg.get_type() == "LOCAL_POSITION_NED":
            if hold is None:
                hold = (msg.x, msg.y, -ALTITUDE)
            on_it = abs(msg.z - hold[2]) < 0.15 and math.hypot(msg.vx, msg.vy) < 0.2
            if offboard and armed and on_it:
                settled_from = settled_from if settled_from is not None else msg.time_boot_ms
                if msg.time_boot_ms - settled_from > 4000:
                    return
            else:
                settled_from = None
        if hold is not None and now - last_send >= 0.05:
            last_send = now
            _send(m, 0, hold, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        if hold is None or now - start < PX4_ENGAGE_S or now - last_ask < 0.5:
            continue
        last_ask = now
        if not offboard:
            cmd, params = M.MAV_CMD_DO_SET_MODE, (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_MAIN_OFFBOARD)
        elif arm and not armed:
            cmd, params = M.MAV_CMD_COMPONENT_ARM_DISARM, (1,)
        else:
            continue
        p7 = list(params) + [0.0] * (7 - len(params))
        m.mav.command_long_send(m.target_system, 1, cmd, 0, *p7)


def _stream(
    m: mavutil.mavfile,
    tr: Trace,
    run: int,
    start,
    sign: float,
    cruise_s,
    stop_s,
    record_s,
    step_at=None,
    drag: Drag = NO_DRAG,
):
    """Stream the line from ``start`` (heading north for sign +1, south for -1) until reference time
    ``stop_s``, its position GAP_M further on from ``step_at`` (None: never); record until ``record_s``.
    A client that has fallen behind (positions queued) answers only the newest one, so that a loaded
    machine delays setpoints instead of sending old ones in a burst; each such skip is counted in the
    trace's notes.  Returns the reference time (vehicle s) of the last setpoint."""
    t0 = None
    last = 0.0
    skipped = 0
    n0, e0, d0 = start
    while True:
        msg = m.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=5.0)
        if msg is None:
            raise TimeoutError("no LOCAL_POSITION_NED")
        queued = [msg]
        while (nxt := m.recv_match(type="LOCAL_POSITION_NED", blocking=False)) is not None:
            queued.append(nxt)
        skipped += len(queued) - 1
        if t0 is None:
            t0 = msg.time_boot_ms
        for q in queued:
            tau = (q.time_boot_ms - t0) / 1000.0
            tr.rows.append((run, tau, q.x, q.y, q.z, q.vx, q.vy, q.vz))
        msg = queued[-1]
        if tau <= stop_s:
            s, v, a = profile(tau, cruise_s)
            if step_at is not None and tau >= step_at:
                s += GAP_M
            p, vel, acc = (n0 + sign * s, e0, d0), (sign * v, 0.0, 0.0), (sign * a, 0.0, 0.0)
            _send(m, msg.time_boot_ms, p, vel, acc, drag)
            last = tau
        if tau >= record_s:
            if skipped:
                tr.notes.append(f"run {run}: {skipped} positions answered late (the client fell behind)")
            return last


def fly(name: str, url: str, drag_ff: bool = False) -> Trace:
    """Fly the three runs on the vehicle at ``url`` (its kind from its HEARTBEAT); with ``drag_ff`` the
    acceleration setpoints carry the drag the autopilot's parameters name, as the agent's do."""
    m = mavutil.mavlink_connection(url, source_system=255, source_component=M.MAV_COMP_ID_MISSIONPLANNER)
    try:
        hb = m.wait_heartbeat(timeout=60)
        if hb is None:
            raise TimeoutError(f"{name}: no heartbeat from {url}")
        kind = autopilot_kind(hb.autopilot)
        px4 = kind.name == "px4"
        drag = Drag()
        tr = Trace(name)
        if drag_ff:
            names = (*param_names(kind.name), *drag_param_names(kind.name))
            drag = drag_from_params(kind.name, _read_params(m, kind, names))
            tr.notes.append(f"drag fed forward: {drag.as_dict()}")
        _takeoff(m, px4)
        p = _wait(m, lambda p: True, "LOCAL_POSITION_NED", 10.0, "a position")
        tr.hover = (p.x, p.y, -ALTITUDE)
        t_a = SPEED / ACCEL
        total1 = 2.0 * t_a + CRUISE_S
        _stream(m, tr, 1, tr.hover, 1.0, CRUISE_S, total1 + HOLD_S, total1 + HOLD_S, drag=drag)
        length = 2.0 * 0.5 * ACCEL * t_a * t_a + SPEED * CRUISE_S
        start2 = (tr.hover[0] + length, tr.hover[1], tr.hover[2])
        stop2 = t_a + CRUISE2_S
        tr.last_setpoint_s = _stream(m, tr, 2, start2, -1.0, None, stop2, stop2 + AFTER_S, drag=drag)
        if px4:  # its offboard-loss failsafe left OFFBOARD: back in, hovering where it stopped
            _px4_engage(m, arm=False)
        p = _wait(m, lambda p: True, "LOCAL_POSITION_NED", 10.0, "a position")
        tr.start3 = (p.x, p.y, -ALTITUDE)
        step = t_a + CRUISE3_S
        end3 = step + GAP_AFTER_S
        _stream(m, tr, 3, tr.start3, 1.0, None, end3, end3, step_at=step, drag=drag)
        return tr
    finally:
        m.close()


@contextlib.contextmanager
def bundled(speedup: float, controller: str, personality: str = "ardupilot") -> Iterator[str]:
    args = ("--personality", personality, "--controller", controller, "--speedup", f"{speedup:g}")
    with sitl_process(*args) as sp:
        yield f"tcp:127.0.0.1:{sp.port}"


@contextlib.contextmanager
def px4(px4_dir: Path, speedup: float, ulog_to: Path | None) -> Iterator[str]:
    """Real PX4 SIH on a free instance in a temporary folder; its newest flight log copied to ``ulog_to``
    (if given) once it has stopped."""
    (lock,) = autopilot_sitl.reserve_instances(autopilot_sitl.PX4, 1)
    work = Path(tempfile.mkdtemp(prefix="guided-response-px4-"))
    inst = autopilot_sitl.SitlInstance(
        autopilot_sitl.PX4, lock.instance, 1, speedup, HOME, work, px4_dir=px4_dir
    )
    sp = autopilot_sitl.start(inst, lock)
    try:
        autopilot_sitl.wait_listening(sp)
        yield sp.spec.url
    finally:
        autopilot_sitl.stop(sp)
        logs = sorted((work / "log").glob("*/*.ulg"), key=lambda f: f.stat().st_mtime)
        if ulog_to is not None and logs:
            ulog_to.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(logs[-1], ulog_to)


@contextlib.contextmanager
def arducopter(binary: Path, speedup: float) -> Iterator[str]:
    (lock,) = autopilot_sitl.reserve_instances(autopilot_sitl.ARDUCOPTER, 1)
    work = Path(tempfile.mkdtemp(prefix="guided-response-arducopter-"))
    inst = autopilot_sitl.SitlInstance(
        autopilot_sitl.ARDUCOPTER, lock.instance, 1, speedup, HOME, work, binary=binary
    )
    sp = autopilot_sitl.start(inst, lock)
    try:
        autopilot_sitl.wait_listening(sp)
        yield sp.spec.url
    finally:
        autopilot_sitl.stop(sp)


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
        choices=("bundled", "bundled-ideal", "arducopter", "px4", "bundled-px4"),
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
            jobs.append((t, arducopter(args.arducopter_bin, args.speedup)))
        elif t == "px4":
            if args.px4_dir is None:
                ap.error("the px4 target needs --px4-dir or ETC_PX4")
            ulog = args.save / f"{t}.ulg" if args.save is not None else None
            jobs.append((t, px4(args.px4_dir, args.speedup, ulog)))
        elif t == "bundled-px4":
            jobs.append((t, bundled(args.speedup, "px4", "px4")))
        else:
            jobs.append((t, bundled(args.speedup, "ideal" if t == "bundled-ideal" else "arducopter")))
    for spec in args.url:
        name, _, url = spec.partition("=")
        jobs.append((name, contextlib.nullcontext(url)))
    for name, ctx in jobs:
        with ctx as url:
            tr = fly(name, url, args.drag_ff)
        results[name] = figures(tr)
        print(f"{name}: {results[name]}", file=sys.stderr, flush=True)
        for note in tr.notes:
            print(f"{name}: {note}", file=sys.stderr, flush=True)
        if args.save is not None:
            args.save.mkdir(parents=True, exist_ok=True)
            (args.save / f"{name}.json").write_text(json.dumps(tr.__dict__))
    ff = ", drag fed forward" if args.drag_ff else ""
    print(f"speedup {args.speedup:g}, setpoints p+v+a at {SETPOINT_HZ:g} Hz of vehicle time{ff}")
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
