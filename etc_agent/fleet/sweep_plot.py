"""``etc-fleet sweep-plot``: a sweep's figures against one of its parameters, with the spread over seeds.

    etc-fleet sweep-plot DIR --x FIELD --y FIGURE [--y FIGURE]... [--by FIELD]... [--png PATH]
                         [--logx] [--logy]

Reads ``DIR/sweep.json`` (:mod:`etc_agent.fleet.sweep`).  ``--x`` is a swept field (``--set``), ``seed``,
``comm`` or ``fault``; each ``--y`` is a row's column (``deliveries``, ``arrival_spread_s``, ``events.3``) or
a reduction over a per-vehicle figure: ``sum(events)``, ``mean(arrival_s)``, ``max(...)``, ``min(...)``.  Rows
are grouped into one line per value of the ``--by`` fields (default: every other parameter that varies across
the rows, ``comm`` and ``fault`` included); at each x the line goes through the mean over the seeds, the band
spans their minimum to maximum, and each seed's value is a dot.  A row where the figure is missing (a vehicle
that never arrived) is left out of its point.  Draws one panel per ``--y`` into ``--png`` (default
``DIR/sweep_<y>_vs_<x>.png``) and prints its path.  Exit 2 on a missing sweep or an unknown column, naming the
columns there are.

Pure: :func:`figure_value`, :func:`series`, :func:`default_by`; shell: :func:`plot`, :func:`run_plot`.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from etc_agent.fleet.sweep import POINT_COLUMNS, SweepError, columns, per_vehicle, read_sweep

REDUCTIONS = {
    "sum": sum,
    "mean": lambda xs: sum(xs) / len(xs),
    "max": max,
    "min": min,
}
_REDUCED = re.compile(r"(sum|mean|max|min)\(([^()]+)\)")


def _number(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return None
    return float(v)


def check_figure(rows: Sequence[dict], y: str) -> None:
    """Raise :class:`SweepError` unless ``y`` is a column of ``rows`` or a reduced per-vehicle figure."""
    cols = columns(rows)
    m = _REDUCED.fullmatch(y)
    if m is not None and f"{m.group(2)}.1" in cols:
        return
    if y in cols:
        return
    if f"{y}.1" in cols:
        raise SweepError(
            f"--y {y}: a per-vehicle figure; plot sum({y}), mean({y}), max({y}), min({y}) or {y}.1"
        )
    raise SweepError(f"--y {y}: no such column; the sweep has: {', '.join(cols)}")


def figure_value(row: dict, y: str) -> float | None:
    """The row's value of ``y`` (a column, or ``sum|mean|max|min(FIGURE)`` over a per-vehicle figure); None
    when it is missing or not a finite number (the reduction of a list with a missing entry too)."""
    m = _REDUCED.fullmatch(y)
    if m is not None:
        xs = [_number(v) for v in per_vehicle(row, m.group(2))]
        if not xs or any(x is None for x in xs):
            return None
        return float(REDUCTIONS[m.group(1)](xs))
    return _number(row.get(y))


def default_by(rows: Sequence[dict], fields: Sequence[str], x: str) -> list[str]:
    """The parameters other than ``x`` and ``seed`` that take more than one value across the rows."""
    out = []
    for f in [*fields, "comm", "fault"]:
        if f in (x, "seed"):
            continue
        if len({json.dumps(r.get(f), sort_keys=True) for r in rows}) > 1:
            out.append(f)
    return out


@dataclass(frozen=True)
class Stat:
    """One x of one line: the seeds' values of the figure, their mean, minimum and maximum."""

    x: Any
    values: tuple[float, ...]

    @property
    def mean(self) -> float:
        return sum(self.values) / len(self.values)

    @property
    def lo(self) -> float:
        return min(self.values)

    @property
    def hi(self) -> float:
        return max(self.values)


def _sort_key(v: Any) -> tuple:
    return (0, v, "") if _number(v) is not None else (1, 0.0, json.dumps(v, sort_keys=True))


def series(rows: Sequence[dict], x: str, y: str, by: Sequence[str]) -> dict[str, list[Stat]]:
    """Per line (label ``f=v, ...`` of the ``by`` fields, "" with none): one :class:`Stat` per x, in
    increasing x, over the rows' seeds; an x whose every value is missing is left out."""
    groups: dict[str, dict[str, tuple[Any, list[float]]]] = {}
    for r in rows:
        label = ", ".join(f"{f}={_text(r.get(f))}" for f in by)
        xs = groups.setdefault(label, {})
        xk = json.dumps(r.get(x), sort_keys=True)
        entry = xs.setdefault(xk, (r.get(x), []))
        v = figure_value(r, y)
        if v is not None:
            entry[1].append(v)
    out = {}
    for label, xs in groups.items():
        stats = [Stat(xv, tuple(vals)) for xv, vals in xs.values() if vals]
        out[label] = sorted(stats, key=lambda s: _sort_key(s.x))
    return out


