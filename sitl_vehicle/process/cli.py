"""``sitl-vehicle``: one simulated quadrotor behind a MAVLink endpoint, like an ArduPilot SITL instance.

    sitl-vehicle --instance I [--personality ardupilot|px4] [--speedup K] [--epoch WALL_S]
                 [--home LAT,LON,ALT | --home-enu E,N,U --origin LAT,LON,ALT | --scenario FILE --id N]
                 [--port P] [--gcs-ports P1,P2|none] [--udp PORT|none] [--udp-bind PORT] [--sysid S]
                 [--client-buffer BYTES] [--max-clients N] [--ekf-delay S] [--tlog PATH] [--status PATH]
                 [--signing-key-file PATH]

MAVLink on 127.0.0.1 only, as ArduCopter SITL and PX4 SITL offer it (``sitl_vehicle.process.endpoint``):
TCP 5760+10*I for the agent (``--port`` overrides; 0 picks a free port), TCP ``--gcs-ports`` for ground
stations (default port+2 and port+3, ArduCopter SITL's 5762 and 5763+10*I; free ones with ``--port 0``),
each its own channel with its own stream rates, and several clients on each.  The PX4 personality also
sends its ground-station link to udp 127.0.0.1:14550 (``--udp``; ``none`` turns it off) from udp
18570+I (``--udp-bind``; a free port with ``--port 0``), as PX4 SITL does; ``--udp PORT`` gives the
ArduPilot personality one too.  Prints ``GCS <url> ...`` (the ground-station links, pymavlink URLs),
then ``READY tcp:127.0.0.1:PORT`` once listening, and at exit one ``EXIT {...}`` JSON line with the
achieved real-time factor and the counters.  SIGTERM/SIGINT exit cleanly (tlog flushed).

With ``--scenario``: home = the vehicle's trajectory start + initial_offset, projected to the ground
(ENU z = 0), or ``--home-enu`` (``etc-fleet run`` gives each vehicle its ground point, from which the
fleet takes off at once), converted with the scenario origin (or ``--origin``); system id = the vehicle
id; wind from the scenario.

With ``--signing-key-file`` (32 bytes, raw or 64 hex digits): MAVLink 2 signing on every link; unsigned
or wrongly signed commands from any client are ignored and counted (``rejected_commands``,
``signature_rejected`` in the counters).
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import signal
import sys
import time

import numpy as np

from network import diagnostics
from network.auth import read_key_file
from network.cli_args import CliParser, Triple
from network.geo import enu_to_geodetic
from sitl_vehicle.autopilot.flight_models import (
    MODELS,
    apply_params,
    build_vehicle,
    flight_model,
    param_table,
)
from sitl_vehicle.autopilot.mavlink_node import OUTBUF_LIMIT, MavlinkNode
from sitl_vehicle.autopilot.personality import Personality
from sitl_vehicle.autopilot.state_machine import Autopilot, AutopilotConfig, FlightStack
from sitl_vehicle.autopilot.telemetry import Home
from sitl_vehicle.dynamics.wind import WindModel
from sitl_vehicle.process.endpoint import Endpoint, EndpointConfig

PX4_GCS_UDP = 14550  # QGroundControl's port, where PX4 SITL sends its ground-station link


UNSET = object()  # a flag not given (argparse applies no type to a non-string default)


def port_list(text: str) -> tuple[int, ...]:
    """Comma-separated port numbers 0..65535, or ``none`` (no port)."""
    if text.strip().lower() == "none":
        return ()
    try:
        ports = tuple(int(p) for p in text.split(","))
    except ValueError:
        ports = (-1,)
    if not all(0 <= p <= 65535 for p in ports):
        raise argparse.ArgumentTypeError(f"expected port numbers 0..65535 or none, got {text!r}")
    return ports


def port_or_none(text: str) -> int | None:
    """One port number 0..65535, or ``none``."""
    ports = port_list(text)
    if len(ports) > 1:
        raise argparse.ArgumentTypeError(f"expected one port number or none, got {text!r}")
    return ports[0] if ports else None


DEFAULT_HOMES = {"ardupilot": (-35.363261, 149.165230, 584.0), "px4": (47.397742, 8.545594, 488.0)}


def build_parser() -> argparse.ArgumentParser:
    p = CliParser(prog="sitl-vehicle", description=__doc__.split("\n\n")[0])
    p.add_argument("--instance", "-I", type=int, default=0, help="instance I: TCP port 5760+10*I, sysid I+1")
    p.add_argument("--personality", choices=("ardupilot", "px4"), default="ardupilot")
    p.add_argument(
        "--controller",
        choices=tuple(MODELS),
        default=None,
        help="the flight model: arducopter, ArduCopter's GUIDED control (PSC_*, WPNAV_*; the ardupilot"
        " default); px4, PX4's position control and estimator on PX4 SIH's airframe (MPC_*, EKF2_GPS_DELAY,"
        " SIH_*; the px4 default); ideal, a tight cascade that tracks within centimetres",
    )
    p.add_argument("--port", type=int, default=None, help="TCP port override (0: any free port)")
    p.add_argument(
        "--gcs-ports",
        type=port_list,
        default=None,
        metavar="P1,P2|none",
        help="ground-station TCP ports (default port+2,port+3: 5762,5763+10*I; free ones with --port 0)",
    )
    p.add_argument(
        "--udp",
        type=port_or_none,
        default=UNSET,
        metavar="PORT|none",
        help=f"ground-station link to udp 127.0.0.1:PORT (px4 default {PX4_GCS_UDP}; ardupilot none)",
    )
    p.add_argument(
        "--udp-bind",
        type=int,
        default=None,
        metavar="PORT",
        help="its local udp port (default 18570+I as PX4 SITL; a free one with --port 0)",
    )
    p.add_argument(
        "--sysid", type=int, default=None, help="MAVLink system id (default I+1 or the scenario id)"
    )
    p.add_argument(
        "--client-buffer",
        type=int,
        default=OUTBUF_LIMIT,
        metavar="BYTES",
        help="output queued per TCP client that does not read before the rest is dropped (default 1 MiB)",
    )
    p.add_argument(
        "--max-clients", type=int, default=8, help="TCP clients at once, all ports together (default 8)"
    )
    p.add_argument("--speedup", type=float, default=1.0, help="simulated seconds per wall second")
    p.add_argument("--epoch", type=float, default=None, help="wall time (time.time()) of mission time 0")
    p.add_argument(
        "--epoch-file",
        default=None,
        help="a file that will hold the epoch (written by etc-fleet run when it announces the start)",
    )
    p.add_argument("--home", type=Triple("LAT,LON,ALT"), default=None, metavar="LAT,LON,ALT")
    p.add_argument(
        "--home-enu",
        type=Triple("E,N,U"),
        default=None,
        metavar="E,N,U",
        help="home relative to --origin (with --scenario, to its origin unless --origin)",
    )
    p.add_argument(
        "--origin",
        type=Triple("LAT,LON,ALT"),
        default=None,
        metavar="LAT,LON,ALT",
        help="origin of --home-enu",
    )
    p.add_argument("--scenario", default=None, help="scenario TOML (home, sysid and wind of vehicle --id)")
    p.add_argument("--id", type=int, default=None, help="vehicle id in --scenario")
    p.add_argument("--ekf-delay", type=float, default=5.0, help="simulated s until arming is possible")
    p.add_argument("--frame-hz", type=float, default=100.0, help="simulation frames per simulated second")
    p.add_argument("--tlog", default=None, help="write a MAVLink telemetry log (both directions)")
    p.add_argument("--status", default=None, help="JSON status file, rewritten every second")
    p.add_argument("--duration", type=float, default=None, help="stop after this many simulated seconds")
    p.add_argument(
        "--signing-key-file", default=None, help="MAVLink 2 signing key: sign, and refuse unsigned commands"
    )
    diagnostics.add_log_level(p)
    return p


def _resolve(args: argparse.Namespace) -> tuple[Home, int, WindModel | None]:
    """Home, system id and wind from the arguments (a ValueError on inconsistent ones)."""
    wind = None
    sysid = args.sysid if args.sysid is not None else args.instance + 1
    if args.scenario is not None:
        from network.scenario import load_scenario

        if args.id is None:
            raise ValueError("--scenario needs --id N")
        sc = load_scenario(args.scenario)
        spec = sc.vehicle(args.id)
        home_enu = spec.ground_below_start() if args.home_enu is None else np.array(args.home_enu)
        lat, lon, alt = enu_to_geodetic(home_enu, args.origin or sc.origin)
        wind_model = WindModel.from_spec(sc.wind_for(args.id))
        wind = None if wind_model.calm else wind_model
        if args.sysid is None:
            sysid = args.id
        return Home(lat, lon, alt), sysid, wind
    if args.home_enu is not None:
        if args.origin is None:
            raise ValueError("--home-enu needs --origin LAT,LON,ALT")
        lat, lon, alt = enu_to_geodetic(np.array(args.home_enu), args.origin)
        return Home(lat, lon, alt), sysid, wind
    lat, lon, alt = args.home if args.home is not None else DEFAULT_HOMES[args.personality]
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise ValueError(f"home latitude/longitude out of range: {lat}, {lon}")
    return Home(lat, lon, alt), sysid, wind


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    diagnostics.setup(f"sitl.{args.instance}", f"sitl-vehicle {args.id or args.instance}", args.log_level)
    try:
        home, sysid, wind = _resolve(args)
        if not 1 <= sysid <= 255:
            raise ValueError(f"system id must be 1..255, got {sysid}")
        if not (math.isfinite(args.ekf_delay) and args.ekf_delay >= 0.0):
            raise ValueError(f"--ekf-delay must be >= 0, got {args.ekf_delay}")
        port = args.port if args.port is not None else 5760 + 10 * args.instance
        free = port == 0  # every port it binds is a free one
        gcs_ports = args.gcs_ports if args.gcs_ports is not None else (0, 0) if free else (port + 2, port + 3)
        if not all(0 <= p <= 65535 for p in (port, *gcs_ports)):
            raise ValueError(f"TCP ports out of range: {port}, {gcs_ports}")
        udp_port = args.udp
        if udp_port is UNSET:
            udp_port = PX4_GCS_UDP if args.personality == "px4" else None
        if args.udp_bind is not None and not 0 <= args.udp_bind <= 65535:
            raise ValueError(f"--udp-bind must be a port 0..65535, got {args.udp_bind}")
        udp_bind = args.udp_bind if args.udp_bind is not None else 0 if free else 18570 + args.instance
        personality = Personality(args.personality)
        model = flight_model(args.controller, personality.name)
        params = param_table(model, personality.name, sysid, args.speedup)
        vehicle = build_vehicle(model, params, wind)
        autopilot = Autopilot(personality, params, AutopilotConfig(args.ekf_delay, home.alt))
        stack = FlightStack(vehicle, autopilot)
        key = read_key_file(args.signing_key_file) if args.signing_key_file else None
        node = MavlinkNode(stack, params, home, sysid, signing_key=key)
        node.on_param_set = lambda _name: apply_params(vehicle, model, params)
        cfg = EndpointConfig(
            port=port,
            gcs_ports=gcs_ports,
            udp_port=udp_port,
            udp_bind=udp_bind,
            max_clients=args.max_clients,
            client_buffer=args.client_buffer,
            speedup=args.speedup,
            epoch=args.epoch,
            epoch_file=args.epoch_file,
            frame_hz=args.frame_hz,
            tlog=args.tlog,
            status=args.status,
        )
        endpoint = Endpoint(node, cfg)
    except (ValueError, KeyError, OSError) as exc:
        print(f"sitl-vehicle: {exc}", file=sys.stderr)
        return 2

    def _stop(signum: int, _frame: object) -> None:
        endpoint.stop = True

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    print(" ".join(["GCS", *endpoint.gcs_urls()]), flush=True)
    print(f"READY tcp:127.0.0.1:{endpoint.port}", flush=True)
    gc.freeze()  # what start-up built stays: the collector's full passes need not walk it again and again
    wall0, cpu0 = time.time(), time.process_time()
    try:
        endpoint.run(args.duration)
    finally:
        wall = time.time() - wall0
        summary = {
            "sim_time": round(stack.t, 3),
            "wall_time": round(wall, 3),
            "rtf": round(endpoint.rtf(), 4),
            "cpu_share": round((time.process_time() - cpu0) / wall, 4) if wall > 0 else 0.0,
            "counters": {**node.counters, **autopilot.counters},
        }
        endpoint.close()
        print("EXIT " + json.dumps(summary), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
