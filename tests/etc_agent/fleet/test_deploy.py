"""Deployment files: validation naming each field, the etc-agent / etc-gate command lines, the clock
offset rule and the preflight (dry-run) checks on telemetry."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from etc_agent.agent.cli import build_parser
from etc_agent.agent.preflight import preflight_checks
from etc_agent.agent.vehicle_link import Telemetry
from etc_agent.coordination.agent_core import AgentCore
from etc_agent.fleet.deploy import (
    DeployError,
    SecurityPart,
    load_deployment,
    operator_settings,
    to_agent_argv,
    to_gate_argv,
)
from network.auth import FleetSecret, client_auth, write_key_file
from network.clock import ClockPart, clock_offset_problem
from network.gate.cli import parse_args as gate_args
from network.geo import LocalFrame
from network.scenario import load_scenario
from network.tls import issue_fleet_certificates
from tests.paths import PAPER

VEHICLE = f"""
format = 1
[fleet]
scenario = "{PAPER}"
name = "paper5"
[zenoh]
connect = ["tcp/10.0.0.1:7447"]
allow_non_loopback = true
[agent]
id = 3
mavlink = "serial:/dev/ttyACM0:921600"
log_dir = "logs"
origin = [47.4, 8.5, 488.0]
"""

GROUND = f"""
format = 1
[fleet]
scenario = "{PAPER}"
speedup = 2.0
[zenoh]
listen = ["tcp/10.0.0.1:7447"]
allow_non_loopback = true
[gate]
log_dir = "gate"
status = "gate/status.json"
"""


def write(tmp_path: Path, text: str, name: str = "host.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_a_vehicle_host_gives_an_etc_agent_command_line_it_accepts(tmp_path):
    d = load_deployment(write(tmp_path, VEHICLE))
    argv = to_agent_argv(d)
    args = build_parser().parse_args(argv)  # every flag emitted for this file exists today
    assert (args.id, args.mavlink, args.zenoh, args.allow_non_loopback) == (
        3,
        "serial:/dev/ttyACM0:921600",
        ["tcp/10.0.0.1:7447"],
        True,
    )
    assert args.scenario == str(PAPER) and args.log == str(tmp_path / "logs")  # relative to the file
    assert args.origin == (47.4, 8.5, 488.0) and args.speedup == 1.0 and args.comm == "etc"
    with pytest.raises(ValueError, match="no \\[gate\\]"):
        to_gate_argv(d)


def test_a_ground_host_gives_an_etc_gate_command_line_and_an_operator_session(tmp_path):
    d = load_deployment(write(tmp_path, GROUND))
    args = gate_args(to_gate_argv(d))
    assert args.listen == ["tcp/10.0.0.1:7447"] and args.allow_non_loopback
    assert args.log == tmp_path / "gate" and args.status == tmp_path / "gate" / "status.json"
    s = operator_settings(d)
    assert (s.mode, tuple(s.connect), s.allow_non_loopback) == ("client", ("tcp/10.0.0.1:7447",), True)
    assert d.speedup == 2.0 and d.fleet == "paper5"


def full_deployment(tmp_path: Path) -> tuple[Path, Path, Path]:
    """A host with every option set: agent and gate, two routers, clock limit, both keys, dry run."""
    fleet_key, sign_key = tmp_path / "fleet.key", tmp_path / "uav3.mavkey"
    write_key_file(fleet_key)
    write_key_file(sign_key)
    text = f"""
