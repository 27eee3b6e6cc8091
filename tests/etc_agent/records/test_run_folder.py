"""The launcher's analysis of a run folder (etc_agent.fleet.supervisor) on the records' readers: a killed
agent's cut line or garbage in the logs costs those lines, never the summary."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from etc_agent.fleet.cli import main as fleet_main
from etc_agent.fleet.inprocess import FleetRun
from etc_agent.fleet.supervisor import gate_counters, last_tick, new_run_folder, summarize_run
from tests.paths import PAPER


def test_summarize_run_matches_the_in_process_summary(flown: tuple[Path, FleetRun], tmp_path: Path) -> None:
    out, run = flown
    d = tmp_path / "run"
    shutil.copytree(out, d)
    summary = summarize_run(d, run.scenario, {"mode": "inprocess"})
    assert summary["events"] == run.summary["events"]
    assert summary["deliveries"] == run.summary["deliveries"]
    assert summary["arrival_spread_s"] == run.summary["arrival_spread_s"]
    # the counters only the agents' end records carry (an in-process folder once read them as 0)
    assert summary["clipped_setpoints"] == run.summary["clipped_setpoints"]
    assert summary["transmissions"] == run.summary["transmissions"]
    assert json.loads((d / "summary.json").read_text())["mode"] == "inprocess"


def test_bad_lines_do_not_break_the_summary(flown, tmp_path: Path) -> None:
    out, run = flown
    d = tmp_path / "run"
    shutil.copytree(out, d)
    with (d / "agent_2.jsonl").open("ab") as f:
        f.write(b'\x00\x00[1]\n{"k":"tick","t":"x"}\n{"k":"tick","t":2.99,"g":2.9')
    with (d / "gate" / "gate_events.jsonl").open("ab") as f:
        f.write(b'{"outcome": 3}\ngarbage\n{"t": 9.0, "outcome": "deliv')
    (d / "gate" / "status_life1.json").write_text("{ not json")
    summary = summarize_run(d, run.scenario, {})
    assert summary["events"] == run.summary["events"] and summary["deliveries"] == run.summary["deliveries"]
    assert gate_counters(d) == dict(run.gate.counters)


def test_the_gate_counters_are_raised_to_the_event_logs(flown, tmp_path: Path) -> None:
    """A killed gate's status lags its flushed events: each outcome is at least its logged count."""
    out, run = flown
    d = tmp_path / "run"
    shutil.copytree(out, d)
    (d / "gate" / "status.json").write_text(json.dumps({"counters": {"delivered": 1, "received": 5}}))
    counts = gate_counters(d)
    assert counts["delivered"] == run.gate.counters["delivered"] and counts["received"] == 5


def test_last_tick_gives_the_latest_tick_as_written(flown) -> None:
    out, run = flown
    last = last_tick(out / "agent_1.jsonl")
    line = (out / "agent_1.jsonl").read_text().splitlines()
    assert last == json.loads([x for x in line if '"k":"tick"' in x][-1])


def test_a_folder_that_holds_a_run_is_refused_for_a_new_one(flown, tmp_path: Path, capsys) -> None:
    """The agents append to their logs, so a second run into the same folder would be summed with the
    first: the launcher refuses it, and the command line says why with exit 2."""
    out, _ = flown
    with pytest.raises(ValueError, match="already holds a run"):
        new_run_folder(out)
    assert new_run_folder(tmp_path / "fresh").is_dir()
    with pytest.raises(SystemExit) as exc:
        fleet_main(["run", str(PAPER), "--inprocess", "--out", str(out)])
    assert exc.value.code == 2 and "already holds a run" in capsys.readouterr().err
