"""The recording's rows from records: frames wait for the logs, events and deliveries where they happened."""

from __future__ import annotations

import math

import pytest

from etc_agent.records.agent_log import PreRecord, SampleRecord, TickRecord
from etc_agent.records.recording import (
    DELIVERY_SHOW_S,
    FRAME_S,
    STALE_S,
    Arrows,
    Clear,
    Points,
    RecordingBuilder,
    Scalar,
    Strips,
)
from network.gate.rules import GateEvent
from tests.etc_agent.conftest import line_scenario


def ticks(vid: int, t_end: float, dt: float = 0.02, t0: float = 0.0) -> list[TickRecord]:
    """Vehicle ``vid`` flying its line at 5 m/s in y, gamma = t."""
    out = []
    for k in range(round((t_end - t0) / dt) + 1):
        t = t0 + k * dt
        out.append(
            TickRecord(t=t, gamma=t, gamma_dot=1.0, pos=(10.0 * vid, 5.0 * t, 20.0), e_pf=(0.0, 0.3, 0.4))
        )
    return out


def by_entity(rows, entity):
    return [r for r in rows if r.entity == entity]


@pytest.fixture
def builder() -> RecordingBuilder:
    return RecordingBuilder(line_scenario())


def test_static_rows_hold_the_planned_paths(builder):
    rows = builder.rows()
    paths = [r for r in rows if r.entity.startswith("world/paths/")]
    assert len(paths) == 5 and all(r.t is None and isinstance(r.item, Strips) for r in paths)
    start = paths[0].item.strips[0][0]
    assert start == pytest.approx((10.0, 0.0, 20.0))
    assert not [r for r in rows if r.t is not None]  # no frame before any log has a tick


def test_frames_wait_for_the_slowest_log_and_final_draws_the_rest(builder):
    for vid in range(1, 6):
        builder.add_agent(vid, ticks(vid, 1.0 if vid != 3 else 0.5))
    rows = builder.rows()
    frames = sorted({r.t for r in by_entity(rows, "world/vehicles/1")})
    assert frames == pytest.approx([k * FRAME_S for k in range(6)])  # up to vehicle 3's 0.5 s
    waited = builder.rows(waiting_for=[1, 2, 4, 5])  # vehicle 3's log stopped growing
    assert max(r.t for r in by_entity(waited, "world/vehicles/1")) == pytest.approx(1.0)
    builder.add_agent(3, ticks(3, 4.0, t0=0.52))
    final = builder.rows(final=True)
    assert max(r.t for r in by_entity(final, "world/vehicles/3")) == pytest.approx(4.0)
    # vehicle 1 stopped logging at 1 s: still drawn STALE_S after, then left out
    assert max(r.t for r in by_entity(final, "world/vehicles/1")) == pytest.approx(1.0 + STALE_S)


def test_a_frame_draws_position_setpoint_trail_and_plots(builder):
    for vid in range(1, 6):
        builder.add_agent(vid, ticks(vid, 1.0))
    rows = builder.rows()
    at = {r.entity: r.item for r in rows if r.t is not None and math.isclose(r.t, 1.0)}
    assert at["world/vehicles/2"] == Points([(20.0, 5.0, 20.0)], [(255, 127, 14)], [2.0], ["UAV 2"])
    assert isinstance(at["world/setpoints/2"], Points)
    trail = at["world/trails/2"].strips[0]
    assert len(trail) == 11 and trail[0] == pytest.approx((20.0, 0.0, 20.0))
    assert at["plots/gamma_minus_mean/2"] == Scalar(0.0)
    assert at["plots/gamma_dot/2"] == Scalar(1.0)
    assert at["plots/path_error/2"].value == pytest.approx(0.5)


