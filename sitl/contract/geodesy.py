"""Home position and the local NED frame around it (flat earth: metres within a few km are exact to mm).

MAVLink carries global positions as latitude/longitude in degrees x 1e7 and altitudes AMSL in mm; the
simulation flies in the local NED frame whose origin is home (:mod:`sitl.model.frames`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

EARTH_RADIUS_M = 6_378_137.0  # WGS-84 equatorial radius


@dataclass(frozen=True)
class Home:
    """Geodetic home: the origin of the local frame."""

    latitude_deg: float = 47.397742
    longitude_deg: float = 8.545594
    altitude_amsl_m: float = 488.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.latitude_deg) and -90.0 < self.latitude_deg < 90.0):
            raise ValueError(f"home latitude must be in (-90, 90) deg, got {self.latitude_deg!r}")
        if not (math.isfinite(self.longitude_deg) and -180.0 <= self.longitude_deg <= 180.0):
            raise ValueError(f"home longitude must be in [-180, 180] deg, got {self.longitude_deg!r}")
        if not math.isfinite(self.altitude_amsl_m):
            raise ValueError(f"home altitude must be finite, got {self.altitude_amsl_m!r}")

    @classmethod
    def parse(cls, text: str) -> Home:
        """``"LAT,LON,ALT"`` (degrees, degrees, metres AMSL), as on the command line."""
        parts = text.split(",")
        if len(parts) != 3:
            raise ValueError(f"home must be LAT,LON,ALT, got {text!r}")
        try:
            return cls(*(float(p) for p in parts))
        except ValueError as exc:
            raise ValueError(f"home must be LAT,LON,ALT in numbers: {exc}") from None

    def to_ned(self, latitude_deg: float, longitude_deg: float, altitude_amsl_m: float) -> tuple[float, float, float]:
        """Local NED position [m] of a geodetic point."""
        north = math.radians(latitude_deg - self.latitude_deg) * EARTH_RADIUS_M
        east = math.radians(longitude_deg - self.longitude_deg) * EARTH_RADIUS_M * math.cos(
            math.radians(self.latitude_deg))
        return north, east, self.altitude_amsl_m - altitude_amsl_m

    def to_global(self, north_m: float, east_m: float, down_m: float) -> tuple[float, float, float]:
        """Latitude [deg], longitude [deg] and altitude AMSL [m] of a local NED position."""
        latitude = self.latitude_deg + math.degrees(north_m / EARTH_RADIUS_M)
        longitude = self.longitude_deg + math.degrees(
            east_m / (EARTH_RADIUS_M * math.cos(math.radians(self.latitude_deg))))
        return latitude, longitude, self.altitude_amsl_m - down_m
