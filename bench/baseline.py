"""Before and after in one run: a figure measured on an exported git revision (``--baseline REF``) and on
the working tree, alternately, each in a fresh process, so that the ratio holds on a noisy machine.

The baseline is ``git archive REF`` unpacked in a temporary folder; the same Python (this venv) runs a
snippet there with that folder first on ``sys.path``, so the baseline's own packages and bench modules
are measured.  A snippet prints one JSON object as its last line.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tarfile
import tempfile
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def export(ref: str, into: Path) -> Path:
    """``git archive ref`` unpacked into ``into`` (which it returns); exit 2 with git's message if the
    revision is unknown."""
    archive = into / "tree.tar"
    with archive.open("wb") as f:
        done = subprocess.run(["git", "-C", str(ROOT), "archive", ref], stdout=f, stderr=subprocess.PIPE)
    if done.returncode != 0:
        sys.exit(f"--baseline {ref}: {done.stderr.decode().strip()}")
    tree = into / "tree"
    with tarfile.open(archive) as t:
        t.extractall(tree, filter="data")
    return tree


def run_in(tree: Path, code: str, timeout_s: float = 1800.0) -> dict:
    """Run ``code`` with ``tree`` first on the path (cwd ``tree``); its last stdout line as JSON."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=tree, env=env, capture_output=True, text=True, timeout=timeout_s
    )
    if done.returncode != 0:
        raise RuntimeError(f"snippet failed in {tree}:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


class Trees:
    """The working tree and, with a baseline revision, its export: ``measure(code)`` runs ``code`` in
    each, baseline first, ``rounds`` times alternately, and keeps each side's best by ``key``."""

    def __init__(self, ref: str | None) -> None:
        self.ref = ref
        self._tmp = tempfile.TemporaryDirectory(prefix="bench_baseline_") if ref else None
        self.base = export(ref, Path(self._tmp.name)) if ref and self._tmp else None

    def close(self) -> None:
        if self._tmp is not None:
            self._tmp.cleanup()

    def __enter__(self) -> Trees:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def measure(self, code: str, key: Callable[[dict], float], rounds: int = 1) -> tuple[dict | None, dict]:
        """(baseline's best or None, working tree's best)."""
        before: list[dict] = []
        after: list[dict] = []
        for _ in range(rounds):
            if self.base is not None:
                before.append(run_in(self.base, code))
            after.append(run_in(ROOT, code))
        return (max(before, key=key) if before else None), max(after, key=key)


def side_by_side(before: float | None, after: float, fmt: str = "{:.1f}x") -> list[str]:
    """Cells ``before``, ``after``, ``after / before``."""
    if before is None:
        return ["-", fmt.format(after), "-"]
    return [fmt.format(before), fmt.format(after), f"{after / before:.2f}"]
