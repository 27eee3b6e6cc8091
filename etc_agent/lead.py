"""Leading the setpoint by the vehicle's own lag, so that the airframes, not only gamma, are coordinated.

A real autopilot's position controller trails a moving setpoint (real ArduCopter by about 0.05 s at
7 m/s, real PX4 by about 0.2 s, on a stream of position + velocity + acceleration targets).  The law
coordinates gamma; a vehicle that trails ``pd(gamma)`` by its own ``L`` seconds arrives ``L`` late, and
each airframe has its own ``L``.  So the agent commands the path ``tau`` seconds of virtual time ahead,

    p_sp = pd(gamma + tau gamma'),   v_sp = pd'(gamma + tau gamma') gamma',   ...

and estimates ``tau`` from the along-track part of the path-following error against ``pd(gamma)``
(negative when the vehicle is behind):

    e_along = e_PF . pd'(gamma) / |pd'(gamma)|,   tau' = -e_along / (|pd'(gamma) gamma'| T)

an integrator with time constant ``T`` that settles where the vehicle is on ``pd(gamma)`` along the path
(``tau = L``).  ``tau`` stays in ``[-max_lead_s, max_lead_s]`` (negative for a vehicle that runs ahead of
its setpoint, as the bundled SITL does by a few centimetres) and is frozen while the desired speed is below
``min_speed`` (where a time lag means nothing).  ``alpha`` (eq. alpha) still sees ``e_PF`` against
``pd(gamma)``, which the lead drives to zero along the path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class LeadConfig:
    time_constant_s: float = 2.0
    max_lead_s: float = 1.0
    min_speed: float = 1.0


@dataclass
class SetpointLead:
    """The lead ``tau`` (virtual-time seconds) and its update (module doc)."""

    cfg: LeadConfig = LeadConfig()
    lead_s: float = 0.0

    def update(self, dt: float, e_pf, pd_dot, gamma_dot: float) -> float:
        """Advance ``tau`` by ``dt`` mission seconds with the error ``e_pf`` against ``pd(gamma)`` and
        the path's derivative ``pd_dot`` there; returns the new ``tau``."""
        norm = math.sqrt(pd_dot[0] ** 2 + pd_dot[1] ** 2 + pd_dot[2] ** 2)
        speed = norm * gamma_dot
        if dt <= 0.0 or speed < self.cfg.min_speed:
            return self.lead_s
        e_along = (e_pf[0] * pd_dot[0] + e_pf[1] * pd_dot[1] + e_pf[2] * pd_dot[2]) / norm
        tau = self.lead_s - dt * e_along / (speed * self.cfg.time_constant_s)
        self.lead_s = min(max(tau, -self.cfg.max_lead_s), self.cfg.max_lead_s)
        return self.lead_s
