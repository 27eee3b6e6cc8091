"""PX4's position control (sitl_vehicle/dynamics/px4_mpc.py, its compiled kernels through the one-vehicle
holder): one step of each loop, the decoupled tilt, the limits and their anti-windup, the estimate (its
lead, its heading error and the noise that drives it, px4_estimator.py), and the held (not propagated)
setpoint and heading."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sitl_vehicle.autopilot.flight_models import default_vehicle
from sitl_vehicle.dynamics import px4_estimator as est
from sitl_vehicle.dynamics.px4_mpc import Px4McParams, Px4PositionControl, limit_xy_feedforward_first
from sitl_vehicle.dynamics.vehicle import Setpoint

G = 9.80665
HOVER = (0.0, 0.0, -10.0)
STILL = (0.0, 0.0, 0.0)


def _ctrl(**kw) -> Px4PositionControl:
    return Px4PositionControl(dataclasses.replace(Px4McParams(), **kw), full_thrust=20.0, gravity=G)


def test_the_velocity_limit_keeps_the_feedforward_first():
    # the correction is cut to what the limit leaves: |(10, 0) + k (0, 10)| = 12 at k = sqrt(44) / 10
    x, y = limit_xy_feedforward_first(10.0, 0.0, 0.0, 10.0, 12.0)
    assert (x, y) == pytest.approx((10.0, math.sqrt(44.0)))
    assert limit_xy_feedforward_first(15.0, 0.0, -3.0, 5.0, 12.0) == pytest.approx((12.0, 0.0))
    assert limit_xy_feedforward_first(1.0, 2.0, 0.5, 0.5, 12.0) == (1.5, 2.5)  # within: untouched


def test_one_step_of_the_velocity_loop_p_i_and_d_on_the_measured_acceleration():
    c = _ctrl()
    # 1 m/s too slow, no position: a = 1.8 * 1 horizontally; the integrator moves by 0.4 * 1 * dt
    fx, fy, fz = c.update(None, (1.0, 0.0, 0.0), STILL, HOVER, STILL, STILL, 1.0, 0.01)
    assert (fx, fy, fz) == pytest.approx((1.8, 0.0, -G))
    assert c.ix == pytest.approx(0.004) and c.iy == 0.0
    # accelerating at 2 m/s^2: the D term takes 0.2 of it back (the filter starts at the first sample)
    c = _ctrl()
    fx, _, _ = c.update(None, (1.0, 0.0, 0.0), STILL, HOVER, STILL, (2.0, 0.0, 0.0), 1.0, 0.01)
    assert fx == pytest.approx(1.8 - 0.4)
    # position P: 1 m behind at MPC_XY_P 0.95 asks 0.95 m/s more, hence 1.8 * 0.95 m/s^2
    c = _ctrl()
    fx, _, _ = c.update((1.0, 0.0, -10.0), STILL, STILL, HOVER, STILL, STILL, 1.0, 0.01)
    assert fx == pytest.approx(1.8 * 0.95)


def test_the_decoupled_tilt_gives_g_minus_a_z_over_g_of_the_horizontal_acceleration():
    # 3 m/s^2 north and 2 m/s^2 up fed forward
    fx, _, fz = _ctrl().update(None, STILL, (3.0, 0.0, -2.0), HOVER, STILL, STILL, 1.0, 0.01)
    assert fz == pytest.approx(-(G + 2.0)) and fx == pytest.approx(3.0 * (G + 2.0) / G)
    assert math.atan2(fx, -fz) == pytest.approx(math.atan2(3.0, G))  # tilt against g alone
    fx, _, _ = _ctrl(acc_decouple=False).update(None, STILL, (3.0, 0.0, -2.0), HOVER, STILL, STILL, 1.0, 0.01)
    assert fx == pytest.approx(3.0)


def test_the_tilt_limit_cuts_the_horizontal_force_and_the_integrator_tracks_what_was_cut():
    c = _ctrl()
    fx, _, fz = c.update(None, STILL, (20.0, 0.0, 0.0), HOVER, STILL, STILL, 1.0, 0.01)
    assert math.degrees(math.atan2(fx, -fz)) == pytest.approx(45.0) and c.lean_limited
    # 1 m/s too slow while at the limit: the integrator sees e - (2 / 1.8) (a_asked - a_out), negative
    c = _ctrl()
    c.update(None, (1.0, 0.0, 0.0), (20.0, 0.0, 0.0), HOVER, STILL, STILL, 1.0, 0.01)
    asked, out = 20.0 + 1.8, G
    assert c.ix == pytest.approx(0.4 * (1.0 - 2.0 / 1.8 * (asked - out)) * 0.01)
    # accelerating upwards the decoupled tilt produces more than asked: no anti-windup then; downwards
    # less, and the integrator tracks that too
    c = _ctrl()
    c.update(None, (1.0, 0.0, 0.0), (0.0, 0.0, -2.0), HOVER, STILL, STILL, 1.0, 0.01)
    assert c.ix == pytest.approx(0.004)
    c = _ctrl()
    c.update(None, (1.0, 0.0, 0.0), (0.0, 0.0, 2.0), HOVER, STILL, STILL, 1.0, 0.01)
    assert c.ix == pytest.approx(0.4 * (1.0 - 2.0 / 1.8 * 1.8 * 2.0 / G) * 0.01)


def test_the_vertical_integrator_stops_at_the_thrust_limit():
    c = _ctrl()
    _, _, fz = c.update(None, (0.0, 0.0, -1.0), (0.0, 0.0, -30.0), HOVER, STILL, STILL, 1.0, 0.01)
    assert fz == pytest.approx(-20.0) and c.iz == 0.0  # MPC_THR_MAX of 4 x 5 N
    c.update(None, (0.0, 0.0, -1.0), STILL, HOVER, STILL, STILL, 1.0, 0.01)
    assert c.iz == pytest.approx(-2.0 * 1.0 * 0.01)


def test_the_estimate_leads_the_airframe_by_the_gps_delay():
    p, v = _ctrl().estimate((1.0, 2.0, -10.0), (7.0, -1.0, 0.5), (2.0, 0.0, 0.0))
    assert p == pytest.approx((1.0 + 0.77, 2.0 - 0.11, -10.0)) and v == pytest.approx((7.22, -1.0, 0.5))
    veh = default_vehicle("px4")
    veh.physics.set_state(position=(0.0, 0.0, -10.0), velocity=(7.0, 0.0, 0.0))
    assert veh.position_ned[0] == pytest.approx(0.77)  # what the autopilot reports and flies


def _speed_after_holding(model: str) -> float:
    """Speed after 1 s on one setpoint (position at the vehicle, 7 m/s north, the drag fed forward)
    given at 7 m/s and not renewed."""
    veh = default_vehicle(model)
    p0 = np.array([0.0, 0.0, -10.0])
    veh.physics.set_state(position=p0, velocity=(7.0, 0.0, 0.0), motors=(veh.airframe.hover_command,) * 4)
    veh.set_motors_armed(True)
    drag = veh.airframe.drag_linear[0] / veh.airframe.mass * 7.0 if model == "px4" else 0.0
    veh.set_setpoint(Setpoint(pos=veh.position_ned, vel=np.array([7.0, 0, 0]), acc=np.array([drag, 0, 0])))
    veh.step(1.0)
    return float(veh.velocity_ned[0])


def test_px4_holds_a_setpoint_where_the_others_propagate_it():
    # PX4 flies to the held point (it brakes: 7 m past it after 1 s); ArduCopter's propagates it on
    assert _speed_after_holding("px4") < 5.0
    assert _speed_after_holding("ideal") == pytest.approx(7.0, abs=0.3)


def test_the_heading_error_turns_the_thrust_is_seeded_and_is_taken_out_by_accelerating():
    c, again, other = _ctrl(seed=4), _ctrl(seed=4), _ctrl(seed=5)
    assert c.heading_error == again.heading_error != other.heading_error  # each vehicle its own draws
    c.heading_error = math.radians(10.0)
    fx, fy = c.as_flown(5.0, 0.0, 0.0, 0.0, 0.01)
    assert (fx, fy) == pytest.approx((5.0 * math.cos(math.radians(10.0)), 5.0 * math.sin(math.radians(10.0))))
    assert c.heading_error != math.radians(10.0)  # and it moved on

    def after(accel: float) -> float:  # the same seed: the same noise, decaying differently
        e = _ctrl(seed=4)
        e.heading_error = math.radians(20.0)
        for _ in range(400):  # 4 s
            e.as_flown(5.0, 0.0, accel, 0.0, 0.01)
        return abs(math.degrees(e.heading_error))

    # at 2 m/s^2 it decays at 1/20 + 0.1 x 2 per s, at rest at 1/20: 20 deg -> 7 or 16 in 4 s, noise aside
    assert after(2.0) < after(0.0) - 5.0


def test_the_heading_noise_is_uniform_and_keeps_the_error_at_its_spread_at_rest():
    x = est.noise_seed(1)
    draws = []
    for _ in range(20000):
        u, x = est.uniform(x)
        draws.append(u)
    d = np.array(draws)
    assert d.min() >= 0.0 and d.max() < 1.0
    assert abs(d.mean() - 0.5) < 0.01 and abs(d.var() - 1.0 / 12.0) < 0.003  # uniform on [0, 1)
    assert np.histogram(d, bins=10, range=(0.0, 1.0))[0].min() > 1800  # no empty or thin tenth
    # at rest the walk is stationary at HEADING_SIGMA: over many vehicles (seeds), after 2 drift times
    ends = []
    for seed in range(1, 121):
        c = _ctrl(seed=seed)
        for _ in range(1000):  # 40 s at 25 Hz
            c.as_flown(0.0, 0.0, 0.0, 0.0, 0.04)
        ends.append(c.heading_error)
    assert 0.75 * est.HEADING_SIGMA < float(np.std(ends)) < 1.25 * est.HEADING_SIGMA


def test_px4_reports_its_estimated_heading_and_holds_it_when_the_setpoint_leaves_it_out():
    veh = default_vehicle("px4")
    psi = veh.controller.px4.heading_error
    veh.physics.set_state(position=(0.0, 0.0, -10.0), motors=(veh.airframe.hover_command,) * 4)
    assert veh.euler[2] == pytest.approx(-psi)  # the airframe points north, the estimate says -psi
    veh.set_motors_armed(True)
    veh.set_setpoint(Setpoint(pos=np.array([0.0, 0.0, -10.0]), yaw=0.3))
    for _ in range(100):  # no yaw in the stream: PX4 keeps the heading it was given, not the one it has
        veh.set_setpoint(Setpoint(pos=np.array([0.0, 0.0, -10.0])))
        veh.step(0.02)
    assert veh.controller.t_yaw == 0.3
