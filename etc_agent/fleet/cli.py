"""``etc-fleet``: run a fleet, redraw a run's figures.

etc-fleet run SCENARIO [--speedup K] [--comm etc|periodic:HZ] [--inprocess] [--out DIR]
              [--vehicles bundled|external|arducopter|px4] [--vehicle-urls URL,URL,...]
              [--arducopter-bin PATH] [--arducopter-defaults PATH] [--px4-dir PATH] [--origin LAT,LON,ALT]
              [--personality ardupilot|px4] [--regulation K] [--threshold C1] [--margin S]
              [--refresh S] [--restart-agents] [--restart-gate] [--ready-timeout S]
              [--fleet-key-file PATH] [--secure] [--feedforward pace|full|none]
              [--view [--view-linger S]]
etc-fleet report DIR [--view [--view-linger S]]
etc-fleet status [--deploy FILE | --zenoh ENDPOINT --scenario FILE | --fleet NAME] [--json]
etc-fleet start  [--deploy FILE | --zenoh ENDPOINT --scenario FILE] [--lead S] [--wait]
etc-fleet host   DEPLOY.toml            (what this host's deployment file lists: agent, gate or both)
etc-fleet certs  SCENARIO --out DIR [--gate-host IP ...] [--days D]   (a fleet's certificates: tls_dir)
(``host``, ``status`` and ``start`` are for a fleet deployed host by host: :mod:`etc_agent.fleet.host_cli`,
:mod:`etc_agent.fleet.operator_cli`.)

``--vehicles``: ``bundled`` (default) starts the bundled SITL vehicles (``--personality``, ``--ekf-delay``);
``external`` flies ``--vehicle-urls`` (else the scenario's ``mavlink``); ``arducopter`` / ``px4`` start one
real autopilot SITL instance per vehicle (:mod:`etc_agent.fleet.autopilot_sitl`) from ``--arducopter-bin``
(default: env ETC_ARDUCOPTER; ``--arducopter-defaults``, default copter.parm beside it) or ``--px4-dir``
(default: env ETC_PX4, the folder holding bin/px4 and etc/), booted at the origin.

``--secure``: zenoh mutual TLS with a fresh CA and a certificate per process, the router's access control
by certificate, and MAVLink 2 signing on the bundled vehicles (:mod:`etc_agent.fleet.supervisor`,
docs/reference/security.md).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from etc_agent.coordination.setpoint_limits import FEEDFORWARD_MODES
from etc_agent.coordination.trigger import parse_comm
from etc_agent.fleet.operator_cli import add_operator_commands, run_operator
from etc_agent.fleet.supervisor import (
    VEHICLES,
    FleetOptions,
    autopilot_sitl,
    default_out,
    holds_a_run,
    run_fleet,
)
from etc_agent.fleet.sweep import add_sweep_commands, run_command
from etc_agent.fleet.view_flags import add_view_arguments
from network import diagnostics
from network.auth import FleetSecret
from network.cli_args import CliParser, Triple, nonneg, positive
from network.scenario import ScenarioError, load_scenario
from network.tls import DEFAULT_DAYS, TlsError, issue_fleet_certificates
from sitl_vehicle.autopilot.flight_models import MODELS, flight_model


def build_parser() -> argparse.ArgumentParser:
    p = CliParser(prog="etc-fleet", description="Event-triggered coordinated fleet.")
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="fly a scenario")
    r.add_argument("scenario")
    r.add_argument("--speedup", type=positive, default=1.0, help="mission seconds per wall second")
    r.add_argument("--comm", default="etc", help="etc (default) or periodic:HZ")
    r.add_argument("--inprocess", action="store_true", help="same cores, one process, virtual clock")
    r.add_argument("--out", type=Path, default=None, help="run folder (default runs/<name>-<time>-<pid>)")
    r.add_argument(
        "--vehicles",
        choices=VEHICLES,
        default="bundled",
        help="what the agents fly: the bundled SITL, --vehicle-urls, or an ArduCopter / PX4 SITL per vehicle",
    )
    r.add_argument("--vehicle-urls", default=None, help="MAVLink URLs, comma-separated, in vehicle id order")
    r.add_argument(
        "--origin",
        type=Triple("LAT,LON,ALT"),
        default=None,
        metavar="LAT,LON,ALT",
        help="override the scenario's geodetic origin",
    )
    r.add_argument(
        "--arducopter-bin",
        type=Path,
        default=None,
        metavar="PATH",
        help="--vehicles arducopter: its SITL binary ($ETC_ARDUCOPTER)",
    )
    r.add_argument(
        "--arducopter-defaults",
        type=Path,
        default=None,
        metavar="PATH",
        help="ArduCopter parameter defaults (copter.parm beside it)",
    )
    r.add_argument(
        "--px4-dir",
        type=Path,
        default=None,
        metavar="PATH",
        help="--vehicles px4: the folder of bin/px4 and etc/ ($ETC_PX4)",
    )
    r.add_argument("--personality", choices=("ardupilot", "px4"), default="ardupilot", help="bundled SITL")
    r.add_argument(
        "--controller",
        choices=tuple(MODELS),
        default=None,
        help="the bundled vehicles' flight model: arducopter, ArduCopter's GUIDED control (the ardupilot"
        " default); px4, PX4's position control and estimator on PX4 SIH's airframe (the px4 default); ideal,"
        " a tight cascade that tracks within centimetres",
    )
    r.add_argument("--regulation", type=float, default=None, metavar="K", help="override regulation_k")
    r.add_argument("--threshold", type=positive, default=None, metavar="C1", help="override threshold c1")
    r.add_argument("--margin", type=float, default=2.0, help="mission seconds flown after t_f")
    r.add_argument("--ekf-delay", type=float, default=2.0, help="bundled SITL: simulated s until armable")
    r.add_argument(
        "--refresh",
        type=nonneg,
        default=0.0,
        help="robust mode: resend the latest sample on an active out-edge S s after its last send (0: off)",
    )
    r.add_argument(
        "--feedforward",
        choices=FEEDFORWARD_MODES,
        default="pace",
        help="what of the law's gamma'' the acceleration setpoints feed forward (pace: without alpha)",
    )
    r.add_argument("--restart-agents", action="store_true", help="restart a crashed agent (it rejoins)")
    r.add_argument("--restart-gate", action="store_true", help="restart a crashed gate on the same endpoint")
    r.add_argument(
        "--ready-timeout", type=positive, default=600.0, help="mission s for every agent to report ready"
    )
    r.add_argument(
        "--fleet-key-file",
        type=Path,
        default=None,
        help="fleet key: the gate admits and forwards only the fleet's sessions and packets",
    )
    r.add_argument(
        "--secure",
        action="store_true",
        help="zenoh mutual TLS + access control by certificate, MAVLink signing on the bundled vehicles",
    )
    r.add_argument("--no-figures", action="store_true")
    r.add_argument("--quiet", action="store_true", help="no live progress")
    rep = sub.add_parser("report", help="redraw a run folder's figures from its logs")
    rep.add_argument("dir", type=Path)
    add_view_arguments(r, "the live 3-D view")
    add_view_arguments(rep, "a replay of the run")
    add_operator_commands(sub)
    add_sweep_commands(sub)
    ce = sub.add_parser("certs", help="issue a fleet's CA and certificates (gate, monitor, one per agent)")
    ce.add_argument("scenario")
    ce.add_argument("--out", type=Path, required=True, help="folder to write (a deployment's tls_dir)")
    ce.add_argument(
        "--gate-host",
        action="append",
        default=None,
        metavar="IP",
        help="an address the agents reach the gate at (repeatable; default 127.0.0.1)",
    )
    ce.add_argument("--days", type=positive, default=DEFAULT_DAYS, help="validity in days")
    h = sub.add_parser("host", help="run this host's part of a fleet deployed host by host")
    h.add_argument("deploy", type=Path, help="this host's deployment file")
    for sp in (r, h):
        diagnostics.add_log_level(sp)
    return p


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    diagnostics.setup("fleet", f"etc-fleet {args.cmd}", getattr(args, "log_level", "info"))
    if args.cmd == "report":
        if args.view:
            from etc_agent.fleet.view import replay

            return replay(args.dir, args.view_linger)
        from etc_agent.fleet.report import main as report_main

        return report_main([str(args.dir)])
    if args.cmd in ("status", "start"):
        return run_operator(args)
    if args.cmd in ("sweep", "sweep-plot"):
        return run_command(args)
    if args.cmd == "certs":
        try:
            ids = load_scenario(args.scenario).ids
            files = issue_fleet_certificates(args.out, ids, tuple(args.gate_host or ["127.0.0.1"]), args.days)
        except (ScenarioError, TlsError) as exc:
            print(f"etc-fleet: {exc}", file=sys.stderr)
            return 2
        print(f"{args.out}: ca.pem and {', '.join(files)} (give each host ca.pem and its own files)")
        return 0
    if args.cmd == "host":
        from etc_agent.fleet.host_cli import run_host

        return run_host(args.deploy, args.log_level)
    try:
        sc = load_scenario(args.scenario)
        parse_comm(args.comm, sc.coordination.threshold)
        FleetSecret.load(args.fleet_key_file)  # a bad key file: KeyFileError (a ValueError)
    except (ScenarioError, ValueError) as exc:
        print(f"etc-fleet: {exc}", file=sys.stderr)
        return 2
    try:
        flight_model(args.controller, args.personality)
    except ValueError as exc:
        ap.error(f"--controller: {exc}")
    if args.out is not None and holds_a_run(Path(args.out)):
        ap.error(f"--out {args.out} already holds a run: give another folder or remove it")
    if args.regulation is not None and not args.regulation >= 0:
        ap.error(f"--regulation {args.regulation}: must be >= 0")
    if not args.margin >= 0:
        ap.error(f"--margin {args.margin}: must be >= 0 s")
    urls = None
    if args.vehicles == "external":
        urls = args.vehicle_urls.split(",") if args.vehicle_urls else [v.mavlink for v in sc.vehicles]
        if len(urls) != sc.n or not all(urls):
            ap.error(f"--vehicles external needs {sc.n} MAVLink URLs (--vehicle-urls or vehicles.mavlink)")
    elif args.vehicle_urls:
        ap.error("--vehicle-urls needs --vehicles external")
    if args.secure and args.inprocess:
        ap.error("--secure protects the links between processes; --inprocess has none")
    if args.inprocess and urls is not None:
        ap.error("--inprocess flies the bundled vehicle cores; it cannot fly external vehicles")
    for flag, kind in (
        ("arducopter_bin", "arducopter"),
        ("arducopter_defaults", "arducopter"),
        ("px4_dir", "px4"),
    ):
        if getattr(args, flag) is not None and args.vehicles != kind:
            ap.error(f"--{flag.replace('_', '-')} needs --vehicles {kind}")
    arducopter_bin, px4_dir = args.arducopter_bin, args.px4_dir
    if args.vehicles in autopilot_sitl.KINDS:
        if args.inprocess:
            ap.error(
                f"--inprocess flies the bundled vehicle cores; it cannot start --vehicles {args.vehicles}"
            )
        if args.vehicles == "arducopter":
            env = os.environ.get("ETC_ARDUCOPTER")
            arducopter_bin = arducopter_bin or (Path(env) if env else None)
            install = arducopter_bin
        else:
            env = os.environ.get("ETC_PX4")
            px4_dir = px4_dir or (Path(env) if env else None)
            install = px4_dir
        problem = autopilot_sitl.check_install(args.vehicles, install, args.arducopter_defaults)
        if problem is not None:
            ap.error(f"--vehicles {args.vehicles}: {problem}")
    out = args.out or default_out(sc)
    view = None
    if args.view:
        from etc_agent.fleet.view import LiveView

        view = LiveView(out, args.view_linger)
    opts = FleetOptions(
        scenario=Path(args.scenario),
        speedup=args.speedup,
        comm=args.comm,
        out=out,
        inprocess=args.inprocess,
        vehicle_urls=urls,
        origin=args.origin,
        personality=args.personality,
        controller=args.controller,
        margin=args.margin,
        ekf_delay=args.ekf_delay,
        regulation=args.regulation,
        threshold=args.threshold,
        figures=not args.no_figures,
        progress=not args.quiet,
        refresh=args.refresh,
        feedforward=args.feedforward,
        restart_agents=args.restart_agents,
        restart_gate=args.restart_gate,
        ready_timeout=args.ready_timeout,
        fleet_key_file=args.fleet_key_file,
        vehicles=args.vehicles,
        arducopter_bin=arducopter_bin,
        arducopter_defaults=args.arducopter_defaults,
        px4_dir=px4_dir,
        log_level=args.log_level,
        secure=args.secure,
        run_info=view.run_info if view else {},
    )
    try:
        return _run_and_print(opts, view)
    finally:
        if view:
            view.close()


def _run_and_print(opts: FleetOptions, view) -> int:
    out, summary = run_fleet(opts)
    keys = (
        "arrival_s",
        "arrival_spread_s",
        "mean_arrival_minus_tf_s",
        "events",
        "transmissions",
        "deliveries",
        "max_gamma_spread_after_10s",
        "min_separation_m",
        "rejected_packets",
        "acl_refused",
        "mission_wall_s",
        "restarts",
        "interrupted",
        "failures",
    )
    print(json.dumps({k: summary.get(k) for k in keys}, indent=1))
    print(f"run folder: {out}")
    if view:
        view.hold()
    return 1 if summary.get("failures") else 0


if __name__ == "__main__":
    sys.exit(main())