format = 1
[fleet]
scenario = "{PAPER}"
name = "paper5"
speedup = 2.0
[zenoh]
mode = "client"
connect = ["tcp/10.0.0.1:7447", "tcp/10.0.0.2:7447"]
listen = ["tcp/10.0.0.1:7447"]
allow_non_loopback = true
[clock]
source = "gps"
max_offset_s = 0.02
[security]
fleet_key_file = "fleet.key"
mavlink_signing_key_file = "{sign_key}"
[agent]
id = 3
mavlink = "tcp:127.0.0.1:5760"
comm = "periodic:50"
rate_hz = 40.0
log_dir = "logs"
origin = [47.4, 8.5, 488.0]
dry_run = true
[gate]
connect = ["tcp/10.0.0.9:7447"]
log_dir = "gate"
status = "gate/status.json"
"""
    return write(tmp_path, text), fleet_key, sign_key


def test_every_option_round_trips_through_the_etc_agent_and_etc_gate_parsers(tmp_path):
    path, fleet_key, sign_key = full_deployment(tmp_path)
    d = load_deployment(path)
    assert d.security == SecurityPart(fleet_key, sign_key)  # relative paths: from the file's folder
    argv = to_agent_argv(d)
    args = build_parser().parse_args(argv)  # an unknown flag would exit (SystemExit)
    assert args.zenoh == ["tcp/10.0.0.1:7447", "tcp/10.0.0.2:7447"] and args.allow_non_loopback
    assert (args.id, args.mavlink, args.comm, args.rate, args.speedup) == (
        3,
        "tcp:127.0.0.1:5760",
        "periodic:50",
        40.0,
        2.0,
    )
    assert args.fleet_key_file == fleet_key and args.signing_key_file == sign_key and args.dry_run
    assert (args.clock_max_offset, args.clock_source) == (0.02, "gps")
    assert args.origin == (47.4, 8.5, 488.0) and args.log == str(tmp_path / "logs")
    assert not any(a.startswith(("--zenoh-", "--tls")) for a in argv)
    g = gate_args(to_gate_argv(d))
    assert g.listen == ["tcp/10.0.0.1:7447"] and g.connect == ["tcp/10.0.0.9:7447"]
    assert g.fleet_key_file == fleet_key and g.allow_non_loopback
    s = operator_settings(d)
    assert s.auth == client_auth(FleetSecret.load(fleet_key))  # the operator logs in with the key
    other = tmp_path / "other.key"
    write_key_file(other)
    assert operator_settings(d, other).auth == client_auth(FleetSecret.load(other))
    # nothing set: none of the optional flags
    plain = to_agent_argv(load_deployment(write(tmp_path, VEHICLE)))
    for flag in (
        "--dry-run",
        "--clock-max-offset",
        "--clock-source",
        "--fleet-key-file",
        "--signing-key-file",
    ):
        assert flag not in plain
    assert "--fleet-key-file" not in to_gate_argv(load_deployment(write(tmp_path, GROUND)))
    assert operator_settings(load_deployment(write(tmp_path, GROUND))).auth is None


def test_security_takes_only_what_exists_and_checks_the_key_files(tmp_path):
    (tmp_path / "short.key").write_text("abcd")
    extra = (
        '[security]\nzenoh_user = "uav3"\ntls_root_ca = "ca.pem"\nfleet_key_file = "short.key"\n'
        'mavlink_signing_key_file = "nowhere.key"\n[agent]'
    )
    with pytest.raises(DeployError) as ei:
        load_deployment(write(tmp_path, VEHICLE.replace("[agent]", extra)))
    text = "\n".join(ei.value.problems)
    allowed = "(allowed: fleet_key_file, mavlink_signing_key_file, setup_signing, tls_dir)"
    assert f"security.zenoh_user: unknown field {allowed}" in text
    assert f"security.tls_root_ca: unknown field {allowed}" in text
    assert "security.fleet_key_file: key file" in text and "64 hex digits" in text
    assert "security.mavlink_signing_key_file = 'nowhere.key': no such file" in text


def test_an_agent_is_always_a_zenoh_client_and_tls_endpoints_need_a_tls_dir(tmp_path):
    peer = 'mode = "peer"\nconnect = ["tcp/10.0.0.2:7447"]\nlisten = ["tcp/10.0.0.3:7447"]'
    text = VEHICLE.replace('connect = ["tcp/10.0.0.1:7447"]', peer)
    with pytest.raises(DeployError) as ei:
        load_deployment(write(tmp_path, text))
    assert ei.value.problems == [
        "zenoh.mode = 'peer': etc-agent is always a zenoh client of the gate's router (use client)"
    ]
    with pytest.raises(DeployError, match=r"zenoh.connect\[0\]: 'tls/10.0.0.1:7447': zenoh TLS needs"):
        load_deployment(write(tmp_path, VEHICLE.replace("tcp/10.0.0.1", "tls/10.0.0.1")))
    gate_peer = GROUND.replace("[zenoh]", '[zenoh]\nmode = "peer"')  # no agent: the mode is not used
    assert load_deployment(write(tmp_path, gate_peer)).gate is not None


def test_every_bad_field_is_named(tmp_path):
    bad = """
