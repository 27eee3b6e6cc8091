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
       a_s = a_c + k_sv (v_s - v_t),   |k_sv (v_s - v_t)| <= A   (the correction norm-limited, not a_c)
       a_t <- a_t + clamp(a_s - a_t, J dt),   v_t <- v_t + a_t dt,   p_t <- p_t + v_t dt

   with ``k_sv = J / A`` (the shaping's velocity time constant is that of the jerk limit) and
   ``k_sp = SHAPE_POS_RATIO k_sv`` (1/s).  A step in the commanded acceleration reaches the target only at
   ``J``: a 2 m/s^2 step takes 0.4 s.  A gap between the commanded position and the target (the
   coordination moves the commanded position off its velocity's integral; a position-only target, the
   GUID_TIMEOUT stop) closes at up to ``A/2`` with jerk-limited onsets: ArduCopter SITL closes half of a
   2 m step ahead in its commanded position at 7 m/s in 1.3 s and 90 % in 2.1 s, this model in 1.32 s and
   2.02 s.  The limit A bounds the correction only: on the S curve of ``bench/fidelity.py`` ArduCopter
   SITL's desired acceleration (PSCN/PSCE DA) follows a commanded 3.4 m/s^2 across the path, and a target
   capped at A there leaves the curve by 1.8 m where ArduCopter stays within 0.75 m.  A velocity-only
   command has no position to close (``v_s = v_c``) but the target position still integrates the target
   velocity, so that step 2 pulls the vehicle to the velocity's integral, as ArduCopter's desired
   position (PSCN DP) does: 2.8 m behind it when the stream brakes, where following the velocity alone
   lags 4.1 m.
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
ArduCopter shapes with ATC_INPUT_TC (``controller.py``), at the heading of :func:`psc_yaw`: the command's,
or for a command without one ArduCopter's default in GUIDED, facing the direction of motion (turning at
ATC_SLEW_YAW, 60 deg/s, as ArduCopter SITL's ATT records show; once the target velocity passes 0.75 m/s,
where ArduCopter SITL starts its turns).  A heading that is never held drifts in a crosswind, and the drag
along the body axes with it: 0.18 m across the line where ArduCopter SITL, facing its motion, drifts 0.08.

The command is followed ``target_delay`` (10 ms) late: ArduCopter SITL takes a streamed target a median
5.6 ms (speedup 1), 8.2 ms (2) and 11-15 ms (5) after the LOCAL_POSITION_NED its client answered, which
holds it about 0.07 m further behind at 7 m/s; set on ArduCopter's own received targets at their log
times, this model's cruise RMS error is ArduCopter's (``bench/arducopter_log.py``: 0.31 against 0.35 m).

The loops are compiled kernels (``network.jit.kernel``) on the controller's state in one float array
(``PSC_*`` indices) and its parameters in another (:func:`psc_constants`); :class:`GuidedPositionControl`
holds them for one vehicle, ``sitl_vehicle.dynamics.vehicle.VehicleBatch`` in rows for a fleet.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from network.jit import kernel

#: m/s: the target velocity above which a heading-free command turns the vehicle to face it (fitted:
#: ArduCopter SITL starts turning when its desired velocity passes 0.7-0.8 m/s).
LOOK_AHEAD_SPEED = 0.75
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
    slew_yaw: float = math.radians(60.0)  # ATC_SLEW_YAW (6000 cdeg/s), rad/s: the look-ahead heading's rate
    #: s, not a parameter: how long after the telemetry a client answered ArduCopter takes the target (the
    #: command is followed as it was this long before, along its own kinematics; fitted, module docstring)
    target_delay: float = 0.010


#: The state of the loops, one float each (flags 0 or 1): the shaped target, the integrators and filters.
PSC_FIELDS = (
    "engaged", "ptx", "pty", "ptz", "vtx", "vty", "vtz", "atx", "aty", "atz", "iex", "iey", "iez",
    "efx", "efy", "efz", "dfx", "dfy", "ia", "azf", "lean_limited", "filters_dt", "ke", "kd", "ka",
    "yaw_free", "yaw_ok", "yaw_t",
)  # fmt: skip
(ENGAGED, PT, _PTY, _PTZ, VT, _VTY, _VTZ, AT, _ATY, _ATZ, IE, _IEY, _IEZ, EF, _EFY, _EFZ, DF, _DFY, IA, AZF,
 LEAN_LIMITED, FILTERS_DT, KE, KD, KA, YAW_FREE, YAW_OK, YAW_T) = range(len(PSC_FIELDS))  # fmt: skip
