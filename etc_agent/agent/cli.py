"""``etc-agent``: one UAV's agent process.

    etc-agent --scenario FILE --id I --mavlink URL --zenoh ENDPOINT [--zenoh ENDPOINT ...]
              [--comm etc|periodic:HZ] [--speedup K] [--rate HZ] [--log DIR] [--origin LAT,LON,ALT]
              [--refresh S] [--rejoin] [--fleet-key-file PATH] [--signing-key-file PATH [--setup-signing]]
              [--tls-ca PEM --tls-cert PEM --tls-key PEM]
              [--clock-max-offset S [--clock-source ntp|gps|system]] [--vehicle-clock-min RATIO] [--dry-run]
              [--feedforward pace|full|none] [--arrival-timeout S]

Flight sequence (every timeout is in mission seconds, so it holds at any speedup):

1. connect to the autopilot, learn its kind from the HEARTBEAT (ArduCopter GUIDED / PX4 OFFBOARD), ask
   for telemetry, and place the vehicle's local NED origin in the scenario's ENU frame from its
   GPS_GLOBAL_ORIGIN (or HOME_POSITION);
2. switch to GUIDED / OFFBOARD (PX4: with setpoints already flowing), arm (retried while the autopilot
   says it is not ready), take off (ArduCopter: NAV_TAKEOFF; PX4: climb with setpoints), fly to the
   ready point (the initial position, or the start of the run-up when the trajectory starts at speed);
3. report ``ready`` on zenoh and wait for the fleet's start announcement (epoch, speedup);
4. fly: every tick (``--rate``, and at each instant an out-edge the latest sample is owed to becomes
   active) read telemetry and the packets that arrived, step the agent core, stream
   SET_POSITION_TARGET_LOCAL_NED (pos + vel + acc) and publish the samples; log everything;
5. after t_f plus ``--margin``: hold the final point and exit 0.  SIGTERM / Ctrl-C: log and exit cleanly.

Zenoh: the agent is a client of the fleet's router; every ``--zenoh`` endpoint is given to its session
(zenoh connects to the first that answers).  ``--fleet-key-file`` (:class:`network.auth.FleetSecret`): the
session logs in with the fleet's credentials and samples go out and are accepted only as authenticated
version 2 packets.  ``--signing-key-file``: MAVLink 2 signing on the vehicle link (the autopilot needs the
same key; ``--setup-signing`` first installs it on the autopilot with SETUP_SIGNING, see
:meth:`etc_agent.agent.vehicle_link.VehicleLink.setup_signing`).  ``--tls-ca/--tls-cert/--tls-key``
(:mod:`network.tls`): the session speaks zenoh TLS (``tls/`` endpoints) with this agent's certificate,
whose common name ``agent-<id>`` the router's access control knows it by.  A key, certificate or key file
that cannot be used is a one-line message and exit 2.

Clock: at step 3 the announcement's ``sent`` (the operator's wall time of sending) gives
``offset = wall at receipt - sent``, logged as info "clock offset" (``offset_s``).  With
``--clock-max-offset S`` the agent refuses to fly (exit 1) when
:func:`network.clock.clock_offset_problem`
finds ``|offset| > S``.  An announcement without ``sent`` is not judged.

``--dry-run``: step 1 only, then :func:`etc_agent.agent.preflight.preflight_report` on the telemetry: one
``CHECK <name>: ok`` or ``CHECK <name>: FAIL <problem>`` line per check and a ``PLAN`` line (ready point,
trajectory start, run-up) on stdout, a status report ``stopped`` ("dry run passed") or ``failed`` (the
problems) on zenoh, and exit 0 when every check passed, else 1.  It never changes mode, arms or takes off.

Faults: the vehicle link silent for ``--link-timeout`` mission s is logged ("vehicle link lost") and the
agent keeps coordinating on its last measurement without busy-waiting (the vehicle holds position on its
setpoint timeout); "vehicle link back" when telemetry returns (pymavlink's TCP autoreconnect).
The vehicle's clock (LOCAL_POSITION_NED ``time_boot_ms``, simulated time on a SITL) is checked against the
mission clock (:mod:`etc_agent.safety.vehicle_clock`): its pace is logged every ``CLOCK_LOG_S`` mission s
(info
"vehicle clock", ``ratio``), its lowest in the end record (``vehicle_clock_ratio_min``), and when it stays
below ``--vehicle-clock-min`` (0.9; 0 = never) for 3 mission s (a simulator slower than the speedup) the
agent holds its setpoint and fails, naming the speedup the machine holds.
``--rejoin`` (a restart mid-mission, by the launcher's ``--restart-agents``): skip steps 2-3 (the vehicle is
armed and flying in GUIDED / OFFBOARD, or held by PX4's offboard-loss failsafe, which a restart longer than
COM_OF_LOSS_T meets: then the agent streams its hold setpoint and takes the vehicle back into OFFBOARD;
a mode somebody commanded is refused), take the start announcement that is already out, and resume from
the vehicle's state (:mod:`etc_agent.coordination.rejoin`) with sequence numbers above the old life's.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import os
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn

import numpy as np
import zenoh
from pymavlink.dialects.v20 import common as mavlink

from etc_agent.agent.peer_link import PeerLink
from etc_agent.agent.preflight import dry_run_plan, preflight_report
from etc_agent.agent.vehicle_link import LinkError, VehicleLink, mavlink_url
from etc_agent.coordination.agent_core import AGENT_RATE_HZ, AgentCore, loop_period_s
from etc_agent.coordination.rehearsal import rehearse
from etc_agent.coordination.rejoin import project_on_path, rate_along_path, rejoin_seq_base
from etc_agent.coordination.setpoint_limits import (
    FEEDFORWARD_MODES,
    drag_param_names,
    param_names,
)
from etc_agent.records.agent_log import AgentLog, EndRecord, InfoRecord, PreRecord, RxRecord
from etc_agent.safety.mission_area import area_problems
from etc_agent.safety.prestart import level_leg, own_route, route, route_problems, shares_home, waiting_for
from etc_agent.safety.vehicle_clock import PaceConfig, VehiclePace
from network import diagnostics
from network.auth import FleetSecret, client_auth, packet_key, read_key_file
from network.cli_args import CliParser, Triple, nonneg, positive
from network.clock import CLOCK_SOURCES, ClockPart, clock_offset_problem
from network.geo import LocalFrame
from network.mission import MissionAnnouncement
from network.scenario import Scenario, load_scenario
from network.tls import add_tls_arguments, tls_from_args
from network.zenoh_config import EndpointError, ZenohSettings, parse_endpoint

#: Mission seconds after t_f an agent keeps flying, waiting for its vehicle to cross the arrival plane.
ARRIVAL_TIMEOUT_S = 30.0
#: Mission seconds an agent waits for its peers' homes before it takes its turn (a peer not heard of by
#: then has not reached its vehicle: it will see this vehicle's home and wait for it if they share one).
HOME_WAIT_S = 10.0
#: Mission seconds between two "vehicle clock" records.
CLOCK_LOG_S = 5.0


class AgentError(RuntimeError):
    """A failure the agent reports in one line and exits non-zero for."""


def build_parser() -> argparse.ArgumentParser:
    p = CliParser(prog="etc-agent", description="One UAV's event-triggered coordination agent.")
    p.add_argument("--scenario", required=True, help="scenario file (TOML)")
    p.add_argument("--id", type=int, required=True, help="this vehicle's id in the scenario")
    p.add_argument("--mavlink", required=True, help="tcp:HOST:PORT, udpin:HOST:PORT or serial:DEV:BAUD")
    p.add_argument(
        "--zenoh",
        action="append",
        required=True,
        help="the fleet router's endpoint, e.g. tcp/127.0.0.1:7447 (repeatable: every one is tried)",
    )
    p.add_argument("--allow-non-loopback", action="store_true", help="allow a zenoh endpoint on another host")
    p.add_argument("--comm", default="etc", help="etc (default) or periodic:HZ (continuous baseline)")
    p.add_argument("--speedup", type=positive, default=1.0, help="mission seconds per wall second")
    p.add_argument(
        "--rate",
        type=positive,
        default=AGENT_RATE_HZ,
        help="loop rate in mission Hz (at least a periodic comm rate)",
    )
    p.add_argument("--margin", type=float, default=2.0, help="mission seconds to fly on after t_f")
    p.add_argument(
        "--feedforward",
        choices=FEEDFORWARD_MODES,
        default="pace",
        help="what of the law's gamma'' the acceleration setpoint feeds forward (pace: without alpha)",
    )
    p.add_argument(
        "--arrival-timeout",
        type=positive,
        default=ARRIVAL_TIMEOUT_S,
        help="mission s after t_f to wait for the vehicle to cross the arrival plane (then exit)",
    )
    p.add_argument(
        "--origin",
        type=Triple("LAT,LON,ALT"),
        default=None,
        metavar="LAT,LON,ALT",
        help="override the scenario's geodetic origin",
    )
    p.add_argument("--log", default=".", help="directory for agent_<id>.jsonl")
    p.add_argument("--ready-tol", type=positive, default=0.5, help="metres from the ready point to be ready")
    p.add_argument("--start-timeout", type=positive, default=600.0, help="mission s to wait for the start")
    p.add_argument("--link-timeout", type=positive, default=1.0, help="mission s of silence = link lost")
    p.add_argument(
        "--vehicle-clock-min",
        type=nonneg,
        default=PaceConfig.min_ratio,
        metavar="RATIO",
        help="fail when the vehicle's clock runs slower than RATIO x the mission clock (0 = never)",
    )
    p.add_argument(
        "--refresh",
        type=nonneg,
        default=0.0,
        help="robust mode: resend the latest sample on an active out-edge S s after its last send (0: off)",
    )
    p.add_argument(
        "--rejoin", action="store_true", help="restart mid-mission: resume from the vehicle's state"
    )
    p.add_argument("--fleet-key-file", type=Path, help="fleet key: zenoh credentials and packet MACs")
    p.add_argument("--signing-key-file", type=Path, help="MAVLink 2 signing key of the vehicle link")
    p.add_argument(
        "--setup-signing",
        action="store_true",
        help="install the signing key on the autopilot (SETUP_SIGNING) before signing the link",
    )
    add_tls_arguments(p, "this agent (common name agent-<id>)")
    p.add_argument(
        "--clock-max-offset",
        type=positive,
        default=None,
        metavar="S",
        help="refuse to fly when the announcement's clock offset exceeds S wall seconds",
    )
    p.add_argument(
        "--clock-source", choices=CLOCK_SOURCES, default="ntp", help="what keeps this host's clock (advice)"
    )
    p.add_argument(
        "--dry-run", action="store_true", help="connect, check and plan; never change mode or arm (exit 0/1)"
    )
    diagnostics.add_log_level(p)
    return p


class Agent:
    """The shell around :class:`AgentCore`: vehicle link, peer link, clock, log."""

    def __init__(self, args: argparse.Namespace, scenario: Scenario) -> None:
        self.args = args
        self.sc = scenario
        self.vid = args.id
        self.origin = args.origin or scenario.origin
        self.core = AgentCore(
            scenario, args.id, args.comm, refresh_s=args.refresh, feedforward=args.feedforward
        )
        self.log = AgentLog(Path(args.log) / f"agent_{args.id}.jsonl")
        self.logger = logging.getLogger(f"etc.agent.{args.id}")
        self.frame: LocalFrame | None = None
        self.t_mission: float | None = None
        self._pre_at = 0.0  # wall time of the last "pre" record
        self._ground_z: float | None = None  # local NED z of the vehicle on the ground
        self.pace = VehiclePace(PaceConfig(min_ratio=args.vehicle_clock_min))
        self._next_clock_log = -float("inf")
        self.regain_guided = False  # rejoining a vehicle PX4's offboard-loss failsafe holds

    def wall(self, mission_s: float) -> float:
        return mission_s / self.args.speedup

    def info(self, msg: str, **kw: object) -> None:
        """An info record in the agent log (the data) and the same line as a diagnostic."""
        self.log.record(InfoRecord(t=self.t_mission, msg=msg, extra=kw))
        self.logger.info(msg)

    # -- 1-2: preflight -----------------------------------------------------------------------------
    def connect(self, veh: VehicleLink, rejoin: bool = False) -> None:
        """Step 1: the autopilot, its telemetry, the local frame, its limits, drag and lead.  Rejoining
        (``--rejoin``) the vehicle flies on its last setpoint meanwhile, so its limits get 1 mission s
        instead of 5, and it must already be armed and in GUIDED / OFFBOARD, or held by PX4's
        offboard-loss failsafe (taken back into OFFBOARD by :meth:`resume`)."""
        kind = veh.connect(self.wall(60.0))
        how = "rejoining: connected" if rejoin else "connected"
        self.info(f"{how} to {kind.name} system {veh.target_system} at {veh.url}")
        veh.request_streams()
        self.wait_origin(veh)
        geo = veh.tm.origin or veh.tm.home
        self.frame = LocalFrame.from_geodetic(*geo, self.origin)
        self.info("local origin placed", origin_geo=list(geo), origin_enu=self.frame.origin_enu.tolist())
        self.read_limits(veh, timeout_mission=1.0 if rejoin else 5.0)
        if rejoin:
            self.check_rejoinable(veh)

    def check_rejoinable(self, veh: VehicleLink) -> None:
        """A rejoin takes over an armed vehicle in GUIDED / OFFBOARD, or one PX4's offboard-loss failsafe
        holds (``self.regain_guided``); a vehicle on the ground, disarmed or in a mode somebody chose is
        refused."""
        tm, kind = veh.tm, veh.kind
        self.regain_guided = False
        if tm.armed and veh.in_guided():
            return
        on_ground = tm.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
        if tm.armed and not on_ground and kind.held_by_signal_loss(tm.custom_mode, tm.system_status):
            self.regain_guided = True
            self.info(
                f"rejoining: the vehicle holds in {kind.mode_name(tm.custom_mode)} on PX4's offboard-loss "
                "failsafe (CRITICAL): taking it back into OFFBOARD"
            )
            return
        state = f"{'armed' if tm.armed else 'disarmed'}, {kind.mode_name(tm.custom_mode)}"
        raise AgentError(
            "cannot rejoin: the vehicle is not armed and flying in GUIDED / OFFBOARD, nor held by PX4's "
            f"offboard-loss failsafe ({state}, system status {tm.system_status})"
        )

    def wait_origin(self, veh: VehicleLink) -> None:
        """Wait (120 mission s: ArduCopter sets its EKF origin some 20-40 simulated s after boot) for a
        local position and the origin, asking for the origin again every 2 mission s."""
        asked = [time.monotonic()]

        def ask_again() -> None:
            if time.monotonic() - asked[0] > self.wall(2.0):
                asked[0] = time.monotonic()
                veh.request_origin()

        veh.wait(
            lambda: veh.tm.pos_ned is not None and (veh.tm.origin or veh.tm.home) is not None,
            self.wall(120.0),
            "LOCAL_POSITION_NED and GPS_GLOBAL_ORIGIN / HOME_POSITION",
            every=ask_again,
        )

    def read_limits(self, veh: VehicleLink, timeout_mission: float = 5.0) -> None:
        """Fit the setpoints to the autopilot from its parameters
        (:meth:`etc_agent.coordination.agent_core.AgentCore.fit_autopilot`: its own limits, the drag of
        the airframe it simulates, if it names one, and the lead measured for its kind); a parameter the
        autopilot does not have costs the whole timeout (nothing answers it: 1 mission s for the
        drag's, which only a simulator has)."""
        got = veh.read_params(param_names(veh.kind.name), self.wall(timeout_mission))
        names = drag_param_names(veh.kind.name)
        if names:
            got.update(veh.read_params(names, self.wall(1.0)))
        self.core.fit_autopilot(veh.kind.name, got)
        self.info(
            "setpoint limits",
            autopilot_params=got,
            limits=self.core.limits.as_dict(),
            drag=self.core.drag.as_dict(),
        )

    def preflight(self, veh: VehicleLink, peer: PeerLink) -> None:
        self.connect(veh)
        problems = area_problems(
            self.frame.origin_enu, self.core.runup.ready_point, self.core.path, self.sc.t_f, self.sc.limits
        )
        if problems:
            raise AgentError("refusing to arm: " + "; ".join(problems))
        shared = self.sequence_takeoff(veh, peer)
        kind = veh.kind

        def hold_here() -> None:
            # where the vehicle's estimate puts it now: before its estimator has converged (PX4's walks
            # by tens of metres until it takes the GPS in, then jumps back) an earlier position is wrong
            veh.send_setpoint(veh.tm.pos_ned.copy())
            self.log_pre(veh)

        self.enter_guided(veh, hold_here, stream_mission_s=1.0, timeout_mission=60.0)
        self._retry(
            "arming",
            veh,
            lambda: veh.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0),
            hold_here,
            lambda: veh.tm.armed,
            timeout_mission=120.0,
        )
        self.info("armed")
        here = veh.tm.pos_ned.copy()  # armed: the autopilot trusts its position estimate
        ready_ned = self.frame.position_to_ned(self.core.runup.ready_point)
        if not shared:  # a home of its own: up, then level to the ready point
            _, up, _ = own_route(self.frame.position_to_enu(here), self.core.runup.ready_point)
            legs = [(self.frame.position_to_ned(up), "takeoff altitude", 1.0)]
        else:  # a shared home: a low take-off, level to below the ready point, up onto it
            up, below_ready, _ = route(self.frame.position_to_enu(here), self.core.runup.ready_point)
            legs = [
                (self.frame.position_to_ned(up), "the low transit height", 0.5),
                (self.frame.position_to_ned(below_ready), "below the ready point", 1.0),
            ]
        legs.append((ready_ned, "the ready point", self.args.ready_tol))
        if kind.takeoff_by_command:
            alt = float(-legs[0][0][2])
            res = veh.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt)
            if res != mavlink.MAV_RESULT_ACCEPTED:
                raise AgentError(f"takeoff to {alt:.1f} m refused (MAV_RESULT {res})")
        for k, (target, what, tol) in enumerate(legs):
            self._fly_to(veh, target, what, tol=tol, keep_sending=k > 0 or not kind.takeoff_by_command)

    def sequence_takeoff(self, veh: VehicleLink, peer: PeerLink) -> bool:
        """The pre-start sequence of vehicles that share a home (:mod:`etc_agent.safety.prestart`): report
        this
        vehicle's home, learn the peers', and when another vehicle shares it wait until every vehicle
        before this one in the order is at its ready point; True if it shares its home."""
        home = tuple(float(x) for x in self.frame.origin_enu)
        peer.report("starting", home, detail="home")
        ready = {v.id: AgentCore(self.sc, v.id).runup.ready_point for v in self.sc.vehicles}
        sep = self.sc.limits.min_separation_m
        flown = ("ready", "running", "arrived")
        deadline = time.monotonic() + self.wall(self.args.start_timeout)
        homes: dict[int, tuple[float, float, float]] = {self.vid: home}

        def await_peers(what: str, done) -> dict:
            while True:
                st = peer.peer_statuses()
                if done(st):
                    return st
                gone = [j for j, s in st.items() if s.state in ("failed", "stopped")]
                if gone:
                    raise AgentError(f"vehicles {gone} failed or stopped while this one waited for {what}")
                if time.monotonic() > deadline:
                    raise AgentError(f"{what}: not within {self.args.start_timeout:.0f} mission s")
                veh.poll()
                self.log_pre(veh)
                time.sleep(min(0.05, self.wall(0.1)))

        def all_homes(st: dict) -> bool:
            for j, s in st.items():
                if s.state == "starting" and s.position_enu is not None:
                    homes[j] = s.position_enu
            return all(j in homes or (j in st and st[j].state in flown) for j in self.sc.ids)

        t_homes = time.monotonic() + self.wall(HOME_WAIT_S)

        def homes_or_late(st: dict) -> bool:
            return all_homes(st) or time.monotonic() > t_homes

        await_peers("every vehicle's home", homes_or_late)
        unheard = [j for j in self.sc.ids if j not in homes]
        if unheard:
            self.info(f"no home heard from vehicles {unheard} within {HOME_WAIT_S:.0f} mission s")
        sharing = [j for j in homes if j != self.vid and shares_home(homes[j], home, sep)]
        if not sharing:
            return False
        before = waiting_for(self.vid, ready, homes, sep)
        for problem in route_problems(home, ready, sep):
            self.info(f"warning: {problem}: the shared-home sequence cannot keep {sep:.0f} m there")
        self.info("shared home: taking off in turn", shares_with=sharing, waits_for=before)
        await_peers(
            f"vehicles {before} to reach their ready points",
            lambda st: all(j in st and st[j].state in flown for j in before),
        )
        return True

    def log_pre(self, veh: VehicleLink) -> None:
        """Before the start, at most every 0.2 wall s: the vehicle's position (ENU), its height above
        where it stood when first seen and whether it flies (the autopilot's landed state, or else that
        height above 1 m: an EKF's altitude on the ground may drift by more), stamped with the wall time
        (the summary's closest approach before the start)."""
        now = time.time()
        if veh.tm.pos_ned is None or self.frame is None or now - self._pre_at < 0.2:
            return
        self._pre_at = now
        if self._ground_z is None:  # the first position: on the ground (the agent arms it itself)
            self._ground_z = float(veh.tm.pos_ned[2])
        pos = self.frame.position_to_enu(veh.tm.pos_ned)
        h = self._ground_z - float(veh.tm.pos_ned[2])
        landed = veh.tm.landed_state  # EXTENDED_SYS_STATE's MAV_LANDED_STATE, 0 when not reported
        airborne = (
            mavlink.MAV_LANDED_STATE_IN_AIR,
            mavlink.MAV_LANDED_STATE_TAKEOFF,
            mavlink.MAV_LANDED_STATE_LANDING,
        )
        air = landed in airborne if landed else h > 1.0
        self.log.record(PreRecord(wall=now, pos=tuple(float(x) for x in pos), h=h, air=air))

    def enter_guided(
        self, veh: VehicleLink, keepalive: Callable[[], None], stream_mission_s: float, timeout_mission: float
    ) -> None:
        """Switch to GUIDED / OFFBOARD, calling ``keepalive`` (a hold setpoint) meanwhile; PX4 takes
        OFFBOARD only with setpoints already flowing, so they flow ``stream_mission_s`` first."""
        kind = veh.kind
        if kind.setpoints_before_mode:
            t_end = time.monotonic() + self.wall(stream_mission_s)
            veh.wait(lambda: time.monotonic() > t_end, self.wall(5.0), "setpoints flowing", every=keepalive)
        self._retry(
            "mode " + ("GUIDED" if kind.takeoff_by_command else "OFFBOARD"),
            veh,
            lambda: veh.set_mode(kind.guided),
            keepalive,
            veh.in_guided,
            timeout_mission=timeout_mission,
        )

    def _retry(self, what, veh, attempt, keepalive, done, timeout_mission: float = 60.0) -> None:
        deadline = time.monotonic() + self.wall(timeout_mission)
        while True:
            res = attempt()
            if res == mavlink.MAV_RESULT_ACCEPTED:
                try:
                    veh.wait(done, self.wall(5.0), what, every=keepalive)
                    return
                except LinkError:
                    pass
            if time.monotonic() > deadline:
                why = f" ({veh.statustext[-1]})" if veh.statustext else ""
                raise AgentError(f"{what} refused for {timeout_mission:.0f} mission s{why}")
            t_next = time.monotonic() + self.wall(1.0)
            while time.monotonic() < t_next:
                veh.poll()
                keepalive()
                time.sleep(min(0.05, self.wall(0.1)))

    def _fly_to(self, veh: VehicleLink, target_ned: np.ndarray, what: str, tol: float, keep_sending=True):
        """Fly to ``target_ned`` and wait there: as a position target, or a level leg on an autopilot that
        needs it (``paced_level_legs``) at the pace of :func:`etc_agent.safety.prestart.level_leg`
        (position and velocity streamed)."""

        def near() -> bool:
            p, v = veh.tm.pos_ned, veh.tm.vel_ned
            return p is not None and np.linalg.norm(p - target_ned) < tol and np.linalg.norm(v) < 0.5

        start = veh.tm.pos_ned.copy()
        step = target_ned - start
        horizontal = float(np.hypot(step[0], step[1])) > abs(float(step[2]))
        level = keep_sending and veh.kind.paced_level_legs and horizontal
        t0 = time.monotonic()

        def send() -> None:
            if level:
                pos, vel = level_leg(start, target_ned, (time.monotonic() - t0) * self.args.speedup)
                veh.send_setpoint(pos, vel)
            elif keep_sending:
                veh.send_setpoint(target_ned)
            self.log_pre(veh)

        veh.wait(near, self.wall(120.0), what, every=send)
        self.info(f"reached {what}", pos_ned=veh.tm.pos_ned.tolist())

    # -- dry run ------------------------------------------------------------------------------------
    def dry_run(self, veh: VehicleLink) -> list[str]:
        """Step 1, the preflight checks and the plan, printed (see the module doc); returns the problems.
        Sends nothing that changes the vehicle's mode or arms it."""
        try:
            self.connect(veh)
        except LinkError as exc:
            if veh.kind is None:
                raise  # no autopilot at all: nothing to check
            self.info(f"dry run: {exc}")  # the checks below name what is missing
        veh.poll()
        report = preflight_report(veh.tm, self.sc, self.vid, origin=self.args.origin)
        for name, problem in report:
            print(f"CHECK {name}: {'ok' if problem is None else 'FAIL ' + problem}", flush=True)
            extra = {"name": name, "ok": problem is None, "problem": problem or ""}
            self.log.record(InfoRecord(t=None, msg="preflight check", extra=extra))
        plan = dry_run_plan(self.sc, self.vid, self.frame, veh.tm.pos_ned)
        print("PLAN " + json.dumps(plan), flush=True)
        self.info("dry run plan", **plan)
        problems = [p for _, p in report if p is not None]
        verdict = "PASS" if not problems else f"FAIL ({len(problems)} of {len(report)} checks failed)"
        print(f"DRY-RUN {verdict}", flush=True)
        return problems

    def rehearse(self) -> None:
        """Load every kernel the tick calls now, not in flight (:mod:`etc_agent.coordination.rehearsal`)."""
        t0 = time.monotonic()
        rehearse(self.sc)
        self.info("tick rehearsed", wall_s=round(time.monotonic() - t0, 3))

    # -- rejoining ---------------------------------------------------------------------------------
    def resume(self, veh: VehicleLink, peer: PeerLink) -> MissionAnnouncement:
        """Take the start announcement (already out: PeerLink queries it) and reset the coordination to
        the vehicle's state now."""
        here = veh.tm.pos_ned.copy()
        veh.send_setpoint(here)  # the vehicle coasts on its last setpoint until it hears this
        if self.regain_guided:
            self.enter_guided(veh, lambda: veh.send_setpoint(here), stream_mission_s=0.5, timeout_mission=5.0)
            self.info("rejoining: back in OFFBOARD")
        self.rehearse()
        deadline = time.monotonic() + self.wall(self.args.start_timeout)
        m = None
        while m is None:
            m = peer.wait_mission(0.1)
            veh.poll()
            veh.send_setpoint(here)
            if time.monotonic() > deadline:
                raise AgentError(
                    f"rejoining: no start announcement within {self.args.start_timeout} mission s"
                )
        veh.poll()
        now = m.clock().now()
        pos = self.frame.position_to_enu(veh.tm.pos_ned)
        vel = self.frame.vector_to_enu(veh.tm.vel_ned)
        core = self.core
        if now < 0.0:
            raise AgentError(
                f"rejoining before the mission started (t = {now:.2f} s): restart without --rejoin"
            )
        g = project_on_path(core.path, pos, now, self.sc.t_f)
        gd = rate_along_path(core.vel_path, g, vel)
        seq = rejoin_seq_base(now)
        core.coord.reset_to(now, g, gd, seq)
        self.t_mission = now
        self.info("rejoined", gamma=g, gamma_dot=gd, seq_base=seq, pos=[float(x) for x in pos])
        self.log.sample(core.coord.own)  # the new life's first sample (seq_base + 1), taken at t = now
        return m

    # -- 3-5: the mission ---------------------------------------------------------------------------
    def wait_start(self, veh: VehicleLink, peer: PeerLink) -> MissionAnnouncement:
        ready_ned = self.frame.position_to_ned(self.core.runup.ready_point)
        pos = self.frame.position_to_enu(veh.tm.pos_ned)
        peer.report("ready", tuple(float(x) for x in pos), detail=f"{veh.kind.name} sys {veh.target_system}")
        self.info("ready; waiting for the start")
        deadline = time.monotonic() + self.wall(self.args.start_timeout)
        while True:
            m = peer.wait_mission(0.1)
            veh.poll()
            veh.send_setpoint(ready_ned)
            self.log_pre(veh)
            if m is not None:
                received = peer.wait_timed_start(0.2) if m.sent is not None else None  # the live put
                self.check_clock(m, received)
                if abs(m.speedup - self.args.speedup) > 1e-9:
                    raise AgentError(
                        f"the fleet announced speedup {m.speedup}, this agent runs {self.args.speedup}"
                    )
                if abs(m.t_f - self.sc.t_f) > 1e-9:
                    raise AgentError(f"the fleet announced t_f {m.t_f}, the scenario says {self.sc.t_f}")
                return m
            if peer.aborted() is not None:
                raise AgentError(f"the fleet was aborted before the start: {peer.aborted().reason}")
            if time.monotonic() > deadline:
                raise AgentError(f"no start announcement within {self.args.start_timeout} mission s")

    def check_clock(self, m: MissionAnnouncement, received_wall: float | None) -> None:
        """Log the announcement's clock offset and, with ``--clock-max-offset``, refuse to fly when it is
        too large (AgentError).  Nothing to measure without ``sent``, nor when the start came as a reply
        to a query (``received_wall`` None: it may have been sent long before)."""
        if m.sent is None:
            return
        if received_wall is None:
            self.info("clock offset not measured: the start came as a reply to a query")
            return
        self.info("clock offset", offset_s=received_wall - m.sent)
        if self.args.clock_max_offset is None:
            return
        clock = ClockPart(self.args.clock_source, self.args.clock_max_offset)
        problem = clock_offset_problem(received_wall, m.sent, clock)
        if problem is not None:
            raise AgentError(f"refusing to fly: {problem}")

    def fly(self, veh: VehicleLink, peer: PeerLink, m: MissionAnnouncement) -> None:
        clock = m.clock()
        core, frame, log = self.core, self.frame, self.log
        period = loop_period_s(core.coord.cfg.trigger, self.args.rate)
        t_stop = self.sc.t_f + self.args.margin
        t_give_up = self.sc.t_f + max(self.args.margin, self.args.arrival_timeout)
        arrival_point, arrival_normal = core.arrival_plane()
        crossed = False
        link_lost = False
        reported = "ready"
        self.info("start announced", epoch=m.epoch, speedup=m.speedup)
        k = int(np.floor(clock.now() / period))
        while True:
            now = clock.now()
            self.t_mission = now
            veh.poll()
            silent = veh.silent_for()
            if silent > self.wall(self.args.link_timeout) and not link_lost:
                link_lost = True
                self.info("vehicle link lost", silent_wall_s=silent)
            elif link_lost and silent < self.wall(self.args.link_timeout):
                link_lost = False
                self.info("vehicle link back")
            for pkt in peer.drain():
                s = core.use(pkt)
                if s is not None:
                    log.record(RxRecord(t=now, sender=s.sender, seq=s.seq, t_k=s.t_k, resend=int(pkt.kind)))
            pos = frame.position_to_enu(veh.tm.pos_ned)
            vel = frame.vector_to_enu(veh.tm.vel_ned)
            # the telemetry is as old as the time since it arrived: the coordinator extrapolates from then
            t_meas = now - (time.monotonic() - veh.tm.pos_at) * self.args.speedup
            self.check_vehicle_clock(veh, now, t_meas)
            out = core.step(now, pos, vel, t_meas)
            sp = out.setpoint
            veh.send_setpoint(
                frame.position_to_ned(sp.pos), frame.vector_to_ned(sp.vel), frame.vector_to_ned(sp.acc)
            )
            for p in out.sent:
                peer.publish(p)
            log.tick(core, now, pos, out)
            if now >= 0.0:
                state = "arrived" if core.coord.arrived else "running"
                if state != reported:
                    peer.report(state, tuple(float(x) for x in pos))
                    reported = state
            crossed = crossed or now >= 0.0 and float((pos - arrival_point) @ arrival_normal) >= -1e-3
            if now >= t_stop and crossed:
                break
            if now >= t_give_up:
                self.info(
                    f"not across the arrival plane {self.args.arrival_timeout:.0f} mission s after t_f: "
                    "giving up",
                    pos=[float(x) for x in pos],
                )
                break
            if peer.aborted() is not None:
                self.info(f"aborted by the fleet: {peer.aborted().reason}")
                break
            k = max(k + 1, int(np.floor(now / period)) + 1)
            t_next = min(k * period, core.coord.next_deadline()) if now >= 0 else k * period
            clock.sleep_until(t_next)
        veh.send_setpoint(frame.position_to_ned(core.setpoint().pos))

    def check_vehicle_clock(self, veh: VehicleLink, now: float, t_meas: float) -> None:
        """Feed the newest LOCAL_POSITION_NED's ``time_boot_ms`` (received at mission time ``t_meas``) to
        the pace monitor; log its ratio every ``CLOCK_LOG_S`` mission s and each reset of the vehicle's
        clock.  When the vehicle is behind: hold the current setpoint and raise AgentError."""
        pace = self.pace
        if veh.tm.pos_boot_ms is None:
            return
        resets = pace.resets
        if not pace.step(veh.tm.pos_boot_ms / 1000.0, t_meas):
            return
        if pace.resets != resets:
            self.info("vehicle clock reset (reboot or wrap): its window restarts", resets=pace.resets)
        if pace.ratio is not None and now >= self._next_clock_log:
            self._next_clock_log = now + CLOCK_LOG_S
            extra = {"ratio": pace.ratio, "lowest": pace.lowest}
            self.log.record(InfoRecord(t=now, msg="vehicle clock", extra=extra))
        if pace.behind:
            veh.send_setpoint(self.frame.position_to_ned(self.core.setpoint(now).pos))
            k = self.args.speedup
            held = math.floor(10.0 * k * pace.ratio + 1e-6) / 10.0
            raise AgentError(
                f"the vehicle's clock runs at {pace.ratio:.2f} x the mission clock (below "
                f"{pace.cfg.min_ratio:g} for {pace.cfg.hold_s:g} mission s; speedup {k:g}): "
                f"this machine holds speedup {held:.1f} for this fleet: rerun with a lower --speedup"
            )

    def end(self, peer: PeerLink | None, state: str, detail: str = "") -> None:
        counts = dict(peer.counts) if peer is not None else {}
        self.log.record(
            EndRecord(
                t=self.t_mission,
                state=state,
                detail=detail,
                samples=self.core.counters["samples"],
                transmissions=self.core.counters["transmissions"],
                clipped_setpoints=self.core.counters["clipped_setpoints"],
                rejected=self.core.rejected,
                vehicle_clock_ratio_min=self.pace.lowest,
                vehicle_clock_resets=self.pace.resets,
                peer=counts,
            )
        )
        if peer is not None:
            with contextlib.suppress(Exception):  # the session may already be gone; the log has it
                peer.report(state, detail=detail[:400])


