"""The fleet's certificates (network.tls), the router's access control rules (network.acl), their place
in the one config builder, and the refusals read back from a router's log (etc_agent.records.acl_log)."""

from __future__ import annotations

import stat

import pytest
import zenoh
from cryptography import x509

from etc_agent.records.acl_log import parse_refusals
from network.acl import fleet_access_control
from network.tls import GATE, MONITOR, TlsError, agent_name, common_name, issue_fleet_certificates, load_tls
from network.zenoh_config import EndpointError, ZenohSettings, build_config, config_dict


@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    d = tmp_path_factory.mktemp("tls")
    return d, issue_fleet_certificates(d, (1, 2, 3), ("127.0.0.1", "10.0.0.1"))


def test_one_ca_and_one_private_certificate_per_process(certs):
    d, files = certs
    assert set(files) == {GATE, MONITOR, "agent-1", "agent-2", "agent-3"}
    assert stat.S_IMODE(d.stat().st_mode) == 0o700
    for cn, f in files.items():
        assert stat.S_IMODE(f.private_key.stat().st_mode) == 0o600
        assert common_name(f.certificate) == cn
        assert load_tls(f.ca, f.certificate, f.private_key) == f
    assert not list(d.glob("ca*.key")), "the CA's private key must not be written"
    gate = x509.load_pem_x509_certificate(files[GATE].certificate.read_bytes())
    san = gate.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert [str(a) for a in san.get_values_for_type(x509.IPAddress)] == ["127.0.0.1", "10.0.0.1"]


def test_unusable_files_are_named(certs, tmp_path):
    _, files = certs
    other = issue_fleet_certificates(tmp_path / "other", (3,))
    a3, o3 = files[agent_name(3)], other[agent_name(3)]
    with pytest.raises(TlsError, match="was not issued by CA"):
        load_tls(a3.ca, o3.certificate, o3.private_key)
    with pytest.raises(TlsError, match="does not match"):
        load_tls(a3.ca, a3.certificate, files[agent_name(2)].private_key)
    with pytest.raises(TlsError, match="nowhere.pem"):
        load_tls(a3.ca, tmp_path / "nowhere.pem", a3.private_key)
    with pytest.raises(TlsError, match="not a PEM certificate"):
        load_tls(a3.private_key, a3.certificate, a3.private_key)


def test_the_builder_speaks_mutual_tls_only_and_puts_the_rules_in_the_router(certs):
    _, files = certs
    acl = fleet_access_control("f", (1, 2, 3))
    router = ZenohSettings(
        "router", listen=("tls/127.0.0.1:7447",), tls=files[GATE].zenoh(), access_control=acl
    )
    r = config_dict(router)
    tls = r["transport"]["link"]["tls"]
    assert r["transport"]["link"]["protocols"] == ["tls"] and tls["enable_mtls"] is True
    assert tls["listen_certificate"] == str(files[GATE].certificate)
    assert r["access_control"] == acl and r["scouting"]["multicast"]["enabled"] is False
    client = ZenohSettings("client", connect=("tls/127.0.0.1:7447",), tls=files["agent-1"].zenoh())
    c = config_dict(client)["transport"]["link"]["tls"]
    assert c["connect_private_key"] == str(files["agent-1"].private_key) and "listen_certificate" not in c
    for s in (router, client):  # zenoh itself takes both
        assert isinstance(build_config(s), zenoh.Config)
    agent1, monitor = files["agent-1"].zenoh(), files[MONITOR].zenoh()
    tls_ep, tcp_ep = ("tls/127.0.0.1:7447",), ("tcp/127.0.0.1:7447",)
    for bad, why in (
        (ZenohSettings("client", connect=tcp_ep, tls=agent1), "every"),
        (ZenohSettings("client", connect=tls_ep), "certificates"),
        (ZenohSettings("client", connect=tls_ep, tls=monitor, access_control=acl), "router"),
    ):
        with pytest.raises(EndpointError, match=why):
            bad.validated()


def allowed(acl: dict, cn: str, message: str, flow: str, key: str) -> bool:
    """Whether ``acl`` lets ``cn`` send (ingress) or be sent (egress) ``message`` on ``key`` (the rules'
    keys here are exact or end in one ``*`` chunk, or ``/**``)."""

    def includes(expr: str, k: str) -> bool:
        if expr.endswith("/**"):
            return k.startswith(expr[:-2])
        if expr.endswith("/*"):
            return k.startswith(expr[:-1]) and "/" not in k[len(expr) - 1 :]
        return expr == k

    rules = {r["id"]: r for r in acl["rules"]}
    mine = [rules[r] for p in acl["policies"] if cn in p["subjects"] for r in p["rules"]]
    return any(
        message in r["messages"] and flow in r["flows"] and any(includes(e, key) for e in r["key_exprs"])
        for r in mine
    )


