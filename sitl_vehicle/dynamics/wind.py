"""Wind: steady, discrete 1-cosine gusts and Dryden-type turbulence, as a pure function of time.

    w(t, h) = w_steady + sum_g gust_g(t) + turbulence(t, h)                (NED, m/s)

* Gust (MIL-F-8785C discrete gust):  ``A/2 (1 - cos(2 pi (t - t0) / D))`` for ``t0 <= t <= t0 + D``, zero
  outside, peak ``A`` at ``t0 + D/2``.
* Turbulence: each axis is a first-order Gauss-Markov process with the Dryden correlation time ``L / V``
  (the Dryden spectra's first-order approximation, Taylor's frozen turbulence at reference speed ``V``),
  sampled on a fixed 100 Hz grid from a seeded ``numpy.random.Generator`` and interpolated linearly, so the
  value at a time depends only on the seed and that time, never on how often or in what order it is asked.
  Unit-variance processes ``x`` are scaled by the MIL-F-8785C low-altitude intensities: horizontal
  ``sigma_u = sigma_v = intensity``, vertical ``sigma_w = intensity (0.177 + 0.000823 h_ft)^0.4``, with
  length scales ``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823 h_ft)^1.2`` at the reference altitude
  (``h`` clamped to 3..300 m).

Scenario files give wind in ENU; it is turned to NED here, once, on construction.  The sum is a
compiled kernel (:func:`wind_sample`) on the model's arrays, which the vehicle step calls inside its own
loop; the turbulence table is extended here, before a step needs its samples (:meth:`WindModel.cover`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from network.geo import enu_to_ned
from network.jit import kernel

_GRID_DT = 0.01  # s, turbulence sample spacing
_CHUNK = 4096  # samples generated at a time


def _enu_to_ned3(v: Sequence[float]) -> tuple[float, float, float]:
    n = enu_to_ned(np.asarray(v, dtype=float).reshape(3))
    return float(n[0]), float(n[1]), float(n[2])


@kernel
def _low_altitude_factor(altitude_m: float) -> float:
    """``0.177 + 0.000823 h_ft`` of MIL-F-8785C for an altitude clamped to 3..300 m."""
    h = 300.0 if altitude_m >= 300.0 else (altitude_m if altitude_m > 3.0 else 3.0)  # NaN -> 3 m
    h_ft = h / 0.3048
    return 0.177 + 0.000823 * h_ft


@kernel
def _gust_factor(t_start: float, duration: float, t: float) -> float:
    s = t - t_start
    if s <= 0.0 or s >= duration:
        return 0.0
    return 0.5 * (1.0 - math.cos(2.0 * math.pi * s / duration))


@dataclass(frozen=True)
class Gust:
    """A 1-cosine gust from ``t_start`` (s) lasting ``duration`` (s), peaking at ``amplitude_ned`` (m/s)."""

    t_start: float
    duration: float
    amplitude_ned: tuple[float, float, float]

    def __post_init__(self) -> None:
        if not (math.isfinite(self.t_start) and math.isfinite(self.duration) and self.duration > 0.0):
            raise ValueError(
                f"gust needs a finite t_start and duration > 0, got {self.t_start}, {self.duration}"
            )
        if len(self.amplitude_ned) != 3 or not all(math.isfinite(a) for a in self.amplitude_ned):
            raise ValueError(f"gust amplitude must be three finite numbers, got {self.amplitude_ned!r}")

    def factor(self, t: float) -> float:
        """``(1 - cos(2 pi s / D)) / 2`` for ``s = t - t_start`` in [0, D], else 0."""
        return _gust_factor(self.t_start, self.duration, t)


class DrydenTurbulence:
    """Seeded three-axis turbulence (NED), deterministic in ``(seed, t)``."""

    def __init__(
        self,
        intensity: float,
        seed: int,
        reference_altitude: float = 10.0,
        reference_speed: float = 7.0,
    ) -> None:
        if not (math.isfinite(intensity) and intensity >= 0.0):
            raise ValueError(f"turbulence intensity must be finite and >= 0, got {intensity!r}")
        if not (math.isfinite(reference_speed) and reference_speed > 0.0):
            raise ValueError(f"reference_speed must be > 0, got {reference_speed!r}")
        self.intensity = float(intensity)
        self.seed = int(seed)
        factor = _low_altitude_factor(reference_altitude)
        h = min(300.0, max(3.0, reference_altitude))
        self.length_scales = (h / factor**1.2, h / factor**1.2, h)  # m: L_u, L_v, L_w
        self._a = np.array([math.exp(-reference_speed * _GRID_DT / L) for L in self.length_scales])
        self._rng = np.random.default_rng(self.seed)
        self._samples = self._rng.standard_normal((1, 3))  # stationary start: x_0 ~ N(0, 1)
        self._zi = [np.array([self._a[i] * self._samples[0, i]]) for i in range(3)]
        #: The unit-variance processes on the grid, one row per ``_GRID_DT`` from t = 0.
        self.table = self._samples.astype(float)

    def cover(self, t: float) -> None:
        """Extend :attr:`table` so that it holds the samples time ``t`` interpolates between."""
        n_needed = int(t / _GRID_DT) + 2 if t > 0.0 else 2
        chunks = [self.table]
        n = self.table.shape[0]
        while n < n_needed:
            # imported here, not with the module: scipy.signal costs a vehicle process about 1 s to load
            from scipy.signal import lfilter

            noise = self._rng.standard_normal((_CHUNK, 3))
            cols = []
            for i in range(3):
                a = self._a[i]
                # x_k = a x_{k-1} + sqrt(1 - a^2) n_k; lfilter's state carries a * x_last across chunks.
                y, self._zi[i] = lfilter([math.sqrt(1.0 - a * a)], [1.0, -a], noise[:, i], zi=self._zi[i])
                cols.append(y)
            chunks.append(np.stack(cols, axis=1))
            n += _CHUNK
        if len(chunks) > 1:
            self.table = np.ascontiguousarray(np.concatenate(chunks))

    def unit(self, t: float) -> tuple[float, float, float]:
        """The unit-variance processes at time ``t`` (s, >= 0; negative times read the first sample)."""
        self.cover(t)
        return _unit(self.table, t)

    def sample(self, t: float, altitude: float) -> tuple[float, float, float]:
        """Turbulence velocity (m/s NED) at time ``t`` and altitude ``altitude`` (m above ground)."""
        self.cover(t)
        return _turbulence(self.table, self.intensity, t, altitude)


@kernel
def _unit(table: np.ndarray, t: float) -> tuple[float, float, float]:
    """The table's processes at time ``t``, linearly interpolated (``t <= 0``: the first row)."""
    if t <= 0.0:
        return table[0, 0], table[0, 1], table[0, 2]
    k = t / _GRID_DT
    i = int(k)
    f = k - i
    return (
        table[i, 0] + f * (table[i + 1, 0] - table[i, 0]),
        table[i, 1] + f * (table[i + 1, 1] - table[i, 1]),
        table[i, 2] + f * (table[i + 1, 2] - table[i, 2]),
    )


