"""The endpoint's input rule: bytes that come between frames are handled after the frames that were due
when they came (by the kernel's receive time where it has one) and before the next; a read wakes the
loop only where no receive time comes with it."""

from __future__ import annotations

import socket
import sys
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_vehicle.process.endpoint import Endpoint, EndpointConfig, _Input
from tests.sitl_vehicle.autopilot.test_mavlink_node import Gcs

M = mavlink


def heartbeat(gcs: Gcs, n: int = 0) -> bytes:
    return gcs.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, n, 0).pack(gcs.mav)


@pytest.fixture
def endpoint():
    gcs = Gcs()
    ep = Endpoint(gcs.node, EndpointConfig(port=0, gcs_ports=()))
    fed: list[tuple[bytes, float]] = []
    feed = gcs.node.feed
    gcs.node.feed = lambda lid, data: (fed.append((data, gcs.node.stack.t)), feed(lid, data))
    try:
        yield ep, gcs, fed
    finally:
        ep.close()


def test_input_is_handled_after_the_frames_due_when_it_came_in_the_order_read(endpoint):
    ep, gcs, fed = endpoint
    main = ep.listeners[0].channel
    hb = [heartbeat(gcs, n) for n in range(4)]
    ep._inbox = [_Input(t, main, h) for t, h in zip((0.0, 0.03, 0.03, 0.07), hb, strict=True)]
    ep.frames(ep.wall_of_sim(0.05))  # five frames due: the input of 0.0 and 0.03, each in its place
    assert gcs.node.stack.t == pytest.approx(0.05)
    assert fed == [(hb[0], 0.0), (hb[1], pytest.approx(0.03)), (hb[2], pytest.approx(0.03))]
    assert [i.t for i in ep._inbox] == [0.07]  # not yet: its frames are not due
    ep.frames(ep.wall_of_sim(0.08))
    assert fed[3:] == [(hb[3], pytest.approx(0.07))]
    assert gcs.node.counters["gcs_heartbeats"] == 4


def test_the_end_of_the_last_frame_due_is_summed_as_the_vehicle_sums_its_time(endpoint):
    ep, gcs, _ = endpoint
    assert ep._due_end(ep.wall_of_sim(0.0)) == 0.0
    assert ep._due_end(ep.wall_of_sim(0.0349)) == pytest.approx(0.03)
    ep.frames(ep.wall_of_sim(0.02))
    t = ep._due_end(ep.wall_of_sim(0.1))
    for _ in range(8):
        gcs.node.stack.step(ep.dt)
    assert t == gcs.node.stack.t  # the same float, so the input meets its frame exactly


def test_a_disconnecting_clients_last_input_is_handled_before_its_link_goes(endpoint):
    ep, gcs, fed = endpoint
    with socket.create_connection(("127.0.0.1", ep.port)) as s:
        ep.poll(time.time() + 0.05)  # accept
        (c,) = ep.clients
        s.sendall(heartbeat(gcs))
        time.sleep(0.05)
        ep._read(c, time.time())
        assert len(ep._inbox) == 1
    ep._drop(c)
    assert len(fed) == 1 and not ep._inbox


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="receive times are Linux's SO_TIMESTAMPNS")
def test_a_clients_input_carries_its_receive_time_and_does_not_wake_the_loop(endpoint):
    ep, gcs, _ = endpoint
    with socket.create_connection(("127.0.0.1", ep.port)) as s:
        ep.poll(time.time() + 0.05)
        (c,) = ep.clients
        assert c.stamped
        ep.poll(time.time())  # the readers listed again: its socket is not among them
        assert c.sock not in ep._readers
        sent = time.time()
        s.sendall(heartbeat(gcs))
        time.sleep(0.3)  # read long after it came
        ep._read(c, time.time())
        (item,) = ep._inbox
        assert item.t == ep._due_end(sent) or item.t == ep._due_end(sent + 0.01)
        assert item.t < ep._due_end(time.time() - 0.2)
        assert c.stamped and c.unstamped_reads == 0
