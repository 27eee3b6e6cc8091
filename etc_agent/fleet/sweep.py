"""``etc-fleet sweep``: fly a scenario in process over a grid of its fields, seeds, communication modes and
injected faults, one row of summary figures per point.

    etc-fleet sweep SCENARIO [--set FIELD=VALUES]... [--seeds N|S,S,...] [--comm etc|periodic:HZ]...
                    [--fault none|partition:VID:T0:T1|push:VID:T0:T1:X,Y,Z[+...]]...
                    [--vehicles sitl|prescribed] [--jobs N | --scheduler tcp://HOST:PORT]
                    [--out DIR] [--resume] [--margin S] [--refresh S] [--feedforward pace|full|none] [--quiet]

A **point** is one value of every ``--set`` field, one ``--comm``, one ``--fault``
(:func:`etc_agent.fleet.fault_sim.parse_fault`; default none) and one seed; the grid is their product (the
first ``--set`` varies slowest, the seed fastest).  ``VALUES`` is a comma list of TOML values
(``0.005,0.01,0.03``; ``[0,2,0],[0,4,0]``; a bare word is a string) or a range ``A:B:N`` (N values,
linspace, A and B included) or ``A:B:N:log`` (geomspace).  ``FIELD`` is the dotted path of a scenario
field as the scenario's own error messages write it (``coordination.threshold.c1``, ``network.loss``,
``vehicles[2].initial_offset``: list items by 0-based index).  Every value is checked by the scenario
parser before anything flies, so a field it does not know or a value it refuses is named with the
parser's reason (:class:`SweepError`, exit 2, nothing written).

**Seed** ``s`` (``--seeds N``: 1..N) sets ``wind.turbulence_seed`` (the Dryden turbulence of every vehicle)
and ``network.seed`` (the gate's loss and jitter draws) to ``s``; they are the scenario's only random
inputs (the initial offsets are given in the file).  Without ``--seeds`` the scenario's own seeds fly and
the row's ``seed`` is empty.  A point is deterministic: the same point and seed give the same row on any
run, with any ``--jobs``.

Each point flies :func:`etc_agent.fleet.inprocess.run_inprocess` (:func:`fly_point`, as ``etc-fleet run
--inprocess`` does: the SITL vehicle cores from the run-up, or the prescribed-error followers from t = 0),
in ``--jobs`` worker processes (:class:`concurrent.futures.ProcessPoolExecutor`, forked on Linux, spawned
elsewhere; ``--jobs 1`` flies in this process), or with ``--scheduler`` on the workers of a Dask
distributed cluster (:mod:`etc_agent.fleet.sweep_dask`, the same function on the same arguments: the same
rows).  The output folder::

    sweep.json      {"format", "scenario", "scenario_sha256", "settings", "fields", "rows": [...]}
    sweep.csv       the same rows, one column per key (lists as JSON text, None as an empty cell)
    scenario.toml   the scenario document the points override

A row (:func:`row_of`): ``seed``, ``comm``, ``fault``, each ``--set`` field, ``vehicles``, then every figure
of the run's summary (:func:`etc_agent.records.summary.summarize`) and of
:func:`etc_agent.fleet.fault_sim.point_figures` (estimate mismatch, the gate's counters, the gamma spread's
peak per mission second) flattened (:func:`flatten`): a per-vehicle list ``events`` becomes ``events.1`` ..
``events.N`` by vehicle id, a table ``gate`` becomes ``gate.delivered``, ...  Both files are rewritten after
every point, so an interrupted sweep keeps what it flew; ``--resume`` skips the points already in
``sweep.json`` (:func:`pending`) and refuses a folder swept with another scenario, other settings or other
fields.

Pure: the grid (:func:`parse_set`, :func:`parse_values`, :func:`expand_grid`), the override
(:func:`apply_point`, :func:`set_field`), the check (:func:`check_grid`), the rows (:func:`flatten`,
:func:`row_of`, :func:`per_vehicle`), resume (:func:`pending`, :func:`merge_rows`, :func:`check_resume`) and
the CSV text (:func:`csv_text`).  Shell: :func:`run_points` (the pool), :func:`run_sweep` (the files, the
progress bar) and the command line (:func:`add_sweep_commands`, :func:`run_command`).
"""

