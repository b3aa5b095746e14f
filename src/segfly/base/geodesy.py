"""WGS84 geodetic coordinates <-> a local East-North-Up tangent frame (metric, z up: segfly's world).

The frame is fixed by its origin (latitude, longitude, ellipsoidal height), which ``survey.yaml``
keeps, so every point maps back to WGS84 exactly (no projection zone, no scale factor).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

A = 6378137.0  # WGS84 semi-major axis (m)
F = 1 / 298.257223563  # flattening
E2 = F * (2 - F)  # first eccentricity squared


def geodetic_to_ecef(lat_deg, lon_deg, h_m) -> np.ndarray:
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    n = A / np.sqrt(1 - E2 * np.sin(lat) ** 2)
    return np.stack(
        [
            (n + h_m) * np.cos(lat) * np.cos(lon),
            (n + h_m) * np.cos(lat) * np.sin(lon),
            (n * (1 - E2) + h_m) * np.sin(lat),
        ],
        axis=-1,
    )


def ecef_to_geodetic(xyz: np.ndarray, iterations: int = 6):
    """(lat_deg, lon_deg, h_m) of ECEF points (fixed-point iteration; sub-millimetre after a few steps)."""
    x, y, z = np.moveaxis(np.asarray(xyz, np.float64), -1, 0)
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    lat = np.arctan2(z, p * (1 - E2))
    for _ in range(iterations):
        n = A / np.sqrt(1 - E2 * np.sin(lat) ** 2)
        h = p / np.cos(lat) - n
        lat = np.arctan2(z, p * (1 - E2 * n / (n + h)))
    n = A / np.sqrt(1 - E2 * np.sin(lat) ** 2)
    return np.degrees(lat), np.degrees(lon), p / np.cos(lat) - n


@dataclass(frozen=True)
class EnuFrame:
    latitude: float
    longitude: float
    height_m: float

    @property
    def _rotation(self) -> np.ndarray:
        """Rows: east, north, up in ECEF."""
        lat, lon = np.radians(self.latitude), np.radians(self.longitude)
        return np.array(
            [
                [-np.sin(lon), np.cos(lon), 0.0],
                [-np.sin(lat) * np.cos(lon), -np.sin(lat) * np.sin(lon), np.cos(lat)],
                [np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)],
            ]
        )

    def from_geodetic(self, lat_deg, lon_deg, h_m) -> np.ndarray:
        origin = geodetic_to_ecef(self.latitude, self.longitude, self.height_m)
        return (geodetic_to_ecef(lat_deg, lon_deg, h_m) - origin) @ self._rotation.T

    def to_geodetic(self, enu: np.ndarray):
        origin = geodetic_to_ecef(self.latitude, self.longitude, self.height_m)
        return ecef_to_geodetic(np.asarray(enu, np.float64) @ self._rotation + origin)

    def to_dict(self) -> dict:
        return {
            "type": "ENU",
            "datum": "WGS84",
            "origin_latitude_deg": self.latitude,
            "origin_longitude_deg": self.longitude,
            "origin_height_m": self.height_m,
        }
