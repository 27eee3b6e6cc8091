"""Autopilot identities: how ArduCopter and PX4 name their flight modes on the wire.

The autopilot (``sitl_vehicle.autopilot.state_machine``) works with personality-neutral ``Mode`` values; a
``Personality`` maps them to and from the HEARTBEAT ``custom_mode`` and the parameters of
MAV_CMD_DO_SET_MODE (176) / SET_MODE.

* ArduCopter (``MAV_AUTOPILOT_ARDUPILOTMEGA``): ``custom_mode`` is the copter mode number
  (STABILIZE 0, ALT_HOLD 2, GUIDED 4, LOITER 5, RTL 6, LAND 9, POSHOLD 16, BRAKE 17); DO_SET_MODE takes
  ``param1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED (1)``, ``param2 = mode number``.
* PX4 (``MAV_AUTOPILOT_PX4``): ``custom_mode`` is the union of ``px4_custom_mode.h``:
  ``custom_mode = main_mode << 16 | sub_mode << 24`` (byte 2 main mode, byte 3 sub mode); main modes
  MANUAL 1, ALTCTL 2, POSCTL 3, AUTO 4, OFFBOARD 6, STABILIZED 7; AUTO sub modes READY 1, TAKEOFF 2,
  LOITER 3, MISSION 4, RTL 5, LAND 6.  DO_SET_MODE takes ``param2 = main``, ``param3 = sub``.

MAVLink values come from pymavlink's dialect (ArduCopter's mode numbers are its ``COPTER_MODE_*``); the
PX4 main and sub mode numbers are written out here, since pymavlink's dialect modules do not define them.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink


class Mode(enum.Enum):
    """Personality-neutral flight modes of the simulated autopilot."""

    MANUAL = "manual"  # STABILIZE / ALT_HOLD / POSCTL...: no stick input here, so it holds when airborne
    GUIDED = "guided"  # ArduCopter GUIDED, PX4 OFFBOARD: follows SET_POSITION_TARGET_LOCAL_NED
    TAKEOFF = "takeoff"  # PX4 AUTO.TAKEOFF (ArduCopter takes off inside GUIDED)
    HOLD = "hold"  # ArduCopter LOITER / BRAKE / POSHOLD, PX4 AUTO.LOITER (Hold) / POSCTL (Position)
    RTL = "rtl"  # return to home at the current altitude, then land
    LAND = "land"


# ArduCopter copter mode numbers (ArduCopter/mode.h, enum class Number; pymavlink's COPTER_MODE).
_COPTER_MODES: dict[int, Mode] = {
    mavlink.COPTER_MODE_STABILIZE: Mode.MANUAL,
    mavlink.COPTER_MODE_ALT_HOLD: Mode.MANUAL,
    mavlink.COPTER_MODE_GUIDED: Mode.GUIDED,
    mavlink.COPTER_MODE_LOITER: Mode.HOLD,
    mavlink.COPTER_MODE_RTL: Mode.RTL,
    mavlink.COPTER_MODE_LAND: Mode.LAND,
    mavlink.COPTER_MODE_POSHOLD: Mode.HOLD,
    mavlink.COPTER_MODE_BRAKE: Mode.HOLD,
}
_COPTER_NUMBER: dict[Mode, int] = {
    Mode.MANUAL: mavlink.COPTER_MODE_STABILIZE,
    Mode.GUIDED: mavlink.COPTER_MODE_GUIDED,
    Mode.HOLD: mavlink.COPTER_MODE_LOITER,
    Mode.RTL: mavlink.COPTER_MODE_RTL,
    Mode.LAND: mavlink.COPTER_MODE_LAND,
}
_COPTER_NAMES = {
    mavlink.COPTER_MODE_STABILIZE: "STABILIZE",
    mavlink.COPTER_MODE_ALT_HOLD: "ALT_HOLD",
    mavlink.COPTER_MODE_GUIDED: "GUIDED",
    mavlink.COPTER_MODE_LOITER: "LOITER",
    mavlink.COPTER_MODE_RTL: "RTL",
    mavlink.COPTER_MODE_LAND: "LAND",
    mavlink.COPTER_MODE_POSHOLD: "POSHOLD",
    mavlink.COPTER_MODE_BRAKE: "BRAKE",
}

# PX4 main modes and AUTO sub modes (PX4's px4_custom_mode.h; not in pymavlink's dialects).

PX4_MAIN_MANUAL, PX4_MAIN_ALTCTL, PX4_MAIN_POSCTL, PX4_MAIN_AUTO = 1, 2, 3, 4
PX4_MAIN_OFFBOARD, PX4_MAIN_STABILIZED = 6, 7
PX4_AUTO_READY, PX4_AUTO_TAKEOFF, PX4_AUTO_LOITER, PX4_AUTO_MISSION = 1, 2, 3, 4
PX4_AUTO_RTL, PX4_AUTO_LAND = 5, 6

_PX4_MODES: dict[tuple[int, int], Mode] = {
    (PX4_MAIN_MANUAL, 0): Mode.MANUAL,
    (PX4_MAIN_ALTCTL, 0): Mode.MANUAL,
    (PX4_MAIN_POSCTL, 0): Mode.HOLD,  # sticks centred: position hold
    (PX4_MAIN_STABILIZED, 0): Mode.MANUAL,
    (PX4_MAIN_OFFBOARD, 0): Mode.GUIDED,
    (PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF): Mode.TAKEOFF,
    (PX4_MAIN_AUTO, PX4_AUTO_LOITER): Mode.HOLD,
    (PX4_MAIN_AUTO, PX4_AUTO_RTL): Mode.RTL,
    (PX4_MAIN_AUTO, PX4_AUTO_LAND): Mode.LAND,
}
_PX4_ENCODING: dict[Mode, tuple[int, int]] = {
    Mode.MANUAL: (PX4_MAIN_MANUAL, 0),
    Mode.GUIDED: (PX4_MAIN_OFFBOARD, 0),
    Mode.TAKEOFF: (PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF),
    Mode.HOLD: (PX4_MAIN_AUTO, PX4_AUTO_LOITER),
    Mode.RTL: (PX4_MAIN_AUTO, PX4_AUTO_RTL),
    Mode.LAND: (PX4_MAIN_AUTO, PX4_AUTO_LAND),
}
_PX4_NAMES = {
    Mode.MANUAL: "Manual",
    Mode.GUIDED: "Offboard",
    Mode.TAKEOFF: "Takeoff",
    Mode.HOLD: "Hold",
    Mode.RTL: "Return",
    Mode.LAND: "Land",
}

#: PX4's own names of the stick modes (a hold in POSCTL is "Position", not "Hold").
_PX4_MAIN_NAMES = {
    (PX4_MAIN_MANUAL, 0): "Manual",
    (PX4_MAIN_ALTCTL, 0): "Altitude",
    (PX4_MAIN_POSCTL, 0): "Position",
    (PX4_MAIN_STABILIZED, 0): "Stabilized",
}


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4 ``custom_mode``: main mode in byte 2, sub mode in byte 3 (px4_custom_mode.h union)."""
    return (main & 0xFF) << 16 | (sub & 0xFF) << 24


