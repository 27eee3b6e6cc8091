"""The fleet flying vehicles it did not start (`--vehicles external`): here five bundled SITL vehicles with
the PX4 personality (its default flight model, PX4's position control), started by the test, so the
agents go through PX4's OFFBOARD conventions and fly a vehicle that tracks as PX4 does; the run
is watched with ``--view``, so the live view is tested in the process mode too (its recording holds
what the in-process view test checks)."""

from __future__ import annotations

import json
import sys

import pytest

from etc_agent.fleet.child import start_child, stop_children
from etc_agent.lab.faults import SPEEDUP, fly
from network.scenario import load_scenario
from tests.integration.fleet_checks import recording_problems
from tests.paths import PAPER

pytestmark = pytest.mark.integration


@pytest.fixture
def px4_vehicles(tmp_path):
    """Five bundled SITL vehicles with the PX4 personality, started as a user would (not by the fleet)."""
    children = []
    try:
        for v in load_scenario(PAPER).vehicles:
            cmd = [sys.executable, "-u", "-m", "sitl_vehicle.process.cli", "--scenario", str(PAPER)]
            cmd += [
                "--id",
                str(v.id),
                "--personality",
                "px4",
                "--port",
                "0",
                "--speedup",
                repr(SPEEDUP),
                "--ekf-delay",
                "2",
                "--udp",  # five at once: no ground-station link to 14550
                "none",
            ]
            children.append(start_child(f"vehicle_{v.id}", cmd, tmp_path / f"sitl_{v.id}.log"))
        yield [c.wait_line("READY", 30.0) for c in children]
    finally:
        stop_children(children, 10.0)


@pytest.mark.timeout(240)
def test_the_fleet_flies_external_px4_vehicles(px4_vehicles, tmp_path):
    out = tmp_path / "run"
    urls = ",".join(px4_vehicles)
    view = ("--view", "--view-linger", "0")  # the live view, in the process mode and on external vehicles
    code, text, s = fly(
        out, PAPER, "--vehicles", "external", "--vehicle-urls", urls, *view, timeout_wall=200, figures=True
    )
    assert code == 0, text[-4000:]
    assert s["failures"] == []
    assert all(a is not None for a in s["arrival_s"])
    # the PX4 personality flies PX4's position control, which trails its setpoints as PX4 SIH does:
    # spread 74-121 ms, mean arrival -12 to -123 ms over seven runs of this fleet at speedup 4, load 1-8
    # (PX4 SIH's own fleets: 54-109 ms, docs/results.md)
    assert s["arrival_spread_s"] < 0.15 and abs(s["mean_arrival_minus_tf_s"]) < 0.15
    info = json.loads((out / "run.json").read_text())
    assert [v["mavlink"] for v in info["vehicles"]] == px4_vehicles
    assert not any(name.startswith("vehicle_") for name in info["pids"]), "the fleet started vehicles itself"
    connected = (out / "agent_1.jsonl").read_text()
    assert "connected to px4" in connected
    served = info["view"]
    assert served["url"].startswith("http://127.0.0.1:"), served
    assert "view feed stopped" not in text, text[-2000:]
    assert recording_problems(out, tuple(range(1, 6))) == []
