"""The pure parts of etc_agent/fleet/autopilot_sitl.py: argv, environment, files, URL, ports, instance
choice, and
the install checks (on files made in tmp_path)."""

from __future__ import annotations

from pathlib import Path

import pytest

from etc_agent.fleet import autopilot_sitl as ap
from tests.paths import PAPER

HOME = (47.397742, 8.545594, 488.0)


def arducopter(tmp_path: Path, **kw) -> ap.SitlInstance:
    args = dict(
        kind=ap.ARDUCOPTER,
        instance=3,
        sysid=2,
        speedup=4.0,
        home=HOME,
        workdir=tmp_path / "autopilot_2",
        binary=Path("/opt/ap/arducopter"),
    )
    args.update(kw)
    return ap.SitlInstance(**args)


def px4(tmp_path: Path, **kw) -> ap.SitlInstance:
    args = dict(
        kind=ap.PX4,
        instance=4,
        sysid=5,
        speedup=2.0,
        home=(-35.363261, 149.16523, 584.0),
        workdir=tmp_path / "autopilot_5",
        px4_dir=Path("/opt/px4"),
    )
    args.update(kw)
    return ap.SitlInstance(**args)


def test_arducopter_argv_names_instance_sysid_speedup_home_and_the_defaults_beside_the_binary(tmp_path):
    spec = ap.launch_spec(arducopter(tmp_path), {"PATH": "/usr/bin", "HOME": "/root"})
    assert spec.argv == (
        "/opt/ap/arducopter",
        "--model",
        "quad",
        "--speedup",
        "4.0",
        "--defaults",
        "/opt/ap/copter.parm",
        "-I",
        "3",
        "-w",
        "--sysid",
        "2",
        "--home",
        "47.39774200,8.54559400,488.000,0.0",
    )
    assert spec.url == "tcp:127.0.0.1:5790"
    assert spec.cwd == tmp_path / "autopilot_2"
    assert spec.env == {"PATH": "/usr/bin", "HOME": "/root"}
    assert spec.files == {} and spec.links == {}


def test_arducopter_given_defaults_and_relative_paths_are_made_absolute(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    inst = arducopter(tmp_path, binary=Path("bin/arducopter"), defaults=Path("my.parm"), workdir=Path("w"))
    spec = ap.launch_spec(inst, {})
    assert spec.argv[0] == str(tmp_path / "bin" / "arducopter")
    assert spec.argv[spec.argv.index("--defaults") + 1] == str(tmp_path / "my.parm")
    assert spec.cwd == tmp_path / "w"


def test_arducopter_home_west_and_south_keeps_its_sign(tmp_path):
    spec = ap.launch_spec(arducopter(tmp_path, home=(-35.363261, -149.16523, 584.0), yaw_deg=90), {})
    assert spec.argv[-1] == "-35.36326100,-149.16523000,584.000,90.0"


def test_px4_argv_env_and_url(tmp_path):
    base = {"PATH": "/usr/bin:/bin", "HOME": "/root", "PX4_HOME_LAT": "1.5", "PX4_SIM_MODEL": "gz_x500"}
    spec = ap.launch_spec(px4(tmp_path), base)
    assert spec.argv == ("/opt/px4/bin/px4", "-d", "-i", "4", "/opt/px4/etc")
    assert spec.url == "udpin:127.0.0.1:14544"
    rc = tmp_path / "autopilot_5" / "px4-rc"
    assert spec.env == {
        "PATH": f"{rc}:/usr/bin:/bin",  # the instance's px4-rc.params is found before etc/init.d-posix's
        "HOME": "/root",
        "PX4_SYS_AUTOSTART": "10040",
        "PX4_SIMULATOR": "sihsim",
        "PX4_SIM_MODEL": "sihsim_quadx",
        "PX4_SIM_SPEED_FACTOR": "2.0",
    }  # no PX4_HOME_LAT: px4-rc.simulator would overwrite SIH_LOC_LAT0 with it
    assert base["PX4_HOME_LAT"] == "1.5"  # the caller's mapping is not changed


def test_px4_params_file_sets_sysid_and_the_sih_home_in_its_units(tmp_path):
    spec = ap.launch_spec(px4(tmp_path), {"PATH": "/bin"})
    (rel,) = spec.files
    assert rel == "px4-rc/px4-rc.params"
    lines = [ln for ln in spec.files[rel].splitlines() if ln.startswith("param")]
    assert lines == [
        "param set MAV_SYS_ID 5",
        "param set SIH_LOC_LAT0 -353632610",
        "param set SIH_LOC_LON0 1491652300",
        "param set SIH_LOC_H0 584.000",
    ]


def test_px4_command_links_point_at_the_px4_binary(tmp_path):
    cmds = ["px4-param", "px4-alias.sh", "px4-commander", "px4", "README"]
    spec = ap.launch_spec(px4(tmp_path), {"PATH": "/bin"}, cmds)
    assert spec.links == {
        "px4-rc/px4-commander": "/opt/px4/bin/px4",
        "px4-rc/px4-param": "/opt/px4/bin/px4",
    }


def test_px4_without_path_in_the_environment_still_finds_its_params(tmp_path):
    spec = ap.launch_spec(px4(tmp_path), {})
    assert spec.env["PATH"].startswith(str(tmp_path / "autopilot_5" / "px4-rc") + ":")


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"kind": "gazebo"}, "kind"),
        ({"instance": 10}, "instance 10"),
        ({"instance": -1}, "instance -1"),
        ({"sysid": 0}, "system id"),
        ({"sysid": 256}, "system id"),
        ({"speedup": 0.0}, "speedup"),
        ({"home": (91.0, 0.0, 0.0)}, "home"),
        ({"px4_dir": None}, "px4 folder"),
    ],
)
def test_bad_px4_instances_are_refused(tmp_path, kw, match):
    with pytest.raises(ValueError, match=match):
        px4(tmp_path, **kw)


