"""6-DOF rigid-body quadrotor: motors with first-order lag, thrust curve, drag, gravity, ground contact.

Frames: world NED (x north, y east, z down, metres, origin = the vehicle's home on the ground, so the
ground is the plane ``z = 0``), body FRD; attitude is the unit quaternion ``q = (w, x, y, z)`` rotating body
vectors into NED (``v_ned = R(q) v_body``).

Equations (one step of length ``dt`` with motor commands ``c_i`` and wind ``w`` in NED):

    motors:   m_i <- c_i + (m_i - c_i) exp(-dt / tau)               (exact for a command held over dt)
              T_i  = T_max f(m_i)                                    (thrust curve, see airframe.py)
    torques:  tau_x = d (-T1 + T2 + T3 - T4),  tau_y = d (T1 - T2 + T3 - T4),  tau_z = k_m (T1 + T2 - T3 - T4)
    drag:     u_b = R^T (v - w),   F_drag,b = -(c_lin + c_quad |u_b|) * u_b          (per body axis)
    force:    a = R (F_drag,b + (0, 0, -sum T_i)) / m + (0, 0, g)
    rotation: J dw/dt = tau - w x J w
    ground:   z >= 0 with a_z >= 0 (thrust below weight): landed, v = w = 0, attitude levelled (keeps yaw);
              z >= 0 with thrust lifting: z is clamped to 0 and downward velocity removed.

Integrator: semi-implicit (symplectic) Euler on the rigid body at the fixed 400 Hz step -- velocities are
updated from the forces at the start of the step, then positions from the trapezoid of old and new
velocity (exact for a force that is constant over the step, so free fall and ballistic energy are exact
to rounding), and the attitude by the exact quaternion exponential of the new body rate (unit norm kept).
Why not RK4: the controller is sampled at the same rate and holds its command over the step (zero-order
hold), so the forcing is piecewise constant and a higher-order integrator buys no accuracy there; the
fastest remaining modes are the motor lag (integrated exactly above) and the closed rate loop (about
25 rad/s, ``w dt`` ~ 0.06), where first order is accurate to well under a percent; and one force
evaluation per step instead of four is what keeps a vehicle far faster than real time in pure Python.

The step is a compiled kernel (``network.jit.kernel``) on the body's state held in one float array
(the ``BODY_*`` indices), so that one vehicle (``QuadPhysics.step``) and a fleet of them
(``sitl_vehicle.dynamics.vehicle.VehicleBatch``) run the same machine code; its arithmetic is the plain
float arithmetic written here (small-vector numpy calls would cost a microsecond each).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from network.jit import kernel
from sitl_vehicle.dynamics.airframe import Airframe


@dataclass(frozen=True)
class BodyState:
    """A snapshot of the rigid body (arrays are copies)."""

    position: np.ndarray  # (3,) m NED
    velocity: np.ndarray  # (3,) m/s NED
    acceleration: np.ndarray  # (3,) m/s^2 NED, kinematic (specific force + gravity)
    quaternion: np.ndarray  # (4,) w, x, y, z body FRD -> NED
    angular_velocity: np.ndarray  # (3,) rad/s body p, q, r
    motors: np.ndarray  # (4,) lagged motor commands 0..1
    landed: bool


def euler_from_quaternion(qw: float, qx: float, qy: float, qz: float) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in rad, ZYX convention, of the body-to-NED quaternion."""
    roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    s = 2.0 * (qw * qy - qz * qx)
    pitch = math.asin(1.0 if s > 1.0 else (-1.0 if s < -1.0 else s))
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return roll, pitch, yaw


def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Body-to-NED quaternion (w, x, y, z) of ZYX Euler angles in rad."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


