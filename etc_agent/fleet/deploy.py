"""Per-host deployment files: what one host of a multi-host fleet runs, and the command lines for it.

One TOML file per host (a vehicle's companion computer, the ground station, or a vehicle that also carries
the router).  Format 1::

    format = 1

    [fleet]
    scenario = "paper_5uav.toml"     # relative to this file's folder (or absolute)
    name = "paper5"                  # optional; must equal the scenario's mission.fleet
    speedup = 1.0                    # mission seconds per wall second (1 for real vehicles)

    [zenoh]
    mode = "client"                  # the agent's session: always a client of the gate's router
    connect = ["tcp/10.0.0.1:7447"]  # the router(s) the agent (and the operator) connects to
    listen = []                      # gate: where the router listens
    allow_non_loopback = true        # required for endpoints outside 127.0.0.0/8

    [clock]
    source = "ntp"                   # ntp | gps | system: what keeps this host's wall clock on UTC
    max_offset_s = 0.05              # optional: largest tolerable offset from the announcement (see below)

    [security]                       # every field optional
    fleet_key_file = "/etc/etc-fleet/fleet.key"               # the fleet key (network/auth.py)
    mavlink_signing_key_file = "/etc/etc-fleet/uav3.mavkey"   # 32-byte MAVLink 2 signing key
    setup_signing = false            # install that key on the autopilot first (SETUP_SIGNING)
    tls_dir = "/etc/etc-fleet/tls"   # the fleet's certificates (etc-fleet certs): zenoh mutual TLS

    [agent]                          # this host flies vehicle ``id``
    id = 3
    mavlink = "serial:/dev/ttyACM0:921600"   # or udpin:127.0.0.1:14540, tcp:127.0.0.1:5760
    comm = "etc"                     # etc | periodic:HZ
    rate_hz = 50.0
    log_dir = "/var/log/etc-fleet"
    origin = [47.397742, 8.545594, 488.0]    # optional: overrides the scenario's geodetic origin
    dry_run = false                  # connect, check and plan, never arm

    [gate]                           # this host runs the topology gate (the fleet's zenoh router)
    connect = []                     # other routers to join (optional)
    log_dir = "/var/log/etc-fleet/gate"
    status = "/var/log/etc-fleet/gate/status.json"

Zenoh.  etc-agent is always a zenoh client (of the gate's router, through which every sample goes): an
``[agent]`` host with ``zenoh.mode`` other than ``client`` is refused.  Endpoints are ``tcp/`` or ``udp/``,
or, with ``security.tls_dir``, ``tls/`` only (QUIC is not configured).

Security.  ``fleet_key_file`` (:class:`network.auth.FleetSecret`): the gate admits only zenoh sessions
with the fleet's credentials and forwards only packets with the fleet's MAC; agents and the operator's
commands use the same key.  ``mavlink_signing_key_file``: the agent signs every MAVLink message and accepts
only signed ones (the autopilot needs the same key; ``setup_signing`` installs it with SETUP_SIGNING).
``tls_dir`` (:mod:`network.tls`, a folder ``etc-fleet certs`` wrote, or the part of it this host needs:
``ca.pem`` and its members' files): zenoh mutual TLS with the router's access control by certificate; the
gate uses ``gate.pem`` / ``gate.key``, the agent ``agent-<id>.*``, the operator's commands ``monitor.*``.
Every file is read (and checked) at validation, the operator's when a command uses it.

Mission clock.  Every process computes ``t = speedup * (wall - epoch)`` from its own wall clock, so the hosts'
clocks must agree (NTP on the radio network, or GPS time / PPS on each vehicle).  Offset measurement: the
announcement carries the operator's wall time of sending ``sent``; at receipt each agent logs
``offset = time.time() - sent`` (:func:`network.clock.clock_offset_problem` judges it).  That is the
clock offset plus the one-way network delay, an upper bound on ``|offset|`` when the delay is small.
With ``clock.max_offset_s`` set, the agent refuses to fly when ``|offset|`` exceeds it (without it, it
only logs the offset).

Validation collects every problem with the field's dotted path (:class:`DeployError`), like scenario files.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from etc_agent.agent.invocation import AgentInvocation
from etc_agent.agent.vehicle_link import mavlink_url
from etc_agent.coordination.trigger import parse_comm
from network.auth import FleetSecret, KeyFileError, client_auth, read_key_file
from network.clock import CLOCK_SOURCES, ClockPart
from network.scenario import Scenario, ScenarioError, Threshold, _Checker, load_scenario
from network.tls import GATE, MONITOR, TlsError, TlsFiles, agent_name, load_tls, member_files, tls_argv
from network.zenoh_config import EndpointError, ZenohSettings, parse_endpoint

FORMAT = 1
MODES = ("client", "peer")


class DeployError(ValueError):
    """Every problem of a deployment file, one per line, each naming its field."""

    def __init__(self, path: str, problems: list[str]) -> None:
        self.problems = problems
        lines = "\n".join(f"  - {p}" for p in problems)
        super().__init__(f"deployment {path}: {len(problems)} problem(s):\n{lines}")


@dataclass(frozen=True)
class ZenohPart:
    mode: str = "client"
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    allow_non_loopback: bool = False


@dataclass(frozen=True)
class SecurityPart:
    fleet_key_file: Path | None = None  # etc-gate / etc-agent / etc-fleet --fleet-key-file
    mavlink_signing_key_file: Path | None = None  # etc-agent --signing-key-file
    setup_signing: bool = False  # etc-agent --setup-signing
    tls_dir: Path | None = None  # the fleet's certificates (network.tls): gate, agent, monitor


@dataclass(frozen=True)
class AgentPart:
    id: int
    mavlink: str
    comm: str = "etc"
    rate_hz: float = 50.0
    log_dir: Path = Path(".")
    origin: tuple[float, float, float] | None = None
    dry_run: bool = False


@dataclass(frozen=True)
class GatePart:
    connect: tuple[str, ...] = ()
    log_dir: Path | None = None
    status: Path | None = None


@dataclass(frozen=True)
class Deployment:
    path: str
    scenario_path: Path
    scenario: Scenario
    fleet: str
    speedup: float
    zenoh: ZenohPart
    clock: ClockPart
    security: SecurityPart
    agent: AgentPart | None
    gate: GatePart | None


# -- reading ----------------------------------------------------------------------------------------
def _string(c: _Checker, tbl: dict, key: str, where: str, required: bool = False) -> str | None:
    if key not in tbl:
        if required:
            c.problems.append(f"{where}.{key}: missing (a string)")
        return None
    v = tbl[key]
    if not isinstance(v, str) or not v:
        c.bad(f"{where}.{key}", v, "expected a non-empty string")
        return None
    return v


def _strings(c: _Checker, tbl: dict, key: str, where: str) -> tuple[str, ...]:
    v = tbl.get(key, [])
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        c.bad(f"{where}.{key}", v, "expected a list of strings")
        return ()
    return tuple(v)


def _bool(c: _Checker, tbl: dict, key: str, where: str) -> bool:
    v = tbl.get(key, False)
    if not isinstance(v, bool):
        c.bad(f"{where}.{key}", v, "expected true or false")
        return False
    return v


def _path(c: _Checker, tbl: dict, key: str, where: str, base: Path, must_exist: bool) -> Path | None:
    s = _string(c, tbl, key, where)
    if s is None:
        return None
    p = Path(s) if Path(s).is_absolute() else base / s
    if must_exist and not p.is_file():
        c.bad(f"{where}.{key}", s, f"no such file ({p})")
    return p


def _endpoints(c: _Checker, eps: tuple[str, ...], where: str, allow: bool, tls: bool) -> None:
    for k, ep in enumerate(eps):
        try:
            proto = parse_endpoint(ep, allow_non_loopback=allow)[0]
        except EndpointError as exc:
            c.problems.append(f"{where}[{k}]: {exc}")
            continue
        if proto == "quic" or (proto == "tls") != tls:
            c.problems.append(
                f"{where}[{k}]: {ep!r}: with security.tls_dir every endpoint is tls/"
                if tls
                else f"{where}[{k}]: {ep!r}: zenoh TLS needs security.tls_dir (QUIC is not configured)"
            )


def _key_file(c: _Checker, tbl: dict, key: str, base: Path) -> Path | None:
    p = _path(c, tbl, key, "security", base, must_exist=True)
    if p is not None and p.is_file():
        try:
            read_key_file(p)
        except KeyFileError as exc:
            c.problems.append(f"security.{key}: {exc}")
    return p


def parse_deployment(doc: dict, path: str = "<memory>", base: Path = Path(".")) -> Deployment:
    """Validate a parsed deployment document (paths relative to ``base``); raises :class:`DeployError`."""
    c = _Checker()
    c.unknown(doc, {"format", "fleet", "zenoh", "clock", "security", "agent", "gate"}, "")
    if doc.get("format") != FORMAT:
        c.bad("format", doc.get("format"), f"expected {FORMAT}")
    fl = c.table(doc, "fleet", "fleet")
    c.unknown(fl, {"scenario", "name", "speedup"}, "fleet")
    scenario_path = _path(c, fl, "scenario", "fleet", base, must_exist=True)
    if "scenario" not in fl:
        c.problems.append("fleet.scenario: missing (the scenario file every host of the fleet flies)")
    speedup = c.number(fl, "speedup", "fleet", 1.0, lambda x: 0 < x <= 1000, "a number in (0, 1000]")
    scenario = None
    if scenario_path is not None and scenario_path.is_file():
        try:
            scenario = load_scenario(scenario_path)
        except ScenarioError as exc:
            c.problems.append(f"fleet.scenario: {exc}")
    name = _string(c, fl, "name", "fleet")
    if scenario is not None and name is not None and name != scenario.fleet:
        c.bad("fleet.name", name, f"the scenario's fleet is {scenario.fleet!r}")

    z = c.table(doc, "zenoh", "zenoh")
    c.unknown(z, {"mode", "connect", "listen", "allow_non_loopback"}, "zenoh")
    mode = z.get("mode", "client")
    if mode not in MODES:
        c.bad("zenoh.mode", mode, f"one of {', '.join(MODES)} (the gate is always a router)")
    allow = _bool(c, z, "allow_non_loopback", "zenoh")
    zp = ZenohPart(mode, _strings(c, z, "connect", "zenoh"), _strings(c, z, "listen", "zenoh"), allow)
    se = c.table(doc, "security", "security", required=False)
    tls = "tls_dir" in se
    _endpoints(c, zp.connect, "zenoh.connect", allow, tls)
    _endpoints(c, zp.listen, "zenoh.listen", allow, tls)

    ck = c.table(doc, "clock", "clock", required=False)
    c.unknown(ck, {"source", "max_offset_s"}, "clock")
    source = ck.get("source", "ntp")
    if source not in CLOCK_SOURCES:
        c.bad("clock.source", source, f"one of {', '.join(CLOCK_SOURCES)}")
    max_off = None
    if "max_offset_s" in ck:
        max_off = c.number(ck, "max_offset_s", "clock", None, lambda x: x > 0, "a time > 0 s")
    clock = ClockPart(source, max_off)

    sec_files = ("fleet_key_file", "mavlink_signing_key_file")
    c.unknown(se, {*sec_files, "setup_signing", "tls_dir"}, "security")
    tls_dir = _path(c, se, "tls_dir", "security", base, must_exist=False) if tls else None
    if tls_dir is not None and not tls_dir.is_dir():
        c.bad("security.tls_dir", se["tls_dir"], f"no such folder ({tls_dir})")
    security = SecurityPart(
        **{k: _key_file(c, se, k, base) for k in sec_files},
        setup_signing=_bool(c, se, "setup_signing", "security"),
        tls_dir=tls_dir,
    )
    if security.setup_signing and security.mavlink_signing_key_file is None:
        c.problems.append("security.setup_signing: needs security.mavlink_signing_key_file (the key)")

    agent = _agent(c, doc, scenario, base) if "agent" in doc else None
    gate = _gate(c, doc, base, allow, tls) if "gate" in doc else None
    if tls_dir is not None and tls_dir.is_dir():
        for role in ([GATE] if gate is not None else []) + ([agent_name(agent.id)] if agent else []):
            try:
                _tls_files(tls_dir, role)
            except TlsError as exc:
                c.problems.append(f"security.tls_dir: {exc}")
    if agent is None and gate is None and not c.problems:
        c.problems.append("this host runs nothing: add an [agent] or a [gate] table")
    if agent is not None and not zp.connect:
        c.problems.append("zenoh.connect: empty (an agent connects to the router or to its peers)")
    if agent is not None and mode in MODES and mode != "client":
        c.bad("zenoh.mode", mode, "etc-agent is always a zenoh client of the gate's router (use client)")
    if gate is not None and not zp.listen:
        c.problems.append("zenoh.listen: empty (the gate's router listens on an explicit endpoint)")
    if c.problems:
        raise DeployError(path, c.problems)
    assert scenario is not None and scenario_path is not None
    return Deployment(
        path, scenario_path, scenario, scenario.fleet, speedup, zp, clock, security, agent, gate
    )


def _agent(c: _Checker, doc: dict, scenario: Scenario | None, base: Path) -> AgentPart | None:
    a = c.table(doc, "agent", "agent")
    c.unknown(a, {"id", "mavlink", "comm", "rate_hz", "log_dir", "origin", "dry_run"}, "agent")
    vid = a.get("id")
    if isinstance(vid, bool) or not isinstance(vid, int):
        c.bad("agent.id", vid, "expected the vehicle's integer id in the scenario")
        vid = None
    elif scenario is not None and vid not in scenario.ids:
        c.bad("agent.id", vid, f"the scenario's vehicles are {list(scenario.ids)}")
    url = _string(c, a, "mavlink", "agent", required=True)
    if url is not None:
        try:
            mavlink_url(url)
        except ValueError as exc:
            c.problems.append(f"agent.mavlink: {exc}")
    comm = a.get("comm", "etc")
    try:
        parse_comm(comm, Threshold())
    except (ValueError, TypeError, AttributeError):
        c.bad("agent.comm", comm, "etc or periodic:HZ with HZ > 0")
    rate = c.number(a, "rate_hz", "agent", 50.0, lambda x: 1 <= x <= 1000, "a rate in [1, 1000] Hz")
    log_dir = a.get("log_dir", ".")
    if not isinstance(log_dir, str):
        c.bad("agent.log_dir", log_dir, "expected a folder path")
        log_dir = "."
    origin = None
    if "origin" in a:
        o = c.vector(a["origin"], "agent.origin")
        if not (-90 <= o[0] <= 90 and -180 <= o[1] <= 180):
            c.bad("agent.origin", a["origin"], "[lat deg in -90..90, lon deg in -180..180, alt m]")
        origin = (float(o[0]), float(o[1]), float(o[2]))
    dry = _bool(c, a, "dry_run", "agent")
    if vid is None or url is None:
        return None
    return AgentPart(vid, url, comm, rate, base / log_dir, origin, dry)


def _gate(c: _Checker, doc: dict, base: Path, allow: bool, tls: bool) -> GatePart:
    g = c.table(doc, "gate", "gate")
    c.unknown(g, {"connect", "log_dir", "status"}, "gate")
    connect = _strings(c, g, "connect", "gate")
    _endpoints(c, connect, "gate.connect", allow, tls)
    log_dir = _path(c, g, "log_dir", "gate", base, must_exist=False)
    status = _path(c, g, "status", "gate", base, must_exist=False)
    return GatePart(connect, log_dir, status)


def load_deployment(path: str | Path) -> Deployment:
    """Read and validate a deployment file (raises :class:`DeployError` naming every bad field)."""
    p = Path(path)
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise DeployError(str(p), [f"cannot read: {exc}"]) from None
    except tomllib.TOMLDecodeError as exc:
        raise DeployError(str(p), [f"not valid TOML: {exc}"]) from None
    return parse_deployment(doc, str(p), p.parent)


def _tls_files(tls_dir: Path, name: str) -> TlsFiles:
    """Member ``name``'s checked files in ``tls_dir`` (TlsError naming the file)."""
    f = member_files(tls_dir, name)
    return load_tls(f.ca, f.certificate, f.private_key)


