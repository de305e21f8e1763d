"""Local NED (north, east, down, metres) around a geodetic origin, flat-earth.

Accurate to centimetres over the few hundred metres a mission spans.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

EARTH_RADIUS_M = 6_378_137.0


@dataclass(frozen=True)
class GeoOrigin:
    lat_deg: float
    lon_deg: float
    alt_m: float

    @classmethod
    def midpoint(cls, places: list[tuple[float, float, float]]) -> GeoOrigin:
        """The mean of (lat deg, lon deg, alt m) places: the pair's home is between its drones'."""
        lat, lon, alt = (sum(p[i] for p in places) / len(places) for i in range(3))
        return cls(lat, lon, alt)

    def to_ned(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        n = math.radians(lat_deg - self.lat_deg) * EARTH_RADIUS_M
        e = (
            math.radians(lon_deg - self.lon_deg)
            * EARTH_RADIUS_M
            * math.cos(math.radians(self.lat_deg))
        )
        return n, e, self.alt_m - alt_m

    def to_geodetic(self, n_m: float, e_m: float, d_m: float) -> tuple[float, float, float]:
        lat = self.lat_deg + math.degrees(n_m / EARTH_RADIUS_M)
        lon = self.lon_deg + math.degrees(
            e_m / (EARTH_RADIUS_M * math.cos(math.radians(self.lat_deg)))
        )
        return lat, lon, self.alt_m - d_m


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def off_segment_m(
    point_ne_m: tuple[float, float], start_ne_m: tuple[float, float], end_ne_m: tuple[float, float]
) -> float:
    """How far ``point_ne_m`` lies from the straight segment ``start_ne_m`` to ``end_ne_m``."""
    (pn, pe), (sn, se), (en, ee) = point_ne_m, start_ne_m, end_ne_m
    dn, de = en - sn, ee - se
    length2 = dn * dn + de * de
    along = 0.0 if length2 == 0.0 else ((pn - sn) * dn + (pe - se) * de) / length2
    along = min(max(along, 0.0), 1.0)
    return math.hypot(pn - (sn + along * dn), pe - (se + along * de))