from __future__ import annotations

import argparse
import copy
import csv
import hashlib
import io
import itertools
import json
import math
import os
import re
import sys
import time
import tomllib
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from etc_agent.coordination.agent_core import AgentCore
from etc_agent.coordination.setpoint_limits import FEEDFORWARD_MODES
from etc_agent.coordination.trigger import parse_comm
from etc_agent.fleet.fault_sim import (
    MismatchMeter,
    fault_problems,
    parse_fault,
    point_figures,
    pushed_vehicles,
    with_faults,
)
from etc_agent.fleet.inprocess import prescribed_vehicles, run_inprocess, sitl_vehicles
from network.scenario import ScenarioError, parse_scenario

FORMAT = 1
VEHICLE_MODELS = ("sitl", "prescribed")
#: The scenario fields a seed sets (see the module docstring).
SEED_FIELDS = ("wind.turbulence_seed", "network.seed")
#: The row's own columns before the ``--set`` fields and the figures.
POINT_COLUMNS = ("seed", "comm", "fault")
#: Summary keys left out of a row: the same for every point of a sweep, or the point's own ``comm``.
DROPPED_KEYS = ("mode", "comm")


class SweepError(ValueError):
    """A bad ``--set``, ``--seeds``, ``--comm`` or output folder; the message names it."""


# -- the grid (pure) -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Axis:
    """One swept scenario field and its values (TOML values: numbers, booleans, strings, arrays)."""

    field: str
    values: tuple[Any, ...]


@dataclass(frozen=True)
class Point:
    """One point of the grid: a value per swept field, a communication mode, a fault
    (:func:`etc_agent.fleet.fault_sim.parse_fault`) and a seed (None: the scenario's own seeds)."""

    params: tuple[tuple[str, Any], ...]
    comm: str = "etc"
    seed: int | None = None
    fault: str = "none"

    def key(self) -> str:
        """The point's identity in the output (canonical JSON; equal points have equal keys)."""
        return json.dumps(
            {"params": dict(self.params), "comm": self.comm, "fault": self.fault, "seed": self.seed},
            sort_keys=True,
        )

    def label(self) -> str:
        """A short human-readable form, for messages."""
        parts = [f"{f}={json.dumps(v)}" for f, v in self.params] + [f"comm={self.comm}"]
        if self.fault != "none":
            parts.append(f"fault={self.fault}")
        if self.seed is not None:
            parts.append(f"seed={self.seed}")
        return " ".join(parts)


@dataclass(frozen=True)
class Settings:
    """What is the same for every point of a sweep (recorded in ``sweep.json``, checked on resume)."""

    vehicles: str = "sitl"  # sitl: the SITL vehicle cores from the run-up; prescribed: perfect followers
    margin_s: float = 2.0  # mission s flown after t_f
    refresh_s: float = 0.0  # robust mode: resend the latest sample every refresh_s (0: the paper's rule)
    feedforward: str = "pace"  # what of gamma'' the acceleration setpoint feeds forward

    def __post_init__(self) -> None:
        if self.vehicles not in VEHICLE_MODELS:
            raise SweepError(f"--vehicles {self.vehicles!r}: expected one of {', '.join(VEHICLE_MODELS)}")
        if self.feedforward not in FEEDFORWARD_MODES:
            raise SweepError(f"--feedforward {self.feedforward!r}: expected one of {FEEDFORWARD_MODES}")
        if not (math.isfinite(self.margin_s) and self.margin_s >= 0):
            raise SweepError(f"--margin {self.margin_s}: expected a number >= 0")
        if not (math.isfinite(self.refresh_s) and self.refresh_s >= 0):
            raise SweepError(f"--refresh {self.refresh_s}: expected a number >= 0")


_FIELD = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*(\[\d+\])*(\.[A-Za-z_][A-Za-z0-9_-]*(\[\d+\])*)*")


