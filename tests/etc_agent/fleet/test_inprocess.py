"""The in-process fleet's SITL vehicle model: its frame conversions on plain floats are LocalFrame's."""

import numpy as np
import pytest

from etc_agent.coordination.agent_core import AgentCore, SetpointENU
from etc_agent.fleet.inprocess import sitl_vehicles
from network.scenario import load_scenario
from tests.paths import PAPER


@pytest.mark.parametrize("personality", ["ardupilot", "px4"])
def test_the_vehicle_model_converts_as_its_local_frame(personality):
    sc = load_scenario(PAPER)
    agents = {v.id: AgentCore(sc, v.id) for v in sc.vehicles}
    model = sitl_vehicles(sc, agents, -3.0, personality=personality)[3]
    sp = SetpointENU(
        np.array([12.5, -40.25, 21.0]), np.array([1.5, 6.75, -0.5]), np.array([0.25, -1.0, 0.125])
    )
    model.command(sp, -3.0)
    frame = model.frame
    got = model.v.setpoint
    assert got.pos == tuple(frame.position_to_ned(sp.pos).tolist())
    assert got.vel == tuple(frame.vector_to_ned(sp.vel).tolist())
    assert got.acc == tuple(frame.vector_to_ned(sp.acc).tolist())
    model.advance(-1.5)  # flown on that setpoint: off the hover, moving
    pos, vel = model.state()
    assert np.linalg.norm(vel) > 0.5
    assert np.array_equal(pos, frame.position_to_enu(model.v.position_ned))
    assert np.array_equal(vel, frame.vector_to_enu(model.v.velocity_ned))
