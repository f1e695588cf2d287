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

    Detection probability: ``p_detect`` for a target within ``max_range_m``, none
    beyond. ``pd_half_range_m`` (optional) adds a gradual fall-off -- an acoustic
    array's reach shrinks with ambient noise -- as a logistic of range, half of
    ``p_detect`` at ``pd_half_range_m`` with scale ``pd_falloff_m`` (default 0.1 x
    ``pd_half_range_m``): ``p_detect / (1 + exp((r - r_half) / falloff))``. See
    :meth:`log_detection_probability`.

    Cameras: ``min_object_px`` is the smallest image width (px) of an object the
    detector reports (default 2 px, about the Johnson criterion for detection);
    an object of span L at depth Z along the optical axis spans ``fx L / Z`` px,
    so a small drone far out is not seen at all, however long it is in view.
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
    pd_half_range_m: Optional[float] = None
    pd_falloff_m: Optional[float] = None
    min_object_px: float = 2.0
    extra: Mapping[str, Any] = field(default_factory=dict, compare=False)

    @property
    def position_array(self) -> np.ndarray:
        return np.asarray(self.position, dtype=float)

    @property
    def coverage_range_m(self) -> float:
        """Range (m) within which the sensor detects with at least half its ``p_detect``:
        ``max_range_m``, or ``pd_half_range_m`` where that is nearer."""
        if self.pd_half_range_m is None:
            return float(self.max_range_m)
        return float(min(self.max_range_m, self.pd_half_range_m))

    def log_detection_probability(self, range_m, sigma_range_m=0.0) -> np.ndarray:
        """ln P_D of a target at ``range_m`` (m): ln ``p_detect`` + :meth:`log_visibility`."""
        return np.log(float(np.clip(self.p_detect, 1e-12, 1.0))) + self.log_visibility(range_m, sigma_range_m)

    def log_visibility(self, range_m, sigma_range_m=0.0, range_cut: bool = True) -> np.ndarray:
        """ln(P_D / p_detect) of a target at ``range_m`` (m) from the sensor, vectorised.

        With ``sigma_range_m`` > 0 the target's range is Gaussian, mean ``range_m`` and
        that sigma (a track's uncertainty along the line of sight), and P_D is its
        expectation: the probability Phi((max_range_m - r) / sigma) that the target is
        within range or, where the sensor has a fall-off, the smaller of that and the
        fall-off's expectation, 1 / (1 + exp((r - r_half) / sqrt(falloff^2 + pi sigma^2 /
        8))) (the probit approximation of a Gaussian-averaged logistic, exact at sigma 0 and
        at r_half; the fall-off is nearly 0 beyond max range, so its expectation already
        holds the cut, and a product would count the cut twice). At sigma 0 the range cut
        is a step. Within 0.015 of the exact expectation at sigmas up to four times the
        fall-off scale (tests/test_sensor_falloff.py). -inf where P_D is 0.
        ``range_cut=False``: the fall-off alone (0 for a sensor without one).
        """
        from scipy.special import log_ndtr

        r = np.asarray(range_m, float)
        sig = np.broadcast_to(np.asarray(sigma_range_m, float), r.shape)
        vague = sig > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            cut = np.zeros(r.shape) if not range_cut else np.where(
                vague, log_ndtr((self.max_range_m - r) / np.where(vague, sig, 1.0)),
                np.where(r <= self.max_range_m, 0.0, -np.inf))
            if self.pd_half_range_m is None:
                return cut
            half = float(self.pd_half_range_m)
            w = float(self.pd_falloff_m) if self.pd_falloff_m is not None else 0.1 * half
            fall = -np.logaddexp(0.0, (r - half) / np.sqrt(w**2 + np.pi * sig**2 / 8.0))
            return np.minimum(cut, fall)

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
