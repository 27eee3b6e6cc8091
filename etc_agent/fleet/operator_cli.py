"""The operator's commands: ``etc-fleet status`` and ``etc-fleet start`` for a fleet started host by host.

    etc-fleet status --zenoh EP [--allow-non-loopback] (--scenario FILE | --fleet NAME) [--json]
    etc-fleet start  --zenoh EP [--allow-non-loopback] --scenario FILE [--speedup K] [--lead S]
                     [--ready-timeout S] [--wait] [--out DIR] [--view [--view-linger S]]
    (either command: --deploy HOST.toml instead of --zenoh/--scenario/--speedup, see
    etc_agent/fleet/deploy.py;
    --fleet-key-file PATH for a keyed router, else the deployment's security.fleet_key_file;
    --tls-ca/--tls-cert/--tls-key for a secure one, else the monitor's files in security.tls_dir)

Both connect to the fleet's router as a zenoh client on explicit endpoints and watch it with
:class:`network.fleet_monitor.FleetMonitor`: liveliness tokens ``etc/<fleet>/alive/<id>`` say which agents
run, their READY reports (``etc/<fleet>/ready/<id>``) their state, position and pid.

``status`` prints one row per agent (id, alive, state, position ENU, pid, detail), or JSON with ``--json``;
exit 0 when every agent of the scenario is alive, 1 otherwise.

``start`` waits up to ``--ready-timeout`` s for every agent of the scenario to be alive and ``ready``, and
refuses (exit 1, naming each agent and why) when one is missing, not ready or failed.  Otherwise it
announces the mission (:class:`network.mission.MissionAnnouncement`) with ``epoch = now + lead``, where the
lead covers the longest run-up (``wall(runup + 1 s) + 0.3 s`` unless ``--lead`` says more) and ``sent``
is the wall time of sending (for the agents' clock offset check), and prints
``EPOCH <epoch>``.  It stays connected until the epoch (answering agents that query the announcement), or
with ``--wait`` until every agent reports arrived, stopped or failed (or is gone): exit 0 if all arrived.

``--out DIR`` (or ``--view``, whose folder is ``runs/<name>-<time>-<pid>`` without ``--out``) follows the
mission too and keeps it: the logs the agents and the gate send on ``etc/<fleet>/log/*``
(:mod:`network.log_stream`) are copied into DIR as ``etc-fleet run`` lays out its run folder
(:class:`etc_agent.fleet.log_mirror.LogMirror`; with the scenario, ``run.json`` of mode ``hosts`` and the
``epoch``), and once every agent has left (or ``GONE_WAIT_S`` after they are done) DIR gets
``summary.json``, the figures and ``recording.rrd``.  ``--view`` serves the live view of DIR as
``etc-fleet run --view`` does (:mod:`etc_agent.fleet.view`), and after the mission until Ctrl-C or
``--view-linger`` s.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import shutil
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from pathlib import Path

import zenoh

from etc_agent.coordination.agent_core import AgentCore
from etc_agent.fleet.deploy import DeployError, load_deployment, operator_settings
from etc_agent.fleet.log_mirror import LogMirror
from etc_agent.fleet.supervisor import default_out, draw_run_folder, new_run_folder, summarize_run
from etc_agent.fleet.view_flags import VIEW_LOG, add_view_arguments
from network.auth import FleetSecret, client_auth
from network.fleet_monitor import FleetMonitor
from network.mission import AgentStatus, MissionAnnouncement
from network.scenario import Scenario, ScenarioError, load_scenario
from network.tls import add_tls_arguments, tls_from_args
from network.zenoh_config import EndpointError, ZenohSettings

TERMINAL = ("arrived", "stopped", "failed")
GONE_WAIT_S = 20.0  # wall s, after every agent is done, that the logs are followed until the agents exit
LAST_BATCH_WALL_S = 0.5  # wall s for the batches sent as the last agent left
Print = Callable[[str], None]


@dataclass(frozen=True)
class AgentRow:
    id: int
    alive: bool
    state: str  # the last reported state, or "-" when none came
    position_enu: tuple[float, float, float] | None
    pid: int
    detail: str


# -- the functional core ----------------------------------------------------------------------------
def fleet_rows(ids: Iterable[int], alive: Iterable[int], statuses: dict[int, AgentStatus]) -> list[AgentRow]:
    """One row per expected id and per id seen alive or reporting, sorted by id."""
    alive = set(alive)
    rows = []
    for i in sorted(set(ids) | alive | set(statuses)):
        st = statuses.get(i)
        rows.append(
            AgentRow(
                i,
                i in alive,
                st.state if st else "-",
                st.position_enu if st else None,
                st.pid if st else 0,
                st.detail if st else "",
            )
        )
    return rows


def readiness_problems(rows: list[AgentRow], ids: Iterable[int]) -> list[str]:
    """Why the fleet may not start, one line per agent (empty: every expected agent alive and ready)."""
    by_id = {r.id: r for r in rows}
    problems = []
    for i in sorted(ids):
        r = by_id.get(i)
        if r is None or not r.alive:
            problems.append(
                f"agent {i}: not alive (no liveliness token: not started, crashed or unreachable)"
            )
        elif r.state != "ready":
            why = f" ({r.detail})" if r.detail else ""
            problems.append(f"agent {i}: state {r.state}{why}, not ready")
    return problems


def start_lead(sc: Scenario, speedup: float, lead_s: float | None) -> float:
    """Wall seconds from the announcement to mission time 0: long enough for the longest run-up."""
    runup = max(AgentCore(sc, vid).runup.duration for vid in sc.ids)
    need = (runup + 1.0) / speedup + 0.3
    if lead_s is None:
        return need
    if lead_s < runup / speedup + 0.3:
        raise ValueError(
            f"--lead {lead_s} s is shorter than the run-up ({runup:.2f} mission s = "
            f"{runup / speedup:.2f} wall s at this speedup) plus 0.3 s"
        )
    return lead_s


def finished(rows: list[AgentRow], ids: Iterable[int]) -> bool:
    """Every expected agent has reported a terminal state or is gone."""
    by_id = {r.id: r for r in rows}
    return all(i in by_id and (by_id[i].state in TERMINAL or not by_id[i].alive) for i in ids)


def format_table(rows: list[AgentRow]) -> str:
    lines = [f"{'id':>4}  {'alive':5}  {'state':8}  {'position ENU (m)':26}  {'pid':>7}  detail"]
    for r in rows:
        pos = "-" if r.position_enu is None else "({:.1f}, {:.1f}, {:.1f})".format(*r.position_enu)
        lines.append(
            f"{r.id:>4}  {'yes' if r.alive else 'NO':5}  {r.state:8}  {pos:26}  {r.pid or '-':>7}  {r.detail}"
        )
    return "\n".join(lines)


# -- the shell --------------------------------------------------------------------------------------
def _rows(mon: FleetMonitor, ids: Iterable[int]) -> list[AgentRow]:
    return fleet_rows(ids, mon.alive(), mon.statuses())


def status(
    settings: ZenohSettings, fleet: str, ids: Iterable[int] = (), settle_s: float = 1.0
) -> list[AgentRow]:
    """The fleet's agents as the router sees them after ``settle_s`` wall seconds of listening."""
    with FleetMonitor(fleet, settings) as mon:
        mon.wait_for(ids, "ready", timeout=settle_s)
        if not ids:
            time.sleep(settle_s)
        return _rows(mon, ids)