# -- command lines ----------------------------------------------------------------------------------
def to_agent_argv(d: Deployment) -> list[str]:
    """The ``etc-agent`` arguments (without the program name) for this host's [agent]."""
    if d.agent is None:
        raise ValueError(f"deployment {d.path}: no [agent] table")
    a, s = d.agent, d.security
    return AgentInvocation(
        scenario=d.scenario_path,
        vid=a.id,
        mavlink=a.mavlink,
        zenoh=d.zenoh.connect,
        log_dir=a.log_dir,
        speedup=d.speedup,
        comm=a.comm,
        rate_hz=a.rate_hz,
        origin=a.origin,
        allow_non_loopback=d.zenoh.allow_non_loopback,
        fleet_key_file=s.fleet_key_file,
        signing_key_file=s.mavlink_signing_key_file,
        setup_signing=s.setup_signing,
        tls=None if s.tls_dir is None else member_files(s.tls_dir, agent_name(a.id)),
        clock_max_offset=d.clock.max_offset_s,
        clock_source=d.clock.source,
        dry_run=a.dry_run,
    ).argv()


def to_gate_argv(d: Deployment) -> list[str]:
    """The ``etc-gate`` arguments (without the program name) for this host's [gate]."""
    if d.gate is None:
        raise ValueError(f"deployment {d.path}: no [gate] table")
    g = d.gate
    argv = ["--scenario", str(d.scenario_path)]
    for ep in d.zenoh.listen:
        argv += ["--listen", ep]
    for ep in g.connect:
        argv += ["--connect", ep]
    if d.zenoh.allow_non_loopback:
        argv.append("--allow-non-loopback")
    if g.log_dir is not None:
        argv += ["--log", str(g.log_dir)]
    if g.status is not None:
        argv += ["--status", str(g.status)]
    if d.security.fleet_key_file is not None:
        argv += ["--fleet-key-file", str(d.security.fleet_key_file)]
    if d.security.tls_dir is not None:
        argv += tls_argv(member_files(d.security.tls_dir, GATE))
    return argv


def operator_settings(
    d: Deployment, fleet_key_file: Path | None = None, tls: TlsFiles | None = None
) -> ZenohSettings:
    """The zenoh session an operator on this host opens to watch and start the fleet, with the fleet
    key's credentials (``fleet_key_file``, else the deployment's; reads the key: KeyFileError) and TLS
    files (``tls``, else the monitor's in the deployment's ``tls_dir``: TlsError if unusable)."""
    eps = d.zenoh.connect or d.zenoh.listen
    secret = FleetSecret.load(fleet_key_file or d.security.fleet_key_file)
    if tls is None and d.security.tls_dir is not None:
        tls = _tls_files(d.security.tls_dir, MONITOR)
    return ZenohSettings(
        "client",
        connect=eps,
        allow_non_loopback=d.zenoh.allow_non_loopback,
        auth=client_auth(secret),
        tls=None if tls is None else tls.zenoh(),
    )
