"""Shared pieces of the benchmark commands: scenario documents, in-process runs, markdown tables.

Every bench builds scenario variants in memory (``network.scenario.parse_scenario`` of a modified
document), flies them with ``etc_agent.inprocess.run_inprocess`` on the SITL vehicle cores from the
run-up (``sitl_vehicles``), the way ``etc-fleet run --inprocess`` does, and prints markdown tables.
"""

from __future__ import annotations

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

from etc_agent.agent_core import AgentCore  # noqa: E402
from etc_agent.inprocess import FleetRun, prescribed_vehicles, run_inprocess, sitl_vehicles  # noqa: E402
from network.gate_rules import DEFAULT_OVERHEAD_BYTES  # noqa: E402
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
) -> Timed:
    """Fly ``sc`` in process: ``vehicles='sitl'`` (SITL cores from the run-up, as ``etc-fleet run
    --inprocess``) or ``'prescribed'`` (perfect followers with decaying offsets, from t = 0)."""
    agents = {v.id: AgentCore(sc, v.id, comm) for v in sc.vehicles}
    if vehicles == "sitl":
        t0 = -(max(a.runup.duration for a in agents.values()) + 1.0)
        models = sitl_vehicles(sc, agents, t0)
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
    """A markdown table (paste into the README)."""
    cells = [[str(h) for h in headers]] + [[c if isinstance(c, str) else fmt(c) for c in r] for r in rows]
    widths = [max(len(r[k]) for r in cells) for k in range(len(headers))]
    line = lambda r: "| " + " | ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) + " |"  # noqa: E731
    sep = "|" + "|".join("-" * (w + 1) + ":" for w in widths) + "|"
    return "\n".join([line(cells[0]), sep, *(line(r) for r in cells[1:])])


def machine_note() -> str:
    import os

    load = os.getloadavg()
    return f"({os.cpu_count()} cores, load average {load[0]:.2f} at the end of the run)"
