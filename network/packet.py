"""The sample packet: what an agent tells its peers when its event trigger fires.

Wire format, version 1: 48 bytes, little-endian, ``struct`` format ``<4sBBHHHIdddd``::

    offset size field      meaning
    0      4    magic      b"ETCS"
    4      1    version    1
    5      1    kind       0 = sample (event or periodic), 1 = resend of the latest sample
    6      2    sender     vehicle id j (1..65535), must match the tx/<j> key it came on
    8      2    dest       0 = every active out-neighbour, else the one receiver id it is for
    10     2    reserved   0
    12     4    seq        per-sender sample number, starts at 1, +1 per new sample
    16     8    t_k        mission time of the sample (s)
    24     8    gamma      gamma_j(t_k)
    32     8    gamma_dot  gamma_j'(t_k)
    40     8    t_send     mission time of this transmission (s), >= t_k

Version 2 (authenticated, used when the fleet has a key, see :mod:`network.auth`): 64 bytes, the 48
bytes above with ``version`` = 2, followed by::

    48     16   mac        HMAC-SHA256(packet_key, bytes 0..47), first 16 bytes

A receiver with a packet key accepts only version 2 packets whose MAC verifies (``unsigned`` for a
version 1 packet, ``bad_mac`` for a wrong MAC; compared in constant time); one without a key accepts
only version 1 (``no_key`` for version 2).  So a fleet is all-keyed or all-unkeyed, and a stranger without
the key can neither forge nor alter a sample of a keyed fleet; replays of genuine packets are caught by
the sequence rules below.

A receiver validates every packet (:func:`decode` then :class:`SampleFilter`) and drops, with a counted
reason, anything of the wrong size, magic or version, non-finite values, a sender that does not match
the key, a stamp too far in the future or before the mission, and replays or out-of-order sequence
numbers.  Resends of the sample last accepted are counted as duplicates, not as rejections.

Without a key, a stranger that can publish on ``tx/<j>`` can forge a valid sample of j with a higher
sequence number: the gate forwards it, and j's genuine samples are then rejected as replays until j's
numbering passes the forged one.  zenoh 1.10 attaches no publisher identity to a sample by default
(``Sample.source_info`` is None), so the gate cannot pin a key to its publisher; the defences are the
router's authentication (:class:`network.zenoh_config.ZenohAuth`), which keeps strangers off the router,
and version 2 packets.
"""

from __future__ import annotations

import hashlib
import hmac
import math
import struct
from collections import Counter
from dataclasses import dataclass, field
from enum import IntEnum

MAGIC = b"ETCS"
VERSION = 1
VERSION_AUTH = 2
_FMT = struct.Struct("<4sBBHHHIdddd")
SIZE = _FMT.size
MAC_SIZE = 16
SIZE_AUTH = SIZE + MAC_SIZE


class Kind(IntEnum):
    SAMPLE = 0
    RESEND = 1


