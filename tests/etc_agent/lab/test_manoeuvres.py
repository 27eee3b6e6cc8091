"""The response figures on synthetic tracks whose answer is known (etc_agent/lab/manoeuvres.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from etc_agent.lab import manoeuvres as mv

DT = 0.02  # 50 Hz, as the vehicle's positions come


def _track(m: mv.Manoeuvre, pos_of, vel_of=None, end: float | None = None) -> mv.Track:
    """A track of ``m`` sampled at 50 Hz: position ``pos_of(t)`` and velocity ``vel_of(t)``."""
    tr = mv.Track(m.name)
    for k in range(int(round((end or m.record_s) / DT)) + 1):
        t = k * DT
        tr.t.append(t)
        tr.pos.append(tuple(map(float, pos_of(t))))
        tr.vel.append(tuple(map(float, vel_of(t))) if vel_of else (0.0, 0.0, 0.0))
        if t <= m.stream_s:
            tr.last_setpoint_s = t
    return tr


def test_trapezoid_profile_is_continuous_and_covers_its_length():
    p = mv.Trapezoid.over(100.0)
    assert p.length == pytest.approx(100.0)
    assert p.at(p.total) == (pytest.approx(100.0), 0.0, 0.0)
    for t in (p.t_accel, p.t_brake):
        before, after = p.at(t - 1e-9), p.at(t + 1e-9)
        assert before[0] == pytest.approx(after[0], abs=1e-6)
        assert before[1] == pytest.approx(after[1], abs=1e-6)
    with pytest.raises(ValueError, match="too short"):
        mv.Trapezoid.over(10.0)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_track_behind_by_a_constant_gives_that_lag_and_no_overshoot(sign):
    m = mv.line(sign)
    tr = _track(m, lambda t: m.reference(t) - np.array([sign * 0.5, 0.0, 0.0]))
    f = mv.line_figures(tr, sign)
    assert f["lag"] == pytest.approx(0.5)
    assert f["cruise_rms"] == pytest.approx(0.5)
    assert f["overshoot"] == 0.0
    assert f["cross_max"] == 0.0


def test_a_track_ahead_overshoots_by_as_much_and_leads():
    m = mv.line()
    tr = _track(m, lambda t: m.reference(t) + np.array([0.3, 0.2, 0.0]))
    f = mv.line_figures(tr)
    assert f["lag"] == pytest.approx(-0.3)
    assert f["overshoot"] == pytest.approx(0.3)
    assert f["cross_max"] == pytest.approx(0.2)
    assert f["cruise_rms"] == pytest.approx(math.hypot(0.3, 0.2))


def test_a_track_delayed_in_time_lags_by_the_distance_flown_in_that_time():
    """Delayed by d while accelerating at a from rest: behind by a d t - a d^2 / 2 at t >= d; the mean over
    the acceleration [0, t_a] is close to the integral's."""
    m, d, p = mv.line(), 0.4, mv.Trapezoid()
    tr = _track(m, lambda t: m.reference(t - d))
    t_a, a = p.t_accel, p.accel
    # mean over [0, t_a] of the behind-distance: [0, d): a t^2 / 2; [d, t_a]: a d t - a d^2 / 2
    integral = a * d**3 / 6 + a * d * (t_a**2 - d**2) / 2 - a * d**2 / 2 * (t_a - d)
    assert mv.line_figures(tr)["lag"] == pytest.approx(integral / t_a, rel=0.02)
    assert mv.line_figures(tr)["cruise_rms"] == pytest.approx(p.speed * d, rel=1e-3)


def test_stop_time_counts_from_the_last_setpoint_until_below_half_a_metre_per_second():
    m = mv.stream_stop()
    last = m.stream_s

    def vel(t):  # 7 m/s until the stream stops, then slowing linearly to rest over 3 s
        return (-max(0.0, 7.0 * (1.0 - max(0.0, t - last) / 3.0)), 0.0, 0.0)

    tr = _track(m, lambda t: (0.0, 0.0, 0.0), vel)
    assert mv.stop_time(tr) == pytest.approx(3.0 * 6.5 / 7.0, abs=DT)
    never = _track(m, lambda t: (0.0, 0.0, 0.0), lambda t: (-7.0, 0.0, 0.0))
    assert math.isnan(mv.stop_time(never))


def test_a_first_order_step_rises_and_settles_as_its_time_constant_says():
    m, tau = mv.position_step(), 1.5
    tr = _track(m, lambda t: (mv.STEP_M * (1.0 - math.exp(-t / tau)), 0.0, 0.0))
    f = mv.step_figures(tr)
    assert f["rise"] == pytest.approx(tau * math.log(9.0), abs=DT)
    assert f["overshoot"] == pytest.approx(0.0, abs=1e-9)
    assert f["settle"] == pytest.approx(tau * math.log(mv.STEP_M / mv.SETTLE_BAND_M), abs=DT)


