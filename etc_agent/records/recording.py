"""The run's recording as rows of drawable items on the mission clock, built from the records the run
folder's logs hold (agent logs, the gate's decisions), whole or as they are written.

One builder serves every mode: the recording written after a run (``recording.rrd``), the live view fed
while the logs grow, and the replay of a finished run.  It is pure: records go in
(:meth:`RecordingBuilder.add_agent`, :meth:`RecordingBuilder.add_gate`, :meth:`RecordingBuilder.set_clock`),
rows come out (:meth:`RecordingBuilder.rows`); what draws them is the shell's (``etc_agent.fleet.recording``).

The rules:

* Frame: ENU, metres, the scenario's common origin (the agent logs' ``pos``).  Time: mission seconds.
* Frames every ``FRAME_S`` of mission time from 0: each vehicle's position (its latest tick at or before
  the frame), its setpoint ``p_d,i(min(gamma_i + tau gamma_i', t_f))`` (``tau``: the tick's ``lead``), its
  trail (its positions over the last ``TRAIL_S``), and the time plots gamma_i - mean_j gamma_j, gamma_i'
  and |e_PF,i|; gamma_i at the frame is the tick's carried on at its gamma' (``gamma + gamma' (t -
  t_tick)``), so vehicles whose ticks fall at other instants, or come thinned (a followed fleet's logs,
  :mod:`network.log_stream`), are compared at one time.
* The digraph's active edges ``(i, j)``, arrows ``j -> i`` between the vehicles, at each frame and at
  each switch of the schedule since the previous frame (every slot, however short).
* A frame is drawn once the log of every vehicle the caller waits for has reached it (the shell stops
  waiting for a log that no longer grows: a crashed agent); :meth:`rows` with ``final=True`` (the logs
  are complete) draws every frame up to the last tick.  A vehicle whose latest tick is more than
  ``STALE_S`` older than a frame is left out of it.
* Each event (a ``sample`` record) is drawn at its ``t_k``, at the vehicle's position then: a marker
  among the vehicle's events so far, a point of the events plot, a line of the text log.
* Each delivered packet (the gate's ``delivered`` decisions, at their delivery time ``t``): an arrow from
  sender to receiver shown for ``DELIVERY_SHOW_S``, and the running count of deliveries.
* Before the start (process mode, ``pre`` records, wall time): the vehicles' positions at mission time
  ``(wall - epoch) * speedup`` once the clock is known (:meth:`set_clock`).
* An event, a delivery or a ``pre`` record waits until what it needs is known (the positions at its time,
  the clock), then is drawn; a record that arrives after its frames were drawn is drawn at its own time.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from collections.abc import Collection, Iterable
from dataclasses import dataclass, field

import numpy as np

from etc_agent.coordination.agent_core import desired_path
from etc_agent.records.agent_log import AgentRecord, PreRecord, SampleRecord, TickRecord
from network.gate.rules import GateEvent
from network.scenario import Scenario

FRAME_S = 0.1  # mission s between frames
TRAIL_S = 5.0  # mission s of trail behind each vehicle
STALE_S = 2.0  # mission s after its latest tick that a vehicle is still drawn
DELIVERY_SHOW_S = 0.5  # mission s a delivered packet's arrow is shown
PATH_SAMPLES = 200  # points of each planned path
VEHICLE_RADIUS_M = 2.0
#: One colour per vehicle, by id (cycled): RGB 0..255.
PALETTE = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
)

Vec = tuple[float, float, float]
Color = tuple[int, int, int]


def color_of(vid: int) -> Color:
    return PALETTE[(vid - 1) % len(PALETTE)]


# -- the drawable items -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Points:
    positions: list[Vec]
    colors: list[Color]
    radii: list[float]
    labels: list[str] | None = None


@dataclass(frozen=True)
class Strips:
    strips: list[list[Vec]]
    colors: list[Color]
    radius: float


@dataclass(frozen=True)
class Arrows:
    origins: list[Vec]
    vectors: list[Vec]
    colors: list[Color]
    labels: list[str] | None = None


@dataclass(frozen=True)
class Scalar:
    value: float


@dataclass(frozen=True)
class Series:
    """How a time plot's entity is drawn (static): its name, colour, and lines or points."""

    name: str
    color: Color
    points: bool = False


