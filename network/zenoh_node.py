"""The one shape of every zenoh shell of etc-fleet (the agent's peer link, the fleet monitor, the gate).

A :class:`ZenohNode` owns one session, opened through :func:`network.zenoh_config.open_session` (so
through the one config builder) when the ``with`` block is entered; the subclass declares its
publishers, subscribers, queryables and tokens in :meth:`ZenohNode._declare`.  If declaring fails the
session is closed before the error propagates, and leaving the block always closes it: an unclosed session
with a callback subscriber would keep the interpreter from exiting.

Callbacks run on zenoh's threads and must never raise into them: the wrappers :meth:`ZenohNode._puts`,
:meth:`ZenohNode._replies` and :meth:`ZenohNode._guarded` count an exception as ``internal_error`` in
:attr:`ZenohNode.shell_counts` and log it with its traceback (:mod:`network.diagnostics`).

Status reports (``etc/<fleet>/ready/<id>``) are taken the same way by every node that reads them
(:meth:`ZenohNode._take_status`): the id must match the key and the report must decode
(:func:`network.mission.decode_status`); a bad one is counted ``rejected_status`` and
``rejected_status_<reason>``, a good one kept as the latest of its sender.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter
from collections.abc import Callable
from types import TracebackType
from typing import Self

import zenoh

from network.keys import FleetKeys, key_id
from network.mission import AgentStatus, MessageError, decode_status
from network.zenoh_config import ZenohSettings, open_session

log = logging.getLogger(__name__)


class ZenohNode:
    """``with Node(...) as n: ...``: a zenoh session and what the subclass declares on it."""

    def __init__(self, fleet: str, settings: ZenohSettings) -> None:
        self.fleet = fleet
        self.settings = settings
        self.keys = FleetKeys(fleet)
        self.shell_counts: Counter = Counter()
        self._cv = threading.Condition()
        self._statuses: dict[int, AgentStatus] = {}
        self._session: zenoh.Session | None = None
        self._entities: list = []  # declared subscribers, queryables, tokens: alive while referenced

    # -- lifecycle ----------------------------------------------------------------------------------
    def _declare(self, session: zenoh.Session) -> None:
        """Declare the node's entities on ``session`` (keep them in ``self._entities``)."""
        raise NotImplementedError

    def __enter__(self) -> Self:
        try:
            self._session = open_session(self.settings)
            self._declare(self._session)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._close_session()

    def _close_session(self) -> None:
        if self._session is not None:
            try:
                self._session.close()
            finally:
                self._session = None
                self._entities.clear()

    @staticmethod
    def _sample_publisher(s: zenoh.Session, key: str) -> zenoh.Publisher:
        """The publisher samples travel on: express (no batching), real-time priority, blocking when
        congested (a sample is never dropped by the sender's session)."""
        return s.declare_publisher(
            key,
            express=True,
            priority=zenoh.Priority.REAL_TIME,
            congestion_control=zenoh.CongestionControl.BLOCK,
        )

    @staticmethod
    def _log_publisher(s: zenoh.Session, key: str) -> zenoh.Publisher:
        """The publisher log batches travel on (:mod:`network.log_stream`): low priority, dropped when
        congested (a slow follower never holds the mission back)."""
        return s.declare_publisher(
            key, priority=zenoh.Priority.DATA_LOW, congestion_control=zenoh.CongestionControl.DROP
        )

    def _put_log(self, pub: zenoh.Publisher | None, data: bytes) -> None:
        """Send one log batch: counted ``log_batches``, or ``log_errors`` when the session cannot (the
        writer's own file has every line)."""
        try:
            if pub is None:
                raise RuntimeError("not open")
            pub.put(data)
        except Exception:
            with self._cv:
                self.shell_counts["log_errors"] += 1
            return
        with self._cv:
            self.shell_counts["log_batches"] += 1

    def _get(self, key: str, take: Callable[[str, bytes], None]) -> None:
        """Query ``key`` (0.5 s timeout); each reply's payload goes to ``take(key, data)``."""
        if self._session is not None:
            self._session.get(key, self._replies(take), timeout=0.5)

    # -- callbacks ----------------------------------------------------------------------------------
    def _internal_error(self) -> None:
        with self._cv:
            self.shell_counts["internal_error"] += 1
        log.exception("error in a zenoh callback of %s (counted internal_error)", type(self).__name__)

    def _guarded(self, fn: Callable[..., None]) -> Callable[..., None]:
        """``fn`` as a zenoh callback: an exception is counted and printed, never raised."""

        def callback(*args) -> None:
            try:
                fn(*args)
            except Exception:
                self._internal_error()

        return callback

    def _puts(self, take: Callable[[str, bytes], None]) -> Callable[[zenoh.Sample], None]:
        """A subscriber callback that hands each PUT's key and payload to ``take`` (DELETEs ignored)."""

        def on_sample(sample: zenoh.Sample) -> None:
            if sample.kind == zenoh.SampleKind.PUT:
                take(str(sample.key_expr), sample.payload.to_bytes())

        return self._guarded(on_sample)

    def _replies(self, take: Callable[[str, bytes], None]) -> Callable[[zenoh.Reply], None]:
        """A query callback that hands each successful reply's key and payload to ``take``."""

        def on_reply(reply: zenoh.Reply) -> None:
            if reply.ok is not None:
                take(str(reply.ok.key_expr), reply.ok.payload.to_bytes())

        return self._guarded(on_reply)

    def _answers(self, key: str, payload: Callable[[], bytes | None]) -> Callable[[zenoh.Query], None]:
        """A queryable callback that answers with ``payload()`` on ``key`` (nothing while it is None)."""

        def on_query(query: zenoh.Query) -> None:
            data = payload()
            if data is not None:
                query.reply(key, data)

        return self._guarded(on_query)

    # -- status reports -----------------------------------------------------------------------------
    def _take_status(self, key: str, data: bytes) -> AgentStatus | None:
        """Validate a report on ``ready/<id>`` and keep it as its sender's latest (None if refused)."""
        vid = key_id(key, f"{self.keys.root}/ready")
        with self._cv:
            try:
                if vid is None:
                    raise MessageError("key", f"key {key!r}")
                st = decode_status(data, fleet=self.fleet, key_id=vid)
            except MessageError as exc:
                self.shell_counts["rejected_status"] += 1
                self.shell_counts[f"rejected_status_{exc.reason}"] += 1
                return None
            self._statuses[vid] = st
            self.shell_counts["status"] += 1
            self._cv.notify_all()
            return st
