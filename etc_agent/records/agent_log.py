"""The agent's log, ``agent_<id>.jsonl``: one JSON object per line, one record per tick, sample, packet and
notable event, and the one reader of it.

Each line is a record's fields plus ``"k"``, its kind (the record classes below define every field, its
JSON key and its unit): ``tick`` (:class:`TickRecord`), ``sample`` (:class:`SampleRecord`), ``tx``
(:class:`TxRecord`), ``rx`` (:class:`RxRecord`), ``pre`` (:class:`PreRecord`), ``info``
(:class:`InfoRecord`) and ``end`` (:class:`EndRecord`).  There is no ``event`` kind: an event is a
``sample``.  Times are mission seconds (``t = speedup * (wall - epoch)``) unless a field says wall time.

:class:`AgentLog` writes the log, flushed to the OS at least every ``flush_s`` wall seconds (and at close),
so a killed agent loses at most that last fraction of a second; a restarted agent (``--rejoin``) appends
to the same file, so a log may hold several lives, each closed by its ``end`` record.

:func:`read_agent_log` reads it back as typed records (:class:`AgentLogRecords`): lines that are not JSON
objects (the truncated last line of a killed agent, garbage) and objects that are not a valid record
(a field missing or of the wrong kind, an unknown kind) are skipped and counted, never raised.  Fields
added over time have defaults, so the logs of earlier runs read the same way.
:meth:`AgentLogRecords.trace` gives the :class:`etc_agent.records.summary.Trace` the summary is computed
from; :func:`read_trace` does both.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, ClassVar

from etc_agent.records.jsonl import (
    BadRecord,
    counters,
    flag,
    from_json,
    integer,
    json_object,
    optional,
    parse_line,
    read_json_lines,
    real,
    rec_field,
    text,
    to_json,
    vec3,
    with_field_docs,
)
from etc_agent.records.summary import Trace
from network.log_stream import LogBatcher

if TYPE_CHECKING:
    from etc_agent.coordination.agent_core import AgentCore, TickOutput
    from network.packet import Sample


def _estimates(x: Any) -> dict[int, float]:
    """``{"<id>": value}`` as written, keyed by the integer id."""
    obj = json_object(x)
    try:
        return {int(j): real(v) for j, v in obj.items()}
    except ValueError as e:
        raise BadRecord(f"estimates {x!r}: {e}") from None


def _estimates_json(est: dict[int, float]) -> dict[str, float]:
    return {str(j): v for j, v in est.items()}


# -- the records -------------------------------------------------------------------------------------------


@with_field_docs
@dataclass(frozen=True, kw_only=True)
class TickRecord:
    """One tick of the agent's loop at mission time ``t >= 0``: the coordination state after the step,
    where the vehicle is and what it was commanded (written every tick, 50 Hz by default)."""

    KIND: ClassVar[str] = "tick"
    WRITTEN: ClassVar[str] = "every tick at t >= 0"
    t: float = rec_field("t", "mission time of the tick", "s", check=real)
    gamma: float = rec_field("g", "gamma_i, the agent's virtual time", "s", check=real)
    gamma_dot: float = rec_field("gd", "gamma_i', its rate", "-", check=real)
    gamma_ddot: float | None = rec_field(
        "gdd", "gamma_i'', the law's output (eq. dyn1)", "1/s", check=optional(real), default=None
    )
    alpha: float | None = rec_field(
        "alpha", "alpha_i, the path-following term of gamma_i''", "1/s", check=optional(real), default=None
    )
    pos: tuple[float, float, float] = rec_field(
        "pos", "the vehicle's position [e, n, u] in the common ENU frame", "m", check=vec3
    )
    e_pf: tuple[float, float, float] = rec_field(
        "epf", "the path-following error pos - p_d,i(gamma_i), ENU", "m", check=vec3
    )
    acc: tuple[float, float, float] | None = rec_field(
        "acc",
        "the commanded acceleration, ENU (null: not in the log, older runs)",
        "m/s^2",
        check=optional(vec3),
        default=None,
    )
    lead: float | None = rec_field(
        "lead",
        "the lead tau of the setpoint p_d(gamma + tau gamma') (etc_agent.coordination.lead; null: older"
        " runs)",
        "s",
        check=optional(real),
        default=None,
    )
    est: dict[int, float] = rec_field(
        "est",
        "the estimates ghat_j(t) of the in-neighbours active at t, keyed by id (a string in the file)",
        "s",
        check=_estimates,
        default_factory=dict,
        encode=_estimates_json,
    )


@with_field_docs
@dataclass(frozen=True, kw_only=True)
class SampleRecord:
    """A sample the agent took of its own state: an event of the trigger, or a periodic sample (written
    when it is taken, run-up included; a rejoined life logs its first sample at once)."""

    KIND: ClassVar[str] = "sample"
    WRITTEN: ClassVar[str] = "each sample taken (event or periodic), run-up included"
    t_k: float = rec_field("t_k", "mission time the sample was taken", "s", check=real)
    gamma: float = rec_field("g", "gamma_i(t_k)", "s", check=real)
    gamma_dot: float = rec_field("gd", "gamma_i'(t_k)", "-", check=real)
    seq: int = rec_field(
        "seq", "the sample's sequence number (from 1; a rejoined life above ceil(1000 t))", check=integer
    )


@with_field_docs
@dataclass(frozen=True, kw_only=True)
class TxRecord:
    """A packet the agent published on its ``tx`` key (one per sample sent or resent)."""

    KIND: ClassVar[str] = "tx"
    WRITTEN: ClassVar[str] = "each packet published"
    t: float = rec_field("t", "mission time of the tick that sent it", "s", check=real)
    seq: int = rec_field("seq", "the sequence number of the sample it carries", check=integer)
    dest: int = rec_field("dest", "the receiver's id, 0 for every active out-neighbour", check=integer)
    resend: int = rec_field(
        "resend", "the packet kind: 0 a sample, 1 a resend of the latest", check=integer, default=0
    )


@with_field_docs
@dataclass(frozen=True, kw_only=True)
class RxRecord:
    """A new sample of an in-neighbour that passed the agent's filter (process mode only)."""

    KIND: ClassVar[str] = "rx"
    WRITTEN: ClassVar[str] = "each new sample that passed the filter (process mode)"
    t: float = rec_field("t", "mission time of the tick that took it in", "s", check=real)
    sender: int = rec_field("from", "the sender's id j", check=integer)
    seq: int = rec_field("seq", "the sample's sequence number", check=integer)
    t_k: float = rec_field("t_k", "mission time the sender took the sample", "s", check=real)
    resend: int = rec_field("resend", "the packet kind: 0 a sample, 1 a resend", check=integer, default=0)


