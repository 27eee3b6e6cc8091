"""The topology gate process's shell: zenoh in and out, mission clock, scheduler, logs, status.

One zenoh session (normally mode ``router``, which agents join as clients) subscribes ``etc/<fleet>/tx/*``
and publishes each delivery of :class:`network.gate.rules.GateCore` on ``etc/<fleet>/rx/<i>``.

* Mission clock: from the announcement on ``etc/<fleet>/mission`` (subscribed, and queried every 0.5 s
  until one is known, so a gate started or restarted after the announcement still gets it; see
  :class:`network.mission.MissionLatch` for which announcement counts).  Before it, packets are
  *rejected* as ``no_mission`` (counted, logged): their arrival time, which the topology rules need, is
  undefined, and agents send nothing before the start anyway.
* Deliveries due at arrival (no latency model) are published from the subscriber callback itself (the
  low-latency path); later ones by a scheduler thread that sleeps on a condition variable until the next
  due instant.  Publishing happens under the core's lock, so a link's FIFO order is kept on the wire.
* Logs: every decision as a JSON line in ``<log>/gate_events.jsonl`` (flushed every ``flush_s``), mission
  messages too (``outcome`` ``mission_<outcome>``); counters in the status JSON (atomically replaced every
  ``status_s`` and at exit).  The same lines go out in batches on ``etc/<fleet>/log/gate``
  (:mod:`network.log_stream`) for an operator who follows the fleet from another host.
* Strangers: anything on a tx key that is not ``tx/<id>`` is rejected as ``bad_key``; a packet whose sender
  is not the id of its key as ``sender_mismatch``; no callback lets an exception out (unexpected ones are
  counted ``internal_error`` and logged with their traceback).
* Authentication (optional): ``settings.auth`` makes the router admit only sessions with the fleet's
  credentials, and ``packet_key`` makes the gate accept only version 2 packets whose MAC verifies
  (:mod:`network.auth`, :mod:`network.packet`).
"""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path
from types import TracebackType

import zenoh

from network.clock import MissionClock
from network.gate.rules import Delivery, GateCore
from network.keys import GATE_LOG, key_id
from network.log_stream import batches_of
from network.mission import MissionLatch
from network.scenario import Scenario
from network.zenoh_config import ZenohSettings
from network.zenoh_node import ZenohNode

EVENTS_FILE = "gate_events.jsonl"