PSC_SIZE = len(PSC_FIELDS)
#: Indices of :func:`psc_constants`: PscParams' fields in order, then gravity.
(K_POS_XY_P, K_VEL_XY_P, K_VEL_XY_I, K_VEL_XY_D, K_VEL_XY_IMAX, K_VEL_XY_FILT, K_VEL_XY_FILT_D, K_POS_Z_P,
 K_VEL_Z_P, K_VEL_Z_I, K_VEL_Z_IMAX, K_ACC_Z_P, K_ACC_Z_I, K_ACC_Z_IMAX, K_ACC_Z_FILT, K_JERK_XY, K_JERK_Z,
 K_SPEED_XY, K_SPEED_UP, K_SPEED_DOWN, K_ACCEL_XY, K_ACCEL_Z, K_ANGLE_MAX, K_INPUT_TC, K_SLEW_YAW,
 K_TARGET_DELAY, K_GRAVITY) = range(27)  # fmt: skip
PSC_CONSTANTS = 27


def psc_constants(params: PscParams, gravity: float) -> np.ndarray:
    """The parameters as the kernels read them (``K_*``)."""
    return np.array([*dataclasses.astuple(params), gravity], dtype=float)


@kernel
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


@kernel
def _lowpass(dt: float, hz: float) -> float:
    """Coefficient of a first-order low-pass at ``hz`` stepped by ``dt`` (1 = no filtering)."""
    return 1.0 if hz <= 0.0 else 1.0 - math.exp(-2.0 * math.pi * hz * dt)


@kernel
def psc_reset(s: np.ndarray) -> None:
    """Forget the target and zero the integrators and filters; the next update starts from the vehicle."""
    s[ENGAGED : AZF + 1] = 0.0
    s[YAW_OK] = 0.0


@kernel
def psc_on_ground(s: np.ndarray, px: float, py: float, pz: float) -> None:
    """Idling on the ground: integrators and filters zeroed, the target kept on the vehicle except for
    its upward part (a climb the command asks for builds up while the motors idle)."""
    if s[ENGAGED] == 0.0:
        return
    s[IE : IA + 1] = 0.0
    s[PT], s[PT + 1], s[PT + 2] = px, py, min(s[PT + 2], pz)
    s[VT], s[VT + 1], s[VT + 2] = 0.0, 0.0, min(s[VT + 2], 0.0)
    s[AT], s[AT + 1], s[AT + 2] = 0.0, 0.0, min(s[AT + 2], 0.0)


@kernel
def _shape(
    s: np.ndarray, k: np.ndarray, has_pc: bool, pcx: float, pcy: float, pcz: float, vcx: float, vcy: float,
    vcz: float, acx: float, acy: float, acz: float, px: float, py: float, pz: float, dt: float,
) -> None:  # fmt: skip
    """Step 1: move the internal target towards the command within A and J."""
    # horizontal
    a_lim, j = k[K_ACCEL_XY], k[K_JERK_XY]
    ksv = j / a_lim
    ksp = SHAPE_POS_RATIO * ksv
    vsx, vsy = vcx, vcy
    if has_pc:
        ex, ey = pcx - s[PT], pcy - s[PT + 1]
        d = math.hypot(ex, ey)
        if d > 1e-9:
            sc = sqrt_ctrl(d, ksp, 0.5 * a_lim) / d
            vsx += sc * ex
            vsy += sc * ey
    asx = ksv * (vsx - s[VT])
    asy = ksv * (vsy - s[VT + 1])
    n = math.hypot(asx, asy)
    if n > a_lim:
        asx, asy = asx * a_lim / n, asy * a_lim / n
    asx += acx
    asy += acy
    dax, day = asx - s[AT], asy - s[AT + 1]
    n = math.hypot(dax, day)
    step = j * dt
    if n > step:
        dax, day = dax * step / n, day * step / n
    s[AT] += dax
    s[AT + 1] += day
    # vertical: not shaped (the target is the command; see the module docstring)
    if has_pc:
        s[PT + 2] = pcz
    else:
        s[PT + 2] += vcz * dt
    s[VT + 2], s[AT + 2] = vcz, acz
    for i in range(2):
        s[PT + i] += (s[VT + i] + 0.5 * s[AT + i] * dt) * dt
        s[VT + i] += s[AT + i] * dt


