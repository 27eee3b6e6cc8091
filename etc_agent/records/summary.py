"""Figures of a run, computed the same way for the in-process and the multi-process fleet, and the run's
``summary.json``.

Input: per-vehicle traces (:class:`Trace`: time, gamma, gamma', ENU position, path-following error, the
sample instants; read from the agents' logs by :func:`etc_agent.records.agent_log.read_trace`), plus the
gate's counters.  Output: :class:`SummaryFigures` (:func:`summary_figures`; :func:`summarize` gives them as
the ``summary.json`` object).  The launcher adds its own keys (:class:`RunInfo`); :func:`read_summary`
reads the file back.

Grid-based figures use a 0.01 s grid over ``[0, min last tick)``.  "Running" means before any vehicle's
gamma reaches ``t_f``.  If an agent's log has fewer than two ticks the figures are left out and the file
holds only ``t_f`` and the launcher's keys.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from etc_agent.coordination.arrival import plane_crossing_time
from etc_agent.records.jsonl import (
    BadRecord,
    counters,
    from_json,
    integer,
    json_object,
    list_of,
    optional,
    real,
    real_or_inf,
    rec_field,
    text,
    to_json,
    with_field_docs,
)


@dataclass
class Trace:
    """What one agent logged, one row per tick."""

    vid: int
    t: list[float] = field(default_factory=list)
    gamma: list[float] = field(default_factory=list)
    gamma_dot: list[float] = field(default_factory=list)
    position: list[tuple[float, float, float]] = field(default_factory=list)
    e_pf: list[tuple[float, float, float]] = field(default_factory=list)
    acc_cmd: list[tuple[float, float, float]] = field(default_factory=list)  # commanded, ENU m/s^2
    sample_times: list[float] = field(default_factory=list)
    transmissions: int = 0
    rejected: int = 0
    clipped_setpoints: int = 0
    #: the lowest d(vehicle time) / d(mission time) the agent measured (etc_agent.safety.vehicle_clock); None
    #: where unknown: in process, where the vehicle cores step on the mission clock itself
    vehicle_clock_ratio_min: float | None = None
    #: before the start: (wall time, ENU position, flying), from the agent's "pre" records
    prestart: list[tuple[float, tuple[float, float, float], bool]] = field(default_factory=list)

    def add(self, t: float, gamma: float, gamma_dot: float, position, e_pf, acc_cmd=(0.0, 0.0, 0.0)) -> None:
        self.t.append(t)
        self.gamma.append(gamma)
        self.gamma_dot.append(gamma_dot)
        self.position.append(_floats(position))
        self.e_pf.append(_floats(e_pf))
        self.acc_cmd.append(_floats(acc_cmd))


def _floats(x) -> tuple[float, ...]:  # noqa: ANN001
    """A vector as a tuple of Python floats (an array's ``tolist``, a tick's hot path)."""
    return tuple(x.tolist()) if isinstance(x, np.ndarray) else tuple(map(float, x))


_opt_real = optional(real)


@with_field_docs
@dataclass(frozen=True, kw_only=True)
class SummaryFigures:
    """The figures of a run (the first keys of ``summary.json``), one list entry per vehicle by id where a
    field is a list."""

    t_f: float = rec_field("t_f", "the planned common arrival time", "s", check=real)
    arrival_s: list[float | None] = rec_field(
        "arrival_s",
        "per vehicle: the first time its position reaches the plane through p_d(t_f) normal to p_d'(t_f)"
        " (null if it never does)",
        "s",
        check=list_of(_opt_real),
    )
    arrival_spread_s: float | None = rec_field(
        "arrival_spread_s", "max - min of arrival_s (null unless every vehicle arrived)", "s", check=_opt_real
    )
    mean_arrival_minus_tf_s: float | None = rec_field(
        "mean_arrival_minus_tf_s",
        "the mean arrival of the vehicles that arrived, minus t_f",
        "s",
        check=_opt_real,
    )
    gamma_ahead_before_tf_s: list[float | None] = rec_field(
        "gamma_ahead_before_tf_s",
        "per vehicle: gamma_i - t one mission second before t_f, how far its virtual time runs ahead of"
        " the clock (a vehicle on p_d(gamma_i) arrives that much early; null: no tick then)",
        "s",
        check=list_of(_opt_real),
        default_factory=list,
    )
    arrival_spread_airframe_s: float | None = rec_field(
        "arrival_spread_airframe_s",
        "max - min of arrival_i - t_f + gamma_ahead_before_tf_s[i]: the arrival spread without the"
        " coordination's share (the spread of gamma_ahead_before_tf_s), what the vehicles' tracking adds"
        " (null unless every vehicle arrived)",
        "s",
        check=_opt_real,
        default=None,
    )
    events: list[int] = rec_field(
        "events",
        "per vehicle: its sample records (events or periodic samples)",
        "count",
        check=list_of(integer),
    )
    transmissions: int = rec_field(
        "transmissions", "the agents' tx records, all together", "packets", check=integer
    )
    deliveries: int = rec_field(
        "deliveries",
        "the gate's delivered counter (summed over its lives; at least its event log's count)",
        "packets",
        check=integer,
    )
    max_gamma_spread_after_5s: float | None = rec_field(
        "max_gamma_spread_after_5s",
        "max over running t >= 5 s of max_i gamma_i - min_i gamma_i",
        "s",
        check=_opt_real,
    )
    max_gamma_spread_after_10s: float | None = rec_field(
        "max_gamma_spread_after_10s", "the same from t = 10 s", "s", check=_opt_real
    )
    max_gamma_dot_error_after_5s: float | None = rec_field(
        "max_gamma_dot_error_after_5s",
        "max over running t >= 5 s of |gamma_i' - gd'| (gd': the last pace value)",
        "-",
        check=_opt_real,
    )
    max_path_error_m_after_5s: float | None = rec_field(
        "max_path_error_m_after_5s", "max over running t >= 5 s of |e_PF,i|", "m", check=_opt_real
    )
    min_separation_m: float = rec_field(
        "min_separation_m",
        "the smallest distance between two vehicles over the grid (Infinity with one vehicle)",
        "m",
        check=real_or_inf,
    )
    max_commanded_accel_h_ms2: float = rec_field(
        "max_commanded_accel_h_ms2", "the largest horizontal commanded acceleration", "m/s^2", check=real
    )
    max_commanded_accel_v_ms2: float = rec_field(
        "max_commanded_accel_v_ms2",
        "the largest vertical commanded acceleration, in magnitude",
        "m/s^2",
        check=real,
    )
    clipped_setpoints: list[int] = rec_field(
        "clipped_setpoints",
        "per vehicle: setpoints cut to the limits (end.clipped_setpoints)",
        "count",
        check=list_of(integer),
    )
    vehicle_clock_ratio_min: list[float | None] = rec_field(
        "vehicle_clock_ratio_min",
        "per vehicle: the lowest d(vehicle time) / d(mission time) its agent measured over 3 mission s"
        " (end.vehicle_clock_ratio_min, lowest over its lives; null if none, and in process, where the"
        " vehicle cores step on the mission clock)",
        "-",
        check=list_of(_opt_real),
    )
    min_separation_before_start_m: float | None = rec_field(
        "min_separation_before_start_m",
        "the closest approach of two flying vehicles before the start (pre records; null without two"
        " such tracks, and in process)",
        "m",
        check=_opt_real,
    )
    dropped_packets: int = rec_field(
        "dropped_packets",
        "the gate's dropped_inactive_edge + dropped_loss + dropped_late",
        "packets",
        check=integer,
    )
    rejected_packets: int = rec_field(
        "rejected_packets",
        "the gate's rejected + the agents' own rejections (end.rejected)",
        "packets",
        check=integer,
    )


@with_field_docs
@dataclass(frozen=True, kw_only=True)
class RunInfo:
    """What the launcher adds to the figures in ``summary.json`` (etc_agent.fleet.supervisor): how the run
    was flown and what went wrong.  Keys a mode does not write read as their defaults."""

    mode: str = rec_field(
        "mode", "processes, inprocess, or hosts (etc-fleet start --out)", check=text, default=""
    )
    comm: str = rec_field("comm", "--comm: etc or periodic:HZ", check=text, default="")
    speedup: float | None = rec_field(
        "speedup", "--speedup (null in process)", "-", check=_opt_real, default=None
    )
    mission_wall_s: float | None = rec_field(
        "mission_wall_s",
        "wall time of the mission from the epoch (in process: the whole run); null if it never started",
        "s",
        check=_opt_real,
        default=None,
    )
    realtime_factor: float | None = rec_field(
        "realtime_factor", "in process only: simulated s per wall s", "-", check=_opt_real, default=None
    )
    refresh_s: float | None = rec_field(
        "refresh_s", "process mode only: --refresh (0: off)", "s", check=_opt_real, default=None
    )
    failures: list[str] = rec_field(
        "failures",
        "crashes, timeouts, 'agent N logged no mission', the interruption",
        check=list_of(text),
        default_factory=list,
    )
    interrupted: str | None = rec_field(
        "interrupted", "process mode only: SIGINT or SIGTERM, else null", check=optional(text), default=None
    )
    restarts: list[dict] = rec_field(
        "restarts",
        "process mode only: [{process, t (mission s), pid, code, new_pid, life}]",
        check=list_of(json_object),
        default_factory=list,
    )
    exit_codes: dict[str, int] = rec_field(
        "exit_codes", "process mode only: {process name: return code}", check=counters, default_factory=dict
    )
    warnings: list[str] = rec_field(
        "warnings",
        "only when the figures failed: ['figures not written: ...']",
        check=list_of(text),
        default_factory=list,
    )


@dataclass(frozen=True)
class RunSummary:
    """``summary.json`` read back: the figures (None when the run has none or they do not read), the
    launcher's keys, and the object as written."""

    t_f: float | None
    figures: SummaryFigures | None
    info: RunInfo
    raw: dict[str, Any]