def test_arducopter_needs_its_binary_and_takes_instances_past_9(tmp_path):
    with pytest.raises(ValueError, match="binary"):
        arducopter(tmp_path, binary=None)
    assert ap.launch_spec(arducopter(tmp_path, instance=42), {}).url == "tcp:127.0.0.1:6180"


def test_ports_of_an_instance():
    assert ap.instance_ports(ap.ARDUCOPTER, 2) == ((5780, 5781, 5782, 5783), (5521,))
    assert ap.instance_ports(ap.PX4, 3) == ((), (14543, 14583, 18573, 14283, 13033, 19453))


def test_ground_station_urls_of_an_instance():
    assert ap.gcs_urls(ap.ARDUCOPTER, 2) == ["tcp:127.0.0.1:5782", "tcp:127.0.0.1:5783"]
    assert ap.gcs_urls(ap.PX4, 3) == ["udpin:127.0.0.1:14550"]


PROC_TCP = """\
  sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode
   0: 0100007F:1680 00000000:0000 0A 00000000:00000000 00:00000000 00000000     0        0 1 1 0
   1: 0100007F:1681 0100007F:9C40 01 00000000:00000000 00:00000000 00000000     0        0 2 1 0
   2: 00000000:1694 00000000:0000 06 00000000:00000000 00:00000000 00000000     0        0 0 3 0
"""
PROC_TCP6 = """\
  sl  local_address                         remote_address                        st tx_queue
   0: 00000000000000000000000000000000:16A8 00000000000000000000000000000000:0000 0A 00000000:00000000
"""
PROC_UDP = """\
   sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode ref
  100: 0100007F:38D4 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 5 2 0 0
  101: 0100007F:38FC 0100007F:3896 01 00000000:00000000 00:00000000 00000000     0        0 6 2 0 0
"""
PROC_UNIX = """\
Num       RefCount Protocol Flags    Type St Inode Path
0000000000000000: 00000002 00000000 00010000 0001 01 1234 /tmp/px4-sock-1
0000000000000000: 00000003 00000000 00000000 0001 03 1235
0000000000000000: 00000002 00000000 00010000 0001 01 1236 @/tmp/.X11-unix/X0
0000000000000000: 00000002 00000000 00010000 0001 01 1237 /run/my socket
"""


def test_proc_net_parsing_keeps_tcp_listeners_and_every_udp_socket():
    assert ap.parse_proc_net(PROC_TCP, tcp=True) == {5760}  # 5761 connected, 5780 in TIME_WAIT
    assert ap.parse_proc_net(PROC_TCP6, tcp=True) == {5800}
    assert ap.parse_proc_net(PROC_UDP, tcp=False) == {14548, 14588}
    assert ap.parse_proc_net("", tcp=True) == set()
    assert ap.parse_proc_net("header\ngarbage line\n 0: nocolon x y 0A\n", tcp=True) == set()
    assert ap.parse_proc_unix(PROC_UNIX) == {"/tmp/px4-sock-1", "/run/my socket"}


def test_an_instance_with_any_port_bound_is_not_free():
    net = ap.NetState(
        tcp=frozenset({5763}), udp=frozenset({5511, 18572}), unix=frozenset({"/tmp/px4-sock-4"})
    )
    assert not ap.instance_free(ap.ARDUCOPTER, 0, net)  # TCP 5763: instance 0's SERIAL2
    assert not ap.instance_free(ap.ARDUCOPTER, 1, net)  # UDP 5511: instance 1's RC input
    assert ap.instance_free(ap.ARDUCOPTER, 2, net)
    assert not ap.instance_free(ap.PX4, 2, net)  # 18572: instance 2's ground-station link
    assert not ap.instance_free(ap.PX4, 4, net)  # somebody is bound to /tmp/px4-sock-4
    assert ap.instance_free(ap.PX4, 3, net)


