r"""Self-calibration: per-sensor azimuth bias and position error, shared across all tracks.

What is estimated, jointly with every track's states (the graph of
:func:`batch.add_track_graph` for each track): for each bearing sensor
(rf, acoustic, radar) an azimuth bias :math:`b_s` (north misalignment; the
sensor reports :math:`az + b_s`), and optionally a 3-D position offset
:math:`o_s` (the sensor is at its surveyed position plus :math:`o_s`, ENU m).
Both are single variables shared by every detection of that sensor, with
zero-mean Gaussian priors (``prior_bias_deg``, ``prior_offset_m``) that keep
the problem determinate when the geometry cannot separate them (a common
rotation of every sensor is only weakly observable). Sensors listed in
``reference`` are held fixed (their bias is zero by definition).

The estimates and their 1-sigma (from the joint marginals) are reported, and
:func:`corrected_site` writes them back into a :class:`Site`: the sensor's
``extra["az_bias_deg"]`` records the bias and its ``position`` moves by the
offset (detections are not rewritten; a consumer subtracts the bias).
"""
from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from droneshield.core.types import Detection, Site, TrackState

from .batch import SmoothingIssue, add_track_graph
from .engine import LeastSquaresProblem

__all__ = ["BEARING_TYPES", "CalibrationResult", "SensorCalibration", "calibrate_sensors", "corrected_site"]

BEARING_TYPES = ("rf", "acoustic", "radar")


@dataclass(frozen=True)
class SensorCalibration:
    """One sensor's estimate: azimuth bias and 1-sigma (deg); position offset and 1-sigma (ENU m) or None."""

    sensor: str
    az_bias_deg: float
    sigma_deg: float
    n_detections: int
    offset_m: tuple | None = None
    offset_sigma_m: tuple | None = None

    def to_dict(self) -> dict:
        d = {"az_bias_deg": self.az_bias_deg, "sigma_deg": self.sigma_deg, "n_detections": self.n_detections}
        if self.offset_m is not None:
            d["offset_m"] = list(self.offset_m)
            d["offset_sigma_m"] = list(self.offset_sigma_m)
        return d


@dataclass(frozen=True)
class CalibrationResult:
    """Per-sensor estimates, the jointly smoothed track rows, and every issue."""

    sensors: dict[str, SensorCalibration]
    tracks: list[TrackState]
    issues: list[SmoothingIssue] = field(default_factory=list)
    converged: bool = True

    def to_dict(self) -> dict:
        return {sid: c.to_dict() for sid, c in self.sensors.items()}


