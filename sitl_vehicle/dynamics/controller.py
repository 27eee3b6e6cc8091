"""Cascaded multicopter flight controller: position -> velocity -> thrust vector -> attitude -> rate -> mixer.

One :meth:`FlightController.update` per physics step (deterministic, no I/O), on plain floats for speed.
The velocity-only mode (no position) tracks ``v_r`` directly.

* Reference: the held setpoint is propagated kinematically from the moment it was set, as ArduCopter's
  guided mode does with a position+velocity+acceleration target (``p_r = p + v s + a s^2 / 2``,
  ``v_r = v + a s``, ``s`` = time since the setpoint), so a 50 Hz stream gives a smooth reference.
* Position P:       ``v_c = v_r + Kp (p_r - p)`` near the reference, ArduPilot's square-root law far from it
  (braking at half the acceleration limit), horizontal speed and vertical up/down limits.
* Velocity PI:      ``a_c = a_r + Kv (v_c - v) + I + D(v_c)/m``, ``I' = Ki (v_c - v)``, ``D`` the airframe's
  drag model (a feed-forward of the still-air drag at the commanded velocity); the integrator is clamped
  and frozen while the output saturates (anti-windup); ``|a_c|`` limited horizontally and vertically.
* Loop rates:       the outer loops (reference to desired attitude) run every ``outer_divider``-th step
  (200 Hz at 400 Hz), attitude, rate and mixer every step, as PX4 splits its position and rate loops.
* Thrust vector:    ``f = m (a_c - g e_z)`` (NED), vertical component kept first: the horizontal part is
  scaled down to the tilt limit.  Collective thrust = ``f`` projected on the current body ``-z`` axis.
* Attitude:         desired body z = ``-f/|f|`` with the reference heading; PX4's reduced-attitude law
  (tilt first, yaw error weighted by ``Kyaw / Krp`` and by ``cos^8`` of the tilt error, so that a heading
  step made while the tilt is far off waits for the tilt: a 180 deg yaw step at full lean overshoots the
  tilt limit by 6 deg instead of 14), ``w_c = Krp * 2 vec(q^-1 q_d)`` + yaw-rate feed-forward, limited.
* Body rate PID:    ``alpha = Kp e + I - Kd dw/dt`` (D on the measured rate, low-pass filtered),
  torque ``= J alpha + w x J w``; integrator clamped and frozen while the mixer saturates.
* Mixer (X quad):   per-motor thrusts from collective and torques; on saturation roll/pitch are kept first
  (scaled only if they alone exceed the motor range), the collective is shifted to fit them, and the yaw
  torque gets what room is left.  Thrusts become commands through the inverse thrust curve.
* On the ground (``landed``) with no demand to climb, the motors idle and the integrators are reset.

With ArduCopter's position control (``guided_psc.py``) or PX4's (``px4_mpc.py``, the setpoint held as it
came, not propagated) in place of the reference, position and velocity loops, the force they give goes
through the thrust-vector and attitude stages above.

The update is a compiled kernel (:func:`controller_update`, ``network.jit.kernel``) on the controller's
state in one float array (``C_*`` indices) and its flattened gains, limits and airframe constants in
another (``K_*``), with the position control's arrays beside them; :class:`FlightController` holds them
for one vehicle,
``sitl_vehicle.dynamics.vehicle.VehicleBatch`` in rows for a fleet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from network.jit import kernel
from sitl_vehicle.dynamics import guided_psc as psc_k
from sitl_vehicle.dynamics import physics as bk
from sitl_vehicle.dynamics import px4_mpc as px4_k
from sitl_vehicle.dynamics.airframe import Airframe
from sitl_vehicle.dynamics.guided_psc import GuidedPositionControl
from sitl_vehicle.dynamics.physics import QuadPhysics
from sitl_vehicle.dynamics.px4_mpc import Px4PositionControl


@dataclass(frozen=True)
class ControllerGains:
    """Loop gains (SI units; accelerations per unit error)."""

    pos_p_xy: float = 1.5  # 1/s, (m/s) per m
    pos_p_z: float = 1.5  # 1/s
    vel_p_xy: float = 3.5  # 1/s, (m/s^2) per (m/s)
    vel_i_xy: float = 0.5  # 1/s^2
    vel_p_z: float = 5.0  # 1/s
    vel_i_z: float = 1.0  # 1/s^2
    vel_i_limit: float = 3.0  # m/s^2, bound of each velocity integrator's output
    drag_ff: float = 1.0  # 1, share of the airframe's drag model fed forward at the commanded velocity
    att_p_rp: float = 8.0  # 1/s, (rad/s) per rad of tilt error
    att_p_yaw: float = 3.0  # 1/s, (rad/s) per rad of heading error
    rate_p_rp: float = 20.0  # 1/s, (rad/s^2) per (rad/s)
    rate_i_rp: float = 10.0  # 1/s^2
    rate_d_rp: float = 0.3  # 1, (rad/s^2) per (rad/s^2)
    rate_p_yaw: float = 8.0  # 1/s
    rate_i_yaw: float = 2.0  # 1/s^2
    rate_i_limit: float = 10.0  # rad/s^2, bound of each rate integrator's output
    rate_d_cutoff_hz: float = 30.0  # Hz, low-pass of the measured angular acceleration


@dataclass(frozen=True)
class ControllerLimits:
    """Kinematic and attitude limits."""

    max_speed_xy: float = 12.0  # m/s
    max_speed_up: float = 5.0  # m/s (climb)
    max_speed_down: float = 3.0  # m/s (descent)
    max_accel_xy: float = 6.0  # m/s^2, commanded horizontal acceleration
    max_accel_z: float = 5.0  # m/s^2, commanded vertical acceleration (either way)
    max_tilt: float = math.radians(40.0)  # rad, from level
    max_rate_rp: float = math.radians(220.0)  # rad/s, roll and pitch rate commands
    max_rate_yaw: float = math.radians(90.0)  # rad/s
    min_thrust_ratio: float = 0.1  # 1, collective floor as a fraction of the weight


#: The controller's state, one float each (flags 0 or 1): integrators, the rate history, the outer loop's
#: counter, thrust vector, desired attitude and shaped thrust direction, the saturation flags, the target.
CONTROLLER_FIELDS = (
    "vi_x", "vi_y", "vi_z", "ri_x", "ri_y", "ri_z", "rates_ok", "p0", "q0", "r0", "d0", "d1", "d2",
    "count", "fx", "fy", "fz", "qdw", "qdx", "qdy", "qdz", "dzx", "dzy", "dzz", "dz_in_ok", "dz_in_x",
    "dz_in_y", "dz_in_z", "saturated_xy", "saturated_mixer", "has_pos", "t_px", "t_py", "t_pz", "t_vx",
    "t_vy", "t_vz", "t_ax", "t_ay", "t_az", "t_yaw", "t_yaw_rate", "age", "lp_dt", "lp_a", "lp_inv_dt",
)  # fmt: skip
(C_VI, _C_VIY, _C_VIZ, C_RI, _C_RIY, _C_RIZ, C_RATES_OK, C_RATES, _C_Q0, _C_R0, _C_D0, _C_D1, _C_D2, C_COUNT,
 C_F, _C_FY, _C_FZ, C_QD, _C_QDX, _C_QDY, _C_QDZ, C_DZ, _C_DZY, _C_DZZ, C_DZ_IN_OK, C_DZ_IN, _C_DZIY, _C_DZIZ,
 C_SAT_XY, C_SAT_MIXER, C_HAS_POS, C_T_POS, _C_TPY, _C_TPZ, C_T_VEL, _C_TVY, _C_TVZ, C_T_ACC, _C_TAY, _C_TAZ,
 C_T_YAW, C_T_YAW_RATE, C_AGE, C_LP_DT, C_LP_A, C_LP_INV_DT) = range(len(CONTROLLER_FIELDS))  # fmt: skip
CONTROLLER_SIZE = len(CONTROLLER_FIELDS)
#: The constants: the outer loops' 22 (``K_O``), the inner loops' 10 (``K_I``), the mixer's 10 (``K_M``),
#: then the airframe's and the loop structure's.
K_O, K_I, K_M = 0, 22, 32
(K_MASS, K_GRAV, K_IX, K_IY, K_IZ, K_LIFTOFF, K_IDLE, K_OUTER_DIVIDER, K_D_CUTOFF_HZ,
 K_HAS_PSC, K_HAS_PX4) = range(42, 53)  # fmt: skip
CONTROLLER_CONSTANTS = 53


@kernel
def _sqrt_gain(d: float, kp: float, accel: float) -> float:
    """Gain of ArduPilot's square-root controller at error ``d``: ``kp`` within ``d_lin = accel / kp^2``,
    else ``sqrt(2 accel (d - d_lin / 2)) / d``: a far target is approached braking at ``accel``."""
    d_lin = accel / (kp * kp)
    if d <= d_lin:
        return kp
    return math.sqrt(2.0 * accel * (d - 0.5 * d_lin)) / d


def wrap_pi(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@kernel
def controller_reset(c: np.ndarray, k: np.ndarray) -> None:
    """Zero the integrators and filters (not the position control's); the outer loop runs next call."""
    c[C_VI : C_RI + 3] = 0.0
    c[C_RATES_OK] = 0.0  # no rate history
    c[C_COUNT] = 0.0
    c[C_F], c[C_F + 1], c[C_F + 2] = 0.0, 0.0, -k[K_MASS] * k[K_GRAV]
    c[C_QD], c[C_QD + 1], c[C_QD + 2], c[C_QD + 3] = 1.0, 0.0, 0.0, 0.0
    c[C_DZ], c[C_DZ + 1], c[C_DZ + 2] = 0.0, 0.0, 1.0  # desired body z axis in NED (third column of R(q_d))
    c[C_DZ_IN_OK] = 0.0  # no ATC_INPUT_TC-shaped thrust direction yet


@kernel
def _quat_from_columns(
    xx: float, xy: float, xz: float, yx: float, yy: float, yz: float, zx: float, zy: float, zz: float
) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) of the rotation matrix with columns x, y, z (Shepperd's method)."""
    # Matrix entries m_ij (row i, column j): column x = (m00, m10, m20), etc.
    m00, m10, m20 = xx, xy, xz
    m01, m11, m21 = yx, yy, yz
    m02, m12, m22 = zx, zy, zz
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        return 0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s
    if m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        return (m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s
    if m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        return (m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s
    s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
    return (m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s


@kernel
def _thrust_and_attitude(
    c: np.ndarray, k: np.ndarray, pk: np.ndarray, fx: float, fy: float, fz: float, sat_xy: bool,
    yaw_r: float, dt: float, sat_z: bool,
) -> tuple[bool, bool]:  # fmt: skip
    """Thrust vector ``f`` (NED force the rotors must give: vertical first, the horizontal part scaled
    down to the tilt limit) and the desired attitude ``q_d``, ``dz`` (body z along ``-f``, heading
    ``yaw_r``; with the position control, the direction first low-passed with time constant ATC_INPUT_TC:
    ``z_s <- z_s + (z - z_s)(1 - exp(-dt / TC))``, renormalised).  Returns the saturation flags."""
    fz_max, tan_tilt = k[K_O + 17], k[K_O + 18]
    if fz > fz_max:
        fz = fz_max
        sat_z = True
    f_h = math.sqrt(fx * fx + fy * fy)
    f_h_max = -fz * tan_tilt
    if f_h > f_h_max:
        r = f_h_max / f_h
        fx *= r
        fy *= r
        sat_xy = True
    c[C_SAT_XY] = 1.0 if sat_xy else 0.0
    c[C_F], c[C_F + 1], c[C_F + 2] = fx, fy, fz
    # Desired attitude: body z along -f, heading yaw_r; y_d = z_d x (cos, sin, 0), x_d = y_d x z_d.
    fn = math.sqrt(fx * fx + fy * fy + fz * fz)
    dzx, dzy, dzz = -fx / fn, -fy / fn, -fz / fn
    if k[K_HAS_PSC] != 0.0 and pk[psc_k.K_INPUT_TC] > 0.0:
        if c[C_DZ_IN_OK] == 0.0:
            c[C_DZ_IN_OK] = 1.0
        else:
            r = 1.0 - math.exp(-dt / pk[psc_k.K_INPUT_TC])
            sx, sy_, sz = c[C_DZ_IN], c[C_DZ_IN + 1], c[C_DZ_IN + 2]
            sx, sy_, sz = sx + r * (dzx - sx), sy_ + r * (dzy - sy_), sz + r * (dzz - sz)
            n = 1.0 / math.sqrt(sx * sx + sy_ * sy_ + sz * sz)
            dzx, dzy, dzz = sx * n, sy_ * n, sz * n
        c[C_DZ_IN], c[C_DZ_IN + 1], c[C_DZ_IN + 2] = dzx, dzy, dzz
    cy, sy = math.cos(yaw_r), math.sin(yaw_r)
    yx, yy, yz = -dzz * sy, dzz * cy, dzx * sy - dzy * cy
    n = 1.0 / math.sqrt(yx * yx + yy * yy + yz * yz)
    yx, yy, yz = yx * n, yy * n, yz * n
    xx, xy, xz = yy * dzz - yz * dzy, yz * dzx - yx * dzz, yx * dzy - yy * dzx
    c[C_QD], c[C_QD + 1], c[C_QD + 2], c[C_QD + 3] = _quat_from_columns(xx, xy, xz, yx, yy, yz, dzx, dzy, dzz)
    c[C_DZ], c[C_DZ + 1], c[C_DZ + 2] = dzx, dzy, dzz
    return sat_xy, sat_z


@kernel
def _outer(
    c: np.ndarray, k: np.ndarray, ps: np.ndarray, pk: np.ndarray, xs: np.ndarray, xk: np.ndarray,
    b: np.ndarray, dt: float,
) -> None:  # fmt: skip
    """Reference -> position -> velocity -> thrust vector ``f`` and desired attitude ``q_d``, ``dz``."""
    kp_xy, acc_xy_half, kp_z, acc_z_half, max_sp_xy, max_up, max_down = (
        k[0],
        k[1],
        k[2],
        k[3],
        k[4],
        k[5],
        k[6],
    )
    lx, qx_, ly, qy_, lz, qz_ = k[7], k[8], k[9], k[10], k[11], k[12]
    kv_xy, kv_z, max_acc_xy, max_acc_z = k[13], k[14], k[15], k[16]
    ki_xy, ki_z, il = k[19], k[20], k[21]
    mass = k[K_MASS]
    s = c[C_AGE]
    c[C_AGE] = s + dt
    ax_r, ay_r, az_r = c[C_T_ACC], c[C_T_ACC + 1], c[C_T_ACC + 2]
    vx0, vy0, vz0 = c[C_T_VEL], c[C_T_VEL + 1], c[C_T_VEL + 2]
    px0, py0, pz0 = c[C_T_POS], c[C_T_POS + 1], c[C_T_POS + 2]
    vx_r, vy_r, vz_r = vx0 + ax_r * s, vy0 + ay_r * s, vz0 + az_r * s
    yaw_r = c[C_T_YAW] + c[C_T_YAW_RATE] * s
    has_pos = c[C_HAS_POS] != 0.0

    if k[K_HAS_PSC] != 0.0:
        s -= pk[psc_k.K_TARGET_DELAY]  # ArduCopter takes a streamed target this much after it was sent
        h = 0.5 * s * s
        fx, fy, fz = psc_k.psc_update(
            ps, pk, has_pos, px0 + vx0 * s + ax_r * h, py0 + vy0 * s + ay_r * h, pz0 + vz0 * s + az_r * h,
            vx0 + ax_r * s, vy0 + ay_r * s, vz0 + az_r * s, ax_r, ay_r, az_r, b[bk.PX], b[bk.PY], b[bk.PZ],
            b[bk.VX], b[bk.VY], b[bk.VZ], b[bk.AZ], mass, dt,
        )  # fmt: skip
        yaw_r = psc_k.psc_yaw(ps, pk, yaw_r, dt)
        _thrust_and_attitude(c, k, pk, fx, fy, fz, ps[psc_k.LEAN_LIMITED] != 0.0, yaw_r, dt, False)
        return
    if k[K_HAS_PX4] != 0.0:  # PX4's, on its estimate, the setpoint held as it came (px4_mpc.py)
        fx, fy, fz, psi = px4_k.px4_control(
            xs, xk, has_pos, px0, py0, pz0, vx0, vy0, vz0, ax_r, ay_r, az_r, b[bk.PX], b[bk.PY], b[bk.PZ],
            b[bk.VX], b[bk.VY], b[bk.VZ], b[bk.AX], b[bk.AY], b[bk.AZ], mass, dt,
        )  # fmt: skip
        # the airframe is turned by the heading error from what the autopilot believes
        lean_limited = xs[px4_k.P_LEAN_LIMITED] != 0.0
        _thrust_and_attitude(c, k, pk, fx, fy, fz, lean_limited, yaw_r + psi, dt, False)
        return

    # Position P -> velocity command, with speed limits.
    if has_pos:
        h = 0.5 * s * s
        epx = px0 + vx0 * s + ax_r * h - b[bk.PX]
        epy = py0 + vy0 * s + ay_r * h - b[bk.PY]
        g = _sqrt_gain(math.sqrt(epx * epx + epy * epy), kp_xy, acc_xy_half)
        vcx = vx_r + g * epx
        vcy = vy_r + g * epy
        epz = pz0 + vz0 * s + az_r * h - b[bk.PZ]
        vcz = vz_r + _sqrt_gain(abs(epz), kp_z, acc_z_half) * epz
    else:
        vcx, vcy, vcz = vx_r, vy_r, vz_r
    sp = math.sqrt(vcx * vcx + vcy * vcy)
    if sp > max_sp_xy:
        g = max_sp_xy / sp
        vcx *= g
        vcy *= g
    vcz = -max_up if vcz < -max_up else (max_down if vcz > max_down else vcz)

    # Drag feed-forward: the airframe's drag at the commanded velocity (still air, heading yaw_r).
    cy, sy = math.cos(yaw_r), math.sin(yaw_r)
    bx, by = cy * vcx + sy * vcy, cy * vcy - sy * vcx
    dbx = (lx + qx_ * abs(bx)) * bx
    dby = (ly + qy_ * abs(by)) * by
    # Velocity PI -> acceleration command, with limits.
    ex, ey, ez = vcx - b[bk.VX], vcy - b[bk.VY], vcz - b[bk.VZ]
    acx = ax_r + kv_xy * ex + c[C_VI] + cy * dbx - sy * dby
    acy = ay_r + kv_xy * ey + c[C_VI + 1] + sy * dbx + cy * dby
    acz = az_r + kv_z * ez + c[C_VI + 2] + (lz + qz_ * abs(vcz)) * vcz
    sat_xy = False
    a_h = math.sqrt(acx * acx + acy * acy)
    if a_h > max_acc_xy:
        g = max_acc_xy / a_h
        acx *= g
        acy *= g
        sat_xy = True
    sat_z = abs(acz) > max_acc_z
    acz = -max_acc_z if acz < -max_acc_z else (max_acc_z if acz > max_acc_z else acz)

    sat_xy, sat_z = _thrust_and_attitude(
        c, k, pk, mass * acx, mass * acy, mass * (acz - k[K_GRAV]), sat_xy, yaw_r, dt, sat_z
    )

    # Velocity integrators: integrate unless the output is saturated (conditional anti-windup).
    if not sat_xy:
        r = ki_xy * dt
        i = c[C_VI] + r * ex
        c[C_VI] = -il if i < -il else (il if i > il else i)
        i = c[C_VI + 1] + r * ey
        c[C_VI + 1] = -il if i < -il else (il if i > il else i)
    if not sat_z:
        i = c[C_VI + 2] + ki_z * ez * dt
        c[C_VI + 2] = -il if i < -il else (il if i > il else i)


@kernel
def mix(
    k: np.ndarray, collective: float, tau_x: float, tau_y: float, tau_z: float
) -> tuple[float, float, float, float, bool]:
    """X-quad mixer with roll/pitch priority; returns the four commands and whether it saturated."""
    t_lo, t_hi, d4, km4, span = k[K_M], k[K_M + 1], k[K_M + 2], k[K_M + 3], k[K_M + 4]
    linear, a, a2, k4, k2 = k[K_M + 5] != 0.0, k[K_M + 6], k[K_M + 7], k[K_M + 8], k[K_M + 9]
    # Roll/pitch share of each motor (motor 2 = -motor 1, motor 4 = -motor 3, see airframe.py).
    r1 = (tau_y - tau_x) / d4
    r3 = (tau_x + tau_y) / d4
    sat = False
    a1, a3 = abs(r1), abs(r3)
    rmax = a1 if a1 > a3 else a3
    if rmax > span:
        g = span / rmax
        r1 *= g
        r3 *= g
        a1 *= g
        a3 *= g
        rmax = span
        sat = True
    base = 0.25 * collective
    lo, hi = t_lo + rmax, t_hi - rmax
    if base < lo:
        base, sat = lo, True
    elif base > hi:
        base, sat = hi, True
    # Yaw: motors 1, 2 get +y, motors 3, 4 get -y; take the largest share that fits.
    y = tau_z / km4
    up, down = t_hi - base, base - t_lo  # room above and below the collective
    if y > 0.0:
        room, other = up - a1, down - a3
    else:
        room, other = down - a1, up - a3
    if other < room:
        room = other
    if abs(y) > room:
        y = math.copysign(room if room > 0.0 else 0.0, y)
        sat = True
    # Inverse thrust curve per motor: c = (sqrt(a^2 + 4 e f) - a) / (2 e), a = 1 - e, f = T / T_max.
    if linear:
        return (
            (base + r1 + y) / t_hi,
            (base - r1 + y) / t_hi,
            (base + r3 - y) / t_hi,
            (base - r3 - y) / t_hi,
            sat,
        )
    return (
        (math.sqrt(a2 + k4 * (base + r1 + y)) - a) * k2,
        (math.sqrt(a2 + k4 * (base - r1 + y)) - a) * k2,
        (math.sqrt(a2 + k4 * (base + r3 - y)) - a) * k2,
        (math.sqrt(a2 + k4 * (base - r3 - y)) - a) * k2,
        sat,
    )


@kernel
def controller_update(
    c: np.ndarray, k: np.ndarray, ps: np.ndarray, pk: np.ndarray, xs: np.ndarray, xk: np.ndarray,
    b: np.ndarray, dt: float,
) -> tuple[float, float, float, float]:  # fmt: skip
    """Motor commands (0..1) for the body state ``b`` now; advances the reference and integrators by
    ``dt``.  ``c``, ``k``: the controller's state and constants; ``ps``, ``pk``: ArduCopter's position
    control's (read only with ``K_HAS_PSC``); ``xs``, ``xk``: PX4's (read only with ``K_HAS_PX4``)."""
    count = int(c[C_COUNT])
    divider = int(k[K_OUTER_DIVIDER])
    if count == 0:
        _outer(c, k, ps, pk, xs, xk, b, dt * divider)
    count += 1
    c[C_COUNT] = 0.0 if count == divider else float(count)
    fx, fy, fz = c[C_F], c[C_F + 1], c[C_F + 2]
    if b[bk.LANDED] != 0.0 and -fz <= k[K_LIFTOFF]:
        controller_reset(c, k)  # the position control's shaped target survives: a climb builds up there
        if k[K_HAS_PSC] != 0.0:
            psc_k.psc_on_ground(ps, b[bk.PX], b[bk.PY], b[bk.PZ])
        if k[K_HAS_PX4] != 0.0:
            px4_k.px4_reset(xs)
        idle = k[K_IDLE]
        return idle, idle, idle, idle
    k_att, yaw_weight, mr, my, kr, kd = k[K_I], k[K_I + 1], k[K_I + 2], k[K_I + 3], k[K_I + 4], k[K_I + 5]
    kr_yaw, ki_rp, ki_yaw, rl = k[K_I + 6], k[K_I + 7], k[K_I + 8], k[K_I + 9]
    if dt != c[C_LP_DT]:
        c[C_LP_DT] = dt
        c[C_LP_A] = 1.0 - math.exp(-2.0 * math.pi * k[K_D_CUTOFF_HZ] * dt)
        c[C_LP_INV_DT] = 1.0 / dt

    qw, qx, qy, qz = b[bk.QW], b[bk.QX], b[bk.QY], b[bk.QZ]
    # Current body z axis in NED (third column of R(q)); collective = f projected on body -z.
    zx = 2.0 * (qx * qz + qw * qy)
    zy = 2.0 * (qy * qz - qw * qx)
    zz = 1.0 - 2.0 * (qx * qx + qy * qy)
    collective = -(fx * zx + fy * zy + fz * zz)
    dw, dx, dy, dz_ = c[C_QD], c[C_QD + 1], c[C_QD + 2], c[C_QD + 3]
    dzx, dzy, dzz = c[C_DZ], c[C_DZ + 1], c[C_DZ + 2]

    # Reduced attitude: shortest rotation taking the current body z to the desired one (world frame).
    cdot = zx * dzx + zy * dzy + zz * dzz
    rw = 0.5 * (1.0 + cdot)
    rw = math.sqrt(rw) if rw > 0.0 else 0.0
    if rw > 1e-3:
        g = 0.5 / rw
        rx, ry, rz = (zy * dzz - zz * dzy) * g, (zz * dzx - zx * dzz) * g, (zx * dzy - zy * dzx) * g
        # qd_red = q_red (x) q
        tw = rw * qw - rx * qx - ry * qy - rz * qz
        tx = rw * qx + rx * qw + ry * qz - rz * qy
        ty = rw * qy - rx * qz + ry * qw + rz * qx
        tz = rw * qz + rx * qy - ry * qx + rz * qw
        # q_mix = qd_red^-1 (x) qd: a pure rotation about body z; weight its angle by Kyaw / Krp.
        mw = tw * dw + tx * dx + ty * dy + tz * dz_
        mz = tw * dz_ - tx * dy + ty * dx - tz * dw
        if mw < 0.0:
            mw, mz = -mw, -mz
        ang = math.atan2(mz, mw) * yaw_weight * math.pow(cdot, 8.0)  # half of the weighted heading error
        ow, oz = math.cos(ang), math.sin(ang)
        dw, dx, dy, dz_ = tw * ow - tz * oz, tx * ow + ty * oz, ty * ow - tx * oz, tz * ow + tw * oz
    # q_e = q^-1 (x) q_d  ->  rate command 2 Krp vec(q_e) (canonical sign).
    ew = qw * dw + qx * dx + qy * dy + qz * dz_
    ex_ = qw * dx - qx * dw - qy * dz_ + qz * dy
    ey_ = qw * dy + qx * dz_ - qy * dw - qz * dx
    ez_ = qw * dz_ - qx * dy + qy * dx - qz * dw
    g = k_att if ew >= 0.0 else -k_att
    # Yaw-rate feed-forward: the world z rate in the body frame, R^T (0, 0, r) = r * (third row of R).
    yr = c[C_T_YAW_RATE]
    wcx = g * ex_ + yr * 2.0 * (qx * qz - qw * qy)
    wcy = g * ey_ + yr * 2.0 * (qy * qz + qw * qx)
    wcz = g * ez_ + yr * zz
    wcx = -mr if wcx < -mr else (mr if wcx > mr else wcx)
    wcy = -mr if wcy < -mr else (mr if wcy > mr else wcy)
    wcz = -my if wcz < -my else (my if wcz > my else wcz)

    # Body-rate PID, D on the low-passed measured angular acceleration.
    p, q, r = b[bk.P], b[bk.Q], b[bk.R]
    a_lp, inv_dt = c[C_LP_A], c[C_LP_INV_DT]
    if c[C_RATES_OK] == 0.0:  # no history (after a reset): no angular acceleration yet
        d0 = d1 = d2 = 0.0
    else:
        p0, q0, r0 = c[C_RATES], c[C_RATES + 1], c[C_RATES + 2]
        d0, d1, d2 = c[C_RATES + 3], c[C_RATES + 4], c[C_RATES + 5]
        d0 += a_lp * ((p - p0) * inv_dt - d0)
        d1 += a_lp * ((q - q0) * inv_dt - d1)
        d2 += a_lp * ((r - r0) * inv_dt - d2)
    c[C_RATES_OK] = 1.0
    c[C_RATES], c[C_RATES + 1], c[C_RATES + 2] = p, q, r
    c[C_RATES + 3], c[C_RATES + 4], c[C_RATES + 5] = d0, d1, d2
    erp, erq, err = wcx - p, wcy - q, wcz - r
    ix, iy, iz = k[K_IX], k[K_IY], k[K_IZ]
    tau_x = ix * (kr * erp + c[C_RI] - kd * d0) + (iz - iy) * q * r
    tau_y = iy * (kr * erq + c[C_RI + 1] - kd * d1) + (ix - iz) * r * p
    tau_z = iz * (kr_yaw * err + c[C_RI + 2]) + (iy - ix) * p * q

    c1, c2, c3, c4, sat = mix(k, collective if collective > 0.0 else 0.0, tau_x, tau_y, tau_z)
    c[C_SAT_MIXER] = 1.0 if sat else 0.0
    if not sat:
        i = c[C_RI] + ki_rp * erp * dt
        c[C_RI] = -rl if i < -rl else (rl if i > rl else i)
        i = c[C_RI + 1] + ki_rp * erq * dt
        c[C_RI + 1] = -rl if i < -rl else (rl if i > rl else i)
        i = c[C_RI + 2] + ki_yaw * err * dt
        c[C_RI + 2] = -rl if i < -rl else (rl if i > rl else i)
    return c1, c2, c3, c4


def _cfield(i: int) -> property:
    return property(lambda self: float(self.state[i]), lambda self, x: self.state.__setitem__(i, float(x)))


class FlightController:
    """The cascade, its integrators and the target it follows (see the module docstring), for one vehicle.

    The outer loops (reference, position, velocity, thrust vector, desired attitude) run on every
    ``outer_divider``-th call, the attitude and rate loops and the mixer on every call.  ``gains`` and
    ``limits`` may be replaced at any time; the kernel reads them flattened into :attr:`constants`.
    :attr:`state` and :attr:`constants` are the controller's arrays (the fleet may hand it rows of its
    own, :meth:`rehome`); the integrators read as floats ``vi_x .. vi_z``, ``ri_x .. ri_z``.
    """

    def __init__(
        self,
        airframe: Airframe | None = None,
        gains: ControllerGains | None = None,
        limits: ControllerLimits | None = None,
        outer_divider: int = 2,
        psc: GuidedPositionControl | None = None,
        px4: Px4PositionControl | None = None,
    ) -> None:
        self.airframe = af = airframe or Airframe()
        if outer_divider < 1:
            raise ValueError(f"outer_divider must be >= 1, got {outer_divider!r}")
        if psc is not None and px4 is not None:
            raise ValueError("one position control at a time: psc or px4")
        self.outer_divider = int(outer_divider)
        #: ArduCopter's position control (``guided_psc.py``) in place of the position and velocity loops
        #: of the cascade, and its attitude input shaping (ATC_INPUT_TC); None = the PX4-like cascade.
        self.psc = psc
        self._psc_state = psc.state if psc is not None else np.zeros(psc_k.PSC_SIZE)
        self._psc_constants = psc.constants if psc is not None else np.zeros(psc_k.PSC_CONSTANTS)
        #: PX4's position control (``px4_mpc.py``) in place of them, fed the setpoint as it came.
        self.px4 = px4
        self._px4_state = px4.state if px4 is not None else np.zeros(px4_k.PX4_SIZE)
        self._px4_constants = px4.constants if px4 is not None else np.zeros(px4_k.PX4_CONSTANTS)
        self.state = np.zeros(CONTROLLER_SIZE)
        self.constants = np.zeros(CONTROLLER_CONSTANTS)
        k = self.constants
        k[K_MASS], k[K_GRAV] = af.mass, af.gravity
        k[K_IX], k[K_IY], k[K_IZ] = af.inertia
        k[K_LIFTOFF] = 1.02 * af.mass * af.gravity  # N, collective that leaves the ground
        k[K_IDLE] = af.spin_armed
        k[K_OUTER_DIVIDER] = self.outer_divider
        k[K_HAS_PSC] = 0.0 if psc is None else 1.0
        k[K_HAS_PX4] = 0.0 if px4 is None else 1.0
        t_idle = af.max_thrust_per_motor * af.thrust_fraction(af.spin_armed)  # N per motor
        t_max = af.max_thrust_per_motor
        e = af.thrust_expo
        # Mixer: T_idle, T_max, 4 d, 4 k_m, half the motor range; inverse thrust curve a = 1 - e,
        # a^2, 4 e / T_max, 1 / (2 e) (unused for a linear curve, e ~ 0).
        a = 1.0 - e
        k[K_M : K_M + 10] = (
            t_idle,
            t_max,
            4.0 * af.arm_offset,
            4.0 * af.yaw_torque_coeff,
            0.5 * (t_max - t_idle),
            float(e < 1e-9),
            a,
            a * a,
            4.0 * e / t_max,
            0.5 / e if e >= 1e-9 else 0.0,
        )
        self.idle_command = af.spin_armed
        self._gains = gains or ControllerGains()
        self._limits = limits or ControllerLimits()
        self._derive()
        self.set_target(None, None, None, 0.0, None)
        self.reset()

    def rehome(self, state_row: np.ndarray, constants_row: np.ndarray) -> None:
        """Keep the state and constants in these rows (a fleet's arrays) from now on."""
        state_row[:], constants_row[:] = self.state, self.constants
        self.state, self.constants = state_row, constants_row

    @property
    def gains(self) -> ControllerGains:
        """The loop gains; assigning new ones takes effect at the next :meth:`update`."""
        return self._gains

    @gains.setter
    def gains(self, gains: ControllerGains) -> None:
        self._gains = gains
        self._derive()

    @property
    def limits(self) -> ControllerLimits:
        """The kinematic and attitude limits; assigning new ones takes effect at the next :meth:`update`."""
        return self._limits

    @limits.setter
    def limits(self, limits: ControllerLimits) -> None:
        self._limits = limits
        self._derive()

    @property
    def saturated_xy(self) -> bool:
        """Tilt or acceleration limit active (diagnostic)."""
        return bool(self.state[C_SAT_XY])

    @property
    def saturated_mixer(self) -> bool:
        return bool(self.state[C_SAT_MIXER])

    @property
    def age(self) -> float:
        """Seconds the target has been followed (the outer loop's clock)."""
        return float(self.state[C_AGE])

    def _derive(self) -> None:
        """Flatten the gains and limits into the constants of the outer (``K_O``), inner (``K_I``) loops."""
        g, lim, af = self._gains, self._limits, self.airframe
        mass, grav = af.mass, af.gravity
        cl, cq = af.drag_linear, af.drag_quadratic
        k = g.drag_ff / mass
        self.constants[K_O : K_O + 22] = (
            g.pos_p_xy,
            0.5 * lim.max_accel_xy,
            g.pos_p_z,
            0.5 * lim.max_accel_z,
            lim.max_speed_xy,
            lim.max_speed_up,
            lim.max_speed_down,
            k * cl[0],  # drag feed-forward D/m: linear and quadratic per body axis
            k * cq[0],
            k * cl[1],
            k * cq[1],
            k * cl[2],
            k * cq[2],
            g.vel_p_xy,
            g.vel_p_z,
            lim.max_accel_xy,
            lim.max_accel_z,
            -lim.min_thrust_ratio * mass * grav,  # N, highest (least upward) allowed f_z
            math.tan(lim.max_tilt),
            g.vel_i_xy,
            g.vel_i_z,
            g.vel_i_limit,
        )
        self.constants[K_I : K_I + 10] = (
            2.0 * g.att_p_rp,
            min(1.0, g.att_p_yaw / g.att_p_rp),  # yaw weight of the reduced attitude law
            lim.max_rate_rp,
            lim.max_rate_yaw,
            g.rate_p_rp,
            g.rate_d_rp,
            g.rate_p_yaw,
            g.rate_i_rp,
            g.rate_i_yaw,
            g.rate_i_limit,
        )
        self.constants[K_D_CUTOFF_HZ] = g.rate_d_cutoff_hz
        self.state[C_LP_DT] = -1.0  # the D filter's coefficient is recomputed at the next update

    def reset(self) -> None:
        """Zero the integrators and filters (on the ground, at arming); the outer loop runs next call."""
        controller_reset(self.state, self.constants)
        if self.psc is not None:
            self.psc.reset()
        if self.px4 is not None:
            self.px4.reset()

    def set_target(
        self,
        pos: tuple[float, float, float] | None,
        vel: tuple[float, float, float] | None,
        acc: tuple[float, float, float] | None,
        yaw: float,
        yaw_rate: float | None,
    ) -> None:
        """Follow this target from now on (NED m, m/s, m/s^2, rad, rad/s); None = not controlled."""
        s = self.state
        s[C_HAS_POS] = float(pos is not None)
        s[C_T_POS : C_T_POS + 3] = pos if pos is not None else (0.0, 0.0, 0.0)
        s[C_T_VEL : C_T_VEL + 3] = vel if vel is not None else (0.0, 0.0, 0.0)
        s[C_T_ACC : C_T_ACC + 3] = acc if acc is not None else (0.0, 0.0, 0.0)
        s[C_T_YAW] = yaw
        s[C_T_YAW_RATE] = yaw_rate or 0.0
        s[C_AGE] = 0.0

    @property
    def has_pos(self) -> bool:
        return bool(self.state[C_HAS_POS])

    @property
    def t_yaw(self) -> float:
        return float(self.state[C_T_YAW])

    def update(self, b: QuadPhysics, dt: float) -> tuple[float, float, float, float]:
        """Motor commands (0..1) for the body ``b`` now; advances the reference and integrators by ``dt``."""
        return controller_update(
            self.state, self.constants, self._psc_state, self._psc_constants, self._px4_state,
            self._px4_constants, b.state, float(dt),
        )  # fmt: skip

    def _mix(
        self, collective: float, tau_x: float, tau_y: float, tau_z: float
    ) -> tuple[float, float, float, float, bool]:
        """X-quad mixer with roll/pitch priority (:func:`mix`)."""
        return mix(self.constants, float(collective), float(tau_x), float(tau_y), float(tau_z))


for _name, _i in (("vi_x", C_VI), ("vi_y", C_VI + 1), ("vi_z", C_VI + 2), ("ri_x", C_RI),
                  ("ri_y", C_RI + 1), ("ri_z", C_RI + 2)):  # fmt: skip
    setattr(FlightController, _name, _cfield(_i))
