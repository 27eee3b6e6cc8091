"""``etc-plan``: paper, generate and verify, their flags, ``--base`` and unreadable files."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from etc_agent.planning import cli as planner_cli
from network.scenario import load_scenario
from tests.paths import PAPER


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    """``etc-plan paper`` run once now (the only SLSQP solve of the paper problem in this file)."""
    out = tmp_path_factory.mktemp("plan") / "paper.toml"
    assert planner_cli.main(["paper", "--out", str(out)]) == 0
    return out


def test_committed_paper_file_is_what_etc_plan_paper_writes(regenerated):
    """The same problem and the same certified kind of answer: the boundary control points (start and end
    positions and velocities, the problem's constraints) agree to 1e-3 m, the interior ones need not:
    SLSQP's path follows the rounding of the BLAS kernels OpenBLAS picks for the CPU (with its AVX-512
    SkylakeX kernels the file reproduces to 1e-3 m; with an AMD EPYC's default kernels the optimum
    found lies metres away), and both plans must certify."""
    fresh = load_scenario(regenerated)
    committed = load_scenario(PAPER)
    for a, b in zip(fresh.vehicles, committed.vehicles, strict=True):
        ends = [0, 1, -2, -1]
        np.testing.assert_allclose(a.control_points[ends], b.control_points[ends], atol=1e-3)
        np.testing.assert_array_equal(a.initial_offset, b.initial_offset)
    assert planner_cli.main(["verify", str(regenerated)]) == 0
    assert planner_cli.main(["verify", str(PAPER)]) == 0
    fresh_doc, committed_doc = (tomllib.loads(f.read_text()) for f in (regenerated, PAPER))
    assert {k: v for k, v in fresh_doc.items() if k != "vehicles"} == {
        k: v for k, v in committed_doc.items() if k != "vehicles"
    }


def test_cli_generate_writes_a_loadable_verified_scenario(tmp_path, capsys):
    out = tmp_path / "g.toml"
    assert planner_cli.main(["generate", "--n", "6", "--out", str(out)]) == 0
    sc = load_scenario(out)
    assert sc.n == 6 and sc.fleet == "gen6"
    printed = capsys.readouterr().out
    assert "verified: yes" in printed and "max descent" in printed
    assert planner_cli.main(["verify", str(out), "--min-separation", "20"]) == 1


def test_cli_vertical_limits_reach_verify_and_generate(tmp_path, capsys):
    # the committed paper file descends at 1.199 m/s (certified): verified at 1.3, refused at 1.1
    assert planner_cli.main(["verify", str(PAPER)]) == 0
    assert planner_cli.main(["verify", str(PAPER), "--max-descent", "1.1"]) == 1
    assert "vehicle 1 may descend" in capsys.readouterr().out
    assert planner_cli.main(["verify", str(PAPER), "--max-climb", "1.0"]) == 1
    assert "vehicle 4 may climb" in capsys.readouterr().out
    out = tmp_path / "g.toml"
    assert planner_cli.main(["generate", "--n", "3", "--out", str(out), "--max-descent", "1.0"]) == 1
    assert "descend" in capsys.readouterr().err and not out.exists()


@pytest.mark.parametrize(
    "argv",
    [
        [],
        ["paper"],
        ["generate", "--n", "0", "--out", "x.toml"],
        ["generate", "--n", "two", "--out", "x.toml"],
        ["generate", "--n", "3", "--out", "x.toml", "--max-speed", "-1"],
        ["paper", "--out", "x.toml", "--degree", "4"],
        ["paper", "--out", "x.toml", "--start-velocity", "fast"],
        ["paper", "--out", "x.toml", "--max-descent", "0"],
        ["verify", "x.toml", "--max-climb", "nan"],
    ],
)
def test_cli_bad_flags_exit_with_usage_error(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        planner_cli.main(argv)
    assert exc.value.code == 2
    assert "error" in capsys.readouterr().err


def test_cli_base_keeps_the_other_sections(tmp_path):
    base = tmp_path / "base.toml"
    base.write_text(
        "[network]\nlatency_s = 0.02\nseed = 7\n\n"
        '[[vehicles]]\nid = 2\nmavlink = "tcp:127.0.0.1:5770"\ninitial_offset = [0.0, 1.0, 0.0]\n'
    )
    out = tmp_path / "g.toml"
    assert planner_cli.main(["generate", "--n", "2", "--out", str(out), "--base", str(base)]) == 0
    sc = load_scenario(out)
    assert sc.network.latency_s == 0.02 and sc.network.seed == 7
    assert sc.vehicle(2).mavlink == "tcp:127.0.0.1:5770" and sc.vehicle(1).mavlink is None
    np.testing.assert_array_equal(sc.vehicle(2).initial_offset, [0.0, 1.0, 0.0])


def test_cli_reports_unreadable_files(tmp_path, capsys):
    assert planner_cli.main(["verify", str(tmp_path / "missing.toml")]) == 1
    assert "cannot read" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="cannot write"):
        planner_cli.main(["generate", "--n", "2", "--out", str(tmp_path / "no" / "dir.toml")])
