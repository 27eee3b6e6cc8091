"""ArduCopter-style GUIDED position control: a kinematically shaped target, then position P, velocity PID and
vertical acceleration PI loops, giving the force the rotors must produce.  Deterministic, no I/O.

A model of what ArduCopter documents of its position controller (parameter names and defaults are
ArduCopter's, in SI units here; ``sitl_vehicle.autopilot.params`` tables them in ArduCopter's units),
with the shaping gains chosen here and fitted to measurements of ArduCopter SITL
(``bench/guided_response.py``).  It is not ArduPilot's code.  Per outer step ``dt``, with the command
``(p_c, v_c, a_c)`` (the held guided
target propagated kinematically, see ``controller.py``) and the vehicle's ``(p, v, a)``:

1. **Target shaping** (horizontal; the vertical target is the command itself, unshaped: the autopilot's
   takeoff, landing and return ramps are velocity steps that a shaped vertical target at WPNAV_ACCEL_Z
   would overshoot by metres, and the figures fitted here are horizontal; PSC_JERK_Z is tabled but
   unused).  The controller does not chase the command directly: it moves an internal target ``(p_t, v_t,
   a_t)`` towards it within the acceleration limit ``A``
   (WPNAV_ACCEL) and the jerk limit ``J`` (PSC_JERK_XY):

       v_s = v_c + sqrt_ctrl(p_c - p_t; k_sp, A/2)           (closing velocity; braking at A/2 far away)
       a_s = a_c + k_sv (v_s - v_t),   |a_s| <= A            (norm-limited horizontally)
       a_t <- a_t + clamp(a_s - a_t, J dt),   v_t <- v_t + a_t dt,   p_t <- p_t + v_t dt

   with ``k_sv = J / A`` (the shaping's velocity time constant is that of the jerk limit) and
   ``k_sp = SHAPE_POS_RATIO k_sv`` (1/s).  A step in the commanded acceleration reaches the target only at
   ``J``: a 2 m/s^2 step takes 0.4 s.  A gap between the commanded position and the target (the
   coordination moves the commanded position off its velocity's integral; a position-only target, the
   GUID_TIMEOUT stop) closes at up to ``A/2`` with jerk-limited onsets: ArduCopter SITL closes half of a
   2 m step ahead in its commanded position at 7 m/s in 1.3 s and 90 % in 2.1 s, this model in 1.32 s and
   2.02 s.
2. **Position P** (PSC_POSXY_P, PSC_POSZ_P): ``v_r = v_t + sqrt_ctrl(p_t - p; Kp, A)``, the horizontal
   norm limited to WPNAV_SPEED, the vertical to WPNAV_SPEED_UP / WPNAV_SPEED_DN.
3. **Velocity PID** (PSC_VELXY_P/I/D, PSC_VELXY_IMAX, PSC_VELXY_FLTE/FLTD): the error ``e = v_r - v``
   low-passed at FLTE, its derivative at FLTD, ``a_r = a_t + P e + I + D de/dt``, ``I' = I_gain e``,
   ``|I| <= IMAX`` and frozen while the output is lean-limited; no drag model (ArduCopter has none: the
   integrator holds the speed against drag).  Vertically ``a_rz = a_tz + PSC_VELZ_P e_z + I_z``
   (PSC_VELZ_I).
4. **Lean limit** (ANGLE_MAX): ``|a_r,xy| <= g tan(ANGLE_MAX)``.
5. **Vertical acceleration PI** (PSC_ACCZ_P/I, PSC_ACCZ_IMAX, PSC_ACCZ_FLTE): on the error between
   ``a_rz`` and the measured vertical acceleration low-passed at FLTE, ``a_thrust = a_rz + ACCZ_P e_a +
   I_a``, ``I_a' = ACCZ_I e_a``, ``|I_a| <= ACCZ_IMAX`` (as a fraction of g: 800 / 1000 = 0.8 g).

The force is ``f = m (a_r,x, a_r,y, a_thrust - g)`` (NED); the caller turns it into an attitude, which
ArduCopter shapes with ATC_INPUT_TC (``controller.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: k_sp / k_sv: the target closes a gap to the commanded position at 1/s (fitted to ArduCopter SITL's
#: closing of a 2 m step, ``bench/guided_response.py``).
SHAPE_POS_RATIO = 0.5


@dataclass(frozen=True)
class PscParams:
    """ArduCopter's position-control parameters in SI units (defaults: ArduCopter 4.7's)."""

    pos_xy_p: float = 1.0  # PSC_POSXY_P, 1/s
    vel_xy_p: float = 2.0  # PSC_VELXY_P, 1/s
    vel_xy_i: float = 1.0  # PSC_VELXY_I, 1/s^2
    vel_xy_d: float = 0.25  # PSC_VELXY_D, 1
    vel_xy_imax: float = 10.0  # PSC_VELXY_IMAX (1000 cm/s^2), m/s^2
    vel_xy_filt_hz: float = 5.0  # PSC_VELXY_FLTE, Hz
    vel_xy_filt_d_hz: float = 5.0  # PSC_VELXY_FLTD, Hz
    pos_z_p: float = 1.0  # PSC_POSZ_P, 1/s
    vel_z_p: float = 5.0  # PSC_VELZ_P, 1/s
    vel_z_i: float = 0.0  # PSC_VELZ_I, 1/s^2
    vel_z_imax: float = 10.0  # PSC_VELZ_IMAX (1000 cm/s^2), m/s^2
    acc_z_p: float = 0.5  # PSC_ACCZ_P, 1 (per unit of acceleration error)
    acc_z_i: float = 1.0  # PSC_ACCZ_I, 1/s
    acc_z_imax: float = 0.8  # PSC_ACCZ_IMAX (800 of 1000), fraction of g
    acc_z_filt_hz: float = 20.0  # PSC_ACCZ_FLTE, Hz
    jerk_xy: float = 5.0  # PSC_JERK_XY, m/s^3
    jerk_z: float = 5.0  # PSC_JERK_Z, m/s^3
    speed_xy: float = 10.0  # WPNAV_SPEED, m/s
    speed_up: float = 2.5  # WPNAV_SPEED_UP, m/s
    speed_down: float = 1.5  # WPNAV_SPEED_DN, m/s
    accel_xy: float = 2.5  # WPNAV_ACCEL, m/s^2
    accel_z: float = 1.0  # WPNAV_ACCEL_Z, m/s^2
    angle_max: float = math.radians(30.0)  # ANGLE_MAX, rad
    input_tc: float = 0.15  # ATC_INPUT_TC, s (used by the attitude stage in controller.py)


def sqrt_ctrl(err: float, kp: float, accel: float) -> float:
    """ArduPilot-style square-root controller: ``kp err`` within ``d = accel / kp^2`` of the target, else
    ``sign(err) sqrt(2 accel (|err| - d/2))``, the speed from which braking at ``accel`` stops on it."""
    if kp <= 0.0:
        return math.copysign(math.sqrt(2.0 * accel * abs(err)), err) if accel > 0.0 else 0.0
    if accel <= 0.0:
        return kp * err
    d_lin = accel / (kp * kp)
    if abs(err) <= d_lin:
        return kp * err
    return math.copysign(math.sqrt(2.0 * accel * (abs(err) - 0.5 * d_lin)), err)


def _lowpass(dt: float, hz: float) -> float:
    """Coefficient of a first-order low-pass at ``hz`` stepped by ``dt`` (1 = no filtering)."""
    return 1.0 if hz <= 0.0 else 1.0 - math.exp(-2.0 * math.pi * hz * dt)


class GuidedPositionControl:
    """The shaped target and the loops of the module docstring; :meth:`update` once per outer step."""

    def __init__(self, params: PscParams | None = None, gravity: float = 9.80665) -> None:
        self.params = params or PscParams()
        self.gravity = gravity
        self._filters_dt: float | None = None
        self._filters_params: PscParams | None = None
        self._filters_k = (1.0, 1.0, 1.0)
        self.lean_limited = False
        self.reset()

    def reset(self) -> None:
        """Forget the target and zero the integrators and filters; the next update starts from the vehicle."""
        self.engaged = False
        self.pt = [0.0, 0.0, 0.0]
        self.vt = [0.0, 0.0, 0.0]
        self.at = [0.0, 0.0, 0.0]
        self.ie = [0.0, 0.0, 0.0]  # velocity integrators (x, y, z), m/s^2
        self.ef = [0.0, 0.0, 0.0]  # low-passed velocity errors
        self.df = [0.0, 0.0]  # low-passed derivative of the horizontal velocity error
        self.ia = 0.0  # vertical acceleration integrator, m/s^2
        self.azf = 0.0  # low-passed measured vertical acceleration (NED), m/s^2

    def on_ground(self, p: tuple[float, float, float]) -> None:
        """Idling on the ground: integrators and filters zeroed, the target kept on the vehicle except for
        its upward part (a climb the command asks for builds up while the motors idle)."""
        if not self.engaged:
            return
        self.ie = [0.0, 0.0, 0.0]
        self.ef = [0.0, 0.0, 0.0]
        self.df = [0.0, 0.0]
        self.ia = 0.0
        pt, vt, at = self.pt, self.vt, self.at
        pt[0], pt[1], pt[2] = p[0], p[1], min(pt[2], p[2])
        vt[0], vt[1], vt[2] = 0.0, 0.0, min(vt[2], 0.0)
        at[0], at[1], at[2] = 0.0, 0.0, min(at[2], 0.0)

    def _filters(self, dt: float) -> tuple[float, float, float]:
        """The low-pass coefficients (FLTE, FLTD, ACCZ_FLTE) at step ``dt``, kept until ``dt`` or the
        parameters change (the outer step is fixed: computed once, not three exponentials a step)."""
        if dt != self._filters_dt or self.params is not self._filters_params:
            q = self.params
            self._filters_dt, self._filters_params = dt, q
            self._filters_k = (
                _lowpass(dt, q.vel_xy_filt_hz),
                _lowpass(dt, q.vel_xy_filt_d_hz),
                _lowpass(dt, q.acc_z_filt_hz),
            )
        return self._filters_k

    def _engage(self, p: tuple, v: tuple) -> None:
        self.engaged = True
        self.pt, self.vt, self.at = list(p), list(v), [0.0, 0.0, 0.0]
        self.ef = [0.0, 0.0, 0.0]
        self.df = [0.0, 0.0]

    def _shape(self, pc: tuple | None, vc: tuple, ac: tuple, p: tuple, dt: float) -> None:
        """Step 1: move the internal target towards the command within A and J."""
        q = self.params
        pt, vt, at = self.pt, self.vt, self.at
        if pc is None:  # velocity-only command: no position to close; the target stays on the vehicle
            pt[0], pt[1], pt[2] = p
        # horizontal
        a_lim, j = q.accel_xy, q.jerk_xy
        ksv = j / a_lim
        ksp = SHAPE_POS_RATIO * ksv
        vsx, vsy = vc[0], vc[1]
        if pc is not None:
            ex, ey = pc[0] - pt[0], pc[1] - pt[1]
            d = math.hypot(ex, ey)
            if d > 1e-9:
                s = sqrt_ctrl(d, ksp, 0.5 * a_lim) / d
                vsx += s * ex
                vsy += s * ey
        asx = ac[0] + ksv * (vsx - vt[0])
        asy = ac[1] + ksv * (vsy - vt[1])
        n = math.hypot(asx, asy)
        if n > a_lim:
            asx, asy = asx * a_lim / n, asy * a_lim / n
        dax, day = asx - at[0], asy - at[1]
        n = math.hypot(dax, day)
        step = j * dt
        if n > step:
            dax, day = dax * step / n, day * step / n
        at[0] += dax
        at[1] += day
        # vertical: not shaped (the target is the command; see the module docstring)
        if pc is not None:
            pt[2] = pc[2]
        vt[2], at[2] = vc[2], ac[2]
        for k in range(2):
            pt[k] += (vt[k] + 0.5 * at[k] * dt) * dt
            vt[k] += at[k] * dt

    def update(
        self,
        pc: tuple[float, float, float] | None,
        vc: tuple[float, float, float],
        ac: tuple[float, float, float],
        p: tuple[float, float, float],
        v: tuple[float, float, float],
        az_meas: float,
        mass: float,
        dt: float,
    ) -> tuple[float, float, float]:
        """The NED force (N) the rotors must produce now, for the command ``(pc, vc, ac)`` (``pc`` None:
        velocity only) and the vehicle at ``p``, ``v`` with measured vertical
        acceleration ``az_meas``."""
        q = self.params
        g = self.gravity
        if not self.engaged:
            self._engage(p, v)
        self._shape(pc, vc, ac, p, dt)
        pt, vt, at = self.pt, self.vt, self.at
        # 2. position P -> velocity reference
        ex, ey = pt[0] - p[0], pt[1] - p[1]
        d = math.hypot(ex, ey)
        s = sqrt_ctrl(d, q.pos_xy_p, q.accel_xy) / d if d > 1e-9 else q.pos_xy_p
        vrx, vry = vt[0] + s * ex, vt[1] + s * ey
        n = math.hypot(vrx, vry)
        if n > q.speed_xy:
            vrx, vry = vrx * q.speed_xy / n, vry * q.speed_xy / n
        vrz = vt[2] + sqrt_ctrl(pt[2] - p[2], q.pos_z_p, q.accel_z)
        vrz = max(-q.speed_up, min(q.speed_down, vrz))
        # 3. velocity PID (filtered error and derivative)
        ke, kd, ka = self._filters(dt)
        ef, df, ie = self.ef, self.df, self.ie
        raw = (vrx - v[0], vry - v[1])
        out = [0.0, 0.0]
        for k in range(2):
            prev = ef[k]
            ef[k] += ke * (raw[k] - prev)
            df[k] += kd * ((ef[k] - prev) / dt - df[k])
            out[k] = at[k] + q.vel_xy_p * ef[k] + ie[k] + q.vel_xy_d * df[k]
        ef[2] += ke * ((vrz - v[2]) - ef[2])
        arz = at[2] + q.vel_z_p * ef[2] + ie[2]
        # 4. lean limit
        a_max = g * math.tan(q.angle_max)
        n = math.hypot(out[0], out[1])
        self.lean_limited = n > a_max
        if self.lean_limited:
            out[0], out[1] = out[0] * a_max / n, out[1] * a_max / n
        else:
            for k in range(2):
                ie[k] = max(-q.vel_xy_imax, min(q.vel_xy_imax, ie[k] + q.vel_xy_i * ef[k] * dt))
        ie[2] = max(-q.vel_z_imax, min(q.vel_z_imax, ie[2] + q.vel_z_i * ef[2] * dt))
        # 5. vertical acceleration PI on the measured acceleration
        self.azf += ka * (az_meas - self.azf)
        ea = arz - self.azf
        lim = q.acc_z_imax * g
        self.ia = max(-lim, min(lim, self.ia + q.acc_z_i * ea * dt))
        athr = arz + q.acc_z_p * ea + self.ia
        return mass * out[0], mass * out[1], mass * (athr - g)