def _split_top(text: str) -> list[str]:
    """``text`` split at the commas outside brackets and quotes."""
    parts, depth, quote, cur = [], 0, "", []
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append("".join(cur))
            cur = []
            continue
        cur.append(ch)
    parts.append("".join(cur))
    return [p.strip() for p in parts]


def parse_value(text: str) -> Any:
    """One TOML value (``0.01``, ``3``, ``true``, ``"x"``, ``[0, 2, 0]``); a bare word is a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if text and re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.:-]*", text):
            return text
        raise SweepError(
            f"{text!r}: not a TOML value (a number, true/false, a string or an array)"
            + (" nor a range A:B:N" if ":" in text else "")
        ) from None


def _range(text: str) -> tuple[Any, ...] | None:
    """``A:B:N`` (linspace) or ``A:B:N:log`` (geomspace) as values; None if ``text`` is not a range."""
    parts = text.split(":")
    if len(parts) not in (3, 4) or (len(parts) == 4 and parts[3] != "log"):
        return None
    try:
        a, b = float(parts[0]), float(parts[1])
        n = int(parts[2])
    except ValueError:
        return None
    if not (math.isfinite(a) and math.isfinite(b)) or n < 1:
        raise SweepError(f"range {text!r}: expected A:B:N with finite A, B and N >= 1")
    if len(parts) == 4:
        if not (a > 0 and b > 0):
            raise SweepError(f"range {text!r}: a log range needs A > 0 and B > 0")
        xs = np.geomspace(a, b, n)
    else:
        xs = np.linspace(a, b, n)
    ints = all(re.fullmatch(r"[+-]?\d+", p) for p in parts[:2]) and len(parts) == 3
    if ints and all(float(x).is_integer() for x in xs):
        return tuple(int(round(x)) for x in xs)
    return tuple(float(f"{x:.12g}") for x in xs)


def parse_values(text: str) -> tuple[Any, ...]:
    """The values of ``VALUES``: a comma list of TOML values, or a range (see the module docstring)."""
    text = text.strip()
    if not text:
        raise SweepError("no values")
    rng = _range(text)
    if rng is not None:
        return rng
    return tuple(parse_value(p) for p in _split_top(text))


def parse_set(text: str) -> Axis:
    """``FIELD=VALUES`` as an :class:`Axis` (raises :class:`SweepError` naming the ``--set``)."""
    field, sep, values = text.partition("=")
    field = field.strip()
    if not sep or not _FIELD.fullmatch(field):
        raise SweepError(f"--set {text!r}: expected FIELD=VALUES, e.g. coordination.threshold.c1=0.01,0.03")
    try:
        return Axis(field, parse_values(values))
    except SweepError as exc:
        raise SweepError(f"--set {text!r}: {exc}") from None


def parse_seeds(text: str | None) -> tuple[int | None, ...]:
    """``N`` (seeds 1..N) or a comma list of seeds; None or empty: the scenario's own seeds only."""
    if text is None or not text.strip():
        return (None,)
    try:
        seeds = tuple(int(s) for s in text.split(",")) if "," in text else tuple(range(1, int(text) + 1))
    except ValueError:
        seeds = ()
    if not seeds or any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise SweepError(f"--seeds {text!r}: expected N >= 1 (seeds 1..N) or distinct seeds >= 0, e.g. 1,5,9")
    return seeds


def expand_grid(
    axes: Sequence[Axis],
    comms: Sequence[str] = ("etc",),
    seeds: Sequence[int | None] = (None,),
    faults: Sequence[str] = ("none",),
) -> list[Point]:
    """Every point of the grid: the product of the axes' values, the comms, the faults and the seeds, in
    that order (the first axis slowest, the seed fastest)."""
    fields = [a.field for a in axes]
    dup = sorted({f for f in fields if fields.count(f) > 1})
    if dup:
        raise SweepError(
            f"--set {dup[0]}: given more than once (one --set per field, a comma list of values)"
        )
    if any(s is not None for s in seeds):
        seeded = sorted(set(fields) & set(SEED_FIELDS))
        if seeded:
            raise SweepError(f"--set {seeded[0]}: the seed sets it; sweep it with --seeds, or drop --seeds")
    out = []
    for values in itertools.product(*(a.values for a in axes)):
        for comm in comms:
            for fault in faults:
                for seed in seeds:
                    out.append(Point(tuple(zip(fields, values, strict=True)), comm, seed, fault))
    return out


