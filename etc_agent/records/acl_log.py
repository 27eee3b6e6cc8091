"""The messages a secure fleet's router refused, read back from its log (the gate's stderr).

A router with access control rules (:mod:`network.acl`) logs its decisions (zenoh's access-control module
at trace level), one line each, ANSI colours included::

    ... ThreadId(10) ...access_control: ACL (ingress): caching permissions for `etc/f/rx/2` ...
    ... ThreadId(10) ...access_control: 12ab... on Interface(lo)+CertCommonName(agent-3)+Transport(Tls)
        +12ab... is unauthorized to Put (ingress) on etc/f/rx/2
    ... access_control: Using cached result: 12ab... is unauthorized to Put (egress) on etc/f/rx/3

A *refusal* is a message the router dropped: an ``unauthorized`` line, unless it belongs to the block of
decisions the router works out in advance for a key a session declared (the lines after a "caching
permissions for `KEY`" header on the same thread, same flow and key, which name every kind of message
whether or not one was sent).  :func:`refusals` counts them by ``"<common name> <message> <flow> <key>"``,
e.g. ``"agent-3 put ingress etc/f/tx/2"``; a session known only by its zenoh id is named by it.
"""

from __future__ import annotations

import os
import re
from collections import Counter

_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_THREAD = re.compile(r"ThreadId\((\d+)\)")
_HEADER = re.compile(r"ACL \((ingress|egress)\): caching permissions for `([^`]+)`")
_FULL = re.compile(
    r"([0-9a-f]+) on (\S+) is (authorized|unauthorized) to (.+?) \((ingress|egress)\) on (\S+)"
)
_CACHED = re.compile(
    r"Using cached result: ([0-9a-f]+) is unauthorized to (.+?) \((ingress|egress)\) on (\S+)"
)
_CN = re.compile(r"CertCommonName\(([^)]*)\)")


def _message(text: str) -> str:
    """``Declare/Undeclare Subscriber`` -> ``declare_subscriber`` (zenoh's access-control names)."""
    return text.replace("Declare/Undeclare", "Declare").strip().lower().replace(" ", "_")


def parse_refusals(lines) -> Counter:
    """The refusals in the router's log ``lines`` (module docstring)."""
    names: dict[str, str] = {}  # zenoh id -> certificate common name
    caching: dict[str, tuple[str, str]] = {}  # thread -> (flow, key) of its latest caching header
    out: Counter = Counter()
    for raw in lines:
        line = _ANSI.sub("", raw)
        if "access_control" not in line:
            continue
        t = _THREAD.search(line)
        thread = t.group(1) if t else ""
        if h := _HEADER.search(line):
            caching[thread] = (h.group(1), h.group(2))
            continue
        if m := _FULL.search(line):
            zid, subject, verdict, message, flow, key = m.groups()
            cn = _CN.search(subject)
            if cn:
                names[zid] = cn.group(1)
            if caching.get(thread) == (flow, key):
                continue
            caching.pop(thread, None)
            if verdict == "unauthorized":
                out[f"{names.get(zid, zid)} {_message(message)} {flow} {key}"] += 1
        elif m := _CACHED.search(line):
            zid, message, flow, key = m.groups()
            out[f"{names.get(zid, zid)} {_message(message)} {flow} {key}"] += 1
    return out


def refusals(path: str | os.PathLike) -> dict[str, int]:
    """The refusals logged in the file ``path`` (empty when it does not exist)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            return dict(parse_refusals(f))
    except FileNotFoundError:
        return {}
