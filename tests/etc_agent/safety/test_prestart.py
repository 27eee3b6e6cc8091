"""The pre-start sequence of vehicles that share a home: the order, who waits for whom, the route, and,
by property, that a vehicle flying its route keeps the separation from every vehicle already ready; the
ground points from which a fleet takes off at once, and that their routes keep the separation apart."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from etc_agent.coordination.agent_core import AgentCore
from etc_agent.safety.prestart import (
    CLIMB_CLEARANCE_M,
    LEVEL_CLEARANCE_M,
    ground_points,
    level_leg,
    own_route,
    prestart_order,
    route,
    route_problems,
    segment_distance,
    shares_home,
    waiting_for,
)
from network.scenario import load_scenario
from tests.paths import PAPER

SC = load_scenario(PAPER)
READY = {v.id: AgentCore(SC, v.id).runup.ready_point for v in SC.vehicles}
HOME = (0.0, 0.0, 0.0)


def _segment_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> float:
    ab = b - a
    s = 0.0 if ab @ ab < 1e-12 else float(np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0))
    return float(np.linalg.norm(a + s * ab - p))


def test_highest_ready_point_first_and_who_waits():
    order = prestart_order(READY)
    z = [READY[v][2] for v in order]
    assert z == sorted(z, reverse=True)
    homes = dict.fromkeys(SC.ids, HOME)
    assert waiting_for(order[0], READY, homes, 10.0) == []
    assert waiting_for(order[-1], READY, homes, 10.0) == order[:-1]
    # a vehicle with a home of its own waits for nobody, and nobody for it
    homes[order[0]] = (200.0, 0.0, 0.0)
    assert order[0] not in waiting_for(order[-1], READY, homes, 10.0)
    assert not shares_home((0, 0, 0), (10.0, 0.0, 0.0), 10.0) and shares_home((0, 0, 0), (9.9, 0, 0), 10.0)


def test_the_paper_fleet_from_one_home_keeps_the_separation():
    """Each vehicle's route in turn (the ready vehicles hovering at their points): never within 10 m."""
    assert route_problems(HOME, READY, 10.0) == []
    order = prestart_order(READY)
    for k, vid in enumerate(order):
        wps = [np.array([*HOME[:2], 0.0])] + route(HOME, READY[vid])
        for j in order[:k]:
            d = min(_segment_distance(wps[m], wps[m + 1], READY[j]) for m in range(len(wps) - 1))
            assert d >= 10.0 - 1e-9, (vid, j, d)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-60, 60), st.floats(-60, 60), st.floats(14, 80)), min_size=2, max_size=6
    ).filter(
        lambda pts: all(
            np.linalg.norm(np.subtract(a, b)) >= 10.0 for i, a in enumerate(pts) for b in pts[i + 1 :]
        )
    )
)
def test_any_plan_with_separated_ready_points_keeps_the_separation(points):
    """Ready points at least 10 m apart and at least 10 m above the low transit height: the sequence
    keeps 10 m between the flying vehicle and every vehicle already at its ready point."""
    ready = {k + 1: np.array(p) for k, p in enumerate(points)}
    assert route_problems(HOME, ready, 10.0) == []
    order = prestart_order(ready)
    for k, vid in enumerate(order):
        wps = [np.array([0.0, 0.0, 0.0])] + route(HOME, ready[vid])
        for j in order[:k]:
            d = min(_segment_distance(wps[m], wps[m + 1], ready[j]) for m in range(len(wps) - 1))
            assert d >= 10.0 - 1e-6


def test_a_ready_point_too_low_for_the_sequence_is_named():
    ready = dict(READY)
    ready[9] = np.array([30.0, 30.0, 8.0])
    assert any("vehicle 9" in p for p in route_problems(HOME, ready, 10.0))


