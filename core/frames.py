"""Geodetic (WGS84) <-> local ENU conversions around a site origin (pymap3d).

ENU metres: x east, y north, z up, tangent plane at the site origin.
Latitude/longitude in degrees, altitude in metres above the WGS84 ellipsoid.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d

__all__ = ["GeodeticOrigin", "geodetic_to_enu", "enu_to_geodetic"]


@dataclass(frozen=True)
class GeodeticOrigin:
    """Site origin in WGS84: ``lat`` and ``lon`` in degrees, ``alt`` in metres."""

    lat: float
    lon: float
    alt: float = 0.0


def geodetic_to_enu(lat_deg, lon_deg, alt_m, origin: GeodeticOrigin) -> np.ndarray:
    """WGS84 point(s) to ENU metres about ``origin``. Returns (..., 3)."""
    e, n, u = pymap3d.geodetic2enu(lat_deg, lon_deg, alt_m, origin.lat, origin.lon, origin.alt)
    return np.stack([np.asarray(e, float), np.asarray(n, float), np.asarray(u, float)], axis=-1)


def enu_to_geodetic(enu_m, origin: GeodeticOrigin):
    """ENU metres (..., 3) about ``origin`` to (lat_deg, lon_deg, alt_m) arrays."""
    p = np.asarray(enu_m, dtype=float)
    lat, lon, alt = pymap3d.enu2geodetic(p[..., 0], p[..., 1], p[..., 2], origin.lat, origin.lon, origin.alt)
    return np.asarray(lat, float), np.asarray(lon, float), np.asarray(alt, float)