def _raise_exit(signum, frame) -> None:
    raise SystemExit(128 + signum)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    diagnostics.setup(f"agent.{args.id}", f"etc-agent {args.id}", args.log_level)
    try:
        mavlink_url(args.mavlink)
        for ep in args.zenoh:
            parse_endpoint(ep, allow_non_loopback=args.allow_non_loopback)
        sc = load_scenario(args.scenario)
        sc.vehicle(args.id)
        secret = FleetSecret.load(args.fleet_key_file)  # KeyFileError is a ValueError
        signing_key = read_key_file(args.signing_key_file) if args.signing_key_file else None
        if args.setup_signing and signing_key is None:
            raise ValueError("--setup-signing needs --signing-key-file (the key to install)")
        tls = tls_from_args(args)  # TlsError is a ValueError
    except (ValueError, KeyError, EndpointError) as exc:
        print(f"etc-agent: {exc}", file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, _raise_exit)
    agent = Agent(args, sc)
    settings = ZenohSettings(
        mode="client",
        connect=tuple(args.zenoh),
        allow_non_loopback=args.allow_non_loopback,
        auth=client_auth(secret),
        tls=None if tls is None else tls.zenoh(),
    )
    ended = False
    state, detail, code = "stopped", "", 0
    try:
        with _join(
            PeerLink(sc.fleet, args.id, settings, agent.core.filter, packet_key=packet_key(secret))
        ) as peer:
            agent.log.stream_to(peer.put_log)  # the log's lines on log/<id> too, for a follower afar
            try:
                peer.report("starting")
                link = VehicleLink(args.mavlink, signing_key=signing_key, setup_signing=args.setup_signing)
                with link as veh:
                    state, detail, code = _run(agent, args, veh, peer)
            except (AgentError, LinkError) as exc:  # reported while the session is still open
                state, detail, code = "failed", str(exc), 1
                agent.info(f"failed: {exc}")
            except (KeyboardInterrupt, SystemExit) as exc:
                state, detail, code = _stopped_by(exc)
                agent.info("stopped by signal")
            ended = True
            agent.end(peer, state, detail)
            agent.log.stream_to(None)  # the end record's batch goes out while the session is open
            with contextlib.suppress(KeyboardInterrupt, SystemExit):
                time.sleep(0.2)  # let the report leave before the session closes
    except (AgentError, LinkError) as exc:  # no session: the log has it
        state, detail, code = "failed", str(exc), 1
        agent.info(f"failed: {exc}")
    except (KeyboardInterrupt, SystemExit) as exc:
        if not ended:
            state, detail, code = _stopped_by(exc)
            agent.info("stopped by signal")
    finally:
        if not ended:
            agent.end(None, state, detail)
        agent.log.close()
    return code


