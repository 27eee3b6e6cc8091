"""The missions an operator asks for (``etc-plan mission``), pure: per vehicle a route in the scenario's
ENU frame (start, waypoints, goal), the boundary velocities and a common arrival time ``t_f`` or none,
planned by the cooperative optimiser (:func:`etc_agent.planning.optimiser.plan`) and certified like every
plan (:func:`etc_agent.planning.verify.verify`), or refused with the reasons.

The rules:

* **Boundary velocities.**  ``rest``: zero.  ``cruise``: level flight along the horizontal direction of
  the route's first leg (at the start) or last leg (at the goal), at the cruise speed: the one given,
  else the vehicle's route length over ``t_f`` (its mean speed, as the paper's 150 m in 21.1 s).  A vector
  (E, N, U m/s): that velocity for every vehicle.  The end velocity cannot be rest: a vehicle arrives when
  it crosses the plane through ``p_d(t_f)`` normal to ``p_d'(t_f)`` (docs/design.md, "Arrival").
* **Waypoints.**  Vehicle i passes its waypoint ``w`` at the time the along-track profile reaches the
  route's length up to ``w`` (the polyline through the points): the profile is the minimum-acceleration
  curve from 0 to the route length ``L_i`` with the boundary speeds (:func:`passage_times`).  The
  optimiser holds the passages as equalities.  One Bezier curve per vehicle holds
  ``MAX_WAYPOINTS`` waypoints at most (its degree grows by two per waypoint from ``BASE_DEGREE``).
* **Refusals** (:func:`refusals`, before any planning; each a necessary condition, so a refused mission
  has no trajectory at all, not only none from this planner):
  - separation at the ends: every trajectory is at its start at t = 0 and at its goal at ``t_f``, so two
    starts (or two goals) closer than ``d_min`` cannot be separated; nor two waypoints passed at the same
    instant (:func:`passage_conflicts`, checked with the passage times);
  - boundary velocities within the speed, climb and descent limits, a horizontal leg where ``cruise``
    needs a direction, a cruise speed a vehicle can reach within its route at ``a_max``;
  - time (:func:`needs`): no curve through the points in order is shorter than the polyline ``L``, and
    ``|p'| <= v_max``, ``|p''| <= a_max`` from speed ``u_0`` to ``u_1`` cover ``L`` in the trapezoid time
    of :func:`travel_time` at best; climbing ``U`` metres and descending ``D`` metres in all (summed over
    the legs) take ``U / climb + D / descent`` at least.
* **The shortest t_f** (none given): ``t_lb``, the smallest ``t_f`` the refusals let through (bisection);
  then, vehicle by vehicle (the one with the largest bound first), the shortest ``t_f`` not below the
  current one at which the planner certifies that vehicle's curve alone (:func:`shortest_alone`: up by
  10 % on a 0.1 s grid until certified, then bisection down to ``SEARCH_RESOLUTION_S``); then the
  fleet's plan at the last of those, raised by 10 % until the separation is certified too
  (``FLEET_TRIES`` times at most).  It is the shortest this planner certifies on that grid (the hull
  bounds are conservative, so it lies above ``t_lb``), not a proven optimum.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from threadpoolctl import threadpool_limits

from etc_agent.planning.lattice import generated_document
from etc_agent.planning.optimiser import Plan, PlanningError, PlanSpec, min_accel_curve, plan
from etc_agent.planning.verify import MAX_CLIMB, MAX_DESCENT
from network.scenario import CoordinationSpec
from network.topology.cli import topology_report
from network.topology.schedule import Schedule

BASE_DEGREE = 10
MAX_WAYPOINTS = 5
SEARCH_RESOLUTION_S = 0.1
SEARCH_GROWTH = 1.1
#: Fleet plans tried (t_f raised by SEARCH_GROWTH each time) once every vehicle alone is certified.
FLEET_TRIES = 4
#: How far above the refusals' bound the search looks before it gives up.
SEARCH_SPAN = 4.0
#: A leg shorter than this horizontally has no cruise direction.
MIN_LEG_M = 0.01

Velocity = str | tuple[float, float, float]


class Infeasible(PlanningError):
    """A mission that cannot be planned; ``reasons`` says why, one sentence each."""

    def __init__(self, reasons: Sequence[str]) -> None:
        self.reasons = tuple(reasons)
        super().__init__("\n".join(self.reasons))


@dataclass(frozen=True)
class Route:
    """A vehicle's route in the scenario's ENU frame: ``points[0]`` the start, ``points[-1]`` the goal,
    those between the waypoints (``(K, 3)`` metres, K >= 2); ``source`` names where it came from."""

    points: np.ndarray
    source: str = ""

    def __post_init__(self) -> None:
        p = np.asarray(self.points, dtype=float)
        if p.ndim != 2 or p.shape[0] < 2 or p.shape[1] != 3 or not np.all(np.isfinite(p)):
            raise ValueError(f"a route is two or more finite (x, y, z) points, got shape {p.shape}")
        object.__setattr__(self, "points", p)

    @property
    def start(self) -> np.ndarray:
        return self.points[0]

    @property
    def goal(self) -> np.ndarray:
        return self.points[-1]

    @property
    def waypoints(self) -> np.ndarray:
        return self.points[1:-1]

    @property
    def legs(self) -> np.ndarray:
        return np.diff(self.points, axis=0)

    @property
    def length(self) -> float:
        """The polyline's length: no curve through the points in order is shorter."""
        return float(np.linalg.norm(self.legs, axis=1).sum())

    @property
    def climb(self) -> float:
        """Metres climbed in all, leg by leg."""
        return float(np.clip(self.legs[:, 2], 0.0, None).sum())

    @property
    def descent(self) -> float:
        """Metres descended in all, leg by leg."""
        return float(np.clip(-self.legs[:, 2], 0.0, None).sum())


