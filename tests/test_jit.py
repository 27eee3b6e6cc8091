"""The compiled kernels' cache key covers every module that defines one (network/jit.py)."""

from __future__ import annotations

import re
from pathlib import Path

from network.jit import KERNEL_MODULES

ROOT = Path(__file__).resolve().parents[1]


def test_every_module_with_a_kernel_is_in_the_cache_key():
    users = {
        p.relative_to(ROOT).as_posix()
        for pkg in ("etc_agent", "sitl_vehicle", "network")
        for p in (ROOT / pkg).rglob("*.py")
        if re.search(r"^@kernel\b", p.read_text(encoding="utf-8"), re.M)
    }
    assert users, "no kernels found"
    assert users <= set(KERNEL_MODULES), f"add to KERNEL_MODULES: {sorted(users - set(KERNEL_MODULES))}"
    assert all((ROOT / m).is_file() for m in KERNEL_MODULES)
