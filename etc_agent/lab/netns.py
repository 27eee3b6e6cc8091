"""A multi-host lab on one machine: Linux network namespaces joined by veth pairs and a bridge.

Layout (``tag`` makes the names unique per run, e.g. the test process's pid)::

    ns <tag>br   : bridge br0 (no address), lo up; one veth end ``v<k>`` per host, enslaved to br0
    ns <tag>h<k> : eth0 (the veth's other end) with 10.77.0.<k>/24, lo up

Every link is created *inside* a namespace (``ip -n BR link add vK type veth peer name eth0 netns HOST``),
so nothing, neither a link nor an address, ever appears in the machine's own (root) namespace, and the
10.77.0.0/24 addresses exist only inside the lab.  Processes run in a host with ``ip netns exec NS argv``
(which execs ``argv``: the pid returned is the program's).  :meth:`Lab.close` ends the processes it started
(by pid: SIGTERM to their process group, SIGKILL after a grace period) and deletes every namespace it
added, which destroys their veths; it runs even when creation failed half-way.

:func:`lab_unavailable` says why a lab cannot be built here (not root, no ``ip``, ``ip netns add`` refused),
for a clear ``pytest.skip``.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import tomli_w

from etc_agent.fleet.child import Child, start_child, stop_children
from etc_agent.fleet.deploy import load_deployment, to_agent_argv, to_gate_argv
from etc_agent.fleet.supervisor import summarize_run
from network.scenario import Scenario, load_scenario

SUBNET = "10.77.0"
PREFIX_LEN = 24


class LabError(RuntimeError):
    """A namespace command failed; the message has the command and its stderr."""


def _ip(*args: str) -> None:
    r = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=20)
    if r.returncode != 0:
        raise LabError(f"ip {' '.join(args)}: {r.stderr.strip() or f'exit {r.returncode}'}")


def lab_unavailable() -> str | None:
    """Why namespaces cannot be used here, or None when they can (tries to add and delete one)."""
    if os.geteuid() != 0:
        return "network namespaces need root (CI runs as root)"
    if shutil.which("ip") is None:
        return "no `ip` command (iproute2) on this machine"
    probe = f"etcprobe{os.getpid()}"
    try:
        _ip("netns", "add", probe)
    except (LabError, OSError, subprocess.TimeoutExpired) as exc:
        return f"`ip netns add` refused here: {exc}"
    with contextlib.suppress(LabError, OSError, subprocess.TimeoutExpired):
        _ip("netns", "del", probe)
    return None


@dataclass
class Host:
    ns: str
    addr: str


@dataclass
class Lab:
    """``with Lab(["ground", "v1", "v2"], tag=str(os.getpid())) as lab: lab.popen("v1", argv, log)``.

    Host k (1-based, in the order given) gets address ``10.77.0.k``."""

    names: list[str]
    tag: str = field(default_factory=lambda: str(os.getpid()))
    hosts: dict[str, Host] = field(default_factory=dict)
    procs: list[Child] = field(default_factory=list)
    _added: list[str] = field(default_factory=list)

    @property
    def bridge_ns(self) -> str:
        return f"etc{self.tag}br"

    def addr(self, name: str) -> str:
        return self.hosts[name].addr

    def __enter__(self) -> Lab:
        try:
            self._build()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _add_ns(self, ns: str) -> None:
        _ip("netns", "add", ns)
        self._added.append(ns)
        _ip("-n", ns, "link", "set", "lo", "up")

    def _build(self) -> None:
        br = self.bridge_ns
        self._add_ns(br)
        _ip("-n", br, "link", "add", "br0", "type", "bridge")
        _ip("-n", br, "link", "set", "br0", "up")
        for k, name in enumerate(self.names, start=1):
            ns, addr = f"etc{self.tag}h{k}", f"{SUBNET}.{k}"
            self._add_ns(ns)
            _ip("-n", br, "link", "add", f"v{k}", "type", "veth", "peer", "name", "eth0", "netns", ns)
            _ip("-n", br, "link", "set", f"v{k}", "master", "br0", "up")
            _ip("-n", ns, "addr", "add", f"{addr}/{PREFIX_LEN}", "dev", "eth0")
            _ip("-n", ns, "link", "set", "eth0", "up")
            self.hosts[name] = Host(ns, addr)

    def popen(self, name: str, argv: list[str], log: Path) -> Child:
        """Start ``argv`` in host ``name`` (:func:`etc_agent.fleet.child.start_child`: its own process
        group, stdout and stderr to ``log``)."""
        child = start_child(f"{name}:{log.stem}", ["ip", "netns", "exec", self.hosts[name].ns, *argv], log)
        self.procs.append(child)
        return child

    def python(self, name: str, module: str, args: list[str], log: Path) -> Child:
        """``python -u -m module args`` in host ``name`` (this interpreter, this working directory)."""
        return self.popen(name, [sys.executable, "-u", "-m", module, *args], log)

    def stop(self, child: Child, grace_s: float = 5.0) -> int:
        """End ``child`` by pid (SIGTERM to its process group, SIGKILL after ``grace_s``); its exit code."""
        stop_children([child], grace_s)
        return child.proc.returncode

    def close(self) -> None:
        stop_children(self.procs)
        for ns in reversed(self._added):
            with contextlib.suppress(LabError, OSError, subprocess.TimeoutExpired):
                _ip("netns", "del", ns)
        self._added.clear()


# -- a fleet across the lab's hosts -----------------------------------------------------------------
ZENOH_PORT = 7447
MAVLINK_PORT = 5760  # every vehicle host has its own port space: each SITL takes ArduPilot's first port


def _write_toml(path: Path, doc: dict) -> Path:
    path.write_text(tomli_w.dumps(doc), encoding="utf-8")
    return path


def write_deployments(out: Path, sc_path: Path, sc: Scenario, ground_addr: str, speedup: float) -> dict:
    """One deployment file per host (etc_agent/fleet/deploy.py): ``ground`` (gate + operator) and
    ``v<id>``."""
    ep = f"tcp/{ground_addr}:{ZENOH_PORT}"
    fleet = {"scenario": str(sc_path), "name": sc.fleet, "speedup": speedup}
    files = {
        "ground": _write_toml(
            out / "deploy_ground.toml",
            {
                "format": 1,
                "fleet": fleet,
                "zenoh": {"listen": [ep], "allow_non_loopback": True},
                "gate": {"log_dir": str(out / "gate"), "status": str(out / "gate" / "status.json")},
            },
        )
    }
    for vid in sc.ids:
        files[f"v{vid}"] = _write_toml(
            out / f"deploy_v{vid}.toml",
            {
                "format": 1,
                "fleet": fleet,
                "zenoh": {"connect": [ep], "allow_non_loopback": True},
                "agent": {"id": vid, "mavlink": f"tcp:127.0.0.1:{MAVLINK_PORT}", "log_dir": str(out)},
            },
        )
    return files


def fly_across(
    scenario: Path,
    out: Path,
    speedup: float = 2.0,
    ekf_delay: float = 2.0,
    operator_args: tuple[str, ...] = (),
) -> dict:
    """The mission of ``scenario`` with the gate and the operator on host ``ground`` and each vehicle
    (``sitl-vehicle`` + ``etc-agent``) on a host of its own, every process started from its host's
    deployment file (``operator_args``: more flags for ``etc-fleet start``); returns the run's summary
    (etc_agent.fleet.supervisor.summarize_run) with ``operator_exit``, ``exit_codes`` and ``failures``.
    The run folder ``out`` has the layout of an ``etc-fleet run``."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "logs").mkdir(exist_ok=True)
    sc_path = out / "scenario.toml"
    shutil.copyfile(scenario, sc_path)
    sc = load_scenario(sc_path)
    failures: list[str] = []
    codes: dict[str, int | None] = {}
    op_code = None
    with Lab(["ground", *[f"v{vid}" for vid in sc.ids]]) as lab:
        files = write_deployments(out, sc_path, sc, lab.addr("ground"), speedup)
        deps = {name: load_deployment(f) for name, f in files.items()}
        logs = out / "logs"
        gate = lab.python("ground", "network.gate.cli", to_gate_argv(deps["ground"]), logs / "gate.log")
        gate.wait_line("READY", 30.0)
        sitl = {}
        for vid in sc.ids:
            args = ["--scenario", str(sc_path), "--id", str(vid), "--port", str(MAVLINK_PORT)]
            args += ["--speedup", repr(speedup), "--ekf-delay", repr(ekf_delay)]
            args += ["--tlog", str(out / f"vehicle_{vid}.tlog")]
            log = logs / f"vehicle_{vid}.log"
            sitl[vid] = lab.python(f"v{vid}", "sitl_vehicle.process.cli", args, log)
        for p in sitl.values():
            p.wait_line("READY", 30.0)
        agents = {
            vid: lab.python(
                f"v{vid}", "etc_agent.agent.cli", to_agent_argv(deps[f"v{vid}"]), logs / f"agent_{vid}.log"
            )
            for vid in sc.ids
        }
        op_args = ["start", "--deploy", str(files["ground"]), "--ready-timeout", "150", "--wait"]
        op_args += operator_args
        op = lab.python("ground", "etc_agent.fleet.cli", op_args, logs / "operator.log")
        try:
            op_code = op.proc.wait(timeout=150 + (sc.t_f + 40.0) / speedup)
        except subprocess.TimeoutExpired:
            failures.append("the operator did not finish")
        deadline = time.monotonic() + 20.0
        for vid, p in agents.items():
            try:
                codes[f"agent_{vid}"] = p.proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                failures.append(f"agent {vid} still running after the mission")
        codes["gate"] = lab.stop(gate)
        codes.update({f"vehicle_{vid}": lab.stop(p) for vid, p in sitl.items()})
        codes["operator"] = op_code
    if op_code != 0:
        failures.append(f"operator exit {op_code}: {(logs / 'operator.log').read_text()[-800:]}")
    failures += [f"{name} exit {c}" for name, c in codes.items() if name.startswith("agent_") and c != 0]
    extra = {"mode": "namespaces", "speedup": speedup, "failures": failures, "exit_codes": codes}
    return summarize_run(out, sc, extra)
