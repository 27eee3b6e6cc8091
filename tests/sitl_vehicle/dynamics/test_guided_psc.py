"""ArduCopter-style GUIDED position control (sitl_vehicle/dynamics/guided_psc.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sitl_vehicle.autopilot.params import ParamTable, psc_params
from sitl_vehicle.dynamics.airframe import ARDUCOPTER_SITL_QUAD
from sitl_vehicle.dynamics.guided_psc import GuidedPositionControl, PscParams, sqrt_ctrl
from sitl_vehicle.dynamics.vehicle import Setpoint, Vehicle


@given(st.floats(-100, 100), st.floats(0.01, 5), st.floats(0.1, 10))
def test_sqrt_ctrl_is_odd_monotone_and_linear_near_zero(err, kp, accel):
    out = sqrt_ctrl(err, kp, accel)
    assert sqrt_ctrl(-err, kp, accel) == pytest.approx(-out)
    assert out * err >= 0.0
    assert abs(out) <= kp * abs(err) + 1e-9  # never more than the linear law
    if abs(err) <= accel / kp**2:
        assert out == pytest.approx(kp * err)


@given(st.floats(-5, 5), st.floats(-5, 5), st.floats(-3, 3))
def test_shaped_acceleration_respects_the_jerk_and_acceleration_limits(vx, px, ax):
    q = PscParams()
    psc = GuidedPositionControl(q)
    dt = 0.005
    prev = None
    for _ in range(200):
        psc.update((px, 0.0, -10.0), (vx, 0.0, 0.0), (ax, 0.0, 0.0), (0, 0, -10.0), (0, 0, 0), 0.0, 1.5, dt)
        a = math.hypot(psc.at[0], psc.at[1])
        assert a <= q.accel_xy + 1e-9
        if prev is not None:
            assert math.hypot(psc.at[0] - prev[0], psc.at[1] - prev[1]) <= q.jerk_xy * dt + 1e-9
        prev = tuple(psc.at[:2])


def test_psc_params_from_the_table_in_si_units():
    t = ParamTable("ardupilot", 1)
    q = psc_params(t)
    assert q == PscParams()  # the table's ArduCopter defaults are the model's
    assert t.set("PSC_VELXY_IMAX", 500.0) and t.set("WPNAV_ACCEL", 100.0) and t.set("ANGLE_MAX", 2000)
    q = psc_params(t)
    assert q.vel_xy_imax == 5.0 and q.accel_xy == 1.0 and q.angle_max == pytest.approx(math.radians(20.0))


def _line(v: Vehicle, accel: float) -> float:
    """Lag (m) behind a 2 m/s^2 ramp after 3 s, setpoints p+v+a at 50 Hz."""
    p0 = np.array([0.0, 0.0, -10.0])
    v.physics.set_state(position=p0, motors=(v.airframe.hover_command,) * 4)
    v.set_motors_armed(True)
    v.set_setpoint(Setpoint(pos=p0, vel=np.zeros(3), acc=np.zeros(3), yaw=0.0))
    v.step(3.0)
    for k in range(150):
        t = k * 0.02
        v.set_setpoint(
            Setpoint(
                pos=p0 + [0.5 * accel * t * t, 0, 0],
                vel=np.array([accel * t, 0, 0]),
                acc=np.array([accel, 0, 0]),
            )
        )
        v.step(0.02)
    return 0.5 * accel * 3.0**2 - v.position_ned[0]


def _arducopter() -> Vehicle:
    return Vehicle(ARDUCOPTER_SITL_QUAD, psc=PscParams())


def test_arducopter_model_lags_a_ramp_as_arducopter_does_and_the_cascade_does_not():
    # ArduCopter SITL: about 0.4-0.6 m behind while accelerating at 2 m/s^2 (bench/guided_response.py)
    assert 0.3 < _line(_arducopter(), 2.0) < 0.8
    assert abs(_line(Vehicle(), 2.0)) < 0.15


def _gap_closing(v: Vehicle, gap: float = 2.0) -> tuple[float, float]:
    """Seconds until half / 90 % of a ``gap`` step ahead in the commanded position is closed, cruising
    north at 7 m/s (the command's velocity unchanged by the step)."""
    p0 = np.array([0.0, 0.0, -10.0])
    v.physics.set_state(position=p0, velocity=np.array([7.0, 0, 0]), motors=(v.airframe.hover_command,) * 4)
    v.set_motors_armed(True)
    dt, k_step, err0, out = 0.02, 500, 0.0, []
    for k in range(1000):  # the step at 10 s, recorded to 20 s
        step = gap if k >= k_step else 0.0
        ref = 7.0 * k * dt + step
        v.set_setpoint(Setpoint(pos=p0 + [ref, 0, 0], vel=np.array([7.0, 0, 0]), acc=np.zeros(3), yaw=0.0))
        v.step(dt)
        err = v.position_ned[0] - (7.0 * (k + 1) * dt + step)
        if k == k_step - 1:
            err0 = err
        if k >= k_step and len(out) < 2 and err - err0 >= gap * ((0.5, 0.9)[len(out)] - 1.0):
            out.append((k + 1 - k_step) * dt)
    out += [math.inf] * (2 - len(out))  # never closed
    return out[0], out[1]


def test_arducopter_model_closes_a_position_gap_as_arducopter_does():
    # ArduCopter SITL: half of a 2 m step ahead closed in 1.3 s, 90 % in 2.1 s (bench/guided_response.py);
    # a target that keeps to the command's velocity and leaves the gap (as a slow shaping would) fails
    half, ninety = _gap_closing(_arducopter())
    assert 1.0 < half < 1.7 and 1.6 < ninety < 2.6


def test_guid_timeout_stop_returns_to_the_propagated_point():
    v = _arducopter()
    p0 = np.array([0.0, 0.0, -10.0])
    v.physics.set_state(position=p0, velocity=np.array([7.0, 0, 0]), motors=(v.airframe.hover_command,) * 4)
    v.set_motors_armed(True)
    v.set_setpoint(Setpoint(pos=p0, yaw=0.0))  # position only: braked at WPNAV_ACCEL, then flown back
    peak = 0.0
    for _ in range(300):
        v.step(0.05)
        peak = max(peak, v.position_ned[0])
    assert 8.0 < peak < 16.0  # 7 m/s braked at about 2.5 m/s^2 with jerk-limited onset
    assert abs(v.position_ned[0]) < 0.5
