"""The setpoint lead: it settles on how far the vehicle trails its setpoint, ignores transients, and
stays within its bounds."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from etc_agent.lead import LeadConfig, SetpointLead

V = np.array([0.0, 7.0, 0.0])  # the setpoint's velocity: a straight line at 7 m/s


def fly(lag_s: float, offset_m: float = 0.0, seconds: float = 20.0, dt: float = 0.02) -> SetpointLead:
    """A vehicle that trails its setpoint by ``lag_s`` (plus ``offset_m`` along the path)."""
    lead = SetpointLead()
    for _ in range(int(seconds / dt)):
        lead.update(dt, -V * lag_s + offset_m * V / 7.0, V)
    return lead


def test_the_lead_settles_on_the_vehicles_lag():
    for lag in (0.05, 0.12, -0.013):
        assert abs(fly(lag).lead_s - lag) < 1e-4


def test_an_offset_beyond_the_gate_is_a_transient_not_a_lag():
    # the paper's vehicle 4 starts 4 m behind its path: the lead must not chase it
    assert fly(0.05, offset_m=-4.0).lead_s == 0.0


def test_frozen_when_the_setpoint_is_slow():
    lead = SetpointLead(LeadConfig(min_speed=1.0), lead_s=0.1)
    assert lead.update(0.02, (0.0, -0.5, 0.0), (0.0, 0.5, 0.0)) == 0.1
    assert lead.update(0.0, (0.0, -0.5, 0.0), V) == 0.1


@given(
    st.lists(st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)), max_size=50),
    st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-50, 50)),
)
def test_the_lead_stays_in_its_bounds(errors, v_sp):
    lead = SetpointLead(LeadConfig(max_lead_s=0.3))
    for e in errors:
        assert -0.3 <= lead.update(0.02, e, v_sp) <= 0.3
