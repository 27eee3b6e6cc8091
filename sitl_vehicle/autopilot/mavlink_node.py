"""The SITL vehicle's MAVLink protocol node: bytes in, autopilot calls, bytes out; no sockets.

``MavlinkNode`` (no I/O): bytes in on a link -> decoded messages -> autopilot calls / parameter protocol /
stream settings -> encoded bytes out, by link (``take_output``).  Rules:

* links (``open_link``): the vehicle speaks on several MAVLink channels at once, as an autopilot does on
  its serial ports and UDP links; each has its own parser, sequence numbers and stream rates.  A stream
  request (SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM) changes only the link it came in on, as the MAVLink
  message-rate rule says and ArduPilot (per serial port, its SRn_ rates) and PX4 (per MAVLink instance) do:
  a ground station cannot slow or stop another link's streams.  A link starts with what the personality
  streams unasked: ArduCopter nothing; PX4 its default set, and on a ground-station link
  (``ground_station``) what PX4 SITL's GCS link streams (``telemetry.PX4_GCS_LINK_RATES``).  Replies
  (COMMAND_ACK, PARAM_VALUE of a read or list, MESSAGE_INTERVAL, a requested message, TIMESYNC) go to
  the link that asked; HEARTBEAT (1 Hz), STATUSTEXT, the once-only home and origin, and the PARAM_VALUE
  of a changed parameter go to every link.  Any link may command the vehicle; a link nobody listens to
  (``producing`` False) is not fed;

* messages whose ``target_system`` is neither ours nor 0 (broadcast), or whose ``target_component`` is
  neither 1 nor 0, are ignored and counted (``wrong_target``); undecodable bytes (``bad_data``) and
  messages it does not handle (``unhandled``) are counted; a handler error is counted, never raised;
* COMMAND_LONG/COMMAND_INT are answered with COMMAND_ACK (``target_*`` = the sender): the autopilot's
  commands, 511 SET_MESSAGE_INTERVAL (param2 us, -1 off, 0 default), 510 GET_MESSAGE_INTERVAL, 512
  REQUEST_MESSAGE, 520 REQUEST_AUTOPILOT_CAPABILITIES, 410 GET_HOME_POSITION; others UNSUPPORTED;
* SET_MODE is acknowledged as ArduPilot does (COMMAND_ACK with command = 11);
* REQUEST_DATA_STREAM sets a group of streams (``telemetry.DATA_STREAMS``), no ACK;
* TIMESYNC with tc1 = 0 is answered with tc1 = our simulated time in ns and the sender's ts1;
* PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET -> PARAM_VALUE (a rejected set answers the
  unchanged value; an unknown name gets no answer, as on ArduPilot).
* signing (``signing_key``, 32 bytes): every message sent on every link is signed (MAVLink 2 signing,
  timestamps from the wall clock, link id = the link's id), and a received message is handled only if its
  signature verifies with the key and its timestamp is fresh for its stream (the streams' timestamps are
  shared by all links, so a message captured on one link cannot be replayed on another); the only
  unsigned ones let in are HEARTBEAT and RADIO_STATUS, as ArduPilot lets RADIO_STATUS in.  The rest are
  dropped: ``signature_rejected`` counts them all, ``signature_rejected_<reason>`` by reason
  (``unsigned``, ``bad_signature``, ``replayed``: a timestamp not newer than its stream's),
  ``rejected_commands`` those that would command the vehicle (COMMAND_LONG/INT, SET_MODE,
  SET_POSITION_TARGET_*, PARAM_SET, SETUP_SIGNING, ...), and a forged message cannot advance a stream's
  timestamp (:func:`network.mavlink_signing.harden_mavlink_signing`);
* SETUP_SIGNING installs its key (``signing_key_installed``) and signs from then on, as ArduPilot does; a
  vehicle that has a key takes it only signed with that key (the rule above), one without a key from
  anyone who can reach its port (ArduPilot: its USB port).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from network.geo import enu_to_ned as _enu_to_ned
from network.geo import geodetic_to_enu
from network.mavlink_signing import SignatureVerdict, harden_mavlink_signing, signing_timestamp
from sitl_vehicle.autopilot import framing
from sitl_vehicle.autopilot.params import ParamTable
from sitl_vehicle.autopilot.state_machine import MASK_POS, FlightStack, TargetOutcome
from sitl_vehicle.autopilot.telemetry import (
    DATA_STREAMS,
    PX4_DEFAULT_RATES,
    PX4_GCS_LINK_RATES,
    STREAMABLE,
    Home,
    StreamSchedule,
    Telemetry,
)

M = mavlink
log = logging.getLogger(__name__)
DEFAULT_STREAM_HZ = 4.0  # SET_MESSAGE_INTERVAL with interval 0 ("default rate") on a message without one
MAX_STREAM_HZ = 400.0
#: SET_POSITION_TARGET_GLOBAL_INT frames taken: altitude AMSL, or above home (terrain altitude = home's).
_GLOBAL_FRAMES = (
    M.MAV_FRAME_GLOBAL_INT,
    M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
)
OUTBUF_LIMIT = 1 << 20  # bytes queued for a slow client before further output is dropped
UNSIGNED_ALLOWED = frozenset({M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_RADIO_STATUS})
COMMANDING = frozenset(
    {
        M.MAVLINK_MSG_ID_COMMAND_LONG,
        M.MAVLINK_MSG_ID_COMMAND_INT,
        M.MAVLINK_MSG_ID_SET_MODE,
        M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
        M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT,
        M.MAVLINK_MSG_ID_PARAM_SET,
        M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM,
        M.MAVLINK_MSG_ID_SETUP_SIGNING,
    }
)


class _Sink:
    """File-like target of pymavlink's ``MAVLink.send``: collects encoded messages."""

    def __init__(self) -> None:
        self.chunks: list[bytes] = []

    def write(self, buf: bytes) -> None:
        self.chunks.append(bytes(buf))