def _text(v: Any) -> str:
    return v if isinstance(v, str) else json.dumps(v)


def default_png(out: Path, x: str, ys: Sequence[str]) -> Path:
    safe = lambda s: re.sub(r"[^A-Za-z0-9_.-]+", "_", s).strip("_")  # noqa: E731
    return Path(out) / f"sweep_{'_'.join(safe(y) for y in ys)}_vs_{safe(x)}.png"


def plot(
    rows: Sequence[dict],
    x: str,
    ys: Sequence[str],
    by: Sequence[str],
    png: Path,
    title: str = "",
    logx: bool = False,
    logy: bool = False,
) -> Path:
    """Draw each ``y`` against ``x`` (see the module docstring) into ``png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    numeric = all(_number(r.get(x)) is not None for r in rows)
    cats: list[str] = []
    if not numeric:
        cats = sorted({_text(r.get(x)) for r in rows})
    pos = (lambda v: float(v)) if numeric else (lambda v: float(cats.index(_text(v))))  # noqa: E731
    fig, axes = plt.subplots(1, len(ys), figsize=(5.2 * len(ys), 4.0), squeeze=False)
    for ax, y in zip(axes[0], ys, strict=True):
        for k, (label, stats) in enumerate(series(rows, x, y, by).items()):
            if not stats:
                continue
            c = f"C{k % 10}"
            px = [pos(s.x) for s in stats]
            ax.plot(px, [s.mean for s in stats], "o-", color=c, label=label or None, ms=4)
            if any(len(s.values) > 1 for s in stats):
                ax.fill_between(px, [s.lo for s in stats], [s.hi for s in stats], color=c, alpha=0.2, lw=0)
                for p, s in zip(px, stats, strict=True):
                    ax.plot([p] * len(s.values), s.values, ".", color=c, ms=3, alpha=0.6)
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        if not numeric:
            ax.set_xticks(range(len(cats)), cats)
        if logx and numeric:
            ax.set_xscale("log")
        if logy:
            ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
        if by:
            ax.legend(fontsize=7)
    seeds = len({json.dumps(r.get("seed")) for r in rows})
    fig.suptitle(f"{title} (mean over {seeds} seed(s), band: min-max)" if title else "")
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png


def add_plot_command(sub: argparse._SubParsersAction) -> None:
    """The ``sweep-plot`` subcommand (of ``etc-fleet``), on the subparsers ``sub``."""
    p = sub.add_parser("sweep-plot", help="draw a sweep's figures against a swept parameter")
    p.add_argument("dir", type=Path, help="the sweep's folder (sweep.json)")
    p.add_argument("--x", required=True, help="a swept field, seed, comm or fault")
    p.add_argument(
        "--y", action="append", required=True, help="a column, or sum|mean|max|min(FIGURE) (repeatable)"
    )
    p.add_argument("--by", action="append", default=None, help="one line per value of FIELD (repeatable)")
    p.add_argument("--png", type=Path, default=None, help="default DIR/sweep_<y>_vs_<x>.png")
    p.add_argument("--logx", action="store_true")
    p.add_argument("--logy", action="store_true")


def run_plot(args: argparse.Namespace) -> int:
    """``etc-fleet sweep-plot``: exit 0 with the PNG written, 2 on a bad folder or column."""
    try:
        data = read_sweep(args.dir)
        rows = data["rows"]
        if not rows:
            raise SweepError(f"{args.dir}: the sweep has no rows yet")
        fields = list(data.get("fields", []))
        params = [*POINT_COLUMNS, *fields]
        if args.x not in params:
            raise SweepError(f"--x {args.x}: not a parameter of the sweep (one of {', '.join(params)})")
        by = args.by if args.by is not None else default_by(rows, fields, args.x)
        for f in by:
            if f not in params or f == args.x:
                raise SweepError(f"--by {f}: not another parameter of the sweep (one of {', '.join(params)})")
        for y in args.y:
            check_figure(rows, y)
    except SweepError as exc:
        print(f"etc-fleet sweep-plot: {exc}", file=sys.stderr)
        return 2
    png = args.png or default_png(args.dir, args.x, args.y)
    settings = data.get("settings", {})
    title = f"{Path(str(data.get('scenario', ''))).name}, {settings.get('vehicles', '')} vehicles"
    print(plot(rows, args.x, args.y, by, png, title, args.logx, args.logy))
    return 0