def test_instances_are_chosen_lowest_free_first():
    net = ap.NetState(tcp=frozenset({5760, 5780}), udp=frozenset({14541, 14543}))
    assert ap.choose_instances(ap.ARDUCOPTER, 3, net) == [1, 3, 4]
    assert ap.choose_instances(ap.ARDUCOPTER, 2, net, skip=[1]) == [3, 4]
    assert ap.choose_instances(ap.PX4, 5, net) == [0, 2, 4, 5, 6]
    assert ap.choose_instances(ap.PX4, 0, net) == []


def test_no_free_instance_is_a_clear_error():
    net = ap.NetState(udp=frozenset(14580 + i for i in range(10)))  # ten PX4 instances already run
    with pytest.raises(ap.SitlError, match=r"1 px4 SITL instance\(s\) needed, 0 free among instances 0\.\.9"):
        ap.choose_instances(ap.PX4, 1, net)
    busy = ap.NetState(udp=frozenset(14580 + i for i in range(6)))
    with pytest.raises(ap.SitlError, match="5 px4 SITL instance.*4 free.*UDP 14540, 14580"):
        ap.choose_instances(ap.PX4, 5, busy)


def test_no_free_message_counts_the_instances_another_run_holds():
    msg = ap.no_free_message(ap.ARDUCOPTER, 5, 3, locked=2)
    assert "5 arducopter SITL instance(s) needed, 3 free" in msg and "2 more held by another" in msg
    assert "TCP 5760, 5761, 5762, 5763; UDP 5501" in msg


def test_locked_instances_are_skipped_and_released(tmp_path, monkeypatch):
    monkeypatch.setattr(ap, "net_state", lambda: ap.NetState())
    first = ap.reserve_instances(ap.PX4, 2, tmp_path)
    assert [h.instance for h in first] == [0, 1]
    second = ap.reserve_instances(ap.PX4, 8, tmp_path)  # 0 and 1 are held by the first "run"
    assert [h.instance for h in second] == [2, 3, 4, 5, 6, 7, 8, 9]
    with pytest.raises(ap.SitlError, match="0 free.*10 more held by another etc-fleet run"):
        ap.reserve_instances(ap.PX4, 1, tmp_path)
    for h in second:
        h.release()
    with pytest.raises(ap.SitlError, match="8 free.*2 more held"):
        ap.reserve_instances(ap.PX4, 9, tmp_path)  # the 8 it locked on the way are released again
    again = ap.reserve_instances(ap.PX4, 8, tmp_path)
    assert [h.instance for h in again] == [2, 3, 4, 5, 6, 7, 8, 9]
    for h in first + again:
        h.release()
        h.release()  # twice is harmless
        assert h.fd is None


def make_exe(path: Path, mode: int = 0o755) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("#!/bin/sh\n")
    path.chmod(mode)
    return path


def test_install_checks_name_what_is_missing(tmp_path):
    exe = make_exe(tmp_path / "ap" / "arducopter")
    assert "copter.parm: no such file (give --arducopter-defaults" in ap.check_install(ap.ARDUCOPTER, exe)
    (tmp_path / "ap" / "copter.parm").write_text("FRAME_CLASS 1\n")
    assert ap.check_install(ap.ARDUCOPTER, exe) is None
    assert "other.parm: no such file" in ap.check_install(ap.ARDUCOPTER, exe, tmp_path / "other.parm")
    assert "no such file" in ap.check_install(ap.ARDUCOPTER, tmp_path / "nope")
    assert "ETC_ARDUCOPTER" in ap.check_install(ap.ARDUCOPTER, None)
    plain = make_exe(tmp_path / "ap2" / "arducopter", 0o644)
    assert "not executable" in ap.check_install(ap.ARDUCOPTER, plain)

    px4_dir = tmp_path / "px4"
    assert "no such folder" in ap.check_install(ap.PX4, px4_dir)
    px4_dir.mkdir()
    assert "no bin/px4" in ap.check_install(ap.PX4, px4_dir)
    make_exe(px4_dir / "bin" / "px4", 0o644)
    assert "not executable" in ap.check_install(ap.PX4, px4_dir)
    (px4_dir / "bin" / "px4").chmod(0o755)
    assert "no etc/init.d-posix/rcS" in ap.check_install(ap.PX4, px4_dir)
    make_exe(px4_dir / "etc" / "init.d-posix" / "rcS")
    assert ap.check_install(ap.PX4, px4_dir) is None
    assert "ETC_PX4" in ap.check_install(ap.PX4, None)
    assert "kind" in ap.check_install("gazebo", px4_dir)
    assert sorted(ap.px4_commands(px4_dir)) == []
    make_exe(px4_dir / "bin" / "px4-param", 0o444)
    assert ap.px4_commands(px4_dir) == ["px4-param"]


