"""The router's access control rules for a fleet: who may say and hear what, by certificate common name.

zenoh's ``access_control`` (in the router, the gate) with ``default_permission`` deny: a message a rule
below does not allow is dropped by the router, whoever sends it.  Subjects are the common names of the
fleet's certificates (:mod:`network.tls`), so the rules bind a process's identity, proven by mutual TLS,
to its keys (:mod:`network.keys`, ``K = etc/<fleet>``):

=============  ===========================================================================================
agent i        puts ``K/tx/i`` (its samples), ``K/ready/i`` (its status; it answers queries on it) and
               ``K/log/i`` (its log lines), declares the liveliness token ``K/alive/i``; hears ``K/rx/i``
               (its deliveries), the mission ``K/mission`` (subscribes, queries) and its peers' status
               ``K/ready/*`` (the take-off order of vehicles that share a home reads them)
gate           hears ``K/tx/*`` and the mission, puts ``K/rx/*`` and ``K/log/gate`` (the rules for a gate
               that joins a router as one of its sessions; the gate that *is* the router is not filtered
               by itself)
monitor        (the launcher, the operator) hears ``K/alive/*``, ``K/ready/*`` (subscribes, queries) and
               ``K/log/*`` (the fleet's log lines), puts the mission and answers queries on it
=============  ===========================================================================================

Every member is also told of the others' subscribers and queryables in ``K/**`` (declarations, on the way
out): a zenoh session sends a put or a query only where it knows someone listens.  An agent answers
status queries on ``K/ready/*`` (the monitor's and its peers') with its own report only.

So agent 3's certificate cannot put on ``K/tx/2`` (speak for vehicle 2), nor subscribe to or be sent
``K/rx/2`` (read what is delivered to 2), nor announce a mission.  "Hears" allows the declaration
(subscriber, query, liveliness subscriber) on the way in and the samples, replies and tokens on the way
out; "puts" the put (and the delete) on the way in.  The router logs
each refused message (``is unauthorized to``, its access-control module at trace level:
:data:`ACL_LOG_FILTER`).
"""

from __future__ import annotations

from collections.abc import Iterable

from network.keys import GATE_LOG, FleetKeys
from network.tls import GATE, MONITOR, agent_name

#: The zenoh log filter a router with these rules runs with: its access-control decisions (each refusal
#: "... is unauthorized to Put (ingress) on KEY") and zenoh's errors.
ACL_LOG_FILTER = "error,zenoh::net::routing::interceptor::access_control=trace"

_IN, _OUT = ["ingress"], ["egress"]
_DECLARATIONS = ["declare_subscriber", "declare_queryable", "declare_liveliness_subscriber"]


def _rule(rid: str, messages: list[str], flows: list[str], keys: Iterable[str]) -> dict:
    return {"id": rid, "messages": messages, "flows": flows, "permission": "allow", "key_exprs": list(keys)}


def _speaks(rid: str, keys: list[str]) -> list[dict]:
    """Put (and delete) on ``keys``."""
    return [_rule(f"{rid} put", ["put", "delete"], _IN, keys)]


def _hears(rid: str, keys: list[str]) -> list[dict]:
    """Subscribe to and query ``keys`` (ingress) and be sent their samples and replies (egress)."""
    return [
        _rule(f"{rid} subscribe", ["declare_subscriber", "query"], _IN, keys),
        _rule(f"{rid} receive", ["put", "delete", "reply"], _OUT, keys),
    ]


def _answers(rid: str, keys: list[str], asked: list[str]) -> list[dict]:
    """Declare a queryable on ``keys`` and reply on them; be sent the queries on ``asked``."""
    return [
        _rule(f"{rid} queryable", ["declare_queryable", "reply"], _IN, keys),
        _rule(f"{rid} queries", ["query"], _OUT, asked),
    ]


def fleet_access_control(fleet: str, ids: Iterable[int]) -> dict:
    """The ``access_control`` section of the gate's zenoh configuration for ``fleet`` and vehicles ``ids``
    (module docstring)."""
    k = FleetKeys(fleet)
    members: dict[str, list[dict]] = {}
    for i in ids:
        n = agent_name(i)
        members[n] = [
            *_speaks(n, [k.tx(i), k.ready(i), k.log(i)]),
            *_answers(n, [k.ready(i)], [k.ready("*")]),
            _rule(f"{n} alive", ["liveliness_token"], _IN, [k.alive(i)]),
            *_hears(n, [k.rx(i), k.mission, k.ready("*")]),
        ]
    members[GATE] = [*_hears(GATE, [k.tx("*"), k.mission]), *_speaks(GATE, [k.rx("*"), k.log(GATE_LOG)])]
    members[MONITOR] = [
        *_hears(MONITOR, [k.ready("*"), k.log("*")]),
        _rule(
            f"{MONITOR} liveliness",
            ["declare_liveliness_subscriber", "liveliness_query"],
            _IN,
            [k.alive("*")],
        ),
        _rule(f"{MONITOR} tokens", ["liveliness_token"], _OUT, [k.alive("*")]),
        *_speaks(MONITOR, [k.mission]),
        *_answers(MONITOR, [k.mission], [k.mission]),
    ]
    for n, rules in members.items():  # who listens where: a session sends only where someone listens
        rules.append(_rule(f"{n} declarations", _DECLARATIONS, _OUT, [f"{k.root}/**"]))
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": [r for rules in members.values() for r in rules],
        "subjects": [{"id": n, "cert_common_names": [n]} for n in members],
        "policies": [
            {"id": n, "rules": [r["id"] for r in rules], "subjects": [n]} for n, rules in members.items()
        ],
    }
