"""The whole suite's set-up, once, before any test: the compiled kernels (network/jit.py) made ready, and
the project's bytecode written.

On a fresh machine the kernels' first call compiles them (15-20 CPU seconds); a test that starts several
vehicle or agent processes at once would otherwise have each child compile them on its own, on two cores,
inside its READY timeout.  Later runs load them from the on-disk cache in well under a second.

Where ``PYTHONDONTWRITEBYTECODE`` is set (CI machines set it), no process writes the project's bytecode,
so every vehicle, agent and gate process the suite starts (hundreds) would compile the project's modules
from source: a quarter of a second of each start-up.  ``compileall`` writes it once (git ignores it;
Python recompiles any module whose source is newer).

Property tests (hypothesis) draw the same examples on every run (profile ``deterministic``, the default),
so that a suite that passed once passes again on the same code; ``HYPOTHESIS_PROFILE=explore`` draws
new ones on every run, to look for what the fixed ones miss."""

from __future__ import annotations

import compileall
import os

import pytest
from hypothesis import settings

from etc_agent.fleet.warm import warm_kernels
from network.scenario import load_scenario
from tests.paths import PAPER, ROOT

settings.register_profile("deterministic", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "deterministic"))


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels() -> None:
    for package in ("etc_agent", "sitl_vehicle", "network"):
        compileall.compile_dir(ROOT / package, quiet=1)
    sc = load_scenario(PAPER)
    for controller, personality in ((None, "ardupilot"), ("ideal", "ardupilot"), ("px4", "px4")):
        warm_kernels(sc, controller, personality)