def read_summary(path: str | Path) -> RunSummary | None:
    """A run's ``summary.json``; None when it is missing, unreadable or not a JSON object.  Figures or
    launcher keys that do not read (a value of the wrong kind) are left out, never raised."""
    try:
        raw = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    if not isinstance(raw, dict):
        return None
    try:
        figures = from_json(SummaryFigures, raw)
    except BadRecord:
        figures = None
    try:
        info = from_json(RunInfo, raw)
    except BadRecord:
        info = RunInfo()
    t_f = raw.get("t_f")
    try:
        t_f = real(t_f)
    except BadRecord:
        t_f = None
    return RunSummary(t_f, figures, info, raw)


def _on_grid(traces: list[Trace], grid: np.ndarray, attr: str) -> np.ndarray:
    return np.array([np.interp(grid, tr.t, getattr(tr, attr)) for tr in traces])


def _last_running_tick(tr: Trace, t_f: float) -> float:
    """The time of the vehicle's last tick with gamma < t_f (its last tick if it never arrives)."""
    done = np.nonzero(np.asarray(tr.gamma) >= t_f - 1e-9)[0]
    if not done.size:
        return tr.t[-1]
    return tr.t[done[0] - 1] if done[0] > 0 else 0.0


def closest_approach_before_start(traces: list[Trace], step_s: float = 0.05):
    """The smallest distance between two vehicles both flying before the start, on a common wall-time
    grid (a vehicle counts as flying at a grid instant when both records around it say it flies); None
    without two such tracks (in process, where the vehicles start at their ready points)."""
    tracks = []
    for tr in traces:
        if len(tr.prestart) < 2:
            continue
        w = np.array([p[0] for p in tr.prestart])
        flying = np.array([float(p[2]) for p in tr.prestart])
        tracks.append((w, np.array([p[1] for p in tr.prestart]), flying))
    best = None
    for a in range(len(tracks)):
        for b in range(a + 1, len(tracks)):
            (wa, pa, ha), (wb, pb, hb) = tracks[a], tracks[b]
            lo, hi = max(wa[0], wb[0]), min(wa[-1], wb[-1])
            if hi <= lo:
                continue
            grid = np.arange(lo, hi, step_s)
            up = (np.interp(grid, wa, ha) > 0.999) & (np.interp(grid, wb, hb) > 0.999)
            if not np.any(up):
                continue
            d = np.linalg.norm(
                np.array(
                    [np.interp(grid[up], wa, pa[:, k]) - np.interp(grid[up], wb, pb[:, k]) for k in range(3)]
                ),
                axis=0,
            )
            best = float(d.min()) if best is None else min(best, float(d.min()))
    return best


