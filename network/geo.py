"""Frames, in one place: the common ENU frame of a scenario, geodetic coordinates, and MAVLink NED.

* ENU: x east, y north, z up (metres) from the scenario's geodetic ``origin`` (lat, lon in degrees,
  alt in metres AMSL).
* NED: x north, y east, z down; MAVLink's local frame, relative to each vehicle's own origin.
* Geodetic <-> ENU uses the azimuthal equidistant projection PX4 uses for its local frame
  (``map_projection``), exact enough for missions of a few kilometres.
"""

from __future__ import annotations

import math

import numpy as np

EARTH_RADIUS_M = 6371000.0
Origin = tuple[float, float, float]


def enu_to_ned(v: np.ndarray) -> np.ndarray:
    """Swap a vector (or an (..., 3) array) from ENU to NED: (e, n, u) -> (n, e, -u)."""
    v = np.asarray(v, dtype=float)
    if v.ndim == 1:  # the common case, a single vector: no stacking
        return np.array((v[1], v[0], -v[2]))
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def ned_to_enu(v: np.ndarray) -> np.ndarray:
    """Swap from NED to ENU: (n, e, d) -> (e, n, -d).  The same permutation as its inverse."""
    return enu_to_ned(v)


def geodetic_to_enu(lat: float, lon: float, alt: float, origin: Origin) -> np.ndarray:
    """ENU metres of (lat, lon, alt) relative to ``origin``."""
    lat0, lon0, alt0 = (math.radians(origin[0]), math.radians(origin[1]), origin[2])
    lat_r, lon_r = math.radians(lat), math.radians(lon)
    sin_lat, cos_lat = math.sin(lat_r), math.cos(lat_r)
    cos_d_lon = math.cos(lon_r - lon0)
    arg = math.sin(lat0) * sin_lat + math.cos(lat0) * cos_lat * cos_d_lon
    arg = min(1.0, max(-1.0, arg))
    c = math.acos(arg)
    k = c / math.sin(c) if abs(c) > 1e-12 else 1.0
    north = k * (math.cos(lat0) * sin_lat - math.sin(lat0) * cos_lat * cos_d_lon) * EARTH_RADIUS_M
    east = k * cos_lat * math.sin(lon_r - lon0) * EARTH_RADIUS_M
    return np.array([east, north, alt - alt0])


def enu_to_geodetic(enu: np.ndarray, origin: Origin) -> tuple[float, float, float]:
    """(lat, lon, alt) of the ENU point ``enu`` relative to ``origin`` (inverse of geodetic_to_enu)."""
    east, north, up = (float(x) for x in enu)
    lat0, lon0 = math.radians(origin[0]), math.radians(origin[1])
    x, y = north / EARTH_RADIUS_M, east / EARTH_RADIUS_M
    c = math.hypot(x, y)
    if c < 1e-15:
        return origin[0], origin[1], origin[2] + up
    sin_c, cos_c = math.sin(c), math.cos(c)
    lat = math.asin(cos_c * math.sin(lat0) + x * sin_c * math.cos(lat0) / c)
    lon = lon0 + math.atan2(y * sin_c, c * math.cos(lat0) * cos_c - x * math.sin(lat0) * sin_c)
    return math.degrees(lat), math.degrees(lon), origin[2] + up


class LocalFrame:
    """A vehicle's local NED frame placed in the scenario's common ENU frame.

    ``origin_enu`` is where the vehicle's local origin (its EKF origin / home, as reported by
    GPS_GLOBAL_ORIGIN or HOME_POSITION) lies in the common frame; positions convert with that offset,
    velocities and accelerations only swap axes.
    """

    def __init__(self, origin_enu: np.ndarray) -> None:
        self.origin_enu = np.asarray(origin_enu, dtype=float)

    @staticmethod
    def from_geodetic(lat: float, lon: float, alt: float, scenario_origin: Origin) -> LocalFrame:
        return LocalFrame(geodetic_to_enu(lat, lon, alt, scenario_origin))

    def position_to_enu(self, ned: np.ndarray) -> np.ndarray:
        return self.origin_enu + ned_to_enu(ned)

    def position_to_ned(self, enu: np.ndarray) -> np.ndarray:
        return enu_to_ned(np.asarray(enu, dtype=float) - self.origin_enu)

    @staticmethod
    def vector_to_enu(ned: np.ndarray) -> np.ndarray:
        return ned_to_enu(ned)

    @staticmethod
    def vector_to_ned(enu: np.ndarray) -> np.ndarray:
        return enu_to_ned(enu)
