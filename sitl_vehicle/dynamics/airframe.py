"""Airframe parameters of the simulated X-quadrotor, with units, and its motor thrust curve.

Motor model (ArduPilot ``MOT_THST_EXPO`` style): a normalised motor command ``c`` in [0, 1] (what the mixer
outputs, the PWM fraction) gives the thrust fraction

    f(c) = (1 - e) c + e c^2,          thrust = f(c) * max_thrust_per_motor,

so ``e = 0`` is a linear ESC and ``e = 1`` the pure ``k_f w^2`` law with rotor speed ``w`` proportional to
``c``.  Each rotor also gives a reaction torque about body z of ``k_m * thrust`` (sign by spin direction).

Motor layout (ArduPilot X frame, body FRD, ``d = arm_length / sqrt(2)``):

    motor 1  front-right (+d, +d)  CCW      motor 3  front-left (+d, -d)  CW
    motor 2  rear-left   (-d, -d)  CCW      motor 4  rear-right (-d, +d)  CW

A CCW rotor (seen from above) pushes the body clockwise, i.e. positive NED yaw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

STANDARD_GRAVITY = 9.80665  # m/s^2


@dataclass(frozen=True)
class Airframe:
    """A 1.5 kg X-quad of the 3DR Iris class (defaults)."""

    mass: float = 1.5  # kg
    arm_length: float = 0.25  # m, centre to rotor axis
    inertia: tuple[float, float, float] = (0.029, 0.029, 0.055)  # kg m^2, principal Ixx, Iyy, Izz (FRD)
    max_thrust_per_motor: float = 8.5  # N, at command 1
    thrust_expo: float = 0.65  # 1, MOT_THST_EXPO: 0 linear, 1 quadratic thrust curve
    yaw_torque_coeff: float = 0.016  # m, k_m: rotor reaction torque (N m) per newton of thrust
    motor_time_constant: float = 0.03  # s, first-order lag of each motor command
    spin_armed: float = 0.1  # 1, command when armed at idle (MOT_SPIN_ARM)
    drag_linear: tuple[float, float, float] = (0.25, 0.25, 0.35)  # N/(m/s), body FRD axes, air-relative
    drag_quadratic: tuple[float, float, float] = (0.03, 0.03, 0.05)  # N/(m/s)^2, body FRD axes
    gravity: float = STANDARD_GRAVITY  # m/s^2

    def __post_init__(self) -> None:
        positive = {
            "mass": self.mass,
            "arm_length": self.arm_length,
            "max_thrust_per_motor": self.max_thrust_per_motor,
            "motor_time_constant": self.motor_time_constant,
            "gravity": self.gravity,
        }
        for name, value in positive.items():
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"Airframe.{name} must be finite and > 0, got {value!r}")
        if len(self.inertia) != 3 or not all(math.isfinite(i) and i > 0.0 for i in self.inertia):
            raise ValueError(f"Airframe.inertia must be three positive numbers, got {self.inertia!r}")
        if not 0.0 <= self.thrust_expo <= 1.0:
            raise ValueError(f"Airframe.thrust_expo must be in [0, 1], got {self.thrust_expo!r}")
        if not 0.0 <= self.spin_armed < 1.0:
            raise ValueError(f"Airframe.spin_armed must be in [0, 1), got {self.spin_armed!r}")
        if 4.0 * self.max_thrust_per_motor <= self.weight:
            raise ValueError("Airframe cannot hover: 4 * max_thrust_per_motor <= mass * gravity")

    @property
    def weight(self) -> float:
        """N."""
        return self.mass * self.gravity

    @property
    def arm_offset(self) -> float:
        """m, ``d``: the x and y distance of each rotor from the centre."""
        return self.arm_length / math.sqrt(2.0)

    def thrust_fraction(self, command: float) -> float:
        """``f(c) = (1 - e) c + e c^2`` for a command clamped to [0, 1]."""
        c = min(1.0, max(0.0, command))
        return (1.0 - self.thrust_expo) * c + self.thrust_expo * c * c

    def command_for_fraction(self, fraction: float) -> float:
        """Inverse of :meth:`thrust_fraction`: the command giving thrust fraction ``f`` (clamped to 0..1)."""
        f = min(1.0, max(0.0, fraction))
        e = self.thrust_expo
        if e < 1e-9:
            return f
        a = 1.0 - e
        return (math.sqrt(a * a + 4.0 * e * f) - a) / (2.0 * e)

    @property
    def hover_command(self) -> float:
        """Motor command at which the four motors together carry the weight (MOT_THST_HOVER)."""
        return self.command_for_fraction(self.weight / (4.0 * self.max_thrust_per_motor))


IRIS = Airframe()

#: The Iris with the drag of ArduPilot's own SITL quadrotor (its default ``quad`` frame), which the
#: ArduCopter GUIDED position control (``guided_psc.py``) is fitted against: that vehicle cruises at 7 m/s
#: pitched 18.7 deg (ArduCopter's ATT records), a drag of g tan(18.7 deg) = 3.3 m/s^2 against the Iris's
#: 2.15, so both drag coefficients are the Iris's times 1.53.  Measured at that one speed only: the split
#: between the linear and quadratic parts is the Iris's, not a measurement.  The drag is what the
#: velocity integrator must build up after a speed change, so it sets how long the vehicle trails its
#: target in the first seconds of a cruise (``bench/guided_response.py``).
ARDUCOPTER_SITL_QUAD = replace(IRIS, drag_linear=(0.383, 0.383, 0.35), drag_quadratic=(0.046, 0.046, 0.05))


#: PX4 SIH's quadrotor (PX4 v1.15 defaults, read from its ULog's parameters): SIH_MASS 1 kg, SIH_KDV
#: 1 N/(m/s) of linear drag on every axis and no quadratic drag, SIH_T_MAX 5 N per rotor, SIH_L_ROLL =
#: SIH_L_PITCH 0.2 m (the rotors' x and y offsets, an arm of 0.2 sqrt 2), SIH_IXX = SIH_IYY 0.025 and
#: SIH_IZZ 0.030 kg m^2, SIH_T_TAU 0.05 s, thrust linear in the command, SIH_Q_MAX 0.1 N m of rotor
#: torque at full thrust.  At 7 m/s its drag is 7 m/s^2: the vehicle leans 35 deg to
#: cruise, and PX4, which has no drag model, must hold all of it with its velocity integrator.
PX4_SIH_QUAD = Airframe(
    mass=1.0,
    arm_length=0.2 * math.sqrt(2.0),
    inertia=(0.025, 0.025, 0.030),
    max_thrust_per_motor=5.0,
    thrust_expo=0.0,
    yaw_torque_coeff=0.02,
    motor_time_constant=0.05,
    drag_linear=(1.0, 1.0, 1.0),
    drag_quadratic=(0.0, 0.0, 0.0),
)