@kernel
def _turbulence(table: np.ndarray, intensity: float, t: float, altitude: float) -> tuple[float, float, float]:
    """The unit processes scaled by the MIL-F-8785C intensities at ``altitude``."""
    s_h = intensity
    s_w = s_h * _low_altitude_factor(altitude) ** 0.4
    u, v, w = _unit(table, t)
    return s_h * u, s_h * v, s_w * w


@kernel
def wind_sample(
    steady: np.ndarray, gusts: np.ndarray, table: np.ndarray, intensity: float, t: float, altitude: float
) -> tuple[float, float, float]:
    """The wind (m/s NED) of the module docstring: ``steady`` (3), ``gusts`` rows ``(t_start, duration,
    amplitude n, e, d)``, turbulence from ``table`` at ``intensity`` (none when 0; the table must cover
    ``t``, :meth:`WindModel.cover`)."""
    wn, we, wd = steady[0], steady[1], steady[2]
    for g in range(gusts.shape[0]):
        f = _gust_factor(gusts[g, 0], gusts[g, 1], t)
        if f != 0.0:
            wn += f * gusts[g, 2]
            we += f * gusts[g, 3]
            wd += f * gusts[g, 4]
    if intensity > 0.0:
        tn, te, td = _turbulence(table, intensity, t, altitude)
        wn += tn
        we += te
        wd += td
    return wn, we, wd


