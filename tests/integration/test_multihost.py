"""The paper's mission across hosts: network namespaces joined by a bridge (etc_agent/lab/netns.py), the
gate and the operator on the ground host, one vehicle (sitl-vehicle + etc-agent) per host, every process
started from its host's deployment file, zenoh over real veth hops to 10.77.0.1."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from etc_agent.lab.faults import SPEEDUP
from etc_agent.lab.netns import Lab, fly_across, lab_unavailable
from network.scenario import load_scenario
from tests.integration.fleet_checks import deliveries_on_inactive_edges, missing_samples
from tests.paths import PAPER

pytestmark = [pytest.mark.integration]

_WHY = lab_unavailable()
needs_netns = pytest.mark.skipif(_WHY is not None, reason=f"no network namespaces: {_WHY}")


def _root_links() -> str:
    return subprocess.run(["ip", "-o", "addr"], capture_output=True, text=True, check=True).stdout


SERVER = "import socket; s = socket.create_server(('10.77.0.1', 9)); c, _ = s.accept(); c.send(b'hi')"
CLIENT = """
import socket, time
for _ in range(100):
    try:
        s = socket.create_connection(('10.77.0.1', 9), timeout=2)
        break
    except OSError:
        time.sleep(0.05)
print(s.recv(2).decode())
"""


@needs_netns
def test_the_lab_joins_its_hosts_and_leaves_nothing_behind(tmp_path):
    before = _root_links()
    with Lab(["a", "b"], tag=f"{os.getpid()}t") as lab:
        assert "10.77.0." not in _root_links()  # nothing in the root namespace
        srv = lab.popen("a", [sys.executable, "-c", SERVER], tmp_path / "srv.log")
        cli = lab.popen("b", [sys.executable, "-c", CLIENT], tmp_path / "cli.log")
        assert cli.proc.wait(20) == 0 and srv.proc.wait(10) == 0, (tmp_path / "cli.log").read_text()
        assert (tmp_path / "cli.log").read_text().strip() == "hi"
        names = [lab.bridge_ns, *(h.ns for h in lab.hosts.values())]
    listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    assert not any(n in listed for n in names), listed
    assert _root_links() == before


@pytest.fixture(scope="module")
def multihost_run(tmp_path_factory):
    if _WHY is not None:
        pytest.skip(f"no network namespaces: {_WHY}")
    out = tmp_path_factory.mktemp("multihost") / "run"
    return out, fly_across(PAPER, out, speedup=SPEEDUP)


@needs_netns
@pytest.mark.timeout(300)
def test_the_paper_mission_flies_across_namespaces(multihost_run):
    out, s = multihost_run
    assert s["failures"] == [], s["failures"]
    assert all(a is not None for a in s["arrival_s"]), s["arrival_s"]
    assert s["arrival_spread_s"] < 0.1, s["arrival_spread_s"]
    assert abs(s["mean_arrival_minus_tf_s"]) < 0.1, s["mean_arrival_minus_tf_s"]
    assert s["deliveries"] > 0 and s["rejected_packets"] == 0
    ev = s["events"]
    assert sum(ev[2:]) / 3 > sum(ev[:2]) / 2, ev
    op = (out / "logs" / "operator.log").read_text()
    assert "EPOCH " in op and "all 5 agents arrived" in op, op


@needs_netns
@pytest.mark.timeout(300)
def test_across_namespaces_the_gate_kept_the_digraph(multihost_run):
    out, _ = multihost_run
    sc = load_scenario(out / "scenario.toml")
    assert deliveries_on_inactive_edges(out, sc) == []
    assert missing_samples(out, sc) == []
    gate = json.loads((out / "gate" / "status.json").read_text())
    assert gate["counters"]["delivered"] > 0 and gate["stopped"] is True
    # samples crossed the namespaces on most of the digraph's edges (2<-1, 3<-2, 4<-3, 5<-4, 1<-5, 4<-2),
    # not on all in every run: vehicle 1 triggers 0-3 times in this mission (0 in two runs at speedup 4,
    # so nothing for 2<-1), and missing_samples above already holds every sample sent while its edge was
    # active to a delivery
    delivered = {e for e, c in gate["edges"].items() if c.get("delivered")}
    assert len(delivered) >= 4, gate["edges"]