@dataclass(frozen=True)
class MissionRequest:
    """What the operator asks: the routes, the boundary velocities (``"rest"``, ``"cruise"`` or an
    (E, N, U) vector), ``t_f`` (None: the shortest, module docstring) and the limits."""

    routes: tuple[Route, ...]
    t_f: float | None = None
    start_velocity: Velocity = "rest"
    end_velocity: Velocity = "cruise"
    cruise_speed: float | None = None
    min_separation: float = 10.0
    max_speed: float = 12.0
    max_accel: float = 4.0
    max_climb: float = MAX_CLIMB
    max_descent: float = MAX_DESCENT
    margin: float = 0.3

    @property
    def n(self) -> int:
        return len(self.routes)

    @property
    def degree(self) -> int:
        """``BASE_DEGREE`` plus two per waypoint of the vehicle with the most."""
        return BASE_DEGREE + 2 * max(len(r.waypoints) for r in self.routes)


@dataclass(frozen=True)
class Need:
    """A lower bound on a vehicle's ``t_f``, and why (a sentence after "vehicle i ...")."""

    seconds: float
    why: str


@dataclass(frozen=True)
class MissionPlan:
    """A certified mission: the plan at ``t_f``, the refusals' lower bound ``t_lb``, every (t_f, certified)
    the search tried, the passage times of each vehicle's waypoints and how close the curves pass them."""

    t_f: float
    plan: Plan
    t_lb: float
    tries: tuple[tuple[float, bool], ...]
    passages: tuple[tuple[float, ...], ...]
    waypoint_error_m: float
    solve_time_s: float = field(default=0.0, compare=False)


# -- the physics of a lower bound -------------------------------------------------------------------------
def travel_time(length: float, u0: float, u1: float, v_max: float, a_max: float) -> float | None:
    """The least time to cover ``length`` from speed ``u0`` to ``u1`` with speed ``<= v_max`` and its rate
    ``<= a_max``: the trapezoid (or triangle, peak ``sqrt(a L + (u0^2 + u1^2) / 2)``) profile; None when
    the speeds cannot change from ``u0`` to ``u1`` within ``length`` (``|u1^2 - u0^2| > 2 a L``)."""
    if abs(u1 * u1 - u0 * u0) > 2.0 * a_max * length * (1 + 1e-9) + 1e-12 or max(u0, u1) > v_max:
        return None
    peak = math.sqrt(a_max * length + 0.5 * (u0 * u0 + u1 * u1))
    if peak <= v_max:
        return (2.0 * peak - u0 - u1) / a_max
    ramps = (v_max * v_max - u0 * u0 + v_max * v_max - u1 * u1) / (2.0 * a_max)
    return (2.0 * v_max - u0 - u1) / a_max + (length - ramps) / v_max


def _horizontal(leg: np.ndarray) -> np.ndarray | None:
    h = np.array([leg[0], leg[1], 0.0])
    norm = float(np.linalg.norm(h))
    return None if norm < MIN_LEG_M else h / norm


