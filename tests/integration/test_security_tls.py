"""etc-gate with the fleet's certificates, as a real process: the router speaks mutual TLS only (no
certificate, or one from another CA, cannot connect; a plain tcp/ session finds nothing), and its access
control binds each certificate to its own keys: agent 3's certificate cannot put on tx/2 nor read rx/2,
while agent 2 gets its deliveries, and the router logs the refusals."""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import pytest
import zenoh

from etc_agent.agent.peer_link import PeerLink
from etc_agent.lab.sitl import gate_process
from etc_agent.records.acl_log import refusals
from network.fleet_monitor import FleetMonitor
from network.mission import MissionAnnouncement
from network.packet import Packet, Sample, SampleFilter, encode
from network.tls import GATE, MONITOR, TlsFiles, agent_name, issue_fleet_certificates, tls_argv
from network.zenoh_config import ZenohSettings, config_dict, free_tcp_port, open_session
from tests.integration.test_gate_process import SCENARIO

pytestmark = pytest.mark.integration


@pytest.fixture
def tls_gate(tmp_path: Path):
    port = free_tcp_port()
    scen = tmp_path / "gate_test.toml"
    scen.write_text(SCENARIO.format(port=port))
    certs = issue_fleet_certificates(tmp_path / "tls", (1, 2, 3))
    extra = ("--status", str(tmp_path / "status.json"), *tls_argv(certs[GATE]))
    with gate_process(scen, tmp_path, *extra, port=port, proto="tls") as (child, ep):
        yield child, ep, f"gatetest{port}", certs, tmp_path


def session(ep: str, files) -> ZenohSettings:
    return ZenohSettings("client", connect=(ep,), tls=None if files is None else files.zenoh())


def test_only_sessions_with_a_certificate_of_the_fleets_ca_connect(tls_gate, tmp_path):
    _, ep, _, certs, _ = tls_gate
    mine = certs[agent_name(3)]
    stranger = issue_fleet_certificates(tmp_path / "other_ca", (3,))[agent_name(3)]
    with pytest.raises(ValueError, match="certificates"):  # tls/ without certificates: refused at once
        ZenohSettings("client", connect=(ep,)).validated()
    # the builder's configuration of agent 3's session, without its certificate: TLS, but no client auth
    conf = config_dict(session(ep, mine))
    for k in ("connect_certificate", "connect_private_key"):
        del conf["transport"]["link"]["tls"][k]
    with pytest.raises(Exception, match="Unable to connect"):
        zenoh.open(zenoh.Config.from_json5(json.dumps(conf))).close()
    plain = ZenohSettings("client", connect=("tcp" + ep[3:],))  # the router listens on TLS only
    another_ca = TlsFiles(stranger.ca, mine.certificate, mine.private_key)  # does not trust the gate
    for bad in (plain, session(ep, stranger), session(ep, another_ca)):
        with pytest.raises(Exception, match="Unable to connect"):
            open_session(bad).close()
    with open_session(session(ep, mine)):
        pass


def test_agent_3s_certificate_can_neither_speak_for_2_nor_read_2s_deliveries(tls_gate):
    child, ep, fleet, certs, tmp = tls_gate

    def link(i: int) -> PeerLink:
        return PeerLink(fleet, i, session(ep, certs[agent_name(i)]), SampleFilter(t_f=10.0))

    stolen: list[str] = []
    with (
        FleetMonitor(fleet, session(ep, certs[MONITOR])) as mon,
        link(1) as a1,
        link(2) as a2,
        open_session(session(ep, certs[agent_name(3)])) as a3,
    ):
        a3.declare_subscriber(f"etc/{fleet}/rx/2", lambda s: stolen.append(str(s.key_expr)))
        a3.declare_subscriber(f"etc/{fleet}/rx/*", lambda s: stolen.append(str(s.key_expr)))
        time.sleep(0.3)
        m = MissionAnnouncement(fleet, time.time() - 3.2, 1.0, 10.0)  # t = 3.2 s: edge 2 <- 1 active
        mon.announce(m)
        assert a1.wait_mission(5.0) == m and a2.wait_mission(5.0) == m
        t = m.clock().now()
        for k in range(3):  # 3 pretends to be 2 (with 2's number on it) and to announce a mission
            a3.put(f"etc/{fleet}/tx/2", encode(Packet(Sample(2, 10 + k, t, t, 1.0), t)))
        a3.put(f"etc/{fleet}/mission", b"{}")
        a1.publish(Packet(Sample(1, 1, t, t, 1.0), t))
        deadline = time.monotonic() + 3.0
        got: list[Packet] = []
        while not got and time.monotonic() < deadline:
            got += a2.drain()
            time.sleep(0.02)
        time.sleep(0.3)
    assert [(p.sample.sender, p.sample.seq) for p in got] == [(1, 1)]  # 2 got its delivery
    assert stolen == []  # ... and 3 saw none of it
    child.proc.send_signal(signal.SIGTERM)
    assert child.proc.wait(timeout=10) == 0
    c = json.loads((tmp / "status.json").read_text())["counters"]
    assert c["delivered"] == 1 and c.get("rejected", 0) == 0  # the gate never saw 3's forgeries
    refused = refusals(tmp / "gate_process.log")
    assert refused[f"{agent_name(3)} put ingress etc/{fleet}/tx/2"] == 3
    assert refused[f"{agent_name(3)} put ingress etc/{fleet}/mission"] == 1
    assert refused[f"{agent_name(3)} declare_subscriber ingress etc/{fleet}/rx/2"] >= 1
    assert not any(k.startswith(("agent-1 ", "agent-2 ", "monitor ")) for k in refused), refused
