"""A sweep's points on a Dask distributed cluster (``etc-fleet sweep --scheduler tcp://HOST:PORT``)
instead of the local process pool.

The same function flies a point in a Dask worker as in a pool worker, on the same arguments (the scenario
document, the point, the settings), so a point gives the same row either way; the workers need this
project installed at the same version (``pip install -e '.[dask]'`` on every machine of the cluster).
Dask distributed is an optional extra (``[dask]``): it is imported only here, only when ``--scheduler``
is given, and its absence is a clear :class:`SchedulerError`, not an ImportError.

The client only connects out to the scheduler (it listens on nothing); a task that fails in the
cluster (a worker that cannot import the project, a worker lost more often than the scheduler retries)
is reported as that call's error text, and the other calls go on.
"""

from __future__ import annotations

import re
import traceback
from collections.abc import Callable, Iterator, Sequence
from typing import Any

#: What ``--scheduler`` takes: a Dask address with its protocol, host and port.
_ADDRESS = re.compile(r"(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):\d{1,5}")
#: How long the client tries to reach the scheduler before the sweep gives up (wall seconds).
CONNECT_TIMEOUT_S = 10.0


class SchedulerError(ValueError):
    """A bad ``--scheduler`` address, a scheduler that cannot be reached, or Dask not installed."""


def check_address(address: str) -> str:
    """``address`` if it reads as ``tcp://HOST:PORT`` (or ``tls://``), else :class:`SchedulerError`."""
    if not _ADDRESS.fullmatch(address):
        raise SchedulerError(
            f"--scheduler {address!r}: expected a Dask scheduler address tcp://HOST:PORT, "
            "e.g. tcp://127.0.0.1:8786"
        )
    return address


def _distributed():
    try:
        import distributed
    except ImportError:
        raise SchedulerError(
            "--scheduler needs Dask distributed, an optional extra: pip install -e '.[dask]' "
            "(or pip install distributed), here and on every worker"
        ) from None
    return distributed


def map_completed(
    address: str, fn: Callable[..., Any], calls: Sequence[tuple]
) -> Iterator[tuple[int, Any, str | None]]:
    """Connect to the scheduler at ``address`` and submit ``fn(*call)`` for every call; the iterator
    returned yields ``(index, result, None)`` or ``(index, None, error text)`` as each completes.  The
    connection and the submission happen before this returns (a scheduler that cannot be reached within
    :data:`CONNECT_TIMEOUT_S` is a :class:`SchedulerError`); stopping the
    iterator early (or Ctrl-C) cancels the calls not done and closes the client."""
    check_address(address)
    distributed = _distributed()
    try:
        client = distributed.Client(address, timeout=f"{CONNECT_TIMEOUT_S}s", set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise SchedulerError(f"--scheduler {address}: cannot reach the scheduler ({exc})") from None
    try:
        futures = [client.submit(fn, *call, pure=False) for call in calls]
    except BaseException:
        client.close()
        raise
    return _completed(distributed, client, futures)


def _completed(distributed, client, futures: list) -> Iterator[tuple[int, Any, str | None]]:
    index = {f.key: k for k, f in enumerate(futures)}
    try:
        for fut in distributed.as_completed(futures, loop=client.loop):
            k = index[fut.key]
            try:
                yield k, fut.result(), None
            except Exception:
                yield k, None, traceback.format_exc()
    finally:
        client.cancel([f for f in futures if not f.done()])
        client.close()
