"""Geodetic (WGS84) <-> local ENU conversions around a site origin (pymap3d).

ENU metres: x east, y north, z up, tangent plane at the site origin.
Latitude/longitude in degrees, altitude in metres above the WGS84 ellipsoid.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import pymap3d

__all__ = ["GeodeticOrigin", "enu_to_geodetic", "geodetic_to_enu", "with_enu_position"]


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


def with_enu_position(detection, site, sensors=None):
    """An ADS-B report given as lat/lon/alt (deg, deg, m) with its ENU ``position`` (m) filled in.

    About ``site.origin`` (lat, lon, alt). Anything else -- a detection that has a
    position, a non-ADS-B sensor, no site origin, missing or non-finite lat/lon/alt,
    ``|lat| > 90`` -- is returned unchanged (the measurement layer then reports
    what is missing). ``sensors``: ``site.sensors_by_id()``, if the caller has it.
    Used by the tracker and the smoothers alike.
    """
    d = detection
    if getattr(d, "position", None) is not None or getattr(site, "origin", None) is None:
        return d
    if sensors is None:
        sensors = site.sensors_by_id() if hasattr(site, "sensors_by_id") else {}
    sensor = sensors.get(getattr(d, "sensor", None))
    if sensor is None or sensor.type != "adsb" or d.lat is None or d.lon is None or d.alt_m is None:
        return d
    try:
        lat, lon, alt = float(d.lat), float(d.lon), float(d.alt_m)
    except (TypeError, ValueError):
        return d
    if not (math.isfinite(lat) and math.isfinite(lon) and math.isfinite(alt)) or abs(lat) > 90:
        return d
    p = geodetic_to_enu(lat, lon, alt, GeodeticOrigin(*site.origin))
    return dataclasses.replace(d, position=tuple(float(v) for v in p))
