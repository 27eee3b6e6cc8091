"""Real autopilot SITL instances (ArduCopter; PX4 with its SIH quadrotor) as children of the launcher.

Imperative shell with one job: start and stop them.  :func:`launch_spec` (argv, environment, files and
MAVLink URL of an instance) and :func:`choose_instances` (which instance numbers are free) are pure; the
rest reads ``/proc/net``, writes the instance's folder, starts and ends processes.

ArduCopter SITL (its built-in quad model):

* ``ARDUCOPTER --model quad --speedup K --defaults PARM -I I -w --sysid S --home LAT,LON,ALT,YAW`` run in
  its work folder (it writes ``eeprom.bin``, and ``logs/`` once armed; ``-w`` wipes the stored parameters
  so ``PARM`` applies on every start).  The system id is ``--sysid``, the home (and so the EKF origin,
  set once the EKF uses GPS, about 20 s of simulated time after boot) is ``--home``.
* MAVLink: TCP server on 127.0.0.1:5760 + 10 I (SERIAL0), URL ``tcp:127.0.0.1:5760+10I``; the simulation
  does not run until a client connects.  It also binds TCP 5762/5763 + 10 I (SERIAL1/2) and UDP
  5501 + 10 I (RC input).

PX4 SITL (``PX4DIR/bin/px4`` and ``PX4DIR/etc``, airframe 10040 ``sihsim_quadx``):

* ``PX4DIR/bin/px4 -d -i I PX4DIR/etc`` run in its work folder (``parameters.bson``, ``dataman``,
  ``eeprom/``, ULog flight logs in ``log/``), with PX4_SYS_AUTOSTART=10040, PX4_SIMULATOR=sihsim,
  PX4_SIM_MODEL=sihsim_quadx and PX4_SIM_SPEED_FACTOR=K.  Instances 0..9 (from 10 on, PX4 gives every
  instance the same offboard port).
* MAVLink: the offboard link sends from UDP 127.0.0.1:14580 + I to 14540 + I, URL
  ``udpin:127.0.0.1:14540+I``; the other links bind UDP 18570 + I (ground station, sends to 14550),
  14280 + I, 13030 + I and 19450 + I.  The PX4 server's socket is ``/tmp/px4-sock-I``; PX4 leaves it
  behind when it exits, and :func:`stop` removes it (unless a live process is bound to it).
* Home and system id: the startup script ``etc/init.d-posix/rcS`` loads ``parameters.bson``, sets
  ``MAV_SYS_ID`` to I + 1, then sources ``px4-rc.params`` found through PATH (it appends
  ``etc/init.d-posix``, holding an empty one, at the end of PATH).  So the instance's own
  ``px4-rc.params``, in a folder first on the child's PATH, sets ``MAV_SYS_ID`` to the vehicle id and the
  SIH home ``SIH_LOC_LAT0`` / ``SIH_LOC_LON0`` (int32, 1e-7 deg) and ``SIH_LOC_H0`` (m AMSL) whatever an
  earlier run's ``parameters.bson`` says.  ``px4-rc.simulator``, sourced after it, would set
  ``SIH_LOC_LAT0`` / ``LON0`` from ``PX4_HOME_LAT`` / ``PX4_HOME_LON`` (read as int32 1e-7 deg:
  ``PX4_HOME_LAT=47.397742`` sets 47): the child's environment holds no ``PX4_*`` variable but the four above.
* The startup script runs PX4's commands as ``px4-<module>`` looked up on PATH (normally links to
  ``bin/px4``, which acts by the name it is called by).  The same folder holds such links to
  ``bin/px4``, so an install whose ``bin/px4-*`` are plain files (a copy that turned its links into files)
  starts too.

Instance numbers: an instance is free when none of its ports (:func:`instance_ports`) is bound
(``/proc/net/{tcp,tcp6}`` in LISTEN, ``/proc/net/{udp,udp6}``), nobody is bound to its PX4 socket
(``/proc/net/unix``), and no other launcher holds its lock (an ``flock`` on
``TMPDIR/etc-fleet-sitl-UID/<kind>-<I>.lock``, held from :func:`reserve_instances` until :func:`stop`), so
two runs, or a user's own SITL, on the machine do not collide.

Every instance is started in its own process group with a parent-death signal
(:func:`etc_agent.fleet.child.die_with_parent`), its stdout and stderr in ``<work
folder>/autopilot.log``, and is
ended by pid: SIGTERM to its process group, SIGKILL after a grace period.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import subprocess
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from etc_agent.fleet.child import Child, start_child, stop_children

ARDUCOPTER = "arducopter"
PX4 = "px4"
KINDS = (ARDUCOPTER, PX4)
#: The instance numbers tried, lowest first.
INSTANCE_RANGE = {ARDUCOPTER: range(0, 100), PX4: range(0, 10)}
PX4_AIRFRAME = "10040"  # sihsim_quadx
PX4_PARAMS_DIR = "px4-rc"  # in the work folder: px4-rc.params and the px4-<module> links
LOG_NAME = "autopilot.log"


class SitlError(RuntimeError):
    """An autopilot SITL instance could not be placed, started or found listening; the message says why."""


@dataclass(frozen=True)
class SitlInstance:
    """One autopilot SITL instance to start.

    ``binary`` (ArduCopter) is the ``arducopter`` program and ``defaults`` its parameter defaults
    (``copter.parm`` beside it when None); ``px4_dir`` (PX4) the folder holding ``bin/px4`` and ``etc/``.
    ``home`` is (lat deg, lon deg, alt m AMSL).
    """

    kind: str
    instance: int
    sysid: int
    speedup: float
    home: tuple[float, float, float]
    workdir: Path
    binary: Path | None = None
    defaults: Path | None = None
    px4_dir: Path | None = None
    yaw_deg: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"autopilot kind {self.kind!r}: expected one of {', '.join(KINDS)}")
        if self.instance not in INSTANCE_RANGE[self.kind]:
            r = INSTANCE_RANGE[self.kind]
            raise ValueError(f"{self.kind} instance {self.instance}: expected {r.start}..{r.stop - 1}")
        if not 1 <= self.sysid <= 255:
            raise ValueError(f"MAVLink system id {self.sysid}: expected 1..255")
        if not self.speedup > 0:
            raise ValueError(f"speedup {self.speedup}: expected > 0")
        lat, lon, _ = self.home
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            raise ValueError(f"home {self.home}: expected lat in -90..90, lon in -180..180")
        if self.kind == ARDUCOPTER and self.binary is None:
            raise ValueError("an ArduCopter instance needs its binary")
        if self.kind == PX4 and self.px4_dir is None:
            raise ValueError("a PX4 instance needs its px4 folder")


@dataclass(frozen=True)
class LaunchSpec:
    """How to start an instance: the child's argv, whole environment and cwd, the files and links to
    make under cwd first (relative path: text / link target), and the agent's MAVLink URL."""

    argv: tuple[str, ...]
    env: dict[str, str]
    cwd: Path
    url: str
    files: dict[str, str] = field(default_factory=dict)
    links: dict[str, str] = field(default_factory=dict)