@dataclass(frozen=True)
class Text:
    text: str


@dataclass(frozen=True)
class Clear:
    """Nothing at this entity from this time on (a delivery's arrow whose time is up)."""


Item = Points | Strips | Arrows | Scalar | Series | Text | Clear


@dataclass(frozen=True)
class Row:
    entity: str
    t: float | None  # mission s; None: static (holds at every time)
    item: Item


# -- the entities (docs/reference/recording.md lists them with units) --------------------------------------

PLOTS = {
    "gamma_minus_mean": "gamma_i - mean gamma (s)",
    "gamma_dot": "gamma_i' (-)",
    "path_error": "|e_PF,i| (m)",
    "events": "events (vehicle id)",
    "deliveries": "deliveries (packets)",
}


def vehicle_entity(kind: str, vid: int) -> str:
    return f"world/{kind}/{vid}"


def plot_entity(plot: str, vid: int | None = None) -> str:
    return f"plots/{plot}" if vid is None else f"plots/{plot}/{vid}"


# -- the builder --------------------------------------------------------------------------------------------


@dataclass
class _Track:
    """One vehicle's ticks (t >= 0) as columns, in time order."""

    t: list[float] = field(default_factory=list)
    gamma: list[float] = field(default_factory=list)
    gamma_dot: list[float] = field(default_factory=list)
    pos: list[Vec] = field(default_factory=list)
    e_pf: list[float] = field(default_factory=list)
    lead: list[float] = field(default_factory=list)
    trail: deque = field(default_factory=deque)  # (frame t, position)
    events: list[Vec] = field(default_factory=list)

    @property
    def last(self) -> float:
        return self.t[-1] if self.t else -math.inf

    def gamma_at(self, k: int, t: float) -> float:
        """gamma at ``t`` from tick ``k`` at or before it, carried on at that tick's gamma'."""
        return self.gamma[k] + self.gamma_dot[k] * max(0.0, t - self.t[k])

    def at(self, t: float) -> int | None:
        """Index of the latest tick at or before ``t`` (the first tick for an earlier ``t``)."""
        if not self.t:
            return None
        return max(0, bisect.bisect_right(self.t, t) - 1)