def calibrate_sensors(
    site: Site,
    detections: Iterable[Detection],
    tracks: Iterable[TrackState],
    motion=None,
    kernel: str = "huber",
    estimate_position: bool = False,
    prior_bias_deg: float = 5.0,
    prior_offset_m: float = 10.0,
    reference: Sequence[str] = (),
    max_iterations: int = 40,
    time_limit_s: float = 60.0,
    reject_mean_square: float | None = 4.0,
    max_rejection_rounds: int = 3,
) -> CalibrationResult:
    """Jointly estimate sensor biases (and offsets) with all track states (ENU m, s, deg).

    Tracks whose mean square whitened residual per measurement component
    exceeds ``reject_mean_square`` (4: an RMS of two sigma, where a track that
    fits has 1) are left out and the problem is solved again, up to
    ``max_rejection_rounds`` times; each is reported. ``None`` keeps every track.
    """
    from droneshield.core.frames import with_enu_position

    sensors_by_id = site.sensors_by_id()
    dets = [with_enu_position(d, site, sensors_by_id) for d in detections]
    det_by_id = {d.id: d for d in dets}
    rows = list(tracks)
    per: dict[Any, list[int]] = defaultdict(list)
    for i, r in enumerate(rows):
        if r.status != "deleted":
            per[r.track].append(i)
    used_ids = {did for idx in per.values() for i in idx for did in rows[i].detections}
    counts: dict[str, int] = defaultdict(int)
    for did in used_ids:
        d = det_by_id.get(did)
        if d is not None:
            counts[d.sensor] += 1
    issues: list[SmoothingIssue] = []

    def build(track_ids):
        problem = LeastSquaresProblem()
        bias_vars: dict[str, int] = {}
        offset_vars: dict[str, int] = {}
        for s in site.sensors:
            if s.type not in BEARING_TYPES or s.id in reference or counts.get(s.id, 0) == 0:
                continue
            bias_vars[s.id] = int(problem.add_variables(np.zeros((1, 1)))[0])
            problem.add_prior([bias_vars[s.id]], [[0.0]], [[[np.radians(prior_bias_deg) ** 2]]])
            if estimate_position:
                offset_vars[s.id] = int(problem.add_variables(np.zeros((1, 3)))[0])
                problem.add_prior([offset_vars[s.id]], np.zeros((1, 3)), (np.eye(3) * prior_offset_m**2)[None])
        graphs, track_issues = [], []
        for trk in track_ids:
            idx = per[trk]
            snaps = sorted((rows[i] for i in idx), key=lambda s: s.t)
            g = add_track_graph(problem, site, snaps, det_by_id, motion, kernel, bias_vars=bias_vars,
                                offset_vars=offset_vars or None)
            track_issues.extend(g.issues)
            if g.n_detections >= 2:
                graphs.append((g, sorted(idx, key=lambda i: rows[i].t)))
        return problem, bias_vars, offset_vars, graphs, track_issues

    for s in site.sensors:
        if s.type in BEARING_TYPES and s.id not in reference and counts.get(s.id, 0) == 0:
            issues.append(SmoothingIssue("no detections associated to any track: bias not estimated", sensor=s.id))
    out_rows = list(rows)
    active = list(per)
    for round_ in range(max_rejection_rounds + 1):
        problem, bias_vars, offset_vars, graphs, track_issues = build(active)
        if not bias_vars:
            issues.append(SmoothingIssue("no sensor to calibrate"))
            return CalibrationResult({}, out_rows, issues + track_issues, False)
        res = problem.solve(max_iterations=max_iterations, time_limit_s=time_limit_s)
        if reject_mean_square is None or round_ == max_rejection_rounds:
            break
        # a track that fits badly (a ghost, or a wrong association) drags the biases: drop it, solve again
        sq: dict = defaultdict(float)
        n: dict = defaultdict(int)
        dims = {g.tag: g.model.dim for g in problem._groups}
        for tag, e, _ in problem.group_residuals(res.x):
            sq[tag[0]] += float(np.sum(e**2)) / dims[tag]
            n[tag[0]] += len(e)
        bad = [trk for trk in sq if sq[trk] / max(n[trk], 1) > reject_mean_square]
        if not bad or len(bad) == len(active):
            break
        for trk in bad:
            issues.append(SmoothingIssue(f"fits badly (mean square whitened residual {sq[trk] / n[trk]:.1f}): "
                                         "left out of the calibration", trk))
        active = [t for t in active if t not in bad]
    issues.extend(track_issues)
    if res.stop == "time_limit":
        issues.append(SmoothingIssue(f"time limit {time_limit_s:g} s reached; best estimate so far reported"))
    try:
        Pb = problem.marginals(res.x, list(bias_vars.values()))
        Po = problem.marginals(res.x, list(offset_vars.values())) if offset_vars else None
    except ValueError as exc:
        issues.append(SmoothingIssue(f"calibration covariance unavailable: {exc}"))
        Pb = np.full((len(bias_vars), 1, 1), np.nan)
        Po = np.full((len(offset_vars), 3, 3), np.nan) if offset_vars else None
    cal = {}
    for n, (sid, v) in enumerate(bias_vars.items()):
        b = float(problem.value(res.x, [v])[0, 0])
        off = sig_off = None
        if sid in offset_vars:
            k = list(offset_vars).index(sid)
            off = tuple(float(a) for a in problem.value(res.x, [offset_vars[sid]])[0])
            sig_off = tuple(float(a) for a in np.sqrt(np.diag(Po[k])))
        cal[sid] = SensorCalibration(sid, float(np.degrees(b)), float(np.degrees(np.sqrt(Pb[n, 0, 0]))),
                                     counts[sid], off, sig_off)
    for g, order in graphs:
        X = problem.value(res.x, g.snap_vars)
        for i, x in zip(order, X):
            extra = dict(rows[i].extra)
            extra["calibrated"] = True
            out_rows[i] = replace(rows[i], position=tuple(map(float, x[:3])), velocity=tuple(map(float, x[3:])),
                                  extra=extra)
    return CalibrationResult(cal, out_rows, issues, res.converged)


def corrected_site(site: Site, calibration: CalibrationResult | dict[str, SensorCalibration]) -> Site:
    """``site`` with each calibrated sensor's bias in ``extra["az_bias_deg"]`` (and sigma) and position corrected."""
    cal = calibration.sensors if isinstance(calibration, CalibrationResult) else calibration
    sensors = []
    for s in site.sensors:
        c = cal.get(s.id)
        if c is None:
            sensors.append(s)
            continue
        extra = dict(s.extra)
        extra["az_bias_deg"] = c.az_bias_deg
        extra["az_bias_sigma_deg"] = c.sigma_deg
        pos = s.position
        if c.offset_m is not None:
            pos = tuple(float(a + b) for a, b in zip(s.position, c.offset_m))
        sensors.append(replace(s, position=pos, extra=extra))
    return replace(site, sensors=tuple(sensors))


def apply_calibration(detections: Iterable[Detection], calibration: CalibrationResult | dict) -> list[Detection]:
    """Detections with each calibrated sensor's azimuth bias removed (compass degrees, wrapped to [0, 360)).

    Re-tracking the corrected detections and calibrating again refines the
    estimate when the bias was large enough to spoil the tracker's own
    associations (ghost intersections), see ``docs/smoothing.md``.
    """
    from droneshield.core.angles import wrap_deg_360

    cal = calibration.sensors if isinstance(calibration, CalibrationResult) else calibration
    out = []
    for d in detections:
        c = cal.get(d.sensor)
        if c is not None and d.az_deg is not None and np.isfinite(c.az_bias_deg):
            d = replace(d, az_deg=wrap_deg_360(d.az_deg - c.az_bias_deg))
        out.append(d)
    return out
