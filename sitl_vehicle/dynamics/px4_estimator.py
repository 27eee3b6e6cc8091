"""What PX4 SIH's estimator (EKF2) adds to its flight, as its own logs show it against SIH's ground truth
(``bench/guided_response.py --targets px4 --save DIR``: vehicle_local_position and vehicle_attitude
against their ``_groundtruth`` twins).  Deterministic for a given seed, no I/O.  Not PX4's code: a model
of two measured effects, the two that show in what the vehicle reports and how it flies.

1. **Position lead.**  The estimate's horizontal position leads the airframe by EKF2_GPS_DELAY times its
   speed: the estimator takes the simulated GPS, which has no delay, for 110 ms old (``x_ekf - x_true``
   = 0.10-0.14 s times the speed, within 0.07 m, 0 at rest).  The estimate is ``p_e = p + d v_h``,
   ``v_e = v + d a_h`` (:meth:`Px4Estimator.estimate`); PX4 flies the estimate onto its setpoint and
   reports it, so a vehicle shown on its setpoint is ``d v`` behind it.
2. **Heading error.**  The estimated heading is off the true one by ``psi``: 17, 11 and 4.6 deg at the
   start of three flights, 2-7 deg at the start of a fleet mission after minutes of hovering, drifting
   while the vehicle hovers (0 to 11 deg in 8 s once) and taken out as the vehicle accelerates, which
   makes it observable (17 -> 4 deg in 4 s of a 2 m/s^2 ramp, 5.7 -> 1.9 deg in 20 s of a mission;
   a steady specific force alone does not: the estimator cannot tell a heading error from an
   accelerometer bias then).  The rotors push where the vehicle believes
   its thrust points: the airframe is turned by ``psi`` from the attitude the autopilot asks (and
   reports the heading less ``psi``), so the horizontal force asked is applied rotated by ``psi``, a
   sideways push of
   ``|f_h| sin psi`` that the slow velocity integrator (MPC_XY_VEL_I_ACC) takes seconds to absorb: with
   the drag fed forward the specific force is 7-9 m/s^2 and this is most of PX4 SIH's cross-track error
   (1.3 m in one ramp at 17 deg).  Modelled as a random walk pulled back to zero, seeded:
   ``psi' = -(1 / HEADING_TAU + HEADING_OBS |a_h|) psi + HEADING_SIGMA sqrt(2 / HEADING_TAU) w``
   with ``a_h`` the airframe's horizontal acceleration and ``w`` white noise (each step's increment
   uniform with the variance it needs: a tenth of the cost of a normal draw, the same walk over many
   steps): at rest its spread is HEADING_SIGMA, and it starts drawn at that spread.

Not modelled: the estimator's tilt errors of 1-3 deg (the velocity integrator holds them from the hover
on, 0.3-0.5 m/s^2) and the vertical velocity bias of 0.2-0.3 m/s it showed at a 35 deg lean (a
vertical offset of 0.2-0.4 m either way in a cruise).
"""

from __future__ import annotations

import math
import random

HEADING_SIGMA = math.radians(6.0)  # rad, spread of the heading error at rest
HEADING_TAU = 20.0  # s, its drift time at rest
HEADING_OBS = 0.1  # s/m, how fast horizontal acceleration (m/s^2) takes it out


class Px4Estimator:
    """The two effects of the module docstring for one vehicle (``seed``: its own draws)."""

    def __init__(self, gps_delay: float = 0.11, seed: int = 1) -> None:
        self.gps_delay = gps_delay
        self._rng = random.Random(seed)
        self.heading_error = self._rng.gauss(0.0, HEADING_SIGMA)  # rad
        self._dt: float | None = None
        self._noise = 0.0

    def estimate(
        self, p: tuple[float, float, float], v: tuple[float, float, float], a: tuple[float, float, float]
    ) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Effect 1: the estimated position and velocity of an airframe at ``p`` with ``v``, ``a``."""
        d = self.gps_delay
        return (p[0] + d * v[0], p[1] + d * v[1], p[2]), (v[0] + d * a[0], v[1] + d * a[1], v[2])

    def as_flown(self, fx: float, fy: float, ax: float, ay: float, dt: float) -> tuple[float, float]:
        """Effect 2: the horizontal force the rotors give when ``(fx, fy)`` is asked (NED, N) of an
        airframe accelerating at ``(ax, ay)`` (m/s^2); advances the heading error by ``dt``."""
        if dt != self._dt:
            self._dt = dt
            # uniform on [-w, w] has variance w^2 / 3: w = sqrt(3) x the step's standard deviation
            self._noise = math.sqrt(3.0) * HEADING_SIGMA * math.sqrt(2.0 * dt / HEADING_TAU)
        psi = self.heading_error
        c, s = math.cos(psi), math.sin(psi)
        a_h = math.sqrt(ax * ax + ay * ay)
        self.heading_error = (
            psi
            - (1.0 / HEADING_TAU + HEADING_OBS * a_h) * psi * dt
            + self._noise * (2.0 * self._rng.random() - 1.0)
        )
        return c * fx - s * fy, s * fx + c * fy
