"""ArduCopter-style GUIDED position control (sitl_vehicle/dynamics/guided_psc.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from etc_agent.lab import manoeuvres as mv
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
def test_shaped_acceleration_respects_the_jerk_and_correction_limits(vx, px, ax):
    q = PscParams()
    psc = GuidedPositionControl(q)
    dt = 0.005
    prev = None
    for _ in range(200):
        psc.update((px, 0.0, -10.0), (vx, 0.0, 0.0), (ax, 0.0, 0.0), (0, 0, -10.0), (0, 0, 0), 0.0, 1.5, dt)
        a = math.hypot(psc.at[0], psc.at[1])
        assert a <= q.accel_xy + abs(ax) + 1e-9  # WPNAV_ACCEL bounds the correction, not the command's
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


def test_commanded_acceleration_beyond_wpnav_accel_reaches_the_target():
    # ArduCopter SITL's desired acceleration follows a 3.4 m/s^2 commanded one on the S curve
    # (WPNAV_ACCEL 2.5 m/s^2): the limit is on the shaping's correction
    psc = GuidedPositionControl(PscParams())
    a, dt = 3.5, 0.005
    for k in range(1600):  # 8 s: the jerk-limited onset's lag made up
        t = k * dt
        psc.update((0.0, 0.5 * a * t * t, -10.0), (0.0, a * t, 0.0), (0.0, a, 0.0), (0, 0, -10.0), (0, 0, 0),
                   0.0, 1.5, dt)  # fmt: skip
    assert psc.at[1] == pytest.approx(a, abs=0.05)


def _fly(v: Vehicle, m: mv.Manoeuvre, hz: float = 50.0) -> mv.Track:
    """Hover at 10 m, then stream ``m`` (setpoints held between updates), as a client does."""
    p0 = np.array([0.0, 0.0, -10.0])
    v.physics.set_state(position=p0, motors=(v.airframe.hover_command,) * 4)
    v.set_motors_armed(True)
    v.set_setpoint(Setpoint(pos=p0, vel=np.zeros(3), acc=np.zeros(3), yaw=0.0))
    v.step(3.0)
    tr = mv.Track(m.name)
    for k in range(int(m.record_s * hz)):
        t = k / hz
        tr.t.append(t)
        tr.pos.append(tuple(v.position_ned - p0))
        tr.vel.append(tuple(v.velocity_ned))
        if t <= m.stream_s:
            c = m.command(t)
            pos = None if c.pos is None else p0 + c.pos
            v.set_setpoint(Setpoint(pos=pos, vel=None if c.vel is None else np.array(c.vel),
                                    acc=None if c.acc is None else np.array(c.acc)))  # fmt: skip
        v.step(1.0 / hz)
    return tr


def test_velocity_only_stream_is_followed_to_its_integral():
    # ArduCopter SITL: 2.8 m behind the velocity's integral when the braking starts, 0.15 m off it at the
    # end (bench/fidelity.py); following the velocity alone, with no position target, lags 4.1 m
    figs = mv.velocity_figures(_fly(_arducopter(), mv.velocity_only(1.0)))
    assert 2.2 < figs["pos_lag_brake"] < 3.5
    assert figs["pos_offset_end"] < 0.3


def test_s_curve_is_followed_across_the_path_as_arducopter_does():
    # ArduCopter SITL: 0.46 m RMS, 0.75 m at most (bench/fidelity.py); a shaping that caps the commanded
    # acceleration at WPNAV_ACCEL leaves the curve by 1.8 m
    m = mv.s_curve()
    figs = mv.curve_figures(_fly(_arducopter(), m), m, mv.s_curve_reference()[1])
    assert figs["rms"] < 0.6 and figs["max"] < 0.95


def test_heading_free_targets_turn_the_vehicle_to_face_its_velocity_at_atc_slew_yaw():
    # ArduCopter SITL in GUIDED with the yaw ignored turns to face its motion at about 60 deg/s
    v = _arducopter()
    yaws = []
    m = mv.line(-1.0)  # south
    p0 = np.array([0.0, 0.0, -10.0])
    v.physics.set_state(position=p0, motors=(v.airframe.hover_command,) * 4)
    v.set_motors_armed(True)
    v.set_setpoint(Setpoint(pos=p0, vel=np.zeros(3), acc=np.zeros(3), yaw=0.0))
    v.step(3.0)
    for k in range(300):
        c = m.command(k * 0.02)
        v.set_setpoint(Setpoint(pos=p0 + c.pos, vel=np.array(c.vel), acc=np.array(c.acc)))
        v.step(0.02)
        yaws.append(v.euler[2])
    assert abs(abs(yaws[-1]) - math.pi) < math.radians(3.0)
    rates = np.abs(np.diff(np.unwrap(yaws))) / 0.02
    assert rates.max() < math.radians(75.0)  # slewed, not stepped
    assert 2.5 < next(i for i, y in enumerate(yaws) if abs(y) > math.radians(170.0)) * 0.02 < 4.5


def test_a_given_heading_is_held():
    v = _arducopter()
    m = mv.line(-1.0)
    p0 = np.array([0.0, 0.0, -10.0])
    v.physics.set_state(position=p0, motors=(v.airframe.hover_command,) * 4)
    v.set_motors_armed(True)
    for k in range(300):
        c = m.command(k * 0.02)
        v.set_setpoint(Setpoint(pos=p0 + c.pos, vel=np.array(c.vel), acc=np.array(c.acc), yaw=0.3))
        v.step(0.02)
    assert v.euler[2] == pytest.approx(0.3, abs=0.05)  # not turned south