# -- the override (pure) ---------------------------------------------------------------------------------
_PART = re.compile(r"([^.\[\]]+)((?:\[\d+\])*)")


def set_field(doc: dict, field: str, value: Any) -> None:
    """Set the dotted ``field`` of ``doc`` in place, creating missing tables (raises :class:`SweepError`
    where the path runs through something that is not a table or past the end of a list)."""
    node: Any = doc
    steps: list[str | int] = []
    for part in field.split("."):
        m = _PART.fullmatch(part)
        if m is None:
            raise SweepError(f"--set {field}: {part!r} is not a field name")
        steps.append(m.group(1))
        steps.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    where = ""
    for k, step in enumerate(steps):
        last = k == len(steps) - 1
        if isinstance(step, int):
            if not isinstance(node, list) or step >= len(node):
                n = len(node) if isinstance(node, list) else 0
                raise SweepError(f"--set {field}: {where} has no item [{step}] (it has {n})")
            if last:
                node[step] = value
            else:
                node = node[step]
            where += f"[{step}]"
            continue
        if not isinstance(node, dict):
            raise SweepError(f"--set {field}: {where} is not a table")
        if last:
            node[step] = value
        else:
            nxt = steps[k + 1]
            node = node.setdefault(step, [] if isinstance(nxt, int) else {})
        where = f"{where}.{step}" if where else step


def apply_point(doc: dict, point: Point) -> dict:
    """A copy of the scenario document with the point's fields and seed set (``doc`` is not changed)."""
    out = copy.deepcopy(doc)
    for field, value in point.params:
        set_field(out, field, copy.deepcopy(value))
    if point.seed is not None:
        for field in SEED_FIELDS:
            set_field(out, field, point.seed)
    return out


def check_grid(
    doc: dict,
    axes: Sequence[Axis],
    comms: Sequence[str],
    points: Sequence[Point],
    path: str,
    faults: Sequence[str] = ("none",),
    vehicles: str = "sitl",
) -> None:
    """Every value of every axis, every comm, every fault (for ``--vehicles vehicles``) and every point
    parsed as the scenario parser would, before anything flies; raises :class:`SweepError` naming every bad
    ``--set`` value (with the parser's reason), comm or fault."""
    try:
        base = parse_scenario(copy.deepcopy(doc), path)
    except ScenarioError as exc:
        raise SweepError(str(exc)) from None
    problems = []
    for axis in axes:
        for value in axis.values:
            try:
                parse_scenario(apply_point(doc, Point(((axis.field, value),))), path)
            except SweepError as exc:
                problems.append(str(exc))
            except ScenarioError as exc:
                reasons = "; ".join(q.lstrip(".") for q in exc.problems)
                problems.append(f"--set {axis.field}={json.dumps(value)}: {reasons}")
    for comm in comms:
        try:
            parse_comm(comm, base.coordination.threshold)
        except ValueError as exc:
            problems.append(str(exc))
    for fault in faults:
        try:
            problems.extend(fault_problems(parse_fault(fault), base, vehicles))
        except ValueError as exc:
            problems.append(str(exc))
    if problems:
        raise SweepError("\n".join(problems))
    for p in points:  # combinations the single values passed (rare: fields that constrain each other)
        try:
            parse_scenario(apply_point(doc, p), path)
        except ScenarioError as exc:
            problems.append(f"point {p.label()}: {'; '.join(exc.problems)}")
    if problems:
        raise SweepError("\n".join(problems))


# -- rows (pure) -----------------------------------------------------------------------------------------
def _scalar(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    return v


def flatten(figures: dict, prefix: str = "") -> dict[str, Any]:
    """``figures`` with nested tables as ``a.b`` and lists as ``a.1``, ``a.2``, ... (the per-vehicle lists of
    a summary are by vehicle id, so ``events.3`` is vehicle 3's)."""
    out: dict[str, Any] = {}
    for k, v in figures.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, f"{name}."))
        elif isinstance(v, list | tuple | np.ndarray):
            out.update(flatten({str(i): x for i, x in enumerate(list(v), 1)}, f"{name}."))
        else:
            out[name] = _scalar(v)
    return out


