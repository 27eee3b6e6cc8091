"""The agent's zenoh edge: samples out on ``tx/<id>``, validated samples in from ``rx/<id>``, liveliness,
the mission announcement and the agent's status report.  Shell only: no coordination logic here.

* Received packets are validated in the subscriber callback by the caller's
  :class:`network.packet.SampleFilter` (its ``receiver`` is set to this agent's id, so packets addressed to
  another agent or claiming to come from this one are rejected) against mission time ``now()``; new
  samples are queued for :meth:`PeerLink.drain`, duplicates (resends) and rejections are counted.  Whether
  the sender is an in-neighbour at the sample's time is for the caller to check against the schedule.
* ``packet_key`` (from the fleet key, :func:`network.auth.packet_key`): samples go out as authenticated
  version 2 packets and only those whose MAC verifies are accepted (the filter gets the key); give the
  session's credentials in ``settings.auth`` (:func:`network.auth.client_auth`).
* ``now``: a callable giving mission time; by default the clock of the mission announcement, and before
  one is known packets are rejected as ``no_mission``.
* Mission: the announcement on ``etc/<fleet>/mission`` is taken by a :class:`network.mission.MissionLatch`
  (first valid start wins); on opening, and every 0.5 s while :meth:`wait_mission` waits, the link also
  queries the key, so an agent (re)started after the announcement still gets it.
  :attr:`PeerLink.mission_received_at` is the wall time (``time.time()``) the start arrived as a live put
  (None when it came only as a reply to a query), for the clock offset against the announcement's
  ``sent``; a reply that beats the put of the same announcement leaves the timing to that put.
* Log: :meth:`put_log` sends a batch of the agent's log lines on ``etc/<fleet>/log/<id>`` (low priority,
  dropped when congested; :mod:`network.log_stream`), for an operator that follows the fleet from afar.
* Status: :meth:`report` publishes on ``etc/<fleet>/ready/<id>`` and a queryable on that key answers the
  latest report, so a monitor started later can ask for it.  The peers' reports (a subscriber on
  ``ready/*`` and a query on opening) are kept, latest per peer, in :meth:`peer_statuses` (the pre-start
  sequencing of vehicles that share a home reads them); an invalid one is counted ``rejected_status``
  (the session, the callbacks' error handling and the reading of reports are
  :class:`network.zenoh_node.ZenohNode`'s).
"""

from __future__ import annotations

import os
import time
from collections import Counter
from collections.abc import Callable

import zenoh

from network.mission import AgentStatus, MissionAnnouncement, MissionLatch, decode_mission, encode_status
from network.packet import Packet, SampleFilter, encode
from network.zenoh_config import ZenohSettings
from network.zenoh_node import ZenohNode


