"""Which vehicle a restarted agent (``--rejoin``) takes over: one armed in GUIDED / OFFBOARD, or one PX4's
offboard-loss failsafe holds (its HEARTBEAT CRITICAL, no mode commanded since: the agent takes it back
into OFFBOARD); never one on the ground, disarmed, or in a mode somebody chose (a pilot's Hold says
ACTIVE)."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from etc_agent.agent.cli import AgentError
from etc_agent.agent.flight_modes import ARDUCOPTER, PX4
from etc_agent.agent.vehicle_link import Telemetry
from tests.etc_agent.agent.test_agent_clock import make_agent

ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
CRITICAL, ACTIVE = mavlink.MAV_STATE_CRITICAL, mavlink.MAV_STATE_ACTIVE
IN_AIR, ON_GROUND = mavlink.MAV_LANDED_STATE_IN_AIR, mavlink.MAV_LANDED_STATE_ON_GROUND
OFFBOARD, POSCTL, HOLD = 6 << 16, 3 << 16, 4 << 16 | 3 << 24


def vehicle(kind, custom_mode: int, status: int, armed: bool = True, landed: int = IN_AIR):
    tm = Telemetry(base_mode=ARMED if armed else 0, custom_mode=custom_mode, system_status=status)
    tm.landed_state = landed
    return SimpleNamespace(tm=tm, kind=kind, in_guided=lambda: kind.in_guided(tm.custom_mode))


@pytest.mark.parametrize(
    ("veh", "regain"),
    [
        (vehicle(PX4, OFFBOARD, ACTIVE), False),
        (vehicle(ARDUCOPTER, mavlink.COPTER_MODE_GUIDED, ACTIVE), False),
        (vehicle(PX4, POSCTL, CRITICAL), True),  # PX4 v1.15 SIH after COM_OF_LOSS_T
        (vehicle(PX4, HOLD, CRITICAL), True),
    ],
)
def test_a_vehicle_in_guided_or_held_by_the_offboard_loss_failsafe_is_taken_over(tmp_path, veh, regain):
    a = make_agent(tmp_path)
    a.check_rejoinable(veh)
    assert a.regain_guided is regain


@pytest.mark.parametrize(
    "veh",
    [
        vehicle(PX4, HOLD, ACTIVE),  # a Hold somebody commanded
        vehicle(PX4, POSCTL, CRITICAL, armed=False),
        vehicle(PX4, POSCTL, CRITICAL, landed=ON_GROUND),
        vehicle(ARDUCOPTER, mavlink.COPTER_MODE_LOITER, CRITICAL),  # ArduCopter stays in GUIDED itself
        vehicle(PX4, OFFBOARD, ACTIVE, armed=False),
    ],
)
def test_a_vehicle_somebody_else_flies_or_that_is_not_flying_is_refused(tmp_path, veh):
    a = make_agent(tmp_path)
    with pytest.raises(AgentError, match="cannot rejoin: .* system status"):
        a.check_rejoinable(veh)
    assert not a.regain_guided