format = 2
color = "red"
[fleet]
scenario = "nowhere.toml"
speedup = -1
[zenoh]
mode = "router"
connect = ["tcp/10.0.0.1:7447", "tcp/0.0.0.0:1"]
[clock]
source = "sundial"
[security]
mavlink_signing_key_file = "missing.key"
[agent]
id = "three"
mavlink = "com3"
comm = "sometimes"
rate_hz = 0
"""
    with pytest.raises(DeployError) as ei:
        load_deployment(write(tmp_path, bad))
    text = "\n".join(ei.value.problems)
    for needle in (
        "format = 2",
        "color: unknown field",
        "fleet.scenario = 'nowhere.toml': no such file",
        "fleet.speedup = -1",
        "zenoh.mode = 'router'",
        "zenoh.connect[0]: endpoint 'tcp/10.0.0.1:7447': 10.0.0.1 is not a loopback address",
        "zenoh.connect[1]: endpoint 'tcp/0.0.0.0:1': wildcard address refused",
        "clock.source = 'sundial'",
        "security.mavlink_signing_key_file = 'missing.key': no such file",
        "agent.id = 'three'",
        "agent.mavlink: --mavlink 'com3'",
        "agent.comm = 'sometimes'",
        "agent.rate_hz = 0",
    ):
        assert needle in text, (needle, text)


def test_wrong_vehicle_fleet_name_and_missing_tables_are_named(tmp_path):
    text = VEHICLE.replace("id = 3", "id = 9").replace('name = "paper5"', 'name = "other"')
    with pytest.raises(DeployError) as ei:
        load_deployment(write(tmp_path, text))
    assert "agent.id = 9: the scenario's vehicles are [1, 2, 3, 4, 5]" in ei.value.problems
    assert "fleet.name = 'other': the scenario's fleet is 'paper5'" in ei.value.problems
    with pytest.raises(DeployError, match="this host runs nothing"):
        load_deployment(write(tmp_path, VEHICLE.split("[agent]")[0]))
    with pytest.raises(DeployError, match="zenoh.listen: empty"):
        load_deployment(write(tmp_path, GROUND.replace('listen = ["tcp/10.0.0.1:7447"]', "")))
    with pytest.raises(DeployError, match="not valid TOML"):
        load_deployment(write(tmp_path, "format = = 1"))


def test_the_clock_offset_rule():
    assert clock_offset_problem(100.010, 100.0) is None
    msg = clock_offset_problem(100.2, 100.0, ClockPart("gps", 0.1))
    assert msg is not None and "+200.0 ms" in msg and "exceeds 100 ms" in msg and "GPS" in msg
    assert clock_offset_problem(99.9, 100.0) is not None  # a clock behind is as bad as one ahead
    assert clock_offset_problem(float("nan"), 100.0) is not None


# -- preflight --------------------------------------------------------------------------------------
SC = load_scenario(PAPER)


def good_telemetry(vid: int = 3, now: float = 1000.0) -> Telemetry:
    """A vehicle on the ground right under its ready point, EKF origin at the scenario's origin."""
    ready = AgentCore(SC, vid).runup.ready_point
    frame = LocalFrame.from_geodetic(*SC.origin, SC.origin)
    ned = frame.position_to_ned(np.array([ready[0], ready[1], 0.0]))
    return Telemetry(
        heartbeat_at=now - 0.5,
        last_rx_at=now,
        system_status=mavlink.MAV_STATE_STANDBY,
        pos_ned=ned,
        vel_ned=np.zeros(3),
        pos_at=now - 0.05,
        origin=tuple(SC.origin),
        landed_state=mavlink.MAV_LANDED_STATE_ON_GROUND,
    )


def test_preflight_passes_a_good_vehicle_and_names_each_problem():
    now = 1000.0
    assert preflight_checks(good_telemetry(), SC, 3, now=now) == []
    cases = {
        "no autopilot HEARTBEAT": dict(heartbeat_at=now - 10),
        "already armed": dict(base_mode=mavlink.MAV_MODE_FLAG_SAFETY_ARMED),
        "in the air": dict(landed_state=mavlink.MAV_LANDED_STATE_IN_AIR),
        "CRITICAL / EMERGENCY": dict(system_status=mavlink.MAV_STATE_CRITICAL),
        "no fresh LOCAL_POSITION_NED": dict(pos_at=now - 5),
        "moves at 2.0 m/s": dict(vel_ned=np.array([2.0, 0.0, 0.0])),
        "the EKF origin is not set": dict(origin=None, home=None),
        "m from the scenario's origin": dict(origin=(47.5, 8.545594, 488.0)),
        "the ready point is": dict(pos_ned=good_telemetry().pos_ned + np.array([500.0, 0.0, 0.0])),
    }
    for needle, change in cases.items():
        tm = good_telemetry()
        for k, v in change.items():
            setattr(tm, k, v)
        problems = preflight_checks(tm, SC, 3, now=now)
        assert len(problems) == 1 and needle in problems[0], (needle, problems)