@with_field_docs
@dataclass(frozen=True, kw_only=True)
class PreRecord:
    """Where the vehicle is before the start (every 0.2 wall s from its first position until the start;
    process mode only): the input of the summary's closest approach before the start."""

    KIND: ClassVar[str] = "pre"
    WRITTEN: ClassVar[str] = "every 0.2 wall s before the start (process mode)"
    wall: float = rec_field("wall", "wall time (Unix time)", "s", check=real)
    pos: tuple[float, float, float] = rec_field(
        "pos", "position [e, n, u] in the common ENU frame", "m", check=vec3
    )
    h: float = rec_field("h", "height above the ground the vehicle stood on when first seen", "m", check=real)
    air: bool | None = rec_field(
        "air",
        "whether it flies (the autopilot's landed state, else h > 1 m; null: older runs)",
        check=optional(flag),
        default=None,
    )

    @property
    def flying(self) -> bool:
        """``air``, or for logs without it, ``h > 1 m``."""
        return self.air if self.air is not None else self.h > 1.0


@with_field_docs
@dataclass(frozen=True, kw_only=True)
class InfoRecord:
    """A step of the flight sequence or a fault, for people and for the tests (process mode only):
    ``msg`` says what, the other keys (``extra``) say with what, e.g. ``origin_geo`` / ``origin_enu``
    ("local origin placed"), ``autopilot_params`` / ``limits`` ("setpoint limits"), ``pos_ned``
    ("reached ..."), ``epoch`` / ``speedup`` ("start announced"), ``offset_s`` ("clock offset"),
    ``silent_wall_s`` ("vehicle link lost"), ``ratio`` / ``lowest`` ("vehicle clock"), ``resets``,
    ``gamma`` / ``gamma_dot`` / ``seq_base`` / ``pos`` ("rejoined"), ``name`` / ``ok`` / ``problem``
    ("preflight check")."""

    KIND: ClassVar[str] = "info"
    WRITTEN: ClassVar[str] = "flight steps and faults (process mode)"
    t: float | None = rec_field(
        "t", "mission time (null before the mission clock is known)", "s", check=optional(real), default=None
    )
    msg: str = rec_field("msg", "what happened", check=text)
    extra: dict[str, Any] = field(default_factory=dict)  # every other key of the record, as written


