"""The simulated vehicle: physics + flight controller + wind behind one small facade.

``Vehicle.step(dt)`` advances in fixed sub-steps of ``1 / rate_hz`` (the physics and every controller loop
run once per sub-step), carrying the remainder, so any sequence of small or uneven ``dt`` adds up exactly:
after requested time ``T`` exactly ``floor(T * rate_hz)`` sub-steps have run.

Frames: local NED metres relative to the vehicle's home (its start point on the ground, ``z = 0``).

The sub-steps run in one compiled kernel (:func:`vehicle_ticks`: wind, controller, physics); a
:class:`VehicleBatch` steps N vehicles with one call of :func:`batch_ticks`, which runs that same kernel
on each vehicle's rows, so a vehicle stepped in a batch and alone gives the same floats.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from network.jit import kernel
from sitl_vehicle.dynamics import physics as bk
from sitl_vehicle.dynamics.airframe import Airframe
from sitl_vehicle.dynamics.controller import (
    CONTROLLER_CONSTANTS,
    CONTROLLER_SIZE,
    ControllerGains,
    ControllerLimits,
    FlightController,
    controller_update,
    wrap_pi,
)
from sitl_vehicle.dynamics.guided_psc import PSC_CONSTANTS, PSC_SIZE, GuidedPositionControl, PscParams
from sitl_vehicle.dynamics.physics import (
    BODY_CONSTANTS,
    BODY_SIZE,
    QuadPhysics,
    body_step,
    euler_from_quaternion,
)
from sitl_vehicle.dynamics.px4_estimator import estimate
from sitl_vehicle.dynamics.px4_mpc import (
    K_GPS_DELAY,
    P_HEADING,
    PX4_CONSTANTS,
    PX4_SIZE,
    Px4McParams,
    Px4PositionControl,
)
from sitl_vehicle.dynamics.wind import WindModel, wind_sample

#: Tilt (rad) beyond which a vehicle on the ground is reported unhealthy.
MAX_GROUND_TILT = math.radians(60.0)
#: Touchdown speed (m/s) above which the vehicle counts as crashed.
MAX_TOUCHDOWN_SPEED = 5.0


@dataclass
class Setpoint:
    """A target in local NED (metres, relative to home).  ``None`` fields are not controlled.

    The controller propagates a held setpoint kinematically from the moment it is set, as ArduCopter's
    guided mode does: ``pos(s) = pos + vel s + acc s^2/2`` and ``vel(s) = vel + acc s`` (missing terms count
    as zero), ``yaw(s) = yaw + yaw_rate s``.  So a stream at 50 Hz gives a smooth reference, and a setpoint
    with velocity that is left in place keeps moving: a setpoint timeout must replace it (e.g. ``hold()``).
    With ``pos`` None, ``vel`` (zero if also None) is tracked directly; ``acc`` is a feed-forward.
    PX4's position control (``px4_mpc.py``) holds it as it came instead, as PX4 does.
    """

    pos: np.ndarray | None = None  # (3,) m
    vel: np.ndarray | None = None  # (3,) m/s
    acc: np.ndarray | None = None  # (3,) m/s^2
    yaw: float | None = None  # rad; None = keep the heading held when the setpoint was set
    yaw_rate: float | None = None  # rad/s


def _vec3(name: str, v: np.ndarray | None) -> tuple[float, float, float] | None:
    if v is None:
        return None
    try:
        x, y, z = v
        x, y, z = float(x), float(y), float(z)
    except (TypeError, ValueError):
        raise ValueError(f"setpoint {name} must be 3 finite numbers, got {v!r}") from None
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise ValueError(f"setpoint {name} must be 3 finite numbers, got {v!r}")
    return x, y, z


def _scalar(name: str, v: float | None) -> float | None:
    if v is None:
        return None
    x = float(v)
    if not math.isfinite(x):
        raise ValueError(f"setpoint {name} must be finite, got {v!r}")
    return x


class Vehicle:
    """One simulated quadrotor (deterministic; no I/O).

    Position control: the PX4-like cascade of ``controller.py`` by default; with ``psc`` ArduCopter's
    GUIDED position control (``guided_psc.py``) with those parameters instead (``sitl-vehicle
    --controller arducopter``), with ``px4`` PX4's (``px4_mpc.py``, ``--controller px4``)."""

    def __init__(
        self,
        airframe: Airframe | None = None,
        wind: WindModel | None = None,
        rate_hz: float = 400.0,
        gains: ControllerGains | None = None,
        limits: ControllerLimits | None = None,
        psc: PscParams | None = None,
        px4: Px4McParams | None = None,
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
        self.airframe = airframe or Airframe()
        self.wind = wind if wind is not None and not wind.calm else None
        self.rate_hz = float(rate_hz)
        self.physics = QuadPhysics(self.airframe)
        af = self.airframe
        position_control = None if psc is None else GuidedPositionControl(psc, af.gravity)
        full_thrust = 4.0 * af.max_thrust_per_motor
        px4_control = None if px4 is None else Px4PositionControl(px4, full_thrust, af.gravity)
        # PX4's position controller runs at its estimator's rate, 125 Hz on SIH (vehicle_local_position
        # every 8 ms): every third step at 400 Hz.
        divider = 2 if px4 is None else max(1, round(self.rate_hz / 125.0))
        self.controller = FlightController(
            af, gains, limits, outer_divider=divider, psc=position_control, px4=px4_control
        )
        #: Added to ``time`` to get the wind model's (mission) time.
        self.wind_time_offset = 0.0
        self.motors_armed = False
        self.setpoint: Setpoint | None = None
        self._time = 0.0
        self._ticks = 0

    @property
    def time(self) -> float:
        """Simulated seconds since creation (the sum of the ``dt`` given to :meth:`step`)."""
        return self._time

    def _ticks_to(self, dt: float) -> tuple[int, int, float]:
        """Account ``dt`` more seconds: the sub-steps ``[first, end)`` they complete, and the step size;
        the wind covers them."""
        if not (math.isfinite(dt) and dt >= 0.0):
            raise ValueError(f"dt must be finite and >= 0, got {dt!r}")
        self._time += dt
        first, end = self._ticks, int(self._time * self.rate_hz + 1e-6)
        self._ticks = max(first, end)
        h = 1.0 / self.rate_hz
        if self.wind is not None:
            self.wind.cover((end - 1) * h + self.wind_time_offset)
        return first, end, h

    @property
    def follows(self) -> bool:
        """Armed with a setpoint: the controller drives the motors (else they idle, or stop disarmed)."""
        return self.motors_armed and self.setpoint is not None

    @property
    def idle(self) -> float:
        return self.airframe.spin_armed if self.motors_armed else 0.0

    def step(self, dt: float) -> None:
        """Advance physics and controller by ``dt`` seconds (>= 0) in fixed sub-steps."""
        first, end, h = self._ticks_to(dt)
        phys, ctrl, wind = self.physics, self.controller, self.wind or _CALM
        vehicle_ticks(
            phys.state, phys.constants, ctrl.state, ctrl.constants, ctrl._psc_state, ctrl._psc_constants,
            ctrl._px4_state, ctrl._px4_constants, wind.steady, wind.gust_table, wind.table, wind.intensity,
            self.wind is not None, first, end, h, self.wind_time_offset, self.follows, self.idle,
        )  # fmt: skip

    def set_motors_armed(self, armed: bool) -> None:
        """Armed: motors spin (idle until thrust is needed); disarmed: motors off (a flying vehicle falls)."""
        if armed and not self.motors_armed:
            self.controller.reset()
        self.motors_armed = bool(armed)

    def set_setpoint(self, sp: Setpoint) -> None:
        """Follow ``sp`` from now on (held, and propagated, until replaced); ValueError on bad values."""
        pos, vel, acc = _vec3("pos", sp.pos), _vec3("vel", sp.vel), _vec3("acc", sp.acc)
        yaw, yaw_rate = _scalar("yaw", sp.yaw), _scalar("yaw_rate", sp.yaw_rate)
        if self.controller.psc is not None:  # no heading given: ArduCopter's GUIDED faces the velocity
            self.controller.psc.yaw_free = yaw is None and yaw_rate is None
        if yaw is None:  # hold the heading: PX4's position control keeps its heading target
            held = self.controller.px4 is not None and self.setpoint is not None
            yaw = self.controller.t_yaw if held else self.euler[2]
        self.controller.set_target(pos, vel, acc, yaw, yaw_rate)
        self.setpoint = sp

    def hold(self) -> None:
        """Brake and hold: target the stopping point (``v |v| / 2a`` ahead at half the acceleration limit)."""
        lim = self.controller.limits
        v = self.velocity_ned
        a_xy, a_z = 0.5 * lim.max_accel_xy, 0.5 * lim.max_accel_z
        stop = np.array([v[0] * abs(v[0]) / a_xy, v[1] * abs(v[1]) / a_xy, v[2] * abs(v[2]) / a_z]) * 0.5
        if self.landed:
            stop[:] = 0.0
        pos = self.position_ned + stop
        pos[2] = min(pos[2], 0.0)
        self.set_setpoint(Setpoint(pos=pos, vel=np.zeros(3), acc=np.zeros(3), yaw=self.euler[2]))

    @property
    def landed(self) -> bool:
        """On the ground and held still by it."""
        return self.physics.landed

    def _estimate(self) -> tuple[float, float, float, float, float, float]:
        """PX4's estimated position and velocity (``px4_estimator.estimate``)."""
        b = self.physics.state
        d = float(self.controller._px4_constants[K_GPS_DELAY])
        return estimate(d, *b[bk.PX : bk.AY + 1].tolist())

    @property
    def position_ned(self) -> np.ndarray:
        """The position the autopilot reports and controls: the airframe's, or PX4's estimate of it
        (``px4_estimator.py``)."""
        if self.controller.px4 is not None:
            return np.array(self._estimate()[:3])
        return self.physics.state[bk.PX : bk.PZ + 1].copy()

    @property
    def velocity_ned(self) -> np.ndarray:
        """The velocity the autopilot reports and controls (see :attr:`position_ned`)."""
        if self.controller.px4 is not None:
            return np.array(self._estimate()[3:])
        return self.physics.state[bk.VX : bk.VZ + 1].copy()

    @property
    def acceleration_ned(self) -> np.ndarray:
        return self.physics.state[bk.AX : bk.AZ + 1].copy()

    @property
    def quaternion(self) -> np.ndarray:
        return self.physics.state[bk.QW : bk.QZ + 1].copy()

    @property
    def euler(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) rad, as the autopilot reports them (PX4's heading is its estimate's,
        ``px4_estimator.py``)."""
        roll, pitch, yaw = euler_from_quaternion(*self.physics.state[bk.QW : bk.QZ + 1].tolist())
        if self.controller.px4 is not None:
            yaw = wrap_pi(yaw - float(self.controller._px4_state[P_HEADING]))
        return roll, pitch, yaw

    @property
    def angular_velocity(self) -> np.ndarray:
        return self.physics.state[bk.P : bk.R + 1].copy()

    @property
    def motor_outputs(self) -> np.ndarray:
        """The four motors' (lagged) commands, 0..1."""
        return self.physics.state[bk.M1 : bk.M4 + 1].copy()

    def healthy(self) -> tuple[bool, str]:
        """``(True, "")`` or ``(False, reason)``: non-finite state, tilted on the ground, crashed."""
        b = self.physics
        values = (b.px, b.py, b.pz, b.vx, b.vy, b.vz, b.qw, b.qx, b.qy, b.qz, b.p, b.q, b.r)
        if not all(math.isfinite(x) for x in values):
            return False, "non-finite vehicle state"
        if b.touchdown_speed > MAX_TOUCHDOWN_SPEED:
            return False, f"crashed: touched down at {b.touchdown_speed:.1f} m/s"
        roll, pitch, _ = self.euler
        tilt = math.acos(max(-1.0, min(1.0, math.cos(roll) * math.cos(pitch))))
        if b.pz > -0.05 and tilt > MAX_GROUND_TILT:
            return False, f"attitude {math.degrees(tilt):.0f} deg on the ground"
        return True, ""


_CALM = WindModel()


@kernel
def vehicle_ticks(
    b: np.ndarray, bk_: np.ndarray, c: np.ndarray, ck: np.ndarray, ps: np.ndarray, pk: np.ndarray,
    xs: np.ndarray, xk: np.ndarray, steady: np.ndarray, gusts: np.ndarray, table: np.ndarray,
    intensity: float, windy: bool, first: int, end: int, h: float, offset: float, follow: bool, idle: float,
) -> None:  # fmt: skip
    """Sub-steps ``first .. end - 1`` of one vehicle: the wind at ``tick h + offset`` and the vehicle's
    altitude, the controller's motor commands (``follow``; else ``idle``), the physics."""
    wn = we = wd = 0.0
    c1 = c2 = c3 = c4 = idle
    for tick in range(first, end):
        if windy:
            wn, we, wd = wind_sample(steady, gusts, table, intensity, tick * h + offset, -b[bk.PZ])
        if follow:
            c1, c2, c3, c4 = controller_update(c, ck, ps, pk, xs, xk, b, h)
        body_step(b, bk_, c1, c2, c3, c4, wn, we, wd, h)


@kernel
def batch_ticks(
    b: np.ndarray, bk_: np.ndarray, c: np.ndarray, ck: np.ndarray, ps: np.ndarray, pk: np.ndarray,
    xs: np.ndarray, xk: np.ndarray, steady: np.ndarray, gusts: np.ndarray, n_gusts: np.ndarray,
    table: np.ndarray, table_at: np.ndarray, intensity: np.ndarray, windy: np.ndarray, first: np.ndarray,
    end: np.ndarray, h: np.ndarray, offset: np.ndarray, follow: np.ndarray, idle: np.ndarray,
) -> None:  # fmt: skip
    """:func:`vehicle_ticks` for every row ``i`` (vehicle ``i``'s turbulence table is rows
    ``table_at[i] .. table_at[i + 1] - 1`` of ``table``)."""
    for i in range(b.shape[0]):
        vehicle_ticks(
            b[i], bk_[i], c[i], ck[i], ps[i], pk[i], xs[i], xk[i], steady[i], gusts[i, : n_gusts[i]],
            table[table_at[i] : table_at[i + 1]], intensity[i], windy[i], first[i], end[i], h[i], offset[i],
            follow[i], idle[i],
        )  # fmt: skip


class VehicleBatch:
    """N vehicles stepped together: their states and constants become rows of shared arrays (each
    vehicle object keeps working on its row: setpoints, parameters, telemetry), and :meth:`step` advances
    them all with one call of :func:`batch_ticks`."""

    def __init__(self, vehicles: list[Vehicle]) -> None:
        self.vehicles = list(vehicles)
        n = len(self.vehicles)
        self.body = np.zeros((n, BODY_SIZE))
        self.body_k = np.zeros((n, BODY_CONSTANTS))
        self.ctrl = np.zeros((n, CONTROLLER_SIZE))
        self.ctrl_k = np.zeros((n, CONTROLLER_CONSTANTS))
        self.psc = np.zeros((n, PSC_SIZE))
        self.psc_k = np.zeros((n, PSC_CONSTANTS))
        self.px4 = np.zeros((n, PX4_SIZE))
        self.px4_k = np.zeros((n, PX4_CONSTANTS))
        for i, v in enumerate(self.vehicles):
            v.physics.rehome(self.body[i], self.body_k[i])
            v.controller.rehome(self.ctrl[i], self.ctrl_k[i])
            if v.controller.psc is not None:
                v.controller.psc.rehome(self.psc[i], self.psc_k[i])
            else:
                self.psc[i], self.psc_k[i] = v.controller._psc_state, v.controller._psc_constants
            v.controller._psc_state, v.controller._psc_constants = self.psc[i], self.psc_k[i]
            if v.controller.px4 is not None:
                v.controller.px4.rehome(self.px4[i], self.px4_k[i])
            else:
                self.px4[i], self.px4_k[i] = v.controller._px4_state, v.controller._px4_constants
            v.controller._px4_state, v.controller._px4_constants = self.px4[i], self.px4_k[i]
        winds = [v.wind or _CALM for v in self.vehicles]
        self.windy = np.array([v.wind is not None for v in self.vehicles])
        self.steady = np.array([w.steady for w in winds]).reshape(n, 3)
        self.intensity = np.array([w.intensity for w in winds], dtype=float)
        self.n_gusts = np.array([w.gust_table.shape[0] for w in winds], dtype=np.int64)
        self.gusts = np.zeros((n, max(1, int(self.n_gusts.max(initial=0))), 5))
        for i, w in enumerate(winds):
            self.gusts[i, : self.n_gusts[i]] = w.gust_table
        self._tables: list[np.ndarray] = []
        self._table = np.zeros((0, 3))
        self._table_at = np.zeros(n + 1, dtype=np.int64)

    def _wind_table(self) -> tuple[np.ndarray, np.ndarray]:
        """Every vehicle's turbulence table in one array (rebuilt when one has grown)."""
        tables = [(v.wind or _CALM).table for v in self.vehicles]
        if len(tables) != len(self._tables) or any(
            a is not b for a, b in zip(tables, self._tables, strict=True)
        ):
            self._tables = tables
            self._table = np.ascontiguousarray(np.concatenate(tables))
            self._table_at = np.cumsum([0] + [t.shape[0] for t in tables]).astype(np.int64)
        return self._table, self._table_at

    def step(self, dt: float | Sequence[float]) -> None:
        """Advance every vehicle by ``dt`` seconds (one for all, or one each), as :meth:`Vehicle.step`."""
        n = len(self.vehicles)
        dts = [dt] * n if isinstance(dt, float | int) else list(dt)
        first = np.empty(n, dtype=np.int64)
        end = np.empty(n, dtype=np.int64)
        h = np.empty(n)
        offset = np.empty(n)
        follow = np.empty(n, dtype=np.bool_)
        idle = np.empty(n)
        for i, v in enumerate(self.vehicles):
            first[i], end[i], h[i] = v._ticks_to(dts[i])
            offset[i], follow[i], idle[i] = v.wind_time_offset, v.follows, v.idle
        table, table_at = self._wind_table()
        batch_ticks(
            self.body, self.body_k, self.ctrl, self.ctrl_k, self.psc, self.psc_k, self.px4, self.px4_k,
            self.steady, self.gusts, self.n_gusts, table, table_at, self.intensity, self.windy, first, end, h,
            offset, follow, idle,
        )  # fmt: skip
