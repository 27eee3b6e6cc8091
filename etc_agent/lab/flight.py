"""A pymavlink ground station that flies :mod:`etc_agent.lab.manoeuvres` on one vehicle: ArduCopter in
GUIDED, PX4 in OFFBOARD (the bundled SITL's personalities, or the real autopilots' SITL), as any outside
client would.

The autopilot's conventions come from :mod:`etc_agent.agent.flight_modes` (the HEARTBEAT's ``autopilot``
field), the type masks from :mod:`etc_agent.agent.vehicle_link`:

* ArduCopter: arm (retried until the EKF uses GPS), GUIDED, MAV_CMD_NAV_TAKEOFF to ALTITUDE;
* PX4: a position setpoint at the vehicle's own place streamed first (OFFBOARD is refused without one),
  OFFBOARD, arm (retried while the estimator is not ready), then a climb on position setpoints.  A
  manoeuvre after which PX4 left OFFBOARD (its offboard-loss failsafe) streams a hold and asks for
  OFFBOARD again.

Setpoints are paced by the vehicle's own clock: one per LOCAL_POSITION_NED (asked for at SETPOINT_HZ),
for the reference at that message's ``time_boot_ms``, relative to where the vehicle was when it started.
After :meth:`FlightClient.feed_drag_forward` every setpoint that carries an acceleration also carries the
drag of the airframe the autopilot simulates, as the agent feeds it forward
(:class:`etc_agent.coordination.setpoint_limits.Drag`, from the parameters the agent reads at connect:
PX4 SIH's SIH_KDV / SIH_MASS and MPC_ACC_DECOUPLE; ArduCopter names none, so nothing is added there).
Between manoeuvres the client keeps a hold setpoint flowing (PX4 leaves OFFBOARD without one): where the
last one ended, at ALTITUDE.  Waiting times are wall seconds.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from etc_agent.agent.flight_modes import AutopilotKind, autopilot_kind  # noqa: E402
from etc_agent.agent.vehicle_link import TYPE_MASK_POS, TYPE_MASK_POS_VEL_ACC, param_value  # noqa: E402
from etc_agent.coordination.setpoint_limits import (  # noqa: E402
    Drag,
    drag_from_params,
    drag_param_names,
    param_names,
)
from etc_agent.lab.manoeuvres import ALTITUDE, SETPOINT_HZ, Command, Manoeuvre, Track, stopped, tilt_deg  # noqa: E402

M = mavutil.mavlink
#: velocity used; position, acceleration, yaw and yaw rate ignored.
TYPE_MASK_VEL = (
    M.POSITION_TARGET_TYPEMASK_X_IGNORE
    | M.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | M.POSITION_TARGET_TYPEMASK_Z_IGNORE
    | M.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | M.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | TYPE_MASK_POS_VEL_ACC
)
#: position and velocity used (a hold: zero velocity), acceleration and yaw ignored.
TYPE_MASK_POS_VEL = (
    M.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | M.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | TYPE_MASK_POS_VEL_ACC
)
STREAMS_HZ = {M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: SETPOINT_HZ, M.MAVLINK_MSG_ID_ATTITUDE: SETPOINT_HZ}
_ZERO = (0.0, 0.0, 0.0)
#: A manoeuvre starts once the vehicle is within SETTLE_M of its hold point and slower than SETTLE_SPEED.
SETTLE_M, SETTLE_SPEED = 0.5, 0.2


class FlightError(RuntimeError):
    """The vehicle did not do what the flight needs (no heartbeat, never armed, no telemetry)."""


def _add(a, b) -> tuple[float, float, float]:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


class FlightClient:
    """``with FlightClient(url, name) as f: f.take_off(); track = f.fly(manoeuvre)``."""

    def __init__(self, url: str, name: str = "", heartbeat_s: float = 60.0) -> None:
        self.name = name or url
        self.m = mavutil.mavlink_connection(
            url, source_system=255, source_component=M.MAV_COMP_ID_MISSIONPLANNER
        )
        self.kind: AutopilotKind | None = None
        self.custom_mode = 0
        self.armed = False
        self.pos: tuple[float, float, float] | None = None
        self.vel: tuple[float, float, float] = _ZERO
        self.boot_ms = 0
        self.hold: tuple[float, float, float] | None = None  # streamed on every position while set
        self.acks: dict[int, int] = {}
        self.params: dict[str, float] = {}  # PARAM_VALUEs seen, decoded
        self.drag = Drag()  # fed forward into every acceleration setpoint (none until asked for)
        self.statustext = ""
        try:
            self._pump(lambda _msg: self.kind is not None, heartbeat_s, "an autopilot HEARTBEAT")
        except BaseException:
            self.m.close()
            raise

    def __enter__(self) -> FlightClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.m.close()

    # -- receiving ----------------------------------------------------------------------------------
    def _take(self, msg) -> None:
        mtype = msg.get_type()
        if mtype == "HEARTBEAT":
            if msg.get_srcComponent() != M.MAV_COMP_ID_AUTOPILOT1 or msg.type == M.MAV_TYPE_GCS:
                return
            if self.kind is None:
                self.kind = autopilot_kind(msg.autopilot)
                self.m.target_system = msg.get_srcSystem()
            self.custom_mode = msg.custom_mode
            self.armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        elif mtype == "LOCAL_POSITION_NED":
            self.pos, self.vel, self.boot_ms = (
                (msg.x, msg.y, msg.z),
                (msg.vx, msg.vy, msg.vz),
                msg.time_boot_ms,
            )
            if self.hold is not None:
                self.send(msg.time_boot_ms, Command(self.hold, _ZERO))
        elif mtype == "COMMAND_ACK":
            self.acks[msg.command] = msg.result
        elif mtype == "STATUSTEXT":
            self.statustext = msg.text
        elif mtype == "PARAM_VALUE":
            self.params[msg.param_id.rstrip("\x00")] = param_value(self.kind, msg.param_value, msg.param_type)

    def _pump(self, done: Callable[[object], bool], wall_s: float, what: str):
        """Take messages until ``done(msg)``; FlightError naming ``what`` after ``wall_s``."""
        deadline = time.monotonic() + wall_s
        while True:
            msg = self.m.recv_match(blocking=True, timeout=0.1)
            if msg is not None:
                self._take(msg)
                if done(msg):
                    return msg
            if time.monotonic() > deadline:
                last = f" (last STATUSTEXT: {self.statustext!r})" if self.statustext else ""
                raise FlightError(f"{self.name}: timed out after {wall_s:.0f} s waiting for {what}{last}")

    def wait_vehicle_s(self, seconds: float, wall_s: float = 60.0) -> None:
        """Take messages (holds flowing) for ``seconds`` of the vehicle's clock."""
        self._pump(lambda m: m.get_type() == "LOCAL_POSITION_NED", wall_s, "a position")
        end = self.boot_ms + seconds * 1000.0
        self._pump(lambda m: m.get_type() == "LOCAL_POSITION_NED" and m.time_boot_ms >= end, wall_s, "time")

    # -- sending ------------------------------------------------------------------------------------
    def send(self, boot_ms: int, c: Command) -> None:
        """SET_POSITION_TARGET_LOCAL_NED (LOCAL_NED) of ``c``: the mask says which parts it gives."""
        if c.pos is None:
            mask, pos, vel, acc = TYPE_MASK_VEL, _ZERO, c.vel, _ZERO
        elif c.vel is None:
            mask, pos, vel, acc = TYPE_MASK_POS, c.pos, _ZERO, _ZERO
        elif c.acc is None:
            mask, pos, vel, acc = TYPE_MASK_POS_VEL, c.pos, c.vel, _ZERO
        else:
            mask, pos, vel = TYPE_MASK_POS_VEL_ACC, c.pos, c.vel
            e, n, u = self.drag.compensate((vel[1], vel[0], -vel[2]), (c.acc[1], c.acc[0], -c.acc[2]))  # ENU
            acc = (n, e, -u)
        self.m.mav.set_position_target_local_ned_send(
            boot_ms, self.m.target_system, M.MAV_COMP_ID_AUTOPILOT1, M.MAV_FRAME_LOCAL_NED, mask,
            *pos, *vel, *acc, 0.0, 0.0,
        )  # fmt: skip

    def command(self, cmd: int, *params: float, wall_s: float = 5.0, resend_s: float = 1.0) -> int:
        """COMMAND_LONG and its COMMAND_ACK's result (holds keep flowing meanwhile), sent again with the
        confirmation field counting up every ``resend_s`` wall seconds without an ACK, as MAVLink's
        command protocol has a ground station do (a PX4 instance busy booting beside others has let
        one pass unanswered)."""
        p = list(params) + [0.0] * (7 - len(params))
        self.acks.pop(cmd, None)
        deadline = time.monotonic() + wall_s
        confirmation = 0
        while True:
            self.m.mav.command_long_send(
                self.m.target_system, M.MAV_COMP_ID_AUTOPILOT1, cmd, confirmation, *p
            )
            wait = min(resend_s, max(deadline - time.monotonic(), 0.0))
            try:
                self._pump(lambda _m: cmd in self.acks, wait, f"COMMAND_ACK of {cmd}")
                return self.acks[cmd]
            except FlightError as exc:
                if time.monotonic() >= deadline:
                    raise FlightError(f"{exc} (sent {confirmation + 1} times over {wall_s:.0f} s)") from None
            confirmation = min(confirmation + 1, 255)

    def set_param(self, name: str, value: float, wall_s: float = 10.0) -> float:
        """PARAM_SET (REAL32) and the value of the PARAM_VALUE that echoes it."""
        self.m.mav.param_set_send(
            self.m.target_system,
            M.MAV_COMP_ID_AUTOPILOT1,
            name.encode(),
            float(value),
            M.MAV_PARAM_TYPE_REAL32,
        )
        msg = self._pump(
            lambda m: m.get_type() == "PARAM_VALUE" and m.param_id.rstrip("\x00") == name, wall_s, f"{name}"
        )
        return float(msg.param_value)

    def read_params(self, names: tuple[str, ...], wall_s: float = 10.0) -> dict[str, float]:
        """PARAM_REQUEST_READ of each of ``names`` (asked again each wall second while unanswered); the
        ones answered within ``wall_s``, decoded (PX4's integers from their bytes)."""
        deadline = time.monotonic() + wall_s
        while True:
            missing = [n for n in names if n not in self.params]
            if not missing or time.monotonic() > deadline:
                return {n: self.params[n] for n in names if n in self.params}
            for name in missing:
                self.m.mav.param_request_read_send(
                    self.m.target_system, M.MAV_COMP_ID_AUTOPILOT1, name.encode(), -1
                )
            with contextlib.suppress(FlightError):  # not all answered within the second: ask again
                self._pump(lambda _m: all(n in self.params for n in names), 1.0, "parameters")

    def feed_drag_forward(self) -> Drag:
        """From now on every acceleration setpoint carries the drag the autopilot's parameters name, as
        the agent's do (module docstring); returns it (``Drag()``: none named)."""
        assert self.kind is not None
        names = (*param_names(self.kind.name), *drag_param_names(self.kind.name))
        self.drag = drag_from_params(self.kind.name, self.read_params(names))
        return self.drag

    def request_streams(self) -> None:
        for msg_id, hz in STREAMS_HZ.items():
            self.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)

    # -- flying -------------------------------------------------------------------------------------
    def in_guided(self) -> bool:
        return self.kind is not None and self.kind.in_guided(self.custom_mode)

    def _retry(self, what: str, attempt: Callable[[], bool], wall_s: float) -> None:
        deadline = time.monotonic() + wall_s
        while not attempt():
            if time.monotonic() > deadline:
                last = f" (last STATUSTEXT: {self.statustext!r})" if self.statustext else ""
                raise FlightError(f"{self.name}: {what} not done within {wall_s:.0f} s{last}")
            self.wait_vehicle_s(0.5)

    def enter_guided(self, wall_s: float = 60.0) -> None:
        """GUIDED / OFFBOARD; PX4: with a hold at the vehicle's place (or the hold set) streamed for 1
        vehicle second first."""
        assert self.kind is not None
        if self.kind.setpoints_before_mode:
            self._pump(lambda m: self.pos is not None, wall_s, "a position")
            if self.hold is None:
                self.hold = self.pos
            self.wait_vehicle_s(1.0)

        def attempt() -> bool:
            self.command(M.MAV_CMD_DO_SET_MODE, *self.kind.guided)
            self._pump(lambda m: m.get_type() == "HEARTBEAT", 5.0, "a HEARTBEAT")
            return self.in_guided()

        self._retry("GUIDED / OFFBOARD", attempt, wall_s)

    def take_off(self, altitude: float = ALTITUDE, wall_s: float = 240.0) -> None:
        """Arm, GUIDED / OFFBOARD and climb to ``altitude`` (module docstring), then hover 3 vehicle s."""
        assert self.kind is not None
        self.request_streams()
        self._pump(lambda m: self.pos is not None, wall_s, "a position (LOCAL_POSITION_NED)")
        ground = self.pos
        if self.kind.takeoff_by_command:

            def arm_and_go() -> bool:
                if self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) != M.MAV_RESULT_ACCEPTED:
                    return False
                guided = self.command(M.MAV_CMD_DO_SET_MODE, *self.kind.guided)
                took_off = self.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, altitude)
                return guided == took_off == M.MAV_RESULT_ACCEPTED

            self._retry("arming and taking off", arm_and_go, wall_s)
        else:
            self.hold = ground
            self.enter_guided(wall_s)
            self._retry(
                "arming",
                lambda: self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED,
                wall_s,
            )
        self.hold = (ground[0], ground[1], -altitude)
        if self.kind.takeoff_by_command:  # no setpoint until the takeoff is done: ArduCopter flies it
            self.hold = None
        self._pump(lambda m: self.pos is not None and -self.pos[2] > altitude - 0.15, wall_s, "the altitude")
        self.hold = (self.pos[0], self.pos[1], -altitude)
        self.wait_vehicle_s(3.0)

    def settle(self, point: tuple[float, float, float], min_s: float = 1.0, wall_s: float = 120.0) -> None:
        """Hold ``point`` (GUIDED / OFFBOARD again if the vehicle left it) for at least ``min_s`` vehicle
        seconds, until within SETTLE_M of it and below SETTLE_SPEED."""
        self.hold = point
        if not self.in_guided():
            self.enter_guided()
        self.wait_vehicle_s(min_s)

        def there(m) -> bool:
            if m.get_type() != "LOCAL_POSITION_NED" or self.pos is None:
                return False
            return math.dist(self.pos, point) < SETTLE_M and math.hypot(*self.vel) < SETTLE_SPEED

        self._pump(there, wall_s, f"the vehicle settled at {point}")

    def fly(self, man: Manoeuvre, settle_s: float = 1.0, wall_s: float = 300.0) -> Track:
        """Settle (:meth:`settle`) at the hold point (where the last manoeuvre ended, at ALTITUDE), then
        stream ``man`` from where the vehicle is and record it; hold where it ends."""
        self._pump(lambda m: self.pos is not None, wall_s, "a position")
        self.settle(self.hold or (self.pos[0], self.pos[1], -ALTITUDE), settle_s)
        start = self.pos
        tr = Track(man.name)
        self.hold = None
        t0: int | None = None
        wall0 = time.monotonic()
        deadline = wall0 + wall_s
        while True:
            msg = self.m.recv_match(type=["LOCAL_POSITION_NED", "ATTITUDE", "HEARTBEAT", "COMMAND_ACK"],
                                    blocking=True, timeout=1.0)  # fmt: skip
            if time.monotonic() > deadline:
                raise FlightError(f"{self.name}: {man.name} not flown within {wall_s:.0f} s")
            if msg is None:
                continue
            self._take(msg)
            mtype = msg.get_type()
            if mtype == "HEARTBEAT" and t0 is not None and tr.left_mode_at is None and not self.in_guided():
                tr.left_mode_at = (self.boot_ms - t0) / 1000.0
            if mtype == "ATTITUDE" and t0 is not None:
                tr.att_t.append((msg.time_boot_ms - t0) / 1000.0)
                tr.tilt_deg.append(tilt_deg(msg.roll, msg.pitch))
            if mtype != "LOCAL_POSITION_NED":
                continue
            if t0 is None:
                t0 = msg.time_boot_ms
            tau = (msg.time_boot_ms - t0) / 1000.0
            tr.t.append(tau)
            tr.pos.append((msg.x - start[0], msg.y - start[1], msg.z - start[2]))
            tr.vel.append((msg.vx, msg.vy, msg.vz))
            if tau <= man.stream_s:
                c = man.command(tau)
                self.send(
                    msg.time_boot_ms, Command(None if c.pos is None else _add(c.pos, start), c.vel, c.acc)
                )
                tr.last_setpoint_s = tau
            done = tau >= man.record_s or (
                man.end_when_stopped and tau > man.stream_s + 0.5 and stopped(tr.vel[-1])
            )
            if done:
                tr.wall_s, tr.vehicle_s = time.monotonic() - wall0, tau
                self.hold = (msg.x, msg.y, -ALTITUDE)
                return tr