@dataclass
class Link:
    """One MAVLink channel: its own codec (parser, sequence numbers, outgoing signing timestamp), stream
    schedule and output.  ``producing``: whether anyone takes its output (a channel nobody listens to is
    not fed)."""

    id: int
    mav: mavlink.MAVLink
    sink: _Sink
    streams: StreamSchedule
    defaults: dict[int, float]
    producing: bool = True


class MavlinkNode:
    """The vehicle's MAVLink protocol engine (no sockets, no clocks: time is ``stack.t``)."""

    def __init__(
        self,
        stack: FlightStack,
        params: ParamTable,
        home: Home,
        sysid: int,
        signing_key: bytes | None = None,
    ) -> None:
        self.stack = stack
        self.autopilot = stack.autopilot
        self.params = params
        self.home = home
        self.sysid = sysid
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=M.MAV_COMP_ID_AUTOPILOT1)  # builds
        self.links: dict[int, Link] = {}
        self._next_link = 0
        self.signing_key: bytes | None = None
        self._stream_timestamps: dict[tuple[int, int, int], int] = {}  # shared by every link
        if signing_key is not None:
            if len(signing_key) != 32:
                raise ValueError(f"MAVLink signing key: {len(signing_key)} bytes, expected 32")
            self._sign(signing_key, signing_timestamp(time.time()))
        self.telemetry = Telemetry(self.mav, stack, home, uid=0x5E11_0000 + sysid)
        self.counters: dict[str, int] = {}
        self.received: list[bytes] = []  # raw incoming messages since the last drain (for the tlog)
        self.record_input = True  # keep them in ``received`` (the shell turns it off without a tlog)
        self._next_heartbeat = 0.0
        self._home_sent = False
        self.on_param_set: Callable[[str], None] | None = None  # called after a parameter changed

    # --------------------------------------------------------------------------------------- links
    def open_link(self, ground_station: bool = False) -> int:
        """A new channel (module docstring: what it streams from the start); returns its id."""
        lid, self._next_link = self._next_link, self._next_link + 1
        mav = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=M.MAV_COMP_ID_AUTOPILOT1)
        mav.robust_parsing = True
        sink = _Sink()
        mav.file = sink
        if not self.autopilot.personality.is_px4:
            defaults: dict[int, float] = {}
        else:
            defaults = PX4_GCS_LINK_RATES if ground_station else PX4_DEFAULT_RATES
        link = Link(lid, mav, sink, StreamSchedule(), dict(defaults))
        for msg_id, hz in defaults.items():
            link.streams.set_rate(msg_id, hz, self.stack.t)
        self.links[lid] = link
        if self.signing_key is not None:
            self._sign_link(link, signing_timestamp(time.time()))
        return lid

    def close_link(self, lid: int) -> None:
        self.links.pop(lid, None)

    def set_producing(self, lid: int, producing: bool) -> None:
        self.links[lid].producing = producing

    def reset_input(self, lid: int) -> None:
        """Forget a partial incoming message (a new client took the channel)."""
        mav = self.links[lid].mav
        mav.buf = bytearray()
        mav.buf_index = 0

    # ------------------------------------------------------------------------------------ plumbing
    def _sign(self, key: bytes, timestamp: int) -> None:
        """Sign everything sent with ``key`` from now on, on every link, and take only what verifies
        (module docstring)."""
        self.signing_key = key
        self._stream_timestamps.clear()
        for link in self.links.values():
            self._sign_link(link, timestamp)

    def _sign_link(self, link: Link, timestamp: int) -> None:
        sg = link.mav.signing
        first = sg.secret_key is None
        sg.secret_key, sg.sign_outgoing, sg.link_id = self.signing_key, True, link.id & 0xFF
        sg.timestamp = max(timestamp, signing_timestamp(time.time()))
        sg.stream_timestamps = self._stream_timestamps
        if first:
            verdict = harden_mavlink_signing(link.mav)
            sg.allow_unsigned_callback = lambda _mav, msg_id: self._allow_unsigned(verdict, msg_id)

    def _allow_unsigned(self, verdict: SignatureVerdict, msg_id: int) -> bool:
        """pymavlink's question for a message without a valid signature: let it in?"""
        reason = verdict.take()
        if msg_id in UNSIGNED_ALLOWED:
            return True
        self.count(f"signature_rejected_{reason}")
        if msg_id in COMMANDING:
            self.count("rejected_commands")
        return False

    def count(self, key: str, n: int = 1) -> None:
        self.counters[key] = self.counters.get(key, 0) + n

    def _send(self, link: Link, msg: mavlink.MAVLink_message | None) -> None:
        if msg is not None:
            framing.send(link.mav, msg)
            self.count("tx")

    def broadcast(self, msg: mavlink.MAVLink_message | None) -> None:
        """``msg`` on every link somebody listens to."""
        for link in self.links.values():
            if link.producing:
                self._send(link, msg)

    def take_output(self) -> dict[int, list[bytes]]:
        """Encoded messages produced since the last call, by link id (links without output left out)."""
        out = {}
        for lid, link in self.links.items():
            if link.sink.chunks:
                out[lid], link.sink.chunks = link.sink.chunks, []
        return out

    def feed(self, lid: int, data: bytes) -> None:
        """Parse bytes that came in on link ``lid`` and handle every complete message."""
        link = self.links[lid]
        try:
            msgs = link.mav.parse_buffer(data) or []
        except Exception:  # pymavlink can still raise on pathological input
            self.count("parse_errors")
            self.reset_input(lid)
            return
        for msg in msgs:
            self.handle(link, msg)

    def handle(self, link: Link, msg: mavlink.MAVLink_message) -> None:
        if isinstance(msg, M.MAVLink_bad_data):
            self.count("signature_rejected" if "signature" in str(msg.reason) else "bad_data")
            return
        if isinstance(msg, M.MAVLink_unknown):
            self.count("unknown_msgs")
            return
        self.count("rx")
        if self.record_input:
            self.received.append(bytes(msg.get_msgbuf()))
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        if ts not in (0, self.sysid) or tc not in (0, M.MAV_COMP_ID_AUTOPILOT1):
            self.count("wrong_target")
            return
        handler = self._handlers.get(msg.get_msgId())
        if handler is None:
            self.count("unhandled")
            return
        try:
            handler(self, link, msg)
        except Exception as exc:  # bad input never crashes the vehicle
            self.count("handler_errors")
            log.error("error handling %s: %r", msg.get_type(), exc)

    # ---------------------------------------------------------------------------------- per frame
    def frame(self) -> None:
        """After each simulation frame: heartbeat, STATUSTEXT (every link), each link's due streams (a
        message due on several links is built once)."""
        t = self.stack.t
        if t + 1e-9 >= self._next_heartbeat:
            self._next_heartbeat = max(self._next_heartbeat + 1.0, t + 0.5)
            self.broadcast(self.telemetry.heartbeat())
        if not self._home_sent and self.autopilot.estimator_ready:
            self._home_sent = True  # ArduPilot announces the origin and home once the EKF has them
            self.broadcast(self.telemetry.gps_global_origin())
            self.broadcast(self.telemetry.home_position())
        self.flush_statustext()
        built: dict[int, mavlink.MAVLink_message | None] = {}
        for link in self.links.values():
            if not link.producing:
                continue
            for msg_id in link.streams.due(t):
                if msg_id not in built:
                    built[msg_id] = self.telemetry.build(msg_id)
                self._send(link, built[msg_id])

    def next_due(self) -> float:
        """The simulated time :meth:`frame` next has something to send at: the heartbeat or a stream of a
        link somebody listens to."""
        t = self._next_heartbeat
        for link in self.links.values():
            if link.producing:
                t = min(t, link.streams.next_time())
        return t

    def flush_statustext(self) -> None:
        for severity, text in self.autopilot.outbox:
            self.broadcast(self.mav.statustext_encode(severity, text.encode()[:50]))
        self.autopilot.outbox.clear()

    # ------------------------------------------------------------------------------------ handlers
    def _ack(self, link: Link, msg: mavlink.MAVLink_message, command: int, result: int) -> None:
        self.count(f"ack_{result}")
        ack = self.mav.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
        self._send(link, ack)

    def _on_command_long(self, link: Link, msg: mavlink.MAVLink_message) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        self._command(link, msg, msg.command, p)

    def _on_command_int(self, link: Link, msg: mavlink.MAVLink_message) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        self._command(link, msg, msg.command, p)

    def _command(self, link: Link, msg: mavlink.MAVLink_message, cmd: int, p: tuple[float, ...]) -> None:
        t, state = self.stack.t, self.stack.state()
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(link, p[0], p[1])
        elif cmd == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            result = self._get_interval(link, p[0])
        elif cmd in (
            M.MAV_CMD_REQUEST_MESSAGE,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
            M.MAV_CMD_GET_HOME_POSITION,
        ):
            wanted = {
                M.MAV_CMD_REQUEST_MESSAGE: p[0],
                M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                M.MAV_CMD_GET_HOME_POSITION: M.MAVLINK_MSG_ID_HOME_POSITION,
            }[cmd]
            known = self._known(wanted)
            reply = self.telemetry.build(int(wanted)) if known else None
            if reply is not None:
                result = M.MAV_RESULT_ACCEPTED
            else:  # a message it has but cannot build yet (no home), or one it does not have
                result = M.MAV_RESULT_FAILED if known else M.MAV_RESULT_DENIED
            self._ack(link, msg, cmd, result)
            self._send(link, reply)
            return
        else:
            try:
                result = self.autopilot.command(t, int(cmd), p, state)
            except Exception as exc:  # answer FAILED rather than leave the client waiting
                self.count("handler_errors")
                log.error("error in command %s: %r", cmd, exc)
                result = M.MAV_RESULT_FAILED
            if result == M.MAV_RESULT_UNSUPPORTED:
                self.count("unsupported_commands")
        self._ack(link, msg, cmd, result)
        self.flush_statustext()

    def _known(self, msg_id: float) -> bool:
        return math.isfinite(msg_id) and int(msg_id) in STREAMABLE

    def _set_interval(self, link: Link, msg_id: float, interval_us: float) -> int:
        if not self._known(msg_id) or not math.isfinite(interval_us):
            return M.MAV_RESULT_DENIED
        mid = int(msg_id)
        if interval_us < 0:
            link.streams.set_rate(mid, 0.0, self.stack.t)
        elif interval_us == 0:
            hz = link.defaults.get(mid) or PX4_DEFAULT_RATES.get(mid, DEFAULT_STREAM_HZ)
            link.streams.set_rate(mid, hz, self.stack.t)
        else:
            link.streams.set_rate(mid, min(1e6 / interval_us, MAX_STREAM_HZ), self.stack.t)
        return M.MAV_RESULT_ACCEPTED

    def _get_interval(self, link: Link, msg_id: float) -> int:
        if not self._known(msg_id):
            return M.MAV_RESULT_DENIED
        mid = int(msg_id)
        interval = 1.0 if mid == M.MAVLINK_MSG_ID_HEARTBEAT else link.streams.interval(mid)
        us = -1 if interval is None else int(interval * 1e6)
        self._send(link, self.mav.message_interval_encode(mid, us))
        return M.MAV_RESULT_ACCEPTED

    def _on_set_mode(self, link: Link, msg: mavlink.MAVLink_message) -> None:
        ap = self.autopilot
        if not msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self._ack(link, msg, M.MAVLINK_MSG_ID_SET_MODE, M.MAV_RESULT_DENIED)
            return
        mode = ap.personality.decode(msg.custom_mode)
        result = ap.set_mode(self.stack.t, mode, msg.custom_mode, self.stack.state())
        self._ack(link, msg, M.MAVLINK_MSG_ID_SET_MODE, result)
        self.flush_statustext()

    def _on_request_data_stream(self, link: Link, msg: mavlink.MAVLink_message) -> None:
        group = DATA_STREAMS.get(msg.req_stream_id)
        if group is None:
            self.count("unknown_data_stream")
            return
        hz = float(msg.req_message_rate) if msg.start_stop else 0.0
        for mid in group:
            link.streams.set_rate(mid, hz, self.stack.t)

    def _on_timesync(self, link: Link, msg: mavlink.MAVLink_message) -> None:
        if msg.tc1 == 0:
            self._send(link, self.mav.timesync_encode(int(self.stack.t * 1e9), msg.ts1))

    def _position_target(
        self, msg: mavlink.MAVLink_message, frame: int, pos: tuple[float, float, float]
    ) -> None:
        outcome = self.autopilot.position_target(
            self.stack.t,
            frame,
            msg.type_mask,
            pos,
            (msg.vx, msg.vy, msg.vz),
            (msg.afx, msg.afy, msg.afz),
            msg.yaw,
            msg.yaw_rate,
            self.stack.state(),
        )
        self.count(f"setpoints_{outcome.value}")
        if outcome is TargetOutcome.INVALID:
            self.flush_statustext()

    def _on_set_position_target_local_ned(self, link: Link, msg: mavlink.MAVLink_message) -> None:
        self._position_target(msg, msg.coordinate_frame, (msg.x, msg.y, msg.z))

    def _on_set_position_target_global_int(self, link: Link, msg: mavlink.MAVLink_message) -> None:
        """Global targets become LOCAL_NED ones: frames 5 (AMSL), 6 and 11 (relative to home)."""
        if msg.type_mask & MASK_POS:
            self._position_target(msg, M.MAV_FRAME_LOCAL_NED, (0.0, 0.0, 0.0))
            return
        if (
            msg.coordinate_frame not in _GLOBAL_FRAMES
            or abs(msg.lat_int) > 900_000_000
            or abs(msg.lon_int) > 1_800_000_000
        ):
            self.count("setpoints_invalid")
            return
        alt = msg.alt if msg.coordinate_frame == M.MAV_FRAME_GLOBAL_INT else msg.alt + self.home.alt
        ned = _enu_to_ned(geodetic_to_enu(msg.lat_int * 1e-7, msg.lon_int * 1e-7, alt, self.home.origin))
        self._position_target(msg, M.MAV_FRAME_LOCAL_NED, (float(ned[0]), float(ned[1]), float(ned[2])))

    def _param_value(self, name: str, link: Link | None) -> None:
        """PARAM_VALUE of ``name`` on ``link`` (None: every link, as after a PARAM_SET)."""
        pt = self.params
        msg = self.mav.param_value_encode(
            name.encode(), pt.wire_value(name), pt.ptype(name), len(pt), pt.index(name)
        )
        if link is None:
            self.broadcast(msg)
        else:
            self._send(link, msg)

    def _on_param_request_list(self, link: Link, msg: mavlink.MAVLink_message) -> None:
        for name in self.params.names():
            self._param_value(name, link)

    @staticmethod
    def _param_name(raw: str | bytes) -> str:
        if isinstance(raw, bytes):
            raw = raw.decode("ascii", errors="replace")
        return raw.split("\x00", 1)[0]

    def _on_param_request_read(self, link: Link, msg: mavlink.MAVLink_message) -> None:
        name = (
            self.params.name_at(msg.param_index) if msg.param_index >= 0 else self._param_name(msg.param_id)
        )
        if name is None or not self.params.has(name):
            self.count("param_unknown")
            return
        self._param_value(name, link)

    def _on_param_set(self, link: Link, msg: mavlink.MAVLink_message) -> None:
        name = self._param_name(msg.param_id)
        if not self.params.has(name):
            self.count("param_unknown")
            return
        value = self.params.from_wire(name, msg.param_value, msg.param_type)
        if not self.params.set(name, value):
            self.count("param_rejected")
        elif self.on_param_set is not None:
            self.on_param_set(name)
        self._param_value(name, None)

    def _on_heartbeat(self, link: Link, msg: mavlink.MAVLink_message) -> None:
        self.count("gcs_heartbeats")

    def _on_setup_signing(self, link: Link, msg: mavlink.MAVLink_message) -> None:
        key = bytes(msg.secret_key)
        if len(key) != 32 or key == bytes(32):
            self.count("bad_setup_signing")
            return
        self._sign(key, int(msg.initial_timestamp))
        self.count("signing_key_installed")

    _handlers = {
        M.MAVLINK_MSG_ID_HEARTBEAT: _on_heartbeat,
        M.MAVLINK_MSG_ID_SETUP_SIGNING: _on_setup_signing,
        M.MAVLINK_MSG_ID_COMMAND_LONG: _on_command_long,
        M.MAVLINK_MSG_ID_COMMAND_INT: _on_command_int,
        M.MAVLINK_MSG_ID_SET_MODE: _on_set_mode,
        M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM: _on_request_data_stream,
        M.MAVLINK_MSG_ID_TIMESYNC: _on_timesync,
        M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: _on_set_position_target_local_ned,
        M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT: _on_set_position_target_global_int,
        M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: _on_param_request_list,
        M.MAVLINK_MSG_ID_PARAM_REQUEST_READ: _on_param_request_read,
        M.MAVLINK_MSG_ID_PARAM_SET: _on_param_set,
    }