@dataclass(frozen=True)
class Follow:
    """What ``start --wait`` keeps of the mission besides its exit code: the fleet's logs in ``folder``
    (module docstring), served live in the view when ``view`` (``linger``: as ``--view-linger``)."""

    folder: Path
    view: bool = False
    linger: float | None = None


def start(
    settings: ZenohSettings,
    sc: Scenario,
    speedup: float = 1.0,
    lead_s: float | None = None,
    ready_timeout_s: float = 10.0,
    wait: bool = False,
    out: Print = print,
    follow: Follow | None = None,
) -> int:
    """Check readiness, announce the start, follow it (``wait``, and ``follow``); returns the exit code
    (see module doc)."""
    if follow is None:
        return _start(settings, sc, speedup, lead_s, ready_timeout_s, wait, out)
    folder = follow.folder
    created = write_run_info(folder, sc, speedup, settings)
    mirror = LogMirror(folder, sc.ids)
    live = None
    code: int | None = None  # None: interrupted
    try:
        if follow.view:
            from etc_agent.fleet.view import LiveView

            live = LiveView(folder, follow.linger)
        code = _start(settings, sc, speedup, lead_s, ready_timeout_s, True, out, mirror)
    finally:
        mirror.close()
        try:
            if mirror.epoch is not None:
                failures = [] if code == 0 else ["interrupted" if code is None else "not every agent arrived"]
                finish_folder(folder, sc, mirror, out, failures)
                if live is not None:
                    live.hold()
        finally:
            if live is not None:
                live.close()
            if mirror.epoch is None:  # refused: nothing flew, and the folder is free for the next try
                discard_run_folder(folder, created, mirror)
    return code


