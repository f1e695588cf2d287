r"""Static ground emitter (the drone's remote controller, i.e. its pilot) from RF bearings.

What is estimated: one static 3-D ENU point :math:`p` (m). What constrains it:
every RF bearing attributed to the emitter, :math:`z = h(p) + w` through the
tracker's azimuth (or az/el) model with the velocity fixed at zero, with a
robust kernel; and, because azimuth-only bearings say nothing about height,
a prior on the height (``ground_alt_m``, ``sigma_alt_m``: the pilot stands on
the ground). Initialised by the linear least-squares intersection of the
bearing lines in the horizontal plane. Reported: position, 3x3 covariance and
the horizontal 1-sigma error ellipse (semi-axes in m, orientation of the
major axis as a compass bearing in degrees).
"""
from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from droneshield.core.types import Detection, Site

from ..measurements import measurement_for
from .batch import SmoothingIssue
from .engine import LeastSquaresProblem

__all__ = ["EmitterEstimate", "error_ellipse", "locate_emitter"]


@dataclass(frozen=True)
class EmitterEstimate:
    """Emitter ENU position (m), covariance (3, 3) m^2, horizontal 1-sigma ellipse, fit summary."""

    position: tuple
    covariance: np.ndarray
    semi_major_m: float
    semi_minor_m: float
    major_bearing_deg: float
    n_bearings: int
    sensors: tuple
    issues: list[SmoothingIssue] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"position": list(self.position), "covariance": self.covariance.tolist(),
                "ellipse_1sigma": {"semi_major_m": self.semi_major_m, "semi_minor_m": self.semi_minor_m,
                                   "major_bearing_deg": self.major_bearing_deg},
                "n_bearings": self.n_bearings, "sensors": list(self.sensors)}


def error_ellipse(cov_en: np.ndarray) -> tuple:
    """1-sigma ellipse of a 2x2 (east, north) covariance: (semi_major_m, semi_minor_m, major_bearing_deg)."""
    w, V = np.linalg.eigh(0.5 * (cov_en + cov_en.T))
    w = np.maximum(w, 0.0)
    major = V[:, 1]
    bearing = float(np.degrees(np.arctan2(major[0], major[1])) % 180.0)
    return float(np.sqrt(w[1])), float(np.sqrt(w[0])), bearing


def _intersect(sensor_pos: np.ndarray, az_rad: np.ndarray) -> np.ndarray | None:
    """Least-squares intersection of horizontal bearing lines; None when they are (nearly) parallel."""
    u = np.stack([np.sin(az_rad), np.cos(az_rad)], axis=1)
    nrm = np.stack([u[:, 1], -u[:, 0]], axis=1)  # normal of each line
    A = nrm
    b = np.einsum("ni,ni->n", nrm, sensor_pos[:, :2])
    M = A.T @ A
    if np.linalg.cond(M) > 1e8:
        return None
    return np.linalg.solve(M, A.T @ b)


def locate_emitter(
    site: Site,
    detections: Iterable[Detection],
    ground_alt_m: float = 0.0,
    sigma_alt_m: float = 5.0,
    kernel: str = "huber",
    max_iterations: int = 50,
    time_limit_s: float = 10.0,
) -> EmitterEstimate:
    """Locate one static emitter from its RF detections (ENU m; bearings deg in the detections).

    Raises ValueError with a clear message when no position can be formed
    (fewer than two sensors, or all bearings parallel); bad detections are
    skipped with an issue each.
    """
    sensors = site.sensors_by_id()
    issues: list[SmoothingIssue] = []
    groups = defaultdict(list)
    for d in detections:
        s = sensors.get(d.sensor)
        if s is None:
            issues.append(SmoothingIssue("unknown sensor", detection=d.id, sensor=d.sensor))
            continue
        if s.type != "rf":
            issues.append(SmoothingIssue(f"{s.type} detection ignored: the emitter is located from RF bearings",
                                         detection=d.id, sensor=d.sensor))
            continue
        groups[d.sensor].append(d)
    problem = LeastSquaresProblem()
    built = []
    for sid, dets in groups.items():
        good = []
        for d in dets:
            try:
                measurement_for(sensors[sid], [d])
                good.append(d)
            except ValueError as exc:
                issues.append(SmoothingIssue(str(exc), detection=d.id, sensor=sid))
        if good:
            model, z = measurement_for(sensors[sid], good)
            built.append((sid, model, z))
    if len(built) < 2:
        raise ValueError(f"emitter: bearings from at least two RF sensors are needed, got {len(built)}")
    pos = np.concatenate([np.broadcast_to(sensors[sid].position_array, (len(z), 3)) for sid, _, z in built])
    az = np.concatenate([z[:, 0] for _, _, z in built])
    p0 = _intersect(pos, az)
    if p0 is None:
        raise ValueError("emitter: degenerate geometry, all bearings are parallel")
    v = problem.add_variables(np.array([[p0[0], p0[1], ground_alt_m]]))
    problem.add_prior(v, [[0.0, 0.0, ground_alt_m]], np.diag([1e12, 1e12, sigma_alt_m**2])[None])
    for sid, model, z in built:
        problem.add_measurements(model, z, np.full(len(z), v[0]), kernel=kernel, point=True, tag=sid)
    res = problem.solve(max_iterations=max_iterations, time_limit_s=time_limit_s)
    P = problem.marginals(res.x, v)[0]
    x = problem.value(res.x, v)[0]
    a, b, brg = error_ellipse(P[:2, :2])
    return EmitterEstimate(tuple(map(float, x)), P, a, b, brg, int(sum(len(z) for _, _, z in built)),
                           tuple(sid for sid, _, _ in built), issues)
