"""The ``--view`` and ``--view-linger`` flags of every command that serves the view (``etc-fleet run``,
``report``, ``start``), defined once."""

from __future__ import annotations

import argparse

from network.cli_args import nonneg


def add_view_arguments(p: argparse.ArgumentParser, what: str, note: str = "") -> None:
    p.add_argument("--view", action="store_true", help=f"serve {what} in the browser on 127.0.0.1{note}")
    p.add_argument(
        "--view-linger", type=nonneg, default=None, metavar="S", help="serve it S s after (default: Ctrl-C)"
    )