@with_field_docs
@dataclass(frozen=True, kw_only=True)
class EndRecord:
    """The last record of an agent's life, with its counters (in process: one at the end of the run, with
    no clock or peer figures).  Counters a log does not have (older runs) read as 0."""

    KIND: ClassVar[str] = "end"
    WRITTEN: ClassVar[str] = "at the end of each life (in process: at the end of the run)"
    t: float | None = rec_field(
        "t",
        "mission time at the end (null if the mission clock was never known)",
        "s",
        check=optional(real),
        default=None,
    )
    state: str = rec_field("state", "arrived, stopped or failed", check=text, default="")
    detail: str = rec_field("detail", "why it stopped or failed", check=text, default="")
    samples: int = rec_field("samples", "samples taken in this life", "count", check=integer, default=0)
    transmissions: int = rec_field(
        "transmissions", "packets published in this life", "packets", check=integer, default=0
    )
    clipped_setpoints: int = rec_field(
        "clipped_setpoints", "setpoints cut to the limits", "count", check=integer, default=0
    )
    rejected: int = rec_field("rejected", "packets its filter rejected", "packets", check=integer, default=0)
    vehicle_clock_ratio_min: float | None = rec_field(
        "vehicle_clock_ratio_min",
        "the lowest d(vehicle time) / d(mission time) over a full window (null: none)",
        "-",
        check=optional(real),
        default=None,
    )
    vehicle_clock_resets: int = rec_field(
        "vehicle_clock_resets", "resets of the vehicle's clock seen", "count", check=integer, default=0
    )
    peer: dict[str, int] = rec_field(
        "peer",
        "the PeerLink's counters (sent, received, accepted, duplicate, rejected_<reason>,"
        " mission_<outcome>, ...)",
        "count",
        check=counters,
        default_factory=dict,
    )


AgentRecord = TickRecord | SampleRecord | TxRecord | RxRecord | PreRecord | InfoRecord | EndRecord
#: The record classes by their kind ``k``, in the order the reference lists them.
RECORD_KINDS: dict[str, type] = {
    cls.KIND: cls for cls in (TickRecord, SampleRecord, TxRecord, RxRecord, PreRecord, InfoRecord, EndRecord)
}
_INFO_KEYS = frozenset(("k", "t", "msg"))


def record_from_json(obj: dict) -> AgentRecord:
    """The record of one JSON object of an agent log (:class:`BadRecord` if it is not a valid one)."""
    kind = obj.get("k")
    cls = RECORD_KINDS.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise BadRecord(f"unknown kind {kind!r}")
    rec = from_json(cls, obj)
    if cls is InfoRecord:
        rec = InfoRecord(t=rec.t, msg=rec.msg, extra={k: v for k, v in obj.items() if k not in _INFO_KEYS})
    return rec


def record_to_json(rec: AgentRecord) -> dict:
    """The JSON object written for a record: its fields, then ``k``."""
    obj = to_json(rec)
    if isinstance(rec, InfoRecord):
        obj.update({k: v for k, v in rec.extra.items() if k not in _INFO_KEYS})
    obj["k"] = rec.KIND
    return obj


# -- writing -----------------------------------------------------------------------------------------------


#: Mission s between two ticks of the log's stream (the view's frames are 0.1 s apart): a fifth of the
#: ticks at 50 Hz, so a fleet followed from afar costs its links 4-5 KB/s per vehicle and mission s.
STREAM_TICK_S = 0.1


def _slot(t: float) -> int:
    return math.floor(t / STREAM_TICK_S + 1e-9)


