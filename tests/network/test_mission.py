"""Mission announcement and status report codecs (network.mission) and the key layout (network.keys)."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from network.keys import FleetKeys, key_id
from network.mission import (
    AgentStatus,
    MessageError,
    MissionAnnouncement,
    decode_mission,
    decode_status,
    encode_mission,
    encode_status,
)

M = MissionAnnouncement("paper5", 1.7e9 + 0.25, 4.0, 21.1)


def test_mission_round_trip_and_clock():
    assert decode_mission(encode_mission(M), fleet="paper5") == M
    abort = MissionAnnouncement("paper5", M.epoch, 4.0, 21.1, kind="abort", reason="agent 3 died")
    assert decode_mission(encode_mission(abort)) == abort
    assert M.clock().wall_of(4.0) == pytest.approx(M.epoch + 1.0)


def test_mission_sent_round_trip_and_backward_compatibility():
    sent = MissionAnnouncement("paper5", M.epoch, 4.0, 21.1, sent=M.epoch - 2.5)
    doc = json.loads(encode_mission(sent))
    assert doc["sent"] == M.epoch - 2.5
    assert decode_mission(encode_mission(sent), fleet="paper5") == sent
    assert "sent" not in json.loads(encode_mission(M))  # None: omitted, so older decoders accept it
    old = json.dumps({k: v for k, v in doc.items() if k != "sent"}).encode()  # an older sender
    assert decode_mission(old) == M and decode_mission(old).sent is None
    for bad in (12.0, "now", True, None):
        with pytest.raises(MessageError) as exc:
            decode_mission(mutate(doc, sent=bad))
        assert exc.value.reason == "range"


def test_latch_takes_a_resend_with_another_sent_as_a_duplicate():
    from dataclasses import replace

    from network.mission import MissionLatch

    latch = MissionLatch("paper5")
    first = replace(M, sent=M.epoch - 3.0)
    assert latch.offer(encode_mission(first)) == "start"
    assert latch.offer(encode_mission(replace(M, sent=M.epoch - 1.0))) == "duplicate"
    assert latch.offer(encode_mission(M)) == "duplicate"
    assert latch.current == first  # the first receipt's sent stays (the offset measured on it)


def test_status_round_trip():
    s = AgentStatus("paper5", 3, "ready", (1.0, -2.5, 30.0), pid=4242, detail="at initial position")
    assert decode_status(encode_status(s), fleet="paper5", key_id=3) == s
    s0 = AgentStatus("paper5", 1, "starting")
    assert decode_status(encode_status(s0)) == s0


def mutate(doc: dict, **kw) -> bytes:
    d = dict(doc)
    for k, v in kw.items():
        if v is KeyError:
            del d[k]
        else:
            d[k] = v
    return json.dumps(d).encode()


BASE = json.loads(encode_mission(M))


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (b"\xff\xfe", "json"),
        (b"[1, 2]", "json"),
        (b"{" * 5000, "size"),
        (mutate(BASE, v=2), "version"),
        (mutate(BASE, type="status"), "type"),
        (mutate(BASE, extra=1), "fields"),
        (mutate(BASE, t_f=KeyError), "fields"),
        (mutate(BASE, speedup=0), "range"),
        (mutate(BASE, speedup=True), "range"),
        (mutate(BASE, epoch="now"), "range"),
        (mutate(BASE, epoch=12.0), "range"),
        (mutate(BASE, kind="go"), "field"),
        (mutate(BASE, fleet="other"), "fleet"),
        (json.dumps(BASE).replace("21.1", "NaN").encode(), "json"),
        (json.dumps(BASE).replace("21.1", "Infinity").encode(), "json"),
    ],
)
def test_bad_mission_rejected_with_reason(data, reason):
    with pytest.raises(MessageError) as exc:
        decode_mission(data, fleet="paper5")
    assert exc.value.reason == reason


SBASE = json.loads(encode_status(AgentStatus("paper5", 2, "ready", (0.0, 0.0, 10.0), 99)))


@pytest.mark.parametrize(
    ("data", "key", "reason"),
    [
        (mutate(SBASE, id=0), 2, "range"),
        (mutate(SBASE, id=2.0), 2, "range"),
        (mutate(SBASE), 3, "sender_mismatch"),
        (mutate(SBASE, state="flying"), 2, "field"),
        (mutate(SBASE, position_enu=[1, 2]), 2, "range"),
        (mutate(SBASE, position_enu=[1, 2, "x"]), 2, "range"),
        (mutate(SBASE, pid=-1), 2, "range"),
        (mutate(SBASE, detail="x" * 600), 2, "field"),
        (encode_mission(M), 2, "type"),
    ],
)
def test_bad_status_rejected_with_reason(data, key, reason):
    with pytest.raises(MessageError) as exc:
        decode_status(data, key_id=key)
    assert exc.value.reason == reason


def test_encoder_refuses_invalid_messages():
    with pytest.raises(MessageError):
        encode_mission(MissionAnnouncement("paper5", M.epoch, -1.0, 21.1))
    with pytest.raises(MessageError):
        encode_status(AgentStatus("paper5", 1, "bogus"))


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300))
def test_random_bytes_raise_only_message_error(data):
    for decode in (decode_mission, decode_status):
        with pytest.raises(MessageError):
            decode(data)


def test_keys():
    k = FleetKeys("f1")
    assert (k.tx(3), k.rx(3), k.alive(3), k.ready(3), k.mission) == (
        "etc/f1/tx/3",
        "etc/f1/rx/3",
        "etc/f1/alive/3",
        "etc/f1/ready/3",
        "etc/f1/mission",
    )
    assert key_id("etc/f1/tx/12", "etc/f1/tx") == 12
    for bad in (
        "etc/f1/tx/",
        "etc/f1/tx/01",
        "etc/f1/tx/x",
        "etc/f1/tx/1/2",
        "etc/f1/tx/99999",
        "etc/f2/tx/1",
    ):
        assert key_id(bad, "etc/f1/tx") is None
    assert key_id("etc/f1/tx/0", "etc/f1/tx") is None


def test_latch_first_start_wins_abort_needs_same_epoch():
    from network.mission import MissionLatch

    latch = MissionLatch("paper5")
    assert latch.offer(b"junk") == "rejected_json"
    other_fleet = MissionAnnouncement("other", M.epoch, 4.0, 21.1)
    assert latch.offer(encode_mission(other_fleet)) == "rejected_fleet"
    assert latch.offer(encode_mission(M)) == "start"
    assert latch.offer(encode_mission(M)) == "duplicate"
    moved = MissionAnnouncement("paper5", M.epoch + 5, 4.0, 21.1)
    assert latch.offer(encode_mission(moved)) == "rejected_conflict"
    assert latch.current == M
    stray_abort = MissionAnnouncement("paper5", M.epoch + 5, 4.0, 21.1, kind="abort")
    assert latch.offer(encode_mission(stray_abort)) == "rejected_conflict"
    assert latch.aborted is None
    abort = MissionAnnouncement("paper5", M.epoch, 4.0, 21.1, kind="abort", reason="stop")
    assert latch.offer(encode_mission(abort)) == "abort"
    assert latch.aborted == abort
    assert latch.counts["rejected"] == 4
