"""The fleet launcher: the gate, the vehicles and one agent per vehicle as real processes over
loopback (or the same cores in one process), and the run folder they leave.

Run folder::

    run.json            fleet, zenoh_endpoint, each vehicle's MAVLink URL and ground-station URLs (gcs), pids
                        (written once the fleet is up)
    scenario.toml       the scenario that ran (with the command line's overrides applied)
    agent_<id>.jsonl    each agent's log (etc_agent/records/agent_log.py)
    gate/               gate_events.jsonl and status.json
    vehicle_<id>.tlog   each bundled vehicle's MAVLink telemetry log (and vehicle_<id>_status.json)
    autopilot_<id>/     each real autopilot SITL's work folder (``vehicles`` arducopter / px4): its
                        autopilot.log (stdout and stderr), ArduCopter's eeprom.bin and dataflash logs/,
                        PX4's parameters, px4-rc/ (its px4-rc.params) and ULog log/
    epoch               the announced epoch, read by the bundled vehicles (scenario wind in mission time)
    logs/<process>.log  each process's stdout and stderr
    summary.json        the figures (etc_agent/records/summary.py), plus mode, comm, speedup, mission_wall_s,
    failures
    figures/*.png       the paper's figures (etc_agent/fleet/report.py)

Start-up overlaps on the machine's cores: the gate boots while the launcher loads the kernels, the
vehicles while the gate finishes, and each agent starts as soon as its vehicle listens (the later
vehicles still booting).  Every child is started in its own process group with a parent-death
signal, ended by pid with SIGTERM (then SIGKILL after a grace period) when the mission ends, when a
child crashes, or on Ctrl-C / SIGTERM (the summary then records ``interrupted``).

Vehicles (``vehicles``): ``bundled`` starts one ``sitl-vehicle`` per vehicle (at its ground point, as
below); ``external`` flies the URLs
given (``vehicle_urls``, else the scenario's ``mavlink``); ``arducopter`` / ``px4`` start one real
autopilot SITL instance per vehicle (:mod:`etc_agent.fleet.autopilot_sitl`: free instance numbers,
MAVLink system id = vehicle id, each booted at its own ground point,
:func:`etc_agent.safety.prestart.ground_points` in the ENU frame of the fleet's origin, ``origin`` or the
scenario's, so that they take off at once) and then fly them exactly as external vehicles.  They are
children like the others (a crash is a failure, they are stopped by pid);
run.json records each one's kind, instance, folder, URL and pid.

Supervision (``restart_agents`` / ``restart_gate``): an agent that dies during the mission is started
again with the same arguments plus ``--rejoin`` (it resumes from its vehicle's state and appends to the
same logs), by a warm spare booted during the run-up (:mod:`etc_agent.fleet.spare`: its vehicle must
not reach its guided-mode timeout first), cold when there is none; a gate that dies is started again
on the same endpoint (agents, being zenoh clients, reconnect; it takes the mission clock from the
launcher's FleetMonitor, which answers mission queries).
Each crash and restart is recorded in ``summary.json`` (``restarts``) and every pid of every life in
``run.json``.  A gate's counters of an earlier life are kept in ``gate/status_life<k>.json`` and added up.

Fleet key (``fleet_key_file``, :mod:`network.auth`): given to the gate and every agent as
``--fleet-key-file``, and the launcher's FleetMonitor session logs in with the same credentials.

Secure (``secure``): a fresh CA and one certificate per process (:func:`network.tls.issue_fleet_certificates`)
in ``tls/`` of the run folder and one MAVLink 2 signing key per bundled vehicle in ``mavlink/``
(``vehicle_<id>.key``; private keys mode 0600, folders 0700).  The gate listens on ``tls/127.0.0.1:PORT``
only, with mutual TLS and the fleet's access control (:mod:`network.acl`); every agent and the launcher's
FleetMonitor connect with their own certificate; each bundled vehicle takes only commands signed with its
key and its agent signs them (external and real-autopilot vehicles keep their own MAVLink setup).  The
summary counts the messages the router refused (``acl_refused``, from its log:
:mod:`etc_agent.records.acl_log`).
"""

from __future__ import annotations

import json
import logging
import os
import signal
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import tomli_w