class Gate(ZenohNode):
    """The gate process as a context manager: ``with Gate(...) as g: ...`` runs it until the block ends."""

    def __init__(
        self,
        scenario: Scenario,
        settings: ZenohSettings,
        log_dir: Path | None = None,
        status_path: Path | None = None,
        flush_s: float = 0.1,
        status_s: float = 0.5,
        packet_key: bytes | None = None,
    ) -> None:
        super().__init__(scenario.fleet, settings)
        self.scenario = scenario
        self.core = GateCore(
            scenario.schedule, scenario.network, scenario.t_f, scenario.ids, packet_key=packet_key
        )
        self.latch = MissionLatch(scenario.fleet)
        self.log_dir = log_dir
        self.status_path = status_path
        self.flush_s = flush_s
        self.status_s = status_s
        self.clock: MissionClock | None = None
        self.shell_counts.update(publish_errors=0, internal_error=0)
        self._stop = threading.Event()
        self._mission_log: list[dict] = []
        self._pubs: dict[int, zenoh.Publisher] = {}
        self._threads: list[threading.Thread] = []
        self._events_file = None
        self._log: zenoh.Publisher | None = None
        self._tx_prefix = f"{self.keys.root}/tx"

    # -- lifecycle ----------------------------------------------------------------------------------
    def __enter__(self) -> Gate:
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            self._events_file = open(self.log_dir / EVENTS_FILE, "a", encoding="utf-8")  # noqa: SIM115
        return super().__enter__()

    def _declare(self, s: zenoh.Session) -> None:
        for i in self.scenario.ids:
            self._pubs[i] = self._sample_publisher(s, self.keys.rx(i))
        self._log = self._log_publisher(s, self.keys.log(GATE_LOG))
        self._entities.append(s.declare_subscriber(self.keys.mission, self._puts(self._take_mission)))
        self._entities.append(s.declare_subscriber(self.keys.tx("*"), self._guarded(self._on_tx)))
        for target in (self._scheduler, self._housekeeping):
            th = threading.Thread(target=target, name=f"gate-{target.__name__}", daemon=True)
            th.start()
            self._threads.append(th)

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._stop.set()
        with self._cv:
            self._cv.notify_all()
        for th in self._threads:
            th.join(timeout=2.0)
        try:
            try:
                self._flush(final=False, status=False)  # the last events' batch, while the session is open
            finally:
                self._close_session()
        finally:
            self._flush(final=True)
            if self._events_file is not None:
                self._events_file.close()

    def stop(self) -> None:
        self._stop.set()
        with self._cv:
            self._cv.notify_all()

    # -- zenoh callbacks ----------------------------------------------------------------------------
    def _on_tx(self, sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT:
            return
        data = sample.payload.to_bytes()
        sender = key_id(str(sample.key_expr), self._tx_prefix)
        with self._cv:
            if sender is None:
                self.core.reject(self._now_or_zero(), "bad_key")
            elif self.clock is None:
                self.core.reject(0.0, "no_mission", sender)
            else:
                t = self.clock.now()
                self.core.on_packet(sender, data, t)
                self._publish(self.core.due(t))
                if self.core.pending:
                    self._cv.notify()

    def _take_mission(self, key: str, data: bytes) -> None:
        self._offer_mission(data)

    def _offer_mission(self, data: bytes) -> None:
        with self._cv:
            outcome = self.latch.offer(data)
            if outcome == "start" and self.latch.current is not None:
                self.clock = self.latch.current.clock()
                self._cv.notify()
            rec = {"t": self._now_or_zero(), "outcome": f"mission_{outcome}", "wall": time.time()}
            if outcome in ("start", "abort"):
                m = self.latch.current if outcome == "start" else self.latch.aborted
                rec["mission"] = vars(m) if m is not None else None
            self._mission_log.append(rec)

    # -- threads ------------------------------------------------------------------------------------
    def _scheduler(self) -> None:
        """Publish deliveries when they fall due (mission time -> wall time via the mission clock)."""
        with self._cv:
            while not self._stop.is_set():
                nd = self.core.next_due()
                if self.clock is None or nd is None:
                    self._cv.wait(0.5)
                    continue
                delay = self.clock.wall_of(nd) - time.time()
                if delay > 0.0:
                    self._cv.wait(min(delay, 0.5))
                    continue
                try:
                    self._publish(self.core.due(self.clock.now()))
                except Exception:
                    self._internal_error()

    def _housekeeping(self) -> None:
        """Flush the event log every ``flush_s``, write the status every ``status_s``, ask for the
        mission announcement every 0.5 s until one is known."""
        next_status = next_query = 0.0
        while not self._stop.wait(self.flush_s):
            try:
                now = time.monotonic()
                self._flush(final=False, status=now >= next_status)
                if now >= next_status:
                    next_status = now + self.status_s
                if self.clock is None and now >= next_query:
                    next_query = now + 0.5
                    self._get(self.keys.mission, self._take_mission)
            except Exception:
                self._internal_error()

    # -- helpers ------------------------------------------------------------------------------------
    def _publish(self, deliveries: list[Delivery]) -> None:
        for d in deliveries:
            try:
                self._pubs[d.dest].put(d.data)
            except Exception:
                self.shell_counts["publish_errors"] += 1

    def _now_or_zero(self) -> float:
        return self.clock.now() if self.clock is not None else 0.0

    def status(self) -> dict:
        with self._cv:
            snap = self.core.snapshot()
            m = self.latch.current
            return {
                "fleet": self.scenario.fleet,
                "scenario": self.scenario.path,
                "endpoints": list(self.settings.listen) + list(self.settings.connect),
                "pid": os.getpid(),
                "wall": time.time(),
                "t_mission": self._now_or_zero() if m is not None else None,
                "mission": vars(m) if m is not None else None,
                "aborted": self.latch.aborted is not None,
                "mission_messages": dict(self.latch.counts),
                **snap,
                "shell": dict(self.shell_counts),
                "stopped": self._stop.is_set(),
            }

    def _flush(self, final: bool, status: bool = True) -> None:
        with self._cv:
            events = [e.as_dict() for e in self.core.take_events()]
            events += self._mission_log
            self._mission_log = []
        lines = [json.dumps(e) for e in events]
        if self._events_file is not None and lines:
            self._events_file.write("".join(line + "\n" for line in lines))
            self._events_file.flush()
        if self._session is not None:
            for batch in batches_of(lines):
                self._put_log(self._log, batch)
        if (status or final) and self.status_path is not None:
            tmp = self.status_path.with_suffix(self.status_path.suffix + ".tmp")
            tmp.write_text(json.dumps(self.status(), indent=1))
            os.replace(tmp, self.status_path)
