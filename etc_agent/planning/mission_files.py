"""Ground-station mission files, pure (text in, dataclasses out, text back): QGroundControl's ``.plan``
(JSON) and the ``QGC WPL 110`` waypoint list (Mission Planner's ``.waypoints``), and the route a vehicle
of the fleet flies from one.

The rules of a route (:func:`route_of`):

* The home is the ``.plan``'s ``mission.plannedHomePosition`` ``[lat, lon, alt AMSL]``, or item 0 of a
  waypoint list (the home line both ground stations write first).
* The items are read in order: at most one ``NAV_TAKEOFF`` (22), before every waypoint, which the fleet
  flies itself (its take-off and climb to the ready point), then ``NAV_WAYPOINT`` (16) items: the first is
  the start of the trajectory, the last its goal, the ones between are waypoints it passes through.  A
  route needs two waypoints at least.
* Altitudes: frame 3 / 6 (``GLOBAL_RELATIVE_ALT``, QGroundControl's default) are metres above the home,
  frame 0 / 5 (``GLOBAL``) metres above mean sea level.
* Everything else is refused by name (a file is not flown with an item silently dropped): loiters,
  return-to-launch, landing, ROI, camera and every other ``DO_*`` / ``CONDITION_*`` command, a waypoint
  with a hold time (the trajectory passes waypoints without stopping), altitudes above terrain (frame
  10 / 11), QGroundControl's complex items (survey, corridor and structure scans), a geofence or rally
  points (the fleet keeps to the scenario's ``[limits]`` instead).

Every problem of a file is collected into one :class:`MissionFileError` naming the file and the item.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from network.geo import Origin, enu_to_geodetic, geodetic_to_enu

NAV_WAYPOINT = 16
NAV_TAKEOFF = 22
#: The frames of a route's altitudes: above the home (relative) or above mean sea level.
RELATIVE_FRAMES = (3, 6)
AMSL_FRAMES = (0, 5)
#: Names of the MAVLink commands a ground station puts in a mission (MAV_CMD_ without the prefix), for the
#: messages; any other is named by its number.
COMMAND_NAMES = {
    16: "NAV_WAYPOINT",
    17: "NAV_LOITER_UNLIM",
    18: "NAV_LOITER_TURNS",
    19: "NAV_LOITER_TIME",
    20: "NAV_RETURN_TO_LAUNCH",
    21: "NAV_LAND",
    22: "NAV_TAKEOFF",
    30: "NAV_CONTINUE_AND_CHANGE_ALT",
    31: "NAV_LOITER_TO_ALT",
    82: "NAV_SPLINE_WAYPOINT",
    84: "NAV_VTOL_TAKEOFF",
    85: "NAV_VTOL_LAND",
    93: "NAV_DELAY",
    94: "NAV_PAYLOAD_PLACE",
    112: "CONDITION_DELAY",
    113: "CONDITION_CHANGE_ALT",
    114: "CONDITION_DISTANCE",
    115: "CONDITION_YAW",
    176: "DO_SET_MODE",
    177: "DO_JUMP",
    178: "DO_CHANGE_SPEED",
    179: "DO_SET_HOME",
    181: "DO_SET_RELAY",
    183: "DO_SET_SERVO",
    189: "DO_LAND_START",
    195: "DO_SET_ROI_LOCATION",
    197: "DO_SET_ROI_NONE",
    201: "DO_SET_ROI",
    203: "DO_DIGICAM_CONTROL",
    205: "DO_MOUNT_CONTROL",
    206: "DO_SET_CAM_TRIGG_DIST",
    214: "DO_SET_CAM_TRIGG_INTERVAL",
    530: "SET_CAMERA_MODE",
    2000: "IMAGE_START_CAPTURE",
    2001: "IMAGE_STOP_CAPTURE",
    2500: "VIDEO_START_CAPTURE",
    2501: "VIDEO_STOP_CAPTURE",
    3000: "DO_VTOL_TRANSITION",
}
WPL_HEADER = "QGC WPL 110"


class MissionFileError(ValueError):
    """A mission file that cannot be flown as a route; ``problems`` lists every reason, one per item."""

    def __init__(self, name: str, problems: Sequence[str]) -> None:
        self.problems = tuple(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"{name or 'mission file'}: {len(self.problems)} problem(s):\n{lines}")


@dataclass(frozen=True)
class MissionItem:
    """One mission item as the ground station stores it: ``params`` are param1..param4 (nan where the file
    says null), then the item's latitude and longitude (deg) and altitude (m, in ``frame``); ``kind`` is
    QGroundControl's item type (``"SimpleItem"``, or a complex item's ``complexItemType``)."""

    command: int
    frame: int
    params: tuple[float, float, float, float]
    lat: float
    lon: float
    alt: float
    kind: str = "SimpleItem"
    autocontinue: bool = True

    @property
    def name(self) -> str:
        return command_name(self.command)


@dataclass(frozen=True)
class GroundMission:
    """A mission as a ground station saves it: the home (lat, lon deg, alt m AMSL) and the items in order,
    and what a ``.plan`` holds beside them (counted so that a route can refuse them by name)."""

    home: tuple[float, float, float]
    items: tuple[MissionItem, ...]
    geofence_shapes: int = 0
    rally_points: int = 0
    cruise_speed: float = 15.0  # the .plan's mission.cruiseSpeed / hoverSpeed (m/s), kept for a round trip
    hover_speed: float = 5.0


def command_name(command: int) -> str:
    """``NAV_WAYPOINT`` for 16, ``MAV_CMD 1234`` for a command without a name here."""
    return COMMAND_NAMES.get(command, f"MAV_CMD {command}")


# -- QGroundControl .plan ---------------------------------------------------------------------------------
def _finite(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _param(value: Any) -> float:
    return float(value) if _finite(value) else math.nan


def parse_plan(text: str, name: str = "") -> GroundMission:
    """A QGroundControl ``.plan`` (JSON, ``fileType`` "Plan") as a :class:`GroundMission`; raises
    :class:`MissionFileError` naming every malformed part."""
    try:
        doc = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise MissionFileError(name, [f"not a JSON document: {exc}"]) from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise MissionFileError(
            name, ['not a QGroundControl plan (expected a JSON object with "fileType": "Plan")']
        )
    mission = doc.get("mission")
    if not isinstance(mission, dict):
        raise MissionFileError(name, ['"mission": missing or not an object'])
    problems: list[str] = []
    home = mission.get("plannedHomePosition")
    if not (isinstance(home, list) and len(home) == 3 and all(_finite(x) for x in home)):
        problems.append(f"mission.plannedHomePosition = {home!r}: expected [lat, lon, alt AMSL]")
        home = [math.nan] * 3
    raw = mission.get("items")
    if not isinstance(raw, list):
        problems.append("mission.items: missing or not a list")
        raw = []
    items = []
    for k, it in enumerate(raw, start=1):
        where = f"item {k}"
        if not isinstance(it, dict):
            problems.append(f"{where}: not an object")
            continue
        if it.get("type") == "ComplexItem":  # kept by kind, for the route to refuse by name
            nan = math.nan
            items.append(
                MissionItem(0, 0, (nan, nan, nan, nan), nan, nan, nan, str(it.get("complexItemType")))
            )
            continue
        params = it.get("params")
        cmd, frame = it.get("command"), it.get("frame")
        ok = (
            it.get("type") == "SimpleItem"
            and isinstance(cmd, int)
            and isinstance(frame, int)
            and isinstance(params, list)
            and len(params) == 7
        )
        if not ok:
            problems.append(f"{where}: expected a SimpleItem with an integer command, frame and 7 params")
            continue
        items.append(
            MissionItem(
                cmd,
                frame,
                (_param(params[0]), _param(params[1]), _param(params[2]), _param(params[3])),
                _param(params[4]),
                _param(params[5]),
                _param(params[6]),
                autocontinue=bool(it.get("autoContinue", True)),
            )
        )
    fence = doc.get("geoFence") if isinstance(doc.get("geoFence"), dict) else {}
    rally = doc.get("rallyPoints") if isinstance(doc.get("rallyPoints"), dict) else {}
    shapes = len(fence.get("polygons") or []) + len(fence.get("circles") or [])
    speeds = [mission.get(k) for k in ("cruiseSpeed", "hoverSpeed")]
    if problems:
        raise MissionFileError(name, problems)
    return GroundMission(
        (float(home[0]), float(home[1]), float(home[2])),
        tuple(items),
        shapes,
        len(rally.get("points") or []),
        *(float(v) if _finite(v) else d for v, d in zip(speeds, (15.0, 5.0), strict=True)),
    )


def _json_number(x: float) -> float | None:
    return None if math.isnan(x) else x


def dump_plan(m: GroundMission) -> str:
    """The ``.plan`` text QGroundControl writes for ``m``'s home and simple items (multirotor, ArduPilot
    firmware type; no geofence, no rally points)."""
    items = []
    for k, it in enumerate(m.items, start=1):
        if it.kind != "SimpleItem":
            raise ValueError(f"item {k}: a {it.kind} complex item cannot be written back")
        items.append(
            {
                "AMSLAltAboveTerrain": None,
                "Altitude": _json_number(it.alt),
                "AltitudeMode": 1 if it.frame in RELATIVE_FRAMES else 2,
                "autoContinue": it.autocontinue,
                "command": it.command,
                "doJumpId": k,
                "frame": it.frame,
                "params": [_json_number(x) for x in (*it.params, it.lat, it.lon, it.alt)],
                "type": "SimpleItem",
            }
        )
    doc = {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": m.cruise_speed,
            "firmwareType": 3,
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": m.hover_speed,
            "items": items,
            "plannedHomePosition": list(m.home),
            "vehicleType": 2,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
    return json.dumps(doc, indent=4) + "\n"


# -- QGC WPL 110 --------------------------------------------------------------------------------------------
def parse_wpl(text: str, name: str = "") -> GroundMission:
    """A ``QGC WPL 110`` waypoint list: a header line, then one tab-separated line per item
    ``INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 LAT LON ALT AUTOCONTINUE``; item 0 is the home (alt AMSL)."""
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if not lines or lines[0].split() != WPL_HEADER.split():
        raise MissionFileError(name, [f"not a waypoint list (the first line must be {WPL_HEADER!r})"])
    problems: list[str] = []
    rows: list[MissionItem] = []
    for k, line in enumerate(lines[1:]):
        fields = line.split()
        try:
            if len(fields) != 12:
                raise ValueError(f"{len(fields)} fields")
            index, frame, cmd, auto = int(fields[0]), int(fields[2]), int(fields[3]), int(fields[11])
            nums = [float(x) for x in fields[4:11]]
        except ValueError as exc:
            problems.append(
                f"line {k + 2}: expected 12 fields INDEX CURRENT FRAME COMMAND P1..P4 LAT LON ALT "
                f"AUTOCONTINUE ({exc})"
            )
            continue
        if index != k:
            problems.append(f"line {k + 2}: index {index}, expected {k}")
        if not all(math.isfinite(x) for x in nums[4:]):
            problems.append(f"line {k + 2}: latitude, longitude and altitude must be finite numbers")
        rows.append(
            MissionItem(cmd, frame, tuple(nums[:4]), nums[4], nums[5], nums[6], autocontinue=auto != 0)
        )
    if not rows and not problems:
        problems.append("no home line (item 0)")
    if problems:
        raise MissionFileError(name, problems)
    home = rows[0]
    return GroundMission((home.lat, home.lon, home.alt), tuple(rows[1:]))


def _wpl_number(x: float) -> str:
    """The shortest text that reads back as ``x`` (nan, which the format cannot hold, as 0)."""
    return repr(float(x)) if math.isfinite(x) else "0"


def dump_wpl(m: GroundMission) -> str:
    """The ``QGC WPL 110`` text of ``m``: the home as item 0 (frame 0, AMSL), then the items."""
    lat, lon, alt = m.home
    rows = [(1, MissionItem(NAV_WAYPOINT, 0, (0.0, 0.0, 0.0, 0.0), lat, lon, alt))]
    rows += [(0, it) for it in m.items]
    out = [WPL_HEADER]
    for k, (current, it) in enumerate(rows):
        nums = "\t".join(_wpl_number(x) for x in (*it.params, it.lat, it.lon, it.alt))
        out.append(f"{k}\t{current}\t{it.frame}\t{it.command}\t{nums}\t{int(it.autocontinue)}")
    return "\n".join(out) + "\n"


# -- the route of a vehicle ---------------------------------------------------------------------------------
def geodetic_route(m: GroundMission, name: str = "") -> list[tuple[float, float, float]]:
    """The route's points (lat, lon deg, alt m AMSL) in order: start, waypoints, goal (module docstring);
    raises :class:`MissionFileError` naming every item it does not fly."""
    problems: list[str] = []
    points: list[tuple[float, float, float]] = []
    for k, it in enumerate(m.items, start=1):
        where = f"item {k}"
        if it.kind != "SimpleItem":
            problems.append(
                f"{where}: a {it.kind} complex item is not supported (only a take-off and waypoints)"
            )
            continue
        if it.command == NAV_TAKEOFF:
            if points:
                problems.append(f"{where}: NAV_TAKEOFF after a waypoint (a take-off comes first)")
            continue
        if it.command != NAV_WAYPOINT:
            problems.append(
                f"{where}: {it.name} ({it.command}) is not supported (only NAV_TAKEOFF and NAV_WAYPOINT)"
            )
            continue
        if math.isfinite(it.params[0]) and it.params[0] > 0:
            problems.append(
                f"{where}: NAV_WAYPOINT with a hold time of {it.params[0]:g} s is not supported "
                "(the trajectory passes its waypoints without stopping)"
            )
            continue
        if it.frame in RELATIVE_FRAMES:
            alt = m.home[2] + it.alt
        elif it.frame in AMSL_FRAMES:
            alt = it.alt
        else:
            why = (
                "altitude above terrain needs terrain data" if it.frame in (10, 11) else "not a global frame"
            )
            problems.append(
                f"{where}: frame {it.frame} is not supported ({why}; use relative or AMSL altitudes)"
            )
            continue
        if not (-90 <= it.lat <= 90 and -180 <= it.lon <= 180):
            problems.append(f"{where}: latitude {it.lat!r}, longitude {it.lon!r} are not a position")
            continue
        points.append((it.lat, it.lon, alt))
    if m.geofence_shapes:
        problems.append(
            f"geoFence: {m.geofence_shapes} shape(s) are not supported "
            "(the fleet keeps to the scenario's limits)"
        )
    if m.rally_points:
        problems.append(f"rallyPoints: {m.rally_points} rally point(s) are not supported")
    if not problems and len(points) < 2:
        problems.append(
            f"{len(points)} waypoint(s): a route needs a start and a goal (two waypoints at least)"
        )
    if problems:
        raise MissionFileError(name, problems)
    return points


def enu_route(m: GroundMission, origin: Origin, name: str = "") -> np.ndarray:
    """:func:`geodetic_route` in the scenario's ENU frame about ``origin`` (``(K, 3)`` metres)."""
    return np.array([geodetic_to_enu(lat, lon, alt, origin) for lat, lon, alt in geodetic_route(m, name)])


def route_mission(
    points_enu: np.ndarray, origin: Origin, home: tuple[float, float, float], takeoff_alt: float = 10.0
) -> GroundMission:
    """The mission a ground station would hold for a route given in ENU metres about ``origin``: a
    take-off to ``takeoff_alt`` above ``home``, then one waypoint per point, altitudes relative to the
    home (frame 3), as QGroundControl plans them."""
    items = [MissionItem(NAV_TAKEOFF, 3, (0.0, 0.0, 0.0, math.nan), home[0], home[1], takeoff_alt)]
    for p in np.asarray(points_enu, dtype=float):
        lat, lon, alt = enu_to_geodetic(p, origin)
        items.append(MissionItem(NAV_WAYPOINT, 3, (0.0, 0.0, 0.0, math.nan), lat, lon, alt - home[2]))
    return GroundMission(home, tuple(items))