from etc_agent.agent.cli import ARRIVAL_TIMEOUT_S
from etc_agent.agent.invocation import AgentInvocation
from etc_agent.coordination.agent_core import AgentCore
from etc_agent.fleet import autopilot_sitl
from etc_agent.fleet.child import Child, ChildError, start_child, stop_children
from etc_agent.fleet.inprocess import run_inprocess, sitl_vehicles
from etc_agent.fleet.spare import AGENT_MODULE, Spare
from etc_agent.fleet.warm import warm_kernels
from etc_agent.records.acl_log import refusals
from etc_agent.records.agent_log import AgentLog, read_agent_log, read_last_tick, record_to_json
from etc_agent.records.gate_log import read_gate_log, read_gate_status
from etc_agent.records.summary import summarize
from etc_agent.safety.prestart import ground_points
from network.auth import FleetSecret, client_auth, write_key_file
from network.fleet_monitor import FleetMonitor
from network.geo import enu_to_geodetic
from network.mission import MissionAnnouncement
from network.scenario import Scenario, parse_scenario
from network.tls import GATE, MONITOR, TlsFiles, agent_name, issue_fleet_certificates, tls_argv
from network.zenoh_config import ZenohSettings, free_tcp_port
from sitl_vehicle.autopilot.flight_models import flight_model

VEHICLES = ("bundled", "external", *autopilot_sitl.KINDS)
EPOCH_FILE = "epoch"  # the announced epoch, for the bundled SITL vehicles (sitl-vehicle --epoch-file)


log = logging.getLogger(__name__)
#: Wall s a restart waits for a warm spare still booting (its boot was under way; a cold start is slower).
SPARE_READY_WALL_S = 5.0


class FleetError(RuntimeError):
    """The fleet could not start or fly; the message names what failed."""


class Interrupted(Exception):
    """The launcher was told to stop (SIGTERM); Ctrl-C is KeyboardInterrupt."""


@dataclass
class FleetOptions:
    scenario: Path
    speedup: float = 1.0
    comm: str = "etc"
    out: Path | None = None
    inprocess: bool = False
    vehicle_urls: list[str] | None = None  # external vehicles (None: start the bundled SITL)
    origin: tuple[float, float, float] | None = None
    personality: str = "ardupilot"
    controller: str | None = None  # the bundled vehicles' flight model (sitl-vehicle --controller)
    margin: float = 2.0
    ekf_delay: float = 2.0
    ready_timeout: float = 600.0  # mission s for every agent to be ready (shared homes take off in turn)
    regulation: float | None = None
    threshold: float | None = None
    figures: bool = True
    progress: bool = True
    log_level: str = "info"  # the children's --log-level
    refresh: float = 0.0  # robust mode: resend the latest sample every refresh s (0 = the paper's rule)
    feedforward: str = "pace"  # what of gamma'' the acceleration setpoint feeds forward (setpoint_limits)
    restart_agents: bool = False
    restart_gate: bool = False
    max_restarts: int = 3  # per process
    fleet_key_file: Path | None = None  # the fleet key: gate, agents and the launcher's own session
    vehicles: str = "bundled"  # bundled | external | arducopter | px4 (vehicle_urls given: external)
    arducopter_bin: Path | None = None  # vehicles arducopter: the arducopter SITL binary
    arducopter_defaults: Path | None = None  # its parameter defaults (None: copter.parm beside the binary)
    px4_dir: Path | None = None  # vehicles px4: the folder holding bin/px4 and etc/
    secure: bool = False  # zenoh mutual TLS + access control, MAVLink signing on bundled vehicles
    run_info: dict = field(default_factory=dict)  # more keys for run.json (the live view's ``view``)

    def __post_init__(self) -> None:
        if self.secure and self.inprocess:
            raise ValueError("secure protects the processes' links; the in-process fleet has none")
        if self.vehicles not in VEHICLES:
            raise ValueError(f"vehicles {self.vehicles!r}: expected one of {', '.join(VEHICLES)}")
        if self.vehicles in autopilot_sitl.KINDS and (self.vehicle_urls is not None or self.inprocess):
            raise ValueError(
                f"vehicles {self.vehicles} starts its own autopilots: no vehicle_urls, no inprocess"
            )
        flight_model(self.controller, self.personality)  # a ValueError naming the mismatch


