"""Scenario files: load and validate a mission description (TOML).

The format is documented in docs/reference/scenario-files.md.  Every problem found is reported with the
field's dotted path, the value and what is allowed (:class:`ScenarioError`); all problems of a file are
collected and reported together, so nothing starts flying with a bad file.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from network.topology.schedule import Digraph, PeriodicSchedule, Schedule, TimedSchedule

FORMAT = 1


class ScenarioError(ValueError):
    """Raised with every problem of a scenario file, one per line."""

    def __init__(self, path: str, problems: list[str]) -> None:
        self.problems = problems
        lines = "\n".join(f"  - {p}" for p in problems)
        super().__init__(f"scenario {path}: {len(problems)} problem(s):\n{lines}")


@dataclass(frozen=True)
class Threshold:
    """The event threshold ``h(t) = c1 + c2 exp(-lambda_h t)``: agent j samples when
    ``|ghat_j - gamma_j| > h(t)`` (the paper's event-triggering function delta_j, Section IV; the paper
    writes the decay rate as ``a``).

    The defaults are the one place the project states the paper's values (``[coordination.threshold]``
    of a scenario file falls back to them, the agent's trigger is built from them):

    * ``c1 = 0.03``: the constant part of the threshold in the paper's simulation (Section V);
    * ``c2 = 0``, ``lambda_h = 0``: no decaying part, so ``h(t) = c1`` throughout, as in that simulation.
    """

    c1: float = 0.03
    c2: float = 0.0
    lambda_h: float = 0.0


@dataclass(frozen=True)
class CoordinationSpec:
    """The ``[coordination]`` table: the law's gains, initial state and desired pace, and the threshold.

    ``gamma_i'' = -b (gamma_i' - gd'_i) - a sum_{j in N_i(t)} (gamma_i - ghat_j) + alpha_i`` (eq. dyn1)
    with ``alpha_i = pd'(gamma_i) . e_PF,i / (|pd'(gamma_i)| + eta)`` (eq. alpha).  The defaults are the
    paper's values, stated here only (the parser's defaults are read from this class):

    * ``a = 3.75``, ``b = 4.82``: the coupling and pace gains of eq. dyn1 in the paper's simulation
      (Section V);
    * ``eta = 12``: the positive constant in the denominator of eq. alpha, same simulation;
    * ``gamma0 = 0``, ``gamma_dot0 = 1``: virtual time starts at 0 at full pace (Section V: every vehicle
      flies its ``p_d`` from t = 0 with ``gamma(0) = 0``, ``gamma'(0) = 1``);
    * ``pace = ((0, 1),)``: the desired pace ``gd'(t) = 1``, so ``gamma_i = t`` when coordinated;
    * ``regulation_k = 0``: the paper's law; ``> 0`` turns on the project's arrival regulation
      ``gd'_i = gd'(t) + k (gamma_ref(t) - gamma_i)`` (beyond the paper);
    * ``threshold``: :class:`Threshold`'s defaults.
    """

    a: float = 3.75
    b: float = 4.82
    eta: float = 12.0
    gamma0: float = 0.0
    gamma_dot0: float = 1.0
    pace: tuple[tuple[float, float], ...] = ((0.0, 1.0),)
    regulation_k: float = 0.0
    threshold: Threshold = field(default_factory=Threshold)


@dataclass(frozen=True)
class NetworkSpec:
    """The gate's models: fixed latency, uniform jitter, Bernoulli loss, bandwidth (bits/s, 0 = none)."""

    latency_s: float = 0.0
    jitter_s: float = 0.0
    loss: float = 0.0
    bandwidth_bps: float = 0.0
    seed: int = 1


@dataclass(frozen=True)
class GustSpec:
    """A discrete 1-cosine gust: v(t) = A/2 (1 - cos(2 pi (t - t_start)/duration)) inside the window."""

    vehicle: int | None
    t_start: float
    duration: float
    amplitude_enu: np.ndarray


@dataclass(frozen=True)
class WindSpec:
    steady_enu: np.ndarray = field(default_factory=lambda: np.zeros(3))
    turbulence_intensity: float = 0.0
    turbulence_seed: int = 1
    gusts: tuple[GustSpec, ...] = ()


@dataclass(frozen=True)
class VehicleSpec:
    id: int
    control_points: np.ndarray
    initial_offset: np.ndarray
    mavlink: str | None = None

    def ground_below_start(self) -> np.ndarray:
        """ENU point on the ground (z = 0) below the vehicle's initial position (its trajectory start
        plus its initial offset): where a vehicle with a home of its own takes off."""
        start = np.asarray(self.control_points[0], dtype=float) + np.asarray(self.initial_offset, dtype=float)
        return np.array([start[0], start[1], 0.0])


@dataclass(frozen=True)
class LimitsSpec:
    """The ``[limits]`` table: what the vehicles may be commanded (SI units) and where they may fly.

    The kinematic part (speed_h .. accel_down) bounds every setpoint the agent sends (the autopilot's
    own limits, read at connect, may tighten it); ``max_distance_m`` and ``max_height_m`` bound how far
    from its vehicle's home, and how high above it, a mission may ask a vehicle to fly (checked before
    arming); ``min_separation_m`` is the distance the vehicles keep while they fly to their ready points.
    """

    speed_h: float = 12.0
    climb: float = 2.5
    descent: float = 1.5
    accel_h: float = 4.0
    accel_up: float = 4.0
    accel_down: float = 4.0
    max_distance_m: float = 1000.0
    max_height_m: float = 120.0
    min_separation_m: float = 10.0


@dataclass(frozen=True)
class Scenario:
    name: str
    fleet: str
    t_f: float
    origin: tuple[float, float, float]
    coordination: CoordinationSpec
    schedule: Schedule
    network: NetworkSpec
    wind: WindSpec
    vehicles: tuple[VehicleSpec, ...]
    path: str = "<memory>"
    limits: LimitsSpec = LimitsSpec()

    @property
    def n(self) -> int:
        return len(self.vehicles)

    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(v.id for v in self.vehicles)

    def vehicle(self, vid: int) -> VehicleSpec:
        for v in self.vehicles:
            if v.id == vid:
                return v
        raise KeyError(f"scenario {self.path} has no vehicle {vid} (ids {list(self.ids)})")

    def wind_for(self, vid: int) -> WindSpec:
        gusts = tuple(g for g in self.wind.gusts if g.vehicle in (None, vid))
        return WindSpec(
            self.wind.steady_enu, self.wind.turbulence_intensity, self.wind.turbulence_seed, gusts
        )


class _Checker:
    """Collects problems while reading typed values out of nested tables."""

    def __init__(self) -> None:
        self.problems: list[str] = []

    def bad(self, where: str, value: Any, allowed: str) -> None:
        self.problems.append(f"{where} = {value!r}: {allowed}")

    def table(self, parent: dict, key: str, where: str, required: bool = True) -> dict:
        v = parent.get(key)
        if v is None:
            if required:
                self.problems.append(f"{where}: missing table [{where}]")
            return {}
        if not isinstance(v, dict):
            self.bad(where, v, "expected a table")
            return {}
        return v

    def number(
        self,
        tbl: dict,
        key: str,
        where: str,
        default: float | None = None,
        ok: Callable[[float], bool] = lambda x: True,
        allowed: str = "a finite number",
    ) -> float:
        path = f"{where}.{key}" if where else key
        if key not in tbl:
            if default is None:
                self.problems.append(f"{path}: missing ({allowed})")
                return math.nan
            return default
        v = tbl[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not ok(float(v)):
            self.bad(path, v, allowed)
            return math.nan if default is None else default
        return float(v)

    def vector(self, v: Any, where: str, dim: int = 3) -> np.ndarray:
        ok = (
            isinstance(v, list)
            and len(v) == dim
            and all(isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in v)
        )
        if not ok:
            self.bad(where, v, f"expected a list of {dim} finite numbers")
            return np.zeros(dim)
        return np.array(v, dtype=float)

    def unknown(self, tbl: dict, known: set[str], where: str) -> None:
        for k in tbl:
            if k not in known:
                self.problems.append(f"{where}.{k}: unknown field (allowed: {', '.join(sorted(known))})")


def _edges(c: _Checker, raw: Any, where: str, n: int) -> Digraph | None:
    if not isinstance(raw, list):
        c.bad(where, raw, "expected a list of [i, j] edges")
        return None
    edges = []
    for k, e in enumerate(raw):
        ok = (
            isinstance(e, list)
            and len(e) == 2
            and all(isinstance(x, int) and not isinstance(x, bool) for x in e)
        )
        if not ok or not (1 <= e[0] <= n and 1 <= e[1] <= n) or e[0] == e[1]:
            c.bad(f"{where}[{k}]", e, f"an edge [i, j] with i != j in 1..{n} (j sends to i)")
            continue
        edges.append(e)
    return Digraph.of(n, edges)


def _schedule(c: _Checker, topo: dict, n: int) -> Schedule | None:
    kind = topo.get("kind", "periodic")
    if kind == "periodic":
        c.unknown(topo, {"kind", "slot_s", "digraphs"}, "topology")
        slot = c.number(topo, "slot_s", "topology", ok=lambda x: x > 0, allowed="a slot length > 0 s")
        raw = topo.get("digraphs")
        if not isinstance(raw, list) or not raw:
            c.bad("topology.digraphs", raw, "a non-empty list of digraphs, each a list of [i, j] edges")
            return None
        graphs = [_edges(c, g, f"topology.digraphs[{k}]", n) for k, g in enumerate(raw)]
        if any(g is None for g in graphs) or math.isnan(slot):
            return None
        return PeriodicSchedule(n, slot, tuple(graphs))
    if kind == "timed":
        c.unknown(topo, {"kind", "changes"}, "topology")
        raw = topo.get("changes")
        if not isinstance(raw, list) or not raw:
            c.bad("topology.changes", raw, "a non-empty list of {t = ..., edges = [[i, j], ...]}")
            return None
        times, graphs = [], []
        for k, ch in enumerate(raw):
            where = f"topology.changes[{k}]"
            if not isinstance(ch, dict):
                c.bad(where, ch, "a table {t = ..., edges = [...]}")
                return None
            times.append(c.number(ch, "t", where, ok=lambda x: x >= 0, allowed="a time >= 0 s"))
            graphs.append(_edges(c, ch.get("edges"), f"{where}.edges", n))
        if times[0] != 0.0:
            c.bad("topology.changes[0].t", times[0], "the first change must be at t = 0")
        if any(b <= a for a, b in zip(times, times[1:], strict=False)):
            c.bad("topology.changes", times, "change times must increase strictly")
        if any(g is None for g in graphs) or c.problems:
            return None
        return TimedSchedule(n, tuple(times), tuple(graphs))
    c.bad("topology.kind", kind, 'one of "periodic", "timed"')
    return None


def parse_scenario(doc: dict, path: str = "<memory>") -> Scenario:
    """Validate a parsed TOML document and build the :class:`Scenario` (raises :class:`ScenarioError`)."""
    c = _Checker()
    c.unknown(
        doc, {"format", "mission", "coordination", "topology", "network", "wind", "vehicles", "limits"}, ""
    )
    if doc.get("format", FORMAT) != FORMAT:
        c.bad("format", doc.get("format"), f"this build reads format {FORMAT}")
    mission = c.table(doc, "mission", "mission")
    c.unknown(mission, {"name", "fleet", "t_f", "origin"}, "mission")
    name = mission.get("name", Path(path).stem)
    fleet = mission.get("fleet", name)
    if not isinstance(fleet, str) or not fleet or not all(ch.isalnum() or ch in "_-" for ch in fleet):
        c.bad("mission.fleet", fleet, "a non-empty name of letters, digits, '_' or '-' (a zenoh key part)")
    t_f = c.number(mission, "t_f", "mission", ok=lambda x: x > 0, allowed="an arrival time > 0 s")
    origin_v = c.vector(mission.get("origin", [0.0, 0.0, 0.0]), "mission.origin")
    if not (-90 <= origin_v[0] <= 90 and -180 <= origin_v[1] <= 180):
        c.bad("mission.origin", list(origin_v), "[lat in -90..90, lon in -180..180, alt m]")

    co = c.table(doc, "coordination", "coordination", required=False)
    c.unknown(
        co, {"a", "b", "eta", "gamma0", "gamma_dot0", "pace", "regulation_k", "threshold"}, "coordination"
    )
    pos, nonneg = (lambda x: x > 0), (lambda x: x >= 0)
    th = c.table(co, "threshold", "coordination.threshold", required=False)
    c.unknown(th, {"c1", "c2", "lambda_h"}, "coordination.threshold")
    co_d, th_d = CoordinationSpec(), Threshold()  # the defaults of every field left out
    threshold = Threshold(
        c.number(th, "c1", "coordination.threshold", th_d.c1, pos, "a threshold > 0"),
        c.number(th, "c2", "coordination.threshold", th_d.c2, nonneg, "a number >= 0"),
        c.number(th, "lambda_h", "coordination.threshold", th_d.lambda_h, nonneg, "a decay rate >= 0 (1/s)"),
    )
    pace_raw = co.get("pace", [list(p) for p in co_d.pace])
    pace: list[tuple[float, float]] = []
    if not isinstance(pace_raw, list) or not pace_raw:
        c.bad("coordination.pace", pace_raw, "a non-empty list of [t_start, value] pairs")
    else:
        for k, p in enumerate(pace_raw):
            ok = isinstance(p, list) and len(p) == 2 and all(isinstance(x, int | float) for x in p)
            if not ok or not math.isfinite(p[0]) or not (math.isfinite(p[1]) and p[1] > 0):
                c.bad(f"coordination.pace[{k}]", p, "[t_start >= 0, pace > 0]")
                continue
            pace.append((float(p[0]), float(p[1])))
        if pace and pace[0][0] != 0.0:
            c.bad("coordination.pace[0]", pace_raw[0], "the first piece must start at t = 0")
        if any(b[0] <= a[0] for a, b in zip(pace, pace[1:], strict=False)):
            c.bad("coordination.pace", pace_raw, "start times must increase strictly")
    coordination = CoordinationSpec(
        a=c.number(co, "a", "coordination", co_d.a, pos, "a gain > 0"),
        b=c.number(co, "b", "coordination", co_d.b, pos, "a gain > 0"),
        eta=c.number(co, "eta", "coordination", co_d.eta, pos, "a number > 0"),
        gamma0=c.number(co, "gamma0", "coordination", co_d.gamma0, nonneg, "a virtual time >= 0"),
        gamma_dot0=c.number(co, "gamma_dot0", "coordination", co_d.gamma_dot0, nonneg, "a rate >= 0"),
        pace=tuple(pace) or co_d.pace,
        regulation_k=c.number(
            co, "regulation_k", "coordination", co_d.regulation_k, nonneg, "a gain >= 0 (0 = off)"
        ),
        threshold=threshold,
    )

    net = c.table(doc, "network", "network", required=False)
    c.unknown(net, {"latency_s", "jitter_s", "loss", "bandwidth_bps", "seed"}, "network")
    seed = net.get("seed", 1)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        c.bad("network.seed", seed, "an integer >= 0")
        seed = 1
    network = NetworkSpec(
        c.number(net, "latency_s", "network", 0.0, nonneg, "a delay >= 0 s"),
        c.number(net, "jitter_s", "network", 0.0, nonneg, "a jitter >= 0 s"),
        c.number(net, "loss", "network", 0.0, lambda x: 0 <= x < 1, "a probability in [0, 1)"),
        c.number(net, "bandwidth_bps", "network", 0.0, nonneg, "bits/s >= 0 (0 = unlimited)"),
        seed,
    )

    vehicles_raw = doc.get("vehicles")
    vehicles: list[VehicleSpec] = []
    if not isinstance(vehicles_raw, list) or not vehicles_raw:
        c.problems.append("vehicles: missing; expected one [[vehicles]] table per vehicle")
        vehicles_raw = []
    for k, v in enumerate(vehicles_raw):
        where = f"vehicles[{k}]"
        if not isinstance(v, dict):
            c.bad(where, v, "a table")
            continue
        c.unknown(v, {"id", "initial_offset", "control_points", "mavlink"}, where)
        vid = v.get("id")
        if not isinstance(vid, int) or isinstance(vid, bool) or not 1 <= vid <= 65535:
            c.bad(f"{where}.id", vid, "an integer id in 1..65535")
            continue
        cps = v.get("control_points")
        if not isinstance(cps, list) or len(cps) < 2:
            c.bad(f"{where}.control_points", cps, "a list of at least 2 [x, y, z] points (ENU m)")
            cp = np.zeros((2, 3))
        else:
            cp = np.array([c.vector(p, f"{where}.control_points[{m}]") for m, p in enumerate(cps)])
        off = c.vector(v.get("initial_offset", [0.0, 0.0, 0.0]), f"{where}.initial_offset")
        url = v.get("mavlink")
        if url is not None and not isinstance(url, str):
            c.bad(f"{where}.mavlink", url, "a MAVLink URL string such as tcp:127.0.0.1:5760")
            url = None
        vehicles.append(VehicleSpec(vid, cp, off, url))
    ids = [v.id for v in vehicles]
    if ids and sorted(ids) != list(range(1, len(ids) + 1)):
        c.bad("vehicles[*].id", ids, f"ids must be 1..{len(ids)}, each once")
    vehicles.sort(key=lambda v: v.id)
    n = len(vehicles)

    topo = c.table(doc, "topology", "topology")
    schedule = _schedule(c, topo, max(n, 1)) if topo else None

    wind = c.table(doc, "wind", "wind", required=False)
    c.unknown(wind, {"steady_enu", "turbulence_intensity", "turbulence_seed", "gusts"}, "wind")
    gusts = []
    for k, g in enumerate(wind.get("gusts", [])):
        where = f"wind.gusts[{k}]"
        if not isinstance(g, dict):
            c.bad(where, g, "a table")
            continue
        c.unknown(g, {"vehicle", "t_start", "duration", "amplitude_enu"}, where)
        veh = g.get("vehicle")
        if veh is not None and veh not in ids:
            c.bad(f"{where}.vehicle", veh, f"one of the vehicle ids {ids} (or absent for all)")
        gusts.append(
            GustSpec(
                veh,
                c.number(g, "t_start", where, ok=nonneg, allowed="a mission time >= 0 s"),
                c.number(g, "duration", where, ok=pos, allowed="a duration > 0 s"),
                c.vector(g.get("amplitude_enu"), f"{where}.amplitude_enu"),
            )
        )
    tseed = wind.get("turbulence_seed", 1)
    if not isinstance(tseed, int) or isinstance(tseed, bool):
        c.bad("wind.turbulence_seed", tseed, "an integer")
        tseed = 1
    wind_spec = WindSpec(
        c.vector(wind.get("steady_enu", [0.0, 0.0, 0.0]), "wind.steady_enu"),
        c.number(wind, "turbulence_intensity", "wind", 0.0, nonneg, "m/s RMS >= 0"),
        tseed,
        tuple(gusts),
    )
    lim = c.table(doc, "limits", "limits", required=False)
    defaults = LimitsSpec()
    names = [f.name for f in dataclasses.fields(LimitsSpec)]
    c.unknown(lim, set(names), "limits")
    limits = LimitsSpec(
        *(c.number(lim, k, "limits", getattr(defaults, k), pos, "a limit > 0 (m, m/s, m/s^2)") for k in names)
    )
    if c.problems:
        raise ScenarioError(path, c.problems)
    assert schedule is not None
    return Scenario(
        name=str(name),
        fleet=fleet,
        t_f=t_f,
        origin=(float(origin_v[0]), float(origin_v[1]), float(origin_v[2])),
        coordination=coordination,
        schedule=schedule,
        network=network,
        wind=wind_spec,
        vehicles=tuple(vehicles),
        path=path,
        limits=limits,
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (raises :class:`ScenarioError` naming every bad field)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(str(p), [f"cannot read the file: {exc.strerror or exc}"]) from exc
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(str(p), [f"not valid TOML: {exc}"]) from exc
    return parse_scenario(doc, str(p))