def boundary_velocity(req: MissionRequest, i: int, end: bool, t_f: float) -> np.ndarray | None:
    """Vehicle ``i``'s (0-based) velocity at the start or the goal (module docstring); None for cruise
    along a leg without a horizontal direction."""
    mode = req.end_velocity if end else req.start_velocity
    if not isinstance(mode, str):
        return np.asarray(mode, dtype=float)
    if mode == "rest":
        return np.zeros(3)
    route = req.routes[i]
    direction = _horizontal(route.legs[-1 if end else 0])
    if direction is None:
        return None
    speed = req.cruise_speed if req.cruise_speed is not None else route.length / t_f
    return speed * direction


# -- refusals ---------------------------------------------------------------------------------------------
def _fmt(x: float) -> str:
    return f"{x:.1f}" if abs(x - round(x)) > 1e-9 else f"{x:.0f}"


def static_refusals(req: MissionRequest) -> list[str]:
    """What no ``t_f`` can mend: the ends' separation, waypoints, the boundary velocities' modes."""
    out = []
    d = req.min_separation
    for (i, a), (j, b) in itertools.combinations(enumerate(req.routes, start=1), 2):
        for what, pa, pb in (("start", a.start, b.start), ("end", a.goal, b.goal)):
            gap = float(np.linalg.norm(pa - pb))
            if gap < d:
                out.append(f"vehicles {i} and {j} {what} {gap:.1f} m apart, below the {_fmt(d)} m separation")
    for i, r in enumerate(req.routes, start=1):
        if len(r.waypoints) > MAX_WAYPOINTS:
            out.append(
                f"vehicle {i} has {len(r.waypoints)} waypoints: one Bezier curve per vehicle holds "
                f"{MAX_WAYPOINTS} at most (split the mission)"
            )
        if np.any(np.linalg.norm(r.legs, axis=1) < MIN_LEG_M):
            out.append(f"vehicle {i}'s route lists the same point twice in a row")
    if req.end_velocity == "rest":
        out.append(
            "the end velocity cannot be rest: a vehicle arrives on the plane through p_d(t_f) normal to "
            "p_d'(t_f) (use cruise or a velocity)"
        )
    for name, mode in (("start", req.start_velocity), ("end", req.end_velocity)):
        if mode == "cruise":
            leg = "first" if name == "start" else "last"
            for i, r in enumerate(req.routes, start=1):
                if _horizontal(r.legs[0 if name == "start" else -1]) is None:
                    out.append(
                        f"vehicle {i}'s {leg} leg is vertical: cruise at the {name} needs a horizontal "
                        "direction (give the velocity as E,N,U)"
                    )
        elif not isinstance(mode, str):
            out += _velocity_limits(req, f"the {name} velocity", np.asarray(mode, dtype=float))
    if req.cruise_speed is not None and req.cruise_speed > req.max_speed:
        out.append(
            f"the cruise speed {_fmt(req.cruise_speed)} m/s is above the {_fmt(req.max_speed)} m/s limit"
        )
    return out


def _velocity_limits(req: MissionRequest, what: str, v: np.ndarray) -> list[str]:
    out = []
    speed = float(np.linalg.norm(v))
    if speed > req.max_speed:
        out.append(f"{what} {speed:.1f} m/s is above the {_fmt(req.max_speed)} m/s speed limit")
    if v[2] > req.max_climb:
        out.append(f"{what} climbs at {v[2]:.1f} m/s, above the {_fmt(req.max_climb)} m/s climb limit")
    if -v[2] > req.max_descent:
        out.append(f"{what} descends at {-v[2]:.1f} m/s, above the {_fmt(req.max_descent)} m/s descent limit")
    return out


