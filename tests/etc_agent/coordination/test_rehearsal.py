"""The rehearsal of an agent's tick: a sample crosses between its two cores, and in a fresh process the
kernels an agent's tick calls from Python are loaded by it, not by the first tick in flight."""

from __future__ import annotations

import subprocess
import sys

from etc_agent.coordination import rehearsal
from etc_agent.coordination.agent_core import AgentCore
from network.scenario import load_scenario
from tests.paths import PAPER, ROOT

#: The kernels an agent's tick calls from Python (the rest are called inside these).
ENTRY_KERNELS = (
    "etc_agent.coordination.flow.advance",
    "etc_agent.coordination.estimator.propagate",
    "etc_agent.planning.bezier.bezier_into",
    "network.topology.schedule.schedule_index",
    "network.topology.schedule.digraph_slot",
)

FRESH = f"""
import importlib, sys
from etc_agent.coordination.rehearsal import rehearse
from network.scenario import load_scenario
def loaded(name):
    mod, _, fn = name.rpartition(".")
    return bool(getattr(importlib.import_module(mod), fn).signatures)
names = {ENTRY_KERNELS!r}
before = [n for n in names if loaded(n)]
rehearse(load_scenario(sys.argv[1]))
print(before, [n for n in names if not loaded(n)])
"""


def test_a_sample_of_the_off_path_core_reaches_the_other(monkeypatch):
    used = []
    real = AgentCore.use

    def use(self, pkt):
        s = real(self, pkt)
        used.append(s)
        return s

    monkeypatch.setattr(AgentCore, "use", use)
    rehearsal.rehearse(load_scenario(PAPER))
    assert used and used[-1] is not None


def test_a_fresh_process_has_every_entry_kernel_loaded_after_the_rehearsal():
    out = subprocess.run(
        [sys.executable, "-c", FRESH, str(PAPER)], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split("\n")[0] == "[] []", out.stdout
