"""The setpoint lead: it brings a vehicle that trails its setpoint onto pd(gamma), waits for the start-up
transient of a vehicle that starts off its path, ignores a vehicle held back, and stays within its
bounds."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from etc_agent.coordination.agent_core import AgentCore
from etc_agent.coordination.lead import LeadConfig, SetpointLead, lead_config_for
from network.scenario import load_scenario
from tests.paths import PAPER

PD_DOT = np.array([0.0, 7.0, 0.0])  # a straight line at 7 m/s (gamma' = 1)


def fly(lag_s: float, seconds: float = 30.0, dt: float = 0.02, t0: float = 5.0) -> SetpointLead:
    """A vehicle that trails its setpoint pd(gamma + tau) by ``lag_s``: its error against pd(gamma) is
    (tau - lag) * speed along the path."""
    lead = SetpointLead()
    for k in range(int(seconds / dt)):
        if lead.cfg.learns_at(t0 + k * dt):
            lead.update(dt, PD_DOT * (lead.lead_s - lag_s), PD_DOT, 1.0)
    return lead


def test_the_lead_settles_on_the_vehicles_lag():
    for lag in (0.05, 0.2, -0.013):
        assert abs(fly(lag).lead_s - lag) < 1e-3


def test_not_before_the_start_up_transient_nor_for_a_vehicle_held_back():
    cfg = LeadConfig()
    assert not cfg.learns_at(0.0) and not cfg.learns_at(cfg.settle_s - 0.01) and cfg.learns_at(cfg.settle_s)
    lead = SetpointLead(lead_s=0.1)
    held_back = PD_DOT / 7.0 * -(cfg.gate_m + 0.5)  # a gust or a fault: for alpha, not the lead
    assert lead.update(0.02, held_back, PD_DOT, 1.0) == 0.1
    assert lead.update(0.02, (0.0, -0.5, 0.0), (0.0, 0.5, 0.0), 1.0) == 0.1  # too slow
    assert lead.update(0.0, (0.0, -0.5, 0.0), PD_DOT, 1.0) == 0.1


@given(
    st.lists(st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)), max_size=50),
    st.floats(0.0, 3.0),
)
def test_the_lead_stays_in_its_bounds(errors, gamma_dot):
    lead = SetpointLead(LeadConfig(max_lead_s=0.3))
    for e in errors:
        assert -0.3 <= lead.update(0.02, e, (3.0, 4.0, 0.0), gamma_dot) <= 0.3


def test_the_lead_of_each_autopilot():
    assert lead_config_for("ardupilot") == LeadConfig()
    px4 = lead_config_for("px4", simulated_drag=True)
    assert px4.initial_s == 0.06 and not px4.runup and px4.settle_off_path_only
    # PX4's lead follows its wandering lag twice as fast; ArduCopter's at 0.75 s oscillated once
    assert px4.time_constant_s == 0.75 and lead_config_for("ardupilot").time_constant_s == 1.5
    assert lead_config_for("px4").initial_s == 0.0  # no simulated drag fed forward: no measured lag
    assert not px4.learns_at(-1.0) and not LeadConfig().learns_at(-1.0)
    assert LeadConfig(runup=True).learns_at(-1.0)


def test_a_vehicle_on_its_path_learns_from_the_start_one_off_it_after_the_settling():
    cfg = LeadConfig(settle_off_path_only=True)
    assert cfg.learns_at(0.0, off_path=False) and cfg.learns_at(2.0, off_path=False)
    assert not cfg.learns_at(2.0, off_path=True) and cfg.learns_at(cfg.settle_s, off_path=True)
    assert not cfg.learns_at(-0.5, off_path=False)  # not in the run-up without runup
    assert not LeadConfig().learns_at(2.0, off_path=False)  # the default waits for every vehicle


def test_configure_starts_from_the_initial_lead():
    lead = SetpointLead(lead_s=0.3)
    lead.configure(lead_config_for("px4", simulated_drag=True))
    assert lead.lead_s == 0.06 and lead.cfg == lead_config_for("px4", simulated_drag=True)
    lead.configure(LeadConfig())
    assert lead.lead_s == 0.0


def test_the_core_learns_from_the_start_only_for_a_vehicle_that_starts_on_its_path():
    sc = load_scenario(PAPER)
    assert [AgentCore(sc, v).starts_off_path for v in sc.ids] == [False, False, True, True, True]
    for vid, learns in ((1, True), (3, False)):
        core = AgentCore(sc, vid)
        core.lead.configure(lead_config_for("px4", simulated_drag=True))
        for k in range(50):  # 1 s from t = 0, the vehicle 0.5 m behind pd(gamma) along the path
            t = k * 0.02
            c = core.coord
            v = core.vel_path(c.gamma)
            core.step(t, core.path(c.gamma) - 0.5 * v / np.linalg.norm(v), v)
        assert (core.lead.lead_s > 0.06) == learns


def test_the_lead_rate_is_the_last_updates_and_a_hold_zeroes_it():
    lead = SetpointLead()
    lead.update(0.02, PD_DOT / 7.0 * -0.7, PD_DOT, 1.0)  # 0.7 m behind: tau grows
    assert lead.rate > 0 and lead.rate == pytest.approx(lead.lead_s / 0.02)
    lead.hold()
    assert lead.rate == 0.0


def test_the_velocity_setpoint_carries_the_leads_rate():
    sc = load_scenario(PAPER)
    core = AgentCore(sc, 1)
    base = core.setpoint().vel
    core.lead.rate = 0.1
    assert np.allclose(core.setpoint().vel, np.asarray(base) * 1.1)


def test_with_its_rate_fed_forward_the_lead_brings_a_lagging_vehicle_onto_its_path_without_ringing():
    """A position loop of gain 1/s with velocity feed-forward, 0.5 m/s short of the setpoint's velocity
    (a drag not fed forward): the along-track error against pd(gamma) decays to 0 and never changes
    sign (poles -1/T and -Kp, real), where the lead without its rate overshoots."""

    def fly_loop(with_rate: bool) -> list[float]:
        lead, kp, v, d, dt = SetpointLead(LeadConfig(settle_s=0.0)), 1.0, 7.0, -0.5, 0.01
        x, errors = 0.0, []
        for k in range(int(20.0 / dt)):
            t = k * dt
            u = x - v * t
            lead.update(dt, (0.0, u, 0.0), PD_DOT, 1.0)
            v_sp = v * (1.0 + (lead.rate if with_rate else 0.0))
            x += dt * (v_sp + kp * (v * (t + lead.lead_s) - x) + d)
            errors.append(u)
        return errors

    e = fly_loop(True)
    assert abs(e[-1]) < 0.01 and max(e) <= 1e-9  # always behind, never past
    assert max(fly_loop(False)) > 0.01  # the former lead rings past pd(gamma)


def test_the_lead_holds_while_the_setpoint_is_clipped():
    """A vehicle held to its limits trails by what it is not asked to do: the lead does not learn it
    (it would wind up), and learns again once the setpoint is within the limits."""
    sc = load_scenario(PAPER)
    leads = {}
    for speed_h in (3.0, 30.0):  # the first below vehicle 1's 7 m/s, the second above
        core = AgentCore(sc, 1)
        core.lead.configure(lead_config_for("px4"))
        core.tighten_limits(replace(core.limits, speed_h=speed_h))
        clipped = []
        for k in range(50):  # 1 s from t = 0, the vehicle 0.5 m behind pd(gamma) along the path
            c = core.coord
            v = core.vel_path(c.gamma)
            out = core.step(k * 0.02, core.path(c.gamma) - 0.5 * v / np.linalg.norm(v), v)
            clipped.append(out.setpoint.clipped)
        leads[speed_h] = (core.lead.lead_s, all(clipped), any(clipped))
    assert leads[3.0] == (0.0, True, True)
    assert leads[30.0][0] > 0.0 and not leads[30.0][2]
