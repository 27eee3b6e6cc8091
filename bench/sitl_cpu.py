"""CPU share of one ``sitl-vehicle`` process at speedup 1 with 50 Hz telemetry, hovering in GUIDED, with the
agent's link alone and with a ground station attached beside it, side by side.

    python bench/sitl_cpu.py [--seconds 20] [--personality ardupilot|px4] [--speedup 1]
                             [--baseline REF] [--rounds 2]

Starts the process (no UDP ground-station link), connects a pymavlink client as the agent, asks for
LOCAL_POSITION_NED, ATTITUDE and GLOBAL_POSITION_INT at 50 Hz (simulated time), arms, takes off to 5 m,
streams pos+vel setpoints at 50 Hz, and reads the process's CPU time (user + system, from /proc) over
the measured window.  Then a second client attaches on the first ground-station port (on the ArduPilot
personality it asks for every stream group at 4 Hz as MAVProxy does; on the PX4 personality that port
streams what PX4 SITL's GCS link does, unasked, as QGroundControl takes it) and reads everything while
the same window is measured again.  Prints both (the real ArduCopter SITL uses about 5% of a core at
speedup 1); the vehicle reports its real-time factor at exit.

``--baseline REF`` (e.g. ``main``): the vehicle process of git revision REF measured too, by this same
client, in turns with the working tree's (``bench/baseline.py``: each side ``--rounds`` times, each in a
fresh process), side by side with the ratio; each side's best (lowest) share is printed.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from etc_agent.fleet.child import cpu_seconds  # noqa: E402
from etc_agent.lab.sitl import command, connect, mavutil, retry_command, send_hold, sitl_process  # noqa: E402

M = mavlink
CUSTOM = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED

#: This file's :func:`figures` run in a tree (the vehicle process is the tree's: ``sitl_process`` starts
#: ``python -m sitl_vehicle.process.cli`` in the tree's folder), as JSON; the tree's kernels compiled (a
#: fresh export's cache is cold) before the vehicle starts, by stepping its default vehicle once.
FIGURES_CODE = """
import importlib.util, json
import numpy as np
from sitl_vehicle.autopilot.flight_models import default_vehicle, flight_model
from sitl_vehicle.dynamics.vehicle import Setpoint
v = default_vehicle(flight_model(None, PERSONALITY).name)
v.set_motors_armed(True)
v.set_setpoint(Setpoint(pos=np.zeros(3)))
v.step(0.02)
spec = importlib.util.spec_from_file_location("sitl_cpu_client", BENCH)
client = importlib.util.module_from_spec(spec)
spec.loader.exec_module(client)
print(json.dumps(client.figures(PERSONALITY, SPEEDUP, SECONDS)))
"""


def drain(m) -> None:
    while m.recv_match(blocking=False) is not None:
        pass


def measure(s, agent, speedup: float, seconds: float, others: list) -> tuple[float, float, list[float]]:
    """(agent's messages/s, the process's CPU share, each other client's messages/s) over ``seconds``."""
    received, got = 0, [0] * len(others)
    cpu0, wall0 = cpu_seconds(s.proc.pid), time.time()
    next_sp = wall0
    while time.time() - wall0 < seconds:
        if time.time() >= next_sp:
            next_sp += 0.02 / speedup
            send_hold(agent)
        if agent.recv_match(blocking=True, timeout=0.005) is not None:
            received += 1
        for i, o in enumerate(others):
            while o.recv_match(blocking=False) is not None:
                got[i] += 1
    cpu1, wall1 = cpu_seconds(s.proc.pid), time.time()
    wall = wall1 - wall0
    return received / wall, (cpu1 - cpu0) / wall, [n / wall for n in got]


def figures(personality: str, speedup: float, seconds: float) -> dict:
    """One run: the agent alone, then with the ground station (messages/s, CPU share), and the RTF."""
    with sitl_process("--personality", personality, "--speedup", str(speedup), "--ekf-delay", "0.5") as s:
        m = connect(s.port)
        for msg_id in (
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
            M.MAVLINK_MSG_ID_ATTITUDE,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        ):
            command(m, M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 20_000)
        if personality == "ardupilot":
            retry_command(m, M.MAV_CMD_DO_SET_MODE, CUSTOM, M.COPTER_MODE_GUIDED)
        retry_command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        alt = 5.0 if personality == "ardupilot" else 493.0
        command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt)
        time.sleep(6.0 / speedup)
        if personality == "px4":
            for _ in range(5):
                send_hold(m)
                time.sleep(0.05)
            command(m, M.MAV_CMD_DO_SET_MODE, CUSTOM, 6, 0)  # PX4 main mode 6: OFFBOARD
        drain(m)  # what queued up during the takeoff
        alone = measure(s, m, speedup, seconds, [])
        gcs = mavutil.mavlink_connection(s.gcs[0], source_system=254)
        gcs.wait_heartbeat(timeout=10.0)
        if personality == "ardupilot":  # MAVProxy's request; QGroundControl takes PX4's defaults
            gcs.mav.request_data_stream_send(gcs.target_system, 1, M.MAV_DATA_STREAM_ALL, 4, 1)
        drain(m)  # what queued up while the ground station attached
        beside = measure(s, m, speedup, seconds, [gcs])
        gcs.close()
        m.close()
        summary = json.loads(s.exit_summary().strip().splitlines()[-1].removeprefix("EXIT "))
    return {
        "agent_rate": [alone[0], beside[0]],
        "gcs_rate": beside[2][0],
        "cpu": [alone[1], beside[1]],
        "rtf": summary["rtf"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="measured wall seconds, each window")
    ap.add_argument("--personality", choices=("ardupilot", "px4"), default="ardupilot")
    ap.add_argument("--speedup", type=float, default=1.0)
    ap.add_argument("--baseline", metavar="REF", help="git revision whose vehicle to measure too (e.g. main)")
    ap.add_argument(
        "--rounds", type=int, default=2, help="turns of baseline and working tree (with --baseline)"
    )
    args = ap.parse_args()
    from bench.baseline import Trees, side_by_side
    from bench.common import machine_note

    values = (str(Path(__file__).resolve()), args.personality, args.speedup, args.seconds)
    code = "BENCH, PERSONALITY, SPEEDUP, SECONDS = {!r}, {!r}, {!r}, {!r}\n".format(*values) + FIGURES_CODE
    with Trees(args.baseline) as trees:
        before, now = trees.measure(
            code, key=lambda d: -d["cpu"][0], rounds=args.rounds if args.baseline else 1
        )
    print(f"personality={args.personality} speedup={args.speedup} window={args.seconds:.0f} s each")
    ref = f"before ({args.baseline})" if args.baseline else "before"
    print(f"{'':46s} {ref:>18s} {'now':>8s} {'ratio':>6s}")
    for i, link in enumerate(("agent alone", "+ GCS")):
        cells = side_by_side(before and 100 * before["cpu"][i], 100 * now["cpu"][i], "{:.2f}")
        print(
            f"{'sitl-vehicle CPU, % of one core, ' + link:46s} {cells[0]:>18s} {cells[1]:>8s} {cells[2]:>6s}"
        )
    for i, link in enumerate(("agent alone", "+ GCS")):
        cells = side_by_side(before and before["agent_rate"][i], now["agent_rate"][i], "{:.0f}")
        print(f"{'agent link, messages/s, ' + link:46s} {cells[0]:>18s} {cells[1]:>8s}")
    cells = side_by_side(before and before["gcs_rate"], now["gcs_rate"], "{:.0f}")
    print(f"{'ground-station link, messages/s':46s} {cells[0]:>18s} {cells[1]:>8s}")
    cells = side_by_side(before and before["rtf"], now["rtf"], "{:.3f}")
    print(f"{'achieved real-time factor (whole run)':46s} {cells[0]:>18s} {cells[1]:>8s}")
    print(machine_note())


if __name__ == "__main__":
    main()
