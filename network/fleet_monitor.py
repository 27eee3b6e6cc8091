"""The launcher's / operator's view of a fleet over zenoh: who is alive, who is ready, and the start.

* Liveliness: tokens ``etc/<fleet>/alive/<id>`` (history on, so tokens declared before the monitor
  are seen; a DELETE arrives within ms of a process dying).
* Status reports on ``etc/<fleet>/ready/<id>``, validated (:func:`network.mission.decode_status`, the id
  must match the key); on opening and in :meth:`FleetMonitor.wait_for` the monitor also queries
  ``ready/*`` for reports published before it started.  Bad ones are counted, never raised.
* :meth:`FleetMonitor.announce` publishes a mission announcement on ``etc/<fleet>/mission`` and from then
  on answers queries on that key with it (for processes that start or restart later).
"""

from __future__ import annotations

import sys
import threading
import time
import traceback
from collections import Counter
from collections.abc import Iterable
from types import TracebackType

import zenoh

from network.keys import FleetKeys, key_id
from network.mission import AgentStatus, MessageError, MissionAnnouncement, decode_status, encode_mission
from network.zenoh_config import ZenohSettings, open_session


class FleetMonitor:
    def __init__(self, fleet: str, settings: ZenohSettings) -> None:
        self.fleet = fleet
        self.settings = settings
        self.keys = FleetKeys(fleet)
        self.counts: Counter = Counter()
        self._cv = threading.Condition()
        self._alive: set[int] = set()
        self._status: dict[int, AgentStatus] = {}
        self._mission: bytes | None = None
        self._session: zenoh.Session | None = None
        self._entities: list = []  # declared subscribers, queryables, tokens: alive while referenced

    def __enter__(self) -> FleetMonitor:
        try:
            s = self._session = open_session(self.settings)
            self._entities.append(
                s.liveliness().declare_subscriber(self.keys.alive("*"), self._on_alive, history=True)
            )
            self._entities.append(s.declare_subscriber(self.keys.ready("*"), self._on_status))
            self._entities.append(s.declare_queryable(self.keys.mission, self._on_mission_query))
            self._query_status()
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._session is not None:
            self._session.close()
            self._session = None

    # -- queries ------------------------------------------------------------------------------------
    def alive(self) -> frozenset[int]:
        with self._cv:
            return frozenset(self._alive)

    def statuses(self) -> dict[int, AgentStatus]:
        with self._cv:
            return dict(self._status)

    def wait_for(self, ids: Iterable[int], state: str = "ready", timeout: float = 10.0) -> tuple[int, ...]:
        """Wait up to ``timeout`` wall seconds until every id is alive and reports ``state``; returns the
        ids still missing (empty when all are there)."""
        want = sorted(set(ids))
        deadline = time.monotonic() + timeout
        while True:
            with self._cv:
                missing = tuple(i for i in want if not self._has(i, state))
                left = deadline - time.monotonic()
                if not missing or left <= 0:
                    return missing
                self._cv.wait(min(left, 0.5))
                if all(self._has(i, state) for i in want):
                    continue
            self._query_status()

    def _has(self, i: int, state: str) -> bool:
        st = self._status.get(i)
        return i in self._alive and st is not None and st.state == state

    # -- announcing ---------------------------------------------------------------------------------
    def announce(self, m: MissionAnnouncement) -> None:
        """Publish ``m`` on the mission key and answer later queries with it."""
        if self._session is None:
            raise RuntimeError("FleetMonitor is not open")
        data = encode_mission(m)
        self._mission = data
        self._session.put(self.keys.mission, data)

    # -- callbacks ----------------------------------------------------------------------------------
    def _on_alive(self, sample: zenoh.Sample) -> None:
        try:
            vid = key_id(str(sample.key_expr), f"{self.keys.root}/alive")
            with self._cv:
                if vid is None:
                    self.counts["rejected_alive_key"] += 1
                elif sample.kind == zenoh.SampleKind.PUT:
                    self._alive.add(vid)
                else:
                    self._alive.discard(vid)
                    self.counts["alive_lost"] += 1
                self._cv.notify_all()
        except Exception:
            self._internal_error()

    def _on_status(self, sample: zenoh.Sample) -> None:
        try:
            if sample.kind == zenoh.SampleKind.PUT:
                self._take_status(str(sample.key_expr), sample.payload.to_bytes())
        except Exception:
            self._internal_error()

    def _on_status_reply(self, reply: zenoh.Reply) -> None:
        try:
            if reply.ok is not None:
                self._take_status(str(reply.ok.key_expr), reply.ok.payload.to_bytes())
        except Exception:
            self._internal_error()

    def _take_status(self, key: str, data: bytes) -> None:
        vid = key_id(key, f"{self.keys.root}/ready")
        with self._cv:
            try:
                if vid is None:
                    raise MessageError("key", f"key {key!r}")
                st = decode_status(data, fleet=self.fleet, key_id=vid)
            except MessageError as exc:
                self.counts["rejected"] += 1
                self.counts[f"rejected_{exc.reason}"] += 1
                return
            self._status[vid] = st
            self.counts["status"] += 1
            self._cv.notify_all()

    def _on_mission_query(self, query: zenoh.Query) -> None:
        try:
            if self._mission is not None:
                query.reply(self.keys.mission, self._mission)
        except Exception:
            self._internal_error()

    def _query_status(self) -> None:
        if self._session is not None:
            self._session.get(self.keys.ready("*"), self._on_status_reply, timeout=0.5)

    def _internal_error(self) -> None:
        self.counts["internal_error"] += 1
        traceback.print_exc(file=sys.stderr)
