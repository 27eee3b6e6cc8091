"""MAVLink 2 signing, as the agent and the bundled vehicle both use it (keys: :mod:`network.auth`).

A signed message carries a 48-bit timestamp in 10 us units since 2015-01-01 00:00 UTC and a link id; a
receiver accepts it only when the signature verifies and the timestamp is newer than the last one
verified on its (link, system, component) stream (MAVLink 2 signing specification).
"""

from __future__ import annotations

from dataclasses import dataclass

SIGNING_EPOCH = 1420070400  # 2015-01-01 00:00 UTC, Unix seconds


def signing_timestamp(unix_s: float) -> int:
    """The signing timestamp of wall-clock instant ``unix_s``: 10 us units since :data:`SIGNING_EPOCH`."""
    return int((max(unix_s, SIGNING_EPOCH) - SIGNING_EPOCH) * 1e5)


#: A new stream's first timestamp may be at most this far (10 us units: one minute) behind the receiver's.
NEW_STREAM_SLACK = 6_000_000


@dataclass
class SignatureVerdict:
    """Why the signed message being decoded failed: ``replayed`` (its timestamp is not newer than its
    stream's last verified one, or, for a new stream, more than a minute old) or ``bad_signature``; None
    when it verified or carried no signature (then, if refused, it was ``unsigned``)."""

    failure: str | None = None

    def take(self) -> str:
        """The reason of the refusal being decided (``unsigned`` without a failed signature); clears it."""
        reason, self.failure = self.failure or "unsigned", None
        return reason


def _timestamp(msgbuf) -> int:
    return int.from_bytes(bytes(msgbuf[-12:-6]), "little")


def harden_mavlink_signing(mav) -> SignatureVerdict:
    """Make a pymavlink ``MAVLink`` codec with signing set up keep a stream's timestamp when a
    signature fails, and say why one failed (the returned :class:`SignatureVerdict`, read by the codec's
    ``allow_unsigned_callback``, which pymavlink calls right after a failed check).  pymavlink (2.4) records
    the timestamp of an incoming signed message *before* it checks the signature, so one forged message with
    a future timestamp makes every genuine message of that (link, system, component) stream look old and be
    rejected.  The MAVLink 2 rule (and the C library) records it only for a message whose signature
    verified."""
    check = mav.check_signature
    verdict = SignatureVerdict()

    def check_signature(msgbuf, src_system: int, src_component: int) -> bool:
        stream = (msgbuf[-13], src_system, src_component)
        before = mav.signing.stream_timestamps.get(stream)
        ok = check(msgbuf, src_system, src_component)
        if not ok:
            ts = _timestamp(msgbuf)
            old = ts <= before if before is not None else ts + NEW_STREAM_SLACK < mav.signing.timestamp
            verdict.failure = "replayed" if old else "bad_signature"
            if before is None:
                mav.signing.stream_timestamps.pop(stream, None)
            else:
                mav.signing.stream_timestamps[stream] = before
        return ok

    mav.check_signature = check_signature
    return verdict
