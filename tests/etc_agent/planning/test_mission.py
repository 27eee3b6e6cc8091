"""Missions of one's own: the lower bounds, the refusals that name the violated limit, the passages through
waypoints, the shortest certified t_f, and property tests over random feasible missions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from etc_agent.planning.mission import (
    Infeasible,
    MissionRequest,
    Route,
    assumption3_problem,
    boundary_velocity,
    lower_bound,
    mission_document,
    plan_mission,
    refusals,
    travel_time,
)
from etc_agent.planning.verify import verify
from network.scenario import CoordinationSpec, parse_scenario
from network.topology.schedule import Digraph, PeriodicSchedule


def line(*points) -> Route:
    return Route(np.array(points, dtype=float))


# -- the lower bounds -------------------------------------------------------------------------------------
def test_travel_time_is_the_trapezoid_and_the_triangle():
    assert travel_time(100.0, 0.0, 0.0, 10.0, 2.0) == pytest.approx(5.0 + 5.0 + 50.0 / 10.0)
    assert travel_time(16.0, 0.0, 0.0, 10.0, 4.0) == pytest.approx(4.0)  # peak 8 m/s: 2 s up, 2 s down
    assert travel_time(18.0, 0.0, 12.0, 12.0, 4.0) == pytest.approx(3.0)  # exactly one ramp
    assert travel_time(10.0, 0.0, 12.0, 12.0, 4.0) is None  # 12 m/s is out of reach in 10 m
    assert travel_time(10.0, 0.0, 13.0, 12.0, 4.0) is None


@given(length=st.floats(1.0, 500.0), u0=st.floats(0.0, 12.0), u1=st.floats(0.0, 12.0), a=st.floats(0.5, 8.0))
def test_travel_time_covers_the_length_and_no_faster_profile_exists(length, u0, u1, a):
    t = travel_time(length, u0, u1, 12.0, a)
    if t is None:
        assert abs(u1 * u1 - u0 * u0) > 2 * a * length
        return
    # the profile at full acceleration, cruise, full deceleration covers the length at t
    assert t >= abs(u1 - u0) / a - 1e-9
    assert 12.0 * t >= length * (1 - 1e-9)  # no faster than the speed limit


def test_the_refusals_name_the_violated_limit_in_words():
    sep = MissionRequest((line([0, 0, 20], [0, 100, 20]), line([12, 0, 20], [6, 100, 20])), t_f=30.0)
    assert refusals(sep, 30.0) == ["vehicles 1 and 2 end 6.0 m apart, below the 10 m separation"]
    fast = MissionRequest((line([0, 0, 20], [0, 150, 20]),), t_f=12.0)
    assert refusals(fast, 12.0) == [
        "t_f = 12 s is too short: vehicle 1 needs 14.0 s at 12 m/s (150.0 m, 4 m/s^2)"
    ]
    climb = MissionRequest((line([0, 0, 20], [0, 50, 60]),), t_f=12.0)
    assert refusals(climb, 12.0) == [
        "t_f = 12 s is too short: vehicle 1 must climb 40 m at 2.5 m/s at most (16.0 s)"
    ]
    both = MissionRequest((line([0, 0, 60], [0, 10, 70], [0, 20, 50]),), t_f=10.0)
    assert (
        "must climb 10 m at 2.5 m/s and descend 20 m at 1.3 m/s at most (19.4 s)" in refusals(both, 10.0)[0]
    )


@pytest.mark.parametrize(
    ("kw", "why"),
    [
        ({"end_velocity": "rest"}, "the end velocity cannot be rest"),
        ({"start_velocity": (0.0, 0.0, 3.0)}, "the start velocity climbs at 3.0 m/s"),
        ({"end_velocity": (0.0, 13.0, 0.0)}, "the end velocity 13.0 m/s is above the 12 m/s speed limit"),
        ({"cruise_speed": 15.0}, "the cruise speed 15 m/s is above the 12 m/s limit"),
    ],
)
def test_boundary_velocities_outside_the_limits_are_refused(kw, why):
    req = MissionRequest((line([0, 0, 20], [0, 100, 20]),), **kw)
    assert any(why in r for r in refusals(req, 30.0))
    with pytest.raises(Infeasible, match=why.split(" m/s")[0]):
        plan_mission(req)


def test_cruise_needs_a_horizontal_leg():
    req = MissionRequest((line([0, 0, 20], [0, 0, 40], [0, 50, 40]),), start_velocity="cruise")
    assert "vehicle 1's first leg is vertical" in refusals(req, 40.0)[0]


def test_cruise_is_level_along_the_leg_at_the_mean_speed():
    req = MissionRequest((line([0, 0, 20], [30, 40, 30]),), start_velocity="cruise")
    np.testing.assert_allclose(
        boundary_velocity(req, 0, False, 10.0), [3.0 * 50.8 / 50, 4.0 * 50.8 / 50, 0.0], rtol=1e-2
    )


# -- planning ---------------------------------------------------------------------------------------------
def test_a_given_t_f_passes_every_waypoint_and_ends_at_cruise():
    req = MissionRequest(
        (line([0, 0, 20], [40, 60, 30], [30, 120, 25]), line([15, 0, 20], [15, 120, 25])), t_f=25.0
    )
    mp = plan_mission(req)
    assert mp.t_f == 25.0 and mp.plan.verification.ok and mp.waypoint_error_m < 1e-3
    a, b = mp.plan.curves
    (t_w,) = mp.passages[0]
    assert 0 < t_w < 25.0 and np.linalg.norm(a(t_w) - [40, 60, 30]) < 1e-3
    np.testing.assert_allclose(a.derivative()(0.0), 0.0, atol=1e-3)  # from rest
    v_end = b.derivative()(25.0)
    np.testing.assert_allclose(v_end, [0.0, math.hypot(120, 5) / 25.0, 0.0], atol=1e-3)  # level, mean speed


def test_the_shortest_t_f_is_certified_and_above_the_bound():
    req = MissionRequest((line([0, 0, 20], [20, 60, 25]),))
    mp = plan_mission(req)
    assert mp.t_f >= mp.t_lb == pytest.approx(lower_bound(req)) and mp.plan.verification.ok
    assert mp.tries[-1] == (mp.t_f, True)
    # a tenth of a second less was tried and failed (the search bisected down to it)
    assert (round(mp.t_f - 0.1, 6), False) in mp.tries


def test_waypoints_passed_close_together_are_refused_before_planning():
    a = line([0, 0, 20], [8, 75, 25], [0, 150, 25])
    b = line([15, 0, 25], [7, 75, 25], [15, 150, 30])
    with pytest.raises(
        Infeasible, match=r"vehicles 1 and 2 pass waypoints 1.0 m apart at t = .* below the 10 m"
    ):
        plan_mission(MissionRequest((a, b), t_f=25.0))


def test_a_plan_that_cannot_be_certified_is_refused_with_the_failures():
    # vehicle 2 has to cross vehicle 1's path at once: 12 m/s is not enough for the detour at 13 s
    req = MissionRequest((line([0, 0, 20], [0, 150, 20]), line([15, 0, 20], [-15, 150, 20])), t_f=14.5)
    with pytest.raises(Infeasible) as exc:
        plan_mission(req)
    assert exc.value.reasons[0].startswith("no certified plan at t_f = 14.5 s: ")


def test_the_document_has_a_ring_that_meets_assumption_3_and_a_bad_schedule_is_named():
    doc = mission_document(3, 20.0, (47.0, 8.0, 400.0), "my mission!")
    assert doc["mission"]["fleet"] == "mymission" and doc["mission"]["origin"] == [47.0, 8.0, 400.0]
    doc["vehicles"] = [{"id": i, "control_points": [[10.0 * i, 0, 20], [10.0 * i, 9, 20]]} for i in (1, 2, 3)]
    sc = parse_scenario(doc)
    assert assumption3_problem(sc.schedule, sc.coordination) is None
    broken = PeriodicSchedule(3, 0.03, (Digraph.of(3, [(2, 1)]), Digraph.of(3, [(1, 2)])))
    assert "no spanning tree" in assumption3_problem(broken, CoordinationSpec())


# -- properties over random missions ----------------------------------------------------------------------
WORDS = ("separation", "too short", "speed", "climb", "descend", "come within", "acceleration", "cannot go")


@st.composite
def missions(draw, max_n: int = 3, max_length: float = 150.0):
    n = draw(st.integers(1, max_n))
    spacing = draw(st.floats(11.0, 25.0))
    length = draw(st.floats(40.0, max_length))
    shift = draw(st.floats(-20.0, 20.0))
    routes = []
    for i in range(n):
        start = [spacing * i, 0.0, draw(st.floats(15.0, 30.0))]
        goal = [spacing * i + shift, length, draw(st.floats(15.0, 35.0))]
        pts = [start]
        if draw(st.booleans()):
            pts.append([spacing * i + draw(st.floats(-8.0, 8.0)), length / 2, draw(st.floats(15.0, 35.0))])
        routes.append(Route(np.array([*pts, goal])))
    kw = {}
    if draw(st.booleans()):
        kw["start_velocity"] = "cruise"
    return routes, kw


def check(req: MissionRequest) -> None:
    """A certified plan meets every limit and ends where asked, or the refusal names a violated limit."""
    try:
        mp = plan_mission(req)
    except Infeasible as exc:
        assert exc.reasons and all(any(w in r for w in WORDS) for r in exc.reasons if not r.startswith("("))
        return
    v = verify(
        mp.plan.curves,
        req.min_separation,
        req.max_speed,
        req.max_accel,
        max_climb=req.max_climb,
        max_descent=req.max_descent,
    )
    assert v.ok and v.min_separation.lower >= req.min_separation and v.max_speed.upper <= req.max_speed
    assert v.max_climb.upper <= req.max_climb and v.max_descent.upper <= req.max_descent
    assert mp.waypoint_error_m < 1e-3
    for c, r in zip(mp.plan.curves, req.routes, strict=True):
        np.testing.assert_allclose([c(0.0), c(mp.t_f)], [r.start, r.goal], atol=1e-3)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(m=missions(max_length=100.0), t_f=st.floats(8.0, 40.0))
def test_a_random_mission_at_a_given_t_f_is_certified_or_refused_by_name(m, t_f):
    routes, kw = m
    check(MissionRequest(tuple(routes), t_f=round(t_f, 1), **kw))


@settings(max_examples=2, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(m=missions(max_n=2, max_length=60.0))
def test_a_random_mission_without_t_f_gets_the_shortest_certified(m):
    routes, kw = m
    check(MissionRequest(tuple(routes), **kw))
