"""Children as the launcher starts and ends them: the READY handshake, SIGINT delivered whatever the
starter's own disposition, SIGKILL after the grace period for a child that ignores SIGTERM."""

from __future__ import annotations

import signal
import sys

from etc_agent.fleet.child import start_child, stop_children

SLEEPER = """
import signal, sys, time
if sys.argv[1] == "ignore-term":
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
print("READY here", flush=True)
try:
    time.sleep(60)
except KeyboardInterrupt:
    print("interrupted", flush=True)
    sys.exit(3)
"""


def test_a_child_hears_sigint_even_when_its_starter_ignores_it(tmp_path):
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)  # as in a shell's background job
    try:
        child = start_child("sleeper", [sys.executable, "-c", SLEEPER, "plain"], tmp_path / "c.log")
    finally:
        signal.signal(signal.SIGINT, previous)
    try:
        assert child.wait_line("READY", 30.0) == "here"
        child.proc.send_signal(signal.SIGINT)
        assert child.proc.wait(10) == 3
        assert "interrupted" in child.output()
    finally:
        stop_children([child], grace_wall=1.0)


def test_a_child_that_ignores_sigterm_is_killed_after_the_grace_period(tmp_path):
    child = start_child("stubborn", [sys.executable, "-c", SLEEPER, "ignore-term"], tmp_path / "c.log")
    try:
        child.wait_line("READY", 30.0)
        stop_children([child], grace_wall=0.5)
        assert child.proc.returncode == -signal.SIGKILL
        assert child.expected_exit
    finally:
        stop_children([child], grace_wall=0.5)