def default_defaults(binary: Path) -> Path:
    """ArduCopter's parameter defaults when none is given: ``copter.parm`` beside the binary."""
    return Path(binary).parent / "copter.parm"


def instance_ports(kind: str, instance: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """(TCP ports, UDP ports) an instance binds, or its client binds (PX4's 14540 + I)."""
    if kind == ARDUCOPTER:
        base = 5760 + 10 * instance
        return (base, base + 1, base + 2, base + 3), (5501 + 10 * instance,)
    if kind == PX4:
        i = instance
        return (), (14540 + i, 14580 + i, 18570 + i, 14280 + i, 13030 + i, 19450 + i)
    raise ValueError(f"autopilot kind {kind!r}: expected one of {', '.join(KINDS)}")


def instance_url(kind: str, instance: int) -> str:
    """The MAVLink URL the agent connects with."""
    if kind == ARDUCOPTER:
        return f"tcp:127.0.0.1:{5760 + 10 * instance}"
    return f"udpin:127.0.0.1:{14540 + instance}"


def gcs_urls(kind: str, instance: int) -> list[str]:
    """The URLs a ground station attaches with beside the agent: ArduCopter's SERIAL1 and SERIAL2 ports,
    PX4's ground-station link (every instance sends it to 14550)."""
    if kind == ARDUCOPTER:
        return [f"tcp:127.0.0.1:{5762 + 10 * instance}", f"tcp:127.0.0.1:{5763 + 10 * instance}"]
    return ["udpin:127.0.0.1:14550"]


def px4_socket(instance: int) -> Path:
    """The PX4 server's socket of an instance (PX4 leaves it behind when it exits)."""
    return Path(f"/tmp/px4-sock-{instance}")


def px4_params_text(inst: SitlInstance) -> str:
    """``px4-rc.params``: the system id and the SIH home (lat / lon in int32 1e-7 deg, alt in m AMSL)."""
    lat, lon, alt = inst.home
    return (
        "#!/bin/sh\n"
        "# written by etc-fleet (etc_agent/fleet/autopilot_sitl.py): sourced by rcS after parameters.bson\n"
        f"param set MAV_SYS_ID {inst.sysid}\n"
        f"param set SIH_LOC_LAT0 {round(lat * 1e7)}\n"
        f"param set SIH_LOC_LON0 {round(lon * 1e7)}\n"
        f"param set SIH_LOC_H0 {alt:.3f}\n"
    )


def launch_spec(
    inst: SitlInstance, base_env: Mapping[str, str], px4_commands: Sequence[str] = ()
) -> LaunchSpec:
    """argv, environment (``base_env`` with this kind's changes), cwd, files, links and URL of ``inst``.

    ``px4_commands``: the ``px4-<module>`` names of PX4's ``bin/`` (each gets a link to ``bin/px4`` in the
    instance's ``px4-rc/`` folder, first on PATH).  Relative paths are made absolute (the child runs in
    its work folder)."""
    cwd = Path(os.path.abspath(inst.workdir))
    url = instance_url(inst.kind, inst.instance)
    if inst.kind == ARDUCOPTER:
        binary = os.path.abspath(inst.binary)
        defaults = os.path.abspath(inst.defaults or default_defaults(Path(binary)))
        lat, lon, alt = inst.home
        argv = (
            binary,
            "--model",
            "quad",
            "--speedup",
            repr(float(inst.speedup)),
            "--defaults",
            defaults,
            "-I",
            str(inst.instance),
            "-w",
            "--sysid",
            str(inst.sysid),
            "--home",
            f"{lat:.8f},{lon:.8f},{alt:.3f},{inst.yaw_deg:.1f}",
        )
        return LaunchSpec(argv, dict(base_env), cwd, url)
    px4_dir = Path(os.path.abspath(inst.px4_dir))
    rc_dir = cwd / PX4_PARAMS_DIR
    env = {k: v for k, v in base_env.items() if not k.startswith("PX4_")}
    env.update(
        PX4_SYS_AUTOSTART=PX4_AIRFRAME,
        PX4_SIMULATOR="sihsim",
        PX4_SIM_MODEL="sihsim_quadx",
        PX4_SIM_SPEED_FACTOR=repr(float(inst.speedup)),
    )
    path = base_env.get("PATH", os.defpath)
    env["PATH"] = f"{rc_dir}:{path}" if path else str(rc_dir)
    argv = (str(px4_dir / "bin" / "px4"), "-d", "-i", str(inst.instance), str(px4_dir / "etc"))
    files = {f"{PX4_PARAMS_DIR}/px4-rc.params": px4_params_text(inst)}
    links = {
        f"{PX4_PARAMS_DIR}/{name}": str(px4_dir / "bin" / "px4")
        for name in sorted(px4_commands)
        if name.startswith("px4-") and "/" not in name and not name.endswith(".sh")
    }
    return LaunchSpec(argv, env, cwd, url, files, links)


# -- which instances are free -----------------------------------------------------------------------------
@dataclass(frozen=True)
class NetState:
    """The local ports in use: TCP listening, UDP bound, and the paths of bound unix sockets."""

    tcp: frozenset[int] = frozenset()
    udp: frozenset[int] = frozenset()
    unix: frozenset[str] = frozenset()


TCP_LISTEN = "0A"


def parse_proc_net(text: str, tcp: bool) -> set[int]:
    """Local ports of ``/proc/net/{tcp,tcp6,udp,udp6}`` text: TCP sockets in LISTEN, every UDP socket."""
    ports = set()
    for line in text.splitlines()[1:]:
        cols = line.split()
        if len(cols) < 4 or ":" not in cols[1]:
            continue
        if tcp and cols[3] != TCP_LISTEN:
            continue
        with contextlib.suppress(ValueError):
            ports.add(int(cols[1].rsplit(":", 1)[1], 16))
    return ports


def parse_proc_unix(text: str) -> set[str]:
    """Paths of the bound unix sockets in ``/proc/net/unix`` text (the 8th column, when there is one)."""
    paths = set()
    for line in text.splitlines()[1:]:
        cols = line.split(maxsplit=7)
        if len(cols) == 8 and cols[7].startswith("/"):
            paths.add(cols[7].strip())
    return paths


def instance_free(kind: str, instance: int, net: NetState) -> bool:
    """No port of the instance bound and (PX4) nobody bound to its server socket."""
    tcp, udp = instance_ports(kind, instance)
    if net.tcp.intersection(tcp) or net.udp.intersection(udp):
        return False
    return not (kind == PX4 and str(px4_socket(instance)) in net.unix)


def free_instances(kind: str, net: NetState, skip: Sequence[int] = ()) -> list[int]:
    """Every free instance number of ``kind`` not in ``skip``, lowest first."""
    return [i for i in INSTANCE_RANGE[kind] if i not in skip and instance_free(kind, i, net)]


def choose_instances(kind: str, count: int, net: NetState, skip: Sequence[int] = ()) -> list[int]:
    """The ``count`` lowest free instance numbers not in ``skip``; SitlError when there are fewer."""
    free = free_instances(kind, net, skip)
    if len(free) < count:
        raise SitlError(no_free_message(kind, count, len(free)))
    return free[:count]


def no_free_message(kind: str, count: int, free: int, locked: int = 0) -> str:
    r = INSTANCE_RANGE[kind]
    tcp, udp = instance_ports(kind, r.start)
    ports = ([f"TCP {', '.join(map(str, tcp))}"] if tcp else []) + [f"UDP {', '.join(map(str, udp))}"]
    if kind == PX4:
        ports.append(str(px4_socket(r.start)))
    held = f", {locked} more held by another etc-fleet run" if locked else ""
    return (
        f"{count} {kind} SITL instance(s) needed, {free} free among instances {r.start}..{r.stop - 1}{held} "
        f"(an instance is in use when one of its ports is bound; instance {r.start}: {'; '.join(ports)})"
    )


def net_state() -> NetState:
    """The machine's (this network namespace's) bound ports and unix socket paths, from ``/proc/net``."""

    def read(name: str) -> str:
        try:
            return Path("/proc/net", name).read_text()
        except OSError:
            return ""

    tcp = parse_proc_net(read("tcp"), True) | parse_proc_net(read("tcp6"), True)
    udp = parse_proc_net(read("udp"), False) | parse_proc_net(read("udp6"), False)
    return NetState(frozenset(tcp), frozenset(udp), frozenset(parse_proc_unix(read("unix"))))


# -- install checks -----------------------------------------------------------------------------------
def check_install(kind: str, path: Path | None, defaults: Path | None = None) -> str | None:
    """What is wrong with a kind's install (None: nothing): ArduCopter's binary (and defaults file), or
    PX4's folder (``bin/px4`` executable, ``etc/init.d-posix/rcS``)."""
    if kind == ARDUCOPTER:
        if path is None:
            return "no ArduCopter SITL binary given (--arducopter-bin PATH or ETC_ARDUCOPTER)"
        p = Path(path)
        if not p.is_file():
            return f"ArduCopter SITL binary {p}: no such file"
        if not os.access(p, os.X_OK):
            return f"ArduCopter SITL binary {p}: not executable"
        d = Path(defaults) if defaults is not None else default_defaults(p)
        if not d.is_file():
            how = "" if defaults is not None else " (give --arducopter-defaults PATH)"
            return f"ArduCopter parameter defaults {d}: no such file{how}"
        return None
    if kind == PX4:
        if path is None:
            return "no PX4 SITL folder given (--px4-dir PATH or ETC_PX4)"
        p = Path(path)
        px4 = p / "bin" / "px4"
        if not p.is_dir():
            return f"PX4 SITL folder {p}: no such folder"
        if not px4.is_file():
            return f"PX4 SITL folder {p}: no bin/px4"
        if not os.access(px4, os.X_OK):
            return f"PX4 SITL binary {px4}: not executable"
        if not (p / "etc" / "init.d-posix" / "rcS").is_file():
            return f"PX4 SITL folder {p}: no etc/init.d-posix/rcS"
        return None
    return f"autopilot kind {kind!r}: expected one of {', '.join(KINDS)}"


# -- the shell: reserve, start, wait, stop --------------------------------------------------------------
@dataclass
class InstanceLock:
    """An instance number held by this process (an ``flock`` on its lock file) until :meth:`release`."""

    kind: str
    instance: int
    path: Path
    fd: int | None

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # closing the file drops the flock
            self.fd = None


def lock_dir() -> Path:
    return Path(tempfile.gettempdir()) / f"etc-fleet-sitl-{os.getuid()}"


def _try_lock(kind: str, instance: int, folder: Path) -> InstanceLock | None:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{kind}-{instance}.lock"
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    return InstanceLock(kind, instance, path, fd)


def reserve_instances(kind: str, count: int, folder: Path | None = None) -> list[InstanceLock]:
    """``count`` free instances of ``kind`` (see the module docstring), locked, lowest first; SitlError
    when there are not enough (nothing stays locked then)."""
    folder = folder or lock_dir()
    free = free_instances(kind, net_state())
    held: list[InstanceLock] = []
    locked = 0  # free by their ports, but another launcher holds the lock
    for i in free:
        if len(held) == count:
            break
        lock = _try_lock(kind, i, folder)
        if lock is None:
            locked += 1
        else:
            held.append(lock)
    if len(held) < count:
        for h in held:
            h.release()
        raise SitlError(no_free_message(kind, count, len(held), locked))
    return held


@dataclass
class SitlProcess:
    """A started instance: its spec, process, log and lock."""

    instance: SitlInstance
    spec: LaunchSpec
    child: Child
    lock: InstanceLock | None = None
    cleaned: bool = False

    @property
    def proc(self) -> subprocess.Popen:
        return self.child.proc

    @property
    def log(self) -> Path:
        return self.child.log

    @property
    def pid(self) -> int:
        return self.child.pid

    def tail(self, n: int = 3) -> str:
        return self.child.tail(n)


def px4_commands(px4_dir: Path) -> list[str]:
    """The ``px4-<module>`` names in PX4's ``bin/``."""
    return sorted(p.name for p in (Path(px4_dir) / "bin").glob("px4-*"))


def start(inst: SitlInstance, lock: InstanceLock | None = None) -> SitlProcess:
    """Write the instance's files into its work folder and start it (module docstring); does not wait."""
    cmds = px4_commands(inst.px4_dir) if inst.kind == PX4 else ()
    spec = launch_spec(inst, os.environ, cmds)
    spec.cwd.mkdir(parents=True, exist_ok=True)
    for rel, text in spec.files.items():
        f = spec.cwd / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)
    for rel, target in spec.links.items():
        f = spec.cwd / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        if f.is_symlink() or f.exists():
            f.unlink()
        f.symlink_to(target)
    name = f"autopilot_{inst.sysid}"
    child = start_child(name, spec.argv, spec.cwd / LOG_NAME, env=spec.env, cwd=spec.cwd)
    return SitlProcess(inst, spec, child, lock)