def needs(req: MissionRequest, i: int, t_f: float) -> tuple[list[Need], list[str]]:
    """Vehicle ``i``'s (0-based) lower bounds on ``t_f`` (module docstring) with the boundary speeds at
    ``t_f``, and the reasons it cannot fly at all at that ``t_f`` (a speed it cannot reach)."""
    r = req.routes[i]
    v0, v1 = boundary_velocity(req, i, False, t_f), boundary_velocity(req, i, True, t_f)
    if v0 is None or v1 is None:
        return [], []  # a static refusal
    u0, u1 = float(np.linalg.norm(v0)), float(np.linalg.norm(v1))
    out, bad = [], []
    for what, u in (("start", u0), ("end", u1)):
        if u > req.max_speed:
            bad.append(
                f"vehicle {i + 1}'s {what} speed {u:.1f} m/s is above the {_fmt(req.max_speed)} m/s limit"
            )
    if bad:
        return out, bad
    t = travel_time(r.length, u0, u1, req.max_speed, req.max_accel)
    if t is None:
        bad.append(
            f"vehicle {i + 1} cannot go from {u0:.1f} to {u1:.1f} m/s within its {r.length:.1f} m route "
            f"at {_fmt(req.max_accel)} m/s^2"
        )
    else:
        out.append(
            Need(
                t,
                f"needs {t:.1f} s at {_fmt(req.max_speed)} m/s ({r.length:.1f} m, {_fmt(req.max_accel)} m/s^2)",  # noqa: E501
            )
        )
    up, dn = r.climb, r.descent
    t_v = up / req.max_climb + dn / req.max_descent
    if t_v > 0:
        parts = []
        if up > 0:
            parts.append(f"climb {_fmt(round(up, 1))} m at {_fmt(req.max_climb)} m/s")
        if dn > 0:
            parts.append(f"descend {_fmt(round(dn, 1))} m at {_fmt(req.max_descent)} m/s")
        out.append(Need(t_v, f"must {' and '.join(parts)} at most ({t_v:.1f} s)"))
    return out, bad


def _speed_follows_t_f(req: MissionRequest) -> bool:
    """Whether a boundary speed is the route's length over t_f (cruise at the default speed)."""
    return req.cruise_speed is None and "cruise" in (req.start_velocity, req.end_velocity)


def _fits(req: MissionRequest, i: int, t_f: float) -> bool:
    ns, bad = needs(req, i, t_f)
    return not bad and all(n.seconds <= t_f for n in ns)


def vehicle_bound(req: MissionRequest, i: int) -> float | None:
    """The smallest ``t_f`` (to 1 ms) at which vehicle ``i`` (0-based) meets :func:`needs`, None when
    none up to 10^5 s does."""
    hi = 1.0
    while not _fits(req, i, hi):
        hi *= 2.0
        if hi > 1e5:
            return None
    lo = 0.0
    while hi - lo > 1e-3:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if _fits(req, i, mid) else (mid, hi)
    return hi


def timed_refusals(req: MissionRequest, t_f: float) -> list[str]:
    """Why ``t_f`` is too short for some vehicle, or a boundary speed it cannot fly.  With the cruise
    speed following ``t_f`` a vehicle that cannot fly at ``t_f`` is told what it needs: its
    :func:`vehicle_bound` and the bound that binds there."""
    out = []
    for i in range(req.n):
        if _fits(req, i, t_f):
            continue
        ns, bad = needs(req, i, t_f)
        if bad and _speed_follows_t_f(req):
            t_i = vehicle_bound(req, i)
            if t_i is not None and t_i > t_f:
                worst = max(needs(req, i, t_i)[0], key=lambda n: n.seconds)
                out.append(f"t_f = {_fmt(t_f)} s is too short: vehicle {i + 1} {worst.why}")
                continue
        out += bad
        out += [f"t_f = {_fmt(t_f)} s is too short: vehicle {i + 1} {n.why}" for n in ns if n.seconds > t_f]
    return out


def refusals(req: MissionRequest, t_f: float) -> list[str]:
    """Every reason the mission cannot be flown with this ``t_f`` (module docstring), none if it may."""
    return static_refusals(req) or timed_refusals(req, t_f)


def lower_bound(req: MissionRequest) -> float:
    """The smallest ``t_f`` :func:`timed_refusals` lets through: the largest :func:`vehicle_bound`;
    raises :class:`Infeasible` when a vehicle has none."""
    bounds = [vehicle_bound(req, i) for i in range(req.n)]
    if any(b is None for b in bounds):
        raise Infeasible(timed_refusals(req, 1e5))
    return max(b for b in bounds if b is not None)


# -- planning ---------------------------------------------------------------------------------------------
def passage_times(route: Route, t_f: float, u0: float, u1: float, m: int) -> tuple[float, ...]:
    """When the route's waypoints are passed: where the along-track profile (the minimum-acceleration
    curve from 0 to ``L`` at speeds ``u0``, ``u1``, degree ``m``, made monotone by its running maximum)
    reaches each waypoint's distance along the polyline."""
    if not len(route.waypoints):
        return ()
    along = np.cumsum(np.linalg.norm(route.legs, axis=1))[:-1]
    s = min_accel_curve(np.array([0.0]), np.array([route.length]), np.array([u0]), np.array([u1]), t_f, m)
    t = np.linspace(0.0, t_f, 4001)
    reach = np.maximum.accumulate(s(t)[:, 0])
    times = np.interp(along, reach, t)
    return tuple(float(x) for x in np.clip(times, 1e-3 * t_f, (1 - 1e-3) * t_f))


