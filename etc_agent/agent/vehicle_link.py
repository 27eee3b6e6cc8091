"""The agent's MAVLink edge: one autopilot (the bundled SITL, ArduCopter or PX4) over pymavlink.

Shell only: it keeps the latest telemetry, sends commands and waits for their COMMAND_ACK, and streams
SET_POSITION_TARGET_LOCAL_NED.  The autopilot's conventions come from :mod:`etc_agent.agent.flight_modes`, the
frames from :class:`network.geo.LocalFrame`; waiting times are given in wall seconds by the caller (who
converts mission-time timeouts with the speedup).

URLs: ``tcp:HOST:PORT``, ``udpin:HOST:PORT`` (listen), ``udpout:HOST:PORT``, ``serial:/dev/ttyX:BAUD``.

Bad input is dropped and counted in ``counters``, never raised and never let into the telemetry:
undecodable bytes (``bad_data``), messages of an unknown id (``unknown``), messages of another system
than the autopilot's (``other_system``), COMMAND_ACKs addressed to another system (``ack_not_for_us``),
LOCAL_POSITION_NED with a non-finite value (``non_finite``) or beyond ``MAX_POSITION_M`` /
``MAX_SPEED_MS`` (``implausible``), origins / homes outside the globe (``implausible``).  So no NaN
position ever reaches the coordinator.

Signing (``signing_key``, 32 bytes, :func:`network.auth.read_key_file`): every message sent is signed
(MAVLink 2 signing) and every message received must carry a valid signature with that key and a fresh
timestamp; the rest is counted ``bad_signature`` and dropped (a forged message does not advance the
stream's timestamp: :func:`network.mavlink_signing.harden_mavlink_signing`).  With ``setup_signing`` the
link starts unsigned and :meth:`VehicleLink.connect` installs the key on the autopilot first
(:meth:`VehicleLink.install_signing_key`: SETUP_SIGNING, then signing on and a signed HEARTBEAT awaited).
"""

from __future__ import annotations

import math
import os
import struct
import time
from collections import Counter, deque
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from etc_agent.agent.flight_modes import AutopilotKind, autopilot_kind  # noqa: E402
from network.mavlink_signing import harden_mavlink_signing, signing_timestamp  # noqa: E402

#: SET_POSITION_TARGET_LOCAL_NED type_mask: position + velocity + acceleration used, yaw and yaw rate ignored.
TYPE_MASK_POS_VEL_ACC = (
    mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)
#: position only used (velocity, acceleration, yaw and yaw rate ignored).
TYPE_MASK_POS = (
    mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | TYPE_MASK_POS_VEL_ACC
)
#: Telemetry beyond these is not believed (metres from the local origin, metres per second).
MAX_POSITION_M = 1e5
MAX_SPEED_MS = 150.0

#: Telemetry the agent asks for (message id: rate in Hz of the vehicle's time).
STREAMS = {
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
}


#: MAV_PARAM_TYPE_UINT8 .. MAV_PARAM_TYPE_INT32 -> struct format of the value's four bytes.
_INT_PARAM_FORMATS = {1: "<B3x", 2: "<b3x", 3: "<H2x", 4: "<h2x", 5: "<I", 6: "<i"}


def param_value(kind: AutopilotKind | None, value: float, param_type: int) -> float:
    """A PARAM_VALUE's ``param_value`` as a number: an integer parameter of an autopilot that encodes
    bytewise (PX4: the int's bytes in the float field) is decoded from its bytes; anything else is the
    float itself (ArduPilot casts)."""
    fmt = _INT_PARAM_FORMATS.get(param_type)
    if kind is None or not kind.params_bytewise or fmt is None:
        return float(value)
    return float(struct.unpack(fmt, struct.pack("<f", value))[0])


class LinkError(RuntimeError):
    """The vehicle link cannot go on (no heartbeat, refused command, lost link)."""


def mavlink_url(url: str) -> tuple[str, int | None]:
    """Translate the agent's URL into pymavlink's device string (and baud rate for serial)."""
    kind, _, rest = url.partition(":")
    if kind == "serial":
        dev, _, baud = rest.rpartition(":")
        if not dev or not baud.isdigit():
            raise ValueError(
                f"--mavlink {url!r}: expected serial:/dev/ttyX:BAUD, e.g. serial:/dev/ttyACM0:921600"
            )
        return dev, int(baud)
    if kind in ("tcp", "udpin", "udpout", "udp") and rest.count(":") >= 1:
        host, _, port = rest.rpartition(":")
        if host and port.isdigit() and 0 < int(port) < 65536:
            return url, None
    raise ValueError(
        f"--mavlink {url!r}: expected tcp:HOST:PORT, udpin:HOST:PORT, udpout:HOST:PORT or serial:DEV:BAUD"
    )


