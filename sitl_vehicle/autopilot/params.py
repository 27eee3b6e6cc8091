"""Parameter tables of the two personalities, and the MAVLink parameter-value encodings.

Only the parameters that change what this simulated autopilot does are listed (plus the system id).
Values are stored in the real autopilot's units (ArduCopter: cm, cm/s, centidegrees; PX4: SI) and
``Limits`` turns them into the SI figures the autopilot uses; ``psc_params`` gives the ArduCopter
position controller's (``sitl_vehicle.dynamics.guided_psc``): PSC_POSXY_P, PSC_VELXY_P/I/D/IMAX/FLTE/FLTD,
PSC_POSZ_P, PSC_VELZ_P/I/IMAX, PSC_ACCZ_P/I/IMAX/FLTE, PSC_JERK_XY/Z, WPNAV_SPEED(_UP/_DN),
WPNAV_ACCEL(_Z), ANGLE_MAX, ATC_INPUT_TC and ATC_SLEW_YAW, with ArduCopter 4.7's defaults (as its SITL
reports them);
``px4_mc_params`` PX4's multicopter position control's (``sitl_vehicle.dynamics.px4_mpc``): MPC_XY_P,
MPC_XY_VEL_P/I/D_ACC, MPC_Z_P, MPC_Z_VEL_P/I/D_ACC, MPC_VELD_LP, MPC_XY_VEL_MAX, MPC_Z_VEL_MAX_UP/DN,
MPC_ACC_DECOUPLE, MPC_TILTMAX_AIR, MPC_THR_MIN/MAX and the estimator's EKF2_GPS_DELAY (ms), with PX4
v1.15's defaults (COM_OF_LOSS_T as its SITL sets it at boot: 0.5 s times the simulation speed, so half a
wall second at any speedup); ``sih_params`` the read-only
SIH_* airframe figures a PX4 SIH vehicle reports.

Wire encoding of PARAM_VALUE.param_value (a float32 field):
* ArduPilot casts every value to float ("C cast"), whatever its declared type;
* PX4 sends integer types byte-wise: the int32 bits are reinterpreted as the float32 field
  (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE), so MAVSDK and QGC read them back exactly.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from sitl_vehicle.dynamics.airframe import Airframe
from sitl_vehicle.dynamics.guided_psc import PscParams
from sitl_vehicle.dynamics.px4_mpc import Px4McParams

MAV_PARAM_TYPE_INT8 = 2
MAV_PARAM_TYPE_INT16 = 4
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9


@dataclass
class Param:
    """One parameter: value, MAV_PARAM_TYPE, accepted range [lo, hi]."""

    value: float
    ptype: int
    lo: float
    hi: float

    @property
    def is_int(self) -> bool:
        return self.ptype != MAV_PARAM_TYPE_REAL32


def _ardupilot(sysid: int) -> dict[str, Param]:
    return {
        "SYSID_THISMAV": Param(sysid, MAV_PARAM_TYPE_INT16, 1, 255),
        "GUID_TIMEOUT": Param(3.0, MAV_PARAM_TYPE_REAL32, 0.1, 5.0),
        "WPNAV_SPEED": Param(1000.0, MAV_PARAM_TYPE_REAL32, 10.0, 2000.0),
        "WPNAV_SPEED_UP": Param(250.0, MAV_PARAM_TYPE_REAL32, 10.0, 1000.0),
        "WPNAV_SPEED_DN": Param(150.0, MAV_PARAM_TYPE_REAL32, 10.0, 500.0),
        "WPNAV_ACCEL": Param(250.0, MAV_PARAM_TYPE_REAL32, 50.0, 500.0),
        "WPNAV_ACCEL_Z": Param(100.0, MAV_PARAM_TYPE_REAL32, 50.0, 500.0),
        "LAND_SPEED": Param(50.0, MAV_PARAM_TYPE_INT16, 30.0, 200.0),
        "ANGLE_MAX": Param(3000.0, MAV_PARAM_TYPE_INT16, 1000.0, 8000.0),
        "DISARM_DELAY": Param(10.0, MAV_PARAM_TYPE_INT8, 0.0, 127.0),
        "RTL_ALT": Param(1500.0, MAV_PARAM_TYPE_INT32, 200.0, 300000.0),
        "PSC_POSXY_P": Param(1.0, MAV_PARAM_TYPE_REAL32, 0.5, 2.0),
        "PSC_VELXY_P": Param(2.0, MAV_PARAM_TYPE_REAL32, 0.1, 6.0),
        "PSC_VELXY_I": Param(1.0, MAV_PARAM_TYPE_REAL32, 0.0, 3.0),
        "PSC_VELXY_D": Param(0.25, MAV_PARAM_TYPE_REAL32, 0.0, 1.0),
        "PSC_VELXY_IMAX": Param(1000.0, MAV_PARAM_TYPE_REAL32, 0.0, 4500.0),
        "PSC_VELXY_FLTE": Param(5.0, MAV_PARAM_TYPE_REAL32, 0.0, 100.0),
        "PSC_VELXY_FLTD": Param(5.0, MAV_PARAM_TYPE_REAL32, 0.0, 100.0),
        "PSC_POSZ_P": Param(1.0, MAV_PARAM_TYPE_REAL32, 1.0, 3.0),
        "PSC_VELZ_P": Param(5.0, MAV_PARAM_TYPE_REAL32, 1.0, 8.0),
        "PSC_VELZ_I": Param(0.0, MAV_PARAM_TYPE_REAL32, 0.0, 10.0),
        "PSC_VELZ_IMAX": Param(1000.0, MAV_PARAM_TYPE_REAL32, 1.0, 8000.0),
        "PSC_ACCZ_P": Param(0.5, MAV_PARAM_TYPE_REAL32, 0.2, 1.5),
        "PSC_ACCZ_I": Param(1.0, MAV_PARAM_TYPE_REAL32, 0.0, 3.0),
        "PSC_ACCZ_IMAX": Param(800.0, MAV_PARAM_TYPE_REAL32, 0.0, 1000.0),
        "PSC_ACCZ_FLTE": Param(20.0, MAV_PARAM_TYPE_REAL32, 1.0, 100.0),
        "PSC_JERK_XY": Param(5.0, MAV_PARAM_TYPE_REAL32, 1.0, 20.0),
        "PSC_JERK_Z": Param(5.0, MAV_PARAM_TYPE_REAL32, 5.0, 50.0),
        "ATC_INPUT_TC": Param(0.15, MAV_PARAM_TYPE_REAL32, 0.0, 1.0),
        "ATC_SLEW_YAW": Param(6000.0, MAV_PARAM_TYPE_REAL32, 500.0, 18000.0),
    }


#: The longest lead of PX4's hold point (s of the speed at the switch): 1 / MPC_XY_P for MPC_XY_P >= 0.5, so
#: that a weak position gain does not put the hold point hundreds of metres ahead.
MAX_HOLD_LEAD_S = 2.0

#: PX4 SITL's offboard-loss time per unit of simulation speed: its start-up sets COM_OF_LOSS_T to
#: 0.5 s times the speed factor, half a wall second whatever the speedup.
PX4_SITL_OF_LOSS_WALL_S = 0.5


def _px4(sysid: int, speedup: float) -> dict[str, Param]:
    of_loss = PX4_SITL_OF_LOSS_WALL_S * speedup
    return {
        "MAV_SYS_ID": Param(sysid, MAV_PARAM_TYPE_INT32, 1, 250),
        "COM_OF_LOSS_T": Param(of_loss, MAV_PARAM_TYPE_REAL32, 0.0, max(60.0, of_loss)),
        "COM_OBL_RC_ACT": Param(0, MAV_PARAM_TYPE_INT32, 0, 7),
        "COM_DISARM_LAND": Param(2.0, MAV_PARAM_TYPE_REAL32, -1.0, 20.0),
        "COM_DISARM_PRFLT": Param(10.0, MAV_PARAM_TYPE_REAL32, -1.0, 20.0),
        "MIS_TAKEOFF_ALT": Param(2.5, MAV_PARAM_TYPE_REAL32, 0.0, 100.0),
        "MPC_TKO_SPEED": Param(1.5, MAV_PARAM_TYPE_REAL32, 0.2, 8.0),
        "MPC_LAND_SPEED": Param(0.7, MAV_PARAM_TYPE_REAL32, 0.2, 4.0),
        "MPC_XY_CRUISE": Param(5.0, MAV_PARAM_TYPE_REAL32, 0.1, 20.0),
        "MPC_XY_VEL_MAX": Param(12.0, MAV_PARAM_TYPE_REAL32, 0.1, 20.0),
        "MPC_Z_VEL_MAX_UP": Param(3.0, MAV_PARAM_TYPE_REAL32, 0.5, 8.0),
        "MPC_Z_VEL_MAX_DN": Param(1.5, MAV_PARAM_TYPE_REAL32, 0.5, 4.0),
        "MPC_TILTMAX_AIR": Param(45.0, MAV_PARAM_TYPE_REAL32, 20.0, 89.0),
        "MPC_ACC_HOR": Param(3.0, MAV_PARAM_TYPE_REAL32, 2.0, 15.0),
        "MPC_ACC_UP_MAX": Param(4.0, MAV_PARAM_TYPE_REAL32, 2.0, 15.0),
        "MPC_ACC_DOWN_MAX": Param(3.0, MAV_PARAM_TYPE_REAL32, 2.0, 15.0),
        "MPC_XY_P": Param(0.95, MAV_PARAM_TYPE_REAL32, 0.0, 2.0),
        "MPC_XY_VEL_P_ACC": Param(1.8, MAV_PARAM_TYPE_REAL32, 1.2, 5.0),
        "MPC_XY_VEL_I_ACC": Param(0.4, MAV_PARAM_TYPE_REAL32, 0.0, 60.0),
        "MPC_XY_VEL_D_ACC": Param(0.2, MAV_PARAM_TYPE_REAL32, 0.0, 2.0),
        "MPC_Z_P": Param(1.0, MAV_PARAM_TYPE_REAL32, 0.1, 1.5),
        "MPC_Z_VEL_P_ACC": Param(4.0, MAV_PARAM_TYPE_REAL32, 2.0, 15.0),
        "MPC_Z_VEL_I_ACC": Param(2.0, MAV_PARAM_TYPE_REAL32, 0.2, 3.0),
        "MPC_Z_VEL_D_ACC": Param(0.0, MAV_PARAM_TYPE_REAL32, 0.0, 2.0),
        "MPC_VELD_LP": Param(5.0, MAV_PARAM_TYPE_REAL32, 0.0, 10.0),
        "MPC_ACC_DECOUPLE": Param(1, MAV_PARAM_TYPE_INT32, 0, 1),
        "MPC_THR_MIN": Param(0.12, MAV_PARAM_TYPE_REAL32, 0.05, 1.0),
        "MPC_THR_MAX": Param(1.0, MAV_PARAM_TYPE_REAL32, 0.0, 1.0),
        "EKF2_GPS_DELAY": Param(110.0, MAV_PARAM_TYPE_REAL32, 0.0, 300.0),
    }


def sih_params(airframe: Airframe) -> dict[str, Param]:
    """PX4 SIH's airframe parameters describing ``airframe`` (SIH_MASS; SIH_KDV, its linear drag on the
    body's x axis), answered by a PX4 that flies it.  Read-only (each range is its value): the airframe is
    the simulation's, and a PARAM_SET that cannot change it is refused rather than taken silently."""
    values = {"SIH_MASS": airframe.mass, "SIH_KDV": airframe.drag_linear[0]}
    return {n: Param(v, MAV_PARAM_TYPE_REAL32, v, v) for n, v in values.items()}


