"""Real ``sitl-vehicle`` and ``etc-gate`` processes on loopback (started with :mod:`etc_agent.fleet.child`,
as the launcher starts them), one real autopilot SITL instance (:func:`autopilot_instance`), and a pymavlink
ground station to talk to the vehicle.

Every process is ended by its pid when its ``with`` block ends, whatever the block does.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from etc_agent.fleet import autopilot_sitl
from etc_agent.fleet.child import Child, running, stop_children
from network.zenoh_config import free_tcp_port

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

_M = mavutil.mavlink
#: SET_POSITION_TARGET_LOCAL_NED type_mask of a ground station's hold setpoints: position and velocity
#: used; acceleration, yaw and yaw rate ignored.
POS_VEL_MASK = (
    _M.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | _M.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | _M.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | _M.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    | _M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)


def send_hold(m: mavutil.mavfile, north: float = 0.0, east: float = 0.0, down: float = -5.0) -> None:
    """A position + zero-velocity setpoint (local NED, metres) to the vehicle's autopilot component."""
    m.mav.set_position_target_local_ned_send(
        0, m.target_system, _M.MAV_COMP_ID_AUTOPILOT1, _M.MAV_FRAME_LOCAL_NED, POS_VEL_MASK,
        north, east, down, 0, 0, 0, 0, 0, 0, 0, 0,
    )  # fmt: skip


SITL = [sys.executable, "-m", "sitl_vehicle.process.cli"]


@dataclass
class SitlProcess:
    child: Child
    port: int
    args: list[str]
    gcs: list[str]  # its ground-station links (pymavlink URLs)

    @property
    def proc(self) -> subprocess.Popen:
        return self.child.proc

    def exit_summary(self, timeout: float = 10.0) -> str:
        """SIGTERM the process and return its ``EXIT {...}`` line."""
        stop_children([self.child], timeout)
        lines = [ln for ln in self.child.output().splitlines() if ln.startswith("EXIT ")]
        return lines[-1] if lines else ""


@contextlib.contextmanager
def sitl_process(*extra: str, tmp: Path | None = None) -> Iterator[SitlProcess]:
    """Start ``sitl-vehicle --port 0 --udp none ...extra`` (every port a free one, no UDP ground-station
    link unless ``extra`` asks for one: many of them at once send nothing to 14550; output in ``tmp`` or a
    fresh temporary folder), wait for READY, yield; ended by pid at the end."""
    args = [*SITL, "--port", "0", "--udp", "none", *extra]
    log = Path(tmp or tempfile.mkdtemp(prefix="sitl-")) / "sitl_vehicle.log"
    with running("sitl-vehicle", args, log) as (child, where):
        if not where.startswith("tcp:127.0.0.1:"):
            raise RuntimeError(f"sitl-vehicle did not start: READY {where!r}")
        gcs = child.wait_line("GCS", 1.0).split()
        yield SitlProcess(child, int(where.rsplit(":", 1)[1]), args, gcs)


@contextlib.contextmanager
def gate_process(
    scenario: Path, tmp: Path, *extra: str, port: int | None = None, proto: str = "tcp"
) -> Iterator[tuple[Child, str]]:
    """``etc-gate`` for ``scenario`` on loopback ``port`` (a free one by default) over ``proto`` (``tls``
    with the ``--tls-*`` flags in ``extra``) with ``extra`` flags; its output in ``tmp/gate_process.log``
    and, for a keyed gate, its usrpwd dictionary under ``tmp``.  Yields (child, endpoint) once READY; ended
    by pid at the end."""
    ep = f"{proto}/127.0.0.1:{port or free_tcp_port()}"
    cmd = [
        sys.executable,
        "-u",
        "-m",
        "network.gate.cli",
        "--scenario",
        str(scenario),
        "--listen",
        ep,
        *extra,
    ]
    env = {**os.environ, "TMPDIR": str(tmp)}
    with running("gate", cmd, tmp / "gate_process.log", env=env) as (child, where):
        assert where == ep, (where, child.tail())
        yield child, ep


