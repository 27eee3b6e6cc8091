"""Fleet control messages: the mission announcement and the agents' status (READY) reports.

Both are small UTF-8 JSON objects (at most :data:`MAX_BYTES`), versioned by ``"v"`` and typed by
``"type"``; decoding is strict (exact key set, types, finite numbers, ranges) and raises
:class:`MessageError` whose ``reason`` is a short counter key, so a receiver drops and counts bad ones.

Mission announcement, key ``etc/<fleet>/mission``::

    {"v": 1, "type": "mission", "fleet": "paper5", "kind": "start" | "abort",
     "epoch": 1718000000.25, "speedup": 1.0, "t_f": 21.1, "reason": "", "sent": 1717999997.9}

``epoch`` is wall-clock seconds (``time.time()`` scale): mission time is ``speedup * (wall - epoch)``
(:class:`network.clock.MissionClock`).  ``sent`` (optional: omitted when None, and an announcement
without it still decodes) is the sender's wall time of sending, for the receivers' clock offset
measurement ``offset = wall at receipt - sent``; it is not part of the mission (:class:`MissionLatch`
treats two announcements that differ only in ``sent`` as the same).  ``abort`` tells every process to
stop the mission (``reason`` says why); it carries the epoch of the mission it aborts.

Status report, key ``etc/<fleet>/ready/<id>`` (the id in the key must match the body)::

    {"v": 1, "type": "status", "fleet": "paper5", "id": 3, "state": "ready",
     "position_enu": [x, y, z] | null, "pid": 12345, "detail": ""}
"""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import dataclass, field, replace
from typing import Any

from network.clock import MissionClock

VERSION = 1
MAX_BYTES = 4096
KINDS = ("start", "abort")
STATES = ("starting", "ready", "running", "arrived", "failed", "stopped")
#: Plausible epochs: 2001-09-09 .. 2286-11-20 (time.time() scale).
EPOCH_RANGE = (1e9, 1e10)
MAX_SPEEDUP = 1000.0


