"""The launcher as a child process, and the faults done to it: shared by the fault tests
(tests/integration/test_faults.py) and the fault table (bench/fault_table.py).

The launcher runs in its own session and is killed at the end whatever happened; its children (each in
its own session) carry a parent-death signal, so they go with it.  Their pids are in the run folder's
``run.json``; faults are injected by pid, never by name."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from etc_agent.fleet.child import cpu_seconds, die_with_parent
from etc_agent.fleet.supervisor import last_tick
from etc_agent.lab.sitl import sitl_process
from etc_agent.lab.tcp_proxy import TcpProxy
from etc_agent.records.agent_log import TickRecord, read_agent_log

#: The speedup the process faults fly at: what a 2-core machine holds for five bundled vehicles, their
#: agents and the gate (each vehicle's clock keeps 0.99 of the mission's or better there).
SPEEDUP = 4.0


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


@contextlib.contextmanager
def launcher(out: Path, scenario: Path, *extra: str, speedup: float = SPEEDUP, figures: bool = False):
    """``etc-fleet run`` as a process in its own session, killed at the end whatever happens (its
    children follow by their parent-death signal); without the figures and recording unless
    ``figures``."""
    cmd = [sys.executable, "-m", "etc_agent.fleet.cli", "run", str(scenario), "--speedup", repr(speedup)]
    cmd += ["--out", str(out), *([] if figures else ["--no-figures"]), "--quiet", *extra]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        preexec_fn=die_with_parent,
        start_new_session=True,
    )
    try:
        yield proc
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        with contextlib.suppress(Exception):
            proc.communicate(timeout=10)


def fly(
    out: Path,
    scenario: Path,
    *extra: str,
    speedup: float = SPEEDUP,
    timeout_wall: float = 300.0,
    figures: bool = False,
) -> tuple[int, str, dict | None]:
    """``etc-fleet run`` to its end: (exit code, its output, the run's summary.json or None)."""
    with launcher(out, scenario, *extra, speedup=speedup, figures=figures) as proc:
        text, _ = proc.communicate(timeout=timeout_wall)
    summary = out / "summary.json"
    return (
        proc.returncode,
        text.decode(errors="replace"),
        json.loads(summary.read_text()) if summary.exists() else None,
    )


def wait_mission_t(out: Path, t: float, timeout_wall: float = 150.0, vid: int = 1) -> float:
    """Wait until agent ``vid`` logged a tick at mission time >= ``t``; that tick's time."""
    deadline = time.monotonic() + timeout_wall
    while time.monotonic() < deadline:
        r = last_tick(out / f"agent_{vid}.jsonl")
        if r is not None and r["t"] >= t:
            return r["t"]
        time.sleep(0.05)
    raise AssertionError(f"mission time {t} not reached in {timeout_wall} s")


def pids(out: Path) -> dict[str, int]:
    return json.loads((out / "run.json").read_text())["pids"]


def ticks(out: Path, vid: int) -> list[TickRecord]:
    """The tick records of agent ``vid``'s log, in file order."""
    return read_agent_log(out / f"agent_{vid}.jsonl").ticks


def fly_with_crashes(
    scenario: Path,
    out: Path,
    t_agent: float = 6.0,
    t_gate: float | None = 12.0,
    vehicles: tuple[str, ...] = (),
    speedup: float = 2.0,
    hang_s: float = 0.0,
) -> tuple[dict, int, str, float, float | None]:
    """``scenario`` (the paper's mission) at ``speedup`` (2) with supervision and a 0.5 s refresh: agent 3
    is killed at mission ``t_agent``, the gate (unless ``t_gate`` is None) at ``t_gate`` or, if later,
    once agent 3 has rejoined (a restarted agent that is still joining the router when the router dies
    fails again) (SIGKILL, no chance to clean up).  ``vehicles``: the launcher's vehicle flags (real
    autopilots: ``--vehicles arducopter --arducopter-bin PATH``).  Returns (summary, exit code, launcher
    output, the kill times).  Speedup 2, not :data:`SPEEDUP`: a restarted agent takes a few tenths of a
    wall second to connect from the launcher's warm spare (and seconds started cold, when the spare is
    not up yet), and its vehicle must still be at speed when it rejoins (GUID_TIMEOUT, 3 vehicle s, is
    0.75 wall s at speedup 4).  ``hang_s``: agent 3 hangs (SIGSTOP) that many wall seconds before it is
    killed, so that its vehicle's setpoint timeout passes (PX4's offboard-loss failsafe takes it out of
    OFFBOARD).  A restart that fails for good ends the run (the launcher's rule): then agent 3 never
    rejoins, and the summary says why."""
    extra = ("--restart-agents", "--refresh", "0.5", "--margin", "4", *vehicles)
    extra += ("--restart-gate",) if t_gate is not None else ()
    tg = None
    with launcher(out, scenario, *extra, speedup=speedup) as proc:
        ta = wait_mission_t(out, t_agent, timeout_wall=400.0)
        if hang_s > 0.0:
            os.kill(pids(out)["agent_3"], signal.SIGSTOP)
            time.sleep(hang_s)
        os.kill(pids(out)["agent_3"], signal.SIGKILL)
        deadline = time.monotonic() + 60.0
        while '"msg":"rejoined"' not in (out / "agent_3.jsonl").read_text(errors="replace"):
            if time.monotonic() > deadline or proc.poll() is not None:
                break
            time.sleep(0.05)
        if t_gate is not None:
            tg = wait_mission_t(out, t_gate)
            os.kill(pids(out)["gate"], signal.SIGKILL)
        text, _ = proc.communicate(timeout=300)
    summary = json.loads((out / "summary.json").read_text())
    return summary, proc.returncode, text.decode(errors="replace"), ta, tg


def fly_interrupted(scenario: Path, out: Path, t: float = 4.0) -> tuple[dict, int, str, float]:
    """``scenario`` at :data:`SPEEDUP`, the launcher sent SIGINT (Ctrl-C) at mission ``t``."""
    with launcher(out, scenario) as proc:
        t_int = wait_mission_t(out, t)
        os.kill(proc.pid, signal.SIGINT)
        text, _ = proc.communicate(timeout=60)
    summary = json.loads((out / "summary.json").read_text())
    return summary, proc.returncode, text.decode(errors="replace"), t_int


def line_scenario(path: Path, n: int, t_f: float = 10.0) -> Path:
    """A scenario of ``n`` vehicles flying parallel 7 m/s lines 10 m apart (two: one edge each way)."""
    import tomli_w

    doc = {
        "format": 1,
        "mission": {
            "name": path.stem,
            "fleet": path.stem.replace(".", "_"),
            "t_f": t_f,
            "origin": [47.397742, 8.545594, 488.0],
        },
        "topology": {"kind": "periodic", "slot_s": 0.03, "digraphs": [[[2, 1], [1, 2]] if n == 2 else []]},
        "vehicles": [
            {"id": i, "control_points": [[10.0 * i, 7.0 * t_f * k / 3, 20.0] for k in range(4)]}
            for i in range(1, n + 1)
        ],
    }
    path.write_text(tomli_w.dumps(doc))
    return path


def sitl(sc: Path, vid: int, tmp: Path, *extra: str):
    """A bundled SITL vehicle of scenario ``sc`` at :data:`SPEEDUP` (etc_agent/lab/sitl.py)."""

    return sitl_process(
        *("--scenario", str(sc), "--id", str(vid), "--speedup", repr(SPEEDUP), "--ekf-delay", "2"),
        *extra,
        tmp=tmp,
    )


@dataclass
class PeerNeverReady:
    code: int
    summary: dict
    wall_s: float
    out: Path


def fly_with_a_mute_peer(tmp: Path, ready_timeout: float = 60.0) -> PeerNeverReady:
    """Two vehicles; vehicle 2's URL is a socket that accepts and never speaks (a vehicle that does not
    boot): the launcher waits ``--ready-timeout`` mission s for it."""
    sc = line_scenario(tmp / "pair.toml", 2)
    mute = socket.socket()
    mute.bind(("127.0.0.1", 0))
    mute.listen(1)
    out = tmp / "run"
    try:
        with sitl(sc, 1, tmp) as v1:
            urls = f"tcp:127.0.0.1:{v1.port},tcp:127.0.0.1:{mute.getsockname()[1]}"
            t0 = time.monotonic()
            extra = ("--vehicles", "external", "--vehicle-urls", urls, "--ready-timeout", repr(ready_timeout))
            with launcher(out, sc, *extra) as proc:
                proc.communicate(timeout=120)
            wall = time.monotonic() - t0
    finally:
        mute.close()
    return PeerNeverReady(proc.returncode, json.loads((out / "summary.json").read_text()), wall, out)


@dataclass
class LinkCut:
    code: int
    text: str
    out: Path
    t_f: float
    t_cut: float  # mission time of the cut
    agent_cpu: float  # the agent's CPU share (of one core) while the link was down
    proxy_connections: int
    speeds_held: list[float]  # the vehicle's speed (its own tlog) over the last 2 mission s of the cut


def fly_with_a_cut_link(tmp: Path, cut_mission_s: float = 16.0) -> LinkCut:
    """One vehicle flown through a TCP proxy that is cut at mission t = 3 s for ``cut_mission_s`` mission s
    (GUID_TIMEOUT, 3 s, then, as ArduCopter SITL does, braking past the held point, the propagated
    reference, and flying back to it, at rest some 8-11 s later) and restored."""
    from pymavlink import mavutil

    sc = line_scenario(tmp / "solo.toml", 1, t_f=20.0)
    out = tmp / "run"
    tlog = tmp / "vehicle.tlog"
    with sitl(sc, 1, tmp, "--tlog", str(tlog)) as v1, TcpProxy(("127.0.0.1", v1.port)) as proxy:
        extra = ("--vehicles", "external", "--vehicle-urls", f"tcp:127.0.0.1:{proxy.port}")
        with launcher(out, sc, *extra) as proc:
            t_cut = wait_mission_t(out, 3.0)
            agent = pids(out)["agent_1"]
            cpu0 = cpu_seconds(agent)
            proxy.cut()
            cut_wall_s = cut_mission_s / SPEEDUP
            time.sleep(cut_wall_s)
            cpu = (cpu_seconds(agent) - cpu0) / cut_wall_s
            wall_restore = time.time()
            proxy.restore()
            text, _ = proc.communicate(timeout=120)
    log = mavutil.mavlink_connection(str(tlog))
    speeds = []
    while (m := log.recv_match(type="LOCAL_POSITION_NED")) is not None:
        if wall_restore - 2.0 / SPEEDUP < m._timestamp < wall_restore:  # the cut's last 2 mission s
            speeds.append(float(np.linalg.norm([m.vx, m.vy, m.vz])))
    return LinkCut(
        proc.returncode, text.decode(errors="replace"), out, 20.0, t_cut, cpu, proxy.connections, speeds
    )