def cli_error(capsys, *argv: str) -> str:
    from etc_agent.fleet.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["run", str(PAPER), *argv])
    assert exc.value.code == 2
    return capsys.readouterr().err


def test_fleet_cli_refuses_autopilot_options_it_cannot_use(capsys, tmp_path, monkeypatch):
    monkeypatch.delenv("ETC_ARDUCOPTER", raising=False)
    monkeypatch.delenv("ETC_PX4", raising=False)
    err = cli_error(capsys, "--vehicles", "arducopter")
    assert (
        "--vehicles arducopter: no ArduCopter SITL binary given (--arducopter-bin PATH or ETC_ARDUCOPTER)"
        in err
    )
    err = cli_error(capsys, "--vehicles", "arducopter", "--arducopter-bin", str(tmp_path / "nope"))
    assert "nope: no such file" in err
    plain = make_exe(tmp_path / "ap" / "arducopter", 0o644)
    monkeypatch.setenv("ETC_ARDUCOPTER", str(plain))  # the default comes from the environment
    assert "not executable" in cli_error(capsys, "--vehicles", "arducopter")
    assert "ETC_PX4" in cli_error(capsys, "--vehicles", "px4")
    assert "--arducopter-bin needs --vehicles arducopter" in cli_error(
        capsys, "--vehicles", "px4", "--arducopter-bin", str(plain)
    )
    assert "--px4-dir needs --vehicles px4" in cli_error(capsys, "--px4-dir", str(tmp_path))
    assert "--vehicle-urls needs --vehicles external" in cli_error(
        capsys, "--vehicles", "px4", "--vehicle-urls", "tcp:127.0.0.1:5760"
    )
    exe = make_exe(tmp_path / "ok" / "arducopter")
    (tmp_path / "ok" / "copter.parm").write_text("")
    err = cli_error(capsys, "--vehicles", "arducopter", "--arducopter-bin", str(exe), "--inprocess")
    assert "--inprocess flies the bundled vehicle cores; it cannot start --vehicles arducopter" in err
    err = cli_error(
        capsys, "--vehicles", "arducopter", "--arducopter-bin", str(exe), "--arducopter-defaults", "x"
    )
    assert "parameter defaults x: no such file" in err


def test_fleet_options_refuse_urls_or_inprocess_with_an_autopilot_kind():
    from etc_agent.fleet.supervisor import FleetOptions

    with pytest.raises(ValueError, match="vehicles"):
        FleetOptions(scenario=PAPER, vehicles="gazebo")
    with pytest.raises(ValueError, match="no vehicle_urls"):
        FleetOptions(scenario=PAPER, vehicles="px4", vehicle_urls=["udpin:127.0.0.1:14540"] * 5)
    with pytest.raises(ValueError, match="no inprocess"):
        FleetOptions(scenario=PAPER, vehicles="arducopter", inprocess=True)
    assert FleetOptions(scenario=PAPER, vehicle_urls=["tcp:127.0.0.1:5760"] * 5).vehicles == "bundled"


def test_each_instance_boots_at_its_own_ground_point_so_that_none_shares_a_home(tmp_path):
    """The launcher's homes are the ground points of the ready points (in the fleet origin's ENU frame):
    10 m apart and more, so the agents take off at once instead of in turn."""
    import numpy as np

    from etc_agent.coordination.agent_core import AgentCore
    from etc_agent.fleet.supervisor import Fleet, FleetOptions
    from etc_agent.safety.prestart import ground_points, shares_home
    from network.geo import geodetic_to_enu
    from network.scenario import load_scenario

    sc = load_scenario(PAPER)
    homes = Fleet(FleetOptions(scenario=PAPER, out=tmp_path, vehicles="px4")).sitl_homes()
    enu = {vid: geodetic_to_enu(*h, sc.origin) for vid, h in homes.items()}
    expected = ground_points({v.id: AgentCore(sc, v.id).runup.ready_point for v in sc.vehicles}, 10.0)
    for vid in sc.ids:
        assert np.allclose(enu[vid], expected[vid], atol=1e-3)
        assert all(not shares_home(enu[vid], enu[j], 10.0) for j in sc.ids if j != vid)
