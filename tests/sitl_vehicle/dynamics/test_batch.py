"""A fleet of vehicle cores stepped as one batch (VehicleBatch) against each stepped alone (Vehicle.step):
the same kernel on the same inputs, so the same floats (ArduCopter's and PX4's position controls and
PX4's estimator included)."""

from __future__ import annotations

import math

import numpy as np

from sitl_vehicle.autopilot.flight_models import MODELS, default_vehicle
from sitl_vehicle.dynamics.controller import CONTROLLER_SIZE
from sitl_vehicle.dynamics.guided_psc import PSC_SIZE
from sitl_vehicle.dynamics.physics import BODY_SIZE
from sitl_vehicle.dynamics.px4_mpc import P_HEADING
from sitl_vehicle.dynamics.vehicle import Setpoint, Vehicle, VehicleBatch
from sitl_vehicle.dynamics.wind import Gust, WindModel


def _fleet() -> list[Vehicle]:
    """Every flight model, calm and windy (steady, a gust, turbulence), from different states."""
    out = []
    for k, name in enumerate(MODELS):
        for windy in (False, True):
            wind = (
                WindModel((1.0 + k, -0.5, 0.2), [Gust(1.0, 2.0, (0.0, 3.0, 0.0))], 1.0, 7 + k)
                if windy
                else None
            )
            v = default_vehicle(name, wind)
            v.physics.set_state(position=(k, 2.0 * windy, -10.0), motors=(v.airframe.hover_command,) * 4)
            v.set_motors_armed(True)
            out.append(v)
    return out


def _state(v: Vehicle) -> np.ndarray:
    """Everything the vehicle core keeps and reports: body, controller, both position controls' states,
    and the position, velocity and heading the autopilot reports (PX4's estimate of them)."""
    c = v.controller
    return np.concatenate(
        [v.physics.state, c.state, c._psc_state, c._px4_state, v.position_ned, v.velocity_ned, v.euler]
    )


def _fly(vehicles: list[Vehicle], step) -> np.ndarray:
    """A 3 s circle of setpoints at 50 Hz (each vehicle its own phase); every state after every tick."""
    rows = []
    for tick in range(150):
        t = 0.02 * tick
        for i, v in enumerate(vehicles):
            c, s = math.cos(0.3 * t + i), math.sin(0.3 * t + i)
            v.set_setpoint(
                Setpoint(
                    pos=np.array([5 * c, 5 * s, -10.0]),
                    vel=np.array([-1.5 * s, 1.5 * c, 0.0]),
                    acc=np.zeros(3),
                )
            )
        step(0.02)
        rows.append([_state(v) for v in vehicles])
    return np.array(rows)


def test_a_batch_gives_the_floats_of_each_vehicle_alone():
    alone = _fleet()
    together = _fleet()
    batch = VehicleBatch(together)
    a = _fly(alone, lambda dt: [v.step(dt) for v in alone])
    b = _fly(together, batch.step)
    assert np.isfinite(a).all()
    assert np.max(np.abs(a - b)) <= 1e-9
    assert np.array_equal(a, b)  # the same kernel: bit for bit
    # and they flew: every vehicle moved off its start
    assert np.all(np.abs(a[-1, :, 0]) + np.abs(a[-1, :, 1]) > 0.5)
    # the px4 model's estimator ran in both: its heading error walked
    px4 = [i for i, v in enumerate(alone) if v.controller.px4 is not None]
    assert px4, "no px4 vehicle in the fleet"
    heading = BODY_SIZE + CONTROLLER_SIZE + PSC_SIZE + P_HEADING
    assert np.all(a[-1, px4, heading] != a[0, px4, heading])


def test_a_vehicle_in_a_batch_still_takes_commands_and_reports_its_state():
    vs = _fleet()[:2]
    batch = VehicleBatch(vs)
    vs[0].set_setpoint(Setpoint(pos=np.array([0.0, 20.0, -10.0])))
    batch.step([1.0, 0.0])  # one vehicle each its own time step
    assert vs[0].time == 1.0 and vs[1].time == 0.0
    assert vs[0].velocity_ned[1] > 0.5
    np.testing.assert_array_equal(vs[0].position_ned, batch.body[0, :3])
