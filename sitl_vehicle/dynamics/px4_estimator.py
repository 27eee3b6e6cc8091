"""What PX4 SIH's estimator (EKF2) adds to its flight, as its own logs show it against SIH's ground truth
(``bench/guided_response.py --targets px4 --save DIR``: vehicle_local_position and vehicle_attitude
against their ``_groundtruth`` twins).  Deterministic for a given seed, no I/O.  Not PX4's code: a model
of two measured effects, the two that show in what the vehicle reports and how it flies.

1. **Position lead.**  The estimate's horizontal position leads the airframe by EKF2_GPS_DELAY times its
   speed: the estimator takes the simulated GPS, which has no delay, for 110 ms old (``x_ekf - x_true``
   = 0.10-0.14 s times the speed, within 0.07 m, 0 at rest).  The estimate is ``p_e = p + d v_h``,
   ``v_e = v + d a_h`` (:func:`estimate`); PX4 flies the estimate onto its setpoint and reports it, so a
   vehicle shown on its setpoint is ``d v`` behind it.
2. **Heading error.**  The estimated heading is off the true one by ``psi``: 17, 11 and 4.6 deg at the
   start of three flights, 2-7 deg at the start of a fleet mission after minutes of hovering, drifting
   while the vehicle hovers (0 to 11 deg in 8 s once) and taken out as the vehicle accelerates, which
   makes it observable (17 -> 4 deg in 4 s of a 2 m/s^2 ramp, 5.7 -> 1.9 deg in 20 s of a mission;
   a steady specific force alone does not: the estimator cannot tell a heading error from an
   accelerometer bias then).  The rotors push where the vehicle believes its thrust points: the airframe
   is turned by ``psi`` from the attitude the autopilot asks (and reports the heading less ``psi``), so
   the horizontal force asked is applied rotated by ``psi`` (:func:`as_flown`), a sideways push of
   ``|f_h| sin psi`` that the slow velocity integrator (MPC_XY_VEL_I_ACC) takes seconds to absorb: with
   the drag fed forward the specific force is 7-9 m/s^2 and this is most of PX4 SIH's cross-track error
   (1.3 m in one ramp at 17 deg).  Modelled as a random walk pulled back to zero, seeded
   (:func:`heading_step`):
   ``psi' = -(1 / HEADING_TAU + HEADING_OBS |a_h|) psi + HEADING_SIGMA sqrt(2 / HEADING_TAU) w``
   with ``a_h`` the airframe's horizontal acceleration and ``w`` white noise (each step's increment
   uniform with the variance it needs: a tenth of the cost of a normal draw, the same walk over many
   steps): at rest its spread is HEADING_SIGMA, and it starts drawn at that spread
   (:func:`initial_heading_error`).

The effects are compiled kernels (``network.jit.kernel``) on floats; the state they need (the heading
error and the noise generator's) is the position control's (``px4_mpc.py``), one float each, so that a
vehicle stepped in a fleet's batch draws what it draws alone.  The uniform draws come from a 48-bit
linear congruential generator with POSIX ``drand48``'s constants (:func:`uniform`), whose state is an
integer below 2^48 and so exact in a float: each vehicle keeps its own, seeded by its MAV_SYS_ID.

Not modelled: the estimator's tilt errors of 1-3 deg (the velocity integrator holds them from the hover
on, 0.3-0.5 m/s^2) and the vertical velocity bias of 0.2-0.3 m/s it showed at a 35 deg lean (a
vertical offset of 0.2-0.4 m either way in a cruise).
"""

from __future__ import annotations

import math
import random

from network.jit import kernel

HEADING_SIGMA = math.radians(6.0)  # rad, spread of the heading error at rest
HEADING_TAU = 20.0  # s, its drift time at rest
HEADING_OBS = 0.1  # s/m, how fast horizontal acceleration (m/s^2) takes it out
#: drand48: x <- (A x + C) mod 2^48.
_LCG_A = 0x5DEECE66D
_LCG_C = 0xB
_LCG_MASK = (1 << 48) - 1
_LCG_SCALE = 1.0 / float(1 << 48)


def initial_heading_error(seed: int) -> float:
    """The heading error (rad) a vehicle starts with: drawn at HEADING_SIGMA from its own ``seed``."""
    return random.Random(seed).gauss(0.0, HEADING_SIGMA)


def noise_seed(seed: int) -> float:
    """The noise generator's first state for ``seed`` (``srand48``'s: the seed's low 32 bits, then
    0x330E)."""
    return float(((seed & 0xFFFFFFFF) << 16) | 0x330E)


@kernel
def uniform(state: float) -> tuple[float, float]:
    """The next draw in [0, 1) and the generator's next state (both from the state ``state``)."""
    # the product's low 48 bits are exact in 64-bit integers, wrapped or not
    x = (int(state) * _LCG_A + _LCG_C) & _LCG_MASK
    return x * _LCG_SCALE, float(x)


@kernel
def estimate(
    d: float, px: float, py: float, pz: float, vx: float, vy: float, vz: float, ax: float, ay: float
) -> tuple[float, float, float, float, float, float]:
    """Effect 1: the estimated position and velocity (NED) of an airframe at ``p`` with ``v``, ``a``,
    ``d`` the GPS delay (s)."""
    return px + d * vx, py + d * vy, pz, vx + d * ax, vy + d * ay, vz


@kernel
def as_flown(psi: float, fx: float, fy: float) -> tuple[float, float]:
    """Effect 2: the horizontal force (NED, N) the rotors give when ``(fx, fy)`` is asked and the
    heading estimate is ``psi`` (rad) off."""
    c, s = math.cos(psi), math.sin(psi)
    return c * fx - s * fy, s * fx + c * fy


@kernel
def heading_step(psi: float, ax: float, ay: float, dt: float, u: float) -> float:
    """The heading error ``dt`` later, of an airframe accelerating at ``(ax, ay)`` (m/s^2), with the
    uniform draw ``u`` in [0, 1)."""
    # uniform on [-w, w] has variance w^2 / 3: w = sqrt(3) x the step's standard deviation
    w = math.sqrt(3.0) * HEADING_SIGMA * math.sqrt(2.0 * dt / HEADING_TAU)
    a_h = math.sqrt(ax * ax + ay * ay)
    return psi - (1.0 / HEADING_TAU + HEADING_OBS * a_h) * psi * dt + w * (2.0 * u - 1.0)
