"""Version 2 (authenticated) sample packets, key files, the fleet secret, and zenoh credentials."""

from __future__ import annotations

import os
import stat

import pytest
from hypothesis import given
from hypothesis import strategies as st

from network.auth import FleetSecret, KeyFileError, client_auth, packet_key, read_key_file, write_key_file
from network.packet import (
    MAC_SIZE,
    SIZE,
    SIZE_AUTH,
    Packet,
    PacketError,
    Sample,
    SampleFilter,
    decode,
    encode,
)
from network.zenoh_config import EndpointError, ZenohAuth, ZenohSettings, config_dict

KEY = bytes(range(32))
PKEY = FleetSecret(KEY).packet_key


def pkt(sender=3, seq=1, t=1.0, g=1.0, gd=1.0, dest=0) -> Packet:
    return Packet(Sample(sender, seq, t, g, gd), t, dest)


def reason(data: bytes, key: bytes | None) -> str:
    with pytest.raises(PacketError) as exc:
        decode(data, key)
    return exc.value.reason


def test_v2_round_trip_and_layout():
    p = pkt()
    data = encode(p, PKEY)
    assert len(data) == SIZE_AUTH == SIZE + MAC_SIZE
    assert data[4] == 2 and encode(p)[4] == 1
    assert data[:4] == b"ETCS" and data[5:SIZE] == encode(p)[5:]
    assert decode(data, PKEY) == p
    assert decode(encode(p)) == p  # version 1 keeps working without a key


def test_keyed_receiver_rejects_unsigned_forged_and_altered_packets():
    p = pkt()
    good = encode(p, PKEY)
    assert reason(encode(p), PKEY) == "unsigned"
    assert reason(encode(p, FleetSecret(bytes(32)).packet_key), PKEY) == "bad_mac"
    for i in range(SIZE_AUTH):  # any flipped bit anywhere (body or MAC) fails
        bad = bytearray(good)
        bad[i] ^= 0x10
        assert reason(bytes(bad), PKEY) in ("bad_mac", "magic", "version"), i
    assert reason(good[:SIZE], PKEY) == "version"  # v2 header cut to v1 size
    assert reason(good + b"\0", PKEY) == "size"
    assert reason(good, None) == "no_key"


@given(st.binary(max_size=80))
def test_random_bytes_never_pass_a_keyed_filter(data):
    f = SampleFilter(t_f=20.0, packet_key=PKEY)
    assert f.accept(data, None, 5.0) is None
    assert f.rejected == 1


def test_keyed_filter_sequence_rules_still_apply():
    f = SampleFilter(t_f=20.0, packet_key=PKEY, receiver=1)
    assert f.accept(encode(pkt(seq=5, t=2.0), PKEY), None, 2.0) is not None
    assert f.accept(encode(pkt(seq=5, t=2.0), PKEY), None, 2.1) is None  # resend: duplicate
    assert f.accept(encode(pkt(seq=4, t=2.5), PKEY), None, 2.5) is None  # replay of an older number
    assert f.accept(encode(pkt(seq=6, t=1.5), PKEY), None, 2.5) is None  # out of order
    assert f.accept(encode(pkt(seq=7, t=float("nan")), PKEY), None, 2.5) is None
    assert f.accept(encode(pkt(seq=8, t=99.0), PKEY), None, 2.5) is None  # far future
    assert f.accept(encode(pkt(sender=1, seq=9, t=2.5), PKEY), None, 2.5) is None  # own id
    assert f.counts["duplicate"] == 1
    for r in ("replay", "out_of_order", "non_finite", "future", "own_sender"):
        assert f.counts[f"rejected_{r}"] == 1, r


def test_forged_higher_sequence_number_poisons_an_unkeyed_fleet_but_not_a_keyed_one():
    """The limitation without a key, and the fix with one: a stranger's forged sample of 3 with a high
    number makes 3's genuine samples look like replays."""
    plain = SampleFilter(t_f=20.0)
    assert plain.accept(encode(pkt(seq=1000, t=1.0)), 3, 1.0) is not None  # forged, accepted
    assert plain.accept(encode(pkt(seq=2, t=1.1)), 3, 1.1) is None  # genuine, rejected
    assert plain.counts["rejected_replay"] == 1
    keyed = SampleFilter(t_f=20.0, packet_key=PKEY)
    assert keyed.accept(encode(pkt(seq=1000, t=1.0)), 3, 1.0) is None  # stranger has no key
    assert keyed.accept(encode(pkt(seq=2, t=1.1), PKEY), 3, 1.1) is not None
    assert keyed.counts["rejected_unsigned"] == 1