@kernel
def psc_update(
    s: np.ndarray, k: np.ndarray, has_pc: bool, pcx: float, pcy: float, pcz: float, vcx: float, vcy: float,
    vcz: float, acx: float, acy: float, acz: float, px: float, py: float, pz: float, vx: float, vy: float,
    vz: float, az_meas: float, mass: float, dt: float,
) -> tuple[float, float, float]:  # fmt: skip
    """The NED force (N) the rotors must produce now (the module docstring's steps), for the command
    ``(pc, vc, ac)`` (``has_pc`` False: velocity only) and the vehicle at ``p``, ``v`` with measured
    vertical acceleration ``az_meas``; ``s`` the loops' state, ``k`` :func:`psc_constants`."""
    g = k[K_GRAVITY]
    if s[ENGAGED] == 0.0:
        s[ENGAGED] = 1.0
        s[PT], s[PT + 1], s[PT + 2] = px, py, pz
        s[VT], s[VT + 1], s[VT + 2] = vx, vy, vz
        s[AT : AT + 3] = 0.0
        s[EF : DF + 2] = 0.0
    _shape(s, k, has_pc, pcx, pcy, pcz, vcx, vcy, vcz, acx, acy, acz, px, py, pz, dt)
    # 2. position P -> velocity reference
    ex, ey = s[PT] - px, s[PT + 1] - py
    d = math.hypot(ex, ey)
    sc = sqrt_ctrl(d, k[K_POS_XY_P], k[K_ACCEL_XY]) / d if d > 1e-9 else k[K_POS_XY_P]
    vrx, vry = s[VT] + sc * ex, s[VT + 1] + sc * ey
    n = math.hypot(vrx, vry)
    if n > k[K_SPEED_XY]:
        vrx, vry = vrx * k[K_SPEED_XY] / n, vry * k[K_SPEED_XY] / n
    vrz = s[VT + 2] + sqrt_ctrl(s[PT + 2] - pz, k[K_POS_Z_P], k[K_ACCEL_Z])
    vrz = max(-k[K_SPEED_UP], min(k[K_SPEED_DOWN], vrz))
    # 3. velocity PID (filtered error and derivative); the filters' coefficients kept per step size
    if dt != s[FILTERS_DT]:
        s[FILTERS_DT] = dt
        s[KE] = _lowpass(dt, k[K_VEL_XY_FILT])
        s[KD] = _lowpass(dt, k[K_VEL_XY_FILT_D])
        s[KA] = _lowpass(dt, k[K_ACC_Z_FILT])
    ke, kd, ka = s[KE], s[KD], s[KA]
    raw0, raw1 = vrx - vx, vry - vy
    out0 = out1 = 0.0
    for i in range(2):
        prev = s[EF + i]
        s[EF + i] += ke * ((raw0 if i == 0 else raw1) - prev)
        s[DF + i] += kd * ((s[EF + i] - prev) / dt - s[DF + i])
        o = s[AT + i] + k[K_VEL_XY_P] * s[EF + i] + s[IE + i] + k[K_VEL_XY_D] * s[DF + i]
        if i == 0:
            out0 = o
        else:
            out1 = o
    s[EF + 2] += ke * ((vrz - vz) - s[EF + 2])
    arz = s[AT + 2] + k[K_VEL_Z_P] * s[EF + 2] + s[IE + 2]
    # 4. lean limit
    a_max = g * math.tan(k[K_ANGLE_MAX])
    n = math.hypot(out0, out1)
    lean_limited = n > a_max
    s[LEAN_LIMITED] = 1.0 if lean_limited else 0.0
    imax = k[K_VEL_XY_IMAX]
    if lean_limited:
        out0, out1 = out0 * a_max / n, out1 * a_max / n
    else:
        for i in range(2):
            s[IE + i] = max(-imax, min(imax, s[IE + i] + k[K_VEL_XY_I] * s[EF + i] * dt))
    zmax = k[K_VEL_Z_IMAX]
    s[IE + 2] = max(-zmax, min(zmax, s[IE + 2] + k[K_VEL_Z_I] * s[EF + 2] * dt))
    # 5. vertical acceleration PI on the measured acceleration
    s[AZF] += ka * (az_meas - s[AZF])
    ea = arz - s[AZF]
    lim = k[K_ACC_Z_IMAX] * g
    s[IA] = max(-lim, min(lim, s[IA] + k[K_ACC_Z_I] * ea * dt))
    athr = arz + k[K_ACC_Z_P] * ea + s[IA]
    return mass * out0, mass * out1, mass * (athr - g)


