"""Outgoing MAVLink messages built from the flight stack, and the per-message stream schedule.

Pure: builders read a ``FlightStack`` and the home position and return pymavlink message objects;
``StreamSchedule`` decides, from simulated time, which streamed messages are due.  The endpoint encodes
and sends them.

Units on the wire (common.xml): lat/lon degE7, altitudes mm, GLOBAL_POSITION_INT velocities cm/s, heading
cdeg, time_boot_ms = simulated milliseconds since boot.  Local NED is relative to home (the EKF origin).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from network.geo import enu_to_geodetic
from sitl_vehicle.autopilot.state_machine import (
    MASK_ACC,
    MASK_POS,
    MASK_VEL,
    MASK_YAW,
    MASK_YAW_RATE,
    FlightStack,
)

M = mavlink

# SYS_STATUS sensor bits (MAV_SYS_STATUS_SENSOR): present and enabled; healthy once the estimator is ready
# (AHRS, GPS) and the vehicle passes its checks (PREARM_CHECK).
_AHRS, _GPS, _PREARM = M.MAV_SYS_STATUS_AHRS, M.MAV_SYS_STATUS_SENSOR_GPS, M.MAV_SYS_STATUS_PREARM_CHECK
_SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | _GPS
    | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | _AHRS
    | M.MAV_SYS_STATUS_SENSOR_BATTERY
    | _PREARM
)

# AUTOPILOT_VERSION capabilities (MAV_PROTOCOL_CAPABILITY) of both personalities.
_CAPS = (
    M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
#: PX4 encodes parameters bytewise.
_CAPS_PX4 = _CAPS | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
#: ArduCopter: COMPASS_CALIBRATION (4096); PARAM_ENCODE_C_CAST (131072), the flag of ArduPilot's C-cast
#: parameter encoding, is not advertised.
_CAPS_ARDUPILOT = _CAPS | M.MAV_PROTOCOL_CAPABILITY_COMPASS_CALIBRATION

# Streamable messages (those a client may ask for by SET_MESSAGE_INTERVAL / REQUEST_MESSAGE).
STREAMABLE = (
    M.MAVLINK_MSG_ID_HEARTBEAT,
    M.MAVLINK_MSG_ID_SYS_STATUS,
    M.MAVLINK_MSG_ID_ATTITUDE,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    M.MAVLINK_MSG_ID_GPS_RAW_INT,
    M.MAVLINK_MSG_ID_HOME_POSITION,
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    M.MAVLINK_MSG_ID_SYSTEM_TIME,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
    M.MAVLINK_MSG_ID_VFR_HUD,
)

# REQUEST_DATA_STREAM groups (ArduPilot's GCS_MAVLINK stream sets, reduced to these messages).
DATA_STREAMS: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (
        M.MAVLINK_MSG_ID_SYS_STATUS,
        M.MAVLINK_MSG_ID_GPS_RAW_INT,
        M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
    ),
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE,),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE),
}
DATA_STREAMS[M.MAV_DATA_STREAM_ALL] = tuple(sorted({m for ms in DATA_STREAMS.values() for m in ms}))

# What PX4 streams on its own (Hz), roughly its "onboard" MAVLink profile thinned out; ArduCopter: nothing.
PX4_DEFAULT_RATES: dict[int, float] = {
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 20.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 5.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
}

# What PX4 SITL streams on its ground-station link (udp 18570 + I to 14550, "normal" mode): its default
# set with VFR_HUD, and the five messages its SITL startup raises to 50 Hz on that link.
PX4_GCS_LINK_RATES: dict[int, float] = {
    **PX4_DEFAULT_RATES,
    M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 50.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 50.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
}


@dataclass(frozen=True)
class Home:
    """Geodetic home = local NED origin: lat, lon (deg), alt (m AMSL)."""

    lat: float
    lon: float
    alt: float

    @property
    def origin(self) -> tuple[float, float, float]:
        return (self.lat, self.lon, self.alt)

    def geodetic(self, ned: Sequence[float]) -> tuple[float, float, float]:
        """(lat, lon, alt AMSL) of a local NED point (north, east, down)."""
        north, east, down = ned
        return enu_to_geodetic((east, north, -down), self.origin)


@dataclass
class StreamSchedule:
    """Per-message intervals in simulated seconds; ``due(t)`` yields the messages to send now.

    A message with interval ``T`` is sent first when it is enabled, then on the grid of its interval from
    boot: at the first of ``k T`` (k = 1, 2, ...) after each send.  So every stream of one rate (and of
    its divisors: 50 Hz with 10 Hz, 4 Hz with 1 Hz) falls due in the same frames, whenever each was asked
    for, and the vehicle need not wake in between (a client cannot tell the phase of a stream); when a
    frame is late the schedule skips ahead rather than bursting.
    """

    intervals: dict[int, float] = field(default_factory=dict)
    next_due: dict[int, float] = field(default_factory=dict)

    def set_rate(self, msg_id: int, hz: float, t: float) -> None:
        """``hz <= 0`` stops the stream."""
        if hz <= 0.0 or not math.isfinite(hz):
            self.intervals.pop(msg_id, None)
            self.next_due.pop(msg_id, None)
            return
        self.intervals[msg_id] = 1.0 / hz
        self.next_due[msg_id] = t

    def interval(self, msg_id: int) -> float | None:
        return self.intervals.get(msg_id)

    def next_time(self) -> float:
        """When the next message falls due (``math.inf``: no stream)."""
        return min(self.next_due.values(), default=math.inf)

    def due(self, t: float) -> list[int]:
        out = []
        for msg_id, interval in self.intervals.items():
            nd = self.next_due[msg_id]
            if t + 1e-9 >= nd:
                out.append(msg_id)
                # the next grid point after t (1e-6 of an interval: a t summed from frames just short of one)
                self.next_due[msg_id] = (math.floor(t / interval + 1e-6) + 1) * interval
        return out


class Telemetry:
    """Builds the vehicle's outgoing messages (pymavlink objects) for one ``FlightStack``."""

    def __init__(self, mav: mavlink.MAVLink, stack: FlightStack, home: Home, uid: int) -> None:
        self.mav = mav
        self.stack = stack
        self.home = home
        self.uid = uid
        self._builders = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            M.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            M.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self.attitude_quaternion,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position_ned,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            M.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw_int,
            M.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: self.gps_global_origin,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            M.MAVLINK_MSG_ID_SYSTEM_TIME: self.system_time,
            M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: self.position_target_local_ned,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
            M.MAVLINK_MSG_ID_VFR_HUD: self.vfr_hud,
        }

    def build(self, msg_id: int) -> mavlink.MAVLink_message | None:
        """The message ``msg_id`` now, or None if it is not available (unknown, or no home yet)."""
        builder = self._builders.get(msg_id)
        return builder() if builder is not None else None

    @property
    def _boot_ms(self) -> int:
        return int(self.stack.t * 1000.0) & 0xFFFFFFFF

    def heartbeat(self) -> mavlink.MAVLink_message:
        ap = self.stack.autopilot
        base = (
            M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | M.MAV_MODE_FLAG_STABILIZE_ENABLED
            | M.MAV_MODE_FLAG_GUIDED_ENABLED
        )
        if ap.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        status = M.MAV_STATE_STANDBY
        if ap.armed:  # a failsafe's mode: CRITICAL until a mode is commanded, as on PX4
            status = M.MAV_STATE_CRITICAL if ap.failsafe else M.MAV_STATE_ACTIVE
        return self.mav.heartbeat_encode(
            M.MAV_TYPE_QUADROTOR,
            ap.personality.autopilot_type,
            base,
            ap.custom_mode,
            status,
            3,  # mavlink_version: the protocol definition the vehicle speaks
        )

    def sys_status(self) -> mavlink.MAVLink_message:
        ap = self.stack.autopilot
        health = _SENSORS & ~(_AHRS | _GPS | _PREARM)
        if ap.estimator_ready:
            health |= _AHRS | _GPS
            ok, _ = self.stack.vehicle.healthy()
            if ok:
                health |= _PREARM
        return self.mav.sys_status_encode(_SENSORS, _SENSORS, health, 100, 12600, 100, 100, 0, 0, 0, 0, 0, 0)

    def attitude(self) -> mavlink.MAVLink_message:
        v = self.stack.vehicle
        r, p, y = v.euler
        w = v.angular_velocity.tolist()
        return self.mav.attitude_encode(self._boot_ms, r, p, y, w[0], w[1], w[2])

    def attitude_quaternion(self) -> mavlink.MAVLink_message:
        v = self.stack.vehicle
        q, w = v.quaternion, v.angular_velocity
        return self.mav.attitude_quaternion_encode(self._boot_ms, q[0], q[1], q[2], q[3], w[0], w[1], w[2])

    def local_position_ned(self) -> mavlink.MAVLink_message:
        s = self.stack.state()
        p, u = s.position.tolist(), s.velocity.tolist()
        return self.mav.local_position_ned_encode(self._boot_ms, p[0], p[1], p[2], u[0], u[1], u[2])

    def _geo(self) -> tuple[int, int, int]:
        lat, lon, alt = self.home.geodetic(self.stack.state().position.tolist())
        return int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000.0))

    def global_position_int(self) -> mavlink.MAVLink_message:
        s = self.stack.state()
        lat, lon, alt = self._geo()
        hdg = int(round(math.degrees(s.yaw) * 100.0)) % 36000
        rel = int(round(-float(s.position[2]) * 1000.0))
        vx, vy, vz = (max(-32767, min(32767, round(c * 100.0))) for c in s.velocity.tolist())
        return self.mav.global_position_int_encode(self._boot_ms, lat, lon, alt, rel, vx, vy, vz, hdg)

    def gps_raw_int(self) -> mavlink.MAVLink_message:
        lat, lon, alt = self._geo()
        u = self.stack.state().velocity.tolist()
        vel = int(min(65534, round(math.hypot(u[0], u[1]) * 100.0)))
        cog = int(round(math.degrees(math.atan2(u[1], u[0])) * 100.0)) % 36000
        return self.mav.gps_raw_int_encode(
            int(self.stack.t * 1e6), M.GPS_FIX_TYPE_3D_FIX, lat, lon, alt, 70, 120, vel, cog, 12
        )

    def home_position(self) -> mavlink.MAVLink_message | None:
        if not self.stack.autopilot.estimator_ready:
            return None
        h = self.home
        return self.mav.home_position_encode(
            int(round(h.lat * 1e7)),
            int(round(h.lon * 1e7)),
            int(round(h.alt * 1000.0)),
            0.0,
            0.0,
            0.0,
            [1.0, 0.0, 0.0, 0.0],
            0.0,
            0.0,
            0.0,
            int(self.stack.t * 1e6),
        )

    def gps_global_origin(self) -> mavlink.MAVLink_message | None:
        if not self.stack.autopilot.estimator_ready:
            return None
        h = self.home
        return self.mav.gps_global_origin_encode(
            int(round(h.lat * 1e7)),
            int(round(h.lon * 1e7)),
            int(round(h.alt * 1000.0)),
            int(self.stack.t * 1e6),
        )

    def extended_sys_state(self) -> mavlink.MAVLink_message:
        return self.mav.extended_sys_state_encode(
            M.MAV_VTOL_STATE_UNDEFINED, self.stack.autopilot.landed_state
        )

    def system_time(self) -> mavlink.MAVLink_message:
        return self.mav.system_time_encode(int(time.time() * 1e6), self._boot_ms)

    def vfr_hud(self) -> mavlink.MAVLink_message:
        v = self.stack.vehicle
        u = v.velocity_ned
        speed = float(math.hypot(u[0], u[1]))
        hdg = int(round(math.degrees(v.euler[2]))) % 360
        throttle = int(round(100.0 * float(np.mean(v.motor_outputs))))
        alt = self.home.alt - float(v.position_ned[2])
        return self.mav.vfr_hud_encode(speed, speed, hdg, throttle, alt, -float(u[2]))

    def position_target_local_ned(self) -> mavlink.MAVLink_message:
        sp = self.stack.vehicle.setpoint
        mask = 0
        vals: list[float] = []
        for bits, vec in (
            (MASK_POS, None if sp is None else sp.pos),
            (MASK_VEL, None if sp is None else sp.vel),
        ):
            mask |= bits if vec is None else 0
            vals.extend([0.0] * 3 if vec is None else [float(c) for c in vec])
        acc = None if sp is None else sp.acc
        mask |= MASK_ACC if acc is None else 0
        vals.extend([0.0] * 3 if acc is None else [float(c) for c in acc])
        yaw = None if sp is None else sp.yaw
        rate = None if sp is None else sp.yaw_rate
        mask |= (MASK_YAW if yaw is None else 0) | (MASK_YAW_RATE if rate is None else 0)
        return self.mav.position_target_local_ned_encode(
            self._boot_ms, M.MAV_FRAME_LOCAL_NED, mask, *vals, yaw or 0.0, rate or 0.0
        )

    def autopilot_version(self) -> mavlink.MAVLink_message:
        px4 = self.stack.autopilot.personality.is_px4
        caps = _CAPS_PX4 if px4 else _CAPS_ARDUPILOT
        version = (1 << 24 | 15 << 16 | 0 << 8 | 255) if px4 else (4 << 24 | 7 << 16 | 0 << 8 | 0)
        zeros8 = [0] * 8
        return self.mav.autopilot_version_encode(
            caps, version, 0, 0, 0, zeros8, zeros8, zeros8, 0x1209 if not px4 else 0x26AC, 0x5741, self.uid
        )