def spec_at(req: MissionRequest, t_f: float, **overrides) -> tuple[PlanSpec, tuple[tuple[float, ...], ...]]:
    """The optimiser's problem at ``t_f`` and the waypoints' passage times."""
    m = req.degree
    v0 = np.array([boundary_velocity(req, i, False, t_f) for i in range(req.n)])
    v1 = np.array([boundary_velocity(req, i, True, t_f) for i in range(req.n)])
    times = tuple(
        passage_times(r, t_f, float(np.linalg.norm(v0[i])), float(np.linalg.norm(v1[i])), m)
        for i, r in enumerate(req.routes)
    )
    waypoints = tuple(
        tuple((t, tuple(float(x) for x in w)) for t, w in zip(ts, r.waypoints, strict=True))
        for ts, r in zip(times, req.routes, strict=True)
    )
    spec = PlanSpec(
        np.array([r.start for r in req.routes]),
        np.array([r.goal for r in req.routes]),
        t_f,
        v0,
        v1,
        req.min_separation,
        req.max_speed,
        req.max_accel,
        req.max_climb,
        req.max_descent,
        degree=m,
        margin=req.margin,
        waypoints=waypoints if any(times) else (),
        **overrides,
    )
    return spec, times


def passage_conflicts(req: MissionRequest, times: Sequence[Sequence[float]]) -> list[str]:
    """Pairs of vehicles that pass waypoints too close in space and time: vehicle i is at ``w`` at ``t``,
    vehicle j at ``x`` at ``u``, so at ``t`` they are at most ``|w - x| + v_max |t - u|`` apart; below
    ``d_min`` no plan with these passages separates them."""
    out = []
    d, v = req.min_separation, req.max_speed
    indexed = list(zip(range(1, req.n + 1), req.routes, times, strict=True))
    for (i, a, ta), (j, b, tb) in itertools.combinations(indexed, 2):
        for t, w in zip(ta, a.waypoints, strict=True):
            for u, x in zip(tb, b.waypoints, strict=True):
                gap = float(np.linalg.norm(w - x))
                if gap + v * abs(t - u) < d:
                    out.append(
                        f"vehicles {i} and {j} pass waypoints {gap:.1f} m apart at t = {t:.2f} s and "
                        f"{u:.2f} s, below the {_fmt(d)} m separation"
                    )
    return out


def _attempt(req: MissionRequest, t_f: float) -> tuple[Plan, tuple[tuple[float, ...], ...]]:
    spec, times = spec_at(req, t_f, max_refinements=2, max_elevations=1)
    conflicts = passage_conflicts(req, times)
    if conflicts:
        raise Infeasible(conflicts)
    return plan(spec, require_verified=False), times


def waypoint_error(curves: Sequence, req: MissionRequest, times: Sequence[Sequence[float]]) -> float:
    """The largest distance between a curve at a passage time and its waypoint (m)."""
    err = 0.0
    for c, r, ts in zip(curves, req.routes, times, strict=True):
        for t, w in zip(ts, r.waypoints, strict=True):
            err = max(err, float(np.linalg.norm(c(t) - w)))
    return err


def plan_mission(req: MissionRequest) -> MissionPlan:
    """Plan and certify the mission (module docstring); raises :class:`Infeasible` with the reasons.
    BLAS runs on one thread meanwhile: the problems are small and dense, more threads only contend (and
    make SLSQP's path depend on their timing)."""
    with threadpool_limits(1):
        return _plan_mission(req)


