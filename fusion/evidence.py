"""Per-track evidence R, A, V and C_context over a sliding window.

Inputs are what the tracker and sensors produce: track snapshots
(:class:`~droneshield.core.types.TrackState`, ENU m and m/s, with the ids of
the detections used at each update), the detections themselves and the site.
Nothing here reads ground truth.

Sensing evidence, modality m in {rf, acoustic, visual} (visual = camera):

* ``n_m``: distinct detections of modality m that the tracker associated with
  the track during the window ``[t - window_s, t]``; for RF and acoustic
  bearings (``soft_association``) instead the sum over all detections of the
  window of their JPDA association probability to this track
  (:func:`association_weights`; :class:`EvidenceBuilder` explains how it is used);
* ``e_m``: detections *expected* from the sensors of that type that covered the
  track: :math:`e_m = \\sum_s P_{d,s} \\, \\tau_s / T_{scan,s}`, with
  :math:`\\tau_s` the time (s) the track spent inside sensor s's coverage
  during the window, evaluated on the snapshot times and weighted by the
  fraction of P_d that applies there: range <= ``max_range_m``; a camera also
  needs the track inside its image and near enough for a small drone
  (0.35 m) to span 2 px; the sensor's fall-off with range where the site states
  one (``pd_half_range_m``, ``Sensor.log_visibility``), else for an acoustic array
  a logistic fall-off, 50 % at ``extra["r50_m"]``, default half the max range;
* hit rate :math:`h_m = \\min(1, n_m / e_m)`;
* per-detection drone likeness ``q``: the detection ``confidence``, except for a
  camera class naming a non-drone (``bird``, ``aircraft``, ...) where it is
  ``(1 - confidence) / 2`` (the mass the classifier left over, shared between
  "drone" and the other classes);
* :math:`E_m = \\bar q_m \\, h_m`.

**Missing, not zero.** E_m is ``None`` (missing) when no sensor of that type
covered the track long enough to expect a detection (``e_m < min_expected``
and nothing was received), for a silent camera (by day as at night: a camera
images birds as well as drones, so its silence on a resolvable track says "no
object there" -- a misplaced track, occlusion -- not "not a drone"; at night
darkness explains it too; the detections a daylight camera does make at night
are used, ``camera_at_night="used"``, the default: the class label of a frame
is as reliable at night, only fewer frames come), and for RF when RF is
silent: a frequency-hopping, encrypted or autonomous drone emits nothing the DF
sensor can classify, so RF silence is the FHSS blind spot of the paper, not
evidence of absence. Acoustic silence is treated the same way by default:
ambient noise masks rotors, and when several targets share a bearing the
tracker gives each report to one of them, so a silent array says little (on
the fusion suite this raised the fused AUC slightly; see docs/fusion.md).
Which modalities' silence is missing is ``silence_is_missing`` (default
``("rf", "acoustic", "visual")``). **Silence with a stated model**: for such a modality also in
``silent_drone_share`` (default ``{"rf": 0.2}``: one drone in five flies with no
link the DF sensor can hear — FHSS it cannot follow, encrypted, autonomous) a
covered, silent track gets the posterior instead of "missing":
:math:`p_0 = s + (1 - s) e^{-e_m}` = P(no report | drone) (silent emitter, or a
Poisson miss of the :math:`e_m` expected reports), P(no report | not a drone) = 1
(birds and clutter emit nothing), so :math:`E_m = P(\text{drone} | \text{silent})
= p_0 / (1 + p_0)` at even prior odds (about 0.17 for s = 0.2 once e_m >= 5): weak
evidence against a drone, never zero (an FHSS drone keeps a floor and the other
modalities decide), stated rather than hidden. Set ``silent_drone_share={}`` for
the silence-is-missing rule alone. (Until 2026-12-12 camera silence by day, with
the track resolvable, read as E = 0 and a daylight camera's night detections were
dropped: ``silence_is_missing=("rf", "acoustic")``, ``camera_at_night="missing"``.)
The reason for each missing modality is reported.

Context C in [0, 1] (high = threatening):

* **cooperative aircraft**: if the track used ADS-B detections, or an ADS-B
  report in the window lies within ``adsb_gate_m`` of the track's position
  propagated to the report time (and, with two or more reports of the same
  ``icao24``, their velocity within ``adsb_velocity_gate_mps`` of the track's),
  the track is a cooperative aircraft and C = 0;
* otherwise :math:`C = (w_p c_p + w_a c_a + w_n c_n) / (w_p + w_a + w_n)`
  over the parts that are known, with for the most threatened asset
  :math:`c_p = \\exp(-d / L_p)` (d = distance outside the asset's radius, m),
  :math:`c_a = \\mathrm{clip}(v_c / v_0, 0, 1)\\exp(-\\tau / \\tau_0)` (closing
  speed :math:`v_c` m/s, time to the radius :math:`\\tau = d / v_c` s) and
  :math:`c_n` = 1 at night, 0 by day (from ``site.extra["time_of_day_h"]``,
  the local hour at t = 0, or a ``"day"``/``"night"`` label in
  ``site.extra["time_of_day"]`` or ``site.extra["environment"]``; unknown ->
  that part dropped).
  No assets and unknown time of day -> C is missing.
"""
from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.special import ndtr
from droneshield.core.types import Detection, Site, TrackState
from droneshield.tracking.measurements import DRONE_SIZE_M, measurement_for, range_beyond_sensor

