"""The launcher's warm spare agent (:mod:`etc_agent.agent.standby`), which a crashed agent's restart takes.

A cold restart costs about 3 s on a loaded two-core machine, longer than the vehicle flies on its last
setpoint before its guided-mode timeout brakes it.  With supervision the launcher keeps one spare booted
(:meth:`Spare.tend`); a restart hands it the agent's arguments and log (:meth:`Spare.take`) and gets the
new life as a :class:`~etc_agent.fleet.child.Child`.  The next spare starts ``delay_wall`` s after one was
taken, so that its boot does not compete with the rejoining agent for the cores.  A spare that died or
will not take the order: :meth:`Spare.take` returns None and the caller starts the agent cold; after
:data:`MAX_FAILED_BOOTS` spares died booting no more are started.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from etc_agent.fleet.child import Child, ChildError, start_child, stop_children

log = logging.getLogger(__name__)

#: ``python -u`` arguments that run an agent; a spare is handed what follows them.
AGENT_MODULE = ("-m", "etc_agent.agent.cli")


#: Spares that died booting before the launcher gives up keeping one (each is logged).
MAX_FAILED_BOOTS = 3


@dataclass
class Spare:
    scenario: Path
    logs: Path  # the run folder's logs/: each spare prints there until taken
    delay_wall: float = 2.0
    child: Child | None = None
    due: float = 0.0  # monotonic time from which tend() may start the next spare
    started: int = 0
    failed: int = 0  # spares that exited before they were taken
    pids: list[int] = field(default_factory=list)  # every spare started, for run.json

    def tend(self) -> bool:
        """Start a spare if none is booted or booting, the delay after the last one taken or failed is
        over, and fewer than :data:`MAX_FAILED_BOOTS` failed; True if it started one."""
        if self.child is not None:
            code = self.child.proc.poll()
            if code is None:
                return False
            self.failed += 1
            log.warning(
                "the spare agent (pid %d) exited with code %s: %s", self.child.pid, code, self.child.tail()
            )
            self.child, self.due = None, time.monotonic() + self.delay_wall
        if time.monotonic() < self.due or self.failed >= MAX_FAILED_BOOTS:
            return False
        self.started += 1
        name = f"agent_spare_{self.started}"
        cmd = [sys.executable, "-u", "-m", "etc_agent.agent.standby", "--scenario", str(self.scenario)]
        self.child = start_child(name, cmd, self.logs / f"{name}.log", stdin_pipe=True)
        self.pids.append(self.child.pid)
        return True

    def take(
        self, name: str, argv: list[str], log_path: Path, life: int, timeout_wall: float
    ) -> Child | None:
        """The spare, once ready (up to ``timeout_wall``), made agent ``name`` with ``argv`` (the python
        arguments that start it: :data:`AGENT_MODULE` and the agent's own), appending to ``log_path``.
        A spare that cannot take it is ended; so is one interrupted meanwhile (the exception goes on)."""
        if tuple(argv[: len(AGENT_MODULE)]) != AGENT_MODULE:
            raise ValueError(f"not an agent's arguments: {argv[:2]}")
        spare = self.child
        if spare is None:
            return None
        try:
            spare.wait_line("READY", timeout_wall)
            offset = log_path.stat().st_size if log_path.exists() else 0
            order = {"argv": argv[len(AGENT_MODULE) :], "log": str(log_path)}
            spare.proc.stdin.write((json.dumps(order) + "\n").encode())
            spare.proc.stdin.close()
        except (ChildError, OSError) as exc:
            log.warning("the spare agent (pid %d) could not take over %s: %s", spare.pid, name, exc)
            self._end(spare)
            return None
        except BaseException:
            self._end(spare)
            raise
        self.child, self.due = None, time.monotonic() + self.delay_wall
        return Child(name, spare.proc, log_path, argv=tuple(argv), life=life, log_offset=offset)

    def _end(self, spare: Child) -> None:
        self.child, self.due = None, time.monotonic() + self.delay_wall
        stop_children([spare], 1.0)

    def stop(self, grace_wall: float) -> None:
        """End the spare not taken (by pid)."""
        if self.child is not None:
            if self.child.proc.stdin is not None:
                self.child.proc.stdin.close()
            stop_children([self.child], grace_wall)
