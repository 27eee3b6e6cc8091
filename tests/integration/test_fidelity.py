"""The bundled vehicle's line against the real autopilot's, live: the four figures of the line
(:mod:`etc_agent.lab.manoeuvres`: cruise RMS error, mean lag while accelerating, overshoot past the stopping
point, time to stop after the stream stops at 7 m/s) of ``sitl-vehicle --personality ardupilot`` against
ArduPilot's ArduCopter SITL (GUIDED), and of ``--personality px4`` (its default flight model) against PX4
SITL with SIH (OFFBOARD), each within the target of ``bench/fidelity.py`` (:func:`manoeuvres.meets`:
25 %, or 0.05 m below 0.2 m).

The line and the stream stop flown once or twice per vehicle (:data:`CASES`, each figure the mean), all
vehicles at once (the cases' flights start with the module), the bundled one at the same speedup as the
real one: the figures are in vehicle time, each setpoint paced by the
vehicle's own clock, and a wall-clock latency of the client counts K times at speedup K.  ArduCopter at
5, PX4 SIH at 2, what this machine holds for one instance.  Needs ETC_ARDUCOPTER / ETC_PX4 (skipped with
the reason without).
"""

from __future__ import annotations

import os
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from etc_agent.fleet import autopilot_sitl as ap
from etc_agent.lab import manoeuvres as mv
from etc_agent.lab.flight import FlightClient
from etc_agent.lab.sitl import autopilot_instance, sitl_process

pytestmark = pytest.mark.integration

HOME = (47.397742, 8.545594, 488.0)


def _install(kind: str) -> Path:
    var = "ETC_ARDUCOPTER" if kind == ap.ARDUCOPTER else "ETC_PX4"
    value = os.environ.get(var)
    if not value:
        pytest.skip(f"{var} is not set (the {kind} SITL build)")
    problem = ap.check_install(kind, Path(value))
    if problem:
        pytest.fail(f"{var}={value}: {problem}")
    return Path(value)


#: The line's four figures and their units (the target's absolute band is for metres).
UNITS = {"cruise RMS error": "m", "mean lag while accelerating": "m", "overshoot": "m", "stop time": "s"}


def _line(url: str, name: str, flights: int) -> dict[str, float]:
    """The four figures, each the mean of ``flights`` flights of the line and the stream stop."""
    with FlightClient(url, name) as f:
        f.take_off()
        flown = [(f.fly(mv.line(1.0)), f.fly(mv.stream_stop(-1.0))) for _ in range(flights)]
    figures = []
    for line, stop in flown:
        for tr in (line, stop):  # else the track is a failsafe's or a stale setpoint's, not the response
            assert not mv.left_mode_while_streamed(tr), f"{name} left GUIDED / OFFBOARD in the {tr.name}"
            gap = mv.setpoint_gap(tr)
            assert gap < 0.1, f"{name}: {gap:.2f} s without a position (load)"
        figs = mv.line_figures(line)
        figures.append(
            {
                "cruise RMS error": figs["cruise_rms"],
                "mean lag while accelerating": figs["lag"],
                "overshoot": figs["overshoot"],
                "stop time": mv.stop_time(stop),
            }
        )
    return {n: sum(f[n] for f in figures) / len(figures) for n in UNITS}


def _bundled(personality: str, speedup: float, flights: int) -> dict[str, float]:
    with (
        tempfile.TemporaryDirectory(prefix="fidelity-") as tmp,
        sitl_process("--personality", personality, "--speedup", f"{speedup:g}", tmp=Path(tmp)) as sp,
    ):
        return _line(f"tcp:127.0.0.1:{sp.port}", f"bundled {personality}", flights)


def _real(kind: str, install: Path, speedup: float, flights: int) -> dict[str, float]:
    with autopilot_instance(kind, install, speedup, HOME) as url:
        return _line(url, f"real {kind}", flights)


#: personality -> (its autopilot, the speedup, the flights whose mean each figure is).  One flight of real
#: PX4 SIH scatters by 10-17 % (its estimator's heading error differs from boot to boot: mean lag
#: 0.67-0.94 m, stop time 3.10-3.56 s in five flights), too rough a reference for 25 %; ArduCopter's
#: figures repeat within a few per cent.
CASES = {"ardupilot": (ap.ARDUCOPTER, 5.0, 1), "px4": (ap.PX4, 2.0, 2)}


@pytest.fixture(scope="module")
def flights():
    """Every case whose autopilot is installed, flown at once from the start (bundled and real side by
    side): personality -> (bundled future, real future).  Each flight ends its processes by pid."""
    with ThreadPoolExecutor(4) as pool:
        futures = {}
        for personality, (kind, speedup, flights) in CASES.items():
            var = "ETC_ARDUCOPTER" if kind == ap.ARDUCOPTER else "ETC_PX4"
            if os.environ.get(var) and ap.check_install(kind, Path(os.environ[var])) is None:
                futures[personality] = (
                    pool.submit(_bundled, personality, speedup, flights),
                    pool.submit(_real, kind, Path(os.environ[var]), speedup, flights),
                )
        yield futures


@pytest.mark.timeout(150)
@pytest.mark.parametrize("personality", list(CASES))
def test_the_bundled_line_is_within_the_target_of_the_real_autopilots(personality, flights):
    kind, _, _ = CASES[personality]
    _install(kind)
    bundled, real = flights[personality]
    bundled_f, real_f = bundled.result(), real.result()
    met = {n: mv.meets(bundled_f[n], real_f[n], unit) for n, unit in UNITS.items()}
    report = "\n".join(
        f"{n}: bundled {bundled_f[n]:.3f} {u}, real {real_f[n]:.3f} {u}: {'met' if met[n] else 'MISSED'}"
        for n, u in UNITS.items()
    )
    assert all(met.values()), f"bundled {personality} against real {kind}, outside the target:\n{report}"
