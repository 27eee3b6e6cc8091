"""``etc-fleet run --secure --fleet-key-file``: the paper's mission on mutual TLS with access control,
signed MAVLink and authenticated packets flies as it does without (events and arrivals within the
run-to-run scatter of the process fleet against the in-process one, as tests/integration/test_fleet.py
allows), leaves its credentials private, and each agent logs the clock offset of the announcement (its
``sent``)."""

from __future__ import annotations

import json
import stat

import pytest

from etc_agent.fleet.cli import main as fleet_main
from etc_agent.fleet.supervisor import FleetOptions, run_fleet
from etc_agent.lab.faults import gone
from etc_agent.records.agent_log import read_agent_log
from network.auth import write_key_file
from tests.paths import PAPER

pytestmark = pytest.mark.integration


@pytest.mark.timeout(240)
def test_the_paper_mission_flies_the_same_under_secure_and_keyed(tmp_path, monkeypatch):
    monkeypatch.setenv("TMPDIR", str(tmp_path))  # the gate's usrpwd dictionary goes here
    key = tmp_path / "fleet.key"
    write_key_file(key)
    out = tmp_path / "secure"
    quiet = {"figures": False, "progress": False}
    _, s = run_fleet(FleetOptions(PAPER, speedup=4.0, out=out, secure=True, fleet_key_file=key, **quiet))
    _, ref = run_fleet(FleetOptions(PAPER, inprocess=True, out=tmp_path / "ip", **quiet))
    assert s["failures"] == [], s["failures"]
    assert s["acl_refused"] == {} and s["rejected_packets"] == 0  # every process kept to its own keys
    assert sum(s["events"]) == pytest.approx(sum(ref["events"]), abs=12), (s["events"], ref["events"])
    for a, b in zip(s["arrival_s"], ref["arrival_s"], strict=True):
        assert a == pytest.approx(b, abs=0.08)
    info = json.loads((out / "run.json").read_text())
    assert info["secure"] and info["zenoh_endpoint"].startswith("tls/127.0.0.1:")
    assert info["mavlink_signing"] == [1, 2, 3, 4, 5]
    assert all(gone(pid) for pid in info["pids"].values())
    keys = [*(out / "tls").glob("*.key"), *(out / "mavlink").glob("*.key")]
    assert len(keys) == 7 + 5  # gate, monitor, five agents; five vehicles
    assert all(stat.S_IMODE(k.stat().st_mode) == 0o600 for k in keys)
    counters = json.loads((out / "gate" / "status.json").read_text())["counters"]
    assert counters["delivered"] > 0 and counters.get("rejected", 0) == 0  # every packet had the MAC
    for vid in range(1, 6):
        status = json.loads((out / f"vehicle_{vid}_status.json").read_text())["counters"]
        assert status.get("signature_rejected", 0) == 0 and status["rx"] > 1000  # its agent signed all
        log = read_agent_log(out / f"agent_{vid}.jsonl")
        offsets = [r.extra["offset_s"] for r in log.messages("clock offset")]
        assert len(offsets) == 1 and abs(offsets[0]) < 0.5  # one host: the offset is the delivery delay
        assert log.ends[-1].peer.get("rejected", 0) == 0
    assert not list(tmp_path.glob("etc-zenoh-auth-*")), "the gate's dictionary outlived it"


def test_a_missing_fleet_key_file_is_exit_2_before_anything_starts(tmp_path, capsys):
    assert fleet_main(["run", str(PAPER), "--fleet-key-file", str(tmp_path / "nowhere.key")]) == 2
    assert "nowhere.key" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())