def scenario_with_overrides(path: Path, opts: FleetOptions) -> tuple[dict, Scenario]:
    """The scenario document with the command line's overrides, and its validated form."""
    import tomllib

    doc = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    co = doc.setdefault("coordination", {})
    if opts.regulation is not None:
        co["regulation_k"] = opts.regulation
    if opts.threshold is not None:
        co.setdefault("threshold", {})["c1"] = opts.threshold
    if opts.vehicle_urls is not None:
        for v, url in zip(doc.get("vehicles", []), opts.vehicle_urls, strict=False):
            v["mavlink"] = url
    return doc, parse_scenario(doc, str(path))


def default_out(sc: Scenario) -> Path:
    return Path("runs") / f"{sc.name}-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"


def holds_a_run(out: Path) -> bool:
    """Whether ``out`` already holds a run (an agent log or a summary): the agents append to their logs
    (a restarted agent's lives share one), so a second run there would be summed with the first."""
    return (out / "summary.json").exists() or any(out.glob("agent_*.jsonl"))


def new_run_folder(out: Path) -> Path:
    """``out`` created for a new run; a ValueError if it already holds one."""
    if holds_a_run(out):
        raise ValueError(f"{out} already holds a run: give another --out or remove it")
    out.mkdir(parents=True, exist_ok=True)
    return out


