"""The manoeuvres the response benches fly, and the figures a flown track gives: pure, no I/O.

One definition for every bench that holds a vehicle to a real autopilot (``bench/fidelity.py``,
``bench/guided_response.py`` over MAVLink; ``bench/sitl_tracking.py`` on the vehicle cores in memory).

A manoeuvre is a setpoint per reference time ``tau`` (vehicle seconds from its first setpoint), relative to
its start point (NED metres, the hover point it starts from), along a heading ``sign`` (+1 north, -1
south):

* :func:`line`: position + velocity + acceleration of a :class:`Trapezoid` along the axis (accelerate at
  2 m/s^2 to 7 m/s, cruise, brake at 2 m/s^2 to a stop, hold the end point);
* :func:`stream_stop`: the same to cruise speed, then no setpoint at all (the autopilot's own timeout);
* :func:`position_step`: a position-only setpoint 10 m along the axis;
* :func:`velocity_only`: a velocity-only stream of a trapezoid's speed (no position);
* :func:`gap_step`: the line's cruise with the commanded position stepped 2 m ahead;
* :func:`s_curve`: position + velocity + acceleration along a 3-D S curve (a degree-5 Bezier) at 7 m/s
  along its arc length, with the same speed ramps.

The figures (:func:`line_figures` and the rest) compare a :class:`Track`, what the vehicle did at its
own ``time_boot_ms``, with the continuous reference at that time.  :func:`meets` is the fidelity target:
a figure of the bundled vehicle within 25 % of the real autopilot's, or within 0.05 m where the real
figure (in metres) is below 0.2 m.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from etc_agent.planning.bezier import Bezier

ALTITUDE = 10.0  # m, the height every manoeuvre starts from
SPEED = 7.0  # m/s
ACCEL = 2.0  # m/s^2
SETPOINT_HZ = 50.0
CRUISE_S = 6.0  # the line's cruise
HOLD_S = 4.0  # the line: its end point held
STOP_CRUISE_S = 2.0  # stream_stop: cruise before the stream stops
STOP_AFTER_S = 12.0  # stream_stop: recorded at most this long after the last setpoint
STOPPED_SPEED = 0.5  # m/s: "stopped"
STEP_M = 10.0  # position_step
STEP_RECORD_S = 14.0
SETTLE_BAND_M = 0.2  # position_step: settled within this of the target
VELOCITY_SPEED = 5.0  # velocity_only: cruise speed
VELOCITY_CRUISE_S = 4.0
VELOCITY_AFTER_S = 4.0  # velocity_only: zero velocity sent this long after the profile
GAP_CRUISE_S = 3.0  # gap_step: cruise before the step
GAP_M = 2.0  # gap_step: the step ahead in the commanded position
GAP_AFTER_S = 8.0  # gap_step: cruise after the step
CURVE_AFTER_S = 3.0  # s_curve: its end held
#: The S curve's control points (NED metres from the start point; it climbs 4 to 8 m).
S_CURVE_POINTS = ((0, 0, 0), (25, 0, 0), (30, 30, -4), (40, -25, -8), (45, 10, -6), (75, 10, -6))
#: The fidelity target: relative tolerance, and the absolute one (m) below a small real figure.
REL_TOL, ABS_TOL_M, SMALL_M = 0.25, 0.05, 0.2

Vec = tuple[float, float, float]


@dataclass(frozen=True)
class Trapezoid:
    """A rest-to-rest speed profile: accelerate at ``accel`` to ``speed``, cruise ``cruise_s`` (None:
    forever), brake at ``accel``.  :meth:`at` gives (arc length, speed, acceleration) at ``t``."""

    speed: float = SPEED
    accel: float = ACCEL
    cruise_s: float | None = CRUISE_S

    @classmethod
    def over(cls, distance: float, speed: float = SPEED, accel: float = ACCEL) -> Trapezoid:
        """The profile that covers ``distance``; ValueError when it is too short to reach ``speed``."""
        t_c = (distance - speed * speed / accel) / speed
        if t_c < 0.0:
            raise ValueError(f"{distance} m is too short to reach {speed} m/s at {accel} m/s^2")
        return cls(speed, accel, t_c)

    @property
    def t_accel(self) -> float:
        return self.speed / self.accel

    @property
    def t_brake(self) -> float:
        """When the braking starts (inf: never)."""
        return math.inf if self.cruise_s is None else self.t_accel + self.cruise_s

    @property
    def total(self) -> float:
        return self.t_brake + self.t_accel

    @property
    def length(self) -> float:
        return math.inf if self.cruise_s is None else self.speed * (self.t_accel + self.cruise_s)

    def at(self, t: float) -> tuple[float, float, float]:
        t_a, d_a = self.t_accel, 0.5 * self.speed * self.t_accel
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        if t < t_a:
            return 0.5 * self.accel * t * t, self.accel * t, self.accel
        if t < self.t_brake:
            return d_a + self.speed * (t - t_a), self.speed, 0.0
        if t < self.total:
            r = self.total - t
            return self.length - 0.5 * self.accel * r * r, self.accel * r, -self.accel
        return self.length, 0.0, 0.0


@dataclass(frozen=True)
class Command:
    """One setpoint relative to the start point: position, velocity, acceleration (None: not given;
    a velocity-only setpoint has no position, a position-only one nothing else)."""

    pos: Vec | None
    vel: Vec | None = None
    acc: Vec | None = None


@dataclass(frozen=True)
class Manoeuvre:
    """What to send at reference time ``tau`` (``command``) while ``tau <= stream_s``, recording until
    ``record_s``; ``end_when_stopped``: recording ends once the vehicle is stopped after the stream.
    ``reference`` is the continuous reference position (relative to the start) the figures use."""

    name: str
    command: Callable[[float], Command]
    reference: Callable[[float], np.ndarray]
    stream_s: float
    record_s: float
    end_when_stopped: bool = False


def _axis(sign: float, s: float) -> Vec:
    return (sign * s, 0.0, 0.0)


def line(sign: float = 1.0, profile: Trapezoid = Trapezoid()) -> Manoeuvre:
    """The line of the module docstring; its end point held for HOLD_S."""

    def command(t: float) -> Command:
        s, v, a = profile.at(t)
        return Command(_axis(sign, s), _axis(sign, v), _axis(sign, a))

    def reference(t: float) -> np.ndarray:
        return np.array(_axis(sign, profile.at(t)[0]))

    end = profile.total + HOLD_S
    return Manoeuvre("line", command, reference, end, end)


def stream_stop(sign: float = -1.0) -> Manoeuvre:
    """Accelerate to SPEED, cruise STOP_CRUISE_S, then the stream stops (module docstring)."""
    profile = Trapezoid(cruise_s=None)
    stop = profile.t_accel + STOP_CRUISE_S
    m = line(sign, profile)
    return Manoeuvre("stream stop", m.command, m.reference, stop, stop + STOP_AFTER_S, end_when_stopped=True)


def position_step(sign: float = 1.0, size: float = STEP_M) -> Manoeuvre:
    """A position-only setpoint ``size`` metres along the axis from tau = 0."""
    target = _axis(sign, size)
    return Manoeuvre(
        "position step", lambda t: Command(target), lambda t: np.array(target), STEP_RECORD_S, STEP_RECORD_S
    )


def velocity_only(sign: float = 1.0) -> Manoeuvre:
    """A velocity-only stream of a trapezoid (VELOCITY_SPEED, VELOCITY_CRUISE_S), then zero velocity
    for VELOCITY_AFTER_S; the reference position is the commanded velocity's integral."""
    profile = Trapezoid(VELOCITY_SPEED, ACCEL, VELOCITY_CRUISE_S)

    def command(t: float) -> Command:
        return Command(None, _axis(sign, profile.at(t)[1]))

    def reference(t: float) -> np.ndarray:
        return np.array(_axis(sign, profile.at(t)[0]))

    end = profile.total + VELOCITY_AFTER_S
    return Manoeuvre("velocity only", command, reference, end, end)