class RecordingBuilder:
    """Turns a run's records into :class:`Row` s (module docstring)."""

    def __init__(self, sc: Scenario) -> None:
        self.sc = sc
        self.paths = {vid: desired_path(sc, vid) for vid in sc.ids}
        self.tracks = {vid: _Track() for vid in sc.ids}
        self._next_frame = 0
        self._samples: list[tuple[int, SampleRecord]] = []
        self._deliveries: list[GateEvent] = []
        self._pre: list[tuple[int, PreRecord]] = []
        self._delivered = 0
        self._clock: tuple[float, float] | None = None
        self._out: list[Row] = self._static_rows()

    # -- input ------------------------------------------------------------------------------------------
    def add_agent(self, vid: int, records: Iterable[AgentRecord]) -> None:
        """Records of vehicle ``vid``'s log in file order (ticks before t = 0 and other kinds are ignored)."""
        tr = self.tracks.get(vid)
        if tr is None:
            return
        for r in records:
            if isinstance(r, TickRecord):
                if r.t < 0.0 or r.t < tr.last:
                    continue  # the run-up, or a rejoined life's overlap: time only moves on
                tr.t.append(r.t)
                tr.gamma.append(r.gamma)
                tr.gamma_dot.append(r.gamma_dot)
                tr.pos.append(tuple(map(float, r.pos)))
                tr.e_pf.append(float(np.linalg.norm(r.e_pf)))
                tr.lead.append(r.lead or 0.0)
            elif isinstance(r, SampleRecord):
                self._samples.append((vid, r))
            elif isinstance(r, PreRecord):
                self._pre.append((vid, r))

    def add_gate(self, events: Iterable[GateEvent]) -> None:
        """The gate's decisions; only deliveries are drawn."""
        self._deliveries.extend(e for e in events if e.outcome == "delivered" and e.dest in self.tracks)

    def set_clock(self, epoch: float, speedup: float) -> None:
        """The announced epoch (wall s of mission t = 0) and the mission s per wall s."""
        self._clock = (epoch, speedup)

    # -- output -----------------------------------------------------------------------------------------
    def frontier(self, final: bool = False, waiting_for: Collection[int] | None = None) -> float:
        """The mission time up to which every frame can be drawn: the oldest latest tick of the vehicles
        waited for (default: all; a log without a tick yet holds every frame back), or with ``final``
        the newest (module docstring)."""
        lasts = [tr.last for tr in self.tracks.values() if tr.t]
        if not lasts:
            return -math.inf
        if final:
            return max(lasts)
        ids = self.tracks.keys() if waiting_for is None else waiting_for
        return min((self.tracks[v].last for v in ids if v in self.tracks), default=max(lasts))

    def rows(self, final: bool = False, waiting_for: Collection[int] | None = None) -> list[Row]:
        """The rows that can be drawn now and were not returned before (:meth:`frontier`)."""
        f = self.frontier(final, waiting_for)
        while self._next_frame * FRAME_S <= f + 1e-9:
            self._frame(round(self._next_frame * FRAME_S, 6))
            self._next_frame += 1
        self._take_samples(final)
        self._take_deliveries(math.inf if final else f)
        self._take_pre()
        out, self._out = self._out, []
        return out

    # -- rows -------------------------------------------------------------------------------------------
    def _static_rows(self) -> list[Row]:
        sc = self.sc
        out = []
        ts = np.linspace(0.0, sc.t_f, PATH_SAMPLES)
        for vid in sc.ids:
            c = color_of(vid)
            pts = [tuple(map(float, p)) for p in self.paths[vid](ts)]
            out.append(Row(vehicle_entity("paths", vid), None, Strips([pts], [c], 0.15)))
            for plot in ("gamma_minus_mean", "gamma_dot", "path_error"):
                out.append(Row(plot_entity(plot, vid), None, Series(f"UAV {vid}", c)))
            out.append(Row(plot_entity("events", vid), None, Series(f"UAV {vid}", c, points=True)))
        out.append(Row(plot_entity("deliveries"), None, Series("deliveries", (230, 230, 230))))
        return out

    def _position(self, vid: int, t: float) -> Vec | None:
        tr = self.tracks[vid]
        k = tr.at(t)
        return None if k is None else tr.pos[k]

    def _frame(self, t: float) -> None:
        sc, out = self.sc, self._out
        here: dict[int, int] = {}
        for vid, tr in self.tracks.items():
            k = tr.at(t)
            if k is None or tr.t[k] < t - STALE_S:
                continue
            here[vid] = k
        if not here:
            return
        gammas = {v: self.tracks[v].gamma_at(k, t) for v, k in here.items()}
        mean = sum(gammas.values()) / len(gammas)
        for vid, k in here.items():
            tr, c = self.tracks[vid], color_of(vid)
            p = tr.pos[k]
            out.append(
                Row(vehicle_entity("vehicles", vid), t, Points([p], [c], [VEHICLE_RADIUS_M], [f"UAV {vid}"]))
            )
            g_sp = min(gammas[vid] + tr.lead[k] * tr.gamma_dot[k], sc.t_f)
            sp = tuple(map(float, self.paths[vid](g_sp)))
            out.append(Row(vehicle_entity("setpoints", vid), t, Points([sp], [c], [0.4])))
            tr.trail.append((t, p))
            while tr.trail and tr.trail[0][0] < t - TRAIL_S:
                tr.trail.popleft()
            out.append(Row(vehicle_entity("trails", vid), t, Strips([[q for _, q in tr.trail]], [c], 0.1)))
            out.append(Row(plot_entity("gamma_minus_mean", vid), t, Scalar(gammas[vid] - mean)))
            out.append(Row(plot_entity("gamma_dot", vid), t, Scalar(tr.gamma_dot[k])))
            out.append(Row(plot_entity("path_error", vid), t, Scalar(tr.e_pf[k])))
        for ts in [*sc.schedule.switches_between(t - FRAME_S, t), t] if t > 0.0 else [t]:
            out.append(Row("world/edges", ts, self._edges(ts, here)))

    def _edges(self, t: float, here: dict[int, int]) -> Arrows:
        """The active edges ``(i, j)`` at ``t`` as arrows j -> i between the vehicles drawn."""
        origins, vectors, colors, labels = [], [], [], []
        for i, j in sorted(self.sc.schedule.digraph_at(t).edges):
            if i in here and j in here:
                o, v = _between(self._position(j, t), self._position(i, t))
                origins.append(o)
                vectors.append(v)
                colors.append(color_of(j))
                labels.append(f"{j}->{i}")
        return Arrows(origins, vectors, colors, labels)

    def _take_samples(self, final: bool) -> None:
        keep = []
        for vid, s in self._samples:
            tr = self.tracks[vid]
            if tr.last < s.t_k and not final:
                keep.append((vid, s))
                continue
            if tr.t:  # the marker where the vehicle was (a log without ticks has none)
                tr.events.append(tr.pos[tr.at(s.t_k)])
                n, c = len(tr.events), color_of(vid)
                self._out.append(
                    Row(vehicle_entity("events", vid), s.t_k, Points(list(tr.events), [c] * n, [0.5] * n))
                )
            self._out.append(Row(plot_entity("events", vid), s.t_k, Scalar(float(vid))))
            self._out.append(
                Row(
                    "log/events",
                    s.t_k,
                    Text(
                        f"UAV {vid} event {s.seq}: t_k = {s.t_k:.3f} s, gamma = {s.gamma:.3f} s, "
                        f"gamma' = {s.gamma_dot:.4f}"
                    ),
                )
            )
        self._samples = keep

    def _take_deliveries(self, frontier: float) -> None:
        ready = sorted((e for e in self._deliveries if e.t <= frontier), key=lambda e: e.t)
        self._deliveries = [e for e in self._deliveries if e.t > frontier]
        for e in ready:
            self._delivered += 1
            self._out.append(Row(plot_entity("deliveries"), e.t, Scalar(float(self._delivered))))
            a, b = self._position(e.sender, e.t), self._position(e.dest, e.t)
            if a is None or b is None:
                continue
            o, v = _between(a, b)
            entity = f"world/deliveries/{e.sender}_{e.dest}"
            label = f"{e.sender}->{e.dest} seq {e.seq}"
            self._out.append(Row(entity, e.t, Arrows([o], [v], [(255, 255, 255)], [label])))
            self._out.append(Row(entity, e.t + DELIVERY_SHOW_S, Clear()))

    def _take_pre(self) -> None:
        if self._clock is None:
            return
        epoch, speedup = self._clock
        for vid, r in self._pre:
            t = (r.wall - epoch) * speedup
            if t < 0.0:
                c = color_of(vid)
                pts = Points([tuple(map(float, r.pos))], [c], [VEHICLE_RADIUS_M], [f"UAV {vid}"])
                self._out.append(Row(vehicle_entity("vehicles", vid), t, pts))
        self._pre = []


def _between(a: Vec, b: Vec) -> tuple[Vec, Vec]:
    """An arrow from the sphere around ``a`` to the sphere around ``b`` (origin, vector)."""
    pa, pb = np.asarray(a, float), np.asarray(b, float)
    d = pb - pa
    n = float(np.linalg.norm(d))
    if n <= 2 * VEHICLE_RADIUS_M:
        return tuple(map(float, pa)), tuple(map(float, d))
    u = d / n
    return tuple(map(float, pa + u * VEHICLE_RADIUS_M)), tuple(map(float, d - 2 * VEHICLE_RADIUS_M * u))