class PacketError(ValueError):
    """A packet that fails validation; ``reason`` is a short counter key."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


@dataclass(frozen=True)
class Sample:
    """``(t_k, gamma_j(t_k), gamma_j'(t_k))`` of sender j, number ``seq``."""

    sender: int
    seq: int
    t_k: float
    gamma: float
    gamma_dot: float


@dataclass(frozen=True)
class Packet:
    sample: Sample
    t_send: float
    dest: int = 0
    kind: Kind = Kind.SAMPLE


def mac(key: bytes, body: bytes) -> bytes:
    """The version 2 MAC of the 48-byte ``body``."""
    return hmac.new(key, body, hashlib.sha256).digest()[:MAC_SIZE]


def encode(p: Packet, key: bytes | None = None) -> bytes:
    """Version 1 bytes of ``p``, or version 2 (with the MAC) when a packet ``key`` is given."""
    s = p.sample
    body = _FMT.pack(
        MAGIC,
        VERSION if key is None else VERSION_AUTH,
        int(p.kind),
        s.sender,
        p.dest,
        0,
        s.seq,
        s.t_k,
        s.gamma,
        s.gamma_dot,
        p.t_send,
    )
    return body if key is None else body + mac(key, body)


def decode(data: bytes, key: bytes | None = None) -> Packet:
    """Parse and check the self-contained rules (size, magic, version, MAC with ``key``, kind, ids,
    finiteness)."""
    want = SIZE if key is None else SIZE_AUTH
    if len(data) not in (SIZE, SIZE_AUTH):
        raise PacketError("size", f"{len(data)} bytes, expected {want}")
    magic, version, kind, sender, dest, _res, seq, t_k, gamma, gamma_dot, t_send = _FMT.unpack_from(data)
    if magic != MAGIC:
        raise PacketError("magic", f"{magic!r}")
    if version not in (VERSION, VERSION_AUTH) or len(data) != (SIZE if version == VERSION else SIZE_AUTH):
        raise PacketError("version", f"version {version} in {len(data)} bytes; this build speaks 1 and 2")
    if key is None and version == VERSION_AUTH:
        raise PacketError("no_key", "an authenticated (version 2) packet, and this receiver has no key")
    if key is not None:
        if version == VERSION:
            raise PacketError("unsigned", "a version 1 packet; this fleet requires version 2 (with a MAC)")
        if not hmac.compare_digest(mac(key, bytes(data[:SIZE])), bytes(data[SIZE:])):
            raise PacketError("bad_mac", f"MAC does not verify (sender field {sender}, seq {seq})")
    if kind not in (Kind.SAMPLE, Kind.RESEND):
        raise PacketError("kind", f"kind {kind}")
    if sender == 0 or seq == 0:
        raise PacketError("ids", f"sender {sender}, seq {seq} (both must be >= 1)")
    if not all(math.isfinite(v) for v in (t_k, gamma, gamma_dot, t_send)):
        raise PacketError("non_finite", f"t_k={t_k} gamma={gamma} gamma_dot={gamma_dot} t_send={t_send}")
    if t_send < t_k:
        raise PacketError("stamp_order", f"t_send {t_send} before t_k {t_k}")
    return Packet(Sample(sender, seq, t_k, gamma, gamma_dot), t_send, dest, Kind(kind))


@dataclass(frozen=True)
class Verdict:
    """What :meth:`SampleFilter.judge` says of a packet: ``outcome`` is ``"new"`` (a new sample),
    ``"duplicate"`` (the sample last accepted from that sender, e.g. a resend) or ``"rejected"`` with the
    counter key ``reason``; ``packet`` is the decoded packet when decoding succeeded."""

    outcome: str
    packet: Packet | None = None
    reason: str = ""


@dataclass
class SampleFilter:
    """Receiver-side rules that need context: the key's sender id, the mission clock, and per-sender
    sequence state.  ``accept`` returns the packet if it carries a new sample, ``None`` for a duplicate of
    the last accepted one, and ``None`` (counted as ``rejected_<reason>``) for anything to reject.

    ``max_future_s``: a stamp more than this ahead of the receiver's mission time is rejected (clock
    skew and delay allowance); stamps before ``t_min`` (mission start) are rejected too; ``gamma`` must
    lie in ``[-gamma_margin, t_f + gamma_margin]`` and ``gamma_dot`` in ``[0, max_gamma_dot]``.
    ``receiver``: when set (an agent's own id), a packet addressed to another receiver (``dest`` not 0
    and not ``receiver``) is rejected as ``wrong_dest`` and one claiming to come from ``receiver`` itself
    as ``own_sender``.  ``packet_key``: when set, only authenticated (version 2) packets whose MAC
    verifies are accepted (see the module docstring).
    """

    t_f: float
    max_future_s: float = 0.5
    t_min: float = -1.0
    gamma_margin: float = 1.0
    max_gamma_dot: float = 10.0
    receiver: int | None = None
    packet_key: bytes | None = None
    last: dict[int, Sample] = field(default_factory=dict)
    counts: Counter = field(default_factory=Counter)

    def judge(self, data: bytes, key_sender: int | None, now: float) -> Verdict:
        """Apply every rule without changing any state or counter."""
        p: Packet | None = None
        try:
            p = decode(data, self.packet_key)
            s = p.sample
            if key_sender is not None and s.sender != key_sender:
                raise PacketError("sender_mismatch", f"sender {s.sender} on the key of {key_sender}")
            if self.receiver is not None:
                if p.dest not in (0, self.receiver):
                    raise PacketError("wrong_dest", f"dest {p.dest} at receiver {self.receiver}")
                if s.sender == self.receiver:
                    raise PacketError("own_sender", f"sender {s.sender} is this receiver")
            if p.t_send > now + self.max_future_s or s.t_k > now + self.max_future_s:
                raise PacketError("future", f"stamp {p.t_send:.3f} ahead of now {now:.3f}")
            if s.t_k < self.t_min:
                raise PacketError("past", f"t_k {s.t_k:.3f} before the mission ({self.t_min})")
            if not -self.gamma_margin <= s.gamma <= self.t_f + self.gamma_margin:
                raise PacketError("range", f"gamma {s.gamma} outside [0, t_f={self.t_f}]")
            if not 0.0 <= s.gamma_dot <= self.max_gamma_dot:
                raise PacketError("range", f"gamma_dot {s.gamma_dot} outside [0, {self.max_gamma_dot}]")
            prev = self.last.get(s.sender)
            if prev is not None:
                if s == prev:
                    return Verdict("duplicate", p)
                if s.seq <= prev.seq:
                    raise PacketError("replay", f"seq {s.seq} after {prev.seq} from {s.sender}")
                if s.t_k < prev.t_k:
                    raise PacketError("out_of_order", f"t_k {s.t_k} before {prev.t_k}")
        except PacketError as exc:
            return Verdict("rejected", p, exc.reason)
        return Verdict("new", p)

    def commit(self, v: Verdict) -> None:
        """Record a verdict: count it, and remember a new sample as its sender's latest."""
        if v.outcome == "rejected":
            self.counts["rejected"] += 1
            self.counts[f"rejected_{v.reason}"] += 1
        elif v.outcome == "duplicate":
            self.counts["duplicate"] += 1
        else:
            assert v.packet is not None
            self.last[v.packet.sample.sender] = v.packet.sample
            self.counts["accepted"] += 1

    def accept(self, data: bytes, key_sender: int | None, now: float) -> Packet | None:
        v = self.judge(data, key_sender, now)
        self.commit(v)
        return v.packet if v.outcome == "new" else None

    @property
    def rejected(self) -> int:
        return self.counts["rejected"]
