"""The zenoh key layout of a fleet (docs/reference/wire.md), in one place.

``etc/<fleet>/tx/<id>`` agent to gate, ``etc/<fleet>/rx/<id>`` gate to agent, ``etc/<fleet>/alive/<id>``
liveliness tokens, ``etc/<fleet>/ready/<id>`` status reports, ``etc/<fleet>/mission`` the announcement,
``etc/<fleet>/log/<id>`` and ``etc/<fleet>/log/gate`` the agents' and the gate's log lines
(:mod:`network.log_stream`).
Ids are decimal integers 1..65535 without leading zeros.
"""

from __future__ import annotations

from dataclasses import dataclass

GATE_LOG = "gate"  # the gate's name under ``log/``


@dataclass(frozen=True)
class FleetKeys:
    fleet: str

    @property
    def root(self) -> str:
        return f"etc/{self.fleet}"

    @property
    def mission(self) -> str:
        return f"{self.root}/mission"

    def tx(self, i: int | str) -> str:
        return f"{self.root}/tx/{i}"

    def rx(self, i: int | str) -> str:
        return f"{self.root}/rx/{i}"

    def alive(self, i: int | str) -> str:
        return f"{self.root}/alive/{i}"

    def ready(self, i: int | str) -> str:
        return f"{self.root}/ready/{i}"

    def log(self, i: int | str) -> str:
        """An agent's log lines (``i`` its id), the gate's (``GATE_LOG``), or ``*`` for all."""
        return f"{self.root}/log/{i}"


def key_id(key: str, prefix: str) -> int | None:
    """The id at the end of ``<prefix>/<id>``, or None if ``key`` is not of that form."""
    if not key.startswith(prefix + "/"):
        return None
    tail = key[len(prefix) + 1 :]
    if not tail.isascii() or not tail.isdigit() or len(tail) > 5 or tail.startswith("0"):
        return None
    v = int(tail)
    return v if v <= 65535 else None