def test_preflight_checks_the_plan_and_the_vehicle_id():
    from etc_agent.agent.preflight import PreflightLimits

    problems = preflight_checks(
        good_telemetry(), SC, 3, now=1000.0, limits=PreflightLimits(max_planned_speed_mps=5)
    )
    assert len(problems) == 1 and "the trajectory needs 7." in problems[0]
    assert "no vehicle 9" in preflight_checks(good_telemetry(), SC, 9, now=1000.0)[0]
    assert preflight_checks(good_telemetry(now=time.monotonic()), SC, 3) == []  # default now: monotonic


def test_preflight_report_names_every_check_and_leaves_out_what_cannot_be_checked():
    from etc_agent.agent.preflight import preflight_report

    report = preflight_report(good_telemetry(), SC, 3, now=1000.0)
    assert [n for n, _ in report] == [
        "heartbeat",
        "disarmed",
        "on the ground",
        "system status",
        "local position",
        "at rest",
        "EKF origin",
        "origin near the scenario's",
        "mission within reach of home",
        "ready point in reach",
        "planned speed",
    ]
    assert all(p is None for _, p in report)
    tm = good_telemetry()
    tm.pos_ned = None
    report = dict(preflight_report(tm, SC, 3, now=1000.0))
    assert "no fresh LOCAL_POSITION_NED" in report["local position"]
    assert "at rest" not in report and "ready point in reach" not in report
    assert preflight_report(good_telemetry(), SC, 9, now=1000.0)[0][0] == "vehicle in the scenario"


def test_the_dry_run_plan_gives_the_ready_point_and_the_trajectory_start():
    from etc_agent.agent.preflight import dry_run_plan

    core = AgentCore(SC, 3)
    plan = dry_run_plan(SC, 3)
    assert plan["ready_point_enu"] == pytest.approx(core.runup.ready_point, abs=1e-3)
    assert plan["trajectory_start_enu"] == pytest.approx(core.runup.p0, abs=1e-3)
    assert plan["runup_s"] > 0 and plan["start_speed_mps"] > 0 and plan["t_f"] == SC.t_f
    assert "transit_m" not in plan
    tm = good_telemetry()
    frame = LocalFrame.from_geodetic(*SC.origin, SC.origin)
    plan = dry_run_plan(SC, 3, frame, tm.pos_ned)
    assert plan["transit_m"] == pytest.approx(core.runup.ready_point[2], abs=0.01)  # straight below
    assert plan["ready_point_ned"][2] == pytest.approx(-core.runup.ready_point[2], abs=1e-3)


def test_a_tls_dir_gives_each_role_its_own_certificate_and_tls_endpoints_only(tmp_path):
    issue_fleet_certificates(tmp_path / "tls", load_scenario(PAPER).ids, ("10.0.0.1",))
    sec = '[security]\ntls_dir = "tls"\nmavlink_signing_key_file = "s.key"\nsetup_signing = true\n'
    write_key_file(tmp_path / "s.key")
    both = VEHICLE.replace("[agent]", sec + "[agent]") + GROUND.split("\n[gate]", 1)[1].join(["[gate]", ""])
    both = both.replace("tcp/", "tls/").replace("[zenoh]", '[zenoh]\nlisten = ["tls/10.0.0.1:7447"]', 1)
    d = load_deployment(write(tmp_path, both))
    args = build_parser().parse_args(to_agent_argv(d))
    t = tmp_path / "tls"
    assert (args.tls_ca, args.tls_cert, args.tls_key) == (t / "ca.pem", t / "agent-3.pem", t / "agent-3.key")
    assert args.setup_signing
    g = gate_args(to_gate_argv(d))
    assert g.tls_cert == tmp_path / "tls" / "gate.pem" and g.listen == ["tls/10.0.0.1:7447"]
    assert operator_settings(d).tls.certificate == str(tmp_path / "tls" / "monitor.pem")
    with pytest.raises(DeployError, match=r"with security.tls_dir every endpoint is tls/"):
        load_deployment(write(tmp_path, both.replace('connect = ["tls/', 'connect = ["tcp/')))
    (tmp_path / "tls" / "agent-3.key").unlink()  # each host needs its own files, and the CA
    with pytest.raises(DeployError, match=r"security.tls_dir: private key .*agent-3.key"):
        load_deployment(write(tmp_path, both))