def _start(
    settings: ZenohSettings,
    sc: Scenario,
    speedup: float,
    lead_s: float | None,
    ready_timeout_s: float,
    wait: bool,
    out: Print,
    mirror: LogMirror | None = None,
) -> int:
    lead = start_lead(sc, speedup, lead_s)
    ids = sc.ids
    with FleetMonitor(sc.fleet, settings) as mon:
        if mirror is not None:
            mon.follow_logs(mirror.take)
        deadline = time.monotonic() + ready_timeout_s
        while True:
            missing = mon.wait_for(ids, "ready", timeout=min(0.5, max(0.0, deadline - time.monotonic())))
            rows = _rows(mon, ids)
            failed = [r for r in rows if r.id in ids and r.state == "failed"]
            if not missing or failed or time.monotonic() >= deadline:
                break
        problems = readiness_problems(rows, ids)
        if problems:
            out(f"refusing to start fleet {sc.fleet}:")
            for p in problems:
                out(f"  {p}")
            out(format_table(rows))
            return 1
        epoch = time.time() + lead
        m = MissionAnnouncement(sc.fleet, epoch, speedup, sc.t_f, sent=time.time())
        mon.announce(m)
        if mirror is not None:
            mirror.mark_start(epoch)
        when = time.strftime("%H:%M:%S", time.localtime(epoch)) + f".{int(epoch % 1 * 1000):03d}"
        out(f"EPOCH {epoch:.6f}")
        out(
            f"fleet {sc.fleet}: {len(ids)} agents ready; mission time 0 at {when} "
            f"(in {lead:.2f} s), speedup {speedup:g}"
        )
        if not wait:
            time.sleep(max(0.0, epoch - time.time()))
            return 0
        code = _follow(mon, sc, m, out)
        if mirror is not None:  # the agents fly on past the arrival: their logs end when they do
            _wait_gone(mon, ids, time.monotonic() + GONE_WAIT_S)
        return code


def _wait_gone(mon: FleetMonitor, ids: Iterable[int], deadline: float) -> None:
    while set(ids) & mon.alive() and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(LAST_BATCH_WALL_S)


def write_run_info(folder: Path, sc: Scenario, speedup: float, settings: ZenohSettings) -> bool:
    """The run folder of a followed fleet: its scenario and run.json (mode ``hosts``), before any log;
    True if it made the folder."""
    created = not folder.exists()
    new_run_folder(folder)
    (folder / "epoch").unlink(missing_ok=True)
    (folder / "scenario.toml").write_text(Path(sc.path).read_text())
    info = {"mode": "hosts", "fleet": sc.fleet, "speedup": speedup, "zenoh_endpoint": settings.connect[0]}
    (folder / "run.json").write_text(json.dumps(info, indent=2))
    return created


def discard_run_folder(folder: Path, created: bool, mirror: LogMirror) -> None:
    """What a refused start wrote: the folder if it made it, else its files in it."""
    if created:
        shutil.rmtree(folder, ignore_errors=True)
        return
    for path in [*mirror.paths.values(), folder / "scenario.toml", folder / "run.json", VIEW_LOG]:
        (folder / path).unlink(missing_ok=True)
    for sub in ("gate", "logs"):
        with contextlib.suppress(OSError):  # only if empty: nothing of anyone else's goes
            (folder / sub).rmdir()


def finish_folder(folder: Path, sc: Scenario, mirror: LogMirror, out: Print, failures: list[str]) -> None:
    """After the mission: summary.json, the figures and recording.rrd, all from the copied logs (what
    cannot be written is said, never raised: the copied logs are the record)."""
    extra = {"mode": "hosts", "failures": failures, "logs_received": dict(mirror.counts)}
    try:
        draw_run_folder(folder, summarize_run(folder, sc, extra))
    except (OSError, ValueError) as exc:
        out(f"run folder {folder}: the summary could not be written: {exc}")
        return
    out(f"run folder {folder}: the fleet's logs, summary.json, figures, recording.rrd")


def _follow(mon: FleetMonitor, sc: Scenario, m: MissionAnnouncement, out: Print) -> int:
    ids = sc.ids
    deadline = m.epoch + (sc.t_f + 30.0) / m.speedup
    last: dict[int, tuple[bool, str]] = {}
    rows = _rows(mon, ids)
    while time.time() < deadline:
        rows = _rows(mon, ids)
        for r in rows:
            if last.get(r.id) != (r.alive, r.state):
                last[r.id] = (r.alive, r.state)
                gone = "" if r.alive else " (gone)"
                out(f"t = {m.clock().now():7.2f} s  agent {r.id}: {r.state}{gone} {r.detail}".rstrip())
        if time.time() > m.epoch and finished(rows, ids):
            break
        time.sleep(0.2)
    out(format_table(rows))
    arrived = [r.id for r in rows if r.id in ids and r.state == "arrived"]
    if len(arrived) == len(ids):
        out(f"all {len(ids)} agents arrived")
        return 0
    out(f"not arrived: {[i for i in ids if i not in arrived]}")
    return 1