def _plan_mission(req: MissionRequest) -> MissionPlan:
    t0 = time.perf_counter()
    if req.n < 1:
        raise Infeasible(["no vehicles: give one route per vehicle"])
    static = static_refusals(req)
    if static:
        raise Infeasible(static)
    if req.t_f is not None:
        reasons = timed_refusals(req, req.t_f)
        if reasons:
            raise Infeasible(reasons)
        result, times = _attempt(req, req.t_f)
        if not result.verification.ok:
            raise Infeasible(
                [f"no certified plan at t_f = {_fmt(req.t_f)} s: {f}" for f in result.verification.failures]
                + ["(leave --t-f out for the shortest t_f this planner certifies)"]
            )
        return _done(req, req.t_f, result, times, req.t_f, ((req.t_f, True),), t0)
    t_lb = lower_bound(req)
    tries: list[tuple[float, bool]] = []
    t_f = _grid(t_lb)
    for i in sorted(range(req.n), key=lambda i: -max((n.seconds for n in needs(req, i, t_f)[0]), default=0)):
        t_f = shortest_alone(req, i, t_f, t_lb, tries)
    for _ in range(FLEET_TRIES):
        result, times = _attempt(req, t_f)
        tries.append((t_f, result.verification.ok))
        if result.verification.ok:
            return _done(req, t_f, result, times, t_lb, tuple(tries), t0)
        last = t_f
        t_f = _grid(t_f * SEARCH_GROWTH)
    raise Infeasible(
        [f"no certified plan up to t_f = {_fmt(last)} s: {f}" for f in result.verification.failures]
    )


def shortest_alone(
    req: MissionRequest, i: int, t_from: float, t_lb: float, tries: list | None = None
) -> float:
    """The shortest ``t_f >= t_from`` on the search's grid at which vehicle ``i`` (0-based) alone has a
    certified curve: ``t_from`` itself, else up by ``SEARCH_GROWTH`` until one is certified, then
    bisection down to ``SEARCH_RESOLUTION_S``; raises :class:`Infeasible` past ``SEARCH_SPAN t_lb + 10 s``."""
    alone = dataclasses.replace(req, routes=(req.routes[i],))

    def certified(t_f: float) -> bool:
        result, _ = _attempt(alone, t_f)
        if tries is not None:
            tries.append((t_f, result.verification.ok))
        if not result.verification.ok and t_f > SEARCH_SPAN * t_lb + 10.0:
            raise Infeasible(
                [
                    f"vehicle {i + 1}: no certified curve up to t_f = {_fmt(t_f)} s: {f}"
                    for f in result.verification.failures
                ]
            )
        return result.verification.ok

    if certified(t_from):
        return t_from
    lo, hi = t_from, _grid(t_from * SEARCH_GROWTH)
    while not certified(hi):
        lo, hi = hi, _grid(hi * SEARCH_GROWTH)
    while hi - lo > SEARCH_RESOLUTION_S * 1.5:
        mid = _grid(0.5 * (lo + hi))
        if mid >= hi:
            break
        if certified(mid):
            hi = mid
        else:
            lo = mid
    return hi


def _grid(t: float) -> float:
    """``t`` rounded up to the search's resolution."""
    return round(math.ceil(t / SEARCH_RESOLUTION_S - 1e-9) * SEARCH_RESOLUTION_S, 6)


def _done(req, t_f, result: Plan, times, t_lb, tries, t0) -> MissionPlan:
    err = waypoint_error(result.curves, req, times)
    return MissionPlan(t_f, result, t_lb, tries, times, err, time.perf_counter() - t0)


# -- the scenario around it -------------------------------------------------------------------------------
def mission_document(n: int, t_f: float, origin: Sequence[float], name: str) -> dict:
    """The scenario skeleton of a planned mission: the paper's gains and threshold, the directed ring
    dealt into three digraphs in 0.03 s slots (:func:`etc_agent.planning.lattice.generated_document`),
    the mission's name, fleet (the name's letters, digits, '_' and '-') and origin."""
    doc = generated_document(n, t_f, name)
    fleet = "".join(ch for ch in name if ch.isalnum() or ch in "_-") or "mission"
    doc["mission"].update(fleet=fleet, origin=[float(x) for x in origin])
    return doc


def assumption3_problem(schedule: Schedule, coordination: CoordinationSpec) -> str | None:
    """None when the schedule meets Assumption 3 as ``etc-topology`` reports it (its QoS (T, delta) with
    delta > 0), else why not."""
    th = coordination.threshold
    r = topology_report(schedule, coordination.a, coordination.b, th.c1, th.c2)
    a3 = r["assumption3"]
    if a3["holds"]:
        return None
    if not r["union"]["spanning_tree_roots"]:
        return "the topology does not meet Assumption 3: the union of its digraphs has no spanning tree"
    return (
        f"the topology does not meet Assumption 3: no delta > 0 holds for windows of T = {a3['T']:.6g} s "
        f"(weakest window from t = {a3['weakest_window_start']:.6g} s)"
    )
