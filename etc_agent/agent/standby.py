"""A warm spare agent: ``python -m etc_agent.agent.standby --scenario PATH``.

Starting an agent costs its interpreter, its imports (numba, numpy, pymavlink, zenoh) and its compiled
kernels: 1.2 s of an idle core, about 3 s with a fleet flying on two cores at speedup 2.  A vehicle whose
agent died flies on its last setpoint only until its guided-mode timeout (ArduCopter's GUID_TIMEOUT, 3 s)
and then brakes, so an agent restarted cold rejoins with its vehicle stopped and arrives late.  The
launcher's supervision therefore keeps one spare that has paid all of that already.

Protocol, on the spare's stdin and stdout:

1. the spare imports the agent, rehearses its tick for the scenario (:mod:`etc_agent.coordination.rehearsal`)
   and prints ``READY standby``;
2. it reads one line, a JSON object ``{"argv": [...], "log": PATH}``: the agent's arguments (what
   ``etc-agent`` reads) and the log file its output appends to from then on;
3. it becomes that agent (:func:`etc_agent.agent.cli.run`, exit code and all).

End of stdin or an empty line (the launcher ended, or needs no spare): exit 0.  A line that is not such an
object: a message on stderr (the spare's own log) and exit 2.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import NoReturn

from etc_agent.agent import cli
from etc_agent.coordination.rehearsal import rehearse
from network.scenario import load_scenario


def read_order(line: str) -> tuple[list[str], str]:
    """The agent's arguments and log path from the launcher's line (ValueError when malformed)."""
    order = json.loads(line)
    if not isinstance(order, dict):
        raise ValueError("the order is not a JSON object")
    argv, log = order.get("argv"), order.get("log")
    if not (isinstance(argv, list) and all(isinstance(a, str) for a in argv)):
        raise ValueError("the order's argv is not a list of strings")
    if not isinstance(log, str) or not log:
        raise ValueError("the order's log is not a path")
    return argv, log


def redirect_output(log: str) -> None:
    """Point stdout and stderr (file descriptors 1 and 2) at ``log``, appended, and stdin at /dev/null."""
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    fd = os.open(log, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.close(null)


def main() -> NoReturn:
    parser = argparse.ArgumentParser(prog="etc-agent-standby", description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", required=True, help="the fleet's scenario, to rehearse the tick")
    args = parser.parse_args()
    try:
        rehearse(load_scenario(args.scenario))
    except (ValueError, KeyError, OSError) as exc:
        print(f"etc-agent-standby: {exc}", file=sys.stderr)
        sys.exit(2)
    print("READY standby", flush=True)
    line = sys.stdin.buffer.readline().decode(errors="replace")
    if not line.strip():
        sys.exit(0)
    try:
        argv, log = read_order(line)
    except ValueError as exc:
        print(f"etc-agent-standby: bad order from the launcher: {exc}", file=sys.stderr)
        sys.exit(2)
    redirect_output(log)
    cli.run(argv)


if __name__ == "__main__":
    main()
