"""How the agent asks an autopilot for its modes: ArduCopter GUIDED and PX4 OFFBOARD conventions.

Chosen from the HEARTBEAT's ``autopilot`` field (the agent never assumes the bundled SITL):

* ArduCopter (MAV_AUTOPILOT_ARDUPILOTMEGA = 3): ``custom_mode`` is the copter mode number
  (pymavlink's ``COPTER_MODE_*``); the agent uses GUIDED (4), LOITER (5) to hold and LAND (9).
  MAV_CMD_DO_SET_MODE: param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED (1), param2 = mode.  Takeoff with
  MAV_CMD_NAV_TAKEOFF (param7 = metres above home) once armed in GUIDED; position targets are obeyed only
  in GUIDED, after takeoff.
* PX4 (MAV_AUTOPILOT_PX4 = 12): ``custom_mode = main << 16 | sub << 24``; OFFBOARD is main 6, hold is
  AUTO.LOITER (main 4, sub 3), land AUTO.LAND (4, 6).  DO_SET_MODE: param1 = 1, param2 = main, param3 = sub.
  OFFBOARD is accepted only while setpoints are already flowing (>= 2 Hz), so the agent streams a hold
  setpoint first, switches, arms, and climbs with position setpoints (no takeoff command).  Once the
  setpoints stop for COM_OF_LOSS_T, PX4's offboard-loss failsafe takes the vehicle out of OFFBOARD (PX4
  v1.15 SIH: into POSCTL) and its HEARTBEAT says MAV_STATE_CRITICAL until a mode is commanded; a Hold a
  pilot commands says ACTIVE (:meth:`AutopilotKind.held_by_signal_loss`).

The PX4 main and sub mode numbers (PX4's ``px4_custom_mode.h``) are written out here: pymavlink's dialect
modules do not define them.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

#: PX4 main modes (byte 2 of ``custom_mode``) and AUTO sub modes (byte 3) the agent uses.
PX4_MAIN_POSCTL, PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD = 3, 4, 6
PX4_AUTO_LOITER, PX4_AUTO_LAND = 3, 6

_CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED  # DO_SET_MODE param1: param2 (and param3) are custom

_COPTER_NAMES = {
    mavlink.COPTER_MODE_STABILIZE: "STABILIZE",
    mavlink.COPTER_MODE_GUIDED: "GUIDED",
    mavlink.COPTER_MODE_LOITER: "LOITER",
    mavlink.COPTER_MODE_RTL: "RTL",
    mavlink.COPTER_MODE_LAND: "LAND",
    mavlink.COPTER_MODE_BRAKE: "BRAKE",
}


@dataclass(frozen=True)
class AutopilotKind:
    name: str
    guided: tuple[float, float, float]  # DO_SET_MODE param1..3 for GUIDED / OFFBOARD
    hold: tuple[float, float, float]
    land: tuple[float, float, float]
    takeoff_by_command: bool  # ArduCopter: NAV_TAKEOFF; PX4: climb in OFFBOARD with setpoints
    setpoints_before_mode: bool  # PX4: OFFBOARD needs setpoints flowing before the switch
    #: PX4: OFFBOARD flies a bare position target at full speed and overshoots it (by 1.2-2.5 m), so the
    #: agent paces its level legs (:func:`etc_agent.safety.prestart.level_leg`); ArduCopter's GUIDED
    #: shapes a position target itself and stops on it (fed a pace, it overshot a 7 m leg by 3.5 m)
    paced_level_legs: bool = False
    #: PX4: an integer parameter's PARAM_VALUE carries its bytes, not its value cast to a float
    params_bytewise: bool = False

    def in_guided(self, custom_mode: int) -> bool:
        if self.name == "ardupilot":
            return custom_mode == mavlink.COPTER_MODE_GUIDED
        return (custom_mode >> 16) & 0xFF == PX4_MAIN_OFFBOARD

    def held_by_signal_loss(self, custom_mode: int, system_status: int) -> bool:
        """Out of GUIDED / OFFBOARD because its setpoints stopped, and nobody has commanded a mode since:
        PX4's offboard-loss failsafe (CRITICAL while it holds).  ArduCopter stays in GUIDED when they stop,
        so a vehicle of its out of GUIDED was put there by somebody."""
        return (
            self.name == "px4"
            and not self.in_guided(custom_mode)
            and system_status == mavlink.MAV_STATE_CRITICAL
        )

    def mode_name(self, custom_mode: int) -> str:
        if self.name == "ardupilot":
            return _COPTER_NAMES.get(custom_mode, f"mode {custom_mode}")
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        return {PX4_MAIN_OFFBOARD: "OFFBOARD", PX4_MAIN_POSCTL: "POSCTL"}.get(main, f"main {main} sub {sub}")


ARDUCOPTER = AutopilotKind(
    "ardupilot",
    guided=(_CUSTOM, mavlink.COPTER_MODE_GUIDED, 0),
    hold=(_CUSTOM, mavlink.COPTER_MODE_LOITER, 0),
    land=(_CUSTOM, mavlink.COPTER_MODE_LAND, 0),
    takeoff_by_command=True,
    setpoints_before_mode=False,
)
PX4 = AutopilotKind(
    "px4",
    guided=(_CUSTOM, PX4_MAIN_OFFBOARD, 0),
    hold=(_CUSTOM, PX4_MAIN_AUTO, PX4_AUTO_LOITER),
    land=(_CUSTOM, PX4_MAIN_AUTO, PX4_AUTO_LAND),
    takeoff_by_command=False,
    setpoints_before_mode=True,
    params_bytewise=True,
    paced_level_legs=True,
)


class UnsupportedAutopilot(RuntimeError):
    pass


def autopilot_kind(autopilot: int) -> AutopilotKind:
    """The conventions for a HEARTBEAT ``autopilot`` value (raises UnsupportedAutopilot otherwise)."""
    if autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return ARDUCOPTER
    if autopilot == mavlink.MAV_AUTOPILOT_PX4:
        return PX4
    raise UnsupportedAutopilot(
        f"HEARTBEAT autopilot = {autopilot}: etc-agent flies ArduPilot (3) in GUIDED and PX4 (12) in OFFBOARD"
    )
