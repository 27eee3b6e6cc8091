"""The setpoint lead: it settles on the vehicle's own lag and stays within its bounds."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from etc_agent.lead import LeadConfig, SetpointLead


def fly_lagging_vehicle(lag_s: float, seconds: float = 20.0, dt: float = 0.02) -> SetpointLead:
    """A vehicle on a straight line at 7 m/s that trails its setpoint by ``lag_s``: its error against
    pd(gamma) is (lead - lag) * speed along the path."""
    lead = SetpointLead()
    pd_dot = np.array([0.0, 7.0, 0.0])
    for _ in range(int(seconds / dt)):
        e_pf = pd_dot * (lead.lead_s - lag_s)
        lead.update(dt, e_pf, pd_dot, 1.0)
    return lead


def test_the_lead_settles_on_the_vehicles_lag():
    for lag in (0.05, 0.2, -0.013):
        assert abs(fly_lagging_vehicle(lag).lead_s - lag) < 1e-3 * max(1.0, abs(lag) * 100)


def test_frozen_when_the_desired_speed_is_too_low():
    lead = SetpointLead(LeadConfig(min_speed=1.0), lead_s=0.1)
    assert lead.update(0.02, (0.0, -5.0, 0.0), (0.0, 0.5, 0.0), 1.0) == 0.1
    assert lead.update(0.0, (0.0, -5.0, 0.0), (0.0, 7.0, 0.0), 1.0) == 0.1


@given(
    st.lists(st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)), max_size=50),
    st.floats(0.0, 3.0),
)
def test_the_lead_stays_in_its_bounds(errors, gamma_dot):
    lead = SetpointLead(LeadConfig(max_lead_s=0.5))
    for e in errors:
        tau = lead.update(0.02, e, (3.0, 4.0, 0.0), gamma_dot)
        assert -0.5 <= tau <= 0.5