def _sampled(route_pts: list[np.ndarray], n: int = 300) -> np.ndarray:
    """Points along a polyline, ``n`` per segment (an independent check of the exact distances)."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    return np.vstack([a + s * (b - a) for a, b in zip(route_pts[:-1], route_pts[1:], strict=True)])


def _sampled_distance(a: list[np.ndarray], b: list[np.ndarray]) -> float:
    pa, pb = _sampled(a), _sampled(b)
    return float(np.min(np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=2)))


coord = st.floats(-20, 20)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(coord, coord, coord), min_size=4, max_size=4))
@example([(0.0, 0.0, 1.192092896e-07), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)])  # a short segment
def test_segment_distance_is_the_closest_approach(pts):
    p0, p1, q0, q1 = (np.array(p) for p in pts)
    d = segment_distance(p0, p1, q0, q1)
    # never more than any sampled pair, and within the sampling's resolution of the closest one
    sampled = _sampled_distance([p0, p1], [q0, q1])
    step = (np.linalg.norm(p1 - p0) + np.linalg.norm(q1 - q0)) / 299
    assert d <= sampled + 1e-9
    assert d >= sampled - step - 1e-9
    assert segment_distance(p0, p0, q0, q0) == pytest.approx(np.linalg.norm(p0 - q0))


def _assert_clear(pts, ready, sep=10.0):
    """Sampled, independently of route_distance: every climb 14 m from every other route, every two
    level legs 11 m apart, no two homes shared."""
    for i in ready:
        for j in ready:
            if i == j:
                continue
            a, b = own_route(pts[i], ready[i]), own_route(pts[j], ready[j])
            assert _sampled_distance(a[:2], b) >= sep + CLIMB_CLEARANCE_M - 1e-6, (i, j)
            assert _sampled_distance(a[1:], b[1:]) >= sep + LEVEL_CLEARANCE_M - 1e-6, (i, j)
            assert not shares_home(pts[i], pts[j], sep)


def test_the_paper_fleet_takes_off_at_once_from_its_ground_points():
    """Vehicle 4 takes off right below its ready point; the others' climbs would pass within 14 m of
    another route there (vehicle 2's 7.2 m from vehicle 3's ready point), so they start a few metres off."""
    pts = ground_points(READY, 10.0)
    assert pts is not None and sorted(pts) == list(SC.ids)
    assert all(p[2] == 0.0 for p in pts.values())
    _assert_clear(pts, READY)
    assert np.allclose(pts[4][:2], READY[4][:2])
    assert all(np.hypot(*(pts[v][:2] - READY[v][:2])) <= 10.0 for v in SC.ids)


@settings(max_examples=25, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-40, 40), st.floats(-40, 40), st.floats(12, 60)), min_size=2, max_size=5
    ).filter(
        lambda pts: all(
            np.linalg.norm(np.subtract(a, b)) >= 11.0 for i, a in enumerate(pts) for b in pts[i + 1 :]
        )
    )
)
def test_ground_points_found_keep_every_pair_of_routes_apart(points):
    ready = {k + 1: np.array(p) for k, p in enumerate(points)}
    pts = ground_points(ready, 10.0)
    if pts is not None:
        _assert_clear(pts, ready)


def test_ready_points_closer_than_the_routes_need_leave_no_ground_points():
    ready = {1: np.array([0.0, 0.0, 30.0]), 2: np.array([10.5, 0.0, 30.0])}
    assert ground_points(ready, 10.0) is None
    assert ground_points(ready, 10.0, climb_clearance_m=0.0, level_clearance_m=0.0) is not None


@given(
    end=st.tuples(*[st.floats(-60.0, 60.0)] * 3),
    speed=st.floats(0.5, 8.0),
    accel=st.floats(0.3, 3.0),
)
def test_a_level_leg_starts_and_ends_at_rest_within_its_pace(end, speed, accel):
    start, end = np.array([1.0, -2.0, 20.0]), np.array(end)
    ts = np.linspace(-1.0, 2.0 * np.linalg.norm(end - start) / 0.3 + 10.0, 2001)
    legs = [level_leg(start, end, t, speed, accel) for t in ts]
    pos = np.array([p for p, _ in legs])
    vel = np.array([v for _, v in legs])
    np.testing.assert_allclose(pos[0], start, atol=1e-9)
    np.testing.assert_allclose(pos[-1], end, atol=1e-6)
    assert np.abs(vel[0]).max() < 1e-9 and np.abs(vel[-1]).max() < 1e-6
    speeds = np.linalg.norm(vel, axis=1)
    assert speeds.max() <= speed + 1e-9
    assert np.all(np.diff(speeds) <= accel * np.diff(ts) + 1e-9)  # never faster than accel, up or down
    assert np.all(np.diff(speeds) >= -accel * np.diff(ts) - 1e-9)
    along = (pos - start) @ (end - start)
    assert np.all(np.diff(along) >= -1e-9)  # never back, never past the end
    dist = np.linalg.norm(end - start)
    if dist > 0:  # on the segment all the way
        off = np.linalg.norm(np.cross(pos - start, end - start), axis=1) / dist
        assert off.max() < 1e-6