_NO_TURBULENCE = np.zeros((2, 3))


class WindModel:
    """Steady wind + gusts + turbulence in NED; ``velocity_ned(t, altitude)`` is a pure function."""

    def __init__(
        self,
        steady_ned: Sequence[float] = (0.0, 0.0, 0.0),
        gusts: Iterable[Gust] = (),
        turbulence_intensity: float = 0.0,
        turbulence_seed: int = 1,
    ) -> None:
        steady = tuple(float(x) for x in steady_ned)
        if len(steady) != 3 or not all(math.isfinite(x) for x in steady):
            raise ValueError(f"steady wind must be three finite numbers, got {steady_ned!r}")
        self.steady_ned: tuple[float, float, float] = steady  # type: ignore[assignment]
        self.gusts: tuple[Gust, ...] = tuple(gusts)
        self.turbulence = (
            DrydenTurbulence(turbulence_intensity, turbulence_seed) if turbulence_intensity > 0.0 else None
        )
        if not (math.isfinite(turbulence_intensity) and turbulence_intensity >= 0.0):
            raise ValueError(f"turbulence intensity must be finite and >= 0, got {turbulence_intensity!r}")
        #: The arrays of :func:`wind_sample`: steady (3), gusts (G, 5); the turbulence's intensity (0: none).
        self.steady = np.array(steady, dtype=float)
        self.gust_table = np.array(
            [(g.t_start, g.duration, *g.amplitude_ned) for g in self.gusts], dtype=float
        ).reshape(len(self.gusts), 5)
        self.intensity = 0.0 if self.turbulence is None else self.turbulence.intensity

    @classmethod
    def from_spec(cls, spec: Any, vehicle_id: int | None = None) -> WindModel:
        """Build from a scenario ``WindSpec`` (ENU values; duck-typed).

        Gusts whose ``vehicle`` is set apply only to that vehicle: with ``vehicle_id`` given, the others
        are dropped; without it (e.g. a spec already filtered by ``scenario.wind_for(id)``) all are kept.
        """
        gusts = [
            Gust(float(g.t_start), float(g.duration), _enu_to_ned3(g.amplitude_enu))
            for g in spec.gusts
            if vehicle_id is None or getattr(g, "vehicle", None) in (None, vehicle_id)
        ]
        return cls(
            steady_ned=_enu_to_ned3(spec.steady_enu),
            gusts=gusts,
            turbulence_intensity=float(spec.turbulence_intensity),
            turbulence_seed=int(spec.turbulence_seed),
        )

    @property
    def calm(self) -> bool:
        """True when the wind is zero everywhere and always."""
        return self.steady_ned == (0.0, 0.0, 0.0) and not self.gusts and self.turbulence is None

    @property
    def table(self) -> np.ndarray:
        """The turbulence's table (one zero row when there is none)."""
        return _NO_TURBULENCE if self.turbulence is None else self.turbulence.table

    def cover(self, t: float) -> None:
        """Make :attr:`table` hold what :func:`wind_sample` needs up to time ``t``."""
        if self.turbulence is not None:
            self.turbulence.cover(t)

    def sample(self, t: float, altitude: float) -> tuple[float, float, float]:
        """Wind velocity (m/s NED) as plain floats (:func:`wind_sample`)."""
        self.cover(t)
        return wind_sample(self.steady, self.gust_table, self.table, self.intensity, t, altitude)

    def velocity_ned(self, t: float, altitude: float) -> np.ndarray:
        """Wind velocity (m/s NED) at mission time ``t`` (s) and ``altitude`` (m above ground)."""
        return np.array(self.sample(t, altitude))
