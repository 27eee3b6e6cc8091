"""The one place where zenoh sessions are configured.

Every zenoh session of etc-fleet (agents, gate, tools and tests) is opened through
:func:`open_session` / :func:`build_config`, which

* turns multicast scouting OFF (zenoh's default sends UDP multicast to 224.0.0.224 on every interface),
  and gossip scouting too,
* listens only on explicit endpoints (loopback by default; zenoh would otherwise listen on all
  interfaces), and connects only to explicit endpoints.

Endpoints on other hosts are allowed only when the caller passes them explicitly (multi-host runs in
network namespaces).

Authentication (optional, :class:`ZenohAuth`): zenoh's user/password scheme, ``transport/auth/usrpwd``.
A router given a ``dictionary_file`` (lines ``user:password``) accepts only sessions that prove one of its
entries (a challenge-response at link establishment); a client with a wrong or no password cannot open
its session (``zenoh.open`` raises "Unable to connect").  :func:`network.auth.FleetSecret` derives the
fleet's user and password from its key file.

TLS (optional, :class:`ZenohTls`): zenoh's own TLS transport (``transport/link/tls``) with mutual
authentication.  Every endpoint must then be ``tls/`` (a plain ``tcp/`` one is refused: the router
listens on TLS only, and ``transport/link/protocols`` allows TLS alone); each side trusts only
``root_ca`` and presents its ``certificate`` and ``private_key`` (a router as its listen certificate,
a client as its connect certificate).  A session without a certificate of that CA cannot open
("Unable to connect").  :mod:`network.tls` issues the fleet's certificates.

Access control (optional, routers only, with TLS): ``access_control`` is the section zenoh's router
applies to every session by its certificate's common name (:func:`network.acl.fleet_access_control`).
"""

from __future__ import annotations

import ipaddress
import json
import socket
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import zenoh

Mode = Literal["router", "peer", "client"]
LOOPBACK_HOST = "127.0.0.1"


class EndpointError(ValueError):
    """An endpoint string that etc-fleet refuses to use."""


def parse_endpoint(endpoint: str, *, allow_non_loopback: bool = False) -> tuple[str, str, int]:
    """Split ``tcp/127.0.0.1:7447`` into (proto, host, port); refuse wildcards and, unless
    ``allow_non_loopback``, any host outside 127.0.0.0/8 and ::1."""
    try:
        proto, rest = endpoint.split("/", 1)
        host, port_s = rest.rsplit(":", 1)
        port = int(port_s)
    except ValueError as exc:
        raise EndpointError(
            f"endpoint {endpoint!r}: expected PROTO/HOST:PORT, e.g. tcp/127.0.0.1:7447"
        ) from exc
    if proto not in ("tcp", "udp", "tls", "quic"):
        raise EndpointError(f"endpoint {endpoint!r}: protocol {proto!r} not one of tcp, udp, tls, quic")
    if not 0 <= port <= 65535:
        raise EndpointError(f"endpoint {endpoint!r}: port {port} outside 0..65535")
    bare = host.strip("[]")
    try:
        addr = ipaddress.ip_address(bare)
    except ValueError as exc:
        raise EndpointError(f"endpoint {endpoint!r}: host must be an IP address, got {host!r}") from exc
    if addr.is_unspecified:
        raise EndpointError(f"endpoint {endpoint!r}: wildcard address refused; name a loopback address")
    if not allow_non_loopback and not addr.is_loopback:
        raise EndpointError(
            f"endpoint {endpoint!r}: {bare} is not a loopback address (127.0.0.0/8, ::1); "
            "pass allow_non_loopback for a multi-host deployment"
        )
    return proto, bare, port


