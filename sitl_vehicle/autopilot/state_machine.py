"""The simulated autopilot's flight modes: a pure, deterministic state machine.

Inputs are commands (already decoded from MAVLink) and snapshots of the vehicle, each stamped with the
simulated time; outputs are the MAVLink result codes, STATUSTEXT lines (``outbox``) and, from
:meth:`Autopilot.step`, what the vehicle must do (:class:`Output`).  No I/O, no clocks.

Rules implemented (ArduCopter 4.x behaviour unless marked PX4):

* Arming is refused (ArduCopter MAV_RESULT_FAILED + ``"Arm: ..."``, PX4 TEMPORARILY_REJECTED +
  ``"Arming denied: ..."``) until the simulated estimator is ready (``ekf_delay_s`` after boot), when the
  vehicle reports bad health, in modes that cannot arm (LAND, RTL), and when already flying.
* Modes needing a position (GUIDED/OFFBOARD, hold, RTL, takeoff) are refused until the estimator is ready.
* Takeoff (MAV_CMD_NAV_TAKEOFF): ArduCopter only armed, landed and in GUIDED, to ``param7`` metres above
  home, climbing at WPNAV_SPEED_UP.  PX4: armed and landed, any mode; ``param7`` is AMSL (NaN: MIS_TAKEOFF_ALT
  above home); the mode becomes AUTO.TAKEOFF and then AUTO.LOITER at the target.
* Auto-disarm: armed on the ground without taking off for DISARM_DELAY (PX4 COM_DISARM_PRFLT) seconds;
  after touching down: LAND/RTL 1 s on ArduCopter (the land detector), COM_DISARM_LAND on PX4, otherwise
  DISARM_DELAY.
* SET_POSITION_TARGET_LOCAL_NED (``position_target``), ArduCopter's rules: frames LOCAL_NED (1),
  LOCAL_OFFSET_NED (7, position relative to the vehicle), BODY_NED (8) and BODY_OFFSET_NED (9) (position
  relative to the vehicle and vectors rotated by its yaw, yaw relative); any other frame or an invalid
  type_mask combination puts the vehicle in hold.  A group (position, velocity, acceleration) is used if
  none of its three ignore bits is set; valid combinations: pos+vel(+acc), vel(+acc), acc, pos.  Ignored
  silently outside GUIDED (ArduCopter); PX4 records it in any mode, since the stream is what OFFBOARD needs.
  Non-finite used fields, ``|pos| > MAX_POSITION_M``, ``|vel| > MAX_SPEED`` or ``|acc| > MAX_ACCEL`` are
  rejected (the caller counts them).  No ACK.
* Setpoint timeout, ArduCopter: after GUID_TIMEOUT seconds without a target the velocity and acceleration
  are zeroed: a position target is held where the propagated reference ``p + v s + a s^2/2`` stands, a
  velocity/acceleration target brakes and holds.
* PX4 OFFBOARD: the switch is refused unless the offboard signal is present (a setpoint within the last
  ``OFFBOARD_SIGNAL_S`` = 0.5 s, i.e. at least 2 Hz); in OFFBOARD, once no setpoint came for COM_OF_LOSS_T
  seconds the failsafe switches to the mode COM_OBL_RC_ACT names (``px4_offboard_loss_mode``: by default
  0, Position, POSCTL holding, as PX4 v1.15 SIH does) with a STATUSTEXT, and the HEARTBEAT reports
  MAV_STATE_CRITICAL until a mode is commanded (``Autopilot.failsafe``), as PX4 does while a failsafe
  holds (a commanded Hold: ACTIVE).  A PX4 hold entered at speed ``v`` holds ``v / MPC_XY_P`` ahead
  (``Autopilot._stopping_point``).
* LAND descends at WPNAV_SPEED_DN above 10 m and LAND_SPEED below (PX4 MPC_LAND_SPEED); RTL returns at
  the current altitude (at least RTL_ALT) at WPNAV_SPEED and then lands.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_vehicle.autopilot.params import ParamTable
from sitl_vehicle.autopilot.personality import Mode, Personality, px4_offboard_loss_mode
from sitl_vehicle.dynamics.vehicle import Setpoint, Vehicle

FORCE_ARM_MAGIC = 21196  # param2 of MAV_CMD_COMPONENT_ARM_DISARM: force (dis)arm
# SET_POSITION_TARGET_* type_mask: the ignore bits of each group (a group is used if none is set).
MASK_POS = (
    mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
MASK_VEL = (
    mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
MASK_ACC = (
    mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)
MASK_YAW, MASK_YAW_RATE = (
    mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE,
    mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
)

#: SET_POSITION_TARGET_LOCAL_NED frames taken, and those of them relative to the vehicle's heading.
_TARGET_FRAMES = (
    mavlink.MAV_FRAME_LOCAL_NED,
    mavlink.MAV_FRAME_LOCAL_OFFSET_NED,
    mavlink.MAV_FRAME_BODY_NED,
    mavlink.MAV_FRAME_BODY_OFFSET_NED,
)
_BODY_FRAMES = (mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED)

MAX_POSITION_M = 10_000.0
MAX_SPEED = 50.0
MAX_ACCEL = 50.0
MAX_YAW_RATE = 10.0
OFFBOARD_SIGNAL_S = 0.5
LAND_ALT_LOW = 10.0  # ArduCopter LAND_ALT_LOW: below it the final LAND_SPEED applies
TAKEOFF_DONE_M = 0.1  # takeoff is complete when the vehicle is this close below its target altitude
GROUND_SINK_M = 0.3  # landing setpoints go this far below the ground, so touch-down is firm


def _as_int(x: float) -> int | None:
    """A command parameter as an integer (None for NaN/inf: MAVSDK fills unused params with NaN)."""
    return int(round(x)) if math.isfinite(x) else None


class TargetOutcome(enum.Enum):
    """What became of a SET_POSITION_TARGET_LOCAL_NED."""

    ACCEPTED = "accepted"
    IGNORED = "ignored"  # not in GUIDED (ArduCopter): silently dropped
    INVALID = "invalid"  # bad frame or type_mask combination: the vehicle holds
    OUT_OF_RANGE = "out_of_range"  # non-finite or absurd values: rejected


def _sound() -> tuple[bool, str]:
    return True, ""


class VehicleState(NamedTuple):
    """The part of the vehicle the autopilot looks at (local NED, home = origin); a tuple, the cheapest
    record to build every frame.

    ``health`` is the vehicle's check, ``(True, "")`` or ``(False, reason)``; it is called only where a
    rule needs it (arming), since a snapshot is taken every frame and the check costs more than the rest.
    """

    position: np.ndarray
    velocity: np.ndarray
    yaw: float
    landed: bool
    health: Callable[[], tuple[bool, str]] = _sound


@dataclass(frozen=True)
class Output:
    """What the vehicle must do now.

    ``setpoint`` is followed when not None (a new object each time it changes); when it is None and
    ``hold_seq`` changed since the last output, the vehicle brakes and holds where it is.
    """

    armed: bool
    setpoint: Setpoint | None
    hold_seq: int


@dataclass
class _Target:
    """A decoded guided target: which groups are used, in local NED."""

    pos: np.ndarray | None
    vel: np.ndarray | None
    acc: np.ndarray | None
    yaw: float | None
    yaw_rate: float | None
    t: float


@dataclass
class _Ramp:
    """A setpoint moving from ``start`` towards ``goal`` at ``speed`` (takeoff, landing, return)."""

    start: np.ndarray
    goal: np.ndarray
    speed: float
    t0: float
    yaw: float | None = None

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, bool]:
        """(position, velocity feed-forward, arrived) at time ``t``."""
        d = self.goal - self.start
        dist = float(np.linalg.norm(d))
        run = self.speed * max(t - self.t0, 0.0)
        if dist < 1e-9 or run >= dist:
            return self.goal.copy(), np.zeros(3), True
        u = d / dist
        return self.start + u * run, u * self.speed, False


@dataclass
class AutopilotConfig:
    """Boot-time settings."""

    ekf_delay_s: float = 5.0  # simulated seconds from boot until the estimator is ready
    home_alt_amsl: float = 0.0  # for PX4's AMSL takeoff altitude


@dataclass
class Autopilot:
    """Flight modes, arming and failsafes of one vehicle."""

    personality: Personality
    params: ParamTable
    config: AutopilotConfig = field(default_factory=AutopilotConfig)
    armed: bool = False
    mode: Mode = Mode.MANUAL
    custom_mode: int = 0
    outbox: list[tuple[int, str]] = field(default_factory=list)
    counters: dict[str, int] = field(default_factory=dict)
    failsafe: bool = False  # a failsafe chose the mode, and no mode was commanded since

    def __post_init__(self) -> None:
        self.mode = self.personality.initial_mode
        self.custom_mode = self.personality.encode(self.mode)
        self._t = 0.0
        self._ekf_ready = False
        self._hold_seq = 0
        self._setpoint: Setpoint | None = None
        self._target: _Target | None = None
        self._target_timed_out = False
        self._last_target_t = -math.inf
        self._ramp: _Ramp | None = None  # takeoff, landing or return in progress
        self._takeoff = False  # the ramp is a takeoff
        self._flying = False
        self._ground_since = 0.0
        self._landed_after_flight = False
        self._touchdown_announced = False
        self._target_seq = 0
        self._applied_seq = -1

    # ----------------------------------------------------------------------------------------- status
    @property
    def estimator_ready(self) -> bool:
        return self._ekf_ready

    @property
    def flying(self) -> bool:
        """Taking off or airborne (not on the ground idle)."""
        return self.armed and (self._flying or self._takeoff)

    @property
    def landed_state(self) -> int:
        """MAV_LANDED_STATE: on ground, in air, taking off or landing."""
        if not self.flying:
            return mavlink.MAV_LANDED_STATE_ON_GROUND
        if self._takeoff:
            return mavlink.MAV_LANDED_STATE_TAKEOFF
        if self.mode is Mode.LAND:
            return mavlink.MAV_LANDED_STATE_LANDING
        return mavlink.MAV_LANDED_STATE_IN_AIR

    def _say(self, severity: int, text: str) -> None:
        self.outbox.append((severity, text[:50]))

    def _count(self, key: str) -> None:
        self.counters[key] = self.counters.get(key, 0) + 1

    def _reject(self) -> int:
        return (
            mavlink.MAV_RESULT_TEMPORARILY_REJECTED if self.personality.is_px4 else mavlink.MAV_RESULT_FAILED
        )

    # --------------------------------------------------------------------------------------- commands
    def command(self, t: float, cmd: int, p: tuple[float, ...], s: VehicleState) -> int:
        """Handle a COMMAND_LONG the autopilot owns (``p`` = param1..param7); returns the MAV_RESULT.

        Commands it does not own return MAV_RESULT_UNSUPPORTED (the endpoint handles stream/message requests).
        """
        self._advance(t, s)
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            force = _as_int(p[1]) == FORCE_ARM_MAGIC
            return self.arm(t, s, force) if _as_int(p[0]) == 1 else self.disarm(t, s, force)
        if cmd == mavlink.MAV_CMD_DO_SET_MODE:
            mode, custom = self.personality.decode_do_set_mode(p[0], p[1], p[2])
            return self.set_mode(t, mode, custom, s)
        if cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            return self.takeoff(t, p[6], s)
        if cmd == mavlink.MAV_CMD_NAV_LAND:
            return self.set_mode(t, Mode.LAND, self.personality.encode(Mode.LAND), s)
        if cmd == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self.set_mode(t, Mode.RTL, self.personality.encode(Mode.RTL), s)
        return mavlink.MAV_RESULT_UNSUPPORTED

    def arm(self, t: float, s: VehicleState, force: bool = False) -> int:
        """Arm, or refuse with the reason (the estimator, health, mode, already flying)."""
        if self.armed:
            return mavlink.MAV_RESULT_ACCEPTED
        reason = self._arm_blocker(s) if not force else None
        if reason is not None:
            self._count("arm_refused")
            prefix = "Arming denied: " if self.personality.is_px4 else "Arm: "
            self._say(mavlink.MAV_SEVERITY_CRITICAL, prefix + reason)
            return self._reject()
        self.armed = True
        self._ground_since = t
        self._flying = not s.landed
        self._landed_after_flight = False
        self._takeoff = False
        self._ramp = None
        self._target = None
        self._say(
            mavlink.MAV_SEVERITY_INFO,
            "Armed by external command" if self.personality.is_px4 else "Arming motors",
        )
        return mavlink.MAV_RESULT_ACCEPTED

    def _arm_blocker(self, s: VehicleState) -> str | None:
        if not self._ekf_ready:
            return "Need Position Estimate" if not self.personality.is_px4 else "ekf2 missing data"
        healthy, reason = s.health()
        if not healthy:
            return reason or "bad vehicle state"
        if self.mode in (Mode.LAND, Mode.RTL):
            return "Mode not armable"
        if not s.landed:
            return "vehicle not on the ground"
        return None

    def disarm(self, t: float, s: VehicleState, force: bool = False) -> int:
        """Disarm when on the ground (in flight only with the force magic number)."""
        if not self.armed:
            return mavlink.MAV_RESULT_ACCEPTED
        if self.flying and not s.landed and not force:
            px4 = self.personality.is_px4
            self._say(
                mavlink.MAV_SEVERITY_CRITICAL,
                "Disarming denied: not landed" if px4 else "Disarm: vehicle is flying",
            )
            return self._reject()
        self._disarm("Disarming motors" if not self.personality.is_px4 else "Disarmed by external command")
        return mavlink.MAV_RESULT_ACCEPTED

    def _disarm(self, text: str) -> None:
        self.armed = False
        self.failsafe = False
        self._flying = False
        self._takeoff = False
        self._ramp = None
        self._setpoint = None
        self._say(mavlink.MAV_SEVERITY_INFO, text)

    def set_mode(self, t: float, mode: Mode | None, custom_mode: int, s: VehicleState) -> int:
        """Switch flight mode (None = a mode this personality does not have)."""
        self._advance(t, s)
        if mode is None:
            self._count("mode_unknown")
            self._say(mavlink.MAV_SEVERITY_WARNING, f"Unknown mode {custom_mode}")
            return self._reject() if not self.personality.is_px4 else mavlink.MAV_RESULT_DENIED
        name = self.personality.mode_name(mode, custom_mode)
        if mode is not Mode.MANUAL and not self._ekf_ready:
            self._count("mode_refused")
            self._say(mavlink.MAV_SEVERITY_WARNING, f"Mode change to {name} failed: requires position")
            return self._reject()
        if mode is Mode.GUIDED and self.personality.is_px4 and not self._offboard_signal(t):
            self._count("mode_refused")
            self._say(mavlink.MAV_SEVERITY_CRITICAL, "Switching to Offboard is currently not available")
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        if mode is Mode.TAKEOFF and not (self.armed and not self.flying):
            self._count("mode_refused")
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        self._enter(t, mode, custom_mode, s)
        self.failsafe = False
        return mavlink.MAV_RESULT_ACCEPTED

    def _enter(self, t: float, mode: Mode, custom_mode: int, s: VehicleState) -> None:
        """Enter ``mode`` (already allowed) and set up its guidance; one of its forms (PX4's Position and
        Hold are both a hold) entered from another is a change too."""
        number = self.personality.encode(mode, custom_mode)
        changed = mode is not self.mode or number != self.custom_mode
        self.mode = mode
        self.custom_mode = number
        if not changed:
            return
        self._ramp = None
        self._takeoff = False
        self._setpoint = None
        if mode is Mode.HOLD:
            self._setpoint = self._stopping_point(s)
        if mode is Mode.GUIDED and not self.personality.is_px4:
            self._target = None  # ArduCopter GUIDED starts by holding; PX4 OFFBOARD uses the stream
        if mode is Mode.LAND:
            self._ramp = _Ramp(s.position.copy(), self._land_goal(s.position), self._descent(s), t)
        elif mode is Mode.RTL:
            self._start_return(t, s)
        elif mode is Mode.TAKEOFF:
            self._start_takeoff(t, self.params.limits().default_takeoff_alt, s)
        self._hold_seq += 1
        if self.personality.is_px4 or mode is not Mode.GUIDED:
            self._say(mavlink.MAV_SEVERITY_INFO, f"Mode {self.personality.mode_name(mode, custom_mode)}")

    def takeoff(self, t: float, param7: float, s: VehicleState) -> int:
        """MAV_CMD_NAV_TAKEOFF."""
        lim = self.params.limits()
        if self.personality.is_px4:
            alt = param7 - self.config.home_alt_amsl if math.isfinite(param7) else lim.default_takeoff_alt
            ok = self.armed and not self.flying and self._ekf_ready and 0.5 <= alt <= 1000.0
            if not ok:
                self._count("takeoff_refused")
                self._say(
                    mavlink.MAV_SEVERITY_CRITICAL,
                    "Takeoff denied: not armed" if not self.armed else "Takeoff denied",
                )
                return (
                    mavlink.MAV_RESULT_TEMPORARILY_REJECTED if not self.armed else mavlink.MAV_RESULT_DENIED
                )
            self.mode = Mode.TAKEOFF
            self.custom_mode = self.personality.encode(Mode.TAKEOFF)
            self._start_takeoff(t, alt, s)
            self._say(mavlink.MAV_SEVERITY_INFO, "Takeoff detected")
            return mavlink.MAV_RESULT_ACCEPTED
        alt = param7
        if not (self.armed and self.mode is Mode.GUIDED and not self.flying and s.landed):
            self._count("takeoff_refused")
            return mavlink.MAV_RESULT_FAILED
        if not (math.isfinite(alt) and -s.position[2] < alt <= 1000.0):
            self._count("takeoff_refused")
            return mavlink.MAV_RESULT_FAILED
        self._start_takeoff(t, alt, s)
        return mavlink.MAV_RESULT_ACCEPTED

    def _start_takeoff(self, t: float, alt: float, s: VehicleState) -> None:
        start = np.array([s.position[0], s.position[1], min(s.position[2], 0.0)])
        goal = np.array([s.position[0], s.position[1], -alt])
        self._ramp = _Ramp(start, goal, self.params.limits().climb_speed, t, yaw=s.yaw)
        self._takeoff = True
        self._target = None

    def _start_return(self, t: float, s: VehicleState) -> None:
        lim = self.params.limits()
        if not self.flying:
            self._ramp = None
            return
        z = min(s.position[2], -lim.rtl_alt)
        goal = np.array([0.0, 0.0, z])
        start = s.position.copy()
        self._ramp = _Ramp(start, goal, lim.cruise_speed, t)

    def _land_goal(self, p: np.ndarray) -> np.ndarray:
        return np.array([p[0], p[1], GROUND_SINK_M])

    def _descent(self, s: VehicleState) -> float:
        lim = self.params.limits()
        return lim.descent_speed if -s.position[2] > LAND_ALT_LOW else lim.land_speed

    # ------------------------------------------------------------------------------ position targets
    def position_target(
        self,
        t: float,
        frame: int,
        type_mask: int,
        pos: tuple[float, float, float],
        vel: tuple[float, float, float],
        acc: tuple[float, float, float],
        yaw: float,
        yaw_rate: float,
        s: VehicleState,
    ) -> TargetOutcome:
        """SET_POSITION_TARGET_LOCAL_NED, by ArduCopter's type_mask and frame rules (module docstring)."""
        self._advance(t, s)
        if self.mode is not Mode.GUIDED and not self.personality.is_px4:
            return TargetOutcome.IGNORED
        use_pos, use_vel, use_acc = (
            not type_mask & MASK_POS,
            not type_mask & MASK_VEL,
            not type_mask & MASK_ACC,
        )
        use_yaw, use_rate = not type_mask & MASK_YAW, not type_mask & MASK_YAW_RATE
        valid_combo = (use_pos and use_vel) or (use_vel and not use_pos) or (use_acc and not use_pos)
        valid_combo = valid_combo or (use_pos and not use_vel and not use_acc)
        if frame not in _TARGET_FRAMES or not valid_combo:
            self._invalid_target(t)
            return TargetOutcome.INVALID
        for used, v, bound in (
            (use_pos, pos, MAX_POSITION_M),
            (use_vel, vel, MAX_SPEED),
            (use_acc, acc, MAX_ACCEL),
        ):
            if used and not (all(map(math.isfinite, v)) and math.hypot(*v) <= bound):
                return TargetOutcome.OUT_OF_RANGE
        if (use_yaw and not math.isfinite(yaw)) or (
            use_rate and not (math.isfinite(yaw_rate) and abs(yaw_rate) <= MAX_YAW_RATE)
        ):
            return TargetOutcome.OUT_OF_RANGE
        body = frame in _BODY_FRAMES
        c, sn = (math.cos(s.yaw), math.sin(s.yaw)) if body else (1.0, 0.0)

        def to_ned(v: tuple[float, float, float]) -> np.ndarray:
            x, y, z = v
            return np.array([c * x - sn * y, sn * x + c * y, z]) if body else np.array([x, y, z], dtype=float)

        p_ned = to_ned(pos) if use_pos else None
        if p_ned is not None and frame != mavlink.MAV_FRAME_LOCAL_NED:
            p_ned = p_ned + s.position
        if p_ned is not None and not all(abs(x) <= MAX_POSITION_M for x in p_ned.tolist()):
            return TargetOutcome.OUT_OF_RANGE
        yaw_abs = (yaw + s.yaw if body else yaw) if use_yaw else None
        self._target = _Target(
            pos=p_ned,
            vel=to_ned(vel) if use_vel else None,
            acc=to_ned(acc) if use_acc else None,
            yaw=yaw_abs,
            yaw_rate=float(yaw_rate) if use_rate else None,
            t=t,
        )
        self._target_seq += 1
        self._target_timed_out = False
        self._last_target_t = t
        if self._takeoff and self.mode is Mode.GUIDED:
            self._takeoff = False  # a new target overrides a guided takeoff in progress
            self._ramp = None
            self._flying = True
        self._setpoint = None
        return TargetOutcome.ACCEPTED

    def _invalid_target(self, t: float) -> None:
        """ArduCopter: an invalid target re-initialises GUIDED, which brakes and holds."""
        self._count("target_invalid")
        if self.mode is Mode.GUIDED and self.flying:
            self._target = None
            self._setpoint = None
            self._hold_seq += 1

    def _offboard_signal(self, t: float) -> bool:
        return t - self._last_target_t <= OFFBOARD_SIGNAL_S

    # -------------------------------------------------------------------------------------- stepping
    def _advance(self, t: float, s: VehicleState) -> None:
        """Time-driven events that commands must see (the estimator becoming ready)."""
        self._t = max(self._t, t)
        if not self._ekf_ready and t >= self.config.ekf_delay_s:
            self._ekf_ready = True
            self._say(
                mavlink.MAV_SEVERITY_INFO,
                "EKF3 IMU0 is using GPS" if not self.personality.is_px4 else "Ready for takeoff!",
            )

    def step(self, t: float, s: VehicleState) -> Output:
        """Advance the mode machine to time ``t`` and return what the vehicle must do."""
        self._advance(t, s)
        if not self.armed:
            return Output(False, None, self._hold_seq)
        self._track_ground(t, s)
        if not self.armed:
            return Output(False, None, self._hold_seq)
        self._failsafes(t, s)
        sp = self._guidance(t, s)
        if sp is not None:
            self._setpoint = sp
        return Output(True, self._setpoint, self._hold_seq)

    def _track_ground(self, t: float, s: VehicleState) -> None:
        """Lift-off, touch-down and the auto-disarm timers."""
        lim = self.params.limits()
        if not s.landed:
            if not self._flying:
                self._flying = True
            self._touchdown_announced = False
            return
        if self._takeoff and self._ramp is not None:
            return  # still on the ground at the start of a takeoff
        if self._flying:
            self._flying = False
            self._landed_after_flight = True
            self._ground_since = t
            self._setpoint = None
            if self.personality.is_px4 and not self._touchdown_announced:
                self._say(mavlink.MAV_SEVERITY_INFO, "Landing detected")
            self._touchdown_announced = True
        if self.personality.is_px4:
            delay = lim.landed_disarm_s if self._landed_after_flight else lim.preflight_disarm_s
        else:
            delay = lim.landed_disarm_s if self.mode in (Mode.LAND, Mode.RTL) else lim.preflight_disarm_s
        if delay > 0.0 and t - self._ground_since >= delay:
            self._count("auto_disarm")
            self._disarm("Disarming: landed" if self._landed_after_flight else "Disarming: not taken off")
            if self.mode in (Mode.LAND, Mode.RTL, Mode.TAKEOFF):
                held = Mode.HOLD if self.personality.is_px4 else Mode.LAND
                self.mode = held
                self.custom_mode = self.personality.encode(held)

    def _failsafes(self, t: float, s: VehicleState) -> None:
        lim = self.params.limits()
        if self.mode is not Mode.GUIDED or not self.flying:
            return
        age = t - self._last_target_t
        if self.personality.is_px4 and age > lim.guided_timeout_s:
            self._count("offboard_lost")
            action, number = px4_offboard_loss_mode(lim.offboard_loss_action)
            self._say(
                mavlink.MAV_SEVERITY_CRITICAL,
                f"Failsafe: offboard signal lost, {self.personality.mode_name(action, number)}",
            )
            self._enter(t, action, number, s)
            self.failsafe = True
        elif not self.personality.is_px4 and self._target is not None and not self._target_timed_out:
            moving = self._target.vel is not None or self._target.acc is not None
            if moving and age > lim.guided_timeout_s:
                self._count("guided_timeout")
                self._target_timed_out = True
                self._setpoint = None
                tg = self._target
                if tg.pos is None:
                    self._target = None
                    self._hold_seq += 1  # velocity/acceleration zeroed: brake and hold
                else:
                    dt = min(age, lim.guided_timeout_s)
                    v = tg.vel if tg.vel is not None else np.zeros(3)
                    a = tg.acc if tg.acc is not None else np.zeros(3)
                    tg.pos = tg.pos + v * dt + 0.5 * a * dt * dt
                    tg.vel = tg.acc = None
                    tg.yaw_rate = None
                    self._target_seq += 1

    def _stopping_point(self, s: VehicleState) -> Setpoint | None:
        """PX4's hold entered while flying: held ``v / MPC_XY_P`` ahead of the vehicle at the height of
        the switch, where the position loop asks the speed the vehicle has, so that the switch leaves the
        velocity demand as it was and the speed then decays as ``exp(-MPC_XY_P t)`` (PX4 SIH after the
        offboard-loss failsafe at 5.4 m/s: 0.81-0.85 of the speed left every 0.2 s down to 0.5 m/s, the
        distance flown meanwhile about 5.8 m); the lead is capped (``params.MAX_HOLD_LEAD_S``).  None
        (ArduCopter, MPC_XY_P 0, or on the ground): the vehicle brakes to a point of its own."""
        lead = self.params.limits().hold_lead_s
        if not (self.flying and lead > 0.0):
            return None
        ahead = np.array([s.velocity[0], s.velocity[1], 0.0]) * lead
        return Setpoint(pos=s.position + ahead, vel=np.zeros(3), acc=np.zeros(3), yaw=s.yaw)

    def _guidance(self, t: float, s: VehicleState) -> Setpoint | None:
        """The setpoint of the current mode now (None: keep the last output, or hold)."""
        if self._ramp is not None:
            return self._ramp_guidance(t, s)
        tg = self._target
        if self.mode is Mode.GUIDED and tg is not None and (self.flying or self.personality.is_px4):
            # PX4 OFFBOARD follows its setpoints from the ground too (it takes off on them)
            if self._setpoint is None or self._applied_seq != self._target_seq:
                self._applied_seq = self._target_seq
                return Setpoint(pos=tg.pos, vel=tg.vel, acc=tg.acc, yaw=tg.yaw, yaw_rate=tg.yaw_rate)
            return None
        if not self.flying and self._setpoint is None:
            return Setpoint(pos=np.array([s.position[0], s.position[1], 0.0]), yaw=s.yaw)  # ground idle
        return None

    def _ramp_guidance(self, t: float, s: VehicleState) -> Setpoint:
        ramp = self._ramp
        assert ramp is not None
        if self.mode is Mode.LAND:
            ramp.speed = self._descent(s)
            # descend from where the setpoint is now, at the speed for the current height
            pos, vel, _ = ramp.at(t)
            ramp.start, ramp.t0 = pos, t
            return Setpoint(pos=pos, vel=vel, yaw=ramp.yaw)
        pos, vel, arrived = ramp.at(t)
        if not arrived:
            return Setpoint(pos=pos, vel=vel, yaw=ramp.yaw)
        if self._takeoff:
            if s.position[2] > ramp.goal[2] + TAKEOFF_DONE_M * max(1.0, -ramp.goal[2]):
                return Setpoint(pos=pos, yaw=ramp.yaw)  # the setpoint is there, the vehicle not yet
            self._takeoff = False
            self._ramp = None
            self._flying = True
            if self.personality.is_px4:
                self.mode = Mode.HOLD
                self.custom_mode = self.personality.encode(Mode.HOLD)
            return Setpoint(pos=pos, yaw=ramp.yaw)
        # return leg done: land at home
        self._ramp = None
        self.mode = Mode.LAND
        self.custom_mode = self.personality.encode(Mode.LAND)
        self._ramp = _Ramp(pos, self._land_goal(pos), self._descent(s), t)
        return Setpoint(pos=pos)


