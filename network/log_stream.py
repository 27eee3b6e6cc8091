"""The fleet's logs on the wire: each agent's log lines and the gate's decisions, batched onto
``etc/<fleet>/log/<id>`` and ``etc/<fleet>/log/gate`` (:class:`network.keys.FleetKeys`), so an operator
whose fleet flies on other hosts can follow it (``etc-fleet start --wait --view``) and keep its logs.

The protocol (docs/reference/wire.md):

* A batch is UTF-8 JSON lines, each one record exactly as its writer puts it in its file (one object per
  line, ``\\n`` after each), at most :data:`MAX_BATCH_BYTES`.  A writer sends what it logged since its last
  batch with the first line logged :data:`BATCH_WALL_S` wall s or more after that batch's first, and the
  rest when it flushes.  Best effort: a batch lost on the way is a gap in the follower's copy, never a
  wrong line.
* A follower takes a batch only on the key of a fleet member (an id of the scenario, or ``gate``), and
  of it only the lines that are one JSON object; the rest is dropped and counted (:func:`split_batch`).

:class:`LogBatcher` is the writer's side, pure (the caller gives the wall time and sends the bytes).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

MAX_BATCH_BYTES = 256 * 1024
BATCH_WALL_S = 0.2  # wall s between two batches of one writer


@dataclass
class LogBatcher:
    """Lines in, batches out: :meth:`add` a line (no trailing newline) at wall time ``now``; it returns the
    batch to send when one is due (or full), else None; :meth:`take` returns what is left (None if
    nothing).  A line longer than a batch goes alone (a follower drops it as too long, and counts it)."""

    period_s: float = BATCH_WALL_S
    max_bytes: int = MAX_BATCH_BYTES
    _lines: list[bytes] = field(default_factory=list)
    _size: int = 0
    _since: float | None = None

    def add(self, line: str, now: float) -> bytes | None:
        data = line.encode("utf-8") + b"\n"
        out = self.take() if self._lines and self._size + len(data) > self.max_bytes else None
        self._lines.append(data)
        self._size += len(data)
        if self._since is None:
            self._since = now
        if out is None and now - self._since >= self.period_s:
            out = self.take()
        return out

    def take(self) -> bytes | None:
        if not self._lines:
            return None
        out = b"".join(self._lines)
        self._lines, self._size, self._since = [], 0, None
        return out


def batches_of(lines: list[str], max_bytes: int = MAX_BATCH_BYTES) -> list[bytes]:
    """``lines`` (no trailing newlines) as the fewest batches of at most ``max_bytes`` each, in order (a
    writer that sends all it has at once: the gate at each flush)."""
    b = LogBatcher(period_s=math.inf, max_bytes=max_bytes)
    out = [batch for line in lines if (batch := b.add(line, 0.0)) is not None]
    return out + ([last] if (last := b.take()) is not None else [])


def split_batch(data: bytes) -> tuple[list[bytes], int]:
    """The lines of a received batch that are one JSON object each (without their newline), and how many
    were not (bad UTF-8 or JSON, not an object, NaN, a batch over :data:`MAX_BATCH_BYTES`: all of it)."""
    if len(data) > MAX_BATCH_BYTES:
        return [], max(1, data.count(b"\n"))
    good, bad = [], 0
    for line in data.split(b"\n"):
        if not line.strip():
            continue
        try:
            obj = json.loads(line.decode("utf-8"), parse_constant=_refuse)
        except (UnicodeDecodeError, ValueError, RecursionError):
            bad += 1
            continue
        if isinstance(obj, dict):
            good.append(line)
        else:
            bad += 1
    return good, bad


def _refuse(name: str) -> float:
    raise ValueError(f"{name} is not allowed")
