"""Leading the setpoint by the vehicle's own lag, so that the airframes, not only gamma, are coordinated.

A real autopilot's position controller trails a moving setpoint (on a stream of position + velocity +
acceleration targets at 7 m/s: real ArduCopter by a few centimetres in cruise and 0.4 m while
accelerating, real PX4 SIH by up to 1.4 m).  The law coordinates gamma; a vehicle that trails
``pd(gamma)`` by its own ``L`` seconds arrives ``L`` late, and each airframe has its own ``L``.  So the
agent commands the path ``tau`` seconds of virtual time ahead,

    p_sp = pd(gamma + tau gamma'),   v_sp = pd'(gamma + tau gamma') gamma',   ...

and adjusts ``tau`` slowly from the along-track part of the path-following error against ``pd(gamma)``
(negative when the vehicle is behind), an integrator of time constant ``T``:

    e_along = e_PF . pd'(gamma) / |pd'(gamma)|,   tau' = -e_along / (|pd'(gamma) gamma'| T)

so that in steady tracking the vehicle itself is on ``pd(gamma)`` along the path (``tau = L``), which is
what its arrival time depends on.  The setpoint's virtual time ``gamma + tau gamma'`` moves at
``gamma' (1 + tau')`` (less ``tau gamma''``, small and noisy, left out), and the velocity setpoint says so:

    v_sp = pd'(gamma + tau gamma') gamma' (1 + tau')

Without ``tau'`` there, a change of lead moves the position setpoint but not the velocity setpoint, and
the airframe follows it only through the autopilot's position loop (gain ``Kp``, about 1/s on ArduCopter
and PX4).  On a straight path at speed ``v``, with ``u`` the along-track error against ``pd(gamma)``, ``d``
a velocity the autopilot falls short by (a drag not fed forward, a setpoint it holds between two
messages) and ``w = v tau``:

    without tau' in v_sp:   u' = Kp (w - u) + d,           w' = -u / T   (damping sqrt(Kp T) / 2)
    with it:                u' = Kp (w - u) + d - u / T,   w' = -u / T   (poles -1/T and -Kp)

so the lead no longer rings against the position loop whatever ``T``, and ``u`` still settles at 0.
``T`` is 1.5 s (3 s before the rate was fed forward, damping 0.87 against 0.61 at 1.5 s): on five real
PX4 SIH (paper mission, speedup 1, ``bench/autopilots.py``) the coordination's share of the arrival spread
was 24-37 ms in five runs of six (69 ms in the sixth), against 41-77 ms before, and the events kept
the paper's order in five; the in-process bundled vehicle's spread went from 39 to 29 ms, and from
29 to 19 ms with arrival regulation.  PX4's lead is faster, ``T`` = 0.75 s: its along-track error
wanders with the path's climb and curvature (standard deviation 0.07-0.16 m after 5 s at 1.5 s,
0.06-0.12 m at 0.75 s), and the spread of five real PX4 SIH was 31-67 ms in five runs against 36-80 ms
(78 or more in three of four) at 1.5 s, 27 and 38 ms with arrival regulation against 57; at 0.5 s
25-58 ms, at 0.35 s 57-79 ms (the autopilot's noise passed on).  ArduCopter keeps 1.5 s: at 0.75 s two
runs spread 15 and 23 ms against 39, but with arrival regulation one vehicle of five started an
along-track oscillation (period 5 s, growing to 6 m, its accelerations clipped at WPNAV_ACCEL and its
climb at WPNAV_ACCEL_Z), and with the hold below that vehicle's error still swung by 0.3 m (0.12 m at
1.5 s).  It starts from ``initial_s`` and runs from
``settle_s`` after the start on for a vehicle that starts off its path, not before, where it converges
from the paper's initial offsets (the law's business, not a lag); with ``settle_off_path_only`` a vehicle that
starts on its path (no initial offset: nothing to converge from) learns from ``t = 0`` on.  Never while
the desired speed is below ``min_speed`` or the error beyond ``gate_m`` (a vehicle held back by a gust or
a fault is for ``alpha`` to wait for), nor while the setpoint is clipped (``AgentCore.step``: its velocity
or acceleration at the vehicle's limit; the vehicle then trails by what it is not asked to do, not by a
lag, and learning that winds the lead up: on real ArduCopter at ``T`` = 0.75 s a vehicle clipped at
WPNAV_ACCEL swung its lead from +0.36 s to the -0.5 s bound and back, in a growing oscillation; on
five real PX4 SIH at 0.75 s the spread was 10-58 ms in seven runs with it, 31-67 ms in five
without).  With ``runup`` it also runs during the run-up, against the run-up's own curve; the agent
leads the run-up by ``tau`` either way (:meth:`etc_agent.coordination.runup.RunUp.setpoint` at
``t + tau``), so that the vehicle, not only its setpoint, passes its initial position at ``t = 0``.

What each autopilot gets is measured (:func:`lead_config_for`, the paper mission on five instances at
speedup 1).  Real ArduCopter trails 0.36 m while accelerating and hardly at all in cruise: a lead learnt
in the run-up (0.11 s) is too much for the first seconds of cruise, the whole fleet runs ahead and
arrives 0.29 s early with it, +11 ms without; it starts from 0 and learns from 5 s on.  Real PX4 SIH
(its drag fed forward, :class:`etc_agent.coordination.setpoint_limits.Drag`) trails by 0.03-0.15 s in
cruise; learnt in the run-up, from a hover, the lead came out anywhere from -0.01 to 0.19 s from run to
run, and the fleet's mean arrival with it from -155 to +26 ms; with no lead before 5 s it arrived 185 ms
late.  The fleet's mean arrival integrates every vehicle's lead error (``alpha`` turns an airframe ahead
of ``pd(gamma)`` into a faster gamma, and nothing brings gamma back without arrival regulation), so PX4
starts from 0.06 s, between the two (from 0 without the SIH drag, e.g. on the bundled SITL's PX4
personality, which tracks without lag), and the vehicles on their paths learn from ``t = 0``: six runs,
mean arrival -85 to +50 ms (with the run-up's lead, six runs in the same hour: -155 to +26 ms, five of
them early by 41 ms or more).
``tau`` stays in ``[-max_lead_s, max_lead_s]`` (negative for a vehicle that runs ahead of its setpoint,
as the bundled SITL does by a few centimetres).
``alpha`` (eq. alpha) still sees ``e_PF`` against ``pd(gamma)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class LeadConfig:
    time_constant_s: float = 1.5
    max_lead_s: float = 0.5
    min_speed: float = 1.0
    gate_m: float = 3.0
    settle_s: float = 5.0
    runup: bool = False
    settle_off_path_only: bool = False
    initial_s: float = 0.0

    def learns_at(self, t: float, off_path: bool = True) -> bool:
        """Whether the integrator runs at mission time ``t`` for a vehicle that starts ``off_path``
        (a nonzero initial offset) or not: from ``settle_s`` on (from 0 on for one on its path with
        ``settle_off_path_only``), and in the run-up with ``runup``."""
        if t < 0.0:
            return self.runup
        return t >= self.settle_s or (self.settle_off_path_only and not off_path)


def lead_config_for(autopilot: str, simulated_drag: bool = False) -> LeadConfig:
    """The lead of an autopilot kind ("ardupilot" | "px4", as etc_agent.agent.flight_modes names them);
    ``simulated_drag``: the agent feeds a simulated airframe's drag forward (PX4 SIH), whose measured
    lag, 0.06 s, is where PX4's lead starts (a PX4 without it, e.g. the bundled SITL, starts from 0)."""
    if autopilot == "px4":
        return LeadConfig(
            time_constant_s=0.75, settle_off_path_only=True, initial_s=0.06 if simulated_drag else 0.0
        )
    return LeadConfig()