class AgentLog:
    """Writes an agent's log (appends: a rejoined life continues the same file)."""

    def __init__(self, path: str | Path, flush_s: float = 0.1) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f: IO[str] | None = self.path.open("a", encoding="utf-8", buffering=1 << 16)
        self.flush_s = flush_s
        self._last_flush = time.monotonic()
        self._batcher: LogBatcher | None = None
        self._send: Callable[[bytes], None] | None = None
        self._held_tick: tuple[float, str] | None = None  # the latest tick, streamed once its slot ends

    def stream_to(self, send: Callable[[bytes], None] | None) -> None:
        """Also hand the lines from now on, in batches (:class:`network.log_stream.LogBatcher`), to
        ``send`` (the agent's zenoh link): every record but the ticks, of which only the last before each
        multiple of ``STREAM_TICK_S`` mission s (each frame of the view has the tick just before it);
        ``None`` sends what is pending and stops."""
        if send is None:
            self._send_pending()
            self._batcher = self._send = None
            return
        self._batcher, self._send, self._held_tick = LogBatcher(), send, None

    def _stream(self, obj: dict, line: str, now: float) -> None:
        if obj.get("k") == "tick":
            held, self._held_tick = self._held_tick, (obj["t"], line)
            if held is None or _slot(obj["t"]) == _slot(held[0]):
                return
            line = held[1]  # the last tick of its slot
        elif obj.get("k") == "end":  # a life's last tick goes before its end
            self._release_held(now)
        self._add(line, now)

    def _add(self, line: str, now: float) -> None:
        if (batch := self._batcher.add(line, now)) is not None:
            self._send(batch)

    def _release_held(self, now: float) -> None:
        if self._held_tick is not None:
            self._add(self._held_tick[1], now)
            self._held_tick = None

    def _send_pending(self) -> None:
        if self._batcher is None or self._send is None:
            return
        self._release_held(time.monotonic())
        if batch := self._batcher.take():
            self._send(batch)

    def _line(self, obj: dict) -> None:
        if self._f is None:
            return
        line = json.dumps(obj, separators=(",", ":"), allow_nan=False, default=float)
        self._f.write(line + "\n")
        now = time.monotonic()
        if self._batcher is not None:
            self._stream(obj, line, now)
        if now - self._last_flush >= self.flush_s:
            self._f.flush()
            self._last_flush = now

    def write(self, record_kind: str, /, **fields: Any) -> None:
        """A record of kind ``record_kind`` with these JSON keys, as given and unchecked: for tests that
        build a log by hand (a log of an earlier format, a record with keys of their own).  The agent
        writes typed records (:meth:`record`)."""
        fields["k"] = record_kind
        self._line(fields)

    def record(self, rec: AgentRecord) -> None:
        """A typed record."""
        self._line(record_to_json(rec))

    def sample(self, s: Sample) -> None:
        self.record(SampleRecord(t_k=s.t_k, gamma=s.gamma, gamma_dot=s.gamma_dot, seq=s.seq))

    def tick(self, core: AgentCore, now: float, pos, out: TickOutput) -> None:
        """The records of one agent tick: its samples, transmissions and (from t = 0) its state."""
        for s in out.samples:
            self.sample(s)
        for p in out.sent:
            self.record(TxRecord(t=now, seq=p.sample.seq, dest=p.dest, resend=int(p.kind)))
        if now < 0.0:
            return
        c = core.coord
        self.record(
            TickRecord(
                t=now,
                gamma=c.gamma,
                gamma_dot=c.gamma_dot,
                gamma_ddot=c.gamma_ddot,
                alpha=c.alpha,
                pos=tuple(float(x) for x in pos),
                e_pf=tuple(out.path_error(pos).tolist()),
                acc=tuple(float(x) for x in out.setpoint.acc),
                lead=0.0 if core.lead is None else float(core.lead.lead_s),
                est={j: c.estimate_of(j, now) for j in core.scenario.schedule.in_neighbours(core.vid, now)},
            )
        )

    def flush(self) -> None:
        """The file, and the lines pending for the stream."""
        self._send_pending()
        if self._f is not None:
            self._f.flush()

    def close(self) -> None:
        self._send_pending()
        if self._f is not None:
            self._f.flush()
            self._f.close()
            self._f = None

    def __enter__(self) -> AgentLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- reading -----------------------------------------------------------------------------------------------


