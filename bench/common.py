"""Shared pieces of the benchmark commands: scenario documents, in-process runs, markdown tables.

Every bench builds scenario variants in memory (``network.scenario.parse_scenario`` of a modified
document), flies them with ``etc_agent.fleet.inprocess.run_inprocess`` on the SITL vehicle cores from the
run-up (``sitl_vehicles``), the way ``etc-fleet run --inprocess`` does, and prints markdown tables.
"""

from __future__ import annotations

import contextlib
import copy
import sys
import time
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


from etc_agent.coordination.agent_core import AgentCore  # noqa: E402
from etc_agent.fleet.child import cpu_seconds  # noqa: E402
from etc_agent.fleet.inprocess import FleetRun, prescribed_vehicles, run_inprocess, sitl_vehicles  # noqa: E402
from network.gate.rules import DEFAULT_OVERHEAD_BYTES  # noqa: E402
from network.packet import SIZE as PACKET_SIZE  # noqa: E402
from network.scenario import Scenario, parse_scenario  # noqa: E402

PAPER = ROOT / "scenarios" / "paper_5uav.toml"
OUT = ROOT / "bench" / "out"
#: Bytes one packet occupies on a link: the sample packet plus the gate's stated per-packet overhead.
WIRE_BYTES = PACKET_SIZE + DEFAULT_OVERHEAD_BYTES


def load_doc(path: Path = PAPER) -> dict:
    return tomllib.loads(Path(path).read_text(encoding="utf-8"))


def scenario_of(doc: dict, name: str = "<bench>", **coordination) -> Scenario:
    """The validated scenario of ``doc`` with ``coordination`` keys overridden (``c1`` sets the threshold)."""
    doc = copy.deepcopy(doc)
    co = doc.setdefault("coordination", {})
    c1 = coordination.pop("c1", None)
    if c1 is not None:
        co.setdefault("threshold", {})["c1"] = c1
    co.update(coordination)
    return parse_scenario(doc, name)


def with_gust(doc: dict, vehicle: int | None, t_start: float, duration: float, amplitude_enu) -> dict:
    """``doc`` with one more 1-cosine gust (scenario ``wind.gusts``)."""
    doc = copy.deepcopy(doc)
    gusts = doc.setdefault("wind", {}).setdefault("gusts", [])
    g = {"t_start": t_start, "duration": duration, "amplitude_enu": list(map(float, amplitude_enu))}
    if vehicle is not None:
        g["vehicle"] = vehicle
    gusts.append(g)
    return doc


@dataclass
class Timed:
    run: FleetRun
    wall_s: float
    mission_s: float  # simulated seconds flown, run-up included

    @property
    def rtf(self) -> float:
        return self.mission_s / self.wall_s


def fly(
    sc: Scenario,
    comm: str = "etc",
    vehicles: str = "sitl",
    margin_s: float = 1.0,
    keep_samples: bool = False,
    on_tick: Callable | None = None,
    personality: str = "ardupilot",
) -> Timed:
    """Fly ``sc`` in process: ``vehicles='sitl'`` (SITL cores of ``personality`` from the run-up, as
    ``etc-fleet run --inprocess``) or ``'prescribed'`` (perfect followers with decaying offsets, from
    t = 0)."""
    agents = {v.id: AgentCore(sc, v.id, comm) for v in sc.vehicles}
    if vehicles == "sitl":
        t0 = -(max(a.runup.duration for a in agents.values()) + 1.0)
        models = sitl_vehicles(sc, agents, t0, personality=personality)
    else:
        t0, models = 0.0, prescribed_vehicles(sc)
    w = time.perf_counter()
    run = run_inprocess(
        sc,
        models,
        comm,
        t_start=t0,
        agents=agents,
        margin_s=margin_s,
        keep_samples=keep_samples,
        on_tick=on_tick,
    )
    return Timed(run, time.perf_counter() - w, sc.t_f + margin_s - t0)


def fmt(x, nd: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.{nd}f}"
    return str(x)


def table(headers: Sequence[str], rows: Sequence[Sequence]) -> str:
    """A markdown table (paste into docs/results.md)."""
    cells = [[str(h) for h in headers]] + [[c if isinstance(c, str) else fmt(c) for c in r] for r in rows]
    widths = [max(len(r[k]) for r in cells) for k in range(len(headers))]
    line = lambda r: "| " + " | ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) + " |"  # noqa: E731
    sep = "|" + "|".join("-" * (w + 1) + ":" for w in widths) + "|"
    return "\n".join([line(cells[0]), sep, *(line(r) for r in cells[1:])])