@dataclass
class SetpointLead:
    """The lead ``tau`` (virtual-time seconds) and its integrator (module doc)."""

    cfg: LeadConfig = LeadConfig()
    lead_s: float = 0.0
    rate: float = 0.0  # tau' of the last update (0 when it held), fed forward into the velocity

    def configure(self, cfg: LeadConfig) -> None:
        """Learn by ``cfg`` from now on, starting again from its ``initial_s``."""
        self.cfg, self.lead_s = cfg, cfg.initial_s

    def update(self, dt: float, e_pf, pd_dot, gamma_dot: float) -> float:
        """Advance ``tau`` by ``dt`` mission seconds with the error ``e_pf`` against ``pd(gamma)`` and
        the path's derivative ``pd_dot`` there (in the run-up: against the run-up's point, with its
        velocity and ``gamma_dot`` 1); returns the new ``tau``."""
        self.rate = 0.0
        norm = math.sqrt(pd_dot[0] ** 2 + pd_dot[1] ** 2 + pd_dot[2] ** 2)
        speed = norm * gamma_dot
        if dt <= 0.0 or speed < self.cfg.min_speed:
            return self.lead_s
        e_along = (e_pf[0] * pd_dot[0] + e_pf[1] * pd_dot[1] + e_pf[2] * pd_dot[2]) / norm
        if abs(e_along) > self.cfg.gate_m:
            return self.lead_s
        tau = self.lead_s - dt * e_along / (speed * self.cfg.time_constant_s)
        tau = min(max(tau, -self.cfg.max_lead_s), self.cfg.max_lead_s)
        self.rate = (tau - self.lead_s) / dt
        self.lead_s = tau
        return self.lead_s

    def hold(self) -> None:
        """A tick without learning: ``tau`` stays, its rate is 0."""
        self.rate = 0.0