class Fleet:
    """One run of the multi-process fleet (``run()``); always stops its children."""

    def __init__(self, opts: FleetOptions) -> None:
        self.opts = opts
        doc, self.sc = scenario_with_overrides(opts.scenario, opts)
        self.out = new_run_folder(Path(opts.out or default_out(self.sc)))
        (self.out / "logs").mkdir(exist_ok=True)
        self.scenario_path = self.out / "scenario.toml"
        self.scenario_path.write_text(tomli_w.dumps(doc), encoding="utf-8")
        self.children: list[Child] = []
        self.failures: list[str] = []
        self.endpoint = ""
        self.urls: dict[int, str] = {}
        self.gcs: dict[int, list[str]] = {}  # each vehicle's ground-station links, where known
        self.autopilots: dict[int, autopilot_sitl.SitlProcess] = {}
        self.restarts: list[dict] = []
        self.mission: MissionAnnouncement | None = None
        self.secret = FleetSecret.load(opts.fleet_key_file)  # KeyFileError before anything starts
        self.tls: dict[str, TlsFiles] = {}  # secure: each process's TLS files by common name
        self.signing_keys: dict[int, Path] = {}  # secure: each bundled vehicle's MAVLink signing key
        self.spare = Spare(self.scenario_path, self.out / "logs")  # supervision: a restart takes it

    def wall(self, mission_s: float) -> float:
        return mission_s / self.opts.speedup

    # -- processes ----------------------------------------------------------------------------------
    def start(self, name: str, argv: list[str], life: int = 1) -> Child:
        log = self.out / "logs" / f"{name}.log"
        child = start_child(name, [sys.executable, "-u", *argv], log, append=life > 1, life=life)
        child.argv = tuple(argv)
        self.children.append(child)
        return child

    def restart(self, c: Child, code: int, now: float | None) -> bool:
        """Start ``c`` again if supervision allows (see the module docstring); True if it did."""
        o = self.opts
        is_agent, is_gate = c.name.startswith("agent_"), c.name == "gate"
        if not ((is_agent and o.restart_agents) or (is_gate and o.restart_gate)) or c.life > o.max_restarts:
            return False
        c.expected_exit = True
        argv = list(c.argv)
        if is_agent and "--rejoin" not in argv:
            argv.append("--rejoin")
        if is_gate:
            status = self.out / "gate" / "status.json"
            if status.exists():
                os.replace(status, self.out / "gate" / f"status_life{c.life}.json")
        old_name = c.name
        c.name = f"{old_name}~{c.life}"
        new = self.restart_agent(old_name, argv, c.life + 1) if is_agent else None
        if new is None:
            new = self.start(old_name, argv, life=c.life + 1)
        self.restarts.append(
            {"process": old_name, "t": now, "pid": c.pid, "code": code, "new_pid": new.pid, "life": new.life}
        )
        log.warning(
            "%s (pid %d) exited with code %s at mission t = %.2f s; restarted as pid %d",
            old_name,
            c.pid,
            code,
            now,
            new.pid,
        )
        if is_gate:
            self.wait_line(new, "READY", 30.0)
        self.write_run_json()
        return True

    def restart_agent(self, name: str, argv: list[str], life: int) -> Child | None:
        """The warm spare made agent ``name``'s next life (:mod:`etc_agent.fleet.spare`); None without one."""
        child = self.spare.take(name, argv, self.out / "logs" / f"{name}.log", life, SPARE_READY_WALL_S)
        if child is not None:
            self.children.append(child)
        return child

    @staticmethod
    def wait_line(child: Child, prefix: str, timeout_wall: float) -> str:
        """Wait for the child's ``prefix`` line (:meth:`Child.wait_line`); a FleetError if it never comes."""
        try:
            return child.wait_line(prefix, timeout_wall)
        except ChildError as exc:
            raise FleetError(str(exc)) from exc

    def check_children(self, now: float | None = None, done_ok: frozenset[str] = frozenset()) -> None:
        """Record (or, with supervision during the mission, restart) every child that died; a child named
        in ``done_ok`` that exited with code 0 has finished (one poll decides both: a child that exits
        between two polls is not taken for a failure)."""
        for c in list(self.children):
            code = c.proc.poll()
            if code == 0 and c.name in done_ok:
                c.expected_exit = True
            if code is None or c.expected_exit or any(c.name in f for f in self.failures):
                continue
            if now is not None and now < self.sc.t_f and self.restart(c, code, now):
                continue
            self.failures.append(f"{c.name} (pid {c.pid}) exited with code {code}: {c.tail()}")

    def stop_all(self, grace_wall: float = 5.0) -> None:
        self.spare.stop(grace_wall)
        stop_children(self.children, grace_wall)
        for sp in self.autopilots.values():  # once ended: PX4's socket file, the instance locks
            autopilot_sitl.cleanup(sp)

    # -- the run ------------------------------------------------------------------------------------
    def launch(self) -> None:
        o, sc = self.opts, self.sc
        for stale in (EPOCH_FILE, EPOCH_FILE + ".tmp"):  # a reused run folder: not this mission's epoch
            (self.out / stale).unlink(missing_ok=True)
        port = free_tcp_port()
        self.endpoint = f"{'tls' if o.secure else 'tcp'}/127.0.0.1:{port}"
        if o.secure:
            self.issue_credentials()
        gate = self.start(
            "gate",
            [
                "-m",
                "network.gate.cli",
                "--scenario",
                str(self.scenario_path),
                "--listen",
                self.endpoint,
                "--log",
                str(self.out / "gate"),
                "--status",
                str(self.out / "gate" / "status.json"),
                *self.key_args(),
                *tls_argv(self.tls.get(GATE)),
                *self.log_level_args(),
            ],
        )
        # while the gate boots; else every child would compile a cold kernel cache at once
        warm_kernels(
            sc, o.controller, o.personality, vehicle=o.vehicle_urls is None and o.vehicles == "bundled"
        )
        booting: dict[int, Child] = {}
        if o.vehicles in autopilot_sitl.KINDS:
            self.start_autopilots()
        elif o.vehicle_urls is None and o.vehicles == "bundled":
            booting = self.start_vehicles()
        else:
            for v in sc.vehicles:
                if not v.mavlink:
                    raise FleetError(
                        f"vehicle {v.id} has no MAVLink URL (--vehicle-urls or vehicles.mavlink)"
                    )
                self.urls[v.id] = v.mavlink
        self.wait_line(gate, "READY", 30.0)
        for vid in sc.ids:  # each agent starts while the later vehicles boot
            if vid in booting:
                self.urls[vid] = self.wait_line(booting[vid], "READY", 30.0)
                self.gcs[vid] = self.wait_line(booting[vid], "GCS", 5.0).split()
            self.start_agent(vid)
        self.write_run_json()

    def start_vehicles(self) -> dict[int, Child]:
        """One bundled ``sitl-vehicle`` per vehicle, on its ground point where the plan leaves them; the
        children by id, still booting."""
        o, sc = self.opts, self.sc
        vehicles = {}
        points = self.ground_points()  # None: each boots below its start (shared homes take turns)
        for v in sc.vehicles:
            home = []
            if points is not None:
                origin = o.origin or sc.origin
                home = ["--home-enu=" + ",".join(repr(float(x)) for x in points[v.id])]
                home += ["--origin=" + ",".join(repr(float(x)) for x in origin)]
            vehicles[v.id] = self.start(
                f"vehicle_{v.id}",
                [
                    "-m",
                    "sitl_vehicle.process.cli",
                    "--scenario",
                    str(self.scenario_path),
                    "--id",
                    str(v.id),
                    "--port",
                    "0",
                    "--speedup",
                    repr(o.speedup),
                    "--personality",
                    o.personality,
                    "--controller",
                    flight_model(o.controller, o.personality).name,
                    "--ekf-delay",
                    repr(o.ekf_delay),
                    "--tlog",
                    str(self.out / f"vehicle_{v.id}.tlog"),
                    "--status",
                    str(self.out / f"vehicle_{v.id}_status.json"),
                    "--epoch-file",  # so that the scenario's wind gusts blow in mission time
                    str(self.out / EPOCH_FILE),
                    *home,
                    *self.signing_args(v.id),
                    *self.log_level_args(),
                ],
            )
        return vehicles

    def start_agent(self, vid: int) -> None:
        """Start vehicle ``vid``'s agent on its MAVLink URL and the gate's endpoint."""
        o = self.opts
        key = o.fleet_key_file
        agent = AgentInvocation(
            scenario=self.scenario_path,
            vid=vid,
            mavlink=self.urls[vid],
            zenoh=(self.endpoint,),
            log_dir=self.out,
            speedup=o.speedup,
            comm=o.comm,
            margin=o.margin,
            origin=o.origin,
            refresh=o.refresh,
            feedforward=o.feedforward,
            fleet_key_file=None if key is None else Path(key).resolve(),
            signing_key_file=self.signing_keys.get(vid),
            tls=self.tls.get(agent_name(vid)),
            log_level=o.log_level,
        )
        self.start(f"agent_{vid}", [*AGENT_MODULE, *agent.argv()])

    def start_autopilots(self) -> None:
        """One real autopilot SITL instance per vehicle (module docstring), registered as a child; waits
        until each listens and takes its URL."""
        o, sc, kind = self.opts, self.sc, self.opts.vehicles
        path = o.arducopter_bin if kind == autopilot_sitl.ARDUCOPTER else o.px4_dir
        defaults = o.arducopter_defaults if kind == autopilot_sitl.ARDUCOPTER else None
        problem = autopilot_sitl.check_install(kind, path, defaults)
        if problem is not None:
            raise FleetError(problem)
        homes = self.sitl_homes()
        try:
            locks = autopilot_sitl.reserve_instances(kind, sc.n)
        except autopilot_sitl.SitlError as exc:
            raise FleetError(str(exc)) from None
        try:
            for v, lock in zip(sc.vehicles, locks, strict=True):
                inst = autopilot_sitl.SitlInstance(
                    kind,
                    lock.instance,
                    v.id,
                    o.speedup,
                    homes[v.id],
                    (self.out / f"autopilot_{v.id}").resolve(),
                    binary=path if kind == autopilot_sitl.ARDUCOPTER else None,
                    defaults=defaults,
                    px4_dir=path if kind == autopilot_sitl.PX4 else None,
                )
                sp = autopilot_sitl.start(inst, lock)
                self.autopilots[v.id] = sp
                self.children.append(sp.child)
        finally:
            for lock in locks:  # the ones not started (stop_all releases the others once they ended)
                if not any(sp.lock is lock for sp in self.autopilots.values()):
                    lock.release()
        for vid, sp in self.autopilots.items():
            try:
                autopilot_sitl.wait_listening(sp, 30.0)
            except autopilot_sitl.SitlError as exc:
                raise FleetError(str(exc)) from None
            self.urls[vid] = sp.spec.url
            self.gcs[vid] = autopilot_sitl.gcs_urls(kind, sp.instance.instance)

    def ground_points(self) -> dict[int, np.ndarray] | None:
        """Each vehicle's ground point (:func:`etc_agent.safety.prestart.ground_points`, ENU of the
        fleet's origin), from which the vehicles take off at once; None when the plan leaves none."""
        sc = self.sc
        ready = {v.id: AgentCore(sc, v.id).runup.ready_point for v in sc.vehicles}
        return ground_points(ready, sc.limits.min_separation_m)

    def sitl_homes(self) -> dict[int, tuple[float, float, float]]:
        """Each real-autopilot SITL instance's home (lat, lon, alt): its ground point; the fleet's origin
        for all when there are none (they then take off in turn from that one home)."""
        origin = self.opts.origin or self.sc.origin
        points = self.ground_points()
        if points is None:
            log.warning("no ground points keep the routes apart: every autopilot boots at the fleet's origin")
            return dict.fromkeys(self.sc.ids, tuple(origin))
        return {vid: enu_to_geodetic(p, origin) for vid, p in points.items()}

    def issue_credentials(self) -> None:
        """Secure: the fleet's certificates in ``tls/`` and a signing key per bundled vehicle in
        ``mavlink/`` of the run folder (module docstring)."""
        sc = self.sc
        self.tls = issue_fleet_certificates((self.out / "tls").resolve(), sc.ids)
        if self.opts.vehicles == "bundled" and self.opts.vehicle_urls is None:
            keys = (self.out / "mavlink").resolve()
            keys.mkdir(exist_ok=True)
            os.chmod(keys, 0o700)
            for vid in sc.ids:
                self.signing_keys[vid] = keys / f"vehicle_{vid}.key"
                write_key_file(self.signing_keys[vid])

    def signing_args(self, vid: int) -> list[str]:
        """``--signing-key-file PATH`` for a bundled vehicle, when the fleet signs its MAVLink."""
        k = self.signing_keys.get(vid)
        return [] if k is None else ["--signing-key-file", str(k)]

    def log_level_args(self) -> list[str]:
        """``--log-level LEVEL`` for every child, unless it is the default."""
        return [] if self.opts.log_level == "info" else ["--log-level", self.opts.log_level]

    def key_args(self) -> list[str]:
        """``--fleet-key-file PATH`` for the gate and the agents, when the fleet has a key."""
        k = self.opts.fleet_key_file
        return [] if k is None else ["--fleet-key-file", str(Path(k).resolve())]

    def write_run_json(self) -> None:
        info = {
            "fleet": self.sc.fleet,
            "scenario": str(self.scenario_path),
            "zenoh_endpoint": self.endpoint,
            "speedup": self.opts.speedup,
            "comm": self.opts.comm,
            "refresh_s": self.opts.refresh,
            "secure": self.opts.secure,
            "tls": {cn: str(f.certificate) for cn, f in self.tls.items()},
            "mavlink_signing": sorted(self.signing_keys),
            "vehicles": [
                {"id": vid, "mavlink": url, "gcs": self.gcs.get(vid, [])}
                for vid, url in sorted(self.urls.items())
            ],
            "autopilots": [
                {
                    "id": vid,
                    "kind": sp.instance.kind,
                    "instance": sp.instance.instance,
                    "sysid": sp.instance.sysid,
                    "home": list(sp.instance.home),
                    "folder": str(sp.spec.cwd),
                    "mavlink": sp.spec.url,
                    "pid": sp.pid,
                    "log": str(sp.log),
                }
                for vid, sp in sorted(self.autopilots.items())
            ],
            "pids": {c.name: c.pid for c in self.children},
            "spare_pids": self.spare.pids,  # supervision's warm spares (a taken one is an agent's pid too)
            "launcher_pid": os.getpid(),
            **self.opts.run_info,
        }
        (self.out / "run.json").write_text(json.dumps(info, indent=2))

    def fly(self) -> float:
        """Wait for every agent to be ready, announce the start, follow the mission; returns its wall time."""
        o, sc = self.opts, self.sc
        tls = self.tls.get(MONITOR)
        settings = ZenohSettings(
            mode="client",
            connect=(self.endpoint,),
            auth=client_auth(self.secret),
            tls=None if tls is None else tls.zenoh(),
        )
        with FleetMonitor(sc.fleet, settings) as mon:
            deadline = time.monotonic() + self.wall(o.ready_timeout)
            missing = tuple(sc.ids)
            while missing:
                missing = mon.wait_for(sc.ids, "ready", timeout=0.5)
                self.check_children()
                if self.failures:
                    raise FleetError(
                        f"vehicles {list(missing)} not ready: a process failed before the start: "
                        + "; ".join(self.failures)
                    )
                if missing and time.monotonic() > deadline:
                    raise FleetError(
                        f"vehicles {list(missing)} not ready after {o.ready_timeout:.0f} mission s "
                        f"(see {self.out / 'logs'})"
                    )
            if o.restart_agents and self.spare.tend():  # boots during the run-up
                self.write_run_json()
            runup = max(AgentCore(sc, vid).runup.duration for vid in sc.ids)
            epoch = time.time() + self.wall(runup + 1.0) + 0.3
            m = MissionAnnouncement(sc.fleet, epoch, o.speedup, sc.t_f, sent=time.time())
            tmp = self.out / (EPOCH_FILE + ".tmp")
            tmp.write_text(repr(epoch))
            os.replace(tmp, self.out / EPOCH_FILE)
            mon.announce(m)
            self.mission = m
            clock = m.clock()
            wall0 = time.time()
            t_end = sc.t_f + o.margin
            names = frozenset(f"agent_{vid}" for vid in sc.ids)  # the current life of each agent
            next_print = 0.0
            while any(c.proc.poll() is None for c in self.children if c.name in names):
                time.sleep(0.05)
                self.check_children(clock.now(), done_ok=names)
                if o.restart_agents and clock.now() < sc.t_f and self.spare.tend():
                    self.write_run_json()
                if self.failures:
                    reason = "; ".join(self.failures)[:200]  # the announcement carries at most 200
                    mon.announce(replace(m, kind="abort", reason=reason, sent=time.time()))
                    break
                now = clock.now()
                if now > max(t_end, sc.t_f + ARRIVAL_TIMEOUT_S) + 10.0:
                    self.failures.append(f"agents still running {now - t_end:.1f} mission s after the end")
                    break
                if o.progress and time.monotonic() >= next_print:
                    next_print = time.monotonic() + 1.0
                    print(self.progress_line(now), file=sys.stderr, flush=True)
            return time.time() - max(wall0, epoch)

    def progress_line(self, now: float) -> str:
        gammas = []  # gamma - t of each agent's latest tick: the spread of gamma at one instant
        for vid in self.sc.ids:
            r = last_tick(self.out / f"agent_{vid}.jsonl")
            if r is not None:
                gammas.append(r["g"] - min(r["t"], self.sc.t_f))
        spread = f"{max(gammas) - min(gammas):.4f}" if len(gammas) == self.sc.n else "-"
        try:
            st = json.loads((self.out / "gate" / "status.json").read_text())
            pk = st.get("counters", {}).get("delivered", 0)
        except (OSError, ValueError):
            pk = "-"
        return f"t = {now:7.2f} s   gamma spread {spread}   packets delivered {pk}"


