"""A stranger joins the fleet's zenoh router mid-mission and sends thousands of bad packets on every key
of the fleet; the paper's mission, flown as processes at speedup 2, still succeeds, and summary.json's
``rejected_packets`` counts every bad sample packet (the gate's rejections on tx keys plus each agent's
PeerLink rejections on its rx key).

The fleet here runs without a key, so the stranger can connect: what it sends is invalid by
construction (random bytes, truncated, wrong version, NaN/inf, sender not matching the key, packets for
another receiver or claiming to be from the receiver, far-future and far-past stamps, gamma out of range,
replays of genuine packets captured from rx keys, out-of-order numbers).  A *valid* forgery with a higher
sequence number is the known limitation of an unkeyed fleet (network/packet.py); with a fleet key the
router refuses such a stranger outright (tests/integration/test_security_zenoh.py).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import random
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import pytest
import zenoh

from etc_agent.records.agent_log import read_agent_log
from network.clock import MissionClock
from network.keys import FleetKeys
from network.mission import MissionAnnouncement, encode_mission
from network.packet import SIZE, Packet, Sample, decode, encode
from network.zenoh_config import ZenohSettings, open_session
from tests.paths import PAPER

IDS = (1, 2, 3, 4, 5)
pytestmark = pytest.mark.integration


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


@contextlib.contextmanager
def fleet_process(out: Path):
    cmd = [sys.executable, "-m", "etc_agent.fleet.cli", "run", str(PAPER), "--speedup", "2"]
    cmd += ["--out", str(out), "--no-figures", "--quiet"]
    log = (out.parent / "fleet.log").open("wb")
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        log.close()


class Capture:
    """Genuine packets seen on rx keys: (receiver, packet bytes), in arrival order.  The stranger's own
    puts reach its own subscriber too: they are recorded in ``mine`` and left out, so that a "replay" is
    always a genuine sample its receiver already holds a newer one of (a replay of the receiver's latest
    sample would be a legitimate resend)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.packets: list[tuple[int, bytes]] = []
        self.mine: set[bytes] = set()

    def put(self, pub, data: bytes) -> None:
        with self.lock:
            self.mine.add(data)
        pub.put(data)

    def on_rx(self, sample: zenoh.Sample) -> None:
        data = sample.payload.to_bytes()
        with self.lock:
            if data in self.mine:
                return
        with contextlib.suppress(ValueError):
            decode(data)
            with self.lock:
                self.packets.append((int(str(sample.key_expr).rsplit("/", 1)[1]), data))

    def old_replay(self, rng: random.Random) -> tuple[int, bytes] | None:
        """A genuine packet that its receiver has already seen a newer sample of the same sender after."""
        with self.lock:
            latest: dict[tuple[int, int], int] = {}
            for i, d in self.packets:
                s = decode(d).sample
                latest[(i, s.sender)] = max(latest.get((i, s.sender), 0), s.seq)
            old = [
                (i, d) for i, d in self.packets if decode(d).sample.seq < latest[(i, decode(d).sample.sender)]
            ]
        return rng.choice(old) if old else None


def bad_packet(rng: random.Random, now: float, key_id: int, on_rx: bool) -> tuple[bytes, str]:
    """One packet that the gate (``on_rx`` False, key tx/<key_id>) or receiver ``key_id`` (``on_rx``
    True) must reject, and the kind of fault."""
    j = key_id if not on_rx else rng.choice([i for i in IDS if i != key_id])
    good = Packet(Sample(j, rng.randrange(1, 50), now - 0.1, now, 1.0), now)
    kind = rng.choice(
        ["random", "truncated", "version", "nan", "sender", "future", "past", "range", "dest", "own"]
    )
    if kind == "random":
        return bytes(rng.randrange(256) for _ in range(rng.choice([0, 1, 47, SIZE, 49, 200]))), kind
    if kind == "truncated":
        return encode(good)[: rng.randrange(0, SIZE)], kind
    if kind == "version":
        b = bytearray(encode(good))
        b[4] = rng.choice([0, 3, 255])
        return bytes(b), kind
    if kind == "nan":
        bad = rng.choice([math.nan, math.inf, -math.inf])
        return encode(Packet(Sample(j, good.sample.seq, now, bad, 1.0), now)), kind
    if kind == "sender":  # tx/<k> carrying another sender; on rx: a sender id outside the fleet is fine too
        other = rng.choice([i for i in IDS if i != key_id]) if not on_rx else key_id
        return encode(Packet(Sample(other, 7, now, now, 1.0), now)), kind
    if kind == "future":
        return encode(Packet(Sample(j, 9, now + 100.0, now, 1.0), now + 100.0)), kind
    if kind == "past":
        return encode(Packet(Sample(j, 9, -50.0, 0.0, 1.0), now)), kind
    if kind == "range":
        return encode(
            Packet(Sample(j, 9, now, rng.choice([-5.0, 500.0]), rng.choice([1.0, -1.0, 50.0])), now)
        ), kind
    if kind == "dest":  # on tx: a receiver outside the fleet; on rx: addressed to another receiver
        dest = rng.choice([i for i in IDS if i not in (j, key_id)]) if on_rx else 77
        return encode(Packet(good.sample, now, dest=dest)), kind
    # "own": on rx, a sample claiming to come from the receiver itself; on tx, to itself
    return encode(Packet(Sample(key_id, 9, now, now, 1.0), now, dest=key_id)), kind


