"""Ground-station files: ``.plan`` and ``QGC WPL 110`` round trips, the route a vehicle flies from one, and
every item it does not fly named in the error."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from etc_agent.planning.mission_files import (
    COMMAND_NAMES,
    GroundMission,
    MissionFileError,
    MissionItem,
    dump_plan,
    dump_wpl,
    enu_route,
    geodetic_route,
    parse_plan,
    parse_wpl,
    route_mission,
)
from tests.paths import SCENARIOS

HOME = (47.397742, 8.545594, 488.0)
NAN = math.nan


def item(command=16, frame=3, lat=47.3980, lon=8.5460, alt=20.0, p1=0.0) -> MissionItem:
    return MissionItem(command, frame, (p1, 0.0, 0.0, NAN), lat, lon, alt)


def same(a: GroundMission, b: GroundMission) -> bool:
    """Equal, nan equal to nan (a yaw left unset)."""
    return repr(a) == repr(b)


coord = st.floats(-89.0, 89.0, allow_nan=False)
lon_ = st.floats(-179.0, 179.0, allow_nan=False)
alt_ = st.floats(-100.0, 5000.0, allow_nan=False)
items = st.builds(
    MissionItem,
    st.sampled_from([16, 22, 19, 201, 178]),
    st.sampled_from([0, 3, 6, 10]),
    st.tuples(*(st.floats(-1e3, 1e3, allow_nan=False),) * 3, st.just(NAN) | st.floats(-180, 180)),
    coord,
    lon_,
    alt_,
)
missions = st.builds(GroundMission, st.tuples(coord, lon_, alt_), st.lists(items, max_size=8).map(tuple))


@settings(max_examples=60, deadline=None)
@given(m=missions)
def test_a_plan_file_round_trips(m):
    assert same(parse_plan(dump_plan(m)), m)


@settings(max_examples=60, deadline=None)
@given(m=missions)
def test_a_waypoint_list_round_trips(m):
    # the format has no null: an unset param is written as 0
    m = dataclasses.replace(
        m,
        items=tuple(
            dataclasses.replace(i, params=tuple(0.0 if math.isnan(p) else p for p in i.params))
            for i in m.items
        ),
    )
    assert same(parse_wpl(dump_wpl(m)), m)


@settings(max_examples=40, deadline=None)
@given(
    pts=st.lists(
        st.tuples(*(st.floats(-800, 800, allow_nan=False),) * 2, st.floats(5, 110)), min_size=2, max_size=6
    ),
    origin=st.tuples(st.floats(-60, 60), st.floats(-170, 170), st.floats(0, 3000)),
)
def test_a_route_round_trips_through_a_plan_and_a_waypoint_list(pts, origin):
    enu = np.array(pts)
    m = route_mission(enu, origin, origin)
    np.testing.assert_allclose(enu_route(parse_plan(dump_plan(m)), origin), enu, atol=1e-6)
    np.testing.assert_allclose(enu_route(parse_wpl(dump_wpl(m)), origin), enu, atol=1e-6)


def test_a_mission_planner_waypoint_list_reads_home_takeoff_and_waypoints():
    text = (
        "QGC WPL 110\n"
        "0\t1\t0\t16\t0\t0\t0\t0\t-35.363261\t149.165230\t584.000000\t1\n"
        "1\t0\t3\t22\t0.0\t0.0\t0.0\t0.0\t0.0\t0.0\t10.0\t1\n"
        "2\t0\t3\t16\t0\t0\t0\t0\t-35.363261\t149.165230\t20\t1\n"
        "3\t0\t0\t16\t0\t0\t0\t0\t-35.362361\t149.165230\t614\t1\n"
    )
    m = parse_wpl(text, "a.waypoints")
    assert m.home == (-35.363261, 149.16523, 584.0) and len(m.items) == 3
    route = enu_route(m, m.home)
    np.testing.assert_allclose(route[0], [0.0, 0.0, 20.0], atol=1e-6)  # relative to the home
    np.testing.assert_allclose(route[1], [0.0, 100.07, 30.0], atol=0.01)  # AMSL


def test_the_committed_example_plans_are_three_routes_from_one_field():
    plans = [parse_plan((SCENARIOS / "plans" / f"three_uav_{k}.plan").read_text()) for k in (1, 2, 3)]
    routes = [enu_route(p, plans[0].home) for p in plans]
    assert [len(r) for r in routes] == [3, 2, 3]
    np.testing.assert_allclose([r[0] for r in routes], [[0, 0, 20], [15, 0, 20], [30, 0, 20]], atol=0.01)


@pytest.mark.parametrize(
    ("bad", "named"),
    [
        (item(command=19), "item 3: NAV_LOITER_TIME (19) is not supported"),
        (item(command=17), "NAV_LOITER_UNLIM (17)"),
        (item(command=201), "DO_SET_ROI (201)"),
        (item(command=178), "DO_CHANGE_SPEED (178)"),
        (item(command=20), "NAV_RETURN_TO_LAUNCH (20)"),
        (item(command=21), "NAV_LAND (21)"),
        (item(command=4242), "MAV_CMD 4242 (4242)"),
        (item(p1=5.0), "NAV_WAYPOINT with a hold time of 5 s is not supported"),
        (item(frame=10), "frame 10 is not supported (altitude above terrain needs terrain data"),
        (item(frame=1), "frame 1 is not supported (not a global frame"),
        (item(command=22), "item 3: NAV_TAKEOFF after a waypoint"),
    ],
)
def test_an_item_the_fleet_does_not_fly_is_named(bad, named):
    m = GroundMission(HOME, (item(command=22), item(), bad, item(lat=47.399)))
    with pytest.raises(MissionFileError) as exc:
        geodetic_route(m, "v1.plan")
    assert named in str(exc.value) and "v1.plan" in str(exc.value)


def test_every_problem_of_a_file_is_named_at_once():
    m = GroundMission(HOME, (item(), item(command=19), item(command=201)), geofence_shapes=1, rally_points=2)
    with pytest.raises(MissionFileError) as exc:
        geodetic_route(m)
    assert len(exc.value.problems) == 4
    text = str(exc.value)
    assert "NAV_LOITER_TIME" in text and "DO_SET_ROI" in text and "geoFence" in text and "rallyPoints" in text


def test_complex_items_geofence_and_rally_points_of_a_plan_file_are_named():
    doc = json.loads(dump_plan(GroundMission(HOME, (item(), item(lat=47.399)))))
    doc["mission"]["items"].insert(1, {"type": "ComplexItem", "complexItemType": "survey"})
    doc["geoFence"]["polygons"] = [{"polygon": [[47, 8], [47.1, 8], [47, 8.1]], "inclusion": True}]
    with pytest.raises(MissionFileError) as exc:
        geodetic_route(parse_plan(json.dumps(doc)))
    assert "item 2: a survey complex item is not supported" in str(exc.value)
    assert "geoFence: 1 shape(s)" in str(exc.value)


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ("{", "not a JSON document"),
        ("[]", "not a QGroundControl plan"),
        ('{"fileType": "Plan"}', '"mission": missing'),
        (
            '{"fileType": "Plan", "mission": {"items": [], "plannedHomePosition": [1, 2]}}',
            "plannedHomePosition",
        ),
        (
            '{"fileType": "Plan", "mission": {"items": [{"type": "SimpleItem"}], '
            '"plannedHomePosition": [1, 2, 3]}}',
            "item 1: expected a SimpleItem",
        ),
    ],
)
def test_a_malformed_plan_file_is_an_error_naming_the_part(text, why):
    with pytest.raises(MissionFileError) as exc:
        parse_plan(text, "x.plan")
    assert why in str(exc.value)


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ("", "not a waypoint list"),
        ("QGC WPL 120\n", "not a waypoint list"),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\n", "line 2: expected 12 fields"),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\tx\t1\n", "line 2: expected 12 fields"),
        ("QGC WPL 110\n3\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n", "line 2: index 3, expected 0"),
        ("QGC WPL 110\n", "no home line"),
    ],
)
def test_a_malformed_waypoint_list_is_an_error_naming_the_line(text, why):
    with pytest.raises(MissionFileError) as exc:
        parse_wpl(text)
    assert why in str(exc.value)


def test_a_route_needs_a_start_and_a_goal():
    with pytest.raises(MissionFileError, match="a route needs a start and a goal"):
        geodetic_route(GroundMission(HOME, (item(command=22), item())))


def test_the_command_names_are_mavlinks():
    for number, name in COMMAND_NAMES.items():
        assert mavlink.enums["MAV_CMD"][number].name == f"MAV_CMD_{name}"