#: The body's state, one float each (``landed`` is 0 or 1), in this order in :attr:`QuadPhysics.state`.
BODY_FIELDS = (
    "px", "py", "pz", "vx", "vy", "vz", "ax", "ay", "az", "qw", "qx", "qy", "qz", "p", "q", "r",
    "m1", "m2", "m3", "m4", "landed", "touchdown_speed", "lag_dt", "lag",
)  # fmt: skip
(PX, PY, PZ, VX, VY, VZ, AX, AY, AZ, QW, QX, QY, QZ, P, Q, R, M1, M2, M3, M4, LANDED, TOUCHDOWN, LAG_DT,
 LAG) = range(len(BODY_FIELDS))  # fmt: skip
BODY_SIZE = len(BODY_FIELDS)
BODY_CONSTANTS = 19  # the length of body_constants()


def body_constants(af: Airframe) -> np.ndarray:
    """The airframe's constants of the hot path: T_max (1 - e), T_max e, d, k_m, drag (linear, quadratic per
    body axis), 1/m, g, inertia, the gyroscopic coefficients Iz - Iy, Ix - Iz, Iy - Ix, the motor lag."""
    e, tm = af.thrust_expo, af.max_thrust_per_motor
    ix, iy, iz = af.inertia
    return np.array(
        [tm * (1.0 - e), tm * e, af.arm_offset, af.yaw_torque_coeff, *af.drag_linear, *af.drag_quadratic,
         1.0 / af.mass, af.gravity, ix, iy, iz, iz - iy, ix - iz, iy - ix, af.motor_time_constant],
        dtype=float,
    )  # fmt: skip


@kernel
def level(s: np.ndarray) -> None:
    """Set roll = pitch = 0 keeping the heading (the landing gear stands the body level)."""
    qw, qx, qy, qz = s[QW], s[QX], s[QY], s[QZ]
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy**2 + qz**2))
    s[QW], s[QX], s[QY], s[QZ] = math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)