@pytest.mark.timeout(240)
def test_a_stranger_fuzzing_every_key_mid_mission_changes_nothing_and_is_counted(tmp_path):
    out = tmp_path / "run"
    rng = random.Random(66)
    sent: Counter = Counter()
    with fleet_process(out) as proc:
        deadline = time.monotonic() + 150
        info = None
        while info is None and time.monotonic() < deadline and proc.poll() is None:
            info = _read_json(out / "run.json")
            time.sleep(0.2)
        assert info is not None, (out.parent / "fleet.log").read_text()
        keys = FleetKeys(info["fleet"])
        mission = None
        while mission is None and time.monotonic() < deadline and proc.poll() is None:
            st = _read_json(out / "gate" / "status.json") or {}
            mission = st.get("mission")
            time.sleep(0.2)
        assert mission is not None, "the mission never started"
        clock = MissionClock(mission["epoch"], mission["speedup"])
        capture = Capture()
        settings = ZenohSettings(mode="client", connect=(info["zenoh_endpoint"],))
        with open_session(settings) as stranger:
            subs = [stranger.declare_subscriber(keys.rx("*"), capture.on_rx)]
            tokens = [stranger.liveliness().declare_token(keys.alive(99))]
            pubs = {}
            for i in IDS:
                for k in (keys.tx(i), keys.rx(i)):
                    pubs[k] = stranger.declare_publisher(k, congestion_control=zenoh.CongestionControl.BLOCK)
            clock.sleep_until(2.0)  # well inside the mission (t_f = 21.1 s)
            while clock.now() < 16.0:
                for _ in range(20):
                    now = clock.now()
                    i = rng.choice(IDS)
                    on_rx = rng.random() < 0.5
                    r = rng.random()
                    if r < 0.05 and (rep := capture.old_replay(rng)) is not None:
                        dest, data = rep
                        capture.put(pubs[keys.rx(dest)], data)  # a genuine packet, replayed
                        sent[f"rx{dest}"] += 1
                        sent["replay"] += 1
                    elif r < 0.08:  # out of order: a higher number, an earlier stamp than j's genuine last
                        with capture.lock:
                            seen = [decode(d).sample for _, d in capture.packets]
                        if seen:
                            s = seen[-1]
                            p = Packet(Sample(s.sender, s.seq + 100, s.t_k - 0.5, s.gamma, s.gamma_dot), now)
                            pubs[keys.tx(s.sender)].put(encode(p))
                            sent[f"tx{s.sender}"] += 1
                            sent["out_of_order"] += 1
                    else:
                        data, kind = bad_packet(rng, now, i, on_rx)
                        capture.put(pubs[keys.rx(i) if on_rx else keys.tx(i)], data)
                        sent[f"rx{i}" if on_rx else f"tx{i}"] += 1
                        sent[kind] += 1
                # the other keys: mission (junk, and a start that conflicts with the running one),
                # status reports, a bad tx key
                stranger.put(keys.mission, bytes(rng.randrange(256) for _ in range(rng.randrange(64))))
                m = MissionAnnouncement(info["fleet"], mission["epoch"] + 5.0, mission["speedup"], 21.1)
                stranger.put(keys.mission, encode_mission(m))
                stranger.put(keys.ready(rng.choice(IDS)), b'{"state": "ready", "id": 0}')
                stranger.put(f"{keys.root}/tx/x{rng.randrange(9)}", b"junk")
                sent["other_keys"] += 4
                sent["tx_bad_key"] += 1
                time.sleep(0.03)
            del subs, tokens
        code = proc.wait(120)
    summary = _read_json(out / "summary.json")
    assert summary is not None and code == 0, (out.parent / "fleet.log").read_text()[-3000:]
    n_tx = sum(v for k, v in sent.items() if k.startswith("tx"))
    n_rx = sum(v for k, v in sent.items() if k.startswith("rx"))
    print(f"stranger sent {n_tx} on tx keys, {n_rx} on rx keys; kinds {dict(sent)}")
    print(f"summary: rejected_packets {summary['rejected_packets']}, spread {summary['arrival_spread_s']}")
    assert n_tx + n_rx > 2000
    # the gate rejected everything on tx keys (bad keys included), and no stranger packet was delivered
    gate = _read_json(out / "gate" / "status.json")["counters"]
    assert gate["rejected"] >= n_tx, gate
    assert gate.get("rejected_no_mission", 0) == 0
    # each agent's PeerLink rejected everything sent to its rx key, and logged it in its end record
    for i in IDS:
        end = read_agent_log(out / f"agent_{i}.jsonl").ends[-1]
        assert end.rejected >= sent[f"rx{i}"], (i, end)
        assert end.peer["received"] >= sent[f"rx{i}"]
    assert n_tx + n_rx <= summary["rejected_packets"] <= n_tx + n_rx + 20
    # and the mission did not notice
    assert summary["failures"] == []
    assert len(summary["arrival_s"]) == 5 and None not in summary["arrival_s"], summary["arrival_s"]
    assert summary["arrival_spread_s"] < 0.1