def machine_note() -> str:
    import os

    load = os.getloadavg()
    return f"({os.cpu_count()} cores, load average {load[0]:.2f} at the end of the run)"


# -- the multi-process fleet: its processes' CPU and memory, its agents' loop ----------------------------
def proc_cpu_rss(pid: int) -> tuple[float, float] | None:
    """(CPU seconds used: utime + stime, resident MiB) of a live process, from /proc; None once it is gone."""
    try:
        cpu = cpu_seconds(pid)
        rss_kib = 0.0
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                rss_kib = float(line.split()[1])
    except (OSError, IndexError, ValueError):
        return None
    return cpu, rss_kib / 1024.0


class ProcSampler:
    """Samples CPU time and RSS of the processes named in ``<run folder>/run.json`` every ``period_s``
    (wall) in a thread, from the moment the file appears until ``stop()``."""

    def __init__(self, out: Path, period_s: float = 0.25) -> None:
        import threading

        self.out, self.period_s = Path(out), period_s
        self.samples: list[tuple[float, dict[str, tuple[float, float]]]] = []
        self.pids: dict[str, int] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        import json

        while not self._stop.is_set():
            if not self.pids:
                with contextlib.suppress(OSError, ValueError, KeyError):
                    self.pids = json.loads((self.out / "run.json").read_text())["pids"]
            if self.pids:
                snap = {n: v for n, p in self.pids.items() if (v := proc_cpu_rss(p)) is not None}
                self.samples.append((time.time(), snap))
            self._stop.wait(self.period_s)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()

    def usage(self, w0: float, w1: float) -> dict[str, tuple[float, float]]:
        """Per process: (CPU % of one core over the wall window [w0, w1], peak RSS MiB over the run)."""
        inside = [s for s in self.samples if w0 <= s[0] <= w1]
        out: dict[str, tuple[float, float]] = {}
        if len(inside) < 2:
            return out
        (ta, a), (tb, b) = inside[0], inside[-1]
        for name in b:
            if name in a:
                peak = max(s[1][name][1] for s in self.samples if name in s[1])
                out[name] = (100.0 * (b[name][0] - a[name][0]) / (tb - ta), peak)
        return out


def by_role(usage: dict[str, tuple[float, float]]) -> dict[str, tuple[float, float, int]]:
    """Mean CPU % and mean peak RSS per role (gate, vehicle, agent), with the count of processes."""
    roles: dict[str, list[tuple[float, float]]] = {}
    for name, v in usage.items():
        roles.setdefault(name.split("_")[0], []).append(v)
    return {
        r: (sum(c for c, _ in v) / len(v), sum(m for _, m in v) / len(v), len(v)) for r, v in roles.items()
    }


def mission_epoch(out: Path) -> float | None:
    """The wall time of mission t = 0 from an agent log's "start announced" record."""
    from etc_agent.records.agent_log import read_agent_log

    for log in sorted(Path(out).glob("agent_*.jsonl")):
        for r in read_agent_log(log).messages("start announced"):
            return float(r.extra["epoch"])
    return None


def tick_gaps(out: Path) -> dict:
    """Per agent: the mission-time gaps between its consecutive tick records from t = 0."""
    import numpy as np

    from etc_agent.records.agent_log import read_agent_log

    gaps = {}
    for log in sorted(Path(out).glob("agent_*.jsonl")):
        t = [r.t for r in read_agent_log(log).ticks if r.t >= 0.0]
        gaps[int(log.stem.split("_")[1])] = np.diff(np.array(t))
    return gaps


def fly_processes(scenario: Path, speedup: float, out: Path, comm: str = "etc", **opts) -> tuple[dict, dict]:
    """Fly the multi-process fleet into ``out``; returns (summary, per-process usage over the mission)."""
    from etc_agent.fleet.supervisor import FleetOptions, run_fleet

    sampler = ProcSampler(out)
    try:
        _, summary = run_fleet(
            FleetOptions(
                scenario=scenario,
                speedup=speedup,
                comm=comm,
                out=out,
                figures=False,
                progress=False,
                **opts,
            )
        )
    finally:
        sampler.stop()
    epoch = mission_epoch(out)
    usage = {}
    if epoch is not None:
        t_f = summary.get("t_f", 0.0)
        usage = sampler.usage(epoch, epoch + t_f / speedup)
    return summary, usage
