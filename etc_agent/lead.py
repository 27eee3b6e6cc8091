"""Leading the setpoint by the vehicle's own lag, so that the airframes, not only gamma, are coordinated.

A real autopilot's position controller trails a moving setpoint (real ArduCopter by about 0.05 s at
7 m/s, real PX4 by about 0.2 s, on a stream of position + velocity + acceleration targets).  The law
coordinates gamma; a vehicle that trails ``pd(gamma)`` by its own ``L`` seconds arrives ``L`` late, and
each airframe has its own ``L``.  So the agent commands the path ``tau`` seconds of virtual time ahead,

    p_sp = pd(gamma + tau gamma'),   v_sp = pd'(gamma + tau gamma') gamma',   ...

and estimates ``tau`` as how far, in time, the vehicle trails the setpoint it is given: with the
setpoint ``p_sp`` of this tick, its velocity ``v_sp`` and the vehicle's position ``p`` brought to the same
instant,

    e_along = (p - p_sp) . v_sp / |v_sp|,   L = -e_along / |v_sp|,   tau' = (L - tau) / T

a first-order filter of time constant ``T`` (a vehicle that trails its setpoint by ``L`` trails it by ``L``
whatever the lead, so this is an estimate, not a loop).  Only steady tracking counts: the estimate runs
during the run-up (the vehicle flies a known curve from a hover) and from ``settle_s`` after the start on
(before that the vehicles converge from their initial offsets, which is not a lag); a tick whose
``|e_along|`` exceeds ``gate_m`` (a gust, a vehicle held back) or whose setpoint is slower than
``min_speed`` leaves ``tau`` as it is.  The run-up is led too (:meth:`etc_agent.runup.RunUp.setpoint`
at ``t + tau``), so the vehicle, not only its setpoint, passes its initial position at ``t = 0``.
``tau`` stays in ``[-max_lead_s, max_lead_s]`` (negative for a vehicle that runs ahead of its setpoint,
as the bundled SITL does by a few centimetres).
``alpha`` (eq. alpha) still sees ``e_PF`` against ``pd(gamma)``, which the lead brings to zero along the
path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class LeadConfig:
    time_constant_s: float = 1.0
    max_lead_s: float = 0.5
    min_speed: float = 1.0
    gate_m: float = 3.0
    settle_s: float = 4.0

    def learns_at(self, t: float) -> bool:
        """Whether the estimate runs at mission time ``t`` (the run-up, and from ``settle_s`` on)."""
        return t < 0.0 or t >= self.settle_s


@dataclass
class SetpointLead:
    """The lead ``tau`` (virtual-time seconds) and its estimate (module doc)."""

    cfg: LeadConfig = LeadConfig()
    lead_s: float = 0.0

    def update(self, dt: float, e_sp, v_sp) -> float:
        """Advance the estimate by ``dt`` mission seconds with the vehicle's error ``e_sp`` against this
        tick's setpoint and the setpoint's velocity ``v_sp``; returns the new ``tau``."""
        speed = math.sqrt(v_sp[0] ** 2 + v_sp[1] ** 2 + v_sp[2] ** 2)
        if dt <= 0.0 or speed < self.cfg.min_speed:
            return self.lead_s
        e_along = (e_sp[0] * v_sp[0] + e_sp[1] * v_sp[1] + e_sp[2] * v_sp[2]) / speed
        if abs(e_along) > self.cfg.gate_m:
            return self.lead_s
        lag = -e_along / speed
        tau = self.lead_s + min(dt / self.cfg.time_constant_s, 1.0) * (lag - self.lead_s)
        self.lead_s = min(max(tau, -self.cfg.max_lead_s), self.cfg.max_lead_s)
        return self.lead_s
