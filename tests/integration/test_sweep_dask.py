"""``etc-fleet sweep --scheduler``: a sweep's points on a Dask distributed cluster give the rows of the
local pool.  The test starts its own scheduler and two workers (no nanny, one thread each), every
listener bound to 127.0.0.1, and ends them by pid whatever happens."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import distributed
import psutil
import pytest
import tomli_w

from etc_agent.fleet import sweep as sw
from etc_agent.fleet.child import start_child, stop_children
from etc_agent.fleet.cli import main
from tests.etc_agent import conftest

pytestmark = pytest.mark.integration

C1 = "coordination.threshold.c1"
FAST = sw.Settings(vehicles="prescribed", margin_s=0.2)
LOOPBACK = ("--host", "127.0.0.1", "--no-dashboard", "--dashboard-address", "127.0.0.1:0")


def _wait_file(path: Path, children, timeout_wall: float = 30.0) -> dict:
    deadline = time.monotonic() + timeout_wall
    while time.monotonic() < deadline:
        for c in children:
            assert c.proc.poll() is None, f"{c.name} exited: {c.tail(10)}"
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError):
            time.sleep(0.05)
    raise AssertionError(f"no {path.name} within {timeout_wall:.0f} s")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """(scheduler address, [scheduler, worker, worker] children) of a loopback cluster."""
    tmp = tmp_path_factory.mktemp("dask")
    children = []
    try:
        sched_file = tmp / "scheduler.json"
        cmd = [sys.executable, "-m", "distributed.cli.dask_scheduler", *LOOPBACK, "--port", "0"]
        children.append(start_child("scheduler", [*cmd, "--scheduler-file", str(sched_file)], tmp / "s.log"))
        address = _wait_file(sched_file, children)["address"]
        for k in (1, 2):
            cmd = [sys.executable, "-m", "distributed.cli.dask_worker", address, *LOOPBACK]
            cmd += ["--nthreads", "1", "--no-nanny", "--local-directory", str(tmp / f"w{k}")]
            children.append(start_child(f"worker {k}", cmd, tmp / f"w{k}.log"))
        with distributed.Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address, children
    finally:  # the workers first: a worker that loses its scheduler waits for it to come back
        stop_children(children[1:])
        stop_children(children[:1])


def test_the_clusters_points_give_the_local_pools_rows(cluster, tmp_path):
    address, children = cluster
    scen = tmp_path / "lines.toml"
    scen.write_text(tomli_w.dumps(conftest.line_doc(3.0)), encoding="utf-8")
    axes, seeds = [sw.Axis(C1, (0.01, 0.03))], (1, 2)
    local = sw.run_sweep(scen, axes, ["etc"], seeds, FAST, tmp_path / "local", jobs=2, progress=False)
    argv = ["sweep", str(scen), "--set", f"{C1}=0.01,0.03", "--seeds", "2", "--vehicles", "prescribed"]
    argv += ["--margin", "0.2", "--scheduler", address, "--out", str(tmp_path / "dask"), "--quiet"]
    assert main(argv) == 0
    rows = json.loads((tmp_path / "dask" / "sweep.json").read_text())["rows"]
    assert len(rows) == 4 and rows == local.rows
    assert (tmp_path / "dask" / "sweep.csv").read_text() == (tmp_path / "local" / "sweep.csv").read_text()
    with distributed.Client(address, timeout="30s") as client:
        executed = client.run(lambda dask_worker: dask_worker.state.executed_count)
    assert len(executed) == 2 and sum(executed.values()) == 4 and min(executed.values()) >= 1, executed
    for c in children:  # every socket the cluster listens on is on loopback
        listening = [s for s in psutil.Process(c.pid).net_connections("inet") if s.status == "LISTEN"]
        assert listening and all(s.laddr.ip == "127.0.0.1" for s in listening), (c.name, listening)


def test_a_scheduler_that_does_not_answer_exits_2_and_writes_nothing(tmp_path, monkeypatch, capsys):
    from etc_agent.fleet import sweep_dask
    from network.zenoh_config import free_tcp_port

    monkeypatch.setattr(sweep_dask, "CONNECT_TIMEOUT_S", 1.0)
    scen = tmp_path / "lines.toml"
    scen.write_text(tomli_w.dumps(conftest.line_doc(3.0)), encoding="utf-8")
    out = tmp_path / "out"
    address = f"tcp://127.0.0.1:{free_tcp_port()}"
    assert main(["sweep", str(scen), "--scheduler", address, "--out", str(out), "--quiet"]) == 2
    assert f"--scheduler {address}: cannot reach the scheduler" in capsys.readouterr().err
    assert not out.exists()
