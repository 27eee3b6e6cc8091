"""Gate delivery latency against a bare zenoh hop, on loopback, at a fixed send rate, over plain TCP and
over the secure fleet's mutual TLS with access control, side by side.

    .venv/bin/python bench/gate_latency.py [--rate 1000] [--count 2000] [--rounds 2]

Starts ``etc-gate`` as a process (a zenoh router) twice: on ``tcp/`` as ``etc-fleet run`` does, and on
``tls/`` with the fleet's certificates and access control (and its refusal log) as ``etc-fleet run
--secure`` does.  Two client sessions in this process play agents 1 and 2 (with their certificates over
TLS).  *Bare hop* (tcp only: the access control allows no such key): client 1 puts on
``etc/<fleet>/bare``, client 2 subscribes to it: the router forwards natively.  *Gate*: client 1 puts on
``tx/1``, the gate's Python callback applies the rules and publishes on ``rx/2``.  Latency is put ->
receive callback, both on this process's ``perf_counter``.  Prints p50, p90, p99 and max per path and
transport side by side, the gate's added p50 and what TLS adds to the gate hop's p50.
A command that prints figures, not a test.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

from etc_agent.fleet.child import ChildError, running
from network.fleet_monitor import FleetMonitor
from network.mission import MissionAnnouncement
from network.packet import Packet, Sample, decode, encode
from network.tls import GATE, MONITOR, TlsFiles, agent_name, issue_fleet_certificates, tls_argv
from network.zenoh_config import ZenohSettings, free_tcp_port, open_session

#: The agents' and the gate's publisher settings (network.gate.process, etc_agent.agent.peer_link).
QOS = {
    "express": True,
    "priority": zenoh.Priority.REAL_TIME,
    "congestion_control": zenoh.CongestionControl.BLOCK,
}

SCENARIO = """
format = 1
[mission]
name = "bench"
fleet = "{fleet}"
t_f = 100000.0
[topology]
kind = "periodic"
slot_s = 1.0
digraphs = [[[2, 1]]]
[[vehicles]]
id = 1
control_points = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]
[[vehicles]]
id = 2
control_points = [[0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]
"""


def measure(tx, rx_session, rx_key: str, count: int, rate: float, clock) -> np.ndarray:
    sent: dict[int, float] = {}
    got: dict[int, float] = {}
    done = threading.Event()

    def on_rx(sample):
        t = time.perf_counter()
        seq = decode(sample.payload.to_bytes()).sample.seq
        got[seq] = t
        if len(got) >= count:
            done.set()

    sub = rx_session.declare_subscriber(rx_key, on_rx)
    time.sleep(0.3)
    period = 1.0 / rate
    t0 = time.perf_counter()
    base = int(clock.now() * 1000) + 1  # seq increasing across runs: the gate rejects replays
    for k in range(count):
        target = t0 + k * period
        delay = target - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        t = clock.now()
        data = encode(Packet(Sample(1, base + k, t, 1.0, 1.0), t))
        sent[base + k] = time.perf_counter()
        tx.put(data)
    done.wait(5.0)
    sub.undeclare()
    lat = [got[s] - sent[s] for s in sent if s in got]
    if len(lat) < count:
        print(f"  ({count - len(lat)} of {count} not received)")
    return np.array(lat) * 1e6


def core_cost_us(n: int = 20000) -> float:
    """Mean cost of GateCore.on_packet + due per packet (the rules alone, no zenoh)."""
    from network.gate.rules import GateCore
    from network.scenario import NetworkSpec
    from network.topology.schedule import Digraph, PeriodicSchedule

    core = GateCore(PeriodicSchedule(2, 1.0, (Digraph.of(2, [(2, 1)]),)), NetworkSpec(), 1e5, (1, 2))
    data = [encode(Packet(Sample(1, k + 1, k * 1e-3, 1.0, 1.0), k * 1e-3)) for k in range(n)]
    t0 = time.perf_counter()
    for k, d in enumerate(data):
        core.on_packet(1, d, k * 1e-3)
        core.due(k * 1e-3)
    return (time.perf_counter() - t0) / n * 1e6


def settings(ep: str, files: TlsFiles | None) -> ZenohSettings:
    return ZenohSettings("client", connect=(ep,), tls=None if files is None else files.zenoh())


def measure_both(
    fleet: str, ep: str, args: argparse.Namespace, certs: dict[str, TlsFiles], bare: bool = True
) -> tuple[np.ndarray | None, np.ndarray]:
    """Latencies (us) of the bare hop (if ``bare``) and through the gate, rounds alternated."""
    c1, c2 = (settings(ep, certs.get(agent_name(i))) for i in (1, 2))
    with (
        open_session(c1) as a1,
        open_session(c2) as a2,
        FleetMonitor(fleet, settings(ep, certs.get(MONITOR))) as mon,
    ):
        m = MissionAnnouncement(fleet, time.time(), 1.0, 100000.0)
        mon.announce(m)
        time.sleep(0.5)
        clock = m.clock()
        bare_pub = a1.declare_publisher(f"etc/{fleet}/bare", **QOS)
        gate_pub = a1.declare_publisher(f"etc/{fleet}/tx/1", **QOS)
        hops, gated = [], []
        for _ in range(args.rounds):  # alternate, so a load change on the machine hits both
            if bare:
                hops.append(measure(bare_pub, a2, f"etc/{fleet}/bare", args.count, args.rate, clock))
            gated.append(measure(gate_pub, a2, f"etc/{fleet}/rx/2", args.count, args.rate, clock))
        return (np.concatenate(hops) if bare else None), np.concatenate(gated)


def run_gate(proto: str, tmp: Path, args: argparse.Namespace) -> tuple[np.ndarray | None, np.ndarray, dict]:
    """One gate on ``proto`` (tcp, or tls with the fleet's certificates and access control)."""
    port = free_tcp_port()
    fleet = f"bench{port}"
    ep = f"{proto}/127.0.0.1:{port}"
    d = tmp / proto
    d.mkdir()
    scen = d / "bench.toml"
    scen.write_text(SCENARIO.format(fleet=fleet))
    status = d / "status.json"
    certs = issue_fleet_certificates(d / "tls", (1, 2)) if proto == "tls" else {}
    cmd = [sys.executable, "-u", "-m", "network.gate.cli", "--scenario", str(scen), "--listen", ep]
    cmd += ["--log", str(d), "--status", str(status), *tls_argv(certs.get(GATE))]
    with running("gate", cmd, d / "gate_process.log"):
        bare, gated = measure_both(fleet, ep, args, certs, bare=proto == "tcp")
    counters = json.loads(status.read_text())["counters"] if status.exists() else {}
    return bare, gated, counters


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--count", type=int, default=2000, help="packets per round and path")
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        for proto in ("tcp", "tls"):
            try:
                res[proto] = run_gate(proto, Path(tmp), args)
            except ChildError as exc:
                print(f"gate ({proto}) did not start: {exc}")
                return 1
    print(
        f"loopback, {args.rounds} x {args.count} packets per path at {args.rate:.0f} Hz, "
        "latency put -> receive (us); tls = etc-fleet run --secure (mutual TLS, access control)"
    )
    cols = [("bare tcp", res["tcp"][0]), ("gate tcp", res["tcp"][1]), ("gate tls", res["tls"][1])]
    print(f"{'':>10}" + "".join(f" {name:>10}" for name, _ in cols))
    for name, q in (("p50", 50), ("p90", 90), ("p99", 99), ("max", 100)):
        print(f"{name:>10}" + "".join(f" {np.percentile(x, q):10.1f}" for _, x in cols))
    print(f"{'n':>10}" + "".join(f" {len(x):10d}" for _, x in cols))
    bare = res["tcp"][0]
    for p, (_, gated, counters) in res.items():
        print(f"gate counters ({p}): {counters}")
        added = np.percentile(gated, 50) - np.percentile(bare, 50)
        print(f"gate added latency p50 ({p}, over the bare tcp hop): {added:.1f} us")
    tcp, tls = (np.percentile(res[p][1], 50) for p in ("tcp", "tls"))
    print(f"gate hop p50: {tcp:.1f} us over tcp, {tls:.1f} us over tls (TLS adds {tls - tcp:.1f} us)")
    print(f"GateCore rules alone (on_packet + due, in this process): {core_cost_us():.1f} us per packet")
    return 0


if __name__ == "__main__":
    sys.exit(main())
