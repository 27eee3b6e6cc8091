"""The compiled kernels made ready before a fleet's processes start (``network/jit.py``).

A process loads the kernels' machine code from the on-disk cache in well under a second; when the cache
is cold (a fresh machine, a kernel just changed) the first caller compiles them, about 15 CPU seconds.
Ten children compiling at once on two cores would pass their READY timeout, so the launcher compiles them
first, once, by calling what the processes call: a vehicle core of the fleet's flight model stepped
(``Vehicle.step``), and an agent's tick rehearsed (:func:`etc_agent.coordination.rehearsal.rehearse`).
"""

from __future__ import annotations

import numpy as np

from etc_agent.coordination.rehearsal import rehearse
from network.scenario import Scenario
from sitl_vehicle.autopilot.flight_models import default_vehicle, flight_model
from sitl_vehicle.dynamics.vehicle import Setpoint
from sitl_vehicle.dynamics.wind import WindModel


def warm_kernels(scenario: Scenario, controller: str | None, personality: str, vehicle: bool = True) -> None:
    """Compile (or load) the kernels an ``etc-agent`` and (``vehicle``) a ``sitl-vehicle`` of
    ``controller`` run."""
    rehearse(scenario)
    if not vehicle:
        return
    wind = WindModel(turbulence_intensity=1.0)  # the windy kernels too: a scenario may have wind
    v = default_vehicle(flight_model(controller, personality).name, wind)
    v.physics.set_state(position=(0.0, 0.0, -10.0), motors=(v.airframe.hover_command,) * 4)
    v.set_motors_armed(True)
    v.set_setpoint(Setpoint(pos=np.array([0.0, 0.0, -10.0])))
    v.step(0.02)