def px4_offboard_loss_mode(action: int) -> tuple[Mode, int]:
    """The mode and ``custom_mode`` PX4's offboard-loss failsafe switches to for COM_OBL_RC_ACT
    ``action``: 0 Position (POSCTL, a position hold: PX4's default, as PX4 v1.15 SIH enters it), 3 Return,
    4 Land, any other Hold (AUTO.LOITER: Altitude and Manual need sticks this SITL has not, terminate
    and disarm are not simulated)."""
    if action == 0:
        return Mode.HOLD, px4_custom_mode(PX4_MAIN_POSCTL)
    mode = {3: Mode.RTL, 4: Mode.LAND}.get(action, Mode.HOLD)
    return mode, px4_custom_mode(*_PX4_ENCODING[mode])


def px4_split(custom_mode: int) -> tuple[int, int]:
    """(main, sub) of a PX4 ``custom_mode``."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


@dataclass(frozen=True)
class Personality:
    """Wire identity of one autopilot family."""

    name: str  # "ardupilot" or "px4"

    def __post_init__(self) -> None:
        if self.name not in ("ardupilot", "px4"):
            raise ValueError(f"personality must be 'ardupilot' or 'px4', got {self.name!r}")

    @property
    def is_px4(self) -> bool:
        return self.name == "px4"

    @property
    def autopilot_type(self) -> int:
        """HEARTBEAT.autopilot."""
        return mavlink.MAV_AUTOPILOT_PX4 if self.is_px4 else mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA

    @property
    def initial_mode(self) -> Mode:
        """Mode at boot: STABILIZE on ArduCopter; PX4 boots in HOLD (AUTO.LOITER) when it has a position."""
        return Mode.HOLD if self.is_px4 else Mode.MANUAL

    def encode(self, mode: Mode, selected: int | None = None) -> int:
        """HEARTBEAT ``custom_mode`` of ``mode``: ``selected`` (the exact ``custom_mode`` chosen, an
        ArduCopter number or a PX4 main / sub pair, as POSCTL for a hold) when it names ``mode``, else the
        mode's own."""
        if selected is not None and self.decode(selected) == mode:
            return int(selected)
        if self.is_px4:
            return px4_custom_mode(*_PX4_ENCODING[mode])
        return _COPTER_NUMBER[mode]

    def decode(self, custom_mode: int) -> Mode | None:
        """Mode named by a SET_MODE ``custom_mode``, or None if this personality has no such mode."""
        if self.is_px4:
            return _PX4_MODES.get(px4_split(custom_mode))
        return _COPTER_MODES.get(int(custom_mode))

    def decode_do_set_mode(self, param1: float, param2: float, param3: float) -> tuple[Mode | None, int]:
        """(mode, custom_mode) named by MAV_CMD_DO_SET_MODE's params, mode None if unknown."""
        if not all(math.isfinite(x) and 0 <= x < 2**31 for x in (param1, param2, param3)):
            return None, 0
        if not int(param1) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None, 0
        custom = px4_custom_mode(int(param2), int(param3)) if self.is_px4 else int(param2)
        return self.decode(custom), custom

    def mode_name(self, mode: Mode, custom_mode: int | None = None) -> str:
        """Human name as the real autopilot prints it."""
        if self.is_px4:
            return _PX4_MAIN_NAMES.get(px4_split(self.encode(mode, custom_mode)), _PX4_NAMES[mode])
        return _COPTER_NAMES.get(self.encode(mode, custom_mode), mode.value.upper())
