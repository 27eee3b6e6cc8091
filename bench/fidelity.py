"""Fidelity of the bundled SITL vehicle: the same manoeuvres through the same client on the bundled vehicle
and on the real autopilot it stands for, every figure side by side with the target.

Each personality against its own autopilot: ``sitl-vehicle --personality ardupilot`` (its default flight
model, ArduCopter's GUIDED control) against ArduPilot's ArduCopter SITL in GUIDED, and ``sitl-vehicle
--personality px4`` (its default flight model; ``--px4-controller`` picks another) against PX4 SITL with
its SIH quadrotor in OFFBOARD.  One pymavlink client (:class:`etc_agent.lab.flight.FlightClient`) flies
the manoeuvres of :mod:`etc_agent.lab.manoeuvres` on each, every setpoint paced by the vehicle's own clock
(SET_POSITION_TARGET_LOCAL_NED at 50 Hz of vehicle time, LOCAL_NED, at 10 m):

1. ``line``: position + velocity + acceleration, 7 m/s north with 2 m/s^2 ramps (cruise 6 s), then back
   south to 7 m/s and the stream stopped 2 s into the cruise: cruise RMS error, mean lag while
   accelerating (+ = behind), overshoot past the stopping point, time until below 0.5 m/s after the
   stream stopped;
2. ``step``: a position-only setpoint 10 m north: rise time (10-90 %), overshoot, settling time (within
   0.2 m);
3. ``velocity``: a velocity-only stream (2 m/s^2 to 5 m/s, cruise 4 s, brake; then zero): velocity RMS
   error, mean speed lag while accelerating, the position behind the velocity's integral when the braking
   starts and the offset from it at the end;
4. ``curve``: a 3-D S curve at 7 m/s: RMS and max error;
5. ``wind``: the line (south) in a 4 m/s crosswind from the east: on ArduCopter SITL by PARAM_SET
   (SIM_WIND_SPD, SIM_WIND_DIR, SIM_WIND_T = 1: the same speed at every height, where its default
   scales it down below 60 m), on the bundled vehicle the scenario's steady wind (``sitl-vehicle
   --scenario``, a copy of the paper scenario with ``wind.steady_enu``).  PX4 SIH has no wind (its
   SIH_* parameters: mass, inertia, thrust, drag, home), so real PX4 prints n/a;
6. the max tilt over each manoeuvre, from ATTITUDE.

With ``--drag-ff`` every acceleration setpoint also carries the drag of the airframe the autopilot
simulates, as the agent feeds it forward (``FlightClient.feed_drag_forward``: PX4 SIH's SIH_KDV /
SIH_MASS, read from the vehicle; ArduCopter names none, so its pair flies as without).

Target: every figure within 25 % of the real autopilot's, or within 0.05 m where the real figure (in
metres) is below 0.2 m.  The table also gives each vehicle's clock ratio (vehicle seconds per wall
second over the speedup, lowest over its manoeuvres), the load average, and flags a manoeuvre in which
the vehicle left GUIDED / OFFBOARD while streamed to, or went more than 0.1 vehicle s without a
position (and so a setpoint): a loaded machine's, not the autopilot's, to be rerun.

    .venv/bin/python bench/fidelity.py [--pairs ardupilot px4] [--manoeuvres line step velocity curve wind]
        [--arducopter-bin PATH] [--px4-dir PATH] [--arducopter-speedup 5] [--px4-speedup 2]
        [--bundled-speedup K] [--px4-controller MODEL] [--drag-ff] [--save DIR]

The real autopilots come from ``--arducopter-bin`` / ``--px4-dir`` (default ``ETC_ARDUCOPTER`` /
``ETC_PX4``); a pair whose autopilot is missing prints the bundled column alone.  ``--save DIR`` writes
each vehicle's tracks as ``DIR/NAME.json`` and PX4 SIH's own flight logs (ULog) into ``DIR/px4-logs``.
Every process the bench starts is ended by its pid.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
import tempfile
import tomllib
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from etc_agent.fleet import autopilot_sitl  # noqa: E402
from etc_agent.lab import manoeuvres as mv  # noqa: E402
from etc_agent.lab.flight import FlightClient  # noqa: E402
from etc_agent.lab.sitl import autopilot_instance, sitl_process  # noqa: E402
from etc_agent.planning.scenario_doc import dump_scenario  # noqa: E402

PAPER = ROOT / "scenarios" / "paper_5uav.toml"
HOME = (47.397742, 8.545594, 488.0)  # the paper scenario's origin
MANOEUVRES = ("line", "step", "velocity", "curve", "wind")
WIND_SPEED = 4.0  # m/s, from the east (across the north-south line)
#: ArduCopter SITL's wind: from the east, the same at every height.
ARDUCOPTER_WIND = {"SIM_WIND_SPD": WIND_SPEED, "SIM_WIND_DIR": 90.0, "SIM_WIND_T": 1.0, "SIM_WIND_TURB": 0.0}
WIND_ENU = (-WIND_SPEED, 0.0, 0.0)  # the same wind for the bundled vehicle: blowing west
MAX_GAP_S = 0.1  # a longer gap between two setpoints (positions lost or late) spoils a manoeuvre
PX4_NO_WIND = "PX4 SIH has no wind model (SIH_* parameters: mass, inertia, thrust, drag, home)"


@dataclass(frozen=True)
class Pair:
    """A personality of the bundled vehicle and the real autopilot it stands for."""

    personality: str
    kind: str  # autopilot_sitl kind
    real_name: str


PAIRS = {
    "ardupilot": Pair("ardupilot", autopilot_sitl.ARDUCOPTER, "real ArduCopter"),
    "px4": Pair("px4", autopilot_sitl.PX4, "real PX4 SIH"),
}


@dataclass(frozen=True)
class Figure:
    manoeuvre: str  # the key of MANOEUVRES it needs
    label: str
    unit: str
    get: Callable[[dict[str, mv.Track]], float]


def _tilt(*names: str) -> Callable[[dict[str, mv.Track]], float]:
    return lambda t: max(mv.max_tilt(t[n]) for n in names)


def _line(key: str, track: str = "line", sign: float = 1.0) -> Callable[[dict[str, mv.Track]], float]:
    return lambda t: mv.line_figures(t[track], sign)[key]


_CURVE_S = mv.s_curve_reference()[1]
FIGURES = (
    Figure("line", "cruise RMS error", "m", _line("cruise_rms")),
    Figure("line", "mean lag while accelerating (+ = behind)", "m", _line("lag")),
    Figure("line", "overshoot past the stopping point", "m", _line("overshoot")),
    Figure("line", "stopped (< 0.5 m/s) after the stream stops at 7 m/s", "s",
           lambda t: mv.stop_time(t["stop"])),
    Figure("line", "max tilt", "deg", _tilt("line", "stop")),
    Figure("step", "rise time (10-90 %)", "s", lambda t: mv.step_figures(t["step"])["rise"]),
    Figure("step", "overshoot", "m", lambda t: mv.step_figures(t["step"])["overshoot"]),
    Figure("step", "settling time (within 0.2 m)", "s", lambda t: mv.step_figures(t["step"])["settle"]),
    Figure("step", "max tilt", "deg", _tilt("step")),
    Figure("velocity", "velocity RMS error", "m/s", lambda t: mv.velocity_figures(t["velocity"])["vel_rms"]),
    Figure("velocity", "mean speed lag while accelerating", "m/s",
           lambda t: mv.velocity_figures(t["velocity"])["speed_lag"]),
    Figure("velocity", "behind the velocity's integral when braking starts", "m",
           lambda t: mv.velocity_figures(t["velocity"])["pos_lag_brake"]),
    Figure("velocity", "off the velocity's integral at the end", "m",
           lambda t: mv.velocity_figures(t["velocity"])["pos_offset_end"]),
    Figure("velocity", "max tilt", "deg", _tilt("velocity")),
    Figure("curve", "RMS error", "m", lambda t: mv.curve_figures(t["curve"], mv.s_curve(), _CURVE_S)["rms"]),
    Figure("curve", "max error", "m", lambda t: mv.curve_figures(t["curve"], mv.s_curve(), _CURVE_S)["max"]),
    Figure("curve", "max tilt", "deg", _tilt("curve")),
    Figure("wind", "cruise RMS error", "m", _line("cruise_rms", "wind", -1.0)),
    Figure("wind", "mean lag while accelerating (+ = behind)", "m", _line("lag", "wind", -1.0)),
    Figure("wind", "overshoot past the stopping point", "m", _line("overshoot", "wind", -1.0)),
    Figure("wind", "max cross-track error", "m", _line("cross_max", "wind", -1.0)),
    Figure("wind", "max tilt", "deg", _tilt("wind")),
)  # fmt: skip
TITLES = {
    "line": "7 m/s line",
    "step": "10 m position step",
    "velocity": "velocity-only stream",
    "curve": "3-D S curve at 7 m/s",
    "wind": "line in a 4 m/s crosswind",
}


@contextlib.contextmanager
def client(url: str, name: str, drag_ff: bool = False) -> Iterator[FlightClient]:
    """The flight client on the vehicle at ``url``; with ``drag_ff`` feeding the drag forward (what it
    feeds is printed)."""
    with FlightClient(url, name) as f:
        if drag_ff:
            print(f"{name}: drag fed forward {f.feed_drag_forward().as_dict()}", file=sys.stderr, flush=True)
        yield f


def fly_calm(
    url: str, name: str, which: tuple[str, ...], wind_params: dict | None = None, drag_ff: bool = False
) -> dict[str, mv.Track]:
    """Take off and fly the calm manoeuvres of ``which``; with ``wind_params`` (ArduCopter SITL) and
    ``wind`` in ``which``, then set them and fly the crosswind line in the same flight."""
    tracks: dict[str, mv.Track] = {}
    with client(url, name, drag_ff) as f:
        f.take_off()
        if "line" in which:
            tracks["line"] = f.fly(mv.line(1.0))
            tracks["stop"] = f.fly(mv.stream_stop(-1.0))
        if "step" in which:
            tracks["step"] = f.fly(mv.position_step(1.0))
        if "velocity" in which:
            tracks["velocity"] = f.fly(mv.velocity_only(1.0))
        if "curve" in which:
            tracks["curve"] = f.fly(mv.s_curve())
        if "wind" in which and wind_params is not None:
            for pname, value in wind_params.items():
                f.set_param(pname, value)
            tracks["wind"] = _fly_wind(f)
    return tracks


def _fly_wind(f: FlightClient) -> mv.Track:
    return f.fly(mv.line(-1.0), settle_s=8.0)  # 8 s for the integrators to settle in the wind


def fly_windy(url: str, name: str, drag_ff: bool = False) -> dict[str, mv.Track]:
    """Take off in the wind the vehicle was started with and fly the crosswind line."""
    with client(url, name, drag_ff) as f:
        f.take_off()
        return {"wind": _fly_wind(f)}


def wind_scenario(folder: Path) -> Path:
    """The paper scenario with a steady WIND_ENU (its vehicle 1 starts at the scenario's origin)."""
    doc = tomllib.loads(PAPER.read_text(encoding="utf-8"))
    doc["wind"] = {"steady_enu": list(WIND_ENU)}
    path = folder / "crosswind.toml"
    path.write_text(dump_scenario(doc, "the paper scenario in a steady crosswind (bench/fidelity.py)"))
    return path


@contextlib.contextmanager
def bundled(personality: str, speedup: float, controller: str | None, windy: bool) -> Iterator[str]:
    """``sitl-vehicle --personality P --speedup K [--controller C]`` (in the crosswind: ``--scenario``
    :func:`wind_scenario` ``--id 1``) on free ports; yields its URL; ended by pid."""
    args = ["--personality", personality, "--speedup", f"{speedup:g}"]
    if controller:
        args += ["--controller", controller]
    with tempfile.TemporaryDirectory(prefix="fidelity-") as tmp:
        if windy:
            args += ["--scenario", str(wind_scenario(Path(tmp))), "--id", "1"]
        with sitl_process(*args, tmp=Path(tmp)) as sp:
            yield f"tcp:127.0.0.1:{sp.port}"


def fly_bundled(
    personality: str, speedup: float, controller: str | None, which: tuple[str, ...], drag_ff: bool = False
) -> dict[str, mv.Track]:
    name = f"bundled {personality}"
    calm = tuple(w for w in which if w != "wind")
    tracks: dict[str, mv.Track] = {}
    if calm:
        with bundled(personality, speedup, controller, False) as url:
            tracks.update(fly_calm(url, name, calm, drag_ff=drag_ff))
    if "wind" in which:
        with bundled(personality, speedup, controller, True) as url:
            tracks.update(fly_windy(url, name, drag_ff))
    return tracks


def fly_real(
    pair: Pair,
    install: Path,
    speedup: float,
    which: tuple[str, ...],
    drag_ff: bool = False,
    logs_to: Path | None = None,
) -> dict[str, mv.Track]:
    """The manoeuvres of ``which`` on the real autopilot (its flight logs copied to ``logs_to``)."""
    wind = ARDUCOPTER_WIND if pair.kind == autopilot_sitl.ARDUCOPTER else None
    flown = which if wind is not None else tuple(w for w in which if w != "wind")
    with autopilot_instance(pair.kind, install, speedup, HOME, logs_to=logs_to) as url:
        return fly_calm(url, pair.real_name, flown, wind, drag_ff)


def values(tracks: dict[str, mv.Track], which: tuple[str, ...]) -> list[float]:
    """Every figure of FIGURES whose manoeuvre is in ``which`` (nan where its tracks are missing)."""
    out = []
    for fig in FIGURES:
        if fig.manoeuvre not in which:
            continue
        try:
            out.append(float(fig.get(tracks)))
        except KeyError:
            out.append(math.nan)
    return out


def _cell(x: float, unit: str, signed: bool = False) -> str:
    if not math.isfinite(x):
        return "n/a"
    return f"{x:+.3f} {unit}" if signed else f"{x:.3f} {unit}" if unit != "deg" else f"{x:.1f} deg"


def table(pair: Pair, which: tuple[str, ...], bundled_v: list[float], real_v: list[float] | None) -> str:
    """The markdown table of one pair: each figure, bundled and real, their ratio and the target."""
    figs = [f for f in FIGURES if f.manoeuvre in which]
    head = (
        f"| manoeuvre | figure | bundled `{pair.personality}` | {pair.real_name} | bundled / real | target |"
    )
    out = [head, "|---|---|---:|---:|---:|---|"]
    met = total = 0
    for k, fig in enumerate(figs):
        b = bundled_v[k]
        r = real_v[k] if real_v is not None else math.nan
        ok = mv.meets(b, r, fig.unit)
        if ok is not None:
            total += 1
            met += ok
        signed = "lag" in fig.label
        rat = mv.ratio(b, r)
        cells = (
            TITLES[fig.manoeuvre],
            fig.label,
            _cell(b, fig.unit, signed),
            _cell(r, fig.unit, signed),
            "n/a" if not math.isfinite(rat) else f"{rat:.2f}",
            "n/a" if ok is None else "met" if ok else "missed",
        )
        out.append("| " + " | ".join(cells) + " |")
    out.append(f"\n{met} of {total} figures within the target")
    return "\n".join(out)


def clock_note(name: str, tracks: dict[str, mv.Track], speedup: float) -> str:
    """The vehicle's lowest clock ratio over its manoeuvres, and any it left GUIDED / OFFBOARD in."""
    ratios = [mv.clock_ratio(t, speedup) for t in tracks.values()]
    low = min(ratios) if ratios else math.nan
    left = [f"{k} at {t.left_mode_at:.1f} s" for k, t in tracks.items() if mv.left_mode_while_streamed(t)]
    gaps = [f"{k} {mv.setpoint_gap(t):.2f} s" for k, t in tracks.items() if mv.setpoint_gap(t) > MAX_GAP_S]
    how = f"; LEFT GUIDED / OFFBOARD while streamed: {', '.join(left)} (rerun)" if left else ""
    how += f"; SETPOINT GAPS over {MAX_GAP_S:g} s: {', '.join(gaps)} (rerun)" if gaps else ""
    return f"{name}: speedup {speedup:g}, clock ratio min {low:.3f}{how}"


def _path(text: str) -> Path | None:
    """A path, or None for an empty one (no install)."""
    return Path(text) if text else None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", nargs="+", choices=tuple(PAIRS), default=list(PAIRS))
    ap.add_argument("--manoeuvres", nargs="+", choices=MANOEUVRES, default=list(MANOEUVRES))
    ap.add_argument("--arducopter-bin", type=_path, default=_path(os.environ.get("ETC_ARDUCOPTER", "")))
    ap.add_argument("--px4-dir", type=_path, default=_path(os.environ.get("ETC_PX4", "")))
    ap.add_argument("--arducopter-speedup", type=float, default=5.0)
    ap.add_argument("--px4-speedup", type=float, default=2.0)
    ap.add_argument("--bundled-speedup", type=float, default=None, help="default: its autopilot's speedup")
    ap.add_argument("--px4-controller", default=None, help="the bundled px4 personality's flight model")
    ap.add_argument("--drag-ff", action="store_true", help="feed the simulated drag forward, as the agent")
    ap.add_argument("--save", type=Path, default=None, help="write each vehicle's tracks as DIR/NAME.json")
    args = ap.parse_args(argv)
    which = tuple(m for m in MANOEUVRES if m in args.manoeuvres)
    load0 = os.getloadavg()
    out: list[str] = []
    for key in args.pairs:
        pair = PAIRS[key]
        install = args.arducopter_bin if pair.kind == autopilot_sitl.ARDUCOPTER else args.px4_dir
        speedup = args.arducopter_speedup if pair.kind == autopilot_sitl.ARDUCOPTER else args.px4_speedup
        k_bundled = args.bundled_speedup or speedup
        controller = args.px4_controller if key == "px4" else None
        b_tracks = fly_bundled(pair.personality, k_bundled, controller, which, args.drag_ff)
        notes = [clock_note(f"bundled {key}", b_tracks, k_bundled)]
        real_v = None
        r_tracks: dict[str, mv.Track] = {}
        if install is None:
            notes.append(f"{pair.real_name}: no install given (--arducopter-bin / --px4-dir)")
        else:
            px4_logs = args.save is not None and pair.kind == autopilot_sitl.PX4
            logs = args.save / "px4-logs" if px4_logs else None
            r_tracks = fly_real(pair, install, speedup, which, args.drag_ff, logs)
            real_v = values(r_tracks, which)
            notes.append(clock_note(pair.real_name, r_tracks, speedup))
            if pair.kind == autopilot_sitl.PX4 and "wind" in which:
                notes.append(f"{pair.real_name}, crosswind: n/a ({PX4_NO_WIND})")
        model = f", flight model `{controller}`" if controller else ", its default flight model"
        model += ", drag fed forward" if args.drag_ff else ""
        out.append(f"### bundled `--personality {key}`{model} against {pair.real_name}\n")
        out.append(table(pair, which, values(b_tracks, which), real_v))
        out.append("\n" + "; ".join(notes) + "\n")
        print(out[-2], out[-1], sep="\n", file=sys.stderr, flush=True)
        if args.save is not None:
            args.save.mkdir(parents=True, exist_ok=True)
            for name, tr in (("bundled-" + key, b_tracks), (pair.kind, r_tracks)):
                (args.save / f"{name}.json").write_text(json.dumps({k: asdict(t) for k, t in tr.items()}))
    load1 = os.getloadavg()
    print(f"load average {load0[0]:.1f} at the start, {load1[0]:.1f} at the end (1 min)\n")
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
