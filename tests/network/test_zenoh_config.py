"""Every zenoh session is built by network.zenoh_config: scouting off, explicit loopback endpoints.

Besides the configuration itself, the tests look at the sockets a real opened session owns (via /proc):
a router listens only on the loopback endpoint it was given, a client only connects to it, and neither
opens a UDP socket (multicast scouting would).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from network.zenoh_config import (
    EndpointError,
    ZenohSettings,
    build_config,
    config_dict,
    free_tcp_port,
    open_session,
)

SETTINGS = [
    ZenohSettings("router", listen=("tcp/127.0.0.1:7447",)),
    ZenohSettings("client", connect=("tcp/127.0.0.1:7447",)),
    ZenohSettings("peer", listen=("tcp/127.0.0.1:7448",), connect=("tcp/127.0.0.1:7447",)),
    ZenohSettings("peer", listen=("tcp/[::1]:7448",)),
]


@pytest.mark.parametrize("s", SETTINGS)
def test_config_scouting_off_and_explicit_endpoints(s):
    d = config_dict(s)
    assert d["mode"] == s.mode
    assert d["scouting"]["multicast"]["enabled"] is False
    assert d["scouting"]["gossip"]["enabled"] is False
    assert d["listen"]["endpoints"] == list(s.listen)
    assert d["connect"]["endpoints"] == list(s.connect)
    c = build_config(s)  # what zenoh itself parsed
    assert c.get_json("scouting/multicast/enabled") == "false"
    assert c.get_json("scouting/gossip/enabled") == "false"
    assert c.get_json("listen/endpoints") == str(list(s.listen)).replace("'", '"').replace(", ", ",")


@pytest.mark.parametrize(
    "s",
    [
        ZenohSettings("router", listen=("tcp/0.0.0.0:7447",)),
        ZenohSettings("router", listen=("tcp/[::]:7447",)),
        ZenohSettings("client", connect=("tcp/192.168.1.10:7447",)),
        ZenohSettings("client", connect=("tcp/localhost:7447",)),
        ZenohSettings("client", connect=("udp/224.0.0.224:7446",)),
        ZenohSettings("client", connect=("serial/dev/ttyS0",)),
        ZenohSettings("client"),  # a client with nowhere to connect
        ZenohSettings("peer"),  # a peer with no explicit endpoint would listen on every interface
        ZenohSettings("bogus", listen=("tcp/127.0.0.1:7447",)),  # type: ignore[arg-type]
    ],
)
def test_refused_endpoints(s):
    with pytest.raises(EndpointError):
        config_dict(s)


def test_non_loopback_only_when_explicitly_allowed():
    s = ZenohSettings("client", connect=("tcp/10.0.0.2:7447",), allow_non_loopback=True)
    assert config_dict(s)["connect"]["endpoints"] == ["tcp/10.0.0.2:7447"]
    with pytest.raises(EndpointError):
        config_dict(ZenohSettings("router", listen=("tcp/0.0.0.0:7447",), allow_non_loopback=True))


def own_sockets() -> list[tuple[str, str, str, str]]:
    """(table, local, remote, state) of every inet socket this process owns."""
    inodes = set()
    for fd in os.listdir("/proc/self/fd"):
        try:
            link = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    out = []
    for table in ("tcp", "tcp6", "udp", "udp6"):
        for line in Path(f"/proc/net/{table}").read_text().splitlines()[1:]:
            f = line.split()
            if f[9] in inodes:
                out.append((table, f[1], f[2], f[3]))
    return out


def test_real_sessions_use_only_the_loopback_endpoint():
    port = free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    before = set(own_sockets())
    loop = f"0100007F:{port:04X}"
    with (
        open_session(ZenohSettings("router", listen=(ep,))) as router,
        open_session(ZenohSettings("client", connect=(ep,))) as client,
    ):
        socks = set(own_sockets()) - before
        assert client.info.routers_zid() == [router.info.zid()]
    assert socks, "the sessions own sockets"
    assert not [s for s in socks if s[0].startswith("udp")], f"UDP sockets (scouting?): {socks}"
    listening = [s for s in socks if s[3] == "0A"]
    assert [s[1] for s in listening] == [loop]
    for table, local, remote, _ in socks:
        assert table == "tcp"
        assert local.startswith("0100007F:")
        assert remote in ("00000000:0000", loop) or remote.startswith("0100007F:")


@pytest.mark.timeout(60)
def test_a_client_is_back_within_a_second_of_its_router_restarting():
    """A supervised gate (the fleet's router) restarts in seconds; its clients retry every second at
    most (``RECONNECT``), not by zenoh's default backoff, which tries 1, 3 and 7 s after the loss: out
    3.5 s more after a 3.5 s restart."""
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    got: list[float] = []
    router = open_session(ZenohSettings("router", listen=(ep,)))
    try:
        with open_session(ZenohSettings("client", connect=(ep,))) as client:
            time.sleep(0.3)
            router.close()
            time.sleep(3.5)
            router = open_session(ZenohSettings("router", listen=(ep,)))
            back = time.monotonic()
            router.declare_subscriber("k", lambda s: got.append(time.monotonic() - back))
            while not got and time.monotonic() - back < 10.0:
                client.put("k", b"1")
                time.sleep(0.02)
    finally:
        router.close()
    assert got and got[0] < 1.2, got
