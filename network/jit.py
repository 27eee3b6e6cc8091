"""The one way the project compiles its hot step functions: numba's ``njit``, cached on disk.

A function decorated with :func:`kernel` is ordinary Python that numba compiles to machine code on its
first call (IEEE arithmetic as written: no fast-math, so the compiled step gives the floats the
interpreter gives, up to the last bit of a few libm functions).  The vehicle cores and the coordination
law are written once this way: the process SITL and the agent call them for one vehicle, the in-process
fleet for N at a time, the same compiled code.

Compiling costs seconds, so the machine code is cached on disk and later processes load it (tens of
milliseconds).  numba invalidates its cache only when the file of the decorated function itself changes,
not the files of the kernels it calls; the cache here lives in a folder named by a digest of every
module in :data:`KERNEL_MODULES` (this one included), so a change to any kernel compiles them all anew.
A test holds the list to every module that uses :func:`kernel`.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numba

_ROOT = Path(__file__).resolve().parents[1]

#: Every module with a :func:`kernel`, relative to the repository root.
KERNEL_MODULES = (
    "network/jit.py",
    "network/topology/schedule.py",
    "etc_agent/coordination/estimator.py",
    "etc_agent/coordination/trigger.py",
    "etc_agent/coordination/law.py",
    "etc_agent/planning/bezier.py",
    "etc_agent/coordination/flow.py",
    "sitl_vehicle/dynamics/physics.py",
    "sitl_vehicle/dynamics/wind.py",
    "sitl_vehicle/dynamics/guided_psc.py",
    "sitl_vehicle/dynamics/px4_estimator.py",
    "sitl_vehicle/dynamics/px4_mpc.py",
    "sitl_vehicle/dynamics/controller.py",
    "sitl_vehicle/dynamics/vehicle.py",
)


def _cache_dir() -> str:
    """``$ETC_FLEET_JIT_CACHE`` or ``~/.cache/etc-fleet/jit`` (the temporary folder if neither can be
    made), then a folder per digest of the kernel modules."""
    digest = hashlib.sha256()
    for rel in KERNEL_MODULES:
        digest.update(rel.encode())
        digest.update((_ROOT / rel).read_bytes())
    base = os.environ.get("ETC_FLEET_JIT_CACHE") or str(Path.home() / ".cache" / "etc-fleet" / "jit")
    folder = Path(base) / digest.hexdigest()[:16]
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        folder = Path(tempfile.gettempdir()) / "etc-fleet-jit" / digest.hexdigest()[:16]
        folder.mkdir(parents=True, exist_ok=True)
    return str(folder)


numba.config.CACHE_DIR = _cache_dir()

F = TypeVar("F", bound=Callable)


def kernel(fn: F | None = None, *, inline: bool = False) -> F | Callable[[F], F]:
    """``fn`` compiled by numba (nopython, cached on disk, no fast-math); ``@kernel(inline=True)``: also
    compiled into every kernel that calls it (numba's ``inline="always"``), for a small function called
    in an inner loop, whose array arguments would otherwise be passed and reference-counted at each call
    (the same operations either way)."""
    options = {"cache": True, "nogil": True, **({"inline": "always"} if inline else {})}
    if fn is None:
        return lambda f: numba.njit(**options)(f)
    return numba.njit(**options)(fn)
