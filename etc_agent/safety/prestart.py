"""From the ground to the ready points without two vehicles coming within the minimum separation.

Vehicles with homes of their own (real vehicles set down at their starts, the SITL vehicles a launcher
boots itself, bundled or real autopilots, at the ground points below) take off straight up to their ready
altitude and fly level to their ready point (:func:`own_route`), all at once.  Vehicles that *share a
home* (homes within ``min_separation_m`` of each other horizontally, as SITL instances booted at one home
are) cannot all take off at once, so they go one after the other:

* **order**: by ready-point altitude, highest first (ties by id), :func:`prestart_order`;
* **gate**: a vehicle arms only once every vehicle before it in the order that shares its home has
  reported ``ready`` (is hovering at its ready point), :func:`waiting_for`;
* **route**: take off to the low transit height ``h0`` above its home, fly level to below its ready
  point, climb onto it, :func:`route`.

Why this keeps the separation ``d`` from every vehicle already at its ready point ``r_j``: the take-off
and the level leg stay at ``h0`` above the home, at least ``d`` below every ready point (checked by
:func:`route_problems`); the climb column below ``r_k`` ends at ``r_k``, and every ``r_j`` already
occupied is no lower than ``r_k`` (the order), so the column's closest point to ``r_j`` is ``r_k`` itself,
at least ``d`` away as the plan certifies.  Vehicles still on the ground at the shared home are not
counted: they are not flying.  Each vehicle's turn takes a short take-off, a level leg and one climb,
so five vehicles are ready in about two simulated minutes.

**Ground points** (:func:`ground_points`): where a launcher that boots the vehicles itself (SITL
instances) sets each one down so that they need not take off in turn.  The rule, on the *routes* as sets
of points (:func:`own_route`: the climb from the ground point up to the ready altitude, then the level leg
to the ready point; :func:`routes_clear`): every climb is at least ``separation + climb clearance`` from
every other route, and every two level legs are at least ``separation + level clearance`` apart.  That
holds whatever the pace of each vehicle along its route, so all may take off at once: two vehicles that
stray less than half a clearance off their routes keep the separation.  The climb's clearance is the
larger (a vehicle climbing at full rate to a position target strays most); the level legs end at the
ready points, which the plan certifies and the placement does not move.  The points are placed lowest
ready point first (ties by id), each at the candidate nearest below its ready point (on rings of
``step_m`` around it, ``directions`` bearings each, out to ``max_shift_m``) whose route clears the routes
already placed and whose climb clears the ready points still to be placed (their routes end there).  No
candidate for a vehicle: None (the launcher boots the fleet at one home, and the sequence above applies).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

#: Height above the shared home of the take-off and the level leg (m).
LOW_TRANSIT_M = 3.0
#: How much farther apart than the separation :func:`ground_points` keeps a climb from every other route,
#: and two level legs from each other (m): room for each vehicle to stray 2 m off its climb (real PX4 SIH
#: drifted by up to 1.8 m sideways climbing at 3 m/s to a position target, its heading not yet
#: observable) and 0.5 m off its level leg, at its ready altitude.
CLIMB_CLEARANCE_M = 4.0
LEVEL_CLEARANCE_M = 1.0
#: The pace of a level leg (:func:`level_leg`): cruise speed (m/s) and the acceleration at both ends.
LEG_SPEED_MPS = 8.0
LEG_ACCEL_MPS2 = 2.5


def level_leg(
    start: np.ndarray, end: np.ndarray, t: float, speed: float = LEG_SPEED_MPS, accel: float = LEG_ACCEL_MPS2
) -> tuple[np.ndarray, np.ndarray]:
    """(position, velocity) at ``t`` s into a straight leg from ``start`` to ``end`` flown at a
    trapezoidal pace: up to ``speed`` at ``accel``, on at ``speed``, down to rest at ``end`` (a triangle
    when the leg is too short to reach ``speed``).  Streamed to an autopilot with the velocity fed
    forward, it ends its leg at rest on ``end`` instead of overshooting a bare position step (real PX4
    SIH overshot by 1.2-2.5 m), so a vehicle keeps to the room its level leg was given (the agent paces
    the legs of the autopilots that need it: ``AutopilotKind.paced_level_legs``)."""
    d = np.asarray(end, dtype=float) - np.asarray(start, dtype=float)
    length = float(np.linalg.norm(d))
    if length < 1e-9:
        return np.asarray(end, dtype=float).copy(), np.zeros(3)
    u = d / length
    v = min(speed, float(np.sqrt(accel * length)))  # the peak speed
    t_acc = v / accel
    t_cruise = (length - v * t_acc) / v
    t_total = 2.0 * t_acc + t_cruise
    t = min(max(t, 0.0), t_total)
    if t < t_acc:
        s, sd = 0.5 * accel * t * t, accel * t
    elif t < t_acc + t_cruise:
        s, sd = 0.5 * v * t_acc + v * (t - t_acc), v
    else:
        r = t_total - t
        s, sd = length - 0.5 * accel * r * r, accel * r
    return np.asarray(start, dtype=float) + u * s, u * sd


def shares_home(home_a: Sequence[float], home_b: Sequence[float], separation_m: float) -> bool:
    return float(np.hypot(home_a[0] - home_b[0], home_a[1] - home_b[1])) < separation_m


def prestart_order(ready_points: Mapping[int, np.ndarray]) -> list[int]:
    """Vehicle ids by ready-point altitude, highest first (ties by id)."""
    return sorted(ready_points, key=lambda vid: (-float(ready_points[vid][2]), vid))


def waiting_for(
    vid: int,
    ready_points: Mapping[int, np.ndarray],
    homes: Mapping[int, Sequence[float]],
    separation_m: float,
) -> list[int]:
    """The vehicles that must be at their ready points before ``vid`` takes off: those before it in the
    order whose home it shares (``homes`` holds the homes known; ``vid``'s own must be there)."""
    order = prestart_order(ready_points)
    mine = homes[vid]
    before = order[: order.index(vid)]
    return [j for j in before if j in homes and shares_home(homes[j], mine, separation_m)]


def route(home: Sequence[float], ready_point: np.ndarray, low_m: float = LOW_TRANSIT_M) -> list[np.ndarray]:
    """Waypoints (ENU) of a vehicle that shares its home: ``low_m`` above the home, ``low_m`` above the
    home's altitude below its ready point, the ready point."""
    r = np.asarray(ready_point, dtype=float)
    z = float(home[2]) + low_m
    return [np.array([home[0], home[1], z]), np.array([r[0], r[1], z]), r.copy()]


def route_problems(
    home: Sequence[float],
    ready_points: Mapping[int, np.ndarray],
    separation_m: float,
    low_m: float = LOW_TRANSIT_M,
) -> list[str]:
    """Ready points less than the separation above the low transit height (the sequence cannot keep
    the separation from a vehicle hovering there; the operator is told before arming)."""
    z = float(home[2]) + low_m
    return [
        f"vehicle {j}'s ready point is {float(p[2]) - z:.1f} m above the low transit height"
        for j, p in sorted(ready_points.items())
        if float(p[2]) - z < separation_m
    ]


def own_route(home: Sequence[float], ready_point: np.ndarray) -> list[np.ndarray]:
    """Waypoints (ENU) of a vehicle with a home of its own: the home, straight up to the ready point's
    altitude, level to the ready point."""
    h, r = np.asarray(home, dtype=float), np.asarray(ready_point, dtype=float)
    return [h.copy(), np.array([h[0], h[1], r[2]]), r.copy()]


def point_segment_distance(x: np.ndarray, a0: np.ndarray, a1: np.ndarray) -> float:
    """The distance from the point ``x`` to the segment ``a0 a1`` (a point when ``a0 == a1``)."""
    d = a1 - a0
    dd = float(d @ d)
    t = min(max(float((x - a0) @ d) / dd, 0.0), 1.0) if dd > 0.0 else 0.0
    return float(np.linalg.norm(a0 + d * t - x))


def segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> float:
    """The least distance between the segments ``p0 p1`` and ``q0 q1`` (either may be a point).  It is
    reached at an end of one of them (:func:`point_segment_distance`) or, where the two lines' closest
    pair of parameters lies within both segments, there (with ``d1 = p1 - p0``, ``d2 = q1 - q0``,
    ``r = p0 - q0``: ``s = (b f - c e) / (a e - b^2)`` and ``t = (a f - b c) / (a e - b^2)``, with
    ``a = d1.d1``, ``b = d1.d2``, ``c = d1.r``, ``e = d2.d2``, ``f = d2.r``); the least of these
    candidates, each the distance of a pair of actual points, so that short or nearly parallel segments
    lose no accuracy."""
    ends = [
        point_segment_distance(p0, q0, q1),
        point_segment_distance(p1, q0, q1),
        point_segment_distance(q0, p0, p1),
        point_segment_distance(q1, p0, p1),
    ]
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, b, e = float(d1 @ d1), float(d1 @ d2), float(d2 @ d2)
    den = a * e - b * b
    if den > 0.0:
        c, f = float(d1 @ r), float(d2 @ r)
        s, t = (b * f - c * e) / den, (a * f - b * c) / den
        if 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0:
            ends.append(float(np.linalg.norm(p0 + d1 * s - (q0 + d2 * t))))
    return min(ends)


def route_distance(a: Sequence[np.ndarray], b: Sequence[np.ndarray]) -> float:
    """The least distance between two polylines (lists of waypoints)."""
    return min(
        segment_distance(a[i], a[i + 1], b[j], b[j + 1]) for i in range(len(a) - 1) for j in range(len(b) - 1)
    )


def routes_clear(a: Sequence[np.ndarray], b: Sequence[np.ndarray], climb_m: float, level_m: float) -> bool:
    """Two :func:`own_route` routes (home, top of the climb, ready point) clear each other: each climb at
    least ``climb_m`` from the other whole route, the two level legs at least ``level_m`` apart."""
    return (
        route_distance(a[:2], b) >= climb_m
        and route_distance(b[:2], a) >= climb_m
        and route_distance(a[1:], b[1:]) >= level_m
    )


def ground_points(
    ready_points: Mapping[int, np.ndarray],
    separation_m: float,
    climb_clearance_m: float = CLIMB_CLEARANCE_M,
    level_clearance_m: float = LEVEL_CLEARANCE_M,
    ground_z: float = 0.0,
    step_m: float = 0.5,
    directions: int = 24,
    max_shift_m: float = 40.0,
) -> dict[int, np.ndarray] | None:
    """A ground point (ENU, at ``ground_z``) per vehicle from which all may take off at once (module
    doc: :func:`routes_clear` with ``separation_m`` plus each clearance), or None when there is none
    within ``max_shift_m`` of below a ready point."""
    climb_m, level_m = separation_m + climb_clearance_m, separation_m + level_clearance_m
    ready = {vid: np.asarray(p, dtype=float) for vid, p in ready_points.items()}
    order = sorted(ready, key=lambda vid: (float(ready[vid][2]), vid))
    bearings = [2.0 * np.pi * k / directions for k in range(directions)]
    placed: dict[int, list[np.ndarray]] = {}
    for vid in order:
        r = ready[vid]
        others = [p for j, p in ready.items() if j != vid and j not in placed]  # their routes end there
        found = None
        for ring in range(int(max_shift_m / step_m) + 1):
            shift = ring * step_m
            for bearing in bearings[: 1 if ring == 0 else directions]:
                home = np.array([r[0] + shift * np.cos(bearing), r[1] + shift * np.sin(bearing), ground_z])
                path = own_route(home, r)
                if all(route_distance(path[:2], [p, p]) >= climb_m for p in others) and all(
                    routes_clear(path, other, climb_m, level_m) for other in placed.values()
                ):
                    found = path
                    break
            if found is not None:
                break
        if found is None:
            return None
        placed[vid] = found
    return {vid: placed[vid][0] for vid in ready_points}