@dataclass
class Telemetry:
    """The latest of what the vehicle said (wall receive times in ``*_at``)."""

    heartbeat_at: float = 0.0
    last_rx_at: float = 0.0
    base_mode: int = 0
    custom_mode: int = 0
    system_status: int = 0
    pos_ned: np.ndarray | None = None
    vel_ned: np.ndarray | None = None
    pos_at: float = 0.0
    pos_boot_ms: int | None = None  # LOCAL_POSITION_NED time_boot_ms: the vehicle's clock (at pos_at)
    origin: tuple[float, float, float] | None = None  # GPS_GLOBAL_ORIGIN (deg, deg, m AMSL)
    home: tuple[float, float, float] | None = None  # HOME_POSITION
    landed_state: int = 0

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


class VehicleLink:
    """``with VehicleLink(url, sysid_hint) as v: v.connect(...); v.poll(); v.send_setpoint(...)``."""

    def __init__(
        self,
        url: str,
        source_system: int = 245,
        log_statustext: bool = True,
        signing_key: bytes | None = None,
        setup_signing: bool = False,
    ) -> None:
        if signing_key is not None and len(signing_key) != 32:
            raise ValueError(f"MAVLink signing key: {len(signing_key)} bytes, expected 32")
        if setup_signing and signing_key is None:
            raise ValueError("setup_signing needs the signing key to install")
        self.url = url
        self.signing_key = signing_key
        self.setup_signing = setup_signing
        self.signing = False  # whether the link signs and verifies now
        self.device, self.baud = mavlink_url(url)
        self.source_system = source_system
        self.conn = None
        self.target_system = 0
        self.kind: AutopilotKind | None = None
        self.tm = Telemetry()
        self.acks: dict[int, int] = {}
        self.params: dict[str, float] = {}  # PARAM_VALUE answers (finite values only)
        self.statustext: deque[str] = deque(maxlen=50)
        self.counters: Counter = Counter()
        self._boot = time.monotonic()

    # -- lifecycle ----------------------------------------------------------------------------------
    def __enter__(self) -> VehicleLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def open(self) -> None:
        kwargs = dict(source_system=self.source_system, source_component=mavlink.MAV_COMP_ID_ONBOARD_COMPUTER)
        if self.baud is not None:
            kwargs["baud"] = self.baud
        if self.device.startswith("tcp:"):
            kwargs["autoreconnect"] = True
        try:
            self.conn = mavutil.mavlink_connection(self.device, **kwargs)
        except OSError as exc:
            raise LinkError(f"cannot open the vehicle link {self.url}: {exc}") from exc
        if self.signing_key is not None and not self.setup_signing:
            self._sign()

    def _sign(self) -> None:
        """Sign everything sent from now on and take only what verifies."""
        self.conn.setup_signing(self.signing_key, sign_outgoing=True, allow_unsigned_callback=None)
        self.conn.first_byte = False  # no protocol auto-switch: it would replace the signed codec
        harden_mavlink_signing(self.conn.mav)
        self.signing = True

    def close(self) -> None:
        if self.conn is not None:
            try:
                self.conn.close()
            finally:
                self.conn = None

    # -- receiving ----------------------------------------------------------------------------------
    def poll(self) -> int:
        """Read everything waiting (non-blocking); returns the number of messages taken."""
        n = 0
        if self.conn is None:
            return 0
        while True:
            try:
                msg = self.conn.recv_match(blocking=False)
            except Exception as exc:  # a reset socket, an undecodable frame: never let it out
                self.counters["rx_errors"] += 1
                self.counters[f"rx_error_{type(exc).__name__}"] += 1
                return n
            if msg is None:
                return n
            n += 1
            self._take(msg)

    def _take(self, msg) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            bad_sig = "signature" in str(getattr(msg, "reason", ""))
            self.counters["bad_signature" if bad_sig else "bad_data"] += 1
            return
        if mtype.startswith("UNKNOWN_"):
            self.counters["unknown"] += 1
            return
        src, comp = msg.get_srcSystem(), msg.get_srcComponent()
        now = time.monotonic()
        if self.target_system and src != self.target_system:
            self.counters["other_system"] += 1
            return
        self.counters["rx"] += 1
        self.tm.last_rx_at = now
        if mtype == "HEARTBEAT":
            if comp != mavlink.MAV_COMP_ID_AUTOPILOT1 or msg.type == mavlink.MAV_TYPE_GCS:
                return
            if not self.target_system:
                self.target_system = src
            if self.kind is None:
                self.kind = autopilot_kind(msg.autopilot)
            self.tm.heartbeat_at = now
            self.tm.base_mode, self.tm.custom_mode = msg.base_mode, msg.custom_mode
            self.tm.system_status = msg.system_status
        elif mtype == "LOCAL_POSITION_NED":
            pos, vel = (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz)
            if not all(math.isfinite(v) for v in (*pos, *vel)):
                self.counters["non_finite"] += 1
            elif max(map(abs, pos)) > MAX_POSITION_M or max(map(abs, vel)) > MAX_SPEED_MS:
                self.counters["implausible"] += 1
            else:
                self.tm.pos_ned = np.array(pos, dtype=float)
                self.tm.vel_ned = np.array(vel, dtype=float)
                self.tm.pos_at = now
                self.tm.pos_boot_ms = int(msg.time_boot_ms)
        elif mtype in ("GPS_GLOBAL_ORIGIN", "HOME_POSITION"):
            geo = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
            if abs(geo[0]) > 90.0 or abs(geo[1]) > 180.0:
                self.counters["implausible"] += 1
            elif mtype == "HOME_POSITION":
                self.tm.home = geo
            else:
                self.tm.origin = geo
        elif mtype == "EXTENDED_SYS_STATE":
            self.tm.landed_state = msg.landed_state
        elif mtype == "COMMAND_ACK":
            if getattr(msg, "target_system", 0) not in (0, self.source_system):
                self.counters["ack_not_for_us"] += 1
            else:
                self.acks[msg.command] = msg.result
        elif mtype == "STATUSTEXT":
            self.statustext.append(msg.text)
        elif mtype == "PARAM_VALUE":
            name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else ""
            value = param_value(self.kind, msg.param_value, msg.param_type)
            if name and math.isfinite(value):
                self.params[name] = value
            else:
                self.counters["bad_param"] += 1

    def wait(self, predicate, timeout_wall: float, what: str, every=None) -> None:
        """Poll until ``predicate()`` holds; call ``every()`` each 0.1 s (e.g. to keep setpoints
        flowing); raise LinkError naming ``what`` after ``timeout_wall`` seconds."""
        deadline = time.monotonic() + timeout_wall
        next_every = 0.0
        while True:
            self.poll()
            if predicate():
                return
            now = time.monotonic()
            if now > deadline:
                last = f" (last STATUSTEXT: {self.statustext[-1]!r})" if self.statustext else ""
                raise LinkError(f"{self.url}: timed out after {timeout_wall:.1f} s waiting for {what}{last}")
            if every is not None and now >= next_every:
                every()
                next_every = now + 0.1
            time.sleep(0.005)

    def connect(self, timeout_wall: float) -> AutopilotKind:
        """Open the link and wait for an autopilot HEARTBEAT (component 1); with ``setup_signing``, then
        install the key (:meth:`install_signing_key`)."""
        if self.conn is None:
            self.open()
        self.wait(lambda: self.kind is not None, timeout_wall, "an autopilot HEARTBEAT (component 1)")
        assert self.kind is not None
        if self.setup_signing and not self.signing:
            self.install_signing_key(timeout_wall)
        return self.kind

    def install_signing_key(self, timeout_wall: float) -> None:
        """Send SETUP_SIGNING (the key, and the signing timestamp of now as its initial timestamp) to the
        autopilot over the still unsigned link, then sign the link and wait for a HEARTBEAT that verifies
        with the key (the autopilot took it).  ArduPilot stores the key and signs from then on; it takes an
        unsigned SETUP_SIGNING on a link it trusts (docs/runbook.md)."""
        assert self.signing_key is not None
        now = signing_timestamp(time.time())
        self.conn.mav.setup_signing_send(
            self.target_system, mavlink.MAV_COMP_ID_AUTOPILOT1, self.signing_key, now
        )
        self.counters["setup_signing_sent"] += 1
        self._sign()
        before = self.tm.heartbeat_at
        self.wait(
            lambda: self.tm.heartbeat_at > before,
            timeout_wall,
            "a signed HEARTBEAT after SETUP_SIGNING (did the autopilot take the key?)",
        )

    # -- sending ------------------------------------------------------------------------------------
    def _time_boot_ms(self) -> int:
        return int((time.monotonic() - self._boot) * 1000) & 0xFFFFFFFF

    def send_heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(
            mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE
        )

    def command(self, cmd: int, *params: float, timeout_wall: float = 2.0, retries: int = 3) -> int:
        """COMMAND_LONG with retransmission until its COMMAND_ACK; returns MAV_RESULT (or raises)."""
        p = list(params) + [0.0] * (7 - len(params))
        for attempt in range(retries):
            self.acks.pop(cmd, None)
            self.conn.mav.command_long_send(
                self.target_system, mavlink.MAV_COMP_ID_AUTOPILOT1, cmd, attempt, *p
            )
            self.counters["commands"] += 1
            deadline = time.monotonic() + timeout_wall / retries
            while time.monotonic() < deadline:
                self.poll()
                if cmd in self.acks:
                    return self.acks[cmd]
                time.sleep(0.005)
        raise LinkError(f"{self.url}: no COMMAND_ACK for command {cmd} after {retries} tries")

    def request_streams(self, streams: dict[int, float] = STREAMS) -> None:
        for msg_id, hz in streams.items():
            self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)
        self.request_origin()

    def request_origin(self) -> None:
        """Ask for GPS_GLOBAL_ORIGIN and HOME_POSITION (MAV_CMD_REQUEST_MESSAGE, not waiting for the ACK):
        an autopilot answers only once it has them (ArduCopter: when its EKF has set the origin), so a
        caller waiting for them asks again."""
        for msg_id in (mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, mavlink.MAVLINK_MSG_ID_HOME_POSITION):
            self.conn.mav.command_long_send(
                self.target_system,
                mavlink.MAV_COMP_ID_AUTOPILOT1,
                mavlink.MAV_CMD_REQUEST_MESSAGE,
                0,
                msg_id,
                0,
                0,
                0,
                0,
                0,
                0,
            )
            self.counters["commands"] += 1

    def read_params(self, names: tuple[str, ...], timeout_wall: float, tries: int = 3) -> dict[str, float]:
        """PARAM_REQUEST_READ (by name, index -1) for each of ``names``, re-asked up to ``tries`` times;
        returns the values that came back as PARAM_VALUE within ``timeout_wall`` (a name the autopilot
        does not have is simply absent)."""
        deadline = time.monotonic() + timeout_wall
        for _ in range(tries):
            for name in names:
                if name not in self.params:
                    self.conn.mav.param_request_read_send(
                        self.target_system, mavlink.MAV_COMP_ID_AUTOPILOT1, name.encode(), -1
                    )
            t_try = min(deadline, time.monotonic() + timeout_wall / tries)
            while time.monotonic() < t_try and not all(n in self.params for n in names):
                self.poll()
                time.sleep(0.005)
        return {n: self.params[n] for n in names if n in self.params}

    def set_mode(self, params: tuple[float, float, float]) -> int:
        return self.command(mavlink.MAV_CMD_DO_SET_MODE, *params)

    def send_setpoint(self, pos_ned, vel_ned=None, acc_ned=None) -> None:
        """SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED (pos + vel + acc, or pos only)."""
        if vel_ned is None:
            mask, vel_ned, acc_ned = TYPE_MASK_POS, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        else:
            mask = TYPE_MASK_POS_VEL_ACC
            if acc_ned is None:
                acc_ned = (0.0, 0.0, 0.0)
        self.conn.mav.set_position_target_local_ned_send(
            self._time_boot_ms(),
            self.target_system,
            mavlink.MAV_COMP_ID_AUTOPILOT1,
            mavlink.MAV_FRAME_LOCAL_NED,
            mask,
            *(float(x) for x in pos_ned),
            *(float(x) for x in vel_ned),
            *(float(x) for x in acc_ned),
            0.0,
            0.0,
        )
        self.counters["setpoints"] += 1

    # -- state ------------------------------------------------------------------------------------
    def silent_for(self) -> float:
        """Wall seconds since the vehicle last said anything (inf before the first message)."""
        return time.monotonic() - self.tm.last_rx_at if self.tm.last_rx_at else float("inf")

    def in_guided(self) -> bool:
        return self.kind is not None and self.kind.in_guided(self.tm.custom_mode)
