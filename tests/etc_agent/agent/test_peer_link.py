"""PeerLink and FleetMonitor over a real zenoh router on loopback (in this process)."""

from __future__ import annotations

import time

import pytest

from etc_agent.agent.peer_link import PeerLink
from network.fleet_monitor import FleetMonitor
from network.mission import MissionAnnouncement, encode_mission
from network.packet import Kind, Packet, Sample, SampleFilter, encode
from network.zenoh_config import ZenohSettings, free_tcp_port, open_session


@pytest.fixture
def router():
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    with open_session(ZenohSettings("router", listen=(ep,))):
        yield ZenohSettings("client", connect=(ep,))


def wait_until(pred, timeout=3.0):
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def test_ready_liveliness_mission_and_late_joiner(router):
    with FleetMonitor("pl", router) as mon:
        with (
            PeerLink("pl", 1, router, SampleFilter(t_f=10.0)) as a,
            PeerLink("pl", 2, router, SampleFilter(t_f=10.0)) as b,
        ):
            assert a.mission() is None
            a.report("ready", (1.0, 2.0, 3.0))
            assert mon.wait_for([1, 2], timeout=0.5) == (2,)  # 2 alive but not ready
            b.report("ready")
            assert mon.wait_for([1, 2], timeout=3.0) == ()
            assert mon.statuses()[1].position_enu == (1.0, 2.0, 3.0)
            m = MissionAnnouncement("pl", time.time(), 2.0, 10.0)
            mon.announce(m)
            assert a.wait_mission(3.0) == m
            assert b.wait_mission(3.0) == m
            with PeerLink("pl", 3, router, SampleFilter(t_f=10.0)) as late:  # joins after the announcement
                assert late.wait_mission(3.0) == m
            assert wait_until(lambda: mon.alive() == {1, 2})
        assert wait_until(lambda: mon.alive() == frozenset())
    # a monitor started after the reports still learns them (query)
    with PeerLink("pl", 4, router, SampleFilter(t_f=10.0)) as d:
        d.report("ready")
        time.sleep(0.2)
        with FleetMonitor("pl", router) as mon2:
            assert mon2.wait_for([4], timeout=3.0) == ()


def test_receive_validates_and_counts(router):
    epoch = time.time()
    with (
        PeerLink("pl", 2, router, SampleFilter(t_f=10.0), now=lambda: time.time() - epoch) as b,
        PeerLink("pl", 1, router, SampleFilter(t_f=10.0)) as a,
        open_session(router) as gate,
    ):
        time.sleep(0.2)
        t = time.time() - epoch
        good = encode(Packet(Sample(1, 1, t, 0.5, 1.0), t))
        for data in (
            good,
            good,  # duplicate
            encode(Packet(Sample(1, 1, t, 0.5, 1.0), t, dest=2, kind=Kind.RESEND)),  # duplicate
            b"junk",
            encode(Packet(Sample(2, 1, t, 0.5, 1.0), t)),  # claims to be from the receiver
            encode(Packet(Sample(3, 1, t, 0.5, 1.0), t, dest=3)),  # for someone else
            encode(Packet(Sample(3, 1, t + 60, 0.5, 1.0), t + 60)),  # far future
        ):
            gate.put("etc/pl/rx/2", data)
        assert wait_until(lambda: b.counts["received"] == 7)
        got = b.drain()
        assert [p.sample for p in got] == [Sample(1, 1, t, 0.5, 1.0)]
        c = b.counts
        assert (c["accepted"], c["duplicate"], c["rejected"]) == (1, 2, 4)
        assert (
            c["rejected_size"],
            c["rejected_own_sender"],
            c["rejected_wrong_dest"],
            c["rejected_future"],
        ) == (
            1,
            1,
            1,
            1,
        )
        # before a mission, a link without a now() rejects
        gate.put("etc/pl/rx/1", encode(Packet(Sample(3, 1, t, 0.5, 1.0), t)))
        assert wait_until(lambda: a.counts["rejected_no_mission"] == 1)
        # publish reaches tx/<id>
        seen = []
        sub = gate.declare_subscriber("etc/pl/tx/2", lambda s: seen.append(s.payload.to_bytes()))
        time.sleep(0.2)
        b.publish(Packet(Sample(2, 1, t, 0.5, 1.0), t))
        assert wait_until(lambda: len(seen) == 1)
        sub.undeclare()
        assert b.counts["sent"] == 1


def test_a_start_taken_from_a_reply_is_timed_by_its_live_put_that_follows():
    link = PeerLink("pl", 1, ZenohSettings("client"), SampleFilter(t_f=10.0))
    m = MissionAnnouncement("pl", time.time() + 5.0, 2.0, 10.0, sent=time.time())
    key = "etc/pl/mission"
    link._take_mission_reply(key, encode_mission(m))  # the query answered first
    assert link.mission() == m and link.mission_received_at is None
    assert link.wait_timed_start(0.05) is None
    resent = MissionAnnouncement("pl", m.epoch, 2.0, 10.0, sent=m.sent + 1.0)
    link._take_live_mission(key, encode_mission(resent))  # the same start sent again later: not timed
    assert link.mission_received_at is None
    before = time.time()
    link._take_live_mission(key, encode_mission(m))  # the put of the announcement taken
    assert before <= link.wait_timed_start(0.05) <= time.time()
