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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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


class FlightController:
    """The cascade, its integrators and the target it follows (see the module docstring).

    The outer loops (reference, position, velocity, thrust vector, desired attitude) run on every
    ``outer_divider``-th call, the attitude and rate loops and the mixer on every call.  ``gains`` and
    ``limits`` may be replaced at any time; the hot path reads them flattened into float tuples.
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
        #: ArduCopter's position control (``guided_psc.py``) in place of the position and velocity loops
        #: below, and its attitude input shaping (ATC_INPUT_TC); None = the PX4-like cascade.
        self.psc = psc
        #: PX4's position control (``px4_mpc.py``) in place of them, fed the setpoint as it came.
        self.px4 = px4
        if outer_divider < 1:
            raise ValueError(f"outer_divider must be >= 1, got {outer_divider!r}")
        self.outer_divider = int(outer_divider)
        # Airframe constants of the hot path, flattened once.
        self._mass, self._grav = af.mass, af.gravity
        self._inertia = af.inertia
        self._liftoff = 1.02 * af.mass * af.gravity  # N, collective that leaves the ground
        t_idle = af.max_thrust_per_motor * af.thrust_fraction(af.spin_armed)  # N per motor
        t_max = af.max_thrust_per_motor
        e = af.thrust_expo
        # Mixer: T_idle, T_max, 4 d, 4 k_m, half the motor range; inverse thrust curve a = 1 - e,
        # a^2, 4 e / T_max, 1 / (2 e) (unused for a linear curve, e ~ 0).
        a = 1.0 - e
        self._km = (
            t_idle,
            t_max,
            4.0 * af.arm_offset,
            4.0 * af.yaw_torque_coeff,
            0.5 * (t_max - t_idle),
            e < 1e-9,
            a,
            a * a,
            4.0 * e / t_max,
            0.5 / e if e >= 1e-9 else 0.0,
        )
        self.idle_command = af.spin_armed
        self._gains = gains or ControllerGains()
        self._limits = limits or ControllerLimits()
        self._derive()
        self.saturated_xy = False  # tilt or acceleration limit active (diagnostic)
        self.saturated_mixer = False
        self.set_target(None, None, None, 0.0, None)
        self.reset()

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

    def _derive(self) -> None:
        """Flatten the gains and limits into the constant tuples ``_ko`` (outer loops), ``_ki`` (inner)."""
        g, lim, af = self._gains, self._limits, self.airframe
        mass, grav = self._mass, self._grav
        cl, cq = af.drag_linear, af.drag_quadratic
        k = g.drag_ff / mass
        self._ko = (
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
        self._ki = (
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
        self._lp_dt = -1.0  # the D filter's coefficient is recomputed at the next update

    def reset(self) -> None:
        """Zero the integrators and filters (on the ground, at arming); the outer loop runs next call."""
        self.vi_x = self.vi_y = self.vi_z = 0.0
        self.ri_x = self.ri_y = self.ri_z = 0.0
        # Previous body rate and filtered angular acceleration (p, q, r, dp, dq, dr); None = no history.
        self._rates: tuple[float, float, float, float, float, float] | None = None
        self._count = 0
        self._f = (0.0, 0.0, -self._mass * self._grav)
        self._qd = (1.0, 0.0, 0.0, 0.0)
        self._dz = (0.0, 0.0, 1.0)  # desired body z axis in NED (third column of R(q_d))
        self._dz_in: tuple[float, float, float] | None = None  # ATC_INPUT_TC-shaped thrust direction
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
        self.has_pos = pos is not None
        self.t_pos = tuple(pos) if pos is not None else (0.0, 0.0, 0.0)
        self.t_vel = tuple(vel) if vel is not None else (0.0, 0.0, 0.0)
        self.t_acc = tuple(acc) if acc is not None else (0.0, 0.0, 0.0)
        self.t_yaw = yaw
        self.t_yaw_rate = yaw_rate or 0.0
        self.age = 0.0

    def _outer(self, b: QuadPhysics, dt: float) -> None:
        """Reference -> position -> velocity -> thrust vector ``_f`` and desired attitude ``_qd``, ``_dz``."""
        (kp_xy, acc_xy_half, kp_z, acc_z_half, max_sp_xy, max_up, max_down, lx, qx_, ly, qy_, lz, qz_,
         kv_xy, kv_z, max_acc_xy, max_acc_z, fz_max, tan_tilt, ki_xy, ki_z, il) = self._ko  # fmt: skip
        mass = self._mass
        s = self.age
        self.age = s + dt
        ax_r, ay_r, az_r = self.t_acc
        vx0, vy0, vz0 = self.t_vel
        vx_r, vy_r, vz_r = vx0 + ax_r * s, vy0 + ay_r * s, vz0 + az_r * s
        yaw_r = self.t_yaw + self.t_yaw_rate * s

        if self.psc is not None:
            h = 0.5 * s * s
            px0, py0, pz0 = self.t_pos
            pc = (px0 + vx0 * s + ax_r * h, py0 + vy0 * s + ay_r * h, pz0 + vz0 * s + az_r * h)
            fx, fy, fz = self.psc.update(
                pc if self.has_pos else None,
                (vx_r, vy_r, vz_r),
                (ax_r, ay_r, az_r),
                (b.px, b.py, b.pz),
                (b.vx, b.vy, b.vz),
                b.az,
                mass,
                dt,
            )
            self._thrust_and_attitude(fx, fy, fz, self.psc.lean_limited, yaw_r, dt)
            return
        if self.px4 is not None:  # PX4's, on its estimate, the setpoint held as it came (px4_mpc.py)
            a = (b.ax, b.ay, b.az)
            est = self.px4.estimator
            p, v = est.estimate((b.px, b.py, b.pz), (b.vx, b.vy, b.vz), a)
            pos = self.t_pos if self.has_pos else None
            fx, fy, fz = self.px4.update(pos, self.t_vel, self.t_acc, p, v, a, mass, dt)
            psi = est.heading_error  # the airframe turned by it from what the autopilot believes
            fx, fy = est.as_flown(fx, fy, b.ax, b.ay, dt)
            self._thrust_and_attitude(fx, fy, fz, self.px4.lean_limited, yaw_r + psi, dt)
            return

        # Position P -> velocity command, with speed limits.
        if self.has_pos:
            h = 0.5 * s * s
            px0, py0, pz0 = self.t_pos
            epx = px0 + vx0 * s + ax_r * h - b.px
            epy = py0 + vy0 * s + ay_r * h - b.py
            k = _sqrt_gain(math.sqrt(epx * epx + epy * epy), kp_xy, acc_xy_half)
            vcx = vx_r + k * epx
            vcy = vy_r + k * epy
            epz = pz0 + vz0 * s + az_r * h - b.pz
            vcz = vz_r + _sqrt_gain(abs(epz), kp_z, acc_z_half) * epz
        else:
            vcx, vcy, vcz = vx_r, vy_r, vz_r
        sp = math.sqrt(vcx * vcx + vcy * vcy)
        if sp > max_sp_xy:
            k = max_sp_xy / sp
            vcx *= k
            vcy *= k
        vcz = -max_up if vcz < -max_up else (max_down if vcz > max_down else vcz)

        # Drag feed-forward: the airframe's drag at the commanded velocity (still air, heading yaw_r).
        cy, sy = math.cos(yaw_r), math.sin(yaw_r)
        bx, by = cy * vcx + sy * vcy, cy * vcy - sy * vcx
        dbx = (lx + qx_ * abs(bx)) * bx
        dby = (ly + qy_ * abs(by)) * by
        # Velocity PI -> acceleration command, with limits.
        ex, ey, ez = vcx - b.vx, vcy - b.vy, vcz - b.vz
        acx = ax_r + kv_xy * ex + self.vi_x + cy * dbx - sy * dby
        acy = ay_r + kv_xy * ey + self.vi_y + sy * dbx + cy * dby
        acz = az_r + kv_z * ez + self.vi_z + (lz + qz_ * abs(vcz)) * vcz
        sat_xy = False
        a_h = math.sqrt(acx * acx + acy * acy)
        if a_h > max_acc_xy:
            k = max_acc_xy / a_h
            acx *= k
            acy *= k
            sat_xy = True
        sat_z = abs(acz) > max_acc_z
        acz = -max_acc_z if acz < -max_acc_z else (max_acc_z if acz > max_acc_z else acz)

        sat_xy, sat_z = self._thrust_and_attitude(
            mass * acx, mass * acy, mass * (acz - self._grav), sat_xy, yaw_r, dt, sat_z
        )

        # Velocity integrators: integrate unless the output is saturated (conditional anti-windup).
        if not sat_xy:
            ki = ki_xy * dt
            i = self.vi_x + ki * ex
            self.vi_x = -il if i < -il else (il if i > il else i)
            i = self.vi_y + ki * ey
            self.vi_y = -il if i < -il else (il if i > il else i)
        if not sat_z:
            i = self.vi_z + ki_z * ez * dt
            self.vi_z = -il if i < -il else (il if i > il else i)

    def _thrust_and_attitude(
        self, fx: float, fy: float, fz: float, sat_xy: bool, yaw_r: float, dt: float, sat_z: bool = False
    ) -> tuple[bool, bool]:
        """Thrust vector ``_f`` (NED force the rotors must give: vertical first, the horizontal part scaled
        down to the tilt limit) and the desired attitude ``_qd``, ``_dz`` (body z along ``-f``, heading
        ``yaw_r``; with ``psc``, the direction first low-passed with time constant ATC_INPUT_TC:
        ``z_s <- z_s + (z - z_s)(1 - exp(-dt / TC))``, renormalised).  Returns the saturation flags."""
        fz_max, tan_tilt = self._ko[17], self._ko[18]
        if fz > fz_max:
            fz = fz_max
            sat_z = True
        f_h = math.sqrt(fx * fx + fy * fy)
        f_h_max = -fz * tan_tilt
        if f_h > f_h_max:
            k = f_h_max / f_h
            fx *= k
            fy *= k
            sat_xy = True
        self.saturated_xy = sat_xy
        self._f = (fx, fy, fz)
        # Desired attitude: body z along -f, heading yaw_r; y_d = z_d x (cos, sin, 0), x_d = y_d x z_d.
        fn = math.sqrt(fx * fx + fy * fy + fz * fz)
        dzx, dzy, dzz = -fx / fn, -fy / fn, -fz / fn
        if self.psc is not None and self.psc.params.input_tc > 0.0:
            if self._dz_in is None:
                self._dz_in = (dzx, dzy, dzz)
            else:
                k = 1.0 - math.exp(-dt / self.psc.params.input_tc)
                sx, sy_, sz = self._dz_in
                sx, sy_, sz = sx + k * (dzx - sx), sy_ + k * (dzy - sy_), sz + k * (dzz - sz)
                n = 1.0 / math.sqrt(sx * sx + sy_ * sy_ + sz * sz)
                self._dz_in = dzx, dzy, dzz = sx * n, sy_ * n, sz * n
        cy, sy = math.cos(yaw_r), math.sin(yaw_r)
        yx, yy, yz = -dzz * sy, dzz * cy, dzx * sy - dzy * cy
        n = 1.0 / math.sqrt(yx * yx + yy * yy + yz * yz)
        yx, yy, yz = yx * n, yy * n, yz * n
        xx, xy, xz = yy * dzz - yz * dzy, yz * dzx - yx * dzz, yx * dzy - yy * dzx
        self._qd = _quat_from_columns(xx, xy, xz, yx, yy, yz, dzx, dzy, dzz)
        self._dz = (dzx, dzy, dzz)
        return sat_xy, sat_z

    def update(self, b: QuadPhysics, dt: float) -> tuple[float, float, float, float]:
        """Motor commands (0..1) for the body ``b`` now; advances the reference and integrators by ``dt``."""
        count = self._count
        if count == 0:
            self._outer(b, dt * self.outer_divider)
        count += 1
        self._count = 0 if count == self.outer_divider else count
        fx, fy, fz = self._f
        if b.landed and -fz <= self._liftoff:
            psc = self.psc
            self.psc = None  # its shaped target survives on the ground: a climb builds up there
            self.reset()
            self.psc = psc
            if psc is not None:
                psc.on_ground((b.px, b.py, b.pz))
            c = self.idle_command
            return c, c, c, c
        k_att, yaw_weight, mr, my, kr, kd, kr_yaw, ki_rp, ki_yaw, rl = self._ki
        if dt != self._lp_dt:
            self._lp_dt = dt
            self._lp = 1.0 - math.exp(-2.0 * math.pi * self._gains.rate_d_cutoff_hz * dt), 1.0 / dt

        qw, qx, qy, qz = b.qw, b.qx, b.qy, b.qz
        # Current body z axis in NED (third column of R(q)); collective = f projected on body -z.
        zx = 2.0 * (qx * qz + qw * qy)
        zy = 2.0 * (qy * qz - qw * qx)
        zz = 1.0 - 2.0 * (qx * qx + qy * qy)
        collective = -(fx * zx + fy * zy + fz * zz)
        dw, dx, dy, dz_ = self._qd
        dzx, dzy, dzz = self._dz

        # Reduced attitude: shortest rotation taking the current body z to the desired one (world frame).
        cdot = zx * dzx + zy * dzy + zz * dzz
        rw = 0.5 * (1.0 + cdot)
        rw = math.sqrt(rw) if rw > 0.0 else 0.0
        if rw > 1e-3:
            k = 0.5 / rw
            rx, ry, rz = (zy * dzz - zz * dzy) * k, (zz * dzx - zx * dzz) * k, (zx * dzy - zy * dzx) * k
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
            ang = math.atan2(mz, mw) * yaw_weight * cdot**8  # half of the weighted heading error
            ow, oz = math.cos(ang), math.sin(ang)
            dw, dx, dy, dz_ = tw * ow - tz * oz, tx * ow + ty * oz, ty * ow - tx * oz, tz * ow + tw * oz
        # q_e = q^-1 (x) q_d  ->  rate command 2 Krp vec(q_e) (canonical sign).
        ew = qw * dw + qx * dx + qy * dy + qz * dz_
        ex_ = qw * dx - qx * dw - qy * dz_ + qz * dy
        ey_ = qw * dy + qx * dz_ - qy * dw - qz * dx
        ez_ = qw * dz_ - qx * dy + qy * dx - qz * dw
        k = k_att if ew >= 0.0 else -k_att
        # Yaw-rate feed-forward: the world z rate in the body frame, R^T (0, 0, r) = r * (third row of R).
        yr = self.t_yaw_rate
        wcx = k * ex_ + yr * 2.0 * (qx * qz - qw * qy)
        wcy = k * ey_ + yr * 2.0 * (qy * qz + qw * qx)
        wcz = k * ez_ + yr * zz
        wcx = -mr if wcx < -mr else (mr if wcx > mr else wcx)
        wcy = -mr if wcy < -mr else (mr if wcy > mr else wcy)
        wcz = -my if wcz < -my else (my if wcz > my else wcz)

        # Body-rate PID, D on the low-passed measured angular acceleration.
        p, q, r = b.p, b.q, b.r
        a_lp, inv_dt = self._lp
        rates = self._rates
        if rates is None:  # no history (after a reset): no angular acceleration yet
            d0 = d1 = d2 = 0.0
        else:
            p0, q0, r0, d0, d1, d2 = rates
            d0 += a_lp * ((p - p0) * inv_dt - d0)
            d1 += a_lp * ((q - q0) * inv_dt - d1)
            d2 += a_lp * ((r - r0) * inv_dt - d2)
        self._rates = (p, q, r, d0, d1, d2)
        erp, erq, err = wcx - p, wcy - q, wcz - r
        ix, iy, iz = self._inertia
        tau_x = ix * (kr * erp + self.ri_x - kd * d0) + (iz - iy) * q * r
        tau_y = iy * (kr * erq + self.ri_y - kd * d1) + (ix - iz) * r * p
        tau_z = iz * (kr_yaw * err + self.ri_z) + (iy - ix) * p * q

        c1, c2, c3, c4, sat = self._mix(collective if collective > 0.0 else 0.0, tau_x, tau_y, tau_z)
        self.saturated_mixer = sat
        if not sat:
            i = self.ri_x + ki_rp * erp * dt
            self.ri_x = -rl if i < -rl else (rl if i > rl else i)
            i = self.ri_y + ki_rp * erq * dt
            self.ri_y = -rl if i < -rl else (rl if i > rl else i)
            i = self.ri_z + ki_yaw * err * dt
            self.ri_z = -rl if i < -rl else (rl if i > rl else i)
        return c1, c2, c3, c4

    def _mix(
        self, collective: float, tau_x: float, tau_y: float, tau_z: float
    ) -> tuple[float, float, float, float, bool]:
        """X-quad mixer with roll/pitch priority; returns the four commands and whether it saturated."""
        t_lo, t_hi, d4, km4, span, linear, a, a2, k4, k2 = self._km
        # Roll/pitch share of each motor (motor 2 = -motor 1, motor 4 = -motor 3, see airframe.py).
        r1 = (tau_y - tau_x) / d4
        r3 = (tau_x + tau_y) / d4
        sat = False
        a1, a3 = abs(r1), abs(r3)
        rmax = a1 if a1 > a3 else a3
        if rmax > span:
            k = span / rmax
            r1 *= k
            r3 *= k
            a1 *= k
            a3 *= k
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
        sq = math.sqrt
        return (
            (sq(a2 + k4 * (base + r1 + y)) - a) * k2,
            (sq(a2 + k4 * (base - r1 + y)) - a) * k2,
            (sq(a2 + k4 * (base + r3 - y)) - a) * k2,
            (sq(a2 + k4 * (base - r3 - y)) - a) * k2,
            sat,
        )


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