def connect(port: int, timeout: float = 10.0) -> mavutil.mavfile:
    """A pymavlink GCS (sysid 255) connected over TCP, after the vehicle's first heartbeat."""
    m = mavutil.mavlink_connection(
        f"tcp:127.0.0.1:{port}",
        source_system=255,
        source_component=mavutil.mavlink.MAV_COMP_ID_MISSIONPLANNER,
    )
    if m.wait_heartbeat(timeout=timeout) is None:
        raise TimeoutError("no heartbeat")
    return m


def command(m: mavutil.mavfile, cmd: int, *params: float, timeout: float = 3.0) -> int:
    """COMMAND_LONG and the result of its COMMAND_ACK."""
    p = list(params) + [0.0] * (7 - len(params))
    m.mav.command_long_send(m.target_system, 1, cmd, 0, *p)
    deadline = time.time() + timeout
    while time.time() < deadline:
        ack = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=max(deadline - time.time(), 0.01))
        if ack is not None and ack.command == cmd:
            return ack.result
    raise TimeoutError(f"no COMMAND_ACK for {cmd}")


def retry_command(
    m: mavutil.mavfile, cmd: int, *params: float, attempts: int = 100, pause: float = 0.1
) -> int:
    """Repeat a command until it is accepted (as clients do while the EKF is not ready)."""
    result = -1
    for _ in range(attempts):
        result = command(m, cmd, *params)
        if result == 0:
            return 0
        time.sleep(pause)
    return result


def set_interval(m: mavutil.mavfile, msg_id: int, hz: float) -> int:
    return command(m, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)


def latest(m: mavutil.mavfile, msg_type: str, timeout: float = 2.0):
    """Drain the input and return the newest message of ``msg_type`` (waiting for one if needed)."""
    msg = None
    while True:
        nxt = m.recv_match(type=msg_type, blocking=False)
        if nxt is None:
            break
        msg = nxt
    return msg if msg is not None else m.recv_match(type=msg_type, blocking=True, timeout=timeout)


def wait_for(m: mavutil.mavfile, predicate, msg_type: str, timeout: float):
    """First ``msg_type`` message satisfying ``predicate`` within ``timeout`` wall seconds, else None."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        msg = m.recv_match(type=msg_type, blocking=True, timeout=max(deadline - time.time(), 0.01))
        if msg is not None and predicate(msg):
            return msg
    return None


@contextlib.contextmanager
def autopilot_instance(
    kind: str,
    install: Path,
    speedup: float,
    home: tuple[float, float, float],
    sysid: int = 1,
    logs_to: Path | None = None,
) -> Iterator[str]:
    """One real autopilot SITL instance (``kind`` of :mod:`etc_agent.fleet.autopilot_sitl`: ArduCopter
    from its binary, ``copter.parm`` beside it; PX4 from its folder) on a free instance number, booted at
    ``home``, in a temporary work folder (removed at the end), as ``etc-fleet run --vehicles KIND``
    starts it; yields its MAVLink URL once it listens; ended by pid at the end.  With ``logs_to``, the
    flight logs it wrote (PX4's ULog files) are copied into that folder once it has stopped."""
    problem = autopilot_sitl.check_install(kind, install)
    if problem:
        raise autopilot_sitl.SitlError(problem)
    where = {"binary": install} if kind == autopilot_sitl.ARDUCOPTER else {"px4_dir": install}
    with tempfile.TemporaryDirectory(prefix=f"{kind}-sitl-") as work:
        (lock,) = autopilot_sitl.reserve_instances(kind, 1)
        try:
            inst = autopilot_sitl.SitlInstance(kind, lock.instance, sysid, speedup, home, Path(work), **where)
            sp = autopilot_sitl.start(inst, lock)
        except BaseException:
            lock.release()
            raise
        try:
            autopilot_sitl.wait_listening(sp)
            yield sp.spec.url
        finally:
            autopilot_sitl.stop(sp)
            if logs_to is not None:
                logs_to.mkdir(parents=True, exist_ok=True)
                for log in sorted(Path(work).rglob("*.ulg")):
                    shutil.copyfile(log, logs_to / log.name)