class PeerLink(ZenohNode):
    """``with PeerLink(fleet, my_id, settings, filter) as link: link.publish(p); link.drain()``."""

    def __init__(
        self,
        fleet: str,
        my_id: int,
        settings: ZenohSettings,
        filter: SampleFilter,
        now: Callable[[], float] | None = None,
        max_queue: int = 10_000,
        packet_key: bytes | None = None,
    ) -> None:
        super().__init__(fleet, settings)
        self.my_id = my_id
        self.filter = filter
        if filter.receiver is None:
            filter.receiver = my_id
        if packet_key is not None:
            filter.packet_key = packet_key
        self.packet_key = filter.packet_key
        self.latch = MissionLatch(fleet)
        self.max_queue = max_queue
        self._now = now
        self._queue: list[Packet] = []
        self._status: bytes | None = None
        self._tx: zenoh.Publisher | None = None
        self._ready: zenoh.Publisher | None = None
        self._log: zenoh.Publisher | None = None
        self.mission_received_at: float | None = None  # wall time the start announcement was taken

    # -- lifecycle ----------------------------------------------------------------------------------
    def _declare(self, s: zenoh.Session) -> None:
        self._tx = self._sample_publisher(s, self.keys.tx(self.my_id))
        self._ready = s.declare_publisher(self.keys.ready(self.my_id))
        self._log = self._log_publisher(s, self.keys.log(self.my_id))
        mine = self.keys.ready(self.my_id)
        self._entities += [
            s.declare_subscriber(self.keys.rx(self.my_id), self._puts(self._take_rx)),
            s.declare_subscriber(self.keys.mission, self._puts(self._take_live_mission)),
            s.declare_queryable(mine, self._answers(mine, lambda: self._status)),
            s.liveliness().declare_token(self.keys.alive(self.my_id)),
            s.declare_subscriber(self.keys.ready("*"), self._puts(self._take_status)),
        ]
        self._get(self.keys.ready("*"), self._take_status)
        self._query_mission()

    # -- samples ------------------------------------------------------------------------------------
    def publish(self, packet: Packet) -> None:
        """Send a sample (or a resend) on ``tx/<my_id>``."""
        if self._tx is None:
            raise RuntimeError("PeerLink is not open")
        self._tx.put(encode(packet, self.packet_key))
        with self._cv:
            self.shell_counts["sent"] += 1

    def put_log(self, batch: bytes) -> None:
        """A batch of the agent's log lines on ``log/<my_id>`` (:mod:`network.log_stream`); never raises."""
        self._put_log(self._log, batch)

    def drain(self) -> list[Packet]:
        """The new, valid samples received since the last call, in arrival order."""
        with self._cv:
            out, self._queue = self._queue, []
        return out

    @property
    def counts(self) -> Counter:
        """sent, received, accepted, duplicate, rejected and rejected_<reason>, queue_overflow,
        mission_<outcome>, status and rejected_status (the peers' reports), log_batches and log_errors,
        internal_error."""
        with self._cv:
            c = Counter(self.shell_counts)
            c.update(self.filter.counts)
            c.update({f"mission_{k}": v for k, v in self.latch.counts.items()})
        return c

    def _take_rx(self, key: str, data: bytes) -> None:
        with self._cv:
            self.shell_counts["received"] += 1
            now = self._mission_now()
            if now is None:
                self.filter.counts["rejected"] += 1
                self.filter.counts["rejected_no_mission"] += 1
                return
            p = self.filter.accept(data, None, now)
            if p is None:
                return
            if len(self._queue) >= self.max_queue:
                self.shell_counts["queue_overflow"] += 1
                return
            self._queue.append(p)

    def _mission_now(self) -> float | None:
        if self._now is not None:
            return self._now()
        m = self.latch.current
        return m.clock().now() if m is not None else None

    # -- mission ------------------------------------------------------------------------------------
    def mission(self) -> MissionAnnouncement | None:
        """The start announcement, once one has been received."""
        return self.latch.current

    def aborted(self) -> MissionAnnouncement | None:
        """The abort message, if the fleet was told to stop."""
        return self.latch.aborted

    def wait_mission(self, timeout: float) -> MissionAnnouncement | None:
        """Block up to ``timeout`` wall seconds for the start announcement (None if none came)."""
        deadline = time.monotonic() + timeout
        with self._cv:
            while self.latch.current is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cv.wait(min(left, 0.5))
                if self.latch.current is None:
                    self._cv.release()
                    try:
                        self._query_mission()
                    finally:
                        self._cv.acquire()
            return self.latch.current

    def _take_live_mission(self, key: str, data: bytes) -> None:
        self._offer_mission(data, live=True)

    def _take_mission_reply(self, key: str, data: bytes) -> None:
        self._offer_mission(data, live=False)

    def _offer_mission(self, data: bytes, live: bool) -> None:
        """A live put is timed for the clock offset; a reply to a query (the announcement kept by a
        monitor, possibly sent long ago) is not.  A query sent every 0.5 s while waiting may be answered
        just before the live put of the same announcement arrives: that put (the same start, the same
        ``sent``) is then the one timed."""
        received = time.time()
        with self._cv:
            outcome = self.latch.offer(data)
            timed = outcome == "start" or (outcome == "duplicate" and self._sent_as_taken(data))
            if live and self.mission_received_at is None and timed:
                self.mission_received_at = received
            self._cv.notify_all()

    def _sent_as_taken(self, data: bytes) -> bool:
        """Whether ``data`` (a valid start) carries the ``sent`` of the announcement taken."""
        return decode_mission(data, fleet=self.fleet).sent == self.latch.current.sent

    def wait_timed_start(self, timeout: float) -> float | None:
        """:attr:`mission_received_at`, waiting up to ``timeout`` wall s for the live put of a start
        taken from a reply (None if it does not come)."""
        deadline = time.monotonic() + timeout
        with self._cv:
            while self.mission_received_at is None and (left := deadline - time.monotonic()) > 0:
                self._cv.wait(left)
            return self.mission_received_at

    def _query_mission(self) -> None:
        self._get(self.keys.mission, self._take_mission_reply)

    # -- status -------------------------------------------------------------------------------------
    def report(
        self, state: str, position_enu: tuple[float, float, float] | None = None, detail: str = ""
    ) -> AgentStatus:
        """Publish this agent's status (``state`` one of network.mission.STATES) on ``ready/<my_id>``."""
        if self._ready is None:
            raise RuntimeError("PeerLink is not open")
        st = AgentStatus(self.fleet, self.my_id, state, position_enu, os.getpid(), detail)
        data = encode_status(st)
        self._status = data
        self._ready.put(data)
        return st

    def peer_statuses(self) -> dict[int, AgentStatus]:
        """The latest status report of each peer heard from (not this agent's own)."""
        with self._cv:
            return {i: st for i, st in self._statuses.items() if i != self.my_id}