def test_gammas_are_compared_at_the_frame_whatever_the_instants_and_rate_of_the_ticks(builder):
    """Five vehicles on one schedule (gamma = t) whose ticks fall at other instants, one thinned to 10 Hz
    (a followed fleet's log): gamma_i - mean is zero at every frame, not the ticks' ages."""
    for vid in range(1, 6):
        dt = 0.1 if vid == 5 else 0.02
        builder.add_agent(vid, ticks(vid, 2.0, dt=dt, t0=0.003 * vid))
    rows = builder.rows(final=True)
    entities = [f"plots/gamma_minus_mean/{vid}" for vid in range(1, 6)]
    diffs = [r.item.value for e in entities for r in by_entity(rows, e) if r.t and r.t >= FRAME_S]
    assert len(diffs) > 5 * 15 and max(map(abs, diffs)) < 1e-9


def test_edges_follow_every_slot_of_the_schedule(builder):
    sc = builder.sc
    for vid in range(1, 6):
        builder.add_agent(vid, ticks(vid, 0.2))
    edges = by_entity(builder.rows(), "world/edges")
    times = [r.t for r in edges]
    assert times == sorted(times)
    assert pytest.approx([0.0, 0.03, 0.06, 0.09, 0.1, 0.12, 0.15, 0.18, 0.2]) == times
    for r in edges:
        want = sorted(f"{j}->{i}" for i, j in sc.schedule.digraph_at(r.t).edges)
        assert sorted(r.item.labels) == want
        assert isinstance(r.item, Arrows) and len(r.item.origins) == len(want)


def test_an_event_is_drawn_where_the_vehicle_was_once_its_ticks_reach_it(builder):
    builder.add_agent(4, [SampleRecord(t_k=0.5, gamma=0.5, gamma_dot=1.0, seq=1)])
    for vid in range(1, 6):
        builder.add_agent(vid, ticks(vid, 0.3))
    assert not by_entity(builder.rows(), "world/events/4")  # its log has not reached t_k yet
    builder.add_agent(4, ticks(4, 1.0, t0=0.32))
    rows = builder.rows()
    (marker,) = by_entity(rows, "world/events/4")
    assert marker.t == 0.5 and marker.item.positions == [pytest.approx((40.0, 2.5, 20.0))]
    assert by_entity(rows, "plots/events/4")[0].item == Scalar(4.0)
    assert "UAV 4 event 1" in by_entity(rows, "log/events")[0].item.text


def test_a_delivery_is_an_arrow_for_a_while_and_a_count(builder):
    for vid in range(1, 6):
        builder.add_agent(vid, ticks(vid, 1.0))
    builder.rows()
    builder.add_gate(
        [
            GateEvent(0.4, 0.4, 2, 1, 1, "delivered"),
            GateEvent(0.41, 0.41, 3, 1, 2, "dropped_inactive_edge"),
            GateEvent(0.6, 0.6, 4, 1, 3, "delivered"),
        ]
    )
    rows = builder.rows()  # late records: drawn at their own times
    assert [(r.t, r.item) for r in by_entity(rows, "plots/deliveries")] == [
        (0.4, Scalar(1.0)),
        (0.6, Scalar(2.0)),
    ]
    arrow, clear = by_entity(rows, "world/deliveries/2_1")
    assert arrow.t == 0.4 and isinstance(arrow.item, Arrows) and arrow.item.labels == ["2->1 seq 1"]
    assert clear.t == pytest.approx(0.4 + DELIVERY_SHOW_S) and isinstance(clear.item, Clear)
    origin, vector = arrow.item.origins[0], arrow.item.vectors[0]
    assert origin[0] == pytest.approx(18.0) and origin[0] + vector[0] == pytest.approx(12.0)


def test_positions_before_the_start_need_the_clock(builder):
    builder.add_agent(2, [PreRecord(wall=1000.0, pos=(1.0, 2.0, 3.0), h=3.0, air=True)])
    assert not by_entity(builder.rows(), "world/vehicles/2")
    builder.set_clock(epoch=1010.0, speedup=2.0)
    (row,) = by_entity(builder.rows(), "world/vehicles/2")
    assert row.t == pytest.approx(-20.0) and row.item.positions == [(1.0, 2.0, 3.0)]