@kernel
def body_step(
    s: np.ndarray, k: np.ndarray, c1: float, c2: float, c3: float, c4: float, wn: float, we: float, wd: float,
    dt: float,
) -> None:  # fmt: skip
    """Advance the body state ``s`` (constants ``k``, :func:`body_constants`) by ``dt`` s with motor commands
    ``c1..c4`` (0..1, held) in wind ``(wn, we, wd)`` (NED): the equations of the module docstring."""
    if dt != s[LAG_DT]:
        s[LAG_DT] = dt
        s[LAG] = math.exp(-dt / k[18])
    lag = s[LAG]
    tl, te, d, km, clx, cly, clz, cqx, cqy, cqz = k[0], k[1], k[2], k[3], k[4], k[5], k[6], k[7], k[8], k[9]
    inv_m, grav, ix, iy, iz, gx, gy, gz = k[10], k[11], k[12], k[13], k[14], k[15], k[16], k[17]
    # Motors: exact first-order response to the held command (out-of-range commands clamp, NaN to 0).
    c1 = 1.0 if c1 >= 1.0 else (c1 if c1 > 0.0 else 0.0)
    c2 = 1.0 if c2 >= 1.0 else (c2 if c2 > 0.0 else 0.0)
    c3 = 1.0 if c3 >= 1.0 else (c3 if c3 > 0.0 else 0.0)
    c4 = 1.0 if c4 >= 1.0 else (c4 if c4 > 0.0 else 0.0)
    m1 = c1 + (s[M1] - c1) * lag
    m2 = c2 + (s[M2] - c2) * lag
    m3 = c3 + (s[M3] - c3) * lag
    m4 = c4 + (s[M4] - c4) * lag
    s[M1], s[M2], s[M3], s[M4] = m1, m2, m3, m4
    t1 = (tl + te * m1) * m1
    t2 = (tl + te * m2) * m2
    t3 = (tl + te * m3) * m3
    t4 = (tl + te * m4) * m4
    thrust = t1 + t2 + t3 + t4
    tau_x = d * (-t1 + t2 + t3 - t4)
    tau_y = d * (t1 - t2 + t3 - t4)
    tau_z = km * (t1 + t2 - t3 - t4)

    qw, qx, qy, qz = s[QW], s[QX], s[QY], s[QZ]
    # R(q) from the doubled products (bit-identical to 2 (a b +- c d): doubling is exact).
    x2, y2, z2 = qx + qx, qy + qy, qz + qz
    xx, xy, xz = qx * x2, qx * y2, qx * z2
    yy, yz, zz = qy * y2, qy * z2, qz * z2
    wx, wy, wz = qw * x2, qw * y2, qw * z2
    r00, r01, r02 = 1.0 - (yy + zz), xy - wz, xz + wy
    r10, r11, r12 = xy + wz, 1.0 - (xx + zz), yz - wx
    r20, r21, r22 = xz - wy, yz + wx, 1.0 - (xx + yy)

    vx, vy, vz = s[VX], s[VY], s[VZ]
    ux, uy, uz = vx - wn, vy - we, vz - wd
    bx = r00 * ux + r10 * uy + r20 * uz
    by = r01 * ux + r11 * uy + r21 * uz
    bz = r02 * ux + r12 * uy + r22 * uz
    fx = -(clx + cqx * abs(bx)) * bx
    fy = -(cly + cqy * abs(by)) * by
    fz = -(clz + cqz * abs(bz)) * bz - thrust
    ax = (r00 * fx + r01 * fy + r02 * fz) * inv_m
    ay = (r10 * fx + r11 * fy + r12 * fz) * inv_m
    az = (r20 * fx + r21 * fy + r22 * fz) * inv_m + grav

    landed = s[LANDED] != 0.0
    if landed or s[PZ] >= 0.0:
        if az >= 0.0 and (landed or vz >= 0.0):  # pressed onto the ground: friction holds it
            if not landed:
                if vz > 0.0:  # not already recorded by the contact below
                    s[TOUCHDOWN] = math.sqrt(vx * vx + vy * vy + vz * vz)
                s[LANDED] = 1.0
                level(s)
            s[PZ] = 0.0
            s[VX] = s[VY] = s[VZ] = 0.0
            s[P] = s[Q] = s[R] = 0.0
            s[AX] = s[AY] = s[AZ] = 0.0
            return
        s[LANDED] = 0.0

    nvx = vx + ax * dt
    nvy = vy + ay * dt
    nvz = vz + az * dt
    pz = s[PZ] + 0.5 * (vz + nvz) * dt
    s[PX] += 0.5 * (vx + nvx) * dt
    s[PY] += 0.5 * (vy + nvy) * dt
    if pz > 0.0:  # touching the ground while the thrust still lifts (or the first contact)
        pz = 0.0
        if nvz > 0.0:
            s[TOUCHDOWN] = math.sqrt(nvx * nvx + nvy * nvy + nvz * nvz)
            nvz = 0.0
    s[PZ] = pz
    s[VX], s[VY], s[VZ] = nvx, nvy, nvz
    s[AX], s[AY], s[AZ] = ax, ay, az

    p, q, r = s[P], s[Q], s[R]
    p += dt * (tau_x - gx * q * r) / ix
    q += dt * (tau_y - gy * r * p) / iy
    r += dt * (tau_z - gz * p * q) / iz
    s[P], s[Q], s[R] = p, q, r

    # q <- q (x) exp(w dt / 2): exact rotation by the body rate held over the step.
    rate = math.sqrt(p * p + q * q + r * r)
    half = 0.5 * rate * dt
    if half > 1e-9:
        sn = math.sin(half) / rate
        dw, dx, dy, dz = math.cos(half), p * sn, q * sn, r * sn
    else:
        dw, dx, dy, dz = 1.0, 0.5 * dt * p, 0.5 * dt * q, 0.5 * dt * r
    nw = qw * dw - qx * dx - qy * dy - qz * dz
    nx = qw * dx + qx * dw + qy * dz - qz * dy
    ny = qw * dy - qx * dz + qy * dw + qz * dx
    nz = qw * dz + qx * dy - qy * dx + qz * dw
    n = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    s[QW], s[QX], s[QY], s[QZ] = nw * n, nx * n, ny * n, nz * n


def _field(i: int, kind: type = float) -> property:
    return property(lambda self: kind(self.state[i]), lambda self, x: self.state.__setitem__(i, float(x)))


