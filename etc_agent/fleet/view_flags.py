"""The ``--view`` and ``--view-linger`` flags of every command that serves the view (``etc-fleet run``,
``report``, ``start``), defined once, and where in the run folder the live view's server logs."""

from __future__ import annotations

import argparse

from network.cli_args import nonneg

VIEW_LOG = "logs/view.log"  # in the run folder: the live view server's output


def add_view_arguments(p: argparse.ArgumentParser, what: str, note: str = "") -> None:
    p.add_argument("--view", action="store_true", help=f"serve {what} in the browser on 127.0.0.1{note}")
    p.add_argument(
        "--view-linger", type=nonneg, default=None, metavar="S", help="serve it S s after (default: Ctrl-C)"
    )
