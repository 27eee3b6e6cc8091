"""The operator's copy of a fleet's logs: the batches the agents and the gate send on
``etc/<fleet>/log/*`` (:mod:`network.log_stream`) appended to a run folder laid out as ``etc-fleet run``
lays its own (``agent_<id>.jsonl``, ``gate/gate_events.jsonl``), so the live view, the recording, the
summary and ``etc-fleet report`` read a fleet flown on other hosts as they read a local run.

A batch on the key of a name that is neither a vehicle of the scenario nor ``gate`` is dropped and
counted ``rejected_name``; of a batch, lines that are not one JSON object each are dropped and counted
``bad_lines`` (:func:`network.log_stream.split_batch`); the rest is appended whole, a batch at a time,
so a file never holds half a line.  Counters: ``batches``, ``lines``, ``bad_lines``, ``rejected_name``,
``write_errors`` (a batch the folder could not take: a full disk).
"""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Iterable
from pathlib import Path
from typing import IO

from network.gate.process import EVENTS_FILE
from network.keys import GATE_LOG
from network.log_stream import split_batch


class LogMirror:
    """``take(name, data)`` from :meth:`network.fleet_monitor.FleetMonitor.follow_logs`; ``close()`` at
    the end (module docstring)."""

    def __init__(self, out: Path, ids: Iterable[int]) -> None:
        self.out = Path(out)
        self.paths = {str(i): self.out / f"agent_{i}.jsonl" for i in ids}
        self.paths[GATE_LOG] = self.out / "gate" / EVENTS_FILE
        self.counts: Counter = Counter(batches=0, lines=0, bad_lines=0, rejected_name=0, write_errors=0)
        self._files: dict[str, IO[bytes]] = {}
        self._lock = threading.Lock()
        self._closed = False
        self.epoch: float | None = None  # the announced start, once there is one

    def mark_start(self, epoch: float) -> None:
        """The mission was announced: its epoch goes in the folder (``epoch``), as the launcher's does."""
        (self.out / "epoch").write_text(repr(epoch))
        self.epoch = epoch

    def take(self, name: str, data: bytes) -> None:
        path = self.paths.get(name)
        with self._lock:
            if self._closed:
                return
            if path is None:
                self.counts["rejected_name"] += 1
                return
            lines, bad = split_batch(data)
            self.counts["batches"] += 1
            self.counts["bad_lines"] += bad
            if not lines:
                return
            try:
                f = self._files.get(name)
                if f is None:
                    path.parent.mkdir(parents=True, exist_ok=True)
                    f = self._files[name] = path.open("ab")
                f.write(b"".join(line + b"\n" for line in lines))
                f.flush()
            except OSError:
                self.counts["write_errors"] += 1
                return
            self.counts["lines"] += len(lines)

    def close(self) -> None:
        with self._lock:
            self._closed = True
            for f in self._files.values():
                f.close()
            self._files.clear()
