"""``etc-fleet sweep``: the grid, the override of scenario fields, the refusal of a bad ``--set``, rows that
depend on the point and seed only, resume, the CSV and JSON files, a pool of two workers, and the plot."""

from __future__ import annotations

import csv
import json
import math
import sys

import pytest
import tomli_w

from etc_agent.fleet import sweep as sw
from etc_agent.fleet.cli import main
from etc_agent.fleet.fault_sim import Partition, Push, parse_fault
from etc_agent.fleet.sweep_plot import default_by, figure_value, series
from network.scenario import parse_scenario
from tests.etc_agent import conftest

C1 = "coordination.threshold.c1"
FAST = sw.Settings(vehicles="prescribed", margin_s=0.2)


def line_doc(t_f: float = 3.0) -> dict:
    """The coordination tests' line scenario (:func:`tests.etc_agent.conftest.line_doc`), short."""
    return conftest.line_doc(t_f)


@pytest.fixture
def scenario_file(tmp_path):
    p = tmp_path / "lines.toml"
    p.write_text(tomli_w.dumps(line_doc()), encoding="utf-8")
    return p


# -- the grid --------------------------------------------------------------------------------------------
def test_values_are_comma_lists_of_toml_values_or_ranges():
    assert sw.parse_values("0.005,0.01,0.03") == (0.005, 0.01, 0.03)
    assert sw.parse_values("0.005:0.03:6") == (0.005, 0.01, 0.015, 0.02, 0.025, 0.03)
    assert sw.parse_values("1:5:5") == (1, 2, 3, 4, 5)
    assert all(isinstance(v, int) for v in sw.parse_values("1:5:5"))
    assert sw.parse_values("0.01:1:3:log") == (0.01, 0.1, 1.0)
    assert sw.parse_values("[0,2,0],[0,4.5,0]") == ([0, 2, 0], [0, 4.5, 0])
    assert sw.parse_values('true,"a,b",periodic') == (True, "a,b", "periodic")
    assert sw.parse_values("0.2:0.2:1") == (0.2,)
    for bad in ("", "1:2:x", "0:1:3:log", "[1,"):
        with pytest.raises(sw.SweepError):
            sw.parse_values(bad)


def test_set_names_a_field_and_its_values():
    assert sw.parse_set("coordination.threshold.c1=0.01,0.03") == sw.Axis(C1, (0.01, 0.03))
    assert sw.parse_set("vehicles[2].initial_offset=[0,1,0]").field == "vehicles[2].initial_offset"
    for bad in ("c1", "=0.1", "a..b=1", "x=", "x=1:2:0"):
        with pytest.raises(sw.SweepError, match="--set"):
            sw.parse_set(bad)


def test_seeds_are_one_to_n_or_a_list():
    assert sw.parse_seeds(None) == (None,)
    assert sw.parse_seeds("3") == (1, 2, 3)
    assert sw.parse_seeds("4,9") == (4, 9)
    for bad in ("0", "x", "1,1", "-1,2"):
        with pytest.raises(sw.SweepError, match="--seeds"):
            sw.parse_seeds(bad)


def test_the_grid_is_the_product_first_axis_slowest_seed_fastest():
    axes = [sw.Axis(C1, (0.01, 0.03)), sw.Axis("network.loss", (0.0, 0.1, 0.2))]
    pts = sw.expand_grid(axes, ["etc", "periodic:50"], [1, 2])
    assert len(pts) == 2 * 3 * 2 * 2
    assert pts[0] == sw.Point(((C1, 0.01), ("network.loss", 0.0)), "etc", 1)
    assert pts[1] == sw.Point(((C1, 0.01), ("network.loss", 0.0)), "etc", 2)
    assert pts[2].comm == "periodic:50"
    assert pts[4].params == ((C1, 0.01), ("network.loss", 0.1))
    assert pts[-1] == sw.Point(((C1, 0.03), ("network.loss", 0.2)), "periodic:50", 2)
    assert len({p.key() for p in pts}) == len(pts)
    assert sw.expand_grid([]) == [sw.Point(())]
    with pytest.raises(sw.SweepError, match="more than once"):
        sw.expand_grid([sw.Axis(C1, (0.1,)), sw.Axis(C1, (0.2,))])
    with pytest.raises(sw.SweepError, match="--seeds"):
        sw.expand_grid([sw.Axis("network.seed", (1, 2))], seeds=[1, 2])