__all__ = [
    "DRONE_CLASSES",
    "NON_DRONE_CLASSES",
    "EvidenceBuilder",
    "EvidenceConfig",
    "TrackEvidence",
    "association_weights",
    "context_score",
    "evidence_for_tracks",
    "local_hour",
    "site_is_night",
]

MODALITY_SENSOR_TYPE = {"rf": "rf", "acoustic": "acoustic", "visual": "camera"}
SENSOR_TYPE_MODALITY = {v: k for k, v in MODALITY_SENSOR_TYPE.items()}

SILENCE_REASON = {
    "rf": "rf silent (FHSS/encrypted/no link)",
    "acoustic": "acoustic silent (masked by noise or a neighbour)",
    "visual": "camera silent (no object there, not which kind)",
}

#: Camera classes that mean "a drone" (confidence read as drone likeness).
DRONE_CLASSES = frozenset({"drone", "uav", "quadcopter", "multirotor", "fixed-wing", "fixed_wing", "hexacopter"})
#: Camera classes that name something else (drone likeness = (1 - confidence) / 2).
NON_DRONE_CLASSES = frozenset({"bird", "aircraft", "airplane", "plane", "helicopter", "balloon", "clutter", "person"})


@dataclass(frozen=True)
class EvidenceConfig:
    """Parameters of the evidence model (units in the names)."""

    window_s: float = 10.0
    min_expected: float = 1.0
    hit_rate_exponent: float = 1.0
    # "used": a daylight camera's night detections count (its night silence is missing either way);
    # "missing": daylight cameras are not used at night at all (the behaviour before 2026-12-12).
    camera_at_night: str = "used"
    silence_is_missing: tuple[str, ...] = ("rf", "acoustic", "visual")
    silent_drone_share: Mapping[str, float] = field(default_factory=lambda: {"rf": 0.2})
    proximity_scale_m: float = 300.0
    closing_speed_scale_mps: float = 15.0
    time_to_asset_scale_s: float = 60.0
    context_part_weights: tuple[float, float, float] = (0.45, 0.35, 0.20)  # proximity, approach, night
    night_hours: tuple[float, float] = (19.0, 6.0)  # [start, end) local hours, wrapping midnight
    camera_min_px: float = 2.0
    camera_reference_size_m: float | None = None
    adsb_gate_m: float = 150.0
    adsb_velocity_gate_mps: float = 25.0
    # Soft association (association_weights, used by assess_tracks / evidence_for_tracks):
    soft_association: tuple[str, ...] = ("rf", "acoustic")  # modalities counted by JPDA marginals; () = hard
    association_false_reports_per_scan: float = 1.0  # clutter: false reports per scan over the measurement space
    association_q_m2ps3: float = 1.0  # CV process noise for predicting a track to a detection's time
    association_max_gap_s: float = 3.0  # a track competes for a detection within this of one of its snapshots
    min_effective_detections: float = 0.5  # soft count below this = the modality is silent
    association_min_beta: float = 1e-3  # smaller marginals are dropped (unless the tracker made the pair)
    association_emitter_iterations: int = 0  # > 0: re-estimate the emitter prior pi_k (measured: no gain)
    association_min_emitter: float = 0.05
    association_coverage: bool = True  # weight each track's likelihood by its P_D fraction at its position
    association_duplicate_gate: float = 11.34  # chi-square 3 dof 99 %: closer tracks are duplicates, not rivals

    def __post_init__(self):
        if not self.window_s > 0:
            raise ValueError(f"window_s must be > 0, got {self.window_s}")
        if self.camera_at_night not in ("used", "missing"):
            raise ValueError(f"camera_at_night must be 'used' or 'missing', got {self.camera_at_night!r}")
        for m, share in dict(self.silent_drone_share).items():
            if m not in MODALITY_SENSOR_TYPE or not 0.0 <= float(share) <= 1.0:
                raise ValueError(f"silent_drone_share: {m!r} must be a modality (rf, acoustic, visual) "
                                 f"with a share in [0, 1], got {share!r}")
        if any(w < 0 for w in self.context_part_weights) or sum(self.context_part_weights) <= 0:
            raise ValueError("context_part_weights must be >= 0 with a positive sum")


@dataclass(frozen=True)
class TrackEvidence:
    """Evidence of one track at time ``t``: values in [0, 1] or None (missing).

    ``missing`` maps each missing component to its reason; ``counts`` gives per
    modality (received, expected) detections; ``cooperative`` is True when the
    track is matched to an ADS-B aircraft.
    """

    t: float
    track: Any
    rf: float | None
    acoustic: float | None
    visual: float | None
    context: float | None
    missing: Mapping[str, str] = field(default_factory=dict)
    counts: Mapping[str, tuple[int, float]] = field(default_factory=dict)
    cooperative: bool = False

    def as_dict(self) -> dict[str, float | None]:
        return {"rf": self.rf, "acoustic": self.acoustic, "visual": self.visual, "context": self.context}


def local_hour(site: Site, t_s: float) -> float | None:
    """Local hour of day [0, 24) at run time ``t_s`` (s), from ``site.extra['time_of_day_h']`` (hour at t=0)."""
    h0 = site.extra.get("time_of_day_h") if site.extra else None
    if h0 is None:
        return None
    return float((float(h0) + t_s / 3600.0) % 24.0)