def add_operator_commands(sub: argparse._SubParsersAction) -> None:
    """The ``status`` and ``start`` subcommands (of ``etc-fleet``), on the subparsers ``sub``."""
    for name, text in (
        ("status", "list the agents alive and their reports"),
        ("start", "check and announce"),
    ):
        s = sub.add_parser(name, help=text)
        s.add_argument("--deploy", type=Path, help="a deployment file (zenoh endpoints, scenario, speedup)")
        s.add_argument("--zenoh", action="append", default=[], help="router endpoint (repeatable)")
        s.add_argument("--allow-non-loopback", action="store_true", help="allow a router on another host")
        s.add_argument("--scenario", type=Path, help="the fleet's scenario (its agents are expected)")
        s.add_argument(
            "--fleet-key-file", type=Path, help="the fleet key (default: the deployment's, if any)"
        )
        add_tls_arguments(s, "the operator (common name monitor; default: the deployment's tls_dir)")
    st = sub.choices["status"]
    st.add_argument("--fleet", help="fleet name (when no scenario is given)")
    st.add_argument("--json", action="store_true", help="print JSON instead of a table")
    st.add_argument("--settle", type=float, default=1.0, help="wall s to listen before printing")
    sa = sub.choices["start"]
    sa.add_argument("--speedup", type=float, default=None, help="mission s per wall s (default 1)")
    sa.add_argument("--lead", type=float, default=None, help="wall s from the announcement to mission t = 0")
    sa.add_argument("--ready-timeout", type=float, default=10.0, help="wall s to wait for every agent ready")
    sa.add_argument("--wait", action="store_true", help="follow the mission until every agent is done")
    sa.add_argument(
        "--out",
        type=Path,
        default=None,
        help="keep the fleet's logs here, with summary, figures and recording (implies --wait)",
    )
    add_view_arguments(sa, "the live 3-D view", " (implies --wait; its folder: --out, else runs/...)")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="etc-fleet", description="Watch and start a fleet deployed host by host."
    )
    add_operator_commands(p.add_subparsers(dest="cmd", required=True))
    return p


def _resolve(args: argparse.Namespace) -> tuple[ZenohSettings, Scenario | None, float]:
    if args.deploy is not None:
        d = load_deployment(args.deploy)
        settings = operator_settings(d, args.fleet_key_file, tls_from_args(args))
        return settings, d.scenario, getattr(args, "speedup", None) or d.speedup
    if not args.zenoh:
        raise EndpointError("give --zenoh ENDPOINT (the fleet's router) or --deploy FILE")
    settings = ZenohSettings(
        "client",
        connect=tuple(args.zenoh),
        allow_non_loopback=args.allow_non_loopback,
        auth=client_auth(FleetSecret.load(args.fleet_key_file)),
        tls=None if (tls := tls_from_args(args)) is None else tls.zenoh(),
    )
    settings.validated()
    sc = load_scenario(args.scenario) if args.scenario is not None else None
    return settings, sc, getattr(args, "speedup", None) or 1.0


def main(argv: list[str] | None = None) -> int:
    return run_operator(build_parser().parse_args(argv))


def run_operator(args: argparse.Namespace) -> int:
    """``etc-fleet status`` / ``etc-fleet start`` from parsed arguments."""
    try:
        settings, sc, speedup = _resolve(args)
        if sc is None and (args.cmd == "start" or not args.fleet):
            raise ValueError(
                "give --scenario FILE (or --deploy FILE)"
                + ("" if args.cmd == "start" else " or --fleet NAME")
            )
        if args.cmd == "start":
            follow = None
            if args.out is not None or args.view:
                follow = Follow(args.out or default_out(sc), args.view, args.view_linger)
            return start(settings, sc, speedup, args.lead, args.ready_timeout, args.wait, _print, follow)
        fleet = sc.fleet if sc is not None else args.fleet
        ids = sc.ids if sc is not None else ()
        rows = status(settings, fleet, ids, args.settle)
    except (DeployError, ScenarioError, EndpointError, ValueError) as exc:
        print(f"etc-fleet {args.cmd}: {exc}", file=sys.stderr)
        return 2
    except zenoh.ZError as exc:
        eps = ", ".join(settings.connect)
        print(
            f"etc-fleet {args.cmd}: cannot join the fleet's router at {eps} "
            f"(is it up? the right fleet key?): {exc}",
            file=sys.stderr,
        )
        return 1
    if args.json:
        print(json.dumps({"fleet": fleet, "agents": [asdict(r) for r in rows]}, indent=1))
    else:
        print(f"fleet {fleet}")
        print(format_table(rows))
    return 0 if all(r.alive for r in rows if r.id in ids) else 1


def _print(line: str) -> None:
    print(line, flush=True)


if __name__ == "__main__":
    sys.exit(main())