@kernel
def psc_yaw(s: np.ndarray, k: np.ndarray, yaw_cmd: float, dt: float) -> float:
    """The heading the attitude stage is to hold (rad): the command's ``yaw_cmd``, or with ``yaw_free`` (the
    command gives no heading) ArduCopter's default in GUIDED: the heading target turns towards the
    direction of the target velocity once that is faster than LOOK_AHEAD_SPEED, by at most ATC_SLEW_YAW,
    and is held while slower."""
    if s[YAW_FREE] == 0.0 or s[YAW_OK] == 0.0:
        s[YAW_OK] = 1.0
        s[YAW_T] = yaw_cmd
        return yaw_cmd
    vx, vy = s[VT], s[VT + 1]
    if vx * vx + vy * vy > LOOK_AHEAD_SPEED * LOOK_AHEAD_SPEED:
        d = (math.atan2(vy, vx) - s[YAW_T] + math.pi) % (2.0 * math.pi) - math.pi
        step = k[K_SLEW_YAW] * dt
        s[YAW_T] = (s[YAW_T] + max(-step, min(step, d)) + math.pi) % (2.0 * math.pi) - math.pi
    return s[YAW_T]


class GuidedPositionControl:
    """The shaped target and the loops of the module docstring for one vehicle; :meth:`update` once per
    outer step.  ``state`` and ``constants`` are its arrays (the fleet may hand it rows of its own,
    :meth:`rehome`)."""

    def __init__(self, params: PscParams | None = None, gravity: float = 9.80665) -> None:
        self.gravity = gravity
        self.state = np.zeros(PSC_SIZE)
        self.state[FILTERS_DT] = -1.0
        self.constants = np.zeros(PSC_CONSTANTS)
        self.params = params or PscParams()

    @property
    def params(self) -> PscParams:
        """The parameters; assigning new ones takes effect at the next update."""
        return self._params

    @params.setter
    def params(self, params: PscParams) -> None:
        self._params = params
        self.constants[:] = psc_constants(params, self.gravity)
        self.state[FILTERS_DT] = -1.0  # the filters' coefficients are recomputed at the next update

    def rehome(self, state_row: np.ndarray, constants_row: np.ndarray) -> None:
        """Keep the state and parameters in these rows (a fleet's arrays) from now on."""
        state_row[:], constants_row[:] = self.state, self.constants
        self.state, self.constants = state_row, constants_row

    @property
    def engaged(self) -> bool:
        return bool(self.state[ENGAGED])

    @property
    def yaw_free(self) -> bool:
        """The command gives no heading: :func:`psc_yaw` faces the target velocity."""
        return bool(self.state[YAW_FREE])

    @yaw_free.setter
    def yaw_free(self, free: bool) -> None:
        self.state[YAW_FREE] = 1.0 if free else 0.0

    @property
    def lean_limited(self) -> bool:
        return bool(self.state[LEAN_LIMITED])

    @property
    def pt(self) -> np.ndarray:
        """The shaped target position (a view of the state)."""
        return self.state[PT : PT + 3]

    @property
    def vt(self) -> np.ndarray:
        return self.state[VT : VT + 3]

    @property
    def at(self) -> np.ndarray:
        return self.state[AT : AT + 3]

    def reset(self) -> None:
        """Forget the target and zero the integrators and filters; the next update starts from the vehicle."""
        psc_reset(self.state)

    def on_ground(self, p: tuple[float, float, float]) -> None:
        """Idling on the ground (:func:`psc_on_ground`)."""
        psc_on_ground(self.state, p[0], p[1], p[2])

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
        velocity only) and the vehicle at ``p``, ``v`` with measured vertical acceleration ``az_meas``."""
        x, y, z = (0.0, 0.0, 0.0) if pc is None else pc
        return psc_update(
            self.state, self.constants, pc is not None, float(x), float(y), float(z), *map(float, vc),
            *map(float, ac), *map(float, p), *map(float, v), float(az_meas), float(mass), float(dt),
        )  # fmt: skip