def row_of(point: Point, settings: Settings, summary: dict) -> dict[str, Any]:
    """The point's row: ``seed``, ``comm``, its fields, ``vehicles``, then the summary flattened."""
    row: dict[str, Any] = {"seed": point.seed, "comm": point.comm, "fault": point.fault}
    row.update(point.params)
    row["vehicles"] = settings.vehicles
    for k, v in flatten({k: v for k, v in summary.items() if k not in DROPPED_KEYS}).items():
        row.setdefault(k, v)
    return row


def point_of_row(row: dict, fields: Sequence[str]) -> Point:
    """The point a row was flown for (``fields``: the sweep's ``--set`` fields; a row without ``fault``
    is of a sweep from before faults: none)."""
    return Point(tuple((f, row[f]) for f in fields), row["comm"], row["seed"], row.get("fault", "none"))


def per_vehicle(row: dict, figure: str) -> list[Any]:
    """A flattened per-vehicle figure back as a list by vehicle id (``events`` from ``events.1`` ..)."""
    out, k = [], 1
    while f"{figure}.{k}" in row:
        out.append(row[f"{figure}.{k}"])
        k += 1
    return out


# -- resume and the files (pure) -------------------------------------------------------------------------
def doc_sha256(doc: dict) -> str:
    """A digest of the scenario document's content (not of its file's comments or layout)."""
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()


def header(scenario: str, doc: dict, settings: Settings, fields: Sequence[str]) -> dict[str, Any]:
    """The ``sweep.json`` object without its rows."""
    return {
        "format": FORMAT,
        "scenario": scenario,
        "scenario_sha256": doc_sha256(doc),
        "settings": asdict(settings),
        "fields": list(fields),
    }


def check_resume(existing: dict, head: dict) -> None:
    """Raise :class:`SweepError` unless ``existing`` (a ``sweep.json``) was swept like ``head``."""
    for key, what in (
        ("format", "format"),
        ("scenario_sha256", "scenario document"),
        ("settings", "settings (--vehicles, --margin, --refresh, --feedforward)"),
        ("fields", "--set fields"),
    ):
        if existing.get(key) != head[key]:
            raise SweepError(
                f"--resume: the folder's sweep has another {what} ({existing.get(key)!r}, "
                f"now {head[key]!r}); use another --out"
            )


def pending(points: Sequence[Point], rows: Iterable[dict], fields: Sequence[str]) -> list[Point]:
    """The points that no row is for yet, in grid order."""
    done = {point_of_row(r, fields).key() for r in rows}
    return [p for p in points if p.key() not in done]


def merge_rows(rows: Iterable[dict], points: Sequence[Point], fields: Sequence[str]) -> list[dict]:
    """The rows in grid order, then those of points outside the grid (an earlier, wider sweep) as they came;
    a later row for the same point replaces an earlier one."""
    by_key: dict[str, dict] = {}
    for r in rows:
        by_key[point_of_row(r, fields).key()] = r
    order = {p.key(): k for k, p in enumerate(points)}
    keys = sorted(by_key, key=lambda k: (0, order[k]) if k in order else (1, 0))
    return [by_key[k] for k in keys]


def columns(rows: Iterable[dict]) -> list[str]:
    """Every key of the rows, in the order they first appear."""
    out: dict[str, None] = {}
    for r in rows:
        out.update(dict.fromkeys(r))
    return list(out)


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, list | dict):
        return json.dumps(v)
    return repr(v) if isinstance(v, float) else str(v)


def csv_text(rows: Sequence[dict]) -> str:
    """The rows as CSV, one column per key of :func:`columns`."""
    cols = columns(rows)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in cols])
    return buf.getvalue()


