"""Child processes of the launcher, the host command, the bench and the tests: started, awaited, ended.

One way for all of them:

* :func:`start_child` starts a command in its own process group (so ending it ends what it started), with
  stdin closed (or a pipe, ``stdin_pipe``, for a child that takes orders), stdout and stderr into one
  log file (appended for a restarted child: ``log_offset`` is where this life's output begins), and a
  parent-death signal (:func:`die_with_parent`): a launcher that is killed takes its children with it.
* The READY handshake: a server child (``etc-gate``, ``sitl-vehicle``) prints one line ``READY <where>``
  once it listens; :meth:`Child.wait_line` waits for it and returns ``<where>``, or raises
  :class:`ChildError` with the child's last lines if it exits first or stays silent too long.
* Ending: :func:`stop_children` sends SIGTERM to each process group, waits out one common grace period
  and SIGKILLs what is left, always by pid, never by name.  :func:`running` wraps start, handshake and
  stop in a ``with`` block that ends the child even when the block fails.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

PR_SET_PDEATHSIG = 1


class ChildError(RuntimeError):
    """A child that exited or stayed silent before its handshake."""


def die_with_parent() -> None:
    """Ask the kernel to SIGTERM this process when its parent dies, and give SIGINT its default action
    back (runs in the child before exec).  In a session of its own the child hears no terminal's Ctrl-C:
    a SIGINT is its starter's to send, and must not be lost because the starter was itself a shell's
    background job (which ignores SIGINT and passes that on)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    with contextlib.suppress(OSError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


@dataclass
class Child:
    name: str
    proc: subprocess.Popen
    log: Path
    argv: tuple[str, ...] = ()
    life: int = 1
    log_offset: int = 0  # where this life's output starts in the (appended) log
    expected_exit: bool = False

    @property
    def pid(self) -> int:
        return self.proc.pid

    def output(self) -> str:
        """What this life of the child has printed so far (stdout and stderr)."""
        try:
            with self.log.open("rb") as f:
                f.seek(self.log_offset)
                return f.read().decode(errors="replace")
        except OSError:
            return ""

    def tail(self, n: int = 3) -> str:
        """The last ``n`` lines printed, joined by `` | `` (for error messages)."""
        lines = self.output().strip().splitlines()
        return " | ".join(lines[-n:]) if lines else "(no output)"

    def wait_line(self, prefix: str = "READY", timeout_wall: float = 30.0) -> str:
        """Wait for a line starting with ``prefix``; return the rest of it, stripped."""
        deadline = time.monotonic() + timeout_wall
        while True:
            for line in self.output().splitlines():
                if line.startswith(prefix):
                    return line[len(prefix) :].strip()
            if self.proc.poll() is not None:
                raise ChildError(
                    f"{self.name} exited with code {self.proc.returncode} before it was ready: {self.tail()}"
                )
            if time.monotonic() > deadline:
                raise ChildError(f"{self.name} printed no {prefix!r} line within {timeout_wall:.0f} s")
            time.sleep(0.02)


def cpu_seconds(pid: int) -> float:
    """CPU seconds (user + system) a live process has used, from ``/proc/<pid>/stat``."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def start_child(
    name: str,
    cmd: Sequence[str],
    log: Path,
    *,
    append: bool = False,
    env: Mapping[str, str] | None = None,
    cwd: Path | None = None,
    life: int = 1,
    stdin_pipe: bool = False,
) -> Child:
    """Start ``cmd`` as described in the module docstring; does not wait for it."""
    log.parent.mkdir(parents=True, exist_ok=True)
    with log.open("ab" if append else "wb") as f:
        offset = f.tell()
        proc = subprocess.Popen(
            list(cmd),
            stdout=f,
            stderr=subprocess.STDOUT,
            stdin=subprocess.PIPE if stdin_pipe else subprocess.DEVNULL,
            env=None if env is None else dict(env),
            cwd=cwd,
            preexec_fn=die_with_parent,
            start_new_session=True,
        )
    return Child(name, proc, log, argv=tuple(cmd), life=life, log_offset=offset)


def stop_children(children: Iterable[Child], grace_wall: float = 5.0) -> None:
    """SIGTERM every live child's process group, SIGKILL those still alive after ``grace_wall``."""
    alive = [c for c in children if c.proc.poll() is None]
    for c in alive:
        c.expected_exit = True
        with contextlib.suppress(ProcessLookupError):
            os.killpg(c.pid, signal.SIGTERM)
    deadline = time.monotonic() + grace_wall
    for c in alive:
        try:
            c.proc.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(c.pid, signal.SIGKILL)
            c.proc.wait()


@contextlib.contextmanager
def running(
    name: str,
    cmd: Sequence[str],
    log: Path,
    ready: str | None = "READY",
    timeout_wall: float = 30.0,
    env: Mapping[str, str] | None = None,
    grace_wall: float = 5.0,
) -> Iterator[tuple[Child, str]]:
    """``with running("gate", cmd, log) as (child, where):`` the child started and, unless ``ready`` is
    None, past its handshake (``where`` is the rest of its READY line); ended by pid when the block ends."""
    child = start_child(name, cmd, log, env=env)
    try:
        where = child.wait_line(ready, timeout_wall) if ready is not None else ""
        yield child, where
    finally:
        stop_children([child], grace_wall)