def last_tick(path: Path) -> dict | None:
    """The latest tick of an agent log being written, as its JSON object (None before the first one);
    :func:`etc_agent.records.agent_log.read_last_tick` gives it as a record."""
    tick = read_last_tick(path)
    return None if tick is None else record_to_json(tick)


def gate_counters(out: Path) -> dict:
    """The gate's counters: its status files summed over its lives, each outcome raised to its count in
    the event log where that is higher (a killed gate's last status lags its flushed events)."""
    total: dict = {}
    for f in sorted((out / "gate").glob("status_life*.json")) + [out / "gate" / "status.json"]:
        status = read_gate_status(f)
        if status is None:
            continue
        for k, v in status.counters.items():
            total[k] = total.get(k, 0) + v
    ev = out / "gate" / "gate_events.jsonl"
    try:
        logged = read_gate_log(ev).counts() if ev.exists() else {}
    except OSError:
        logged = {}
    for k, v in logged.items():
        total[k] = max(total.get(k, 0), v)
    return total


def summarize_run(out: Path, sc: Scenario, extra: dict) -> dict:
    """summary.json of a run folder, from the agents' logs and the gate's counters."""
    traces, path_end, normal = [], {}, {}
    for vid in sc.ids:
        log = out / f"agent_{vid}.jsonl"
        try:
            tr = read_agent_log(log).trace(vid) if log.exists() else None
        except OSError:
            tr = None
        core = AgentCore(sc, vid)
        path_end[vid], normal[vid] = core.arrival_plane()
        if tr is None or len(tr.t) < 2:
            extra.setdefault("failures", []).append(f"agent {vid} logged no mission")
            continue
        traces.append(tr)
    summary = {"t_f": sc.t_f}
    if len(traces) == sc.n:
        summary = summarize(traces, sc.t_f, path_end, normal, gate_counters(out), sc.coordination.pace[-1][1])
    summary.update(extra)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _interrupt(signum, frame) -> None:
    raise Interrupted(signal.Signals(signum).name)


