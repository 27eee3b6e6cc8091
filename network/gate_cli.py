"""``etc-gate``: run the topology gate of a scenario as a zenoh router on a loopback endpoint.

    etc-gate --scenario FILE [--listen tcp/127.0.0.1:PORT] [--log DIR] [--status PATH]

Prints one line ``READY <endpoint>`` (flushed) once the router listens; runs until SIGTERM or SIGINT, then
closes the session, flushes the logs, writes the final status and exits 0.  Exit 2 on a bad scenario or
endpoint (with the reason on stderr).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

from network.gate import Gate
from network.scenario import ScenarioError, load_scenario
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
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        scenario = load_scenario(args.scenario)
        listen = tuple(args.listen or [f"tcp/127.0.0.1:{free_tcp_port()}"])
        settings = ZenohSettings(
            "router", listen=listen, connect=tuple(args.connect), allow_non_loopback=args.allow_non_loopback
        ).validated()
    except (ScenarioError, EndpointError) as exc:
        print(f"etc-gate: {exc}", file=sys.stderr)
        return 2
    # The log writer shares the GIL with the forwarding callback: hand the GIL over after 0.2 ms instead
    # of Python's default 5 ms, so a flush of the event log cannot hold a delivery back for long.
    sys.setswitchinterval(2e-4)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    with Gate(scenario, settings, log_dir=args.log, status_path=args.status) as gate:
        print(f"READY {' '.join(listen)}", flush=True)
        while not stop.wait(0.2):
            pass
        gate.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