@dataclass
class AgentLogRecords:
    """The records of one agent log in file order, and what was skipped: ``bad_lines`` (not a JSON
    object: a truncated last line, garbage) and ``bad_records`` (an object that is not a valid record of
    a known kind)."""

    records: list[AgentRecord] = field(default_factory=list)
    bad_lines: int = 0
    bad_records: int = 0

    @property
    def skipped(self) -> int:
        return self.bad_lines + self.bad_records

    def of(self, cls: type) -> list:
        """The records of one kind, in file order."""
        return [r for r in self.records if type(r) is cls]

    @property
    def ticks(self) -> list[TickRecord]:
        return self.of(TickRecord)

    @property
    def samples(self) -> list[SampleRecord]:
        return self.of(SampleRecord)

    @property
    def tx(self) -> list[TxRecord]:
        return self.of(TxRecord)

    @property
    def rx(self) -> list[RxRecord]:
        return self.of(RxRecord)

    @property
    def pre(self) -> list[PreRecord]:
        return self.of(PreRecord)

    @property
    def info(self) -> list[InfoRecord]:
        return self.of(InfoRecord)

    @property
    def ends(self) -> list[EndRecord]:
        """The ``end`` record of each life that closed its log."""
        return self.of(EndRecord)

    def messages(self, msg: str) -> list[InfoRecord]:
        """The ``info`` records with this ``msg``."""
        return [r for r in self.info if r.msg == msg]

    def trace(self, vid: int) -> Trace:
        """The trace of vehicle ``vid`` (ticks at t >= 0, every sample, the ``pre`` track, the number of
        ``tx``; ``rejected`` and ``clipped_setpoints`` from the last ``end``; ``vehicle_clock_ratio_min``
        the lowest over the ``end`` records that have one, None if none has)."""
        tr = Trace(vid)
        for r in self.records:
            if isinstance(r, TickRecord):
                if r.t >= 0.0:
                    tr.add(r.t, r.gamma, r.gamma_dot, r.pos, r.e_pf, r.acc or (0.0, 0.0, 0.0))
            elif isinstance(r, SampleRecord):
                tr.sample_times.append(r.t_k)
            elif isinstance(r, PreRecord):
                tr.prestart.append((r.wall, r.pos, r.flying))
            elif isinstance(r, TxRecord):
                tr.transmissions += 1
            elif isinstance(r, EndRecord):
                tr.rejected = r.rejected
                tr.clipped_setpoints = r.clipped_setpoints
                ratio, low = r.vehicle_clock_ratio_min, tr.vehicle_clock_ratio_min
                if ratio is not None and (low is None or ratio < low):
                    tr.vehicle_clock_ratio_min = ratio
        return tr


def read_agent_log(path: str | Path) -> AgentLogRecords:
    """Every record of an agent log (see the module docstring); OSError if the file cannot be read."""
    lines = read_json_lines(path)
    out = AgentLogRecords(bad_lines=lines.bad_lines)
    for obj in lines.objects:
        try:
            out.records.append(record_from_json(obj))
        except BadRecord:
            out.bad_records += 1
    return out


def read_trace(path: str | Path, vid: int) -> Trace:
    """The :class:`Trace` of an agent log (:meth:`AgentLogRecords.trace`)."""
    return read_agent_log(path).trace(vid)


def read_last_tick(path: str | Path, tail_bytes: int = 4096) -> TickRecord | None:
    """The latest valid ``tick`` record in the last ``tail_bytes`` of a log being written (None when
    there is none or the file cannot be read): cheap enough to follow a flight once a second."""
    try:
        with Path(path).open("rb") as f:
            f.seek(0, os.SEEK_END)
            f.seek(max(0, f.tell() - tail_bytes))
            lines = f.read().splitlines()
    except OSError:
        return None
    for line in reversed(lines):
        if b'"k":"tick"' not in line:
            continue
        obj, _ = parse_line(line)
        if obj is None or obj.get("k") != TickRecord.KIND:
            continue
        try:
            return from_json(TickRecord, obj)
        except BadRecord:
            continue
    return None