def test_faults_are_an_axis_between_the_comm_and_the_seed():
    pts = sw.expand_grid([sw.Axis(C1, (0.01,))], ["etc"], [1, 2], faults=["none", "partition:3:1:2"])
    assert [(p.fault, p.seed) for p in pts] == [
        ("none", 1),
        ("none", 2),
        ("partition:3:1:2", 1),
        ("partition:3:1:2", 2),
    ]
    assert len({p.key() for p in pts}) == 4
    old_row = {"seed": 1, "comm": "etc", C1: 0.01}  # a row of a sweep from before faults
    assert sw.point_of_row(old_row, [C1]) == pts[0]


def test_a_fault_spec_reads_partitions_and_pushes_joined_by_plus():
    assert parse_fault("none") == ()
    assert parse_fault("partition:3:5:8") == (Partition(3, 5.0, 8.0),)
    assert parse_fault("partition:3:5:8+push:2:1.5:4:0,-2,0.5") == (
        Partition(3, 5.0, 8.0),
        Push(2, 1.5, 4.0, (0.0, -2.0, 0.5)),
    )
    for bad, named in (
        ("cut:3:5:8", "cannot read 'cut:3:5:8'"),
        ("partition:3:8:5", "0 <= T0 < T1"),
        ("push:3:5:8:0,1", "cannot read"),
        ("partition:3:5:8+", "cannot read ''"),
    ):
        with pytest.raises(ValueError, match=named):
            parse_fault(bad)


@pytest.mark.parametrize(
    ("extra", "named"),
    [
        (["--fault", "partition:9:1:2"], "--fault partition of vehicle 9: the fleet is [1, 2, 3, 4, 5]"),
        (
            ["--fault", "push:3:1:2:0,1,0", "--vehicles", "sitl"],
            "--fault push: only with --vehicles prescribed",
        ),
        (["--fault", "bogus"], "--fault 'bogus': cannot read"),
    ],
)
def test_a_bad_fault_exits_2_naming_it_and_writes_nothing(scenario_file, tmp_path, capsys, extra, named):
    out = tmp_path / "out"
    assert main(["sweep", str(scenario_file), *extra, "--out", str(out), "--quiet", "--jobs", "1"]) == 2
    assert named in capsys.readouterr().err
    assert not out.exists()


def test_a_push_spreads_gamma_in_its_window_and_a_cut_leaves_the_others_estimates_off():
    doc = line_doc(4.0)
    for v in doc["vehicles"]:
        v["initial_offset"] = [0.0, 0.0, 0.0]  # only the fault moves gamma apart
    push = "push:3:1:3:0,-2,0"
    none, pushed, cut = (
        sw.fly_point(doc, sw.Point((), fault=f), FAST) for f in ("none", push, f"partition:3:1:3+{push}")
    )
    assert (none["fault"], pushed["fault"]) == ("none", push)
    by_s = "gamma_spread_peak_by_s"
    assert [none[f"{by_s}.{k}"] for k in range(5)] == [0.0] * 5 and none["deliveries"] == 0
    assert pushed[f"{by_s}.0"] == 0.0 and pushed[f"{by_s}.2"] > 0.2  # from t = 1 s on, 2 m behind
    assert none["gate.dropped_loss"] == 0 and none["estimate_mismatch_max_after_2s"] == 0.0
    # cut off, vehicle 3's samples reach nobody: its neighbours' estimates of it drift, fewer deliveries
    assert cut["deliveries"] < pushed["deliveries"]
    assert cut["estimate_mismatch_max_after_2s"] > 5 * pushed["estimate_mismatch_max_after_2s"]
    assert cut[f"{by_s}.2"] > pushed[f"{by_s}.2"]


# -- the override ----------------------------------------------------------------------------------------
def test_a_point_overrides_nested_fields_and_the_seeds_of_a_copy():
    doc = line_doc()
    p = sw.Point(((C1, 0.07), ("vehicles[2].initial_offset", [1.0, 2.0, 3.0]), ("network.loss", 0.1)), seed=5)
    out = sw.apply_point(doc, p)
    assert doc == line_doc()  # the base document is not changed
    assert out["coordination"]["threshold"]["c1"] == 0.07  # tables created on the way
    assert out["vehicles"][2]["initial_offset"] == [1.0, 2.0, 3.0]
    assert out["network"] == {"loss": 0.1, "seed": 5}
    assert out["wind"] == {"turbulence_seed": 5}
    sc = parse_scenario(out)
    assert sc.coordination.threshold.c1 == 0.07 and sc.network.seed == 5 and sc.wind.turbulence_seed == 5
    assert list(sc.vehicle(3).initial_offset) == [1.0, 2.0, 3.0]
    assert sw.apply_point(doc, sw.Point(())) == doc  # no seed: the scenario's own