class MessageError(ValueError):
    """A control message that fails validation; ``reason`` is a short counter key."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


@dataclass(frozen=True)
class MissionAnnouncement:
    fleet: str
    epoch: float
    speedup: float
    t_f: float
    kind: str = "start"
    reason: str = ""
    sent: float | None = None  # the sender's wall time of sending (time.time() scale), if it said

    def clock(self) -> MissionClock:
        return MissionClock(self.epoch, self.speedup)

    def same_mission(self, other: MissionAnnouncement) -> bool:
        """Equal in everything but ``sent`` (a resend of the same announcement)."""
        return replace(self, sent=None) == replace(other, sent=None)


@dataclass(frozen=True)
class AgentStatus:
    fleet: str
    id: int
    state: str
    position_enu: tuple[float, float, float] | None = None
    pid: int = 0
    detail: str = ""


def _load(data: bytes, type_: str, keys: set[str], optional: frozenset[str] = frozenset()) -> dict[str, Any]:
    if not isinstance(data, bytes | bytearray):
        raise MessageError("type", f"expected bytes, got {type(data).__name__}")
    if len(data) > MAX_BYTES:
        raise MessageError("size", f"{len(data)} bytes > {MAX_BYTES}")
    try:
        doc = json.loads(bytes(data).decode("utf-8"), parse_constant=_no_constant)
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError, ValueError) as exc:
        raise MessageError("json", f"not a UTF-8 JSON object: {exc}") from None
    if not isinstance(doc, dict):
        raise MessageError("json", f"expected a JSON object, got {type(doc).__name__}")
    if doc.get("v") != VERSION:
        raise MessageError("version", f"version {doc.get('v')!r}, this build speaks {VERSION}")
    if doc.get("type") != type_:
        raise MessageError("type", f"type {doc.get('type')!r}, expected {type_!r}")
    if not keys <= set(doc) <= keys | optional:
        missing, extra = sorted(keys - set(doc)), sorted(set(doc) - keys - optional)
        raise MessageError("fields", f"missing {missing}, unknown {extra}")
    return doc


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not allowed")


def _number(doc: dict, key: str, lo: float, hi: float) -> float:
    v = doc[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not lo <= v <= hi:
        raise MessageError("range", f"{key} = {v!r}: expected a number in [{lo}, {hi}]")
    return float(v)


def _string(doc: dict, key: str, allowed: tuple[str, ...] | None = None, max_len: int = 200) -> str:
    v = doc[key]
    if not isinstance(v, str) or len(v) > max_len or (allowed is not None and v not in allowed):
        what = f"one of {list(allowed)}" if allowed else f"a string of at most {max_len} characters"
        raise MessageError("field", f"{key} = {v!r}: expected {what}")
    return v


def _fleet(doc: dict, fleet: str | None) -> str:
    name = _string(doc, "fleet", max_len=64)
    if fleet is not None and name != fleet:
        raise MessageError("fleet", f"fleet {name!r}, expected {fleet!r}")
    return name


_MISSION_KEYS = {"v", "type", "fleet", "kind", "epoch", "speedup", "t_f", "reason"}
_MISSION_OPTIONAL = frozenset({"sent"})
_STATUS_KEYS = {"v", "type", "fleet", "id", "state", "position_enu", "pid", "detail"}


def encode_mission(m: MissionAnnouncement) -> bytes:
    doc = {
        "v": VERSION,
        "type": "mission",
        "fleet": m.fleet,
        "kind": m.kind,
        "epoch": m.epoch,
        "speedup": m.speedup,
        "t_f": m.t_f,
        "reason": m.reason,
    }
    if m.sent is not None:
        doc["sent"] = m.sent
    data = json.dumps(doc, allow_nan=False).encode()
    decode_mission(data)  # refuse to send what a receiver would reject
    return data


def decode_mission(data: bytes, fleet: str | None = None) -> MissionAnnouncement:
    """Parse and validate an announcement (``fleet``: the expected fleet name, if known)."""
    doc = _load(data, "mission", _MISSION_KEYS, _MISSION_OPTIONAL)
    return MissionAnnouncement(
        fleet=_fleet(doc, fleet),
        epoch=_number(doc, "epoch", *EPOCH_RANGE),
        speedup=_number(doc, "speedup", 1e-3, MAX_SPEEDUP),
        t_f=_number(doc, "t_f", 1e-6, 1e6),
        kind=_string(doc, "kind", KINDS),
        reason=_string(doc, "reason"),
        sent=_number(doc, "sent", *EPOCH_RANGE) if "sent" in doc else None,
    )


def encode_status(s: AgentStatus) -> bytes:
    doc = {
        "v": VERSION,
        "type": "status",
        "fleet": s.fleet,
        "id": s.id,
        "state": s.state,
        "position_enu": None if s.position_enu is None else [float(x) for x in s.position_enu],
        "pid": s.pid,
        "detail": s.detail,
    }
    data = json.dumps(doc, allow_nan=False).encode()
    decode_status(data, key_id=s.id)
    return data


def decode_status(data: bytes, fleet: str | None = None, key_id: int | None = None) -> AgentStatus:
    """Parse and validate a status report; ``key_id`` is the id of the ``ready/<id>`` key it came on."""
    doc = _load(data, "status", _STATUS_KEYS)
    vid = doc["id"]
    if isinstance(vid, bool) or not isinstance(vid, int) or not 1 <= vid <= 65535:
        raise MessageError("range", f"id = {vid!r}: expected an integer in 1..65535")
    if key_id is not None and vid != key_id:
        raise MessageError("sender_mismatch", f"id {vid} on the key of {key_id}")
    pos = doc["position_enu"]
    if pos is not None:
        ok = isinstance(pos, list) and len(pos) == 3
        ok = ok and all(
            not isinstance(x, bool) and isinstance(x, int | float) and math.isfinite(x) for x in pos
        )
        if not ok:
            raise MessageError("range", f"position_enu = {pos!r}: expected null or 3 finite numbers")
        pos = (float(pos[0]), float(pos[1]), float(pos[2]))
    pid = doc["pid"]
    if isinstance(pid, bool) or not isinstance(pid, int) or not 0 <= pid < 2**31:
        raise MessageError("range", f"pid = {pid!r}: expected an integer >= 0")
    return AgentStatus(
        fleet=_fleet(doc, fleet),
        id=vid,
        state=_string(doc, "state", STATES),
        position_enu=pos,
        pid=pid,
        detail=_string(doc, "detail", max_len=500),
    )


@dataclass
class MissionLatch:
    """Which announcement a process goes by, from the messages it is offered (first valid start wins).

    Rules: an invalid message is counted ``rejected_<reason>``; the first valid ``start`` fixes the
    mission; the same start again (``sent`` aside) is a ``duplicate``; a start with other values is
    ``rejected_conflict`` (a stranger or a second launcher cannot move the clock of a running fleet);
    an ``abort`` is accepted before the start or for the epoch of the current mission, else
    ``rejected_conflict``.
    """

    fleet: str
    current: MissionAnnouncement | None = None
    aborted: MissionAnnouncement | None = None
    counts: Counter = field(default_factory=Counter)

    def offer(self, data: bytes) -> str:
        """Judge one message; returns its outcome: start, abort, duplicate or rejected_<reason>."""
        try:
            m = decode_mission(data, fleet=self.fleet)
        except MessageError as exc:
            outcome = f"rejected_{exc.reason}"
        else:
            if m.kind == "start":
                if self.current is None:
                    self.current, outcome = m, "start"
                else:
                    outcome = "duplicate" if m.same_mission(self.current) else "rejected_conflict"
            elif self.current is None or m.epoch == self.current.epoch:
                if self.aborted is None:
                    self.aborted = m
                outcome = "abort"
            else:
                outcome = "rejected_conflict"
        self.counts[outcome] += 1
        if outcome.startswith("rejected_"):
            self.counts["rejected"] += 1
        return outcome
