"""The operator's copy of a fleet's logs (etc_agent/fleet/log_mirror.py): batches in, run-folder files out,
strangers' names and bad lines counted; and the agent log's side of the stream (its ticks thinned)."""

from __future__ import annotations

import json

import pytest

from etc_agent.fleet.log_mirror import LogMirror
from etc_agent.records.agent_log import STREAM_TICK_S, AgentLog, read_agent_log
from etc_agent.records.gate_log import read_gate_log


def test_batches_make_the_files_of_a_run_folder_and_bad_input_is_counted(tmp_path):
    m = LogMirror(tmp_path, (1, 2))
    m.take("1", b'{"t":0.0,"msg":"hi","k":"info"}\n')
    m.take("2", b'{"t":0.5,"msg":"a","k":"info"}\nnot json\n')
    m.take("gate", b'{"t":1.0,"outcome":"delivered","sender":1,"dest":2,"seq":1,"t_k":0.9}\n')
    m.take("3", b'{"t":0.0,"msg":"stranger","k":"info"}\n')  # no vehicle 3 in this fleet
    m.take("../x", b"{}\n")
    m.close()
    m.take("1", b'{"t":9.0,"msg":"late","k":"info"}\n')  # after close: dropped
    assert [r.msg for r in read_agent_log(tmp_path / "agent_1.jsonl").info] == ["hi"]
    assert [r.msg for r in read_agent_log(tmp_path / "agent_2.jsonl").info] == ["a"]
    assert read_gate_log(tmp_path / "gate" / "gate_events.jsonl").counts().get("delivered") == 1
    assert dict(m.counts) == {"batches": 3, "lines": 3, "bad_lines": 1, "rejected_name": 2, "write_errors": 0}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["agent_1.jsonl", "agent_2.jsonl", "gate"]


def test_the_agent_log_streams_every_record_and_the_last_tick_of_each_stream_period(tmp_path):
    sent: list[bytes] = []
    log = AgentLog(tmp_path / "agent_1.jsonl")
    log.write("info", t=None, msg="before the stream")
    log.stream_to(sent.append)
    for k in range(100):  # 2 mission s of ticks at 50 Hz
        log.write("tick", t=0.02 * k, g=0.02 * k)
    log.write("end", t=2.0, state="arrived")
    log.stream_to(None)
    log.write("info", t=2.1, msg="after")
    log.close()
    lines = [json.loads(x) for b in sent for x in b.splitlines()]
    ticks = [r["t"] for r in lines if r["k"] == "tick"]
    assert len(ticks) == round(2.0 / STREAM_TICK_S) and ticks[0] == pytest.approx(0.08)  # each slot's last
    assert all(abs(b - a - STREAM_TICK_S) < 1e-6 for a, b in zip(ticks, ticks[1:], strict=False))
    assert lines[-1]["k"] == "end" and not any(r.get("msg") in ("before the stream", "after") for r in lines)
    assert len((tmp_path / "agent_1.jsonl").read_text().splitlines()) == 103  # the file has every line