def free_tcp_port(host: str = LOOPBACK_HOST) -> int:
    """A TCP port the kernel says is free on ``host`` now (for allocating fleet endpoints)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class ZenohAuth:
    """zenoh usrpwd credentials; a router that checks others also needs ``dictionary_file``."""

    user: str
    password: str
    dictionary_file: str | None = None

    def validated(self, mode: str) -> ZenohAuth:
        if not self.user or not self.password:
            raise EndpointError("zenoh authentication needs a non-empty user and password")
        if ":" in self.user or "\n" in self.user + self.password:
            raise EndpointError("zenoh user must not contain ':' and neither may contain a newline")
        if mode == "router" and self.dictionary_file is None:
            raise EndpointError("a zenoh router with authentication needs a dictionary_file")
        return self

    def usrpwd(self) -> dict:
        d = {"user": self.user, "password": self.password}
        if self.dictionary_file is not None:
            d["dictionary_file"] = str(self.dictionary_file)
        return d


@dataclass(frozen=True)
class ZenohTls:
    """One session's TLS files: the CA it trusts, its certificate and its private key (PEM paths)."""

    root_ca: str
    certificate: str
    private_key: str

    def link(self, mode: str) -> dict:
        """The ``transport/link/tls`` section for a session of ``mode``."""
        side = "listen" if mode == "router" else "connect"
        d = {"root_ca_certificate": self.root_ca, "enable_mtls": True}
        d[f"{side}_certificate"], d[f"{side}_private_key"] = self.certificate, self.private_key
        if mode == "router":  # a router that also joins another one connects with the same identity
            d["connect_certificate"], d["connect_private_key"] = self.certificate, self.private_key
        return d


@dataclass(frozen=True)
class ZenohSettings:
    """What a session needs: its mode, its explicit endpoints and, optionally, credentials, TLS and (a
    router) access control rules."""

    mode: Mode = "client"
    listen: Sequence[str] = field(default_factory=tuple)
    connect: Sequence[str] = field(default_factory=tuple)
    allow_non_loopback: bool = False
    lease_ms: int = 3000
    auth: ZenohAuth | None = None
    tls: ZenohTls | None = None
    access_control: dict | None = None

    def validated(self) -> ZenohSettings:
        if self.mode not in ("router", "peer", "client"):
            raise EndpointError(f"zenoh mode {self.mode!r} not one of router, peer, client")
        for ep in (*self.listen, *self.connect):
            parse_endpoint(ep, allow_non_loopback=self.allow_non_loopback)
        if self.mode == "client" and not self.connect:
            raise EndpointError("a zenoh client needs at least one connect endpoint")
        if self.mode != "client" and not self.listen and not self.connect:
            raise EndpointError(f"a zenoh {self.mode} needs an explicit listen or connect endpoint")
        if self.auth is not None:
            self.auth.validated(self.mode)
        for ep in (*self.listen, *self.connect):
            if (self.tls is not None) != ep.startswith("tls/"):
                raise EndpointError(
                    f"endpoint {ep!r}: with TLS every endpoint is tls/ and without it none is"
                    if self.tls is not None
                    else f"endpoint {ep!r}: a tls/ endpoint needs the session's certificates (TLS files)"
                )
        if self.access_control is not None and (self.mode != "router" or self.tls is None):
            raise EndpointError("access control rules belong to a router with TLS (subjects by certificate)")
        return self


#: How a session retries an endpoint it lost or could not reach (ms; zenoh's default is 1 s doubling to
#: 4 s, tries 1, 3 and 7 s after the loss): a client whose router restarts (the gate's supervision) is
#: back within a second of the router, where the default left one out 3.5 s after a 3.5 s restart (a cold
#: gate on a loaded machine; at speedup 2 that is 7 mission s without the new gate taking the mission).
RECONNECT = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2.0}


def config_dict(settings: ZenohSettings) -> dict:
    """The zenoh JSON5 configuration (as a dict) for ``settings``: scouting off, explicit endpoints."""
    s = settings.validated()
    conf: dict = {
        "mode": s.mode,
        "scouting": {
            "multicast": {"enabled": False},
            "gossip": {"enabled": False},
        },
        # An empty list means "listen nowhere" for clients; routers and peers listen only where told.
        "listen": {"endpoints": list(s.listen)},
        "connect": {"endpoints": list(s.connect), "retry": RECONNECT},
        "transport": {"link": {"tx": {"lease": s.lease_ms}}},
    }
    if s.auth is not None:
        conf["transport"]["auth"] = {"usrpwd": s.auth.usrpwd()}
    if s.tls is not None:
        conf["transport"]["link"].update(protocols=["tls"], tls=s.tls.link(s.mode))
    if s.access_control is not None:
        conf["access_control"] = s.access_control
    return conf


def build_config(settings: ZenohSettings) -> zenoh.Config:
    """A ``zenoh.Config`` for ``settings`` (see :func:`config_dict`)."""
    return zenoh.Config.from_json5(json.dumps(config_dict(settings)))


def open_session(settings: ZenohSettings) -> zenoh.Session:
    """Open a zenoh session for ``settings``.  Use it as a context manager or close it in ``finally``:
    an unclosed session with a callback subscriber hangs the interpreter at exit."""
    return zenoh.open(build_config(settings))
