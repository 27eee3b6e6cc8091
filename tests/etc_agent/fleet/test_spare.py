"""The warm spare agent as the launcher's supervision uses it: booted once, handed an agent's arguments
and log, and that agent from then on (its output appended to the log, its exit code its own)."""

from __future__ import annotations

import pytest

from etc_agent.fleet.spare import AGENT_MODULE, MAX_FAILED_BOOTS, Spare
from tests.paths import PAPER

UNKNOWN_VEHICLE = [*AGENT_MODULE, "--scenario", str(PAPER), "--id", "99"]
UNKNOWN_VEHICLE += ["--mavlink", "tcp:127.0.0.1:9", "--zenoh", "tcp/127.0.0.1:9"]


@pytest.fixture
def spare(tmp_path):
    s = Spare(PAPER, tmp_path / "logs", delay_wall=60.0)
    try:
        yield s
    finally:
        s.stop(1.0)


def test_a_taken_spare_becomes_the_agent_and_appends_to_its_log(spare, tmp_path):
    spare.tend()
    first = spare.child
    spare.tend()  # one booting already: no second
    assert spare.child is first and spare.started == 1
    log = tmp_path / "agent_9.log"
    log.write_text("the first life's output\n")
    agent = spare.take("agent_9", UNKNOWN_VEHICLE, log, 2, 60.0)
    assert agent is not None and agent.pid == first.pid and agent.life == 2
    assert agent.proc.wait(30) == 2  # the agent's own exit code for a scenario without vehicle 99
    assert "has no vehicle 99" in agent.output()
    assert "first life" not in agent.output() and log.read_text().startswith("the first life's output\n")
    assert first.output().strip() == "READY standby"  # the spare's own log ends where it was taken
    spare.tend()  # the next spare waits out the delay
    assert spare.child is None and spare.started == 1


def test_a_dead_spare_is_not_taken(spare, tmp_path):
    spare.tend()
    spare.child.wait_line("READY", 60.0)
    spare.child.proc.kill()
    spare.child.proc.wait(10)
    assert spare.take("agent_9", UNKNOWN_VEHICLE, tmp_path / "agent_9.log", 2, 5.0) is None


def test_a_spare_leaves_quietly_at_the_end_of_its_orders_and_refuses_a_bad_one(spare, tmp_path):
    spare.tend()
    quiet = spare.child
    quiet.wait_line("READY", 60.0)
    quiet.proc.stdin.close()
    assert quiet.proc.wait(30) == 0
    assert not spare.tend() and spare.failed == 1  # counted; the next waits out the delay
    spare.due = 0.0
    assert spare.tend()
    bad = spare.child
    bad.wait_line("READY", 60.0)
    bad.proc.stdin.write(b'{"argv": "etc-agent", "log": "x"}\n')
    bad.proc.stdin.close()
    assert bad.proc.wait(30) == 2
    assert "bad order from the launcher: the order's argv is not a list of strings" in bad.output()


def test_only_an_agents_arguments_are_handed_over(spare, tmp_path):
    with pytest.raises(ValueError, match="not an agent's arguments"):
        spare.take("gate", ["-m", "network.gate.cli"], tmp_path / "gate.log", 2, 5.0)


def test_spares_that_die_booting_are_not_started_for_ever(tmp_path):
    spare = Spare(tmp_path / "no-such-scenario.toml", tmp_path / "logs", delay_wall=0.0)
    try:
        while spare.failed < MAX_FAILED_BOOTS:
            spare.tend()
            if spare.child is not None:
                assert spare.child.proc.wait(60) == 2  # the scenario is missing
                assert "no-such-scenario" in spare.child.output()
        assert not spare.tend() and spare.child is None
        assert spare.started == MAX_FAILED_BOOTS == len(spare.pids)
    finally:
        spare.stop(1.0)