# -- one point (the in-process fleet) --------------------------------------------------------------------
def fly_point(doc: dict, point: Point, settings: Settings, path: str = "<sweep>") -> dict[str, Any]:
    """Fly one point with :func:`etc_agent.fleet.inprocess.run_inprocess`, its fault injected
    (:mod:`etc_agent.fleet.fault_sim`), and return its row: the summary and
    :func:`etc_agent.fleet.fault_sim.point_figures`."""
    faults = parse_fault(point.fault)
    sc = with_faults(parse_scenario(apply_point(doc, point), path), faults)
    agents = {
        v.id: AgentCore(sc, v.id, point.comm, refresh_s=settings.refresh_s, feedforward=settings.feedforward)
        for v in sc.vehicles
    }
    if settings.vehicles == "sitl":
        t0 = -(max(a.runup.duration for a in agents.values()) + 1.0)
        models = sitl_vehicles(sc, agents, t0)
    else:
        t0, models = 0.0, pushed_vehicles(sc, prescribed_vehicles(sc), faults)
    meter = MismatchMeter.for_scenario(sc)
    run = run_inprocess(
        sc, models, point.comm, t_start=t0, agents=agents, margin_s=settings.margin_s, on_tick=meter
    )
    return row_of(point, settings, {**run.summary, **point_figures(run, meter)})


@dataclass
class Outcome:
    """A flown point: its row, or the error that stopped it (a traceback's text)."""

    point: Point
    row: dict[str, Any] | None
    error: str | None = None


def _fly_caught(doc: dict, point: Point, settings: Settings, path: str) -> Outcome:
    try:
        return Outcome(point, fly_point(doc, point, settings, path))
    except Exception:  # one bad point does not stop the sweep: reported, not written, retried on --resume
        return Outcome(point, None, traceback.format_exc())


# -- the shell: the pool, the files, the command line ----------------------------------------------------
def default_jobs() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _pool_context():
    """Forked workers on Linux (they inherit the imported modules: no second start-up per worker), spawned
    ones elsewhere."""
    import multiprocessing

    if sys.platform == "linux" and "fork" in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("fork")
    return multiprocessing.get_context("spawn")


def run_points(
    doc: dict,
    points: Sequence[Point],
    settings: Settings,
    jobs: int = 1,
    path: str = "<sweep>",
    scheduler: str | None = None,
) -> Iterator[Outcome]:
    """Fly ``points``, yielding each :class:`Outcome` as it completes: on the Dask scheduler at
    ``scheduler`` when one is given (:mod:`etc_agent.fleet.sweep_dask`; ``jobs`` is then the cluster's
    business), else in this process for ``jobs`` 1, else in a pool of ``jobs`` worker processes.  The
    pool's workers start here, before the caller starts any thread of its own (a progress bar's), since a
    forked worker holds only the forking thread."""
    if scheduler is not None and points:
        return _on_scheduler(scheduler, doc, points, settings, path)
    if jobs <= 1 or len(points) <= 1:
        return (_fly_caught(doc, p, settings, path) for p in points)
    pool = ProcessPoolExecutor(max_workers=min(jobs, len(points)), mp_context=_pool_context())
    try:
        futures = {pool.submit(_fly_caught, doc, p, settings, path) for p in points}
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    return _completed(pool, futures)


def _on_scheduler(
    address: str, doc: dict, points: Sequence[Point], settings: Settings, path: str
) -> Iterator[Outcome]:
    """The points flown by :func:`_fly_caught` in the Dask cluster; a call the cluster itself failed (a
    worker without the project, one lost too often) is that point's error, as a raising point's is."""
    from etc_agent.fleet.sweep_dask import SchedulerError, map_completed

    try:
        done = map_completed(address, _fly_caught, [(doc, p, settings, path) for p in points])
    except SchedulerError as exc:
        raise SweepError(str(exc)) from None
    return _outcomes_of(points, done)


def _outcomes_of(points: Sequence[Point], done: Iterator[tuple[int, Any, str | None]]) -> Iterator[Outcome]:
    try:
        for k, out, err in done:
            yield out if err is None else Outcome(points[k], None, err)
    finally:
        done.close()  # type: ignore[attr-defined]  # a generator: cancels what is left, closes the client


