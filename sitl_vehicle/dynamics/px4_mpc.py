"""PX4-style multicopter position control of an offboard setpoint: position P, velocity PID, and PX4's
mapping of the acceleration it asks for to a thrust direction.  Deterministic, no I/O.

A model of what PX4 documents of its multicopter position controller (parameter names and defaults are
PX4 v1.15's; ``sitl_vehicle.autopilot.params`` tables them) and of what PX4 SIH's own flight logs show
of it (``bench/guided_response.py --targets px4 --save DIR``: ULog topics trajectory_setpoint,
vehicle_local_position_setpoint, vehicle_local_position).  It is not PX4's code.  Per controller step
``dt``, with the offboard setpoint ``(p_s, v_s, a_s)`` and the vehicle's ``(p, v, a)``:

0. **Estimate.**  PX4 flies, and reports, its estimator's state, not the airframe's: the loops below act
   on the estimate of ``px4_estimator.py`` (its position leads the airframe by EKF2_GPS_DELAY times
   the speed), and the force they ask is applied as the estimator's heading error turns it.
1. **Held setpoint.**  The setpoint is used as it came until the next one replaces it, not propagated
   between messages (in PX4's logs the position its controller uses is constant between two setpoints
   and takes the next one at its next cycle): at 50 Hz the position reference trails a moving setpoint
   by half a period on average.  A velocity-only setpoint (``p_s`` None) leaves out the position loop.
2. **Position P** (MPC_XY_P, MPC_Z_P): ``v_r = v_s + K_p (p_s - p)``.  Horizontally the norm is limited
   to MPC_XY_VEL_MAX with the feed-forward first: the correction is cut to what the limit leaves of it
   along its own direction.  Vertically clamped to MPC_Z_VEL_MAX_UP / MPC_Z_VEL_MAX_DN.
3. **Velocity PID** (MPC_XY_VEL_P_ACC / I_ACC / D_ACC, MPC_Z_VEL_P_ACC / I_ACC / D_ACC):
   ``a_r = a_s + K_v e + I - K_d a_f`` with ``e = v_r - v`` and ``a_f`` the measured acceleration
   low-passed at MPC_VELD_LP.  The D term damps the vehicle's own acceleration, so while the vehicle
   follows an acceleration fed forward it takes ``K_d`` of it back (PX4 SIH's logs: -0.40 m/s^2 while
   accelerating at 2 m/s^2, +0.40 while braking); P and I make that up, late.  No drag model: in a
   steady cruise the integrator holds the drag that is not fed forward.
4. **Thrust direction** (MPC_ACC_DECOUPLE, MPC_TILTMAX_AIR).  With the decoupling (PX4's default) the tilt
   is that of the horizontal acceleration against g alone, ``atan(|a_r,h| / g)``, and the collective is
   what the vertical acceleration needs at that tilt, so the rotors push ``m a_r,h (g - a_r,z) / g``
   horizontally (``a_r,z`` NED, down positive): more than asked while the vertical acceleration is
   upwards, less while it is downwards (a descent fed its drag forward).  Without it the thrust is along
   ``(a_r,h, a_r,z - g)``.  The tilt is limited to MPC_TILTMAX_AIR (``|a_r,h|`` to ``g tan`` of it,
   decoupled), the collective to MPC_THR_MIN..MPC_THR_MAX of the airframe's full thrust, the vertical part
   first.  The hover thrust PX4 scales by is its hover thrust estimate, within 2 % of the truth on PX4
   SIH: the model uses the airframe's weight.
5. **Anti-windup.**  Horizontally a tracking anti-windup: while the horizontal acceleration the limits and
   the decoupled tilt let through, ``a_out,h``, is less than asked, the integrator integrates ``e - (2 /
   K_v) (a_r,h - a_out,h)`` instead of ``e`` (PX4's design: a tracking time of half the integral time);
   more than asked (an upward acceleration, decoupled) changes nothing.  Vertically the integrator stops
   while the collective is at a limit, and its output stays within g.

The result is the NED force ``f`` (N) of step 4, within the tilt and thrust limits, turned by the
estimator's heading error (step 0); the caller turns it into an attitude.

The loops are compiled kernels (``network.jit.kernel``) on the control's state in one float array
(``P_*`` indices: the integrators, the D term's filter, the estimator's heading error and noise state)
and its parameters in another (:func:`px4_constants`); :class:`Px4PositionControl` holds them for one
vehicle, ``sitl_vehicle.dynamics.vehicle.VehicleBatch`` in rows for a fleet.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from network.jit import kernel
from sitl_vehicle.dynamics import px4_estimator as est


@dataclass(frozen=True)
class Px4McParams:
    """PX4's multicopter position-control parameters in SI units (defaults: PX4 v1.15's)."""

    xy_p: float = 0.95  # MPC_XY_P, 1/s
    xy_vel_p: float = 1.8  # MPC_XY_VEL_P_ACC, 1/s
    xy_vel_i: float = 0.4  # MPC_XY_VEL_I_ACC, 1/s^2
    xy_vel_d: float = 0.2  # MPC_XY_VEL_D_ACC, 1
    z_p: float = 1.0  # MPC_Z_P, 1/s
    z_vel_p: float = 4.0  # MPC_Z_VEL_P_ACC, 1/s
    z_vel_i: float = 2.0  # MPC_Z_VEL_I_ACC, 1/s^2
    z_vel_d: float = 0.0  # MPC_Z_VEL_D_ACC, 1
    vel_deriv_hz: float = 5.0  # MPC_VELD_LP, Hz: low-pass of the measured acceleration (D term)
    xy_vel_max: float = 12.0  # MPC_XY_VEL_MAX, m/s
    z_vel_max_up: float = 3.0  # MPC_Z_VEL_MAX_UP, m/s
    z_vel_max_down: float = 1.5  # MPC_Z_VEL_MAX_DN, m/s
    acc_decouple: bool = True  # MPC_ACC_DECOUPLE: tilt for the horizontal acceleration against g alone
    tilt_max: float = math.radians(45.0)  # MPC_TILTMAX_AIR, rad
    thr_min: float = 0.12  # MPC_THR_MIN, fraction of the full collective thrust
    thr_max: float = 1.0  # MPC_THR_MAX, fraction of the full collective thrust
    gps_delay: float = 0.11  # EKF2_GPS_DELAY, s: the horizontal estimate's lead over the airframe
    seed: int = 1  # MAV_SYS_ID: the vehicle's own draws of its estimator's heading error


#: The state, one float each (flags 0 or 1): the velocity integrators (m/s^2), the low-passed measured
#: acceleration and whether it has a first sample, the diagnostic flag, the filter's coefficient and the
#: step it is for, the estimator's heading error (rad) and its noise generator's state.
PX4_FIELDS = (
    "ix", "iy", "iz", "af_ok", "afx", "afy", "afz", "lean_limited", "lp_dt", "lp_k", "heading_error",
    "noise",
)  # fmt: skip
(P_I, _P_IY, _P_IZ, P_AF_OK, P_AF, _P_AFY, _P_AFZ, P_LEAN_LIMITED, P_LP_DT, P_LP_K, P_HEADING,
 P_NOISE) = range(len(PX4_FIELDS))  # fmt: skip
PX4_SIZE = len(PX4_FIELDS)
#: Indices of :func:`px4_constants`: Px4McParams' fields in order, then the full thrust and gravity.
(K_XY_P, K_XY_VEL_P, K_XY_VEL_I, K_XY_VEL_D, K_Z_P, K_Z_VEL_P, K_Z_VEL_I, K_Z_VEL_D, K_VEL_DERIV_HZ,
 K_XY_VEL_MAX, K_Z_VEL_MAX_UP, K_Z_VEL_MAX_DOWN, K_ACC_DECOUPLE, K_TILT_MAX, K_THR_MIN, K_THR_MAX,
 K_GPS_DELAY, K_SEED, K_FULL_THRUST, K_GRAVITY) = range(20)  # fmt: skip
PX4_CONSTANTS = 20


def px4_constants(params: Px4McParams, full_thrust: float, gravity: float) -> np.ndarray:
    """The parameters as the kernels read them (``K_*``; MPC_ACC_DECOUPLE as 0 or 1)."""
    return np.array([*map(float, dataclasses.astuple(params)), full_thrust, gravity], dtype=float)


@kernel
def limit_xy_feedforward_first(
    ffx: float, ffy: float, cx: float, cy: float, limit: float
) -> tuple[float, float]:
    """``ff + c`` with its norm at most ``limit``, the feed-forward ``ff`` kept first: if ``ff`` alone is
    beyond the limit it is scaled down to it (and ``c`` dropped), else ``c`` is scaled by the largest
    ``k`` in [0, 1] with ``|ff + k c| <= limit``."""
    sx, sy = ffx + cx, ffy + cy
    if sx * sx + sy * sy <= limit * limit:
        return sx, sy
    n = math.hypot(ffx, ffy)
    if n >= limit:
        return ffx * limit / n, ffy * limit / n
    # |ff + k c|^2 = limit^2: k^2 |c|^2 + 2 k ff.c + |ff|^2 - limit^2 = 0, the positive root.
    cc = cx * cx + cy * cy
    b = ffx * cx + ffy * cy
    k = (-b + math.sqrt(b * b + cc * (limit * limit - n * n))) / cc
    return ffx + k * cx, ffy + k * cy


@kernel
def px4_reset(s: np.ndarray) -> None:
    """Zero the integrators and the acceleration filter (on the ground, at arming); the estimator's
    heading error goes on."""
    s[P_I : P_LEAN_LIMITED + 1] = 0.0


@kernel
def px4_update(
    s: np.ndarray, k: np.ndarray, has_pos: bool, psx: float, psy: float, psz: float, vsx: float,
    vsy: float, vsz: float, asx: float, asy: float, asz: float, px: float, py: float, pz: float, vx: float,
    vy: float, vz: float, ax: float, ay: float, az: float, mass: float, dt: float,
) -> tuple[float, float, float]:  # fmt: skip
    """Steps 1-5 of the module docstring: the NED force (N) the rotors must produce for the held setpoint
    ``(ps, vs, as)`` (``has_pos`` False: velocity only) and the vehicle estimated at ``p``, ``v`` with
    measured acceleration ``a``; advances the integrators by ``dt``.  ``s`` the state, ``k``
    :func:`px4_constants`."""
    g = k[K_GRAVITY]
    full = k[K_FULL_THRUST]
    # 2. position P -> velocity reference
    if has_pos:
        cx, cy, cz = k[K_XY_P] * (psx - px), k[K_XY_P] * (psy - py), k[K_Z_P] * (psz - pz)
    else:
        cx = cy = cz = 0.0
    vrx, vry = limit_xy_feedforward_first(vsx, vsy, cx, cy, k[K_XY_VEL_MAX])
    vrz = vsz + cz
    up, down = k[K_Z_VEL_MAX_UP], k[K_Z_VEL_MAX_DOWN]
    vrz = -up if vrz < -up else (down if vrz > down else vrz)
    # 3. velocity PID, D on the low-passed measured acceleration (the filter's coefficient kept per step)
    if dt != s[P_LP_DT]:
        hz = k[K_VEL_DERIV_HZ]
        s[P_LP_DT] = dt
        s[P_LP_K] = 1.0 if hz <= 0.0 else 1.0 - math.exp(-2.0 * math.pi * hz * dt)
    lp = s[P_LP_K]
    if s[P_AF_OK] == 0.0:  # the filter starts at the first sample
        s[P_AF_OK] = 1.0
        s[P_AF], s[P_AF + 1], s[P_AF + 2] = ax, ay, az
    fax = s[P_AF] + lp * (ax - s[P_AF])
    fay = s[P_AF + 1] + lp * (ay - s[P_AF + 1])
    faz = s[P_AF + 2] + lp * (az - s[P_AF + 2])
    s[P_AF], s[P_AF + 1], s[P_AF + 2] = fax, fay, faz
    ex, ey, ez = vrx - vx, vry - vy, vrz - vz
    kv, kd = k[K_XY_VEL_P], k[K_XY_VEL_D]
    arx = asx + kv * ex + s[P_I] - kd * fax
    ary = asy + kv * ey + s[P_I + 1] - kd * fay
    arz = asz + k[K_Z_VEL_P] * ez + s[P_I + 2] - k[K_Z_VEL_D] * faz
    # 4. thrust: collective within its limits (vertical first), tilt within MPC_TILTMAX_AIR
    fz = mass * (arz - g)
    fz_lo, fz_hi = -k[K_THR_MAX] * full, -k[K_THR_MIN] * full
    sat_z = not fz_lo < fz < fz_hi
    fz = fz_lo if fz < fz_lo else (fz_hi if fz > fz_hi else fz)
    ah = math.hypot(arx, ary)
    if k[K_ACC_DECOUPLE] != 0.0:  # tilt atan(a_h / g) whatever the vertical: horizontal force |f_z| a_h / g
        ah_max = g * math.tan(k[K_TILT_MAX])
        scale = -fz / (mass * g)
    else:
        ah_max = -fz / mass * math.tan(k[K_TILT_MAX])
        scale = 1.0
    ah_out = min(ah, ah_max)
    t_max = k[K_THR_MAX] * full
    fh_max = math.sqrt(max(0.0, t_max * t_max - fz * fz))
    ah_out = min(ah_out, fh_max / (mass * scale)) if scale > 0.0 else 0.0
    r = ah_out / ah if ah > 0.0 else 1.0
    fx, fy = mass * scale * r * arx, mass * scale * r * ary
    # 5. integrators: tracking anti-windup horizontally when less is produced than asked
    produced = r * scale
    s[P_LEAN_LIMITED] = 1.0 if r < 1.0 else 0.0
    if produced < 1.0 and kv > 0.0:
        kaw = 2.0 / kv * (1.0 - produced)
        ex -= kaw * arx
        ey -= kaw * ary
    s[P_I] += k[K_XY_VEL_I] * ex * dt
    s[P_I + 1] += k[K_XY_VEL_I] * ey * dt
    if not sat_z:
        i = s[P_I + 2] + k[K_Z_VEL_I] * ez * dt
        s[P_I + 2] = -g if i < -g else (g if i > g else i)
    return fx, fy, fz


@kernel
def px4_as_flown(s: np.ndarray, fx: float, fy: float, ax: float, ay: float, dt: float) -> tuple[float, float]:
    """The horizontal force the rotors give when ``(fx, fy)`` is asked (the estimator's heading error
    turns it, ``px4_estimator.as_flown``) of an airframe accelerating at ``(ax, ay)``; advances the
    heading error by ``dt`` (``px4_estimator.heading_step``)."""
    psi = s[P_HEADING]
    u, noise = est.uniform(s[P_NOISE])
    s[P_NOISE] = noise
    s[P_HEADING] = est.heading_step(psi, ax, ay, dt, u)
    return est.as_flown(psi, fx, fy)


@kernel
def px4_control(
    s: np.ndarray, k: np.ndarray, has_pos: bool, psx: float, psy: float, psz: float, vsx: float,
    vsy: float, vsz: float, asx: float, asy: float, asz: float, px: float, py: float, pz: float, vx: float,
    vy: float, vz: float, ax: float, ay: float, az: float, mass: float, dt: float,
) -> tuple[float, float, float, float]:  # fmt: skip
    """The module docstring's steps 0-5 for the airframe at ``p``, ``v``, ``a`` (NED): the force (N) as
    the rotors give it, and the heading error (rad) the airframe is turned by from the attitude the
    autopilot asks.  ``s`` the state, ``k`` :func:`px4_constants`."""
    epx, epy, epz, evx, evy, evz = est.estimate(k[K_GPS_DELAY], px, py, pz, vx, vy, vz, ax, ay)
    fx, fy, fz = px4_update(
        s, k, has_pos, psx, psy, psz, vsx, vsy, vsz, asx, asy, asz, epx, epy, epz, evx, evy, evz, ax, ay, az,
        mass, dt,
    )  # fmt: skip
    psi = s[P_HEADING]
    fx, fy = px4_as_flown(s, fx, fy, ax, ay, dt)
    return fx, fy, fz, psi


def _pfield(i: int) -> property:
    return property(lambda self: float(self.state[i]), lambda self, x: self.state.__setitem__(i, float(x)))


class Px4PositionControl:
    """The loops of the module docstring for an airframe of ``full_thrust`` N (all rotors at full
    command), for one vehicle.  ``state`` and ``constants`` are its arrays (the fleet may hand it rows
    of its own, :meth:`rehome`); the integrators read as floats ``ix``, ``iy``, ``iz``, the estimator's
    heading error as ``heading_error``."""

    def __init__(
        self, params: Px4McParams | None = None, full_thrust: float = 20.0, gravity: float = 9.80665
    ) -> None:
        q = params or Px4McParams()
        self.full_thrust = full_thrust
        self.gravity = gravity
        self.state = np.zeros(PX4_SIZE)
        self.constants = np.zeros(PX4_CONSTANTS)
        self.state[P_HEADING] = est.initial_heading_error(q.seed)
        self.state[P_NOISE] = est.noise_seed(q.seed)
        self.params = q

    @property
    def params(self) -> Px4McParams:
        """The parameters; a new set takes effect at the next update (the estimator's draws go on)."""
        return self._params

    @params.setter
    def params(self, params: Px4McParams) -> None:
        self._params = params
        self.constants[:] = px4_constants(params, self.full_thrust, self.gravity)
        self.state[P_LP_DT] = -1.0  # the filter's coefficient is recomputed at the next update

    def rehome(self, state_row: np.ndarray, constants_row: np.ndarray) -> None:
        """Keep the state and parameters in these rows (a fleet's arrays) from now on."""
        state_row[:], constants_row[:] = self.state, self.constants
        self.state, self.constants = state_row, constants_row

    @property
    def lean_limited(self) -> bool:
        """The tilt or thrust limit cut the horizontal force at the last update (diagnostic)."""
        return bool(self.state[P_LEAN_LIMITED])

    def reset(self) -> None:
        """Zero the integrators and the acceleration filter (:func:`px4_reset`)."""
        px4_reset(self.state)

    def estimate(
        self, p: tuple[float, float, float], v: tuple[float, float, float], a: tuple[float, float, float]
    ) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """The estimated position and velocity of an airframe at ``p`` with ``v``, ``a``
        (``px4_estimator.estimate``)."""
        e = est.estimate(float(self.constants[K_GPS_DELAY]), *map(float, p), *map(float, v), float(a[0]),
                         float(a[1]))  # fmt: skip
        return (e[0], e[1], e[2]), (e[3], e[4], e[5])

    def as_flown(self, fx: float, fy: float, ax: float, ay: float, dt: float) -> tuple[float, float]:
        """The force the rotors give for ``(fx, fy)`` asked, the heading error advanced
        (:func:`px4_as_flown`)."""
        return px4_as_flown(self.state, float(fx), float(fy), float(ax), float(ay), float(dt))

    def update(
        self,
        ps: tuple[float, float, float] | None,
        vs: tuple[float, float, float],
        as_: tuple[float, float, float],
        p: tuple[float, float, float],
        v: tuple[float, float, float],
        a: tuple[float, float, float],
        mass: float,
        dt: float,
    ) -> tuple[float, float, float]:
        """The NED force (N) the rotors must produce for the held setpoint ``(ps, vs, as_)`` (``ps``
        None: velocity only) and the vehicle estimated at ``p``, ``v`` with measured acceleration ``a``
        (:func:`px4_update`)."""
        x, y, z = (0.0, 0.0, 0.0) if ps is None else ps
        return px4_update(
            self.state, self.constants, ps is not None, float(x), float(y), float(z), *map(float, vs),
            *map(float, as_), *map(float, p), *map(float, v), *map(float, a), float(mass), float(dt),
        )  # fmt: skip


for _name, _i in (("ix", P_I), ("iy", P_I + 1), ("iz", P_I + 2), ("heading_error", P_HEADING)):
    setattr(Px4PositionControl, _name, _pfield(_i))
