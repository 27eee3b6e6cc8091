"""The whole suite's set-up: the compiled kernels (network/jit.py) made ready once, before any test.

On a fresh machine the first call compiles them (15-20 CPU seconds); a test that starts several vehicle
or agent processes at once would otherwise have each child compile them on its own, on two cores, inside
its READY timeout.  Later runs load them from the on-disk cache in well under a second."""

from __future__ import annotations

import pytest

from etc_agent.fleet.warm import warm_kernels
from network.scenario import load_scenario
from tests.paths import PAPER


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels() -> None:
    sc = load_scenario(PAPER)
    for controller, personality in ((None, "ardupilot"), ("ideal", "ardupilot"), ("px4", "px4")):
        warm_kernels(sc, controller, personality)
