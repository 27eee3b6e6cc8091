"""The launcher's / operator's view of a fleet over zenoh: who is alive, who is ready, and the start.

* Liveliness: tokens ``etc/<fleet>/alive/<id>`` (history on, so tokens declared before the monitor
  are seen; a DELETE arrives within ms of a process dying).
* Status reports on ``etc/<fleet>/ready/<id>``, validated (:func:`network.mission.decode_status`, the id
  must match the key); on opening and every 0.5 s in :meth:`FleetMonitor.wait_for` the monitor also
  queries ``ready/*`` for reports published before it started.  Bad ones are counted, never raised.
* :meth:`FleetMonitor.follow_logs`: the fleet's log batches (``etc/<fleet>/log/*``) to a callback.
* :meth:`FleetMonitor.announce` publishes a mission announcement on ``etc/<fleet>/mission`` and from then
  on answers queries on that key with it (for processes that start or restart later).

The session, the callbacks' error handling and the reading of status reports are
:class:`network.zenoh_node.ZenohNode`'s.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Iterable

import zenoh

from network.keys import key_id
from network.mission import AgentStatus, MissionAnnouncement, encode_mission
from network.zenoh_config import ZenohSettings
from network.zenoh_node import ZenohNode

#: Wall seconds between two status queries while :meth:`FleetMonitor.wait_for` waits.
QUERY_EVERY_S = 0.5


class FleetMonitor(ZenohNode):
    def __init__(self, fleet: str, settings: ZenohSettings) -> None:
        super().__init__(fleet, settings)
        self._alive: set[int] = set()
        self._mission: bytes | None = None

    def _declare(self, s: zenoh.Session) -> None:
        alive = s.liveliness().declare_subscriber(
            self.keys.alive("*"), self._guarded(self._on_alive), history=True
        )
        self._entities.append(alive)
        self._entities.append(s.declare_subscriber(self.keys.ready("*"), self._puts(self._take_status)))
        self._entities.append(
            s.declare_queryable(self.keys.mission, self._answers(self.keys.mission, self._announced))
        )
        self._query_status()

    def follow_logs(self, take: Callable[[str, bytes], None]) -> None:
        """From now on hand every log batch on ``etc/<fleet>/log/<name>`` (:mod:`network.log_stream`) to
        ``take(name, data)`` on zenoh's thread (``name``: what follows ``log/``; the caller validates)."""
        if self._session is None:
            raise RuntimeError("FleetMonitor is not open")
        prefix = self.keys.log("")
        self._entities.append(
            self._session.declare_subscriber(
                self.keys.log("*"), self._puts(lambda key, data: take(key[len(prefix) :], data))
            )
        )

    @property
    def counts(self) -> Counter:
        """status, rejected_status and rejected_status_<reason>, rejected_alive_key, alive_lost,
        internal_error."""
        with self._cv:
            return Counter(self.shell_counts)

    # -- queries ------------------------------------------------------------------------------------
    def alive(self) -> frozenset[int]:
        with self._cv:
            return frozenset(self._alive)

    def statuses(self) -> dict[int, AgentStatus]:
        with self._cv:
            return dict(self._statuses)

    def wait_for(self, ids: Iterable[int], state: str = "ready", timeout: float = 10.0) -> tuple[int, ...]:
        """Wait up to ``timeout`` wall seconds until every id is alive and reports ``state``; returns the
        ids still missing (empty when all are there)."""
        want = sorted(set(ids))
        deadline = time.monotonic() + timeout
        next_query = time.monotonic() + QUERY_EVERY_S
        while True:
            with self._cv:
                missing = tuple(i for i in want if not self._has(i, state))
                left = deadline - time.monotonic()
                if not missing or left <= 0:
                    return missing
                self._cv.wait(min(left, QUERY_EVERY_S))
                if all(self._has(i, state) for i in want) or time.monotonic() < next_query:
                    continue
            next_query = time.monotonic() + QUERY_EVERY_S  # replies notify: never a query per reply
            self._query_status()

    def _has(self, i: int, state: str) -> bool:
        st = self._statuses.get(i)
        return i in self._alive and st is not None and st.state == state

    # -- announcing ---------------------------------------------------------------------------------
    def announce(self, m: MissionAnnouncement) -> None:
        """Publish ``m`` on the mission key and answer later queries with it."""
        if self._session is None:
            raise RuntimeError("FleetMonitor is not open")
        data = encode_mission(m)
        self._mission = data
        self._session.put(self.keys.mission, data)

    def _announced(self) -> bytes | None:
        return self._mission

    # -- callbacks ----------------------------------------------------------------------------------
    def _on_alive(self, sample: zenoh.Sample) -> None:
        vid = key_id(str(sample.key_expr), f"{self.keys.root}/alive")
        with self._cv:
            if vid is None:
                self.shell_counts["rejected_alive_key"] += 1
            elif sample.kind == zenoh.SampleKind.PUT:
                self._alive.add(vid)
            else:
                self._alive.discard(vid)
                self.shell_counts["alive_lost"] += 1
            self._cv.notify_all()

    def _query_status(self) -> None:
        self._get(self.keys.ready("*"), self._take_status)