def test_a_step_that_overshoots_and_one_that_never_settles():
    m = mv.position_step(-1.0)
    bump = _track(m, lambda t: (-mv.STEP_M * min(1.0, t) - (0.8 if 1.0 < t < 2.0 else 0.0), 0.0, 0.0))
    f = mv.step_figures(bump, -1.0)
    assert f["overshoot"] == pytest.approx(0.8)
    assert f["settle"] == pytest.approx(2.0, abs=DT)
    short = _track(m, lambda t: (-0.5 * t, 0.0, 0.0))
    assert math.isnan(mv.step_figures(short, -1.0)["settle"])


def test_velocity_figures_of_an_exact_and_of_a_delayed_track():
    m = mv.velocity_only()
    p = mv.Trapezoid(mv.VELOCITY_SPEED, mv.ACCEL, mv.VELOCITY_CRUISE_S)
    exact = _track(m, m.reference, lambda t: (p.at(t)[1], 0.0, 0.0))
    f = mv.velocity_figures(exact)
    assert f["vel_rms"] == pytest.approx(0.0, abs=1e-12)
    assert f["pos_lag_brake"] == pytest.approx(0.0, abs=1e-12)
    assert f["pos_offset_end"] == pytest.approx(0.0, abs=1e-12)
    d = 0.2
    late = _track(m, lambda t: m.reference(t - d), lambda t: (p.at(t - d)[1], 0.0, 0.0))
    f = mv.velocity_figures(late)
    assert f["pos_lag_brake"] == pytest.approx(mv.VELOCITY_SPEED * d, rel=0.02)
    assert f["speed_lag"] == pytest.approx(mv.ACCEL * d, rel=0.1)
    assert f["pos_offset_end"] == pytest.approx(0.0, abs=1e-9)


def test_curve_figures_of_a_track_off_by_a_constant():
    m = mv.s_curve()
    _, moving = mv.s_curve_reference()
    tr = _track(m, lambda t: m.reference(t) + np.array([0.0, 0.3, -0.4]))
    f = mv.curve_figures(tr, m, moving)
    assert f["rms"] == pytest.approx(0.5)
    assert f["max"] == pytest.approx(0.5)


def test_s_curve_reference_moves_at_the_profile_speed_and_stays_on_the_curve():
    ref, total = mv.s_curve_reference()
    p0, v0, _ = ref(0.0)
    assert np.allclose(p0, 0.0) and np.allclose(v0, 0.0)
    _, v, _ = ref(total / 2)
    assert float(np.linalg.norm(v)) == pytest.approx(mv.SPEED)
    assert np.allclose(ref(total)[0], mv.S_CURVE_POINTS[-1])


def test_tilt_and_clock_ratio():
    assert mv.tilt_deg(0.0, 0.0) == 0.0
    assert mv.tilt_deg(math.radians(20.0), 0.0) == pytest.approx(20.0)
    assert mv.tilt_deg(0.0, math.radians(-30.0)) == pytest.approx(30.0)
    tr = mv.Track("x", tilt_deg=[3.0, 12.5, 7.0], wall_s=10.0, vehicle_s=19.0)
    assert mv.max_tilt(tr) == 12.5
    assert mv.clock_ratio(tr, 2.0) == pytest.approx(0.95)
    assert math.isnan(mv.max_tilt(mv.Track("empty")))


@pytest.mark.parametrize(
    ("bundled", "real", "unit", "ok"),
    [
        (1.24, 1.0, "m", True),
        (1.26, 1.0, "m", False),
        (0.76, 1.0, "s", True),
        (0.74, 1.0, "s", False),
        (0.14, 0.10, "m", True),  # below 0.2 m: within 0.05 m
        (0.16, 0.10, "m", False),
        (0.12, 0.10, "s", True),  # the absolute band is for metres only
        (0.13, 0.10, "s", False),
        (-0.5, 0.5, "m", False),
        (math.nan, 1.0, "m", None),
    ],
)
def test_the_fidelity_target(bundled, real, unit, ok):
    assert mv.meets(bundled, real, unit) is ok


def test_a_track_left_the_mode_only_if_it_did_so_while_streamed():
    tr = mv.Track("x", last_setpoint_s=5.5)
    assert not mv.left_mode_while_streamed(tr)
    tr.left_mode_at = 8.0  # PX4's offboard-loss failsafe after the stream stopped
    assert not mv.left_mode_while_streamed(tr)
    tr.left_mode_at = 3.0
    assert mv.left_mode_while_streamed(tr)


def test_the_setpoint_gap_is_the_longest_wait_between_positions_while_streamed():
    tr = mv.Track("x", t=[0.0, 0.02, 0.04, 0.5, 0.52, 3.0], last_setpoint_s=0.52)
    assert mv.setpoint_gap(tr) == pytest.approx(0.46)  # 0.52 -> 3.0 came after the stream
