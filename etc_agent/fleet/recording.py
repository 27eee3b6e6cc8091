"""The run's recording in Rerun's format: the rows of :mod:`etc_agent.records.recording` logged through
the Rerun SDK, from a run folder's logs, whole (``recording.rrd``, :func:`write_recording`) or as they
grow (:class:`FolderFeed`, which the live view polls).

* :func:`write_recording` is the one way every mode gets its ``recording.rrd``: after the run, from the
  folder's complete logs, so the file is the same with or without ``--view``.
* :class:`FolderFeed` reads what the agents and the gate appended since the last poll (whole lines only:
  a line still being written waits for the next poll), plus the announced epoch (``epoch``) and the
  speedup (``run.json``) for the records before the start.  Bad lines and records are skipped and counted.
  Frames wait for every agent log that grew in the last ``STALE_WALL_S`` wall s (one that stopped, a
  crashed agent's, no longer holds the others back).
* :func:`blueprint`: the layout: the 3-D view of ``world`` beside the time plots, on the ``mission``
  timeline (following the newest data live, paused on a replay).

The entities, units and frames are listed in docs/reference/recording.md.
"""

from __future__ import annotations

import json
import time
import uuid
from collections import Counter
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from etc_agent.records.agent_log import TickRecord, record_from_json
from etc_agent.records.gate_log import MISSION_PREFIX, gate_event_from_json
from etc_agent.records.jsonl import BadRecord, parse_line
from etc_agent.records.recording import (
    PLOTS,
    Arrows,
    Clear,
    Item,
    Points,
    RecordingBuilder,
    Row,
    Scalar,
    Series,
    Strips,
    Text,
)
from network.scenario import Scenario, load_scenario

APP_ID = "etc_fleet"
TIMELINE = "mission"  # a duration timeline: mission seconds
RECORDING_FILE = "recording.rrd"
BATCH_S = 1.0  # wall s the SDK gathers rows before it sends them as one chunk per entity
STALE_WALL_S = 3.0  # wall s without a new tick after which a log is not waited for


def archetype(item: Item):
    """The Rerun archetype that draws one item."""
    if isinstance(item, Points):
        return rr.Points3D(item.positions, colors=item.colors, radii=item.radii, labels=item.labels)
    if isinstance(item, Strips):
        return rr.LineStrips3D(item.strips, colors=item.colors, radii=item.radius)
    if isinstance(item, Arrows):
        return rr.Arrows3D(
            origins=item.origins, vectors=item.vectors, colors=item.colors, labels=item.labels, radii=0.12
        )
    if isinstance(item, Scalar):
        return rr.Scalars(item.value)
    if isinstance(item, Series):
        if item.points:
            return rr.SeriesPoints(colors=item.color, names=item.name, markers="circle", marker_sizes=3.0)
        return rr.SeriesLines(colors=item.color, names=item.name, widths=2.0)
    if isinstance(item, Text):
        return rr.TextLog(item.text, level=rr.TextLogLevel.INFO)
    if isinstance(item, Clear):
        return rr.Clear(recursive=False)
    raise TypeError(f"no archetype for {item!r}")


def log_rows(rec: rr.RecordingStream, rows: list[Row]) -> None:
    for r in rows:
        if r.t is None:
            rec.log(r.entity, archetype(r.item), static=True)
        else:
            rec.set_time(TIMELINE, duration=r.t)
            rec.log(r.entity, archetype(r.item))


def blueprint(live: bool) -> rrb.Blueprint:
    plots = [rrb.TimeSeriesView(origin=f"plots/{p}", name=title) for p, title in PLOTS.items()]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="world", name="fleet (ENU, m)"),
                rrb.TextLogView(origin="log", name="events"),
                row_shares=[4, 1],
            ),
            rrb.Vertical(*plots),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=TIMELINE, play_state="following" if live else "paused", state="collapsed"),
        collapse_panels=True,
    )