def test_a_path_through_a_value_or_past_a_list_is_refused():
    with pytest.raises(sw.SweepError, match="mission.t_f is not a table"):
        sw.set_field(line_doc(), "mission.t_f.x", 1)
    with pytest.raises(sw.SweepError, match=r"no item \[9\]"):
        sw.set_field(line_doc(), "vehicles[9].id", 1)


@pytest.mark.parametrize(
    ("set_arg", "named"),
    [
        ("coordination.threshold.c9=0.1", "coordination.threshold.c9: unknown field"),
        ("coordination.threshold.c1=0.01,-1", "coordination.threshold.c1 = -1: a threshold > 0"),
        ("coordination.threshold.c1=x", "coordination.threshold.c1 = 'x'"),
        ("bogus.field=1", "bogus: unknown field"),
        ("mission.t_f.x=1", "mission.t_f is not a table"),
        ("coordination.threshold.c1=1:2:x", "not a TOML value"),
    ],
)
def test_a_bad_set_exits_2_naming_it_and_writes_nothing(scenario_file, tmp_path, capsys, set_arg, named):
    out = tmp_path / "out"
    rc = main(["sweep", str(scenario_file), "--set", set_arg, "--out", str(out), "--quiet", "--jobs", "1"])
    err = capsys.readouterr().err
    assert rc == 2
    assert named in err and "--set" in err
    assert not out.exists()


def test_a_bad_comm_and_a_bad_seeds_exit_2(scenario_file, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["sweep", str(scenario_file), "--comm", "periodic:0", "--out", str(out)]) == 2
    assert main(["sweep", str(scenario_file), "--seeds", "x", "--out", str(out)]) == 2
    assert "periodic:0" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize(
    ("extra", "named"),
    [
        (["--scheduler", "127.0.0.1:8786"], "expected a Dask scheduler address tcp://HOST:PORT"),
        (["--scheduler", "tcp://127.0.0.1"], "expected a Dask scheduler address tcp://HOST:PORT"),
        (["--scheduler", "tcp://127.0.0.1:8786", "--jobs", "2"], "--jobs with --scheduler"),
    ],
)
def test_a_bad_scheduler_exits_2_and_writes_nothing(scenario_file, tmp_path, capsys, extra, named):
    out = tmp_path / "out"
    assert main(["sweep", str(scenario_file), *extra, "--out", str(out), "--quiet"]) == 2
    assert named in capsys.readouterr().err
    assert not out.exists()


