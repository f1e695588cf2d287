"""Factor-graph smoothing and self-calibration with GTSAM (issue 4).

Frame and units: ENU metres about the site origin, m/s, seconds; angles in
degrees at the API, radians inside the factors.

* :func:`smooth_tracks` / :func:`smooth_track` — per-track batch smoothing of a
  recorded ``tracks.jsonl`` against the detections it used (:mod:`.batch`).
* :class:`FixedLagSmoother` — online fixed-lag smoothing (:mod:`.fixed_lag`).
* :func:`calibrate_sensors` — per-sensor azimuth bias / position error (:mod:`.calibration`).
* :func:`locate_emitter` — static pilot emitter from RF bearings (:mod:`.emitter`).
* :func:`rts_smooth_tracks` — the Rauch–Tung–Striebel baseline (:mod:`.rts`).
* :class:`VerticalOUVelocity` — the smoother's default flight model: CV horizontally, a climb rate that
  reverts to level flight (:mod:`.flight_models`).
* smoothing-time re-association of contested scans, on by default in :func:`smooth_tracks`
  (:mod:`.reassociation`), after smoothing-time gating of each track's own detections (:mod:`.gating`).
"""
from .batch import (
    DEFAULT_Q_SEGMENT_S,
    DEFAULT_REASSOCIATE,
    ScaledMotion,
    SmoothedTrack,
    SmoothingIssue,
    SmoothingReport,
    StepScaledMotion,
    cv_motion,
    default_motion,
    log_evidence,
    smooth_track,
    smooth_tracks,
)
from .calibration import (
    CalibrationResult,
    SensorCalibration,
    apply_calibration,
    calibrate_sensors,
    corrected_site,
)
from .emitter import EmitterEstimate, error_ellipse, locate_emitter
from .engine import LeastSquaresProblem
from .flight_models import VerticalOUVelocity
from .gating import DEFAULT_GATE_PROBABILITY
from .fixed_lag import FixedLagSmoother
from .rts import rts_smooth, rts_smooth_tracks

__all__ = [
    "DEFAULT_GATE_PROBABILITY",
    "DEFAULT_Q_SEGMENT_S",
    "DEFAULT_REASSOCIATE",
    "CalibrationResult",
    "EmitterEstimate",
    "FixedLagSmoother",
    "LeastSquaresProblem",
    "ScaledMotion",
    "SensorCalibration",
    "SmoothedTrack",
    "SmoothingIssue",
    "SmoothingReport",
    "StepScaledMotion",
    "VerticalOUVelocity",
    "apply_calibration",
    "calibrate_sensors",
    "corrected_site",
    "cv_motion",
    "default_motion",
    "error_ellipse",
    "locate_emitter",
    "log_evidence",
    "rts_smooth",
    "rts_smooth_tracks",
    "smooth_track",
    "smooth_tracks",
]