def gap_step(sign: float = 1.0) -> Manoeuvre:
    """Accelerate to SPEED, cruise GAP_CRUISE_S, then the commanded position jumps GAP_M ahead (its
    velocity and acceleration unchanged) and the cruise goes on for GAP_AFTER_S.  The reference is the
    stepped one."""
    profile = Trapezoid(cruise_s=None)
    t_step = profile.t_accel + GAP_CRUISE_S

    def along(t: float) -> float:
        return profile.at(t)[0] + (GAP_M if t >= t_step else 0.0)

    def command(t: float) -> Command:
        _, v, a = profile.at(t)
        return Command(_axis(sign, along(t)), _axis(sign, v), _axis(sign, a))

    end = t_step + GAP_AFTER_S
    return Manoeuvre("gap step", command, lambda t: np.array(_axis(sign, along(t))), end, end)


def s_curve_reference() -> tuple[Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]], float]:
    """The S curve (S_CURVE_POINTS, relative to the start) flown at SPEED along its arc length: a function
    of t giving (position, velocity, acceleration), and the duration of the motion."""
    curve = Bezier(np.array(S_CURVE_POINTS, dtype=float))
    derivs = (curve, curve.derivative(1), curve.derivative(2))
    u = np.linspace(0.0, 1.0, 20001)
    speed_u = np.linalg.norm(derivs[1](u), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(0.5 * (speed_u[1:] + speed_u[:-1]) * np.diff(u))])
    profile = Trapezoid.over(float(arc[-1]))

    def ref(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, v, a = profile.at(t)
        uu = float(np.interp(s, arc, u))
        p, dp, ddp = (d(uu) for d in derivs)
        n = float(np.linalg.norm(dp))
        tangent = dp / n
        curvature_vec = (ddp - np.dot(ddp, tangent) * tangent) / (n * n)  # d^2 p / ds^2
        return p, tangent * v, curvature_vec * v * v + tangent * a

    ref(0.0)  # the curve's compiled evaluation made ready here, not at the first setpoint of a flight
    return ref, profile.total


def s_curve() -> Manoeuvre:
    """The S curve of :func:`s_curve_reference`, its end held for CURVE_AFTER_S."""
    ref, total = s_curve_reference()

    def command(t: float) -> Command:
        p, v, a = ref(t)
        return Command(tuple(map(float, p)), tuple(map(float, v)), tuple(map(float, a)))

    end = total + CURVE_AFTER_S
    return Manoeuvre("S curve", command, lambda t: ref(t)[0], end, end)


# -- what a vehicle did, and its figures ----------------------------------------------------------------
@dataclass
class Track:
    """One manoeuvre as flown: per LOCAL_POSITION_NED its reference time (s), position and velocity
    relative to the start point (NED); per ATTITUDE its time and tilt (deg); the time of the last
    setpoint; when the vehicle was first seen out of GUIDED / OFFBOARD (None: never; PX4 leaves OFFBOARD
    once a stream stops); and the wall and vehicle seconds it took (their ratio is the vehicle's clock
    rate)."""

    name: str
    t: list[float] = field(default_factory=list)
    pos: list[Vec] = field(default_factory=list)
    vel: list[Vec] = field(default_factory=list)
    att_t: list[float] = field(default_factory=list)
    tilt_deg: list[float] = field(default_factory=list)
    last_setpoint_s: float = 0.0
    left_mode_at: float | None = None
    wall_s: float = 0.0
    vehicle_s: float = 0.0

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return (
            np.asarray(self.t, float),
            np.asarray(self.pos, float).reshape(-1, 3),
            np.asarray(self.vel, float).reshape(-1, 3),
        )


def left_mode_while_streamed(tr: Track) -> bool:
    """Whether the vehicle left GUIDED / OFFBOARD while the manoeuvre still streamed to it (the track is
    not the autopilot's response to the manoeuvre then: an offboard-loss failsafe, a client that fell
    behind)."""
    return tr.left_mode_at is not None and tr.left_mode_at <= tr.last_setpoint_s


def setpoint_gap(tr: Track) -> float:
    """The longest vehicle time between two positions (so two setpoints) while the manoeuvre streamed:
    1 / SETPOINT_HZ when nothing was lost (a longer one leaves the autopilot on a stale setpoint)."""
    t = np.asarray(tr.t, float)
    t = t[t <= tr.last_setpoint_s]
    return float(np.max(np.diff(t))) if t.size > 1 else math.nan


def tilt_deg(roll: float, pitch: float) -> float:
    """The angle between the body's z axis and the vertical, from ATTITUDE's roll and pitch (rad)."""
    return math.degrees(math.acos(max(-1.0, min(1.0, math.cos(roll) * math.cos(pitch)))))


def stopped(vel: Sequence[float]) -> bool:
    return math.hypot(vel[0], vel[1]) < STOPPED_SPEED


def _mean(x: np.ndarray) -> float:
    return float(np.mean(x)) if x.size else math.nan


def _rms(err: np.ndarray) -> float:
    return math.sqrt(float(np.mean(np.sum(err * err, axis=1)))) if err.size else math.nan


def _max(x: np.ndarray) -> float:
    return float(np.max(x)) if x.size else math.nan


def reference_of(tr: Track, m: Manoeuvre) -> np.ndarray:
    return np.array([m.reference(t) for t in tr.t], dtype=float).reshape(-1, 3)


def line_figures(tr: Track, sign: float = 1.0, profile: Trapezoid = Trapezoid()) -> dict[str, float]:
    """Of a :func:`line`: the cruise RMS error (3-D, from 1 s after the acceleration to the braking), the
    mean and the largest lag while accelerating (along-track distance behind the reference, + = behind),
    the overshoot past the stopping point after the braking started, and the largest cross-track
    (horizontal) and vertical errors."""
    t, p, _ = tr.arrays()
    ref = np.array([_axis(sign, profile.at(x)[0]) for x in t]).reshape(-1, 3)
    err = p - ref
    along = sign * err[:, 0]
    cruise = (t > profile.t_accel + 1.0) & (t < profile.t_brake)
    accel = (t >= 0.0) & (t <= profile.t_accel)
    after = t >= profile.t_brake
    over = _max(sign * p[after, 0] - profile.length)
    return {
        "cruise_rms": _rms(err[cruise]),
        "lag": -_mean(along[accel]),
        "lag_max": _max(-along[accel]),
        "overshoot": max(0.0, over) if math.isfinite(over) else math.nan,
        "cross_max": _max(np.abs(err[:, 1])),
        "vertical_max": _max(np.abs(err[:, 2])),
    }


def stop_time(tr: Track) -> float:
    """Vehicle seconds from the last setpoint until the horizontal speed is below STOPPED_SPEED (nan:
    never within the track)."""
    for t, v in zip(tr.t, tr.vel, strict=True):
        if t > tr.last_setpoint_s and stopped(v):
            return t - tr.last_setpoint_s
    return math.nan


def step_figures(tr: Track, sign: float = 1.0, size: float = STEP_M) -> dict[str, float]:
    """Of a :func:`position_step`: the rise time (10 % to 90 % of the step), the overshoot past the
    target, and the settling time (from the step until the vehicle stays within SETTLE_BAND_M of the
    target along the step's axis, where a real autopilot's estimate also wanders across it; nan if it
    never settles within the track)."""
    t, p, _ = tr.arrays()
    x = sign * p[:, 0]
    t10 = next((a for a, b in zip(t, x, strict=True) if b >= 0.1 * size), math.nan)
    t90 = next((a for a, b in zip(t, x, strict=True) if b >= 0.9 * size), math.nan)
    outside = np.nonzero(np.abs(x - size) > SETTLE_BAND_M)[0]
    if outside.size == 0:
        settle = 0.0
    elif outside[-1] == len(t) - 1:
        settle = math.nan
    else:
        settle = float(t[outside[-1] + 1])
    return {"rise": t90 - t10, "overshoot": max(0.0, _max(x) - size), "settle": settle}


def velocity_figures(tr: Track, sign: float = 1.0) -> dict[str, float]:
    """Of a :func:`velocity_only`: the RMS velocity error (3-D, over the profile), the mean speed lag while
    accelerating (commanded minus flown along-track speed), the position lag behind the commanded
    velocity's integral when the braking starts, and the offset from that integral at the end."""
    profile = Trapezoid(VELOCITY_SPEED, ACCEL, VELOCITY_CRUISE_S)
    t, p, v = tr.arrays()
    vref = np.array([_axis(sign, profile.at(x)[1]) for x in t]).reshape(-1, 3)
    sref = np.array([sign * profile.at(x)[0] for x in t])
    moving = (t >= 0.0) & (t <= profile.total)
    accel = (t >= 0.0) & (t <= profile.t_accel)
    at_brake = np.nonzero(t >= profile.t_brake)[0]
    behind = sign * (sref - p[:, 0])
    return {
        "vel_rms": _rms((v - vref)[moving]),
        "speed_lag": _mean(sign * (vref[accel, 0] - v[accel, 0])),
        "pos_lag_brake": float(behind[at_brake[0]]) if at_brake.size else math.nan,
        "pos_offset_end": float(np.linalg.norm(p[-1] - np.array(_axis(sign, profile.length))))
        if len(t)
        else math.nan,
    }


def gap_figures(tr: Track, sign: float = 1.0) -> dict[str, float]:
    """Of a :func:`gap_step`: vehicle seconds after the step until the vehicle has closed half / 90 % of
    the gap (its along-track error against the stepped reference, from its mean over the second before
    the step): how fast the position controller makes up a position error while the velocity is
    followed.  nan when not closed within the track."""
    m = gap_step(sign)
    t_step = Trapezoid(cruise_s=None).t_accel + GAP_CRUISE_S
    t, p, _ = tr.arrays()
    err = sign * (p[:, 0] - reference_of(tr, m)[:, 0])
    before = err[(t >= t_step - 1.0) & (t < t_step)]
    out = {}
    for key, frac in (("half", 0.5), ("ninety", 0.9)):
        hit = np.nonzero((t >= t_step) & (err - _mean(before) >= GAP_M * (frac - 1.0)))[0]
        out[key] = float(t[hit[0]] - t_step) if before.size and hit.size else math.nan
    return out


def curve_figures(tr: Track, m: Manoeuvre, moving_s: float) -> dict[str, float]:
    """Of a :func:`s_curve`: the RMS and the largest 3-D error while it moves (tau <= ``moving_s``)."""
    t, p, _ = tr.arrays()
    e = np.linalg.norm(p - reference_of(tr, m), axis=1)
    moving = t <= moving_s
    return {"rms": _rms(e[moving].reshape(-1, 1)), "max": _max(e[moving])}


def max_tilt(tr: Track) -> float:
    """The largest tilt (deg) over the track (nan without ATTITUDE)."""
    return _max(np.asarray(tr.tilt_deg, float))


def clock_ratio(tr: Track, speedup: float) -> float:
    """Vehicle seconds per wall second over the track, over the speedup asked for (1: it kept up)."""
    return tr.vehicle_s / tr.wall_s / speedup if tr.wall_s > 0 and speedup > 0 else math.nan


def meets(bundled: float, real: float, unit: str) -> bool | None:
    """The fidelity target (module docstring); None when either figure is missing."""
    if not (math.isfinite(bundled) and math.isfinite(real)):
        return None
    if unit == "m" and abs(real) < SMALL_M:
        return abs(bundled - real) <= ABS_TOL_M
    return abs(bundled - real) <= REL_TOL * abs(real)


def ratio(bundled: float, real: float) -> float:
    return bundled / real if math.isfinite(bundled) and math.isfinite(real) and real != 0.0 else math.nan
