"""Frozen value types shared by every layer.

Frame and units: positions are ENU metres about the site origin (x east,
y north, z up); velocities ENU m/s; angles in degrees (azimuth a compass
bearing clockwise from north in [0, 360), elevation above the horizontal);
time ``t`` in seconds on the run's single time base.

These are *validated objects*: the only way to build them from files is
:mod:`droneshield.core.formats`, which checks every field. Unknown fields
read from a file are kept in ``extra`` (and written back) but ignored.
Hot tracker state is NumPy arrays, not these objects.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Optional, Tuple

import numpy as np

from .camera import CameraModel, Intrinsics

__all__ = [
    "SENSOR_TYPES",
    "TRACK_STATUSES",
    "Orientation",
    "Sensor",
    "Asset",
    "Site",
    "Detection",
    "TruthState",
    "TrackState",
    "Assessment",
    "Intrinsics",
]

SENSOR_TYPES = ("rf", "acoustic", "camera", "radar", "adsb")
TRACK_STATUSES = ("tentative", "confirmed", "deleted")
Vec3 = Tuple[float, float, float]


@dataclass(frozen=True)
class Orientation:
    """Camera orientation (deg): ``yaw`` = compass bearing of the optical axis,
    ``pitch`` up positive, ``roll`` about the optical axis."""

    yaw: float = 0.0
    pitch: float = 0.0
    roll: float = 0.0


@dataclass(frozen=True)
class Sensor:
    """One sensor of the site.

    ``sigma_el_deg is None`` means the sensor measures azimuth only.
    ``sigma_range_m`` is set for radar; ``sigma_pos_m`` for ADS-B position reports.
    ``scan_period_s`` is the nominal revisit (the simulator uses it; the tracker
    treats every detection at its own time).
    """

    id: str
    type: str
    position: Vec3
    sigma_az_deg: Optional[float] = None
    sigma_el_deg: Optional[float] = None
    sigma_range_m: Optional[float] = None
    sigma_pos_m: Optional[float] = None
    p_detect: float = 0.9
    clutter_per_scan: float = 0.0
    max_range_m: float = 2000.0
    scan_period_s: float = 1.0
    orientation: Optional[Orientation] = None
    intrinsics: Optional[Intrinsics] = None
    sigma_px: Optional[float] = None
    speed_of_sound_mps: float = 343.0
    extra: Mapping[str, Any] = field(default_factory=dict, compare=False)

    @property
    def position_array(self) -> np.ndarray:
        return np.asarray(self.position, dtype=float)

    @property
    def measures_elevation(self) -> bool:
        return self.sigma_el_deg is not None

    def camera_model(self) -> CameraModel:
        """The posed pinhole model of a camera sensor."""
        if self.type != "camera" or self.intrinsics is None or self.orientation is None:
            raise ValueError(f"sensor {self.id!r} is not a camera with intrinsics and orientation")
        o = self.orientation
        return CameraModel(self.position, o.yaw, o.pitch, o.roll, self.intrinsics)


@dataclass(frozen=True)
class Asset:
    """A protected asset: ENU ``position`` (m) and protection ``radius_m``."""

    id: str
    position: Vec3
    radius_m: float
    extra: Mapping[str, Any] = field(default_factory=dict, compare=False)


@dataclass(frozen=True)
class Site:
    """Sensors and assets of one deployment; ``origin`` is (lat, lon, alt) WGS84 or None."""

    sensors: Tuple[Sensor, ...]
    assets: Tuple[Asset, ...] = ()
    origin: Optional[Tuple[float, float, float]] = None
    extra: Mapping[str, Any] = field(default_factory=dict, compare=False)

    def sensor(self, sensor_id: str) -> Sensor:
        for s in self.sensors:
            if s.id == sensor_id:
                return s
        raise KeyError(f"unknown sensor id {sensor_id!r}")

    @property
    def sensor_ids(self) -> Tuple[str, ...]:
        return tuple(s.id for s in self.sensors)

    def sensors_by_id(self) -> dict:
        return {s.id: s for s in self.sensors}


@dataclass(frozen=True)
class Detection:
    """One sensor report.

    Fields present depend on the sensor type: ``az_deg`` / ``el_deg`` /
    ``range_m`` (rf, acoustic, radar), ``bbox`` ``(u_min, v_min, u_max, v_max)``
    pixels with top-left origin (camera), ``position`` ENU m or ``lat``/``lon``/
    ``alt_m`` with ``icao24``/``callsign`` (adsb). ``id`` defaults to the 0-based
    line number in the file. ``cls`` is the JSON field ``class``. ``sigma_*`` override the
    sensor's noise for this detection.
    """

    t: float
    sensor: str
    id: Any
    confidence: float = 1.0
    az_deg: Optional[float] = None
    el_deg: Optional[float] = None
    range_m: Optional[float] = None
    bbox: Optional[Tuple[float, float, float, float]] = None
    position: Optional[Vec3] = None
    lat: Optional[float] = None
    lon: Optional[float] = None
    alt_m: Optional[float] = None
    icao24: Optional[str] = None
    callsign: Optional[str] = None
    cls: Optional[str] = None
    sigma_az_deg: Optional[float] = None
    sigma_el_deg: Optional[float] = None
    sigma_range_m: Optional[float] = None
    sigma_px: Optional[float] = None
    sigma_pos_m: Optional[float] = None
    extra: Mapping[str, Any] = field(default_factory=dict, compare=False)

    @property
    def bbox_centre(self) -> Optional[Tuple[float, float]]:
        if self.bbox is None:
            return None
        u0, v0, u1, v1 = self.bbox
        return (0.5 * (u0 + u1), 0.5 * (v0 + v1))


@dataclass(frozen=True)
class TruthState:
    """Ground truth of one object at time ``t`` (read only by ``sim/`` and evaluation)."""

    t: float
    id: str
    position: Vec3
    velocity: Vec3
    kind: Optional[str] = None  # drone | aircraft | bird
    intent: Optional[str] = None
    swarm: Optional[str] = None
    formation: Optional[str] = None
    collective_intent: Optional[str] = None
    target_asset: Optional[str] = None
    extra: Mapping[str, Any] = field(default_factory=dict, compare=False)


@dataclass(frozen=True)
class TrackState:
    """A track snapshot at time ``t``: ENU state, 6x6 covariance (e, n, u, ve, vn, vu)."""

    t: float
    track: Any
    status: str
    position: Vec3
    velocity: Vec3
    covariance: Tuple[Tuple[float, ...], ...]
    detections: Tuple[Any, ...] = ()
    sensors: Tuple[str, ...] = ()
    extra: Mapping[str, Any] = field(default_factory=dict, compare=False)

    @property
    def state(self) -> np.ndarray:
        return np.concatenate([np.asarray(self.position, float), np.asarray(self.velocity, float)])

    @property
    def covariance_array(self) -> np.ndarray:
        return np.asarray(self.covariance, dtype=float)


@dataclass(frozen=True)
class Assessment:
    """Per-track assessment row: threat score, alert level, evidence, intent, forecast, swarm."""

    t: float
    track: Any
    threat: float
    alert: str
    evidence: Mapping[str, Optional[float]]
    intent: Optional[Mapping[str, Any]] = None
    forecast: Optional[Mapping[str, Vec3]] = None
    swarm: Optional[Mapping[str, Any]] = None
    extra: Mapping[str, Any] = field(default_factory=dict, compare=False)