def wait_listening(sp: SitlProcess, timeout_s: float = 30.0) -> None:
    """Wait until the instance has bound its MAVLink port (ArduCopter: TCP 5760 + 10 I listening; PX4: UDP
    14580 + I); SitlError if it exits first or takes longer than ``timeout_s`` wall seconds."""
    i, kind = sp.instance.instance, sp.instance.kind
    deadline = time.monotonic() + timeout_s
    while True:
        net = net_state()
        if (kind == ARDUCOPTER and 5760 + 10 * i in net.tcp) or (kind == PX4 and 14580 + i in net.udp):
            return
        if sp.proc.poll() is not None:
            raise SitlError(
                f"{kind} instance {i} (pid {sp.pid}) exited with code {sp.proc.returncode} before it "
                f"listened: {sp.tail()} (log {sp.log})"
            )
        if time.monotonic() > deadline:
            raise SitlError(
                f"{kind} instance {i} (pid {sp.pid}) not listening after {timeout_s:.0f} s ({sp.log})"
            )
        time.sleep(0.05)


def stop(sp: SitlProcess, grace_s: float = 5.0) -> int:
    """End the instance by pid (SIGTERM to its process group, SIGKILL after ``grace_s``), then
    :func:`cleanup`; returns its exit code."""
    stop_children([sp.child], grace_s)
    cleanup(sp)
    return sp.proc.returncode


def cleanup(sp: SitlProcess) -> None:
    """After the instance exited: remove its PX4 socket file (unless a live process is bound to it) and
    release its lock.  Does nothing while it runs, nor twice."""
    if sp.cleaned or sp.proc.poll() is None:
        return
    sp.cleaned = True
    if sp.instance.kind == PX4:
        sock = px4_socket(sp.instance.instance)
        if str(sock) not in net_state().unix:
            with contextlib.suppress(FileNotFoundError):
                sock.unlink()
    if sp.lock is not None:
        sp.lock.release()