@dataclass(frozen=True)
class Limits:
    """The SI figures the autopilot needs, read from either personality's table."""

    guided_timeout_s: float  # GUID_TIMEOUT (ArduCopter); for PX4 the offboard loss time COM_OF_LOSS_T
    climb_speed: float  # takeoff climb rate, m/s
    land_speed: float  # final descent rate, m/s
    descent_speed: float  # descent rate high above the ground (ArduCopter above 10 m), m/s
    cruise_speed: float  # RTL horizontal speed, m/s
    preflight_disarm_s: float  # disarm if armed on the ground this long without taking off (<= 0: never)
    landed_disarm_s: float  # disarm this long after touching down
    default_takeoff_alt: float  # takeoff altitude when the command leaves it out (PX4 MIS_TAKEOFF_ALT)
    rtl_alt: float  # minimum return altitude, m
    offboard_loss_action: int  # PX4 COM_OBL_RC_ACT (personality.px4_offboard_loss_mode)
    hold_lead_s: float = 0.0  # PX4: a hold entered at speed v holds v times this ahead (1 / MPC_XY_P, capped)


def px4_mc_params(table: ParamTable) -> Px4McParams:
    """PX4's multicopter position-control parameters in SI units (MPC_TILTMAX_AIR degrees -> rad,
    EKF2_GPS_DELAY ms -> s)."""
    g = table.get
    return Px4McParams(
        xy_p=g("MPC_XY_P"),
        xy_vel_p=g("MPC_XY_VEL_P_ACC"),
        xy_vel_i=g("MPC_XY_VEL_I_ACC"),
        xy_vel_d=g("MPC_XY_VEL_D_ACC"),
        z_p=g("MPC_Z_P"),
        z_vel_p=g("MPC_Z_VEL_P_ACC"),
        z_vel_i=g("MPC_Z_VEL_I_ACC"),
        z_vel_d=g("MPC_Z_VEL_D_ACC"),
        vel_deriv_hz=g("MPC_VELD_LP"),
        xy_vel_max=g("MPC_XY_VEL_MAX"),
        z_vel_max_up=g("MPC_Z_VEL_MAX_UP"),
        z_vel_max_down=g("MPC_Z_VEL_MAX_DN"),
        acc_decouple=g("MPC_ACC_DECOUPLE") == 1,
        tilt_max=math.radians(g("MPC_TILTMAX_AIR")),
        thr_min=g("MPC_THR_MIN"),
        thr_max=g("MPC_THR_MAX"),
        gps_delay=g("EKF2_GPS_DELAY") / 1000.0,
        seed=int(g("MAV_SYS_ID")),
    )