def test_without_dask_a_scheduler_says_what_to_install(scenario_file, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if it were not installed
    out = tmp_path / "out"
    assert main(["sweep", str(scenario_file), "--scheduler", "tcp://127.0.0.1:8786", "--out", str(out)]) == 2
    assert "pip install -e '.[dask]'" in capsys.readouterr().err
    assert not out.exists()


# -- rows ------------------------------------------------------------------------------------------------
def test_flatten_names_nested_and_per_vehicle_figures():
    import numpy as np

    flat = sw.flatten(
        {"a": 1, "events": [3, 4], "gate": {"x": np.int64(2), "y": [None]}, "f": np.float64(0.5)}
    )
    assert flat == {"a": 1, "events.1": 3, "events.2": 4, "gate.x": 2, "gate.y.1": None, "f": 0.5}
    assert type(flat["gate.x"]) is int and type(flat["f"]) is float
    assert sw.per_vehicle(flat, "events") == [3, 4]


def test_a_point_gives_the_same_row_every_time_and_the_seed_matters():
    doc = line_doc()
    doc["network"] = {"loss": 0.3}
    p1 = sw.Point(((C1, 0.01),), "etc", 1)
    a, b = sw.fly_point(doc, p1, FAST), sw.fly_point(doc, p1, FAST)
    assert a == b
    assert json.dumps(a) == json.dumps(b)
    assert list(a)[:6] == ["seed", "comm", "fault", C1, "vehicles", "t_f"]
    assert a["seed"] == 1 and a[C1] == 0.01 and a["vehicles"] == "prescribed"
    assert len(sw.per_vehicle(a, "events")) == 5 and "mode" not in a
    c = sw.fly_point(doc, sw.Point(((C1, 0.01),), "etc", 2), FAST)
    assert c["dropped_packets"] != a["dropped_packets"] or c["deliveries"] != a["deliveries"]


# -- resume ----------------------------------------------------------------------------------------------
def test_pending_and_merge_keep_grid_order_and_skip_done_points():
    fields = [C1]
    pts = sw.expand_grid([sw.Axis(C1, (0.01, 0.02, 0.03))], seeds=[1, 2])
    row = lambda p, v: {"seed": p.seed, "comm": p.comm, C1: p.params[0][1], "v": v}  # noqa: E731
    done = [row(pts[3], 1), row(pts[0], 1)]
    assert sw.pending(pts, done, fields) == [pts[1], pts[2], pts[4], pts[5]]
    old = {"seed": 1, "comm": "etc", C1: 0.5, "v": 0}  # a point of an earlier, wider sweep
    merged = sw.merge_rows([old, *done, row(pts[0], 2)], pts, fields)
    assert [(r["seed"], r[C1], r["v"]) for r in merged] == [(1, 0.01, 2), (2, 0.02, 1), (1, 0.5, 0)]
    assert sw.pending(pts, [row(p, 0) for p in pts], fields) == []


def test_resume_flies_only_the_new_points_and_refuses_another_sweep(scenario_file, tmp_path):
    out = tmp_path / "out"
    flown: list[sw.Point] = []

    def go(values, settings=FAST, resume=True):
        return sw.run_sweep(
            scenario_file,
            [sw.Axis(C1, values)],
            ["etc"],
            (None,),
            settings,
            out,
            resume=resume,
            progress=False,
            on_outcome=lambda o: flown.append(o.point),
        )

    first = go((0.01, 0.03), resume=False)
    assert (first.flown, first.skipped, len(first.rows)) == (2, 0, 2)
    rows_before = json.loads((out / "sweep.json").read_text())["rows"]
    flown.clear()
    again = go((0.01, 0.02, 0.03))
    assert (again.flown, again.skipped) == (1, 2)
    assert [p.params for p in flown] == [((C1, 0.02),)]
    rows = json.loads((out / "sweep.json").read_text())["rows"]
    assert [r[C1] for r in rows] == [0.01, 0.02, 0.03]
    assert rows[0] == rows_before[0] and rows[2] == rows_before[1]
    with pytest.raises(sw.SweepError, match="already holds a sweep"):
        go((0.01,), resume=False)
    with pytest.raises(sw.SweepError, match="settings"):
        go((0.01,), settings=sw.Settings(vehicles="prescribed", margin_s=0.5))
    with pytest.raises(sw.SweepError, match="--set fields"):
        sw.run_sweep(scenario_file, [], ["etc"], (None,), FAST, out, resume=True, progress=False)
    assert json.loads((out / "sweep.json").read_text())["rows"] == rows  # refused: nothing changed


def test_a_failing_point_is_reported_not_written_and_flown_on_resume(scenario_file, tmp_path, monkeypatch):
    real = sw.fly_point

    def flaky(doc, point, settings, path="<sweep>"):
        if dict(point.params)[C1] == 0.02:
            raise RuntimeError("boom")
        return real(doc, point, settings, path)

    out, axes = tmp_path / "out", [sw.Axis(C1, (0.01, 0.02))]
    monkeypatch.setattr(sw, "fly_point", flaky)
    first = sw.run_sweep(scenario_file, axes, ["etc"], (None,), FAST, out, progress=False)
    assert first.flown == 1 and len(first.failed) == 1 and "RuntimeError: boom" in first.failed[0].error
    assert [r[C1] for r in json.loads((out / "sweep.json").read_text())["rows"]] == [0.01]
    monkeypatch.undo()
    again = sw.run_sweep(scenario_file, axes, ["etc"], (None,), FAST, out, resume=True, progress=False)
    assert (again.flown, again.skipped, again.failed) == (1, 1, [])
    assert [r[C1] for r in again.rows] == [0.01, 0.02]


def test_the_csv_and_json_hold_every_figure_and_the_point(scenario_file, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["sweep", str(scenario_file), "--set", f"{C1}=0.01,0.03", "--seeds", "2", "--comm", "etc"]
    argv += ["--comm", "periodic:20", "--vehicles", "prescribed", "--margin", "0.2", "--jobs", "1"]
    assert main([*argv, "--out", str(out), "--quiet"]) == 0
    assert "8 points flown" in capsys.readouterr().out
    data = json.loads((out / "sweep.json").read_text())
    assert data["fields"] == [C1] and data["settings"]["vehicles"] == "prescribed"
    assert (out / "scenario.toml").read_text() == scenario_file.read_text()
    rows = data["rows"]
    assert [(r[C1], r["comm"], r["seed"]) for r in rows[:3]] == [
        (0.01, "etc", 1),
        (0.01, "etc", 2),
        (0.01, "periodic:20", 1),
    ]
    with (out / "sweep.csv").open(newline="") as f:
        table = list(csv.DictReader(f))
    assert len(table) == len(rows) == 8
    assert list(table[0]) == sw.columns(rows)
    for k in ("seed", "comm", C1, "vehicles", "deliveries", "arrival_spread_s", "events.1", "events.5"):
        assert k in table[0]
    for r, t in zip(rows, table, strict=True):
        for k, v in r.items():
            if v is None:
                assert t[k] == ""
            elif isinstance(v, float):
                assert float(t[k]) == v or (math.isinf(v) and math.isinf(float(t[k])))
            else:
                assert t[k] == str(v)
    periodic = [r for r in rows if r["comm"] == "periodic:20"]
    assert all(r["deliveries"] > max(x["deliveries"] for x in rows if x["comm"] == "etc") for r in periodic)
    assert main([*argv, "--out", str(out), "--quiet", "--resume"]) == 0
    assert "0 points flown, 8 already done" in capsys.readouterr().out


def test_two_workers_give_the_rows_of_one(scenario_file, tmp_path):
    axes, seeds = [sw.Axis(C1, (0.01, 0.03))], (1, 2)
    one = sw.run_sweep(scenario_file, axes, ["etc"], seeds, FAST, tmp_path / "one", jobs=1, progress=False)
    two = sw.run_sweep(scenario_file, axes, ["etc"], seeds, FAST, tmp_path / "two", jobs=2, progress=False)
    assert two.flown == 4 and not two.failed
    assert two.rows == one.rows
    assert (tmp_path / "two" / "sweep.csv").read_text() == (tmp_path / "one" / "sweep.csv").read_text()


# -- the plot --------------------------------------------------------------------------------------------
def test_series_are_the_mean_and_spread_over_seeds():
    rows = [
        {"seed": s, "comm": c, C1: x, "d": x * 100 + s, "events.1": 1, "events.2": s}
        for x in (0.03, 0.01)
        for c in ("etc", "periodic:20")
        for s in (1, 2, 3)
    ]
    rows.append({"seed": 4, "comm": "etc", C1: 0.01, "d": None, "events.1": 1, "events.2": None})
    assert default_by(rows, [C1], C1) == ["comm"]
    got = series(rows, C1, "d", ["comm"])
    assert list(got) == ["comm=etc", "comm=periodic:20"]
    s = got["comm=etc"]
    assert [st.x for st in s] == [0.01, 0.03]
    assert (s[0].mean, s[0].lo, s[0].hi, len(s[0].values)) == (3.0, 2.0, 4.0, 3)
    assert figure_value(rows[0], "sum(events)") == 2.0 and figure_value(rows[-1], "sum(events)") is None
    assert figure_value(rows[2], "max(events)") == 3.0 and figure_value(rows[0], "nope") is None


def test_sweep_plot_draws_a_png_and_refuses_an_unknown_figure(scenario_file, tmp_path, capsys):
    out = tmp_path / "out"
    sw.run_sweep(scenario_file, [sw.Axis(C1, (0.01, 0.03))], ["etc"], (1, 2), FAST, out, progress=False)
    png = tmp_path / "p.png"
    argv = ["sweep-plot", str(out), "--x", C1, "--y", "deliveries", "--y", "sum(events)", "--png", str(png)]
    assert main(argv) == 0
    assert png.stat().st_size > 1000
    assert main(["sweep-plot", str(out), "--x", C1, "--y", "arrival_spread_s"]) == 0
    assert (out / f"sweep_arrival_spread_s_vs_{C1}.png").exists()
    capsys.readouterr()
    assert main(["sweep-plot", str(out), "--x", C1, "--y", "events"]) == 2
    assert "sum(events)" in capsys.readouterr().err
    assert main(["sweep-plot", str(out), "--x", C1, "--y", "nope"]) == 2
    assert main(["sweep-plot", str(out), "--x", "network.loss", "--y", "deliveries"]) == 2
    assert main(["sweep-plot", str(tmp_path / "none"), "--x", C1, "--y", "deliveries"]) == 2