def _completed(pool: ProcessPoolExecutor, todo: set) -> Iterator[Outcome]:
    """The outcomes as they complete; on Ctrl-C (or when the caller stops early) the pool's own workers are
    ended at once, not left to finish the points they hold."""
    try:
        while todo:
            done, todo = wait(todo, return_when=FIRST_COMPLETED)
            for fut in done:
                yield fut.result()
    except BaseException:
        procs = list((getattr(pool, "_processes", None) or {}).values())
        for proc in procs:
            proc.terminate()
        for proc in procs:
            proc.join(timeout=5.0)
        pool.shutdown(wait=True, cancel_futures=True)  # the pool sees its workers gone and winds up
        raise
    pool.shutdown(wait=True)


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def write_outputs(out: Path, head: dict, rows: Sequence[dict]) -> None:
    """``sweep.json`` and ``sweep.csv`` of ``rows`` (each replaced whole, never half-written)."""
    _write_atomic(out / "sweep.json", json.dumps({**head, "rows": list(rows)}, indent=1) + "\n")
    _write_atomic(out / "sweep.csv", csv_text(rows))


def read_sweep(out: Path) -> dict:
    """``DIR/sweep.json`` (raises :class:`SweepError` when it is missing or unreadable)."""
    p = Path(out) / "sweep.json"
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise SweepError(f"{p}: cannot read the sweep ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("rows"), list):
        raise SweepError(f"{p}: not a sweep file (no rows)")
    return data


@dataclass
class SweepResult:
    """What :func:`run_sweep` did."""

    rows: list[dict]
    flown: int
    skipped: int
    failed: list[Outcome]
    wall_s: float


def run_sweep(
    scenario: Path,
    axes: Sequence[Axis],
    comms: Sequence[str],
    seeds: Sequence[int | None],
    settings: Settings,
    out: Path,
    jobs: int = 1,
    resume: bool = False,
    progress: bool = True,
    on_outcome: Callable[[Outcome], None] | None = None,
    scheduler: str | None = None,
    faults: Sequence[str] = ("none",),
) -> SweepResult:
    """Check the grid, then fly its pending points into ``out`` (see the module docstring); raises
    :class:`SweepError` with nothing written on a bad grid or folder."""
    try:
        text = Path(scenario).read_text(encoding="utf-8")
        doc = tomllib.loads(text)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise SweepError(f"scenario {scenario}: {exc}") from None
    points = expand_grid(axes, comms, seeds, faults)
    check_grid(doc, axes, comms, points, str(scenario), faults, settings.vehicles)
    fields = [a.field for a in axes]
    head = header(str(scenario), doc, settings, fields)
    out = Path(out)
    rows: list[dict] = []
    if (out / "sweep.json").exists():
        if not resume:
            raise SweepError(f"{out} already holds a sweep: --resume to go on with it, or another --out")
        existing = read_sweep(out)
        check_resume(existing, head)
        rows = list(existing["rows"])
    todo = pending(points, rows, fields)
    w0 = time.perf_counter()
    # the workers start (or the scheduler answers) before the bar and before anything is written
    outcomes = run_points(doc, todo, settings, jobs, str(scenario), scheduler)
    out.mkdir(parents=True, exist_ok=True)
    (out / "scenario.toml").write_text(text, encoding="utf-8")
    failed: list[Outcome] = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), unit="point", desc="sweep", file=sys.stderr, dynamic_ncols=True)
    try:
        for o in outcomes:
            if o.row is None:
                failed.append(o)
            else:
                rows = merge_rows([*rows, o.row], points, fields)
                write_outputs(out, head, rows)
            if on_outcome is not None:
                on_outcome(o)
            if bar is not None:
                bar.update(1)
                if failed:
                    bar.set_postfix(failed=len(failed))
    finally:
        if bar is not None:
            bar.close()
    rows = merge_rows(rows, points, fields)
    write_outputs(out, head, rows)
    return SweepResult(
        rows, len(todo) - len(failed), len(points) - len(todo), failed, time.perf_counter() - w0
    )