def test_each_certificate_may_use_only_its_own_keys():
    acl = fleet_access_control("f", (1, 2, 3))
    assert acl["default_permission"] == "deny"
    assert allowed(acl, "agent-3", "put", "ingress", "etc/f/tx/3")
    assert not allowed(acl, "agent-3", "put", "ingress", "etc/f/tx/2")
    assert not allowed(acl, "agent-3", "put", "ingress", "etc/f/rx/2")  # nor straight to 2's deliveries
    assert allowed(acl, "agent-3", "declare_subscriber", "ingress", "etc/f/rx/3")
    assert allowed(acl, "agent-3", "put", "egress", "etc/f/rx/3")
    for m, k in (("declare_subscriber", "ingress"), ("put", "egress")):
        assert not allowed(acl, "agent-3", m, k, "etc/f/rx/2")
        assert not allowed(acl, "agent-3", m, k, "etc/f/rx/*")
    assert allowed(acl, "agent-3", "liveliness_token", "ingress", "etc/f/alive/3")
    assert not allowed(acl, "agent-3", "liveliness_token", "ingress", "etc/f/alive/2")
    assert not allowed(acl, "agent-3", "put", "ingress", "etc/f/mission")  # only the monitor announces
    assert allowed(acl, "monitor", "put", "ingress", "etc/f/mission")
    assert allowed(acl, "agent-3", "put", "egress", "etc/f/mission")
    assert allowed(acl, "gate", "declare_subscriber", "ingress", "etc/f/tx/*")
    assert allowed(acl, "gate", "put", "ingress", "etc/f/rx/2")
    assert not allowed(acl, "monitor", "put", "ingress", "etc/f/tx/1")
    assert not allowed(acl, "stranger", "put", "ingress", "etc/f/tx/1")
    assert allowed(acl, "agent-3", "put", "ingress", "etc/f/log/3")  # its log lines, not another's
    assert not allowed(acl, "agent-3", "put", "ingress", "etc/f/log/2")
    assert not allowed(acl, "agent-3", "put", "ingress", "etc/f/log/gate")
    assert allowed(acl, "gate", "put", "ingress", "etc/f/log/gate")
    assert not allowed(acl, "gate", "put", "ingress", "etc/f/log/1")
    assert allowed(acl, "monitor", "declare_subscriber", "ingress", "etc/f/log/*")
    assert allowed(acl, "monitor", "put", "egress", "etc/f/log/2")
    assert not allowed(acl, "agent-3", "put", "egress", "etc/f/log/2")  # nobody else reads the logs


LOG = """\
\x1b[2m2026\x1b[0m TRACE rx-1 ThreadId(10) zenoh::net::routing::interceptor::access_control: ACL (ingress): caching permissions for `etc/f/rx/2` ...
2026 TRACE rx-1 ThreadId(10) zenoh::net::routing::interceptor::access_control: ab12 on Interface(lo)+CertCommonName(agent-3)+Transport(Tls)+ab12 is unauthorized to Put (ingress) on etc/f/rx/2
2026 TRACE rx-1 ThreadId(10) zenoh::net::routing::interceptor::access_control: ab12 on Interface(lo)+CertCommonName(agent-3)+Transport(Tls)+ab12 is unauthorized to Declare/Undeclare Subscriber (ingress) on etc/f/rx/2
2026 TRACE rx-1 ThreadId(10) zenoh::net::routing::interceptor::access_control: ab12 on Interface(lo)+CertCommonName(agent-3)+Transport(Tls)+ab12 is unauthorized to Put (ingress) on etc/f/tx/2
2026 TRACE rx-1 ThreadId(10) zenoh::net::routing::interceptor::access_control: ab12 on Interface(lo)+CertCommonName(agent-3)+Transport(Tls)+ab12 is authorized to Put (ingress) on etc/f/tx/3
2026 TRACE rx-0 ThreadId(9) zenoh::net::routing::interceptor::access_control: Using cached result: ab12 is unauthorized to Put (ingress) on etc/f/rx/2
2026 TRACE rx-0 ThreadId(9) zenoh::net::routing::interceptor::access_control: Using cached result: ab12 is authorized to Put (ingress) on etc/f/tx/3
2026 INFO zenoh::net::runtime: something else
"""  # noqa: E501


def test_refusals_are_the_dropped_messages_not_the_precomputed_permissions():
    assert parse_refusals(LOG.splitlines()) == {
        "agent-3 put ingress etc/f/tx/2": 1,
        "agent-3 put ingress etc/f/rx/2": 1,  # the cached decision of a put that was sent
    }