def test_sender_checked_against_key_with_and_without_auth():
    for key in (None, PKEY):
        f = SampleFilter(t_f=20.0, packet_key=key)
        assert f.accept(encode(pkt(sender=2), key), 3, 1.0) is None
        assert f.counts["rejected_sender_mismatch"] == 1
        assert f.accept(encode(pkt(sender=3), key), 3, 1.0) is not None


# -- key files ----------------------------------------------------------------------------------------
def test_key_files_hex_and_raw(tmp_path):
    hexf, rawf = tmp_path / "k.hex", tmp_path / "k.raw"
    k = write_key_file(hexf)
    assert len(k) == 32 and read_key_file(hexf) == k
    assert stat.S_IMODE(os.stat(hexf).st_mode) == 0o600
    rawf.write_bytes(b" " + bytes(range(31)))  # raw bytes are taken as they are, whitespace included
    assert read_key_file(rawf) == b" " + bytes(range(31))
    (tmp_path / "k2").write_text("  " + KEY.hex().upper() + "\n\n")
    assert read_key_file(tmp_path / "k2") == KEY


@pytest.mark.parametrize(
    "content, words",
    [(b"", "0 bytes"), (b"abc", "3 bytes"), (b"zz" * 32, "64 bytes"), (bytes(33), "33 bytes")],
)
def test_bad_key_files_are_named(tmp_path, content, words):
    f = tmp_path / "bad.key"
    f.write_bytes(content)
    with pytest.raises(KeyFileError, match=words) as exc:
        read_key_file(f)
    assert "bad.key" in str(exc.value) and "32 raw bytes or 64 hex digits" in str(exc.value)
    with pytest.raises(KeyFileError, match="missing"):
        read_key_file(tmp_path / "missing")


def test_fleet_secret_derivations(tmp_path):
    s = FleetSecret(KEY)
    assert FleetSecret.load(None) is None and packet_key(None) is None and client_auth(None) is None
    assert len(s.packet_key) == 32 and s.packet_key != KEY
    assert len(s.password) == 64 and KEY.hex() not in s.password
    assert s.password != FleetSecret(bytes(32)).password
    d = s.write_dictionary(tmp_path)
    try:
        assert d.read_text() == f"etc:{s.password}\n"
        assert stat.S_IMODE(os.stat(d).st_mode) == 0o600
        assert stat.S_IMODE(os.stat(d.parent).st_mode) == 0o700
    finally:
        d.unlink()
        d.parent.rmdir()
    a = client_auth(s)
    assert a == ZenohAuth("etc", s.password) and a.dictionary_file is None


def test_zenoh_auth_config():
    a = ZenohAuth("etc", "pw")
    c = config_dict(ZenohSettings("client", connect=("tcp/127.0.0.1:7447",), auth=a))
    assert c["transport"]["auth"] == {"usrpwd": {"user": "etc", "password": "pw"}}
    assert c["scouting"]["multicast"]["enabled"] is False  # auth changes nothing else
    r = ZenohSettings("router", listen=("tcp/127.0.0.1:7447",), auth=ZenohAuth("etc", "pw", "/d.txt"))
    assert config_dict(r)["transport"]["auth"]["usrpwd"]["dictionary_file"] == "/d.txt"
    assert "auth" not in config_dict(ZenohSettings("client", connect=("tcp/127.0.0.1:7447",)))["transport"]
    with pytest.raises(EndpointError, match="dictionary_file"):
        ZenohSettings("router", listen=("tcp/127.0.0.1:7447",), auth=a).validated()
    for bad in (ZenohAuth("", "pw"), ZenohAuth("a:b", "pw"), ZenohAuth("etc", "p\nw")):
        with pytest.raises(EndpointError):
            ZenohSettings("client", connect=("tcp/127.0.0.1:7447",), auth=bad).validated()