def run_processes(opts: FleetOptions) -> tuple[Path, dict]:
    fleet = Fleet(opts)
    wall = None
    interrupted = None
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        try:
            fleet.launch()
            wall = fleet.fly()
        except FleetError as exc:
            fleet.failures.append(str(exc))
        except KeyboardInterrupt:
            interrupted = "SIGINT"
        except Interrupted as exc:
            interrupted = str(exc)
        finally:
            signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second SIGTERM must not cut the cleanup
            try:
                fleet.stop_all()
            finally:
                signal.signal(signal.SIGTERM, previous)
    except KeyboardInterrupt:  # a second Ctrl-C during the cleanup: finish it anyway
        interrupted = interrupted or "SIGINT"
        fleet.stop_all(grace_wall=1.0)
    if interrupted is not None:
        t = fleet.mission.clock().now() if fleet.mission is not None else None
        fleet.failures.append(f"interrupted by {interrupted} at mission t = {t}")
    extra = {
        "mode": "processes",
        "comm": opts.comm,
        "speedup": opts.speedup,
        "mission_wall_s": wall,
        "failures": fleet.failures,
        "interrupted": interrupted,
        "restarts": fleet.restarts,
        "refresh_s": opts.refresh,
        "exit_codes": {c.name: c.proc.returncode for c in fleet.children},
    }
    if opts.secure:
        extra["acl_refused"] = refusals(fleet.out / "logs" / "gate.log")
    return fleet.out, summarize_run(fleet.out, fleet.sc, extra)


