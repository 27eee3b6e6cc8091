"""``etc-gate``: run the topology gate of a scenario as a zenoh router on a loopback endpoint.

    etc-gate --scenario FILE [--listen tcp/127.0.0.1:PORT] [--log DIR] [--status PATH]
             [--fleet-key-file PATH] [--tls-ca PEM --tls-cert PEM --tls-key PEM]

Prints one line ``READY <endpoint>`` (flushed) once the router listens; runs until SIGTERM or SIGINT, then
closes the session, flushes the logs, writes the final status and exits 0.  Exit 2 on a bad scenario,
endpoint or key file (with the reason on stderr).

``--fleet-key-file``: the fleet key (:mod:`network.auth`); the router then admits only zenoh sessions with
the fleet's user and password (its dictionary is written to a private temporary folder, removed at exit)
and the gate forwards only authenticated (version 2) packets.

``--tls-ca/--tls-cert/--tls-key`` (:mod:`network.tls`): the router listens on TLS only (``tls/``
endpoints; the default is ``tls/127.0.0.1:<a free port>``), admits only sessions with a certificate of
the fleet's CA, and applies the fleet's access control rules by certificate common name
(:mod:`network.acl`); zenoh logs every refused message to stderr (``is unauthorized to``).
"""

from __future__ import annotations

import argparse
import shutil
import signal
import sys
import threading
from pathlib import Path

import zenoh

from network import diagnostics
from network.acl import ACL_LOG_FILTER, fleet_access_control
from network.auth import FleetSecret, KeyFileError, packet_key
from network.gate.process import Gate
from network.scenario import ScenarioError, load_scenario
from network.tls import TlsError, add_tls_arguments, tls_from_args
from network.zenoh_config import EndpointError, ZenohSettings, free_tcp_port


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="etc-gate", description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", required=True, type=Path, help="scenario TOML file")
    p.add_argument(
        "--listen",
        action="append",
        help="endpoint to listen on (repeatable; default tcp/127.0.0.1:<a free port>)",
    )
    p.add_argument("--connect", action="append", default=[], help="endpoint of another router to join")
    p.add_argument(
        "--allow-non-loopback",
        action="store_true",
        help="allow explicit endpoints outside 127.0.0.0/8 (multi-host runs)",
    )
    p.add_argument("--log", type=Path, help="directory for gate_events.jsonl")
    p.add_argument("--status", type=Path, help="status JSON path (rewritten every 0.5 s and at exit)")
    p.add_argument("--fleet-key-file", type=Path, help="fleet key: authenticate sessions and packets")
    add_tls_arguments(p, "the gate (common name gate)")
    diagnostics.add_log_level(p)
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    diagnostics.setup("gate", "etc-gate", args.log_level)
    dictionary = None
    try:
        scenario = load_scenario(args.scenario)
        secret = FleetSecret.load(args.fleet_key_file)
        tls = tls_from_args(args)
        proto = "tcp" if tls is None else "tls"
        listen = tuple(args.listen or [f"{proto}/127.0.0.1:{free_tcp_port()}"])
        if secret is not None:
            dictionary = secret.write_dictionary()
        settings = ZenohSettings(
            "router",
            listen=listen,
            connect=tuple(args.connect),
            allow_non_loopback=args.allow_non_loopback,
            auth=secret.zenoh_auth(dictionary) if secret is not None else None,
            tls=None if tls is None else tls.zenoh(),
            access_control=None if tls is None else fleet_access_control(scenario.fleet, scenario.ids),
        ).validated()
        if tls is not None:
            zenoh.init_log_from_env_or(ACL_LOG_FILTER)
        return _serve(scenario, settings, args, packet_key(secret))
    except (ScenarioError, EndpointError, KeyFileError, TlsError) as exc:
        print(f"etc-gate: {exc}", file=sys.stderr)
        return 2
    finally:
        if dictionary is not None:
            shutil.rmtree(dictionary.parent, ignore_errors=True)


def _serve(scenario, settings: ZenohSettings, args: argparse.Namespace, key: bytes | None) -> int:
    # The log writer shares the GIL with the forwarding callback: hand the GIL over after 0.2 ms instead
    # of Python's default 5 ms, so a flush of the event log cannot hold a delivery back for long.
    sys.setswitchinterval(2e-4)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    with Gate(scenario, settings, log_dir=args.log, status_path=args.status, packet_key=key) as gate:
        print(f"READY {' '.join(settings.listen)}", flush=True)
        while not stop.wait(0.2):
            pass
        gate.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