def psc_params(table: ParamTable) -> PscParams:
    """ArduCopter's position-control parameters in SI units (cm -> m, cm/s -> m/s, centidegrees -> rad,
    PSC_ACCZ_IMAX per mille of full throttle -> fraction of g)."""
    g = table.get
    return PscParams(
        pos_xy_p=g("PSC_POSXY_P"),
        vel_xy_p=g("PSC_VELXY_P"),
        vel_xy_i=g("PSC_VELXY_I"),
        vel_xy_d=g("PSC_VELXY_D"),
        vel_xy_imax=g("PSC_VELXY_IMAX") / 100.0,
        vel_xy_filt_hz=g("PSC_VELXY_FLTE"),
        vel_xy_filt_d_hz=g("PSC_VELXY_FLTD"),
        pos_z_p=g("PSC_POSZ_P"),
        vel_z_p=g("PSC_VELZ_P"),
        vel_z_i=g("PSC_VELZ_I"),
        vel_z_imax=g("PSC_VELZ_IMAX") / 100.0,
        acc_z_p=g("PSC_ACCZ_P"),
        acc_z_i=g("PSC_ACCZ_I"),
        acc_z_imax=g("PSC_ACCZ_IMAX") / 1000.0,
        acc_z_filt_hz=g("PSC_ACCZ_FLTE"),
        jerk_xy=g("PSC_JERK_XY"),
        jerk_z=g("PSC_JERK_Z"),
        speed_xy=g("WPNAV_SPEED") / 100.0,
        speed_up=g("WPNAV_SPEED_UP") / 100.0,
        speed_down=g("WPNAV_SPEED_DN") / 100.0,
        accel_xy=g("WPNAV_ACCEL") / 100.0,
        accel_z=g("WPNAV_ACCEL_Z") / 100.0,
        angle_max=math.radians(g("ANGLE_MAX") / 100.0),
        input_tc=g("ATC_INPUT_TC"),
        slew_yaw=math.radians(g("ATC_SLEW_YAW") / 100.0),
    )