def site_is_night(site: Site, t_s: float, night_hours: tuple[float, float] = (19.0, 6.0)) -> bool | None:
    """Whether it is night at ``t_s`` (s): from the hour (``time_of_day_h``) or a ``"day"``/``"night"`` label
    in ``site.extra["time_of_day"]`` or ``site.extra["environment"]["time_of_day"]``; None if unknown."""
    hour = local_hour(site, t_s)
    if hour is not None:
        return _is_night(hour, night_hours)
    extra = site.extra or {}
    label = extra.get("time_of_day")
    env = extra.get("environment")
    if label is None and isinstance(env, Mapping):
        label = env.get("time_of_day")
    if isinstance(label, str) and label.lower() in ("day", "night"):
        return label.lower() == "night"
    return None


def _is_night(hour: float | None, night_hours: tuple[float, float]) -> bool | None:
    if hour is None:
        return None
    start, end = night_hours
    return (hour >= start or hour < end) if start > end else (start <= hour < end)


def context_score(
    position_enu_m: np.ndarray,
    velocity_enu_mps: np.ndarray,
    site: Site,
    night: bool | None,
    config: EvidenceConfig = EvidenceConfig(),
) -> float | None:
    """C_context in [0, 1] from proximity/closing speed to the site's assets and night (True/False/None).

    ``position_enu_m`` / ``velocity_enu_mps``: (3,) ENU. See the module docstring for
    the formula. Returns None when no part is known (no assets, time of day unknown).
    """
    w_p, w_a, w_n = config.context_part_weights
    num, den = 0.0, 0.0
    if site.assets:
        a = np.array([asset.position for asset in site.assets], dtype=float)  # (k, 3)
        r = np.array([asset.radius_m for asset in site.assets], dtype=float)
        rel = np.asarray(position_enu_m, float) - a
        dist = np.linalg.norm(rel, axis=1)
        d_out = np.maximum(dist - r, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            v_close = -np.einsum("ij,j->i", rel, np.asarray(velocity_enu_mps, float)) / np.maximum(dist, 1e-9)
            tau = np.where(v_close > 0, d_out / np.maximum(v_close, 1e-9), np.inf)
        c_p = np.exp(-d_out / config.proximity_scale_m)
        c_a = np.clip(v_close / config.closing_speed_scale_mps, 0.0, 1.0) * np.exp(-tau / config.time_to_asset_scale_s)
        per_asset = (w_p * c_p + w_a * c_a) / max(w_p + w_a, 1e-12)
        num += (w_p + w_a) * float(np.max(per_asset))
        den += w_p + w_a
    if night is not None:
        num += w_n * float(night)
        den += w_n
    if den <= 0:
        return None
    return float(min(1.0, max(0.0, num / den)))


def asset_entry_time_s(position_enu_m, velocity_enu_mps, site: Site) -> tuple[float, str | None]:
    """Time (s) until a straight-line track enters the nearest-in-time asset's protection radius.

    Horizontal geometry (the protected zone is a vertical cylinder of ``radius_m``
    about the asset): solve ``|p + v t - a| = r`` in the east-north plane for the
    smallest ``t >= 0``; 0 inside the radius; ``inf`` when the path misses every
    asset or there are none. Returns ``(t_s, asset_id)``.
    """
    best, best_id = float("inf"), None
    p = np.asarray(position_enu_m, float)[:2]
    v = np.asarray(velocity_enu_mps, float)[:2]
    vv = float(v @ v)
    for a in site.assets:
        d = p - np.asarray(a.position, float)[:2]
        c = float(d @ d) - a.radius_m**2
        if c <= 0:
            return 0.0, a.id
        b = float(d @ v)
        disc = b * b - vv * c
        if vv <= 0 or b >= 0 or disc < 0:
            continue
        t = (-b - np.sqrt(disc)) / vv
        if t < best:
            best, best_id = float(t), a.id
    return best, best_id


def _detect_weight(sensor, pos: np.ndarray, config: EvidenceConfig, camera=None) -> np.ndarray:
    """Fraction (m,) of the sensor's nominal P_d that applies at ENU points ``pos`` (m, 3).

    0 outside coverage: beyond ``max_range_m``; for a camera also outside the image or
    too far for a drone of the reference size (``camera_reference_size_m``, default the
    smallest class of :data:`~droneshield.tracking.measurements.DRONE_SIZE_M`) to span
    ``camera_min_px`` pixels. A sensor whose site entry states its fall-off
    (``pd_half_range_m``) falls off by it (``Sensor.log_visibility``); an acoustic array
    that does not, logistically, 50 % at ``sensor.extra["r50_m"]`` (default half of
    ``max_range_m``), width 0.1 r50.
    ``camera``: the sensor's posed :class:`~droneshield.core.camera.CameraModel` (cached by callers).
    """
    rel = pos - sensor.position_array
    rng_m = np.sqrt(np.einsum("ij,ij->i", rel, rel))
    w = (rng_m <= sensor.max_range_m).astype(float)
    if sensor.type == "camera" and sensor.intrinsics is not None and sensor.orientation is not None:
        cam = camera if camera is not None else sensor.camera_model()
        uv, in_front = cam.project(pos)
        depth = cam.to_camera(pos)[:, 2]
        size_px = sensor.intrinsics.fx * _reference_size_m(config) / np.maximum(depth, 1e-6)
        w *= in_front & cam.in_image(np.where(np.isfinite(uv), uv, -1.0)) & (size_px >= config.camera_min_px)
    if sensor.pd_half_range_m is not None:
        w *= np.exp(sensor.log_visibility(rng_m, range_cut=False))
    elif sensor.type == "acoustic":
        r50 = float(sensor.extra.get("r50_m", 0.5 * sensor.max_range_m))
        with np.errstate(over="ignore"):
            w *= 1.0 / (1.0 + np.exp((rng_m - r50) / (0.1 * r50)))
    return w


def _detect_weight_uncertain(sensor, pos: np.ndarray, P_pos: np.ndarray, config: EvidenceConfig, camera=None) -> np.ndarray:
    """Probability (m,) that a target at ENU ``pos`` (m, 3) with position covariance ``P_pos``
    (m, 3, 3) m^2 lies where the sensor can report it at all.

    With the range r ~ N(r_hat, sigma_r^2), sigma_r^2 = u^T P u (u the unit line of sight):
    Phi((max_range_m - r_hat) / sigma_r); a camera also needs the point estimate inside its
    image. A sensor whose site entry states its fall-off (``pd_half_range_m``) adds it,
    averaged over the same range spread (``Sensor.log_visibility``, as the tracker's
    association does). Otherwise only these hard limits: the default acoustic fall-off of
    :func:`_detect_weight` is a guess at a 50 % range that depends on ambient noise the site
    does not state, so it is not used to rule a source out.
    """
    excess, sig = range_beyond_sensor(pos, P_pos, sensor.position_array, sensor.max_range_m)
    if sensor.pd_half_range_m is not None:
        w = np.exp(sensor.log_visibility(excess + sensor.max_range_m, np.maximum(sig, 1e-6)))
    else:
        w = ndtr(-excess / np.maximum(sig, 1e-6))
    if sensor.type == "camera" and sensor.intrinsics is not None and sensor.orientation is not None:
        cam = camera if camera is not None else sensor.camera_model()
        uv, in_front = cam.project(pos)
        w = w * (in_front & cam.in_image(np.where(np.isfinite(uv), uv, -1.0)))
    return w


def _reference_size_m(config: EvidenceConfig) -> float:
    if config.camera_reference_size_m is not None:
        return float(config.camera_reference_size_m)
    return float(min(DRONE_SIZE_M.values()))


def _drone_likeness(det: Detection) -> float:
    c = float(det.confidence)
    cls = (det.cls or "").strip().lower()
    if cls in NON_DRONE_CLASSES:
        # The top-1 class is not a drone: the remaining mass 1 - c is shared between
        # "drone" and the other non-drone classes; take half of it.
        return 0.5 * (1.0 - c)
    return c


@dataclass
class _TrackWindow:
    snaps: deque[tuple[float, np.ndarray, np.ndarray, tuple[str, ...]]] = field(default_factory=deque)


class EvidenceBuilder:
    r"""Streaming evidence for many tracks.

    ``EvidenceBuilder(site, detections, config)`` indexes the detections by id;
    feed track snapshots in time order with :meth:`update` and get a
    :class:`TrackEvidence` for each. Memory is bounded by the window.
    ``association`` (from :func:`association_weights`) replaces the tracker's hard
    association for the soft modalities (``config.soft_association``): a track
    receives every detection d of the span its expected count covers (the window's
    first snapshot to t), weighted by its association probability
    :math:`\beta_d`: :math:`n_m = \sum_d \beta_d`, :math:`\bar q_m = \sum_d \beta_d q_d / n_m`,
    :math:`h_m = \min(1, n_m / e_m)`; a modality whose :math:`n_m` stays below
    ``min_effective_detections`` counts as silent. Without it every detection the
    tracker associated weighs 1 and no other counts.
    """

    def __init__(self, site: Site, detections: Iterable[Detection] = (), config: EvidenceConfig = EvidenceConfig(),
                 association: Mapping[tuple[str, str], float] | None = None):
        self.site = site
        self.config = config
        # (str(track), str(detection id)) -> beta from association_weights; absent pairs weigh 1.
        self._beta = dict(association or {})
        self._sensors = site.sensors_by_id()
        self._det: dict[str, Detection] = {}
        self._adsb: list = []  # (t, icao24, enu position)
        # Sensing sensors grouped by modality, with their cameras built once.
        self._mod_sensors = {m: [x for x in site.sensors if x.type == st] for m, st in MODALITY_SENSOR_TYPE.items()}
        self._cams = {x.id: x.camera_model() for x in site.sensors
                      if x.type == "camera" and x.intrinsics is not None and x.orientation is not None}
        self._windows: dict[Any, _TrackWindow] = {}
        self._origin = None
        if site.origin is not None:
            from droneshield.core.frames import GeodeticOrigin

            self._origin = GeodeticOrigin(*site.origin)
        self.add_detections(detections)
        # Soft-associated modalities: per track, the detections with their beta, in time order.
        self._soft_mods = set(config.soft_association) if self._beta else set()
        soft: dict[str, list] = {}
        for (tr, did), b in self._beta.items():
            d = self._det.get(did)
            if d is not None:
                soft.setdefault(tr, []).append((float(d.t), did, b))
        self._soft = {}
        for tr, rows in soft.items():
            rows.sort()
            self._soft[tr] = (np.array([r[0] for r in rows]), [r[1] for r in rows], np.array([r[2] for r in rows]))

    # -- inputs ---------------------------------------------------------------
    def add_detections(self, detections: Iterable[Detection]) -> None:
        """Index detections by ``str(id)``; ADS-B reports are also kept for cooperative matching."""
        for d in detections:
            self._det[str(d.id)] = d
            s = self._sensors.get(d.sensor)
            if s is not None and s.type == "adsb":
                p = self._adsb_position(d)
                if p is not None:
                    self._adsb.append((float(d.t), d.icao24 or d.callsign or str(d.id), p))
        self._adsb.sort(key=lambda r: r[0])
        self._adsb_t = np.array([r[0] for r in self._adsb])
        self._adsb_p = np.array([r[2] for r in self._adsb]).reshape(-1, 3)
        self._adsb_key = np.array([r[1] for r in self._adsb], dtype=object)

    def _adsb_position(self, d: Detection) -> np.ndarray | None:
        if d.position is not None:
            return np.asarray(d.position, float)
        if d.lat is not None and d.lon is not None and self._origin is not None:
            from droneshield.core.frames import geodetic_to_enu

            return np.asarray(geodetic_to_enu(d.lat, d.lon, d.alt_m or 0.0, self._origin), float)
        return None

    def forget(self, track: Any) -> None:
        self._windows.pop(track, None)

    # -- evidence -------------------------------------------------------------
    def update(self, snap: TrackState) -> TrackEvidence:
        """Add snapshot ``snap`` (ENU m, m/s) to its track's window and return the evidence at ``snap.t``."""
        cfg = self.config
        win = self._windows.setdefault(snap.track, _TrackWindow())
        t = float(snap.t)
        pos = np.asarray(snap.position, float)
        vel = np.asarray(snap.velocity, float)
        # Coverage weight of every sensing sensor at this snapshot, computed once per snapshot.
        cover = {m: np.array([_detect_weight(x, pos[None, :], cfg, self._cams.get(x.id))[0] for x in ss])
                 for m, ss in self._mod_sensors.items()}
        win.snaps.append((t, pos, vel, tuple(str(i) for i in snap.detections), cover))
        while win.snaps and win.snaps[0][0] < t - cfg.window_s:
            win.snaps.popleft()

        times = np.array([x[0] for x in win.snaps])
        # Time each snapshot stands for: the interval since the previous one (first: 0).
        dt = np.diff(times, prepend=times[0])

        by_mod: dict[str, list] = {m: [] for m in MODALITY_SENSOR_TYPE}  # (detection, beta)
        key = str(snap.track)
        used_adsb = False
        seen: set = set()
        for x in win.snaps:
            for i in x[3]:
                if i in seen:
                    continue
                seen.add(i)
                d = self._det.get(i)
                sensor = None if d is None else self._sensors.get(d.sensor)
                if sensor is None:
                    continue
                if sensor.type == "adsb":
                    used_adsb = True
                m = SENSOR_TYPE_MODALITY.get(sensor.type)
                if m is not None and not (m in self._soft_mods and (key, i) in self._beta):
                    by_mod[m].append((d, 1.0))  # hard association (soft modality: track had no state near t_d)
        soft = self._soft.get(key)
        if soft is not None:
            # Only over the span the expected count covers: from the window's first snapshot to t.
            lo = np.searchsorted(soft[0], win.snaps[0][0], side="left")
            hi = np.searchsorted(soft[0], t, side="right")
            for j in range(lo, hi):
                d = self._det[soft[1][j]]
                by_mod[SENSOR_TYPE_MODALITY[self._sensors[d.sensor].type]].append((d, float(soft[2][j])))

        night = site_is_night(self.site, t, cfg.night_hours)
        values: dict[str, float | None] = {}
        missing: dict[str, str] = {}
        counts: dict[str, tuple[int, float]] = {}
        for m, all_sensors in self._mod_sensors.items():
            use = np.ones(len(all_sensors), bool)
            if m == "visual" and night and cfg.camera_at_night == "missing":
                # Daylight cameras are blind at night: what they report then is not drone evidence.
                use = np.array([bool(x.extra.get("night_vision") or x.extra.get("thermal")) for x in all_sensors], bool)
            sensors = [x for x, u in zip(all_sensors, use) if u]
            ids_ok = {x.id for x in sensors}
            got = [(d, b) for d, b in by_mod[m] if d.sensor in ids_ok]
            received = [d for d, _ in got]
            if sensors:
                w = np.array([x[4][m] for x in win.snaps])[:, use]  # (k, n_sensors)
                pd = np.array([x.p_detect / max(x.scan_period_s, 1e-9) for x in sensors])
                expected = float(dt @ w @ pd)
                camera_night = m == "visual" and bool(night) and any(
                    not (x.extra.get("night_vision") or x.extra.get("thermal")) for x in sensors)
                covered = bool(np.any(w > 0))
            else:
                expected, camera_night, covered = 0.0, False, False
            beta = np.array([b for _, b in got])
            n_eff = float(beta.sum()) if received else 0.0
            if received and n_eff < cfg.min_effective_detections:
                received = []  # what it got, other tracks explain: as good as silence
            counts[m] = (len(received) if m not in self._soft_mods else round(n_eff if received else 0.0, 3), expected)
            if not received:
                if not sensors and all_sensors:
                    missing[m] = "night: daylight cameras are blind"
                elif not sensors:
                    missing[m] = "no sensor of this type"
                elif camera_night and covered:
                    missing[m] = "night: camera silence is not evidence"
                elif expected < cfg.min_expected:
                    missing[m] = "not in coverage"
                elif m in cfg.silence_is_missing and m in cfg.silent_drone_share:
                    share = float(cfg.silent_drone_share[m])
                    p0 = share + (1.0 - share) * float(np.exp(-expected))
                    values[m] = p0 / (p0 + 1.0)
                    continue
                elif m in cfg.silence_is_missing:
                    missing[m] = SILENCE_REASON[m]
                else:
                    values[m] = 0.0
                    continue
                values[m] = None
                continue
            q = float(np.dot(beta, [_drone_likeness(d) for d in received]) / n_eff)
            h = 1.0 if expected <= n_eff else n_eff / expected
            values[m] = float(min(1.0, max(0.0, q * h**cfg.hit_rate_exponent)))

        cooperative = used_adsb or self._adsb_match(t, pos, vel)
        if cooperative:
            values["context"] = 0.0
        else:
            values["context"] = context_score(pos, vel, self.site, night, cfg)
            if values["context"] is None:
                missing["context"] = "no assets and unknown time of day"
        return TrackEvidence(
            t=t,
            track=snap.track,
            rf=values["rf"],
            acoustic=values["acoustic"],
            visual=values["visual"],
            context=values["context"],
            missing=missing,
            counts=counts,
            cooperative=bool(cooperative),
        )

    def _adsb_match(self, t: float, pos: np.ndarray, vel: np.ndarray) -> bool:
        if not self._adsb:
            return False
        cfg = self.config
        lo, hi = np.searchsorted(self._adsb_t, [t - cfg.window_s, t + 1e-9])
        if hi <= lo:
            return False
        tr = self._adsb_t[lo:hi]
        pred = pos + np.outer(tr - t, vel)
        d = self._adsb_p[lo:hi] - pred
        near = np.einsum("ij,ij->i", d, d) <= cfg.adsb_gate_m**2
        if not near.any():
            return False
        keys = self._adsb_key[lo:hi][near]
        tn, pn = tr[near], self._adsb_p[lo:hi][near]
        for key in set(keys):
            k = keys == key
            if k.sum() < 2 or tn[k][-1] - tn[k][0] <= 1e-6:
                return True
            v_report = (pn[k][-1] - pn[k][0]) / (tn[k][-1] - tn[k][0])
            if np.linalg.norm(v_report - vel) <= cfg.adsb_velocity_gate_mps:
                return True
        return False


def evidence_for_tracks(
    site: Site,
    tracks: Sequence[TrackState],
    detections: Iterable[Detection],
    config: EvidenceConfig = EvidenceConfig(),
) -> list:
    """Batch helper: evidence for every snapshot of ``tracks`` (processed in time order)."""
    detections = list(detections)
    tracks = sorted(tracks, key=lambda s: float(s.t))
    beta = association_weights(site, tracks, detections, config) if config.soft_association else None
    builder = EvidenceBuilder(site, detections, config, association=beta)
    return [builder.update(s) for s in tracks]




def _measurement_volume(sensor, model) -> float:
    """Volume of a sensor's measurement space in the model's units (rad, m, px): azimuth 2 pi,
    elevation pi, range ``max_range_m``, camera pixels width x height, ADS-B position (2 max_range_m)^3."""
    if sensor.type == "camera" and sensor.intrinsics is not None:
        return float(sensor.intrinsics.width * sensor.intrinsics.height)
    if sensor.type == "adsb":
        return float((2.0 * sensor.max_range_m) ** 3)
    comps = getattr(model, "COMPONENTS", ("az",))
    vol = {"az": 2.0 * np.pi, "el": np.pi, "range": float(sensor.max_range_m)}
    return float(np.prod([vol[c] for c in comps]))


def _duplicate_pairs(di: np.ndarray, lik: np.ndarray, xp: np.ndarray, Pp: np.ndarray, gate: float):
    """Ordered pairs (a, b) of (detection, track) rows for the same detection whose tracks are duplicates.

    Two tracks are duplicates at t_d when their predicted ENU positions differ by less than
    ``gate`` in Mahalanobis distance squared under the summed position covariance (3 dof):
    :math:`(p_a - p_b)^T (P_a + P_b)^{-1} (p_a - p_b) < g`. Only rows with a non-negligible
    likelihood (``lik`` > 1e-6 of the detection's best) are compared; ``gate <= 0`` disables it.
    """
    if gate <= 0:
        return np.zeros(0, int), np.zeros(0, int)
    rows = np.flatnonzero(lik > 1e-6)
    order = rows[np.argsort(di[rows], kind="stable")]
    d_sorted = di[order]
    starts = np.flatnonzero(np.r_[True, d_sorted[1:] != d_sorted[:-1]])
    sizes = np.diff(np.r_[starts, len(order)])
    a_list, b_list = [], []
    for size in np.unique(sizes[sizes > 1]):
        grp = order[starts[sizes == size][:, None] + np.arange(size)]  # (g, size)
        ia, ib = np.triu_indices(size, 1)
        a, b = grp[:, ia].ravel(), grp[:, ib].ravel()
        dp = xp[a, 0:3] - xp[b, 0:3]
        S = Pp[a, 0:3, 0:3] + Pp[b, 0:3, 0:3]
        d2 = np.einsum("mi,mi->m", dp, np.linalg.solve(S, dp[..., None])[..., 0])
        near = d2 < gate
        a_list += [a[near], b[near]]
        b_list += [b[near], a[near]]
    if not a_list:
        return np.zeros(0, int), np.zeros(0, int)
    return np.concatenate(a_list), np.concatenate(b_list)


def _cv_predict(x: np.ndarray, P: np.ndarray, dt: np.ndarray, q: float) -> tuple[np.ndarray, np.ndarray]:
    """Constant-velocity prediction of ENU states ``x`` (M, 6) and covariances ``P`` (M, 6, 6) by ``dt`` (M,) s.

    Continuous white-acceleration noise of spectral density ``q`` (m^2/s^3) per axis,
    :math:`Q = q\\,[[|dt|^3/3, dt^2/2], [dt^2/2, |dt|]] \\otimes I_3`; ``dt`` may be negative
    (a track seen first just after the detection is predicted back to it).
    """
    m = len(dt)
    F = np.tile(np.eye(6), (m, 1, 1))
    F[:, 0:3, 3:6] = dt[:, None, None] * np.eye(3)
    a = np.abs(dt)
    Q = np.zeros((m, 6, 6))
    eye = np.eye(3)
    Q[:, 0:3, 0:3] = (q * a**3 / 3.0)[:, None, None] * eye
    Q[:, 0:3, 3:6] = Q[:, 3:6, 0:3] = (q * dt * a / 2.0)[:, None, None] * eye
    Q[:, 3:6, 3:6] = (q * a)[:, None, None] * eye
    xp = np.einsum("mij,mj->mi", F, x)
    Pp = F @ P @ np.swapaxes(F, 1, 2) + Q
    return xp, Pp


def association_weights(
    site: Site,
    tracks: Iterable[TrackState],
    detections: Iterable[Detection],
    config: EvidenceConfig = EvidenceConfig(),
) -> dict[tuple[str, str], float]:
    r"""Posterior association probability :math:`\beta_{jd}` of detection d to track j (JPDA marginal).

    For every detection of the modalities in ``config.soft_association`` (default RF
    and acoustic: a bearing lies on a whole ray and falls into the gate of every
    track near that ray), over every track alive at the detection's time
    :math:`t_d` (s) plus a clutter hypothesis:

    .. math::

        \beta_{jd} = \frac{\pi_j \mathcal N(y_{jd}; 0, S_{jd})}
                          {\lambda_c / P_D + \sum_{k \in \mathcal T(t_d) \setminus \mathcal D_j(t_d)}
                           \pi_k \mathcal N(y_{kd}; 0, S_{kd})},
        \qquad y_{kd} = z_d \ominus h_s(\hat x_k(t_d)),\quad
        S_{kd} = H_{kd} P_k(t_d) H_{kd}^T + R_d

    * :math:`\hat x_k(t_d), P_k(t_d)`: track k's last snapshot strictly before
      :math:`t_d` (else its first one after), ENU m and m/s with its 6x6
      covariance, predicted to :math:`t_d` by a constant-velocity model
      (:func:`_cv_predict`, ``association_q_m2ps3``). A track is alive when that
      snapshot lies within ``association_max_gap_s`` of :math:`t_d` and the track
      was not deleted before it; only tracks that are ever confirmed compete
      (their tentative snapshots count).
    * :math:`h_s, H, R_d`: the sensor's measurement model, its Jacobian and noise
      from :func:`droneshield.tracking.measurements.measurement_for` (angles in
      rad, residual wrapped).
    * :math:`\lambda_c = N_{fa} / V`: ``association_false_reports_per_scan``
      false reports spread over the sensor's measurement space of volume V
      (:func:`_measurement_volume`: 2 pi rad of azimuth, times pi rad of
      elevation when measured); :math:`P_D` the sensor's ``p_detect``.
    * :math:`\mathcal D_j(t_d)`: duplicates of j (same target, two tracks: predicted
      positions closer than ``association_duplicate_gate`` in squared Mahalanobis
      distance, :func:`_duplicate_pairs`) are not rivals of j, so two tracks of one
      drone each keep the full marginal instead of half.
    * :math:`\pi_k`: emitter prior, 1 by default; with
      ``association_emitter_iterations`` > 0 it is re-estimated as track k's
      whole-life soft count over its expected count (clipped to
      [``association_min_emitter``, 1]); measured no better on the fusion suite,
      hence off.

    A bearing equally likely under two tracks gives each about 1/2; one that
    track j explains far better gives the other ~0. Detections the tracker gave
    a track with no state near :math:`t_d` are absent (they keep weight 1).

    Returns ``{(str(track), str(detection id)): beta}`` for every pair with
    beta >= ``association_min_beta`` and every pair the tracker made.
    """
    cfg = config
    mods = set(cfg.soft_association)
    sensors = site.sensors_by_id()
    snaps = [s for s in tracks]
    confirmed = {str(s.track) for s in snaps if s.status == "confirmed"}
    deleted_at: dict[str, float] = {}
    per_track: dict[str, list[TrackState]] = {}
    for s in sorted(snaps, key=lambda s: float(s.t)):
        key = str(s.track)
        if key not in confirmed:
            continue
        if s.status == "deleted":
            deleted_at.setdefault(key, float(s.t))
            continue
        per_track.setdefault(key, []).append(s)
    # (track, det) pairs the tracker made, for the soft modalities only.
    det_by_id = {str(d.id): d for d in detections}
    used: dict[str, set[str]] = {}
    for key, ss in per_track.items():
        for s in ss:
            for i in s.detections:
                d = det_by_id.get(str(i))
                sen = None if d is None else sensors.get(d.sensor)
                if sen is not None and SENSOR_TYPE_MODALITY.get(sen.type) in mods:
                    used.setdefault(str(i), set()).add(key)
    if not per_track:
        return {}
    keys = list(per_track)
    tt = [np.array([float(s.t) for s in per_track[k]]) for k in keys]
    xs = [np.array([s.state for s in per_track[k]]) for k in keys]
    Ps = [np.array([s.covariance_array for s in per_track[k]]) for k in keys]
    t_del = np.array([deleted_at.get(k, np.inf) for k in keys])

    out: dict[tuple[str, str], float] = {}
    groups: dict[str, list] = {}  # modality -> per-sensor (dets, det index, track index, likelihood, clutter, e_k)
    by_sensor: dict[str, list[Detection]] = {}
    for d in det_by_id.values():
        sen = sensors.get(d.sensor)
        if sen is not None and SENSOR_TYPE_MODALITY.get(sen.type) in mods:
            by_sensor.setdefault(d.sensor, []).append(d)
    for sid, dets in by_sensor.items():
        sen = sensors[sid]
        model, z = measurement_for(sen, dets)
        cam = sen.camera_model() if sen.type == "camera" and sen.intrinsics is not None and sen.orientation is not None else None
        td = np.array([float(d.t) for d in dets])
        # Every (detection, alive track) pair: the track's snapshot nearest before t_d (else after).
        pd_idx, pk_idx, px, pP, pdt = [], [], [], [], []
        for k in range(len(keys)):
            j = np.searchsorted(tt[k], td, side="left") - 1
            after = j < 0
            j = np.where(after, 0, j)
            dt = td - tt[k][j]
            alive = (np.abs(dt) <= cfg.association_max_gap_s) & (td < t_del[k])
            if not alive.any():
                continue
            sel = np.flatnonzero(alive)
            pd_idx.append(sel)
            pk_idx.append(np.full(len(sel), k))
            px.append(xs[k][j[sel]])
            pP.append(Ps[k][j[sel]])
            pdt.append(dt[sel])
        if not pd_idx:
            continue
        di, ki = np.concatenate(pd_idx), np.concatenate(pk_idx)
        xp, Pp = _cv_predict(np.concatenate(px), np.concatenate(pP), np.concatenate(pdt), cfg.association_q_m2ps3)
        m = model.take(di) if model.n_rows > 1 else model
        H = m.jacobian(xp)  # (M, dim, 6)
        S = H @ Pp @ np.swapaxes(H, 1, 2) + m.R()
        y = m.residual(z[di], m.h(xp))
        dim = y.shape[1]
        Sinv = np.linalg.inv(S)
        maha = np.einsum("mi,mij,mj->m", y, Sinv, y)
        _, logdet = np.linalg.slogdet(S)
        loglik = -0.5 * (maha + logdet + dim * np.log(2.0 * np.pi))
        # Normalise per detection in log space (clutter term included) for numerical safety.
        lam = cfg.association_false_reports_per_scan / _measurement_volume(sen, m)
        log_c = np.log(max(lam, 1e-300) / max(sen.p_detect, 1e-9))
        top = np.full(len(dets), log_c)
        np.maximum.at(top, di, loglik)
        lik = np.exp(loglik - top[di])
        if cfg.association_coverage:
            # State-dependent P_D: a track outside the sensor's coverage (beyond its range, an
            # acoustic array's fall-off, a camera's image) cannot have produced the report.
            lik = lik * _detect_weight_uncertain(sen, xp[:, 0:3], Pp[:, 0:3, 0:3], cfg, camera=cam)
        dup = _duplicate_pairs(di, lik, xp, Pp, cfg.association_duplicate_gate)
        # Detections expected from each track over its life in this sensor's range (emitter rate).
        exp_k = np.zeros(len(keys))
        for k in range(len(keys)):
            # (the fraction of P_D at each point: within max range, x the stated fall-off if any)
            r_k = np.linalg.norm(xs[k][:, 0:3] - sen.position_array, axis=1)
            inside = np.exp(sen.log_visibility(r_k)) if sen.pd_half_range_m is not None else (r_k <= sen.max_range_m)
            exp_k[k] = float(np.diff(tt[k]) @ inside[1:]) * sen.p_detect / max(sen.scan_period_s, 1e-9)
        groups.setdefault(SENSOR_TYPE_MODALITY[sen.type], []).append(
            (dets, di, ki, lik, np.exp(log_c - top), exp_k, dup))

    for parts in groups.values():
        # Emitter prior pi_k (a bird emits no RF): start at 1, then pi_k = n_k / e_k, the track's
        # whole-life soft count over its expected count, re-estimated association_emitter_iterations times.
        pi = np.ones(len(keys))
        for _ in range(int(cfg.association_emitter_iterations) + 1):
            n_k, e_k, betas = np.zeros(len(keys)), np.zeros(len(keys)), []
            for dets, di, ki, lik, clutter, exp_k, dup in parts:
                num = pi[ki] * lik
                den = clutter.copy()
                np.add.at(den, di, num)
                den = den[di]
                if len(dup[0]):
                    # A duplicate of track k (same target, two tracks) is not a rival hypothesis: drop it from k's denominator.
                    np.subtract.at(den, dup[0], num[dup[1]])
                beta = num / den
                betas.append(beta)
                n_k += np.bincount(ki, weights=beta, minlength=len(keys))
                e_k += exp_k
            pi = np.where(e_k >= cfg.min_expected, np.clip(n_k / np.maximum(e_k, 1e-9), cfg.association_min_emitter, 1.0), 1.0)
        for (dets, di, ki, *_), beta in zip(parts, betas):
            for d_i, k_i, b in zip(di, ki, beta):
                key, did = keys[k_i], str(dets[d_i].id)
                if b >= cfg.association_min_beta or key in used.get(did, ()):
                    out[(key, did)] = float(b)
    return out
