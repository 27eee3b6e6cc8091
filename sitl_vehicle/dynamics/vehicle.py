"""The simulated vehicle: physics + flight controller + wind behind one small facade.

``Vehicle.step(dt)`` advances in fixed sub-steps of ``1 / rate_hz`` (the physics and every controller loop
run once per sub-step), carrying the remainder, so any sequence of small or uneven ``dt`` adds up exactly:
after requested time ``T`` exactly ``floor(T * rate_hz)`` sub-steps have run.

Frames: local NED metres relative to the vehicle's home (its start point on the ground, ``z = 0``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sitl_vehicle.dynamics.airframe import Airframe
from sitl_vehicle.dynamics.controller import ControllerGains, ControllerLimits, FlightController, wrap_pi
from sitl_vehicle.dynamics.guided_psc import GuidedPositionControl, PscParams
from sitl_vehicle.dynamics.physics import QuadPhysics, euler_from_quaternion
from sitl_vehicle.dynamics.px4_mpc import Px4McParams, Px4PositionControl
from sitl_vehicle.dynamics.wind import WindModel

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

    def step(self, dt: float) -> None:
        """Advance physics and controller by ``dt`` seconds (>= 0) in fixed sub-steps."""
        if not (math.isfinite(dt) and dt >= 0.0):
            raise ValueError(f"dt must be finite and >= 0, got {dt!r}")
        self._time += dt
        target = int(self._time * self.rate_hz + 1e-6)
        h = 1.0 / self.rate_hz
        phys, ctrl, wind = self.physics, self.controller, self.wind
        follow = self.motors_armed and self.setpoint is not None
        idle = self.airframe.spin_armed if self.motors_armed else 0.0
        offset = self.wind_time_offset
        wn = we = wd = 0.0
        c1 = c2 = c3 = c4 = idle
        for tick in range(self._ticks, target):
            if wind is not None:
                wn, we, wd = wind.sample(tick * h + offset, -phys.pz)
            if follow:
                c1, c2, c3, c4 = ctrl.update(phys, h)
            phys.step(c1, c2, c3, c4, wn, we, wd, h)
        self._ticks = max(self._ticks, target)

    def set_motors_armed(self, armed: bool) -> None:
        """Armed: motors spin (idle until thrust is needed); disarmed: motors off (a flying vehicle falls)."""
        if armed and not self.motors_armed:
            self.controller.reset()
        self.motors_armed = bool(armed)

    def set_setpoint(self, sp: Setpoint) -> None:
        """Follow ``sp`` from now on (held, and propagated, until replaced); ValueError on bad values."""
        pos, vel, acc = _vec3("pos", sp.pos), _vec3("vel", sp.vel), _vec3("acc", sp.acc)
        yaw, yaw_rate = _scalar("yaw", sp.yaw), _scalar("yaw_rate", sp.yaw_rate)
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

    @property
    def position_ned(self) -> np.ndarray:
        """The position the autopilot reports and controls: the airframe's, or PX4's estimate of it
        (``px4_estimator.py``)."""
        b = self.physics
        px4 = self.controller.px4
        if px4 is not None:
            est = px4.estimator.estimate((b.px, b.py, b.pz), (b.vx, b.vy, b.vz), (b.ax, b.ay, b.az))
            return np.array(est[0])
        return np.array([b.px, b.py, b.pz])

    @property
    def velocity_ned(self) -> np.ndarray:
        """The velocity the autopilot reports and controls (see :attr:`position_ned`)."""
        b = self.physics
        px4 = self.controller.px4
        if px4 is not None:
            est = px4.estimator.estimate((b.px, b.py, b.pz), (b.vx, b.vy, b.vz), (b.ax, b.ay, b.az))
            return np.array(est[1])
        return np.array([b.vx, b.vy, b.vz])

    @property
    def acceleration_ned(self) -> np.ndarray:
        b = self.physics
        return np.array([b.ax, b.ay, b.az])

    @property
    def quaternion(self) -> np.ndarray:
        b = self.physics
        return np.array([b.qw, b.qx, b.qy, b.qz])

    @property
    def euler(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) rad, as the autopilot reports them (PX4's heading is its estimate's,
        ``px4_estimator.py``)."""
        b = self.physics
        roll, pitch, yaw = euler_from_quaternion(b.qw, b.qx, b.qy, b.qz)
        px4 = self.controller.px4
        if px4 is not None:
            yaw = wrap_pi(yaw - px4.estimator.heading_error)
        return roll, pitch, yaw

    @property
    def angular_velocity(self) -> np.ndarray:
        b = self.physics
        return np.array([b.p, b.q, b.r])

    @property
    def motor_outputs(self) -> np.ndarray:
        """The four motors' (lagged) commands, 0..1."""
        b = self.physics
        return np.array([b.m1, b.m2, b.m3, b.m4])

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