class QuadPhysics:
    """The rigid body and its four motors; :meth:`step` advances it (deterministic, no I/O).

    The state lives in the float array :attr:`state` (``BODY_FIELDS``; the fleet may hand the body a row
    of its own array, :meth:`rehome`), and reads as float attributes ``px .. pz``, ``vx .. vz``,
    ``qw .. qz``, ``p, q, r``, ``m1 .. m4``, ``ax .. az``, ``landed``, ``touchdown_speed``.
    """

    __slots__ = ("airframe", "state", "constants")

    def __init__(self, airframe: Airframe | None = None) -> None:
        self.airframe = airframe or Airframe()
        self.state = np.zeros(BODY_SIZE)
        self.state[LAG_DT] = -1.0
        self.constants = body_constants(self.airframe)
        self.set_state()

    def rehome(self, state_row: np.ndarray, constants_row: np.ndarray) -> None:
        """Keep the state and constants in these rows (a fleet's arrays) from now on."""
        state_row[:], constants_row[:] = self.state, self.constants
        self.state, self.constants = state_row, constants_row

    def set_state(
        self,
        position: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0),
        velocity: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0),
        quaternion: tuple[float, float, float, float] | np.ndarray = (1.0, 0.0, 0.0, 0.0),
        angular_velocity: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0),
        motors: tuple[float, float, float, float] | np.ndarray = (0.0, 0.0, 0.0, 0.0),
    ) -> None:
        """Place the body (NED metres, m/s, unit quaternion w-first, body rad/s, motor commands 0..1).

        A body placed on or below the ground at rest is ``landed``; a position below ground is raised to 0.
        """
        values = [float(x) for x in (*position, *velocity, *quaternion, *angular_velocity, *motors)]
        if len(values) != 17 or not all(math.isfinite(x) for x in values):
            raise ValueError(
                "set_state needs finite position(3), velocity(3), quaternion(4), rates(3), motors(4)"
            )
        s = self.state
        s[PX], s[PY], s[PZ] = values[0], values[1], min(0.0, values[2])
        s[VX], s[VY], s[VZ] = values[3:6]
        n = math.sqrt(sum(x * x for x in values[6:10]))
        if n < 1e-9:
            raise ValueError("quaternion must be non-zero")
        s[QW], s[QX], s[QY], s[QZ] = (x / n for x in values[6:10])
        s[P], s[Q], s[R] = values[10:13]
        s[M1], s[M2], s[M3], s[M4] = (min(1.0, max(0.0, x)) for x in values[13:17])
        s[AX] = s[AY] = s[AZ] = 0.0
        s[TOUCHDOWN] = 0.0
        s[LANDED] = float(s[PZ] >= 0.0 and values[3] == values[4] == values[5] == 0.0)
        if s[LANDED]:
            level(s)

    def snapshot(self) -> BodyState:
        s = self.state
        return BodyState(
            position=s[PX : PZ + 1].copy(),
            velocity=s[VX : VZ + 1].copy(),
            acceleration=s[AX : AZ + 1].copy(),
            quaternion=s[QW : QZ + 1].copy(),
            angular_velocity=s[P : R + 1].copy(),
            motors=s[M1 : M4 + 1].copy(),
            landed=self.landed,
        )

    def step(
        self, c1: float, c2: float, c3: float, c4: float, wn: float, we: float, wd: float, dt: float
    ) -> None:
        """Advance by ``dt`` s with motor commands ``c1..c4`` (0..1, held) in wind ``(wn, we, wd)`` (NED)."""
        body_step(self.state, self.constants, c1, c2, c3, c4, wn, we, wd, dt)


for _i, _name in enumerate(BODY_FIELDS[:LANDED]):
    setattr(QuadPhysics, _name, _field(_i))
QuadPhysics.landed = _field(LANDED, bool)  # type: ignore[attr-defined]
QuadPhysics.touchdown_speed = _field(TOUCHDOWN)  # type: ignore[attr-defined]