def run_inprocess_folder(opts: FleetOptions) -> tuple[Path, dict]:
    """The same mission in one process on a virtual clock, leaving the same run folder."""
    doc, sc = scenario_with_overrides(opts.scenario, opts)
    out = new_run_folder(Path(opts.out or default_out(sc)))
    (out / "scenario.toml").write_text(tomli_w.dumps(doc), encoding="utf-8")
    agents = {
        v.id: AgentCore(sc, v.id, opts.comm, refresh_s=opts.refresh, feedforward=opts.feedforward)
        for v in sc.vehicles
    }
    t0 = -(max(a.runup.duration for a in agents.values()) + 1.0)
    logs = {vid: AgentLog(out / f"agent_{vid}.jsonl", flush_s=1.0) for vid in agents}
    wall0 = time.time()
    try:
        run = run_inprocess(
            sc,
            sitl_vehicles(sc, agents, t0, opts.controller, opts.personality),
            opts.comm,
            t_start=t0,
            agents=agents,
            logs=logs,
            margin_s=opts.margin,
        )
    finally:
        for log in logs.values():
            log.close()
    wall = time.time() - wall0
    (out / "gate").mkdir(exist_ok=True)
    with (out / "gate" / "gate_events.jsonl").open("w") as f:
        for e in run.gate.events:
            f.write(json.dumps(e.as_dict()) + "\n")
    (out / "gate" / "status.json").write_text(json.dumps(run.gate.snapshot(), indent=1))
    extra = {
        "mode": "inprocess",
        "comm": opts.comm,
        "speedup": None,
        "mission_wall_s": wall,
        "realtime_factor": (sc.t_f + opts.margin - t0) / wall,
        "failures": [],
    }
    return out, summarize_run(out, sc, extra)


def run_fleet(opts: FleetOptions) -> tuple[Path, dict]:
    out, summary = run_inprocess_folder(opts) if opts.inprocess else run_processes(opts)
    if opts.figures:
        draw_run_folder(out, summary)
    return out, summary


def draw_run_folder(out: Path, summary: dict) -> None:
    """The figures and recording.rrd of a run folder, both drawn from its logs; what cannot be drawn is
    a warning in ``summary`` (rewritten to summary.json), never an error: the logs are the record."""
    from etc_agent.fleet.recording import write_recording
    from etc_agent.fleet.report import write_figures

    for what, write in (("figures", write_figures), ("recording", write_recording)):
        try:
            write(out)
        except Exception as exc:  # a courtesy: the summary and the logs are the record
            summary.setdefault("warnings", []).append(f"{what} not written: {exc}")
            (out / "summary.json").write_text(json.dumps(summary, indent=2))
