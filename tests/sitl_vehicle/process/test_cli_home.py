"""Where ``sitl-vehicle --scenario F --id N`` boots: below the vehicle's start, or at ``--home-enu`` in the
scenario origin's frame (the launcher's ground point for it)."""

from __future__ import annotations

import numpy as np
import pytest

from network.geo import enu_to_geodetic
from network.scenario import load_scenario
from sitl_vehicle.process.cli import _resolve, build_parser
from tests.paths import PAPER

SC = load_scenario(PAPER)


def _home(*argv: str) -> np.ndarray:
    home, sysid, _ = _resolve(build_parser().parse_args(["--scenario", str(PAPER), "--id", "3", *argv]))
    assert sysid == 3
    return np.array([home.lat, home.lon, home.alt])


def test_with_a_scenario_the_home_is_below_the_start():
    expected = enu_to_geodetic(SC.vehicle(3).ground_below_start(), SC.origin)
    assert _home() == pytest.approx(np.array(expected), abs=1e-9)


def test_home_enu_places_it_in_the_scenario_origins_frame_or_the_given_origins():
    assert _home("--home-enu=-4.5,2,0") == pytest.approx(
        np.array(enu_to_geodetic(np.array([-4.5, 2.0, 0.0]), SC.origin)), abs=1e-9
    )
    other = (47.0, 8.0, 400.0)
    assert _home("--home-enu=-4.5,2,0", "--origin=47,8,400") == pytest.approx(
        np.array(enu_to_geodetic(np.array([-4.5, 2.0, 0.0]), other)), abs=1e-9
    )