def summarize(
    traces: list[Trace],
    t_f: float,
    final_points: dict[int, np.ndarray],
    final_normals: dict[int, np.ndarray],
    gate_counts: dict,
    gamma_dot_d: float = 1.0,
) -> dict:
    """The summary.json figures as its JSON object (:func:`summary_figures`)."""
    return to_json(summary_figures(traces, t_f, final_points, final_normals, gate_counts, gamma_dot_d))


def _gamma_ahead(tr: Trace, t: float) -> float | None:
    """``gamma - t`` at the last tick at or before mission time ``t`` (None: no tick up to then)."""
    k = int(np.searchsorted(tr.t, t, side="right")) - 1
    return None if k < 0 else float(tr.gamma[k] - tr.t[k])


def summary_figures(
    traces: list[Trace],
    t_f: float,
    final_points: dict[int, np.ndarray],
    final_normals: dict[int, np.ndarray],
    gate_counts: dict,
    gamma_dot_d: float = 1.0,
) -> SummaryFigures:
    """The figures of the traces (one per vehicle, at least two ticks each): ``final_points`` and
    ``final_normals`` give each vehicle's arrival plane, ``gate_counts`` the gate's counters,
    ``gamma_dot_d`` the desired pace of the gamma' error."""
    traces = sorted(traces, key=lambda tr: tr.vid)
    arrivals = [
        plane_crossing_time(tr.t, np.array(tr.position), final_points[tr.vid], final_normals[tr.vid])
        for tr in traces
    ]
    t_end = min(tr.t[-1] for tr in traces)
    grid = np.arange(0.0, t_end, 0.01)
    gam = _on_grid(traces, grid, "gamma")
    gdot = _on_grid(traces, grid, "gamma_dot")
    spread = gam.max(axis=0) - gam.min(axis=0)
    # before anyone has arrived (the grid interpolates between ticks: across a vehicle's arrival tick
    # gamma' would blend the pace and 0)
    running = grid <= min(_last_running_tick(tr, t_f) for tr in traces)

    def after(x: np.ndarray, t0: float, mask: np.ndarray | None = None) -> float | None:
        sel = grid >= t0
        if mask is not None:
            sel &= mask
        return float(np.max(x[..., sel])) if np.any(sel) else None

    pos = np.array([[np.interp(grid, tr.t, np.array(tr.position)[:, k]) for k in range(3)] for tr in traces])
    min_sep = np.inf
    for a in range(len(traces)):
        for b in range(a + 1, len(traces)):
            min_sep = min(min_sep, float(np.min(np.linalg.norm(pos[a] - pos[b], axis=0))))
    epf_grid = np.array([np.interp(grid, tr.t, np.linalg.norm(np.array(tr.e_pf), axis=1)) for tr in traces])
    arrived = [a for a in arrivals if a is not None]
    ahead = [_gamma_ahead(tr, t_f - 1.0) for tr in traces]
    own = [a - t_f + g for a, g in zip(arrivals, ahead, strict=True) if a is not None and g is not None]
    acc = [np.array(tr.acc_cmd).reshape(-1, 3) for tr in traces]
    return SummaryFigures(
        t_f=t_f,
        arrival_s=arrivals,
        arrival_spread_s=(max(arrived) - min(arrived)) if len(arrived) == len(arrivals) else None,
        mean_arrival_minus_tf_s=(float(np.mean(arrived)) - t_f) if arrived else None,
        gamma_ahead_before_tf_s=ahead,
        arrival_spread_airframe_s=(max(own) - min(own)) if len(own) == len(traces) else None,
        events=[len(tr.sample_times) for tr in traces],
        transmissions=int(sum(tr.transmissions for tr in traces)),
        deliveries=int(gate_counts.get("delivered", 0)),
        max_gamma_spread_after_5s=after(spread, 5.0, running),
        max_gamma_spread_after_10s=after(spread, 10.0, running),
        max_gamma_dot_error_after_5s=after(np.abs(gdot - gamma_dot_d), 5.0, running),
        max_path_error_m_after_5s=after(epf_grid, 5.0, running),
        min_separation_m=min_sep,
        max_commanded_accel_h_ms2=float(max(np.max(np.hypot(a[:, 0], a[:, 1]), initial=0.0) for a in acc)),
        max_commanded_accel_v_ms2=float(max(np.max(np.abs(a[:, 2]), initial=0.0) for a in acc)),
        clipped_setpoints=[tr.clipped_setpoints for tr in traces],
        vehicle_clock_ratio_min=[tr.vehicle_clock_ratio_min for tr in traces],
        min_separation_before_start_m=closest_approach_before_start(traces),
        dropped_packets=int(
            sum(gate_counts.get(k, 0) for k in ("dropped_inactive_edge", "dropped_loss", "dropped_late"))
        ),
        rejected_packets=int(gate_counts.get("rejected", 0) + sum(tr.rejected for tr in traces)),
    )
