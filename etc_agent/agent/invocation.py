"""The ``etc-agent`` command line as data: what the launcher and a host's deployment file start an agent
with, written in one place.

:meth:`AgentInvocation.argv` gives the arguments (without the program) that ``etc-agent``'s parser
(:func:`etc_agent.agent.cli.build_parser`) reads back as the same values; a field left at its default is
not written, so the agent's own default applies.  ``--origin`` is written as ``--origin=LAT,LON,ALT``
because a latitude may be negative.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from network.tls import TlsFiles, tls_argv


@dataclass(frozen=True)
class AgentInvocation:
    scenario: Path
    vid: int
    mavlink: str
    zenoh: tuple[str, ...]
    log_dir: Path = Path(".")
    speedup: float = 1.0
    comm: str = "etc"
    rate_hz: float | None = None
    margin: float | None = None
    origin: tuple[float, float, float] | None = None
    refresh: float = 0.0
    feedforward: str = "pace"
    allow_non_loopback: bool = False
    fleet_key_file: Path | None = None
    signing_key_file: Path | None = None
    setup_signing: bool = False
    tls: TlsFiles | None = None
    clock_max_offset: float | None = None
    clock_source: str = "ntp"
    dry_run: bool = False
    log_level: str = "info"

    def argv(self) -> list[str]:
        argv = ["--scenario", str(self.scenario), "--id", str(self.vid), "--mavlink", self.mavlink]
        for ep in self.zenoh:
            argv += ["--zenoh", ep]
        if self.allow_non_loopback:
            argv.append("--allow-non-loopback")
        argv += ["--comm", self.comm, "--speedup", repr(self.speedup), "--log", str(self.log_dir)]
        if self.rate_hz is not None:
            argv += ["--rate", repr(self.rate_hz)]
        if self.margin is not None:
            argv += ["--margin", repr(self.margin)]
        if self.origin is not None:
            argv.append("--origin=" + ",".join(repr(x) for x in self.origin))
        if self.refresh > 0:
            argv += ["--refresh", repr(self.refresh)]
        if self.feedforward != "pace":
            argv += ["--feedforward", self.feedforward]
        if self.clock_max_offset is not None:
            argv += ["--clock-max-offset", repr(self.clock_max_offset), "--clock-source", self.clock_source]
        if self.fleet_key_file is not None:
            argv += ["--fleet-key-file", str(self.fleet_key_file)]
        if self.signing_key_file is not None:
            argv += ["--signing-key-file", str(self.signing_key_file)]
        if self.setup_signing:
            argv.append("--setup-signing")
        argv += tls_argv(self.tls)
        if self.dry_run:
            argv.append("--dry-run")
        if self.log_level != "info":
            argv += ["--log-level", self.log_level]
        return argv