def _stopped_by(exc: BaseException) -> tuple[str, str, int]:
    """(state, detail, exit code) of a SIGTERM (SystemExit 143: exit 0) or Ctrl-C (exit 130)."""
    code = 0 if isinstance(exc, SystemExit) and exc.code in (0, 143, None) else 130
    return "stopped", f"signal ({exc!r})", code


def _run(agent: Agent, args: argparse.Namespace, veh: VehicleLink, peer: PeerLink) -> tuple[str, str, int]:
    """The agent's flight (or dry run) on open links: (final state, detail, exit code)."""
    if args.dry_run:
        problems = agent.dry_run(veh)
        detail = "dry run: " + ("; ".join(problems) if problems else "every check passed")
        return ("failed", detail, 1) if problems else ("stopped", detail, 0)
    if args.rejoin:
        agent.connect(veh, rejoin=True)
        m = agent.resume(veh, peer)
    else:
        agent.rehearse()
        agent.preflight(veh, peer)
        m = agent.wait_start(veh, peer)
    peer.report("running")
    agent.fly(veh, peer, m)
    return ("arrived" if agent.core.coord.arrived else "stopped"), "", 0


@contextlib.contextmanager
def _join(peer: PeerLink):
    """Enter ``peer``; a session zenoh refuses (no router, wrong fleet key) is an AgentError."""
    try:
        link = peer.__enter__()
    except zenoh.ZError as exc:
        eps = ", ".join(peer.settings.connect)
        raise AgentError(f"cannot join the fleet's zenoh router at {eps}: {exc}") from None
    try:
        yield link
    finally:
        peer.__exit__(None, None, None)


def run(argv: list[str] | None = None) -> NoReturn:
    """The ``etc-agent`` command (``argv``: its arguments, else the command line's): :func:`main`, then
    out at once.  Everything is closed when ``main`` returns (the vehicle link, the zenoh session, the
    log), so the interpreter's teardown, finalizing every module and object (numba's and llvmlite's,
    pymavlink's dialects), has nothing to do but cost 0.2-0.4 CPU s, which five agents ending together
    on two cores turn into a second of every run."""
    code = main(argv)
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(code)


if __name__ == "__main__":
    run()