class FlightStack:
    """An autopilot flying a ``Vehicle``: snapshots the vehicle, applies the autopilot's ``Output``.

    Pure (no I/O): the MAVLink endpoint and the unit tests drive the same object.  Time is the vehicle's
    simulated time since boot.  The vehicle moves only when the stack steps it, so its snapshot
    (:meth:`state`) is taken once per step and shared by everything that looks at it until the next one:
    the telemetry, the commands in between, and the next step's autopilot (its arrays are read, never
    written).
    """

    def __init__(self, vehicle: Vehicle, autopilot: Autopilot) -> None:
        self.vehicle = vehicle
        self.autopilot = autopilot
        self._applied: Setpoint | None = None
        self._hold_seq = autopilot._hold_seq
        self._state: VehicleState | None = None

    @property
    def t(self) -> float:
        return self.vehicle.time

    def state(self) -> VehicleState:
        """The vehicle as the last step left it."""
        s = self._state
        if s is None:
            v = self.vehicle
            s = self._state = VehicleState(v.position_ned, v.velocity_ned, v.euler[2], v.landed, v.healthy)
        return s

    def step(self, dt: float) -> None:
        """Run the autopilot at the current time, apply its output, then advance the vehicle by ``dt``."""
        v = self.vehicle
        out = self.autopilot.step(v.time, self.state())
        if out.armed != v.motors_armed:
            v.set_motors_armed(out.armed)
            self._applied = None
        if out.setpoint is not None and out.setpoint is not self._applied:
            v.set_setpoint(out.setpoint)
        elif out.setpoint is None and out.hold_seq != self._hold_seq and out.armed:
            v.hold()
        self._applied = out.setpoint
        self._hold_seq = out.hold_seq
        v.step(dt)
        self._state = None