class ParamTable:
    """The parameters of one vehicle, in the order PARAM_REQUEST_LIST sends them (``speedup``: the
    simulation's speed against wall time, which PX4 SITL scales its offboard-loss time by)."""

    def __init__(
        self, personality: str, sysid: int, extra: dict[str, Param] | None = None, speedup: float = 1.0
    ) -> None:
        self.px4 = personality == "px4"
        self._params = _px4(sysid, speedup) if self.px4 else _ardupilot(sysid)
        self._params.update(extra or {})
        self._names = list(self._params)
        self._limits: Limits | None = None

    def __len__(self) -> int:
        return len(self._names)

    def names(self) -> list[str]:
        return list(self._names)

    def index(self, name: str) -> int:
        return self._names.index(name)

    def name_at(self, index: int) -> str | None:
        return self._names[index] if 0 <= index < len(self._names) else None

    def get(self, name: str) -> float:
        return self._params[name].value

    def has(self, name: str) -> bool:
        return name in self._params

    def ptype(self, name: str) -> int:
        return self._params[name].ptype

    def set(self, name: str, value: float) -> bool:
        """Set ``name`` to ``value`` if known, finite and in range (integers rounded); True if set."""
        p = self._params.get(name)
        if p is None or not math.isfinite(value) or not p.lo <= value <= p.hi:
            return False
        p.value = float(round(value)) if p.is_int else float(value)
        self._limits = None
        return True

    def wire_value(self, name: str) -> float:
        """PARAM_VALUE.param_value of ``name`` in this personality's encoding."""
        p = self._params[name]
        if self.px4 and p.is_int:
            return struct.unpack("<f", struct.pack("<i", int(p.value)))[0]
        return float(p.value)

    def from_wire(self, name: str, wire: float, ptype: int) -> float:
        """Decode PARAM_SET.param_value (``ptype`` as sent) for ``name``."""
        if self.px4 and ptype != MAV_PARAM_TYPE_REAL32:
            return float(struct.unpack("<i", struct.pack("<f", wire))[0])
        return float(wire)

    def limits(self) -> Limits:
        """SI limits for the autopilot (cached until the next successful ``set``)."""
        if self._limits is None:
            self._limits = self._compute_limits()
        return self._limits

    def _compute_limits(self) -> Limits:
        g = self.get
        if self.px4:
            return Limits(
                guided_timeout_s=g("COM_OF_LOSS_T"),
                climb_speed=g("MPC_TKO_SPEED"),
                land_speed=g("MPC_LAND_SPEED"),
                descent_speed=g("MPC_LAND_SPEED"),
                cruise_speed=g("MPC_XY_CRUISE"),
                preflight_disarm_s=g("COM_DISARM_PRFLT"),
                landed_disarm_s=max(g("COM_DISARM_LAND"), 0.0),
                default_takeoff_alt=g("MIS_TAKEOFF_ALT"),
                rtl_alt=30.0,
                offboard_loss_action=int(g("COM_OBL_RC_ACT")),
                hold_lead_s=min(1.0 / g("MPC_XY_P"), MAX_HOLD_LEAD_S) if g("MPC_XY_P") > 0.0 else 0.0,
            )
        return Limits(
            guided_timeout_s=g("GUID_TIMEOUT"),
            climb_speed=g("WPNAV_SPEED_UP") / 100.0,
            land_speed=g("LAND_SPEED") / 100.0,
            descent_speed=g("WPNAV_SPEED_DN") / 100.0,
            cruise_speed=g("WPNAV_SPEED") / 100.0,
            preflight_disarm_s=g("DISARM_DELAY"),
            landed_disarm_s=1.0,
            default_takeoff_alt=0.0,
            rtl_alt=g("RTL_ALT") / 100.0,
            offboard_loss_action=0,
        )