def new_stream(run: Path) -> rr.RecordingStream:
    """A recording stream of a run (the run folder's name is its recording id), sending its rows in
    chunks of up to ``BATCH_S`` wall s: few large chunks are what a viewer takes in fastest."""
    batches = rr.ChunkBatcherConfig(flush_tick=BATCH_S, flush_num_bytes=8 << 20, flush_num_rows=1 << 20)
    return rr.RecordingStream(APP_ID, recording_id=Path(run).resolve().name, batcher_config=batches)


def log_frame(rec: rr.RecordingStream) -> None:
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)  # ENU: x east, y north, z up


class FolderFeed:
    """Follows a run folder's logs into a :class:`RecordingBuilder` (module docstring)."""

    def __init__(self, run: Path, sc: Scenario) -> None:
        self.run = Path(run)
        self.sc = sc
        self.builder = RecordingBuilder(sc)
        self._offsets: Counter = Counter()
        self._grew = dict.fromkeys(sc.ids, time.monotonic())  # when each agent log last had a new tick
        self._clock_known = False
        self.skipped: Counter = Counter()  # bad_lines, bad_records

    def _new_lines(self, path: Path) -> list[bytes]:
        """The whole lines appended to ``path`` since the last call."""
        try:
            with path.open("rb") as f:
                f.seek(self._offsets[path])
                data = f.read()
        except OSError:
            return []
        end = data.rfind(b"\n") + 1
        self._offsets[path] += end
        return data[:end].splitlines()

    def _objects(self, path: Path) -> list[dict]:
        out = []
        for line in self._new_lines(path):
            obj, bad = parse_line(line)
            self.skipped["bad_lines"] += bad
            if obj is not None:
                out.append(obj)
        return out

    def poll(self) -> None:
        """Take in what was appended since the last poll."""
        for vid in self.sc.ids:
            recs = []
            for obj in self._objects(self.run / f"agent_{vid}.jsonl"):
                try:
                    recs.append(record_from_json(obj))
                except BadRecord:
                    self.skipped["bad_records"] += 1
            if any(isinstance(r, TickRecord) for r in recs):
                self._grew[vid] = time.monotonic()
            self.builder.add_agent(vid, recs)
        events = []
        for obj in self._objects(self.run / "gate" / "gate_events.jsonl"):
            outcome = obj.get("outcome")
            if isinstance(outcome, str) and outcome.startswith(MISSION_PREFIX):
                continue
            try:
                events.append(gate_event_from_json(obj))
            except BadRecord:
                self.skipped["bad_records"] += 1
        self.builder.add_gate(events)
        if not self._clock_known:
            self._read_clock()

    def _read_clock(self) -> None:
        try:
            epoch = float((self.run / "epoch").read_text())
            speedup = float(json.loads((self.run / "run.json").read_text())["speedup"])
        except (OSError, ValueError, KeyError, TypeError):
            return
        self.builder.set_clock(epoch, speedup)
        self._clock_known = True

    def rows(self, final: bool = False) -> list[Row]:
        self.poll()
        now = time.monotonic()
        growing = [vid for vid, t in self._grew.items() if now - t <= STALE_WALL_S]
        return self.builder.rows(final, growing or None)


def write_recording(run: Path) -> Path:
    """``recording.rrd`` of a finished run, from its logs (ValueError/OSError: not a readable run folder)."""
    run = Path(run)
    sc = load_scenario(run / "scenario.toml")
    path = run / RECORDING_FILE
    rec = new_stream(run)
    rec.save(path, default_blueprint=blueprint(live=False))
    try:
        log_frame(rec)
        log_rows(rec, FolderFeed(run, sc).rows(final=True))
        rec.flush()
    finally:
        rec.disconnect()
    return path


def analytics_off_config(folder: Path) -> dict[str, str]:
    """Environment for a ``rerun`` process whose usage reports are off: its config folder (created in
    ``folder``) holds ``analytics_enabled: false``, so it sends nothing and looks up no host."""
    cfg = Path(folder) / "rerun"
    cfg.mkdir(parents=True, exist_ok=True)
    doc = {"analytics_enabled": False, "analytics_id": uuid.uuid4().hex, "metadata": {}}
    (cfg / "analytics.json").write_text(json.dumps(doc))
    return {"XDG_CONFIG_HOME": str(folder), "XDG_DATA_HOME": str(folder)}
