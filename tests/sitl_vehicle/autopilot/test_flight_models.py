"""The bundled vehicle's flight models: which personality each needs, the parameters each answers and
obeys, and the PX4 model's airframe flying as PX4 SIH's does."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl_vehicle.autopilot.flight_models import (
    MODELS,
    apply_params,
    build_vehicle,
    controller_limits,
    flight_model,
    param_table,
)
from sitl_vehicle.dynamics.vehicle import Setpoint


def test_each_model_names_the_personality_it_needs():
    assert flight_model("ideal", "px4").name == "ideal" and flight_model("ideal", "ardupilot")
    assert flight_model(None, "ardupilot").name == "arducopter" and flight_model(None, "px4").name == "px4"
    with pytest.raises(ValueError, match="needs the ardupilot personality"):
        flight_model("arducopter", "px4")
    with pytest.raises(ValueError, match="needs the px4 personality"):
        flight_model("px4", "ardupilot")
    with pytest.raises(ValueError, match="expected one of ideal, arducopter, px4"):
        flight_model("betaflight", "px4")
    assert set(MODELS) == {"ideal", "arducopter", "px4"}


def test_the_px4_personality_loses_offboard_after_half_a_wall_second_at_any_speedup():
    model = flight_model(None, "px4")
    assert param_table(model, "px4", 1).get("COM_OF_LOSS_T") == 0.5  # PX4 SITL's, at speedup 1
    assert param_table(model, "px4", 1, 4.0).get("COM_OF_LOSS_T") == 2.0  # 0.5 s x the speed factor


def test_the_px4_model_reports_its_airframe_read_only_and_flies_px4_position_control():
    model = flight_model("px4", "px4")
    params = param_table(model, "px4", 3)
    assert params.get("SIH_MASS") == 1.0 and params.get("SIH_KDV") == 1.0
    assert not params.set("SIH_KDV", 2.0) and params.get("SIH_KDV") == 1.0  # refused, not taken silently
    assert not param_table(flight_model("ideal", "px4"), "px4", 3).has("SIH_KDV")
    vehicle = build_vehicle(model, params)
    q = vehicle.controller.px4.params
    assert (q.xy_p, q.xy_vel_p, q.xy_vel_i, q.xy_vel_d, q.acc_decouple) == (0.95, 1.8, 0.4, 0.2, True)
    assert q.gps_delay == pytest.approx(0.11)  # EKF2_GPS_DELAY 110 ms
    assert params.set("MPC_XY_VEL_P_ACC", 2.5) and params.set("MPC_ACC_DECOUPLE", 0)
    apply_params(vehicle, model, params)
    assert vehicle.controller.px4.params.xy_vel_p == 2.5 and not vehicle.controller.px4.params.acc_decouple
    assert build_vehicle(flight_model("ideal", "px4"), params).controller.px4 is None
    lim = controller_limits(params)
    assert lim.max_tilt == pytest.approx(math.radians(45.0))
    assert lim.max_accel_xy == pytest.approx(9.80665)  # g tan 45 deg: PX4 bounds by the tilt alone


def _cruise_pitch_deg(model_name: str, personality: str, acc_ff: float) -> float:
    """Pitch (deg, nose down positive) after 20 s of a 7 m/s cruise north at 10 m, with ``acc_ff`` m/s^2
    fed forward north."""
    model = flight_model(model_name, personality)
    v = build_vehicle(model, param_table(model, personality, 1))
    p0 = np.array([0.0, 0.0, -10.0])
    v.physics.set_state(position=p0, velocity=np.array([7.0, 0, 0]), motors=(v.airframe.hover_command,) * 4)
    v.set_motors_armed(True)
    for k in range(1000):
        t = k * 0.02
        v.set_setpoint(
            Setpoint(pos=p0 + [7.0 * t, 0, 0], vel=np.array([7.0, 0, 0]), acc=np.array([acc_ff, 0, 0]))
        )
        v.step(0.02)
    _, pitch, _ = v.euler
    return -math.degrees(pitch)


def test_the_px4_model_leans_into_px4_sih_drag_and_the_ideal_one_does_not():
    # 1 N/(m/s) on 1 kg: 7 m/s^2 at 7 m/s, atan(7 / g) = 35.5 deg; the Iris needs 2.15 m/s^2, about 12 deg
    assert _cruise_pitch_deg("px4", "px4", 7.0) == pytest.approx(35.5, abs=1.5)
    assert _cruise_pitch_deg("ideal", "px4", 0.0) < 16.0
