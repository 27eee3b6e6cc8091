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

The result is the NED force ``f`` (N) of step 4, within the tilt and thrust limits; the caller turns it
into an attitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl_vehicle.dynamics.px4_estimator import Px4Estimator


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


class Px4PositionControl:
    """The loops of the module docstring for an airframe of ``full_thrust`` N (all rotors at full
    command); :meth:`update` once per controller step."""

    def __init__(
        self, params: Px4McParams | None = None, full_thrust: float = 20.0, gravity: float = 9.80665
    ) -> None:
        q = params or Px4McParams()
        self.estimator = Px4Estimator(q.gps_delay, q.seed)
        self.params = q
        self.full_thrust = full_thrust
        self.gravity = gravity
        self._lp_dt: float | None = None
        self._lp_hz: float | None = None
        self._lp_k = 1.0
        self.reset()

    @property
    def params(self) -> Px4McParams:
        """The parameters; a new set takes effect at the next :meth:`update` (the estimator's draws go on)."""
        return self._params

    @params.setter
    def params(self, params: Px4McParams) -> None:
        self._params = params
        self.estimator.gps_delay = params.gps_delay

    def reset(self) -> None:
        """Zero the integrators and the acceleration filter (on the ground, at arming)."""
        self.ix = self.iy = self.iz = 0.0  # velocity integrators, m/s^2
        self.af: tuple[float, float, float] | None = None  # low-passed measured acceleration, m/s^2
        self.lean_limited = False  # the tilt or thrust limit cut the horizontal force (diagnostic)

    def _lowpass(self, dt: float) -> float:
        """Coefficient of the D term's low-pass at step ``dt`` (kept until ``dt`` or MPC_VELD_LP change)."""
        hz = self.params.vel_deriv_hz
        if dt != self._lp_dt or hz != self._lp_hz:
            self._lp_dt, self._lp_hz = dt, hz
            self._lp_k = 1.0 if hz <= 0.0 else 1.0 - math.exp(-2.0 * math.pi * hz * dt)
        return self._lp_k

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
        None: velocity only) and the vehicle estimated at ``p``, ``v`` with measured acceleration ``a``;
        advances the integrators by ``dt``."""
        q = self.params
        g = self.gravity
        # 2. position P -> velocity reference
        if ps is not None:
            cx, cy, cz = q.xy_p * (ps[0] - p[0]), q.xy_p * (ps[1] - p[1]), q.z_p * (ps[2] - p[2])
        else:
            cx = cy = cz = 0.0
        vrx, vry = limit_xy_feedforward_first(vs[0], vs[1], cx, cy, q.xy_vel_max)
        vrz = vs[2] + cz
        vrz = -q.z_vel_max_up if vrz < -q.z_vel_max_up else min(vrz, q.z_vel_max_down)
        # 3. velocity PID, D on the low-passed measured acceleration
        k = self._lowpass(dt)
        f = self.af or a
        f = self.af = (f[0] + k * (a[0] - f[0]), f[1] + k * (a[1] - f[1]), f[2] + k * (a[2] - f[2]))
        ex, ey, ez = vrx - v[0], vry - v[1], vrz - v[2]
        arx = as_[0] + q.xy_vel_p * ex + self.ix - q.xy_vel_d * f[0]
        ary = as_[1] + q.xy_vel_p * ey + self.iy - q.xy_vel_d * f[1]
        arz = as_[2] + q.z_vel_p * ez + self.iz - q.z_vel_d * f[2]
        # 4. thrust: collective within its limits (vertical first), tilt within MPC_TILTMAX_AIR
        fz = mass * (arz - g)
        fz_lo, fz_hi = -q.thr_max * self.full_thrust, -q.thr_min * self.full_thrust
        sat_z = not fz_lo < fz < fz_hi
        fz = fz_lo if fz < fz_lo else (fz_hi if fz > fz_hi else fz)
        ah = math.hypot(arx, ary)
        if q.acc_decouple:  # tilt atan(a_h / g) whatever the vertical: horizontal force |f_z| a_h / g
            ah_max = g * math.tan(q.tilt_max)
            scale = -fz / (mass * g)
        else:
            ah_max = -fz / mass * math.tan(q.tilt_max)
            scale = 1.0
        ah_out = min(ah, ah_max)
        fh_max = math.sqrt(max(0.0, (q.thr_max * self.full_thrust) ** 2 - fz * fz))
        ah_out = min(ah_out, fh_max / (mass * scale)) if scale > 0.0 else 0.0
        r = ah_out / ah if ah > 0.0 else 1.0
        fx, fy = mass * scale * r * arx, mass * scale * r * ary
        # 5. integrators: tracking anti-windup horizontally when less is produced than asked
        produced = r * scale
        self.lean_limited = r < 1.0
        if produced < 1.0 and q.xy_vel_p > 0.0:
            kaw = 2.0 / q.xy_vel_p * (1.0 - produced)
            ex -= kaw * arx
            ey -= kaw * ary
        self.ix += q.xy_vel_i * ex * dt
        self.iy += q.xy_vel_i * ey * dt
        if not sat_z:
            i = self.iz + q.z_vel_i * ez * dt
            self.iz = -g if i < -g else (g if i > g else i)
        return fx, fy, fz