def default_out(scenario: Path) -> Path:
    return Path("runs") / f"sweep-{Path(scenario).stem}-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"


def add_sweep_commands(sub: argparse._SubParsersAction) -> None:
    """The ``sweep`` and ``sweep-plot`` subcommands (of ``etc-fleet``), on the subparsers ``sub``."""
    s = sub.add_parser("sweep", help="fly a scenario in process over a grid of fields, seeds and comms")
    s.add_argument("scenario", type=Path)
    s.add_argument(
        "--set",
        dest="sets",
        action="append",
        default=[],
        metavar="FIELD=VALUES",
        help="a scenario field and its values: a comma list or A:B:N (linspace), A:B:N:log (repeatable)",
    )
    s.add_argument("--seeds", default=None, metavar="N|S,S,..", help="seeds 1..N (or a list); default: none")
    s.add_argument(
        "--comm", dest="comms", action="append", default=None, help="etc or periodic:HZ (repeatable; etc)"
    )
    s.add_argument(
        "--fault",
        dest="faults",
        action="append",
        default=None,
        metavar="SPEC",
        help="none, partition:VID:T0:T1, push:VID:T0:T1:X,Y,Z (prescribed), joined by + (repeatable; none)",
    )
    s.add_argument(
        "--vehicles", choices=VEHICLE_MODELS, default="sitl", help="SITL cores or perfect followers"
    )
    s.add_argument("--jobs", type=int, default=None, help="worker processes (default: every core)")
    s.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="fly the points on this Dask distributed scheduler's workers instead (the [dask] extra)",
    )
    s.add_argument("--out", type=Path, default=None, help="output folder (default runs/sweep-<name>-<time>)")
    s.add_argument("--resume", action="store_true", help="skip the points already in --out")
    s.add_argument("--margin", type=float, default=2.0, help="mission s flown after t_f (default 2)")
    s.add_argument("--refresh", type=float, default=0.0, help="robust mode: resend every S s (0: off)")
    s.add_argument("--feedforward", choices=FEEDFORWARD_MODES, default="pace")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    from etc_agent.fleet.sweep_plot import add_plot_command

    add_plot_command(sub)


def run_command(args: argparse.Namespace) -> int:
    """``etc-fleet sweep`` / ``sweep-plot``: exit 0 when every point flew, 1 when one failed, 2 for bad
    arguments or folders (nothing written), 130 on Ctrl-C (the rows flown so far are kept)."""
    if args.cmd == "sweep-plot":
        from etc_agent.fleet.sweep_plot import run_plot

        return run_plot(args)
    out = args.out or default_out(args.scenario)
    try:
        if args.resume and args.out is None:
            raise SweepError("--resume needs --out DIR (the folder to go on with)")
        if args.jobs is not None and args.jobs < 1:
            raise SweepError(f"--jobs {args.jobs}: expected N >= 1")
        if args.jobs is not None and args.scheduler is not None:
            raise SweepError("--jobs with --scheduler: the scheduler's workers fly the points; give one")
        axes = [parse_set(t) for t in args.sets]
        seeds = parse_seeds(args.seeds)
        settings = Settings(args.vehicles, args.margin, args.refresh, args.feedforward)
        result = run_sweep(
            args.scenario,
            axes,
            args.comms or ["etc"],
            seeds,
            settings,
            out,
            jobs=args.jobs or default_jobs(),
            resume=args.resume,
            progress=not args.quiet,
            scheduler=args.scheduler,
            faults=args.faults or ["none"],
        )
    except SweepError as exc:
        print(f"etc-fleet sweep: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"etc-fleet sweep: interrupted; the rows flown so far are in {out}", file=sys.stderr)
        return 130
    for o in result.failed:
        print(f"etc-fleet sweep: point {o.point.label()} failed:\n{o.error}", file=sys.stderr)
    print(
        f"{result.flown} points flown, {result.skipped} already done, {len(result.failed)} failed "
        f"in {result.wall_s:.1f} s; {len(result.rows)} rows in {out / 'sweep.csv'} and {out / 'sweep.json'}"
    )
    return 1 if result.failed else 0
