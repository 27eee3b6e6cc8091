"""The argparse value types the command lines share, and a parser that takes a negative first value as typed.

* :func:`positive`, :func:`nonneg`: a finite number > 0, >= 0.
* :class:`Triple`: three finite comma-separated numbers (``LAT,LON,ALT``, ``E,N,U``, ...).
* :class:`Triples`: one or more of them separated by '/' (a route: ``0,0,20/-40,60,30/0,120,25``).
* :class:`CliParser`: an :class:`argparse.ArgumentParser` whose every :class:`Triple` option takes a value
  that starts with '-' with or without ``=``: ``--origin -35.363261,149.165230,584`` and
  ``--origin=-35.363261,149.165230,584`` both parse.  A plain ArgumentParser takes a token starting with
  '-' for an option unless it is a plain negative number (``-5``, ``-.5``), so the first form fails with
  "expected one argument"; :func:`attach_dash_values` rewrites it into the second before parsing.

Every type raises :class:`argparse.ArgumentTypeError` naming the text and what was expected, so argparse
exits 2 with ``argument --origin: '1,2': expected LAT,LON,ALT (three numbers)``.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Collection, Sequence


def _number(text: str) -> float:
    """``float(text)``, nan when it is not a number (rejected with the non-finite ones)."""
    try:
        return float(text)
    except ValueError:
        return math.nan


def positive(text: str) -> float:
    """An argparse type: a finite number > 0."""
    v = _number(text)
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: expected a number > 0")
    return v


def nonneg(text: str) -> float:
    """An argparse type: a finite number >= 0."""
    v = _number(text)
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"{text!r}: expected a number >= 0")
    return v


class Triple:
    """An argparse type: three finite numbers separated by commas, e.g. ``-35.363261,149.165230,584``.

    ``label`` names the three in the error (``'1,2': expected LAT,LON,ALT (three numbers)``); use it as the
    option's metavar too.  :class:`CliParser` lets such an option's value start with '-'.
    """

    def __init__(self, label: str) -> None:
        self.label = label

    def __call__(self, text: str) -> tuple[float, float, float]:
        vals = tuple(_number(x) for x in text.split(","))
        if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
            raise argparse.ArgumentTypeError(f"{text!r}: expected {self.label} (three numbers)")
        return vals  # type: ignore[return-value]

    def __repr__(self) -> str:
        return f"Triple({self.label!r})"


class Triples(Triple):
    """An argparse type: one or more :class:`Triple` values separated by '/', e.g. ``0,0,20/-40,60,30``;
    a tuple of triples.  A :class:`Triple` itself, so that :class:`CliParser` lets its value start with
    '-'."""

    def __call__(self, text: str) -> tuple[tuple[float, float, float], ...]:  # type: ignore[override]
        try:
            return tuple(super(Triples, self).__call__(part) for part in text.split("/"))
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(
                f"{text!r}: expected {self.label}/{self.label}/... (three numbers each, '/' between points)"
            ) from None

    def __repr__(self) -> str:
        return f"Triples({self.label!r})"


def attach_dash_values(
    argv: Sequence[str], flags: Collection[str], options: Collection[str] = ()
) -> list[str]:
    """``argv`` with each ``FLAG VALUE`` pair, FLAG one of ``flags`` and VALUE starting with a single '-',
    joined into the one token ``FLAG=VALUE`` (which argparse reads as FLAG's value whatever VALUE is).

    VALUE stays a token of its own (so argparse reports FLAG's missing value) when it is one of ``options``
    (the parser's option strings: ``--origin --speedup 2``, ``--origin -h``) or starts with ``--`` (a long
    option, an abbreviation of one, the ``--`` separator).  Nothing after a ``--`` separator is touched (it
    is positional), and every other token is returned unchanged, in order.
    """
    out: list[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        if tok == "--":
            out.extend(argv[i:])
            break
        nxt = argv[i + 1] if i + 1 < len(argv) else ""
        if tok in flags and nxt.startswith("-") and not nxt.startswith("--") and nxt not in options:
            out.append(f"{tok}={nxt}")
            i += 2
        else:
            out.append(tok)
            i += 1
    return out


class CliParser(argparse.ArgumentParser):
    """An ArgumentParser whose options of a :class:`Triple` type take a value starting with '-' as typed:
    :meth:`parse_known_args` (and so :meth:`parse_args`) applies :func:`attach_dash_values` with those
    options' strings first.  Subparsers are CliParsers too (``add_subparsers`` makes them of the parser's
    class, and each rewrites the part of the command line it parses)."""

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        argv = sys.argv[1:] if args is None else list(args)
        flags = {s for a in self._actions if isinstance(a.type, Triple) for s in a.option_strings}
        if flags:
            argv = attach_dash_values(argv, flags, self._option_string_actions)
        return super().parse_known_args(argv, namespace)
