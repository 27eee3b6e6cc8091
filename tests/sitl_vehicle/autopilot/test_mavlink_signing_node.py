"""A signing bundled vehicle (what ``etc-fleet run --secure`` starts) refuses an unsigned, a badly signed
and a replayed command, each counted by its reason, and obeys the same command signed with its key;
SETUP_SIGNING installs a key on a vehicle without one."""

from __future__ import annotations

import os
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from network.mavlink_signing import signing_timestamp
from sitl_vehicle.autopilot.mavlink_node import MavlinkNode
from tests.sitl_vehicle.autopilot.test_mavlink_node import Gcs

M = mavlink
KEY = bytes(range(32))
ARM = M.MAV_CMD_COMPONENT_ARM_DISARM
SET_INTERVAL = M.MAV_CMD_SET_MESSAGE_INTERVAL


def signing_gcs(key: bytes | None, vehicle_key: bytes | None = KEY) -> Gcs:
    g = Gcs()
    if vehicle_key is not None:  # the node as sitl-vehicle --signing-key-file builds it
        g.attach(MavlinkNode(g.node.stack, g.node.params, g.node.home, g.node.sysid, signing_key=vehicle_key))
    if key is not None:
        g.mav.signing.secret_key, g.mav.signing.sign_outgoing = key, True
        g.mav.signing.timestamp = signing_timestamp(time.time())
        g.rx.signing.secret_key = key
    return g


def interval(g: Gcs) -> bytes:
    """A signed-or-not SET_MESSAGE_INTERVAL as the GCS's codec packs it."""
    return g.mav.command_long_encode(3, 1, SET_INTERVAL, 0, 32, 20_000, 0, 0, 0, 0, 0).pack(g.mav)


def acks(g: Gcs) -> list:
    return [m for m in g.inbox() if m.get_type() == "COMMAND_ACK"]


def test_unsigned_badly_signed_and_replayed_commands_are_refused_and_counted():
    unsigned = signing_gcs(None)
    unsigned.feed(interval(unsigned))
    assert acks(unsigned) == []
    c = unsigned.node.counters
    assert c["signature_rejected_unsigned"] == 1 and c["rejected_commands"] == 1

    forged = signing_gcs(os.urandom(32))
    forged.feed(interval(forged))
    assert forged.node.counters["signature_rejected_bad_signature"] == 1
    assert "signature_rejected_unsigned" not in forged.node.counters

    g = signing_gcs(KEY)
    first = interval(g)
    g.feed(first)
    assert [a.result for a in acks(g)] == [M.MAV_RESULT_ACCEPTED]  # signed with its key: obeyed
    g.feed(first)  # the same bytes again
    assert acks(g) == [] and g.node.counters["signature_rejected_replayed"] == 1
    g.feed(interval(g))  # a new one with a fresh timestamp is obeyed again
    assert [a.result for a in acks(g)] == [M.MAV_RESULT_ACCEPTED]
    assert g.node.counters["rejected_commands"] == 1


def test_setup_signing_installs_the_key_and_only_signed_commands_count_from_then_on():
    g = signing_gcs(None, vehicle_key=None)
    g.send(g.mav.setup_signing_encode(3, 1, list(KEY), signing_timestamp(time.time())))
    assert g.node.counters["signing_key_installed"] == 1
    g.feed(interval(g))  # unsigned now: refused
    assert acks(g) == [] and g.node.counters["signature_rejected_unsigned"] == 1
    g.mav.signing.secret_key, g.mav.signing.sign_outgoing = KEY, True
    g.mav.signing.timestamp = signing_timestamp(time.time())
    g.feed(interval(g))
    assert [a.result for a in acks(g)] == [M.MAV_RESULT_ACCEPTED]
    other = os.urandom(32)  # an unsigned SETUP_SIGNING cannot replace the key
    g.mav.signing.sign_outgoing = False
    g.send(g.mav.setup_signing_encode(3, 1, list(other), signing_timestamp(time.time())))
    assert g.node.counters["signing_key_installed"] == 1 and g.node.signing_key == KEY
