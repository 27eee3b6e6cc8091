"""etc_agent.records.summary: the figures are the SummaryFigures record, written as before and read back."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from etc_agent.fleet.inprocess import FleetRun
from etc_agent.records.jsonl import describe, from_json, to_json
from etc_agent.records.summary import RunInfo, SummaryFigures, Trace, read_summary, summary_figures


def test_summarize_writes_the_declared_keys_in_order(flown: tuple[Path, FleetRun]) -> None:
    _, run = flown
    keys = [d.key for d in describe(SummaryFigures)]
    assert list(run.summary)[: len(keys)] == keys  # then the in-process run's mode and comm
    figures = from_json(SummaryFigures, run.summary)
    assert to_json(figures) == {k: run.summary[k] for k in keys}


def test_read_summary_of_a_run_folder(flown, tmp_path: Path) -> None:
    _, run = flown
    p = tmp_path / "summary.json"
    p.write_text(json.dumps({**run.summary, "speedup": None, "failures": [], "mission_wall_s": 1.5}))
    s = read_summary(p)
    assert s is not None and s.figures is not None and s.t_f == run.scenario.t_f
    assert s.figures.events == run.summary["events"]
    assert s.info == RunInfo(mode="inprocess", comm="etc", mission_wall_s=1.5)


def test_a_summary_without_figures_or_with_odd_values(tmp_path: Path) -> None:
    p = tmp_path / "summary.json"
    p.write_text(json.dumps({"t_f": 21.1, "mode": "processes", "failures": ["agent 3 logged no mission"]}))
    s = read_summary(p)
    assert s is not None and s.figures is None and s.info.failures == ["agent 3 logged no mission"]
    p.write_text(json.dumps({"t_f": "late", "mode": 3}))
    s = read_summary(p)
    assert s is not None and s.t_f is None and s.info == RunInfo()
    for bad in ("", "[1]", "{"):
        p.write_text(bad)
        assert read_summary(p) is None
    assert read_summary(tmp_path / "missing.json") is None


def test_one_vehicle_has_an_infinite_separation(flown, tmp_path: Path) -> None:
    _, run = flown
    p = tmp_path / "summary.json"
    p.write_text(json.dumps({**run.summary, "min_separation_m": math.inf}))  # written as Infinity
    s = read_summary(p)
    assert s is not None and s.figures is not None and s.figures.min_separation_m == math.inf


def test_every_key_is_documented() -> None:
    for cls in (SummaryFigures, RunInfo):
        assert all(d.doc for d in describe(cls))


def test_the_arrival_spread_splits_into_the_gammas_and_the_airframes_shares() -> None:
    """Vehicle i's gamma runs ``ahead[i]`` s ahead of the clock and its airframe crosses the arrival
    plane ``late[i]`` s after t_f: the coordination's share is the spread of ``ahead``, the airframes'
    that of ``late + ahead`` (what each adds to arriving when its gamma reaches t_f)."""
    t_f, ahead, late = 10.0, (0.05, 0.0, 0.02), (-0.04, 0.03, 0.0)
    traces = []
    for vid, (g, d) in enumerate(zip(ahead, late, strict=True), start=1):
        tr = Trace(vid)
        for k in range(600):
            t = 0.02 * k
            tr.add(t, t + g, 1.0, (10.0 * vid, 7.0 * (t - d), 10.0), (0.0, 0.0, 0.0))
        traces.append(tr)
    ends = {tr.vid: np.array([10.0 * tr.vid, 7.0 * t_f, 10.0]) for tr in traces}
    normals = {tr.vid: np.array([0.0, 1.0, 0.0]) for tr in traces}
    f = summary_figures(traces, t_f, ends, normals, {})
    assert f.arrival_spread_s == pytest.approx(0.07, abs=1e-6)
    assert f.gamma_ahead_before_tf_s == pytest.approx(list(ahead), abs=1e-9)
    assert f.arrival_spread_airframe_s == pytest.approx(0.02, abs=1e-6)  # late + ahead: 0.01, 0.03, 0.02
