"""The streaming multi-target tracker.

Frame and units: ENU metres about the site origin, m/s, seconds; detections
as :class:`droneshield.core.types.Detection` (degrees), snapshots as
:class:`droneshield.core.types.TrackState` (6-D ENU state, 6x6 covariance).

Usage::

    tracker = Tracker(site, "tracker.yaml")          # or a dict / TrackerConfig / None
    for batch in stream:                              # any grouping, any order
        for snap in tracker.process(batch):           # confirmed tracks updated now
            ...
    tracker.flush()

Processing model
----------------
* Every detection is checked (NaN/inf, unknown sensor, impossible angles,
  missing fields, sigmas no sensor has, older than ``lag_s`` behind the
  stream time, duplicates); rejects are counted per reason in :attr:`Tracker.stats`.
* **Stream clock**: a scan more than ``lag_s`` ahead of the stream time waits
  until later arrivals contradict it (it runs when the stream reaches it, or is
  ``future`` beyond ``max_future_s``) or corroborate it (the stream time jumps
  over a silence); an outlier at the head of the stream sets only a provisional
  clock (:meth:`Tracker._schedule`). ``drain()`` runs what waits at the end.
* Accepted detections are grouped into *scans* (one sensor, one time within
  ``scan_tolerance_s``) and processed in time order, each at its own time:
  all tracks are predicted to the scan time at once, gated (coarse k-d tree
  gate then chi-square gate), associated jointly (GNN or JPDA per cluster),
  updated in one batched filter call, scored, confirmed or deleted; then the
  initiator gets the unassociated detections.
* **Out-of-sequence** detections (older than the last processed scan but
  within ``lag_s``) are used: the tracker keeps checkpoints of its whole state
  every ``checkpoint_interval_s`` of stream time and the scans of the last
  ``lag_s`` (bounded), restores the last checkpoint before the late scan and
  replays the buffered scans in time order. The result is identical to having
  received the detections in order; only snapshots of updates made by the
  new batch's detections are returned.
* Memory is bounded: per-track state is a fixed number of array rows,
  deleted tracks are removed, the checkpoint and scan buffers hold only the
  lag window, the duplicate memory only ``duplicate_window_s``.
"""
from __future__ import annotations

import bisect
import copy
import math
import time
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from droneshield.core.types import Detection, Site, TrackState

from .association import Assignment, AssociationProblem, association_marginals_bp, chi2_gate, coarse_gate_pairs
from .config import TrackerConfig, load_tracker_config, resolve
from .filters import nis_logdet
from .initiation import NewTrack, single_point, single_points
from .measurements import range_beyond_sensor
from .scoring import (
    CONFIRMED,
    DELETED,
    STATUS_NAMES,
    TENTATIVE,
    ScoreRules,
    record_opportunity,
)

__all__ = ["REJECT_REASONS", "Tracker", "track_file"]

REJECT_REASONS = (
    "invalid",
    "nan",
    "unknown_sensor",
    "missing_field",
    "angle_out_of_range",
    "range_out_of_range",
    "sigma_out_of_range",
    "too_old",
    "future",
    "duplicate",
    "stale",
    "clutter_flood",
)

_REQUIRED = {"rf": ("az_deg",), "acoustic": ("az_deg",), "radar": ("az_deg", "range_m"), "camera": ("bbox",), "adsb": ()}
# Scans that may wait for the stream's clock at once (Tracker._schedule); beyond, the
# earliest-arrived is rejected as "future".
_MAX_WAITING_SCANS = 256
# Sensor types whose single report fixes a 3-D point (range or position measured).
_LOCALISING = ("radar", "adsb")
_NUMERIC = ("t", "confidence", "az_deg", "el_deg", "range_m", "lat", "lon", "alt_m",
            "sigma_az_deg", "sigma_el_deg", "sigma_range_m", "sigma_px", "sigma_pos_m")
# A report's own sigma must be one a sensor can have: (smallest, largest); None = 10x the sensor's
# max_range_m. Below the floor (0.36 arcsec, 1 mm, 1/1000 px) no counter-drone sensor measures, and
# the report would pin every track that gates it (a 1e-300 sigma makes its noise covariance 0 in
# floating point); above the ceiling the report carries no information about the angle or position.
_SIGMA_BOUNDS = {"sigma_az_deg": (1e-4, 180.0), "sigma_el_deg": (1e-4, 90.0), "sigma_range_m": (1e-3, None),
                 "sigma_px": (1e-3, 1e5), "sigma_pos_m": (1e-3, None)}


@dataclass
class _Scan:
    """Detections of one sensor at one time (sorted canonically); ``waited``: it waited for the
    stream's clock (Tracker._schedule)."""

    t: float
    sensor: str
    dets: list[Detection]
    new: bool = True
    waited: bool = False

    @property
    def key(self):
        return (self.t, self.sensor)


class _Estimator:
    """Adapter between the tracker's column store and a (filter, motion) pair or an IMM.

    Plain filters keep columns ``x`` (N, d) and ``P`` (N, d, d). An IMM (the
    ``"imm"`` motion, a :class:`~droneshield.tracking.motion.ModeSet`) keeps
    ``x`` (N, M, d), ``P`` (N, M, d, d) and ``mu`` (N, M) and runs through
    :mod:`droneshield.tracking.imm`.
    """

    def __init__(self, motion, filt):
        self.motion, self.filter = motion, filt
        self.imm = None
        if hasattr(motion, "n_modes") and hasattr(motion, "models"):
            from . import imm as imm_mod

            self.imm = imm_mod.IMM(motion, filt)
        self.d = int(motion.state_dim)

    # state columns --------------------------------------------------------
    def columns(self) -> tuple:
        return ("x", "P", "mu") if self.imm is not None else ("x", "P")

    def init(self, x6: np.ndarray, P6: np.ndarray) -> dict[str, np.ndarray]:
        k, d = len(x6), self.d
        x = np.zeros((k, d))
        P = np.zeros((k, d, d))
        x[:, :6] = x6
        P[:, :6, :6] = P6
        if d > 6:  # extra components (acceleration) start at zero with a wide prior
            P[:, 6:, 6:] = np.eye(d - 6) * 25.0
        if self.imm is None:
            return {"x": x, "P": P}
        st = self.imm.init(x, P)
        return {"x": st.x, "P": st.P, "mu": st.mu}

    def _imm_state(self, cols):
        return self.imm.state_type(cols["x"], cols["P"], cols["mu"])

    def predict(self, cols, dt, vertical_scale=None):
        """Predicted columns over ``dt`` (n,) s; ``vertical_scale`` (n,): each track's factor
        on every mode's up-axis process noise (None: 1, the models as given)."""
        scaled = vertical_scale is not None and np.any(vertical_scale != 1.0)
        if self.imm is None:
            x, P = self.filter.predict(self.motion, cols["x"], cols["P"], dt)
            if scaled:
                self._scale_vertical_noise(P, self.motion, dt, vertical_scale)
            return {"x": x, "P": P}
        st = self.imm.predict(self._imm_state(cols), dt)
        if scaled:
            for j, model in enumerate(self.imm.modes.models):
                self._scale_vertical_noise(st.P[:, j], model, dt, vertical_scale)
        return {"x": st.x, "P": st.P, "mu": st.mu}

    @staticmethod
    def _scale_vertical_noise(P, model, dt, scale):
        """In place on the freshly predicted ``P`` (n, d, d): ``F P F^T + Q`` ->
        ``F P F^T + Q + (s - 1) Q_up``, with ``Q_up`` the model's up-axis block of ``Q``
        (height, vertical velocity, vertical acceleration: components 2, 5, 8). Every
        model here has an up axis independent of the horizontal ones, so the result is the
        prediction under that axis' density times ``s`` (positive semi-definite for s > 0)."""
        dt = np.broadcast_to(np.asarray(dt, float), (len(P),))
        Q = np.asarray(model.process_noise(dt))
        P[:, 2::3, 2::3] += (scale - 1.0)[:, None, None] * Q[:, 2::3, 2::3]

    def mean_cov(self, cols):
        """Combined 6-D mean (n, 6) and covariance (n, 6, 6)."""
        if self.imm is None:
            return cols["x"][:, :6], cols["P"][:, :6, :6]
        x, P = self.imm.combine(self._imm_state(cols))
        return x[:, :6], P[:, :6, :6]

    def innovation(self, cols, meas, z):
        if self.imm is None:
            return self.filter.innovation(meas, cols["x"], cols["P"], z)
        return self.imm.innovation(meas, self._imm_state(cols), z)

    def mode_innovations(self, cols, meas, z):
        """Mode-matched innovations ``y`` (n, M, dim), ``S`` (n, M, dim, dim) and the log
        predicted mode probabilities (n, M) of rows ``cols`` against ``z`` (n, dim); M = 1
        without an IMM. ``meas`` has one row per track (or a single row for all)."""
        if self.imm is None:
            y, S = self.filter.innovation(meas, cols["x"], cols["P"], z)
            return y[:, None], S[:, None], np.zeros((len(y), 1))
        x, P = cols["x"], cols["P"]
        n, M, d = x.shape
        z = np.asarray(z, float)
        rows = meas if getattr(meas, "n_rows", 1) == 1 else meas.take(np.repeat(np.arange(n), M))
        y, S = self.filter.innovation(rows, x.reshape(n * M, d), P.reshape(n * M, d, d), np.repeat(z, M, axis=0))
        dim = y.shape[-1]
        logc = np.log(np.maximum(cols["mu"], 1e-300))
        return y.reshape(n, M, dim), S.reshape(n, M, dim, dim), logc

    def refine_pair_innovations(self, pred, pt, pdet, meas_all, z_all, y, S, skip=None, max_nis=None):
        """The filter's ``refine_innovation`` of the mode-matched pair innovations ``y``
        (P, M, dim), ``S`` (P, M, dim, dim) of tracks ``pt`` and reports ``pdet``; the
        pairs the filter would not iterate, those where ``skip`` (P,) is true and the
        pair-modes whose NIS under ``y``, ``S`` exceeds ``max_nis`` are returned
        unchanged (a filter without ``refine_innovation`` changes nothing)."""
        refine = getattr(self.filter, "refine_innovation", None)
        diffuse_rows = getattr(self.filter, "diffuse_rows", None)
        if refine is None or diffuse_rows is None or not getattr(self.filter, "laplace_likelihood", False) or not len(pt):
            return y, S
        n_pairs, M, dim = y.shape
        diffuse = np.zeros(n_pairs * M, bool)
        diffuse[diffuse_rows(meas_all, S.reshape(-1, dim, dim))] = True
        diffuse = diffuse.reshape(n_pairs, M)
        if skip is not None:
            diffuse &= ~np.asarray(skip, bool)[:, None]
        pair, mode = np.nonzero(diffuse)
        if max_nis is not None and len(pair):
            keep = nis_logdet(y[pair, mode], S[pair, mode])[0] <= max_nis
            pair, mode = pair[keep], mode[keep]
        if not len(pair):
            return y, S
        x = pred["x"][pt[pair]]
        P = pred["P"][pt[pair]]
        if self.imm is not None:
            x, P = x[np.arange(len(pair)), mode], P[np.arange(len(pair)), mode]
        meas = meas_all.take(pdet[pair]) if getattr(meas_all, "n_rows", 1) > 1 else meas_all
        yr, Sr = refine(meas, x, P, z_all[pdet[pair]], y[pair, mode], S[pair, mode])
        y, S = y.copy(), S.copy()
        y[pair, mode], S[pair, mode] = yr, Sr
        return y, S

    def update(self, cols, meas, z, one_step=None):
        """Updated columns and the log-likelihood (n,) of each row's measurement.

        ``one_step`` (n,) bool: rows that get the filter's one-step update even where it
        would iterate (a filter with ``iterate_spread_rad``; see Tracker._scan_update).
        """
        if one_step is not None and np.any(one_step) and getattr(self.filter, "iterate_spread_rad", None) is not None:
            out, ll = {}, np.zeros(len(one_step))
            saved = self.filter.iterate_spread_rad
            for sel, it in ((~one_step, saved), (one_step, None)):
                idx = np.flatnonzero(sel)
                if not len(idx):
                    continue
                self.filter.iterate_spread_rad = it
                try:
                    sub, l_sub = self.update({k: v[idx] for k, v in cols.items()}, meas.take(idx), z[idx])
                finally:
                    self.filter.iterate_spread_rad = saved
                for k, v in sub.items():
                    out.setdefault(k, np.zeros((len(one_step),) + v.shape[1:]))[idx] = v
                ll[idx] = l_sub
            return out, ll
        if self.imm is None:
            r = self.filter.update(meas, cols["x"], cols["P"], z)
            return {"x": r.x, "P": r.P}, r.log_likelihood
        st, ll = self.imm.update(meas, self._imm_state(cols), z)
        return {"x": st.x, "P": st.P, "mu": st.mu}, ll


# Pairs whose prior-linearised NIS exceeds this many gates (chi-square at gate_probability)
# are not refined at their posterior mode (Tracker._gate).
_REFINE_GATE_FACTOR = 3.0

def _take(cols: dict[str, np.ndarray], idx) -> dict[str, np.ndarray]:
    return {k: v[idx] for k, v in cols.items()}


def _imm_hypothesis_mixture(xs: np.ndarray, Ps: np.ndarray, mus: np.ndarray, w: np.ndarray, owner: np.ndarray, n: int):
    """IMM states (k, M, d), (k, M, d, d) with mode probabilities ``mus`` (k, M) of k
    association hypotheses of weights ``w`` (k,), merged into n tracks by ``owner``.

    p(h, j | Z) = w_h mu_h[j]: the merged mode probabilities are its sums over each
    track's hypotheses, and mode j's state is the moment-matched mixture with the
    weights p(h | j, Z) (Blom & Bloem 2000, IMM-PDA). Returns mean (n, M, d), covariance
    (n, M, d, d) and mode probabilities (n, M)."""
    W = w[:, None] * mus
    mean = np.empty((n,) + xs.shape[1:])
    cov = np.empty((n,) + Ps.shape[1:])
    for j in range(mus.shape[1]):
        mean[:, j], cov[:, j] = _gauss_mixture(xs[:, j], Ps[:, j], np.maximum(W[:, j], 1e-300), owner, n)
    m = np.zeros((n, mus.shape[1]))
    np.add.at(m, owner, W)
    return mean, cov, m / m.sum(1, keepdims=True)


def _gauss_mixture(xs: np.ndarray, Ps: np.ndarray, w: np.ndarray, owner: np.ndarray, n: int):
    """Moment-matched merge of weighted components (k, ...) into n groups by ``owner``."""
    tot = np.bincount(owner, weights=w, minlength=n)
    wn = w / tot[owner]
    flat = xs.reshape(len(xs), -1)
    # Group sums by sorting the components by owner (np.add.at is slow on wide rows);
    # reduceat needs every group to hold a component (each track's miss term does).
    order = np.argsort(owner, kind="stable")
    starts = np.searchsorted(owner[order], np.arange(n))
    dense = n > 0 and bool(np.all(np.bincount(owner, minlength=n) > 0))

    def group_sum(a):
        if dense:
            return np.add.reduceat(a[order], starts, axis=0)
        out = np.zeros((n,) + a.shape[1:])
        np.add.at(out, owner, a)
        return out

    mean = group_sum(wn[:, None] * flat).reshape((n,) + xs.shape[1:])
    dx = xs - mean[owner]
    spread = dx[..., :, None] * dx[..., None, :]
    Pm = group_sum(wn.reshape((-1,) + (1,) * (Ps.ndim - 1)) * (Ps + spread))
    return mean, 0.5 * (Pm + np.swapaxes(Pm, -1, -2))


class Tracker:
    """Streaming multi-sensor multi-target tracker (see the module docstring).

    ``Tracker(site, config=None, **overrides)``: ``config`` a dict, a YAML/JSON
    path or a :class:`TrackerConfig`; keyword overrides replace config keys,
    and components may be passed as objects (``motion=``, ``filter=``,
    ``associator=``, ``initiator=``).
    """

    def __init__(self, site: Site, config: Any = None, **overrides):
        self.site = site
        self.config: TrackerConfig = load_tracker_config(config, **overrides)
        cfg = self.config
        self._sensors = site.sensors_by_id()
        self._sensor_index = {sid: i for i, sid in enumerate(site.sensor_ids)}
        self._sensor_pos = np.array([s.position for s in site.sensors], float).reshape(-1, 3)
        self._sensor_range = np.array([s.max_range_m for s in site.sensors], float)
        self._n_sensors = len(site.sensors)
        # Cameras: the span posterior of each track's object (Tracker._camera_visibility).
        cd = cfg.camera_detectability
        self._cam_slot = {i: k for k, i in enumerate(i for i, s in enumerate(site.sensors) if s.type == "camera")}
        self._cam_model = {site.sensors[i].id: site.sensors[i].camera_model() for i in self._cam_slot}
        self._n_cams = len(self._cam_slot) if cd["enabled"] else 0
        self._span_log_m = np.linspace(np.log(float(cd["span_min_m"])), np.log(float(cd["span_max_m"])), int(cd["bins"]))
        passive = [i for i, s in enumerate(site.sensors) if s.type not in _LOCALISING]
        self._passive_bits = sum(1 << i for i in passive)
        self._n_passive = len(passive)
        self._radar_bits = sum(1 << i for i, s in enumerate(site.sensors) if s.type == "radar")
        self._radar_idx = np.array([i for i, s in enumerate(site.sensors) if s.type == "radar"], np.int64)
        self._last_scan_t = np.full(len(site.sensors), -np.inf)  # time of each sensor's latest scan (s)
        self._localising_bits = sum(1 << i for i, s in enumerate(site.sensors) if s.type in _LOCALISING)
        # Sensors whose visibility of a target is the target's (config.shared_visibility): those of
        # the listed types, except acoustic arrays whose site entry does not state their reach
        # (pd_half_range_m): an array's max_range_m is where it may still report, not where it
        # hears a drone (that depends on the ambient noise), so its misses of a drone it never
        # heard say nothing unless the reach is stated.
        self._shares = np.array([s.type in cfg.shared_visibility and (s.type != "acoustic" or s.pd_half_range_m is not None)
                                 for s in site.sensors], bool)
        self._share_type_bits = {typ: sum(1 << i for i, s in enumerate(site.sensors) if s.type == typ and self._shares[i])
                           for typ in {s.type for s in site.sensors}}
        # Sensors whose reports carry height information (elevation, range or position).
        self._height_bits = sum(1 << i for i, s in enumerate(site.sensors)
                                if s.type in ("radar", "adsb", "camera") or s.measures_elevation)
        if self._n_sensors > 64:
            raise ValueError(f"the tracker supports at most 64 sensors per site, got {self._n_sensors}")
        self.motion = resolve("motion", cfg.motion)
        self.filter = resolve("filter", cfg.filter)
        self.associator = resolve("associator", cfg.associator)
        # Reports of sensors that measure no range, on tracks a range-measuring sensor
        # locates: associated softly (see _associate).
        self._located_associator = (resolve("associator", cfg.located_bearings)
                                    if cfg.located_bearings not in (None, False) else None)
        # ... and on tracks no range-measuring sensor has detected (see _associate).
        self._passive_associator = (resolve("associator", cfg.passive_bearings)
                                    if cfg.passive_bearings not in (None, False) else None)
        self._est = _Estimator(self.motion, self.filter)
        # The IMM mode of largest process noise over 1 s (the manoeuvre mode), which the
        # formation pseudo-measurement leaves free (see _formation_velocity).
        self._free_mode = -1
        if self._est.imm is not None:
            q = [np.trace(np.asarray(m.process_noise(np.ones(1)))[0]) for m in self.motion.models]
            self._free_mode = int(np.argmax(q))
        self._clutter = {sid: self._clutter_density(s) for sid, s in self._sensors.items()}
        init = cfg.initiator
        if isinstance(init, (str, dict)):
            spec = {"name": init} if isinstance(init, str) else dict(init)
            params = {**cfg.init, **{k: v for k, v in spec.items() if k != "name"}}
            self.initiator = resolve("initiator", {"name": spec["name"], **params})
        else:
            self.initiator = init
        if hasattr(self.initiator, "bind"):
            self.initiator.bind(site, self._clutter)
        import inspect

        try:
            self._initiator_takes_held = "held" in inspect.signature(self.initiator.propose).parameters
        except (TypeError, ValueError):
            self._initiator_takes_held = False
        self.rules = ScoreRules.from_config(cfg.confirm, cfg.delete)
        # Distinct passive sensors whose bearings locate a track (init.min_sensors, fewer
        # when the site has fewer, never one), and the horizontal sigma (m) below which its
        # covariance locates it (confirm.max_position_sigma_m, else the deletion bound).
        self._passive_need = max(min(int(cfg.init["min_sensors"]), self._n_passive), 2)
        sig_c = cfg.confirm["max_position_sigma_m"]
        self._confirm_sigma_m = float(self.rules.max_position_sigma_m if sig_c is None else sig_c)
        # Sensors of the shared_visibility types, whose runs of misses can reject a track (_unseen).
        self._shared_idx = np.flatnonzero(self._shares).astype(np.int64)
        self._shared_bits = np.uint64(sum(1 << int(i) for i in self._shared_idx))
        self._cols = self._empty_columns()
        self._next_id = 0
        # Scans whose cohort registration was held for the next one (Tracker._cohort_velocity).
        self._holds: dict[int, tuple] = {}
        self._next_hold = 0
        self._now = -math.inf  # newest scan time processed
        self._last_key = None
        # Scans ahead of the stream time by more than lag_s wait here until the stream's clock
        # is seen to be there (Tracker._schedule): _pending until corroborated or contradicted,
        # then _held (contradicted, within max_future_s) until the stream time reaches them.
        self._pending: list[_Scan] = []
        self._held: list[_Scan] = []
        self._rivals: list[_Scan] = []  # scans far from a provisional clock (Tracker._start)
        self._firm = False  # the stream time has been confirmed by a second scan
        self._provisional = 0  # detections run under a provisional clock
        self._scans: list[_Scan] = []  # scans of the lag window, sorted by key
        self._checkpoints: deque = deque()  # (key, state) taken before processing the scan with that key
        self._last_checkpoint_t = -math.inf
        self._seen: dict[Any, float] = {}
        self._seen_order: deque = deque()
        self._emit: list | None = None
        self._timings: deque = deque(maxlen=int(cfg.timing_window))
        self.stats: dict[str, Any] = {r: 0 for r in REJECT_REASONS}
        self.stats.update(
            {"detections": 0, "accepted": 0, "scans": 0, "out_of_sequence": 0, "replays": 0, "replayed_scans": 0,
             "tracks_started": 0, "tracks_confirmed": 0, "tracks_deleted": 0, "initiation_errors": 0,
             "merged": 0, "rp_merged": 0, "rp_duplicates": 0, "deleted_misses": 0, "deleted_coast": 0, "deleted_score": 0, "deleted_outside": 0,
             "deleted_vague": 0, "deleted_unseen": 0, "dropped_unseen": 0, "gated_not_initiated": 0, "group_velocity_prior": 0,
             "formation_updates": 0, "cohort_velocity": 0, "cohort_ambiguous": 0, "cohort_held": 0, "jittered_innovations": 0, "rejected_births": 0,
             "waited_scans": 0, "clock_jumps": 0, "clock_restarts": 0}
        )
        # Counts of what processing scans did (tracks started, confirmed, deleted, ...) roll back
        # with the state on a replay, so that they count each scan once; counts of arrivals,
        # rejections at the door and replays themselves do not.
        meta = (set(REJECT_REASONS) - {"clutter_flood"}) | {"detections", "accepted", "out_of_sequence", "replays",
                                                             "replayed_scans", "waited_scans", "clock_jumps", "clock_restarts"}
        self._event_stats = tuple(k for k in self.stats if k not in meta)
        self._initial_state = self._state()  # what a clock restart goes back to (Tracker._restart)
        self._reset_checkpoints()

    # ------------------------------------------------------------------ setup
    def _clutter_density(self, s) -> float:
        """False alarms per scan per unit measurement volume (rad, m, px) of sensor ``s``."""
        if s.type == "camera" and s.intrinsics is not None:
            vol = float(s.intrinsics.width * s.intrinsics.height)
        elif s.type == "adsb":
            vol = (2.0 * s.max_range_m) ** 3
        else:
            vol = 2.0 * np.pi * (np.pi if s.measures_elevation else 1.0) * (s.max_range_m if s.type == "radar" else 1.0)
        return max(float(s.clutter_per_scan) / vol, float(self.config.clutter_density_floor) / vol)

    def _empty_columns(self) -> dict[str, np.ndarray]:
        cols = self._est.init(np.zeros((0, 6)), np.zeros((0, 6, 6)))
        cols.update(
            id=np.zeros(0, np.int64), t=np.zeros(0), status=np.zeros(0, np.int8), llr=np.zeros(0),
            llr_max=np.zeros(0), hist=np.zeros(0, np.uint64), n_opp=np.zeros(0, np.int64),
            misses=np.zeros(0, np.int64), group=np.zeros(0, np.int64), born=np.zeros(0), t_hit=np.zeros(0),
            smask=np.zeros(0, np.uint64), smiss=np.zeros((0, self._n_sensors), np.int64),
            mrun=np.zeros((0, self._n_sensors)),
            n_loc=np.zeros(0, np.int64), rmask=np.zeros(0, np.uint64), var0=np.zeros(0),
            p0=np.zeros((0, 3)), R0=np.zeros((0, 3, 3)), hold=np.zeros(0, np.int64),
            t_hgt=np.zeros(0), log_qv=np.zeros(0), dz_sum=np.zeros(0), dz_var=np.zeros(0),
            span_lw=np.zeros((0, self._n_cams, len(self._span_log_m))),
            icao=np.zeros(0, np.int64),
        )
        return cols

    # ------------------------------------------------------------------ public API
    @property
    def n_tracks(self) -> int:
        """Live (tentative + confirmed) tracks held."""
        return len(self._cols["id"])

    def process(self, detections: Iterable[Detection] | Detection | dict) -> list[TrackState]:
        """Process one batch of detections (any order); returns snapshots of confirmed
        tracks updated by it (and a ``deleted`` record for each confirmed track deleted).

        ``detections``: :class:`Detection` objects, or dicts in the ``detections.jsonl``
        form (checked by the formats reader; one with a problem is counted ``invalid``;
        one without an ``id`` gets its running number among the tracker's detections); a
        single detection or dict is a batch of one."""
        if isinstance(detections, (Detection, dict)):
            detections = [detections]
        accepted = self._validate(list(detections))
        if not accepted:
            return []
        # A batch spanning a silence longer than lag_s arrives, for the stream clock, as its
        # parts in time order: the part after the silence is a new arrival, not a contradiction.
        out: list[TrackState] = []
        for part in self._parts(self._group(accepted)):
            out += self._run(self._schedule(part))
        return out

    def _parts(self, scans: list[_Scan]) -> list[list[_Scan]]:
        """``scans`` (in time order, as :meth:`_group` returns them) cut where consecutive scans
        are more than ``lag_s`` apart."""
        lag = float(self.config.lag_s)
        parts: list[list[_Scan]] = []
        for x in scans:
            if parts and x.t - parts[-1][-1].t <= lag:
                parts[-1].append(x)
            else:
                parts.append([x])
        return parts

    def _run(self, scans: list[_Scan]) -> list[TrackState]:
        if not scans:
            return []
        emit: list = []
        self._emit = emit
        first = scans[0].key
        if self._last_key is not None and first <= self._last_key:
            self.stats["out_of_sequence"] += sum(1 for s in scans if s.key <= self._last_key)
            self._replay_from(first, scans)
        else:
            for s in scans:
                self._insert_scan(s)
                self._run_scan(s)
        self._emit = None
        self._prune_buffers()
        return emit

    def tracks(self, status: str = "confirmed", t_s: float | None = None) -> list[TrackState]:
        """Current snapshots of tracks with ``status`` ("tentative", "confirmed" or "all"),
        at their last update time or, if ``t_s`` is given, predicted to ``t_s`` (s)."""
        c = self._cols
        sel = self._rows_with_status(status)
        if len(sel) == 0:
            return []
        cols = _take(c, sel)
        if t_s is not None:
            pred = self._est.predict({k: cols[k] for k in self._est.columns()}, np.maximum(t_s - cols["t"], 0.0),
                                     self._vertical_scale(cols))
            self._revert_unobserved_height(pred, np.maximum(t_s - cols["t"], 0.0), cols["smask"])
            cols.update(pred)
            cols["t"] = np.full(len(sel), float(t_s))
        return self._snapshots(cols, np.arange(len(sel)), None)

    def _rows_with_status(self, status: str) -> np.ndarray:
        """Column-store rows of the tracks with ``status`` ("tentative", "confirmed" or "all")."""
        if status == "all":
            return np.arange(len(self._cols["id"]))
        return np.flatnonzero(self._cols["status"] == STATUS_NAMES.index(status))

    def mode_probabilities(self, status: str = "confirmed") -> dict[Any, dict[str, float]]:
        """Each track's motion-mode probabilities at its last update: ``{track id: {mode name: p}}``.

        ``status`` as in :meth:`tracks`. With the IMM (the default ``motion: imm``)
        the names are the mode set's (``cruise``, ``turn_left``, ...) and each
        track's probabilities sum to one; with a single motion model every track
        has that model's name at 1.0. Computed on request, not kept per snapshot.
        """
        c = self._cols
        sel = self._rows_with_status(status)
        ids = c["id"][sel].tolist()
        if self._est.imm is None:
            name = str(getattr(self._est.motion, "name", type(self._est.motion).__name__))
            return {i: {name: 1.0} for i in ids}
        names = tuple(self._est.imm.mode_names)
        mu = c["mu"][sel].tolist()
        return {i: dict(zip(names, m)) for i, m in zip(ids, mu)}

    def drain(self) -> list[TrackState]:
        """End of stream: runs the scans still waiting for the stream's clock (see :meth:`_schedule`)
        and returns the snapshots they emit. Waiting scans more than ``max_future_s`` ahead of the
        stream time are rejected as ``future``, and a provisional clock's rivals as ``future`` or
        ``too_old``; with no stream time yet, the longest run a clock could make runs."""
        if not self._firm and self._rivals:
            self._firm_up(self._now)
        arrived = self._pending + self._held
        self._pending, self._held = [], []
        if not arrived:
            return []
        waiting = sorted(arrived, key=lambda x: x.key)
        lag, fut = float(self.config.lag_s), float(self.config.max_future_s)
        if math.isfinite(self._now):
            lo, hi = -math.inf, self._now + fut
        else:  # nothing ran yet (so all pending, in arrival order): the clock of their longest run
            best = max(self._runs(arrived), key=len)  # the first of equals
            lo, hi = min(x.t for x in best) - lag, max(x.t for x in best) + fut
        for x in waiting:
            if x.t < lo:
                self._reject_scan(x, "too_old")
            elif x.t > hi:
                self._reject_scan(x, "future")
        return self._run([x for x in waiting if lo <= x.t <= hi])

    def flush(self) -> list[TrackState]:
        """End of stream: runs the scans still waiting (:meth:`drain`), frees the rollback buffers
        and returns the drained snapshots followed by the confirmed tracks' last snapshots."""
        drained = self.drain()
        self._scans.clear()
        self._checkpoints.clear()
        self._seen.clear()
        self._seen_order.clear()
        return drained + self.tracks("confirmed")

    def timing_summary(self) -> dict[str, float]:
        """Per-scan processing time (ms) over the recent ``timing_window`` scans."""
        if not self._timings:
            return {"scans": 0}
        a = np.asarray(self._timings) * 1e3
        return {"scans": len(a), "median_ms": float(np.median(a)), "p99_ms": float(np.percentile(a, 99)),
                "max_ms": float(a.max()), "mean_ms": float(a.mean())}

    # ------------------------------------------------------------------ validation
    def _reject(self, reason: str):
        self.stats[reason] += 1

    def _validate(self, dets: list[Detection]) -> list[Detection]:
        self.stats["detections"] += len(dets)
        cfg = self.config
        out = []
        first = self.stats["detections"] - len(dets)
        for k, d in enumerate(dets):
            if isinstance(d, dict):
                d = self._from_dict(d, first + k)
            d = self._with_enu_position(d)
            reason = self._check(d)
            if reason is None:
                t = float(d.t)
                # "future" is decided in _schedule: a report ahead of the stream time waits
                # until the stream's clock is seen to be there or not.
                if self._firm and t < self._now - cfg.lag_s:
                    reason = "too_old"
            if reason is None:
                keys = ((d.sensor, "id", _hashable(d.id)),
                        (d.sensor, "content", d.t, d.az_deg, d.el_deg, d.range_m, d.bbox, d.position, d.lat, d.lon))
                if any(k in self._seen for k in keys):
                    reason = "duplicate"
                else:
                    fix = self._fix_key(d)
                    if fix is not None and fix in self._seen:
                        reason = "stale"
                    else:
                        for k in keys if fix is None else (*keys, fix):
                            self._seen[k] = float(d.t)
                            self._seen_order.append((float(d.t), k))
            if reason is not None:
                self._reject(reason)
                continue
            out.append(d)
        self.stats["accepted"] += len(out)
        return out

    def _from_dict(self, d: dict, n: int):
        """A detection from its ``detections.jsonl`` object, or the dict itself (then ``invalid``)."""
        from droneshield.core.formats import FormatError, detection_from_dict

        try:
            return detection_from_dict(d, default_id=n, site=self.site, source="<process>", line=n + 1)
        except (FormatError, TypeError, ValueError):
            return d

    def _with_enu_position(self, d):
        """ADS-B reports given as lat/lon/alt get their ENU position about the site origin."""
        if not isinstance(d, Detection):
            return d
        from droneshield.core.frames import with_enu_position

        return with_enu_position(d, self.site, self._sensors)

    def _fix_key(self, d):
        """Key of a position report's fix, without its time (None: not checked for staleness).

        A feed of ADS-B state vectors (a row per second of each aircraft's last known
        values, as OpenSky serves them) repeats the last position until a new position
        message arrives: the repeat carries no new information and a wrong time, and taken as
        a fix it pulls the track back to where the aircraft was. The altitude comes in other
        messages than the position, so a held horizontal position often arrives with a
        fresh altitude. Two fixes of a moving aircraft at different times never have the
        same horizontal position to the last bit, so a report of an ``adsb`` sensor whose
        aircraft (``icao24``) and horizontal position (``lat``/``lon`` where given, else the
        ENU east/north) repeat one accepted within ``duplicate_window_s`` is rejected as
        ``stale`` (counted; ``reject_stale_fixes``). Its altitude, if fresh, is lost with it.
        """
        if not self.config.reject_stale_fixes:
            return None
        s = self._sensors.get(d.sensor)
        if s is None or s.type != "adsb":
            return None
        if d.lat is not None and d.lon is not None:
            where = ("ll", float(d.lat), float(d.lon))
        elif d.position is not None:
            where = ("en", float(d.position[0]), float(d.position[1]))
        else:
            return None
        return (d.sensor, "fix", _hashable(d.icao24), where)

    def _check(self, d) -> str | None:
        if not isinstance(d, Detection):
            return "invalid"
        for f in _NUMERIC:
            v = getattr(d, f)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                return "invalid"
            if not math.isfinite(v):
                return "nan"
        for f in ("bbox", "position"):
            v = getattr(d, f)
            if v is not None:
                try:
                    arr = np.asarray(v, float)
                except (TypeError, ValueError):
                    return "invalid"
                if arr.shape != ((4,) if f == "bbox" else (3,)):
                    return "invalid"
                if not np.all(np.isfinite(arr)):
                    return "nan"
        s = self._sensors.get(d.sensor)
        if s is None:
            return "unknown_sensor"
        for f in _REQUIRED.get(s.type, ()):
            if getattr(d, f) is None:
                return "missing_field"
        if s.type == "adsb" and d.position is None:  # the formats reader fills it from lat/lon
            return "missing_field"
        if s.type in ("rf", "acoustic", "radar") and s.measures_elevation and d.el_deg is None:
            return "missing_field"
        if d.az_deg is not None and not (-360.0 <= d.az_deg <= 720.0):
            return "angle_out_of_range"
        if d.el_deg is not None and not (-90.0 <= d.el_deg <= 90.0):
            return "angle_out_of_range"
        if d.range_m is not None and not (0.0 < d.range_m <= 10.0 * s.max_range_m):
            return "range_out_of_range"
        if s.type == "adsb" and d.position is not None and not (
                math.dist(tuple(map(float, d.position)), s.position) <= 10.0 * s.max_range_m):
            return "range_out_of_range"
        for f, (lo, hi) in _SIGMA_BOUNDS.items():
            v = getattr(d, f)
            if v is None:
                continue
            if v <= 0:
                return "invalid"
            if not (lo <= v <= (10.0 * s.max_range_m if hi is None else hi)):
                return "sigma_out_of_range"
        if d.bbox is not None:
            u0, v0, u1, v1 = (float(x) for x in d.bbox)
            if not (u1 >= u0 and v1 >= v0):
                return "invalid"
            k = s.intrinsics
            # The box's centre is a direction in the camera's view: beyond one image size off
            # the image it is no direction the camera can see.
            if k is not None and not (-k.width <= 0.5 * (u0 + u1) <= 2 * k.width and -k.height <= 0.5 * (v0 + v1) <= 2 * k.height):
                return "angle_out_of_range"
        return None

    def _group(self, dets: list[Detection]) -> list[_Scan]:
        tol = float(self.config.scan_tolerance_s)
        dets = sorted(dets, key=lambda d: (d.sensor, float(d.t)))
        scans: list[_Scan] = []
        for d in dets:
            last = scans[-1] if scans else None
            if last is not None and last.sensor == d.sensor and float(d.t) - last.t <= tol:
                last.dets.append(d)
            else:
                scans.append(_Scan(float(d.t), d.sensor, [d]))
        # Merge with already-buffered scans of the same sensor and time.
        merged: list[_Scan] = []
        for s in scans:
            old = self._find_scan(s)
            if old is not None:
                old.dets.extend(s.dets)
                old.new = True
                merged.append(old)
            else:
                merged.append(s)
        for s in merged:
            s.dets.sort(key=lambda d: (str(d.id), float(d.t)))
        merged.sort(key=lambda s: s.key)
        return merged

    def _find_scan(self, s: _Scan) -> _Scan | None:
        tol = float(self.config.scan_tolerance_s)
        i = bisect.bisect_left([x.key for x in self._scans], (s.t - tol, ""))
        while i < len(self._scans) and self._scans[i].t <= s.t + tol:
            if self._scans[i].sensor == s.sensor:
                return self._scans[i]
            i += 1
        return None

    # ------------------------------------------------------------------ stream time
    def _schedule(self, scans: list[_Scan]) -> list[_Scan]:
        """The scans to run now, in key order; the others wait.

        The stream time is the newest scan time processed. A scan more than ``lag_s`` ahead of
        it would move it that far at once, and everything other sensors report for the time in
        between would then be ``too_old``: one report with a clock error of +20 s would lose
        20 s of every other sensor's data. So such a scan waits (``_pending``) until the stream
        shows where its clock is (a batch's own scans carry the clock forward: one within
        ``lag_s`` of the stream time, or of a scan of the batch taken so, is in time; a batch
        spanning a silence over ``lag_s`` comes here as its parts in time order, :meth:`_parts`):

        * *contradicted*: another scan arrives within ``lag_s`` of the stream time (the stream
          goes on where it was). The waiting scans are kept (``_held``) and run when the stream
          time comes within ``lag_s`` of them, or are rejected as ``future`` if they lie more
          than ``max_future_s`` ahead;
        * *corroborated*: the scans that arrived since, none of them at the old time, make a run
          a clock could make (each within ``[previous - lag_s, previous + max_future_s]`` of
          the one before) of two scans, from two sensors where two or more sensors reported in
          the last ``max_future_s`` (else from any), or of four scans of one sensor. The stream
          time jumps to them (``clock_jumps``): a silence of any length (a quiet site, a gap in
          a recording) is followed, not cut off.

        The start (:meth:`_start`): a first batch of one scan runs at once, but the clock it
        sets is *provisional* until a scan within ``lag_s`` of it (or a corroborated jump)
        confirms it. Until then scans more than ``lag_s`` behind it or ``max_future_s`` ahead
        are kept as rivals (``_rivals``); if they corroborate a clock first, the provisional
        scans are discarded (counted ``future`` or ``too_old``), the tracker goes back to its
        initial state and starts again from the rivals (``clock_restarts``). One report
        stamped 1e9 s, or -1e9 s, at the head of a stream does not set the clock.

        On a stream whose scans are never more than ``lag_s`` apart nothing waits and the
        processing is unchanged.
        """
        lag, fut = float(self.config.lag_s), float(self.config.max_future_s)
        now = self._now
        if not math.isfinite(now):
            return self._start(scans)
        if not self._firm:
            far = [x for x in scans if x.t < now - lag or x.t > now + fut]
            if far:
                scans = [x for x in scans if not any(x is y for y in far)]
                for x in far:
                    self._wait(self._rivals, x)
                if not scans:
                    return self._restart() if self._first_run(self._rivals, 0) is not None else []
        # ``scans`` is one part of a batch (_parts: no two consecutive more than lag_s apart), so
        # its own scans carry the clock forward: all are in time if its first is.
        if min(x.t for x in scans) <= now + lag:
            normal = scans
        else:
            normal = []
            for x in scans:
                self._wait(self._pending, x)
        if normal:
            run = normal
            ref = max(now, max(x.t for x in normal))
        else:
            span = self._corroborated()
            if span is None:
                return []
            lo, hi = span[0] - lag, span[1]
            run = [x for x in self._pending if lo <= x.t <= hi]
            self._pending = [x for x in self._pending if not lo <= x.t <= hi]
            self.stats["clock_jumps"] += 1
            ref = hi
        if not self._firm:
            self._firm_up(ref)
        # What still waits has been contradicted by the scans that run now.
        self._settle(self._pending, ref)
        self._pending = []
        due_t = max(now, max(x.t for x in run)) + lag
        due = [x for x in self._held if x.t <= due_t]
        if due:
            self._held = [x for x in self._held if x.t > due_t]
            run = run + due
        self.stats["waited_scans"] += sum(1 for x in run if x.waited)
        return sorted(run, key=lambda x: x.key)

    def _settle(self, waiting: list[_Scan], ref: float):
        """Waiting scans contradicted by a stream time ``ref``: rejected as too old, held, or future."""
        lag, fut = float(self.config.lag_s), float(self.config.max_future_s)
        for x in waiting:
            if x.t < ref - lag:
                self._reject_scan(x, "too_old")
            elif x.t <= ref + fut:
                self._wait(self._held, x)
            else:
                self._reject_scan(x, "future")

    def _start(self, scans: list[_Scan]) -> list[_Scan]:
        """The first scans of the stream: the earliest run of two or more (by time) runs and sets a
        firm clock; a lone scan runs and sets a provisional one. The others wait or are rejected."""
        by_t = sorted(scans, key=lambda x: x.key)
        runs = self._runs(by_t)
        best = next((r for r in runs if len(r) >= 2), runs[0])
        self._firm = len(best) >= 2
        lo, hi = best[0].t, best[-1].t
        for x in by_t:
            if x.t < lo:
                if self._firm:
                    self._reject_scan(x, "too_old")
                else:
                    self._wait(self._rivals, x)
            elif x.t > hi:
                self._wait(self._rivals if not self._firm else self._pending, x)
        if self._firm:
            self._settle(self._pending, hi)
            self._pending = []
        else:
            self._provisional += sum(len(x.dets) for x in best)
        return best

    def _firm_up(self, ref: float):
        """The provisional clock is confirmed: its rivals are rejected as too old or future."""
        lag = float(self.config.lag_s)
        for x in self._rivals:
            self._reject_scan(x, "too_old" if x.t < ref - lag else "future")
        self._rivals = []
        self._firm = True
        self._provisional = 0

    def _restart(self) -> list[_Scan]:
        """The rivals corroborated a clock before the provisional one was confirmed: the scans run
        so far are discarded and the stream starts again from the rivals."""
        (lo, _hi) = self._first_run(self._rivals, 0)
        self.stats["future" if self._now > lo else "too_old"] += self._provisional
        self.stats["accepted"] -= self._provisional
        self.stats["clock_restarts"] += 1
        again = self._rivals + self._pending + self._held
        self._rivals, self._pending, self._held = [], [], []
        self._restore(self._initial_state)
        self._scans.clear()
        self._reset_checkpoints()
        self._provisional = 0
        for x in again:
            x.new = True
        return self._start(again)

    def _reset_checkpoints(self):
        """Only the empty start as a checkpoint: a scan arriving late in the stream's first
        lag_s, older than the first scan run, replays from it (without it, it was never run)."""
        self._checkpoints.clear()
        self._checkpoints.append(((-math.inf, ""), self._initial_state))
        self._last_checkpoint_t = -math.inf

    def _wait(self, where: list[_Scan], x: _Scan):
        """Put scan ``x`` in a waiting list, merged with a scan of the same sensor and time there."""
        tol = float(self.config.scan_tolerance_s)
        x.waited = True
        for w in where:
            if w.sensor == x.sensor and abs(w.t - x.t) <= tol and w is not x:
                w.dets.extend(d for d in x.dets if d not in w.dets)
                w.dets.sort(key=lambda d: (str(d.id), float(d.t)))
                return
        if not any(w is x for w in where):
            where.append(x)
        if len(where) > _MAX_WAITING_SCANS:  # bounded: the earliest-arrived goes first
            self._reject_scan(where.pop(0), "future")

    def _runs(self, waiting: list[_Scan]) -> list[list[_Scan]]:
        """``waiting`` (arrival order) cut into runs a clock could make: each scan within
        ``[previous - lag_s, previous + max_future_s]`` of the one that arrived before it."""
        lag, fut = float(self.config.lag_s), float(self.config.max_future_s)
        runs: list[list[_Scan]] = []
        for x in waiting:
            if runs and runs[-1][-1].t - lag <= x.t <= runs[-1][-1].t + fut:
                runs[-1].append(x)
            else:
                runs.append([x])
        return runs

    def _corroborated(self) -> tuple[float, float] | None:
        """Oldest and newest time of the first run of pending scans that corroborates a clock."""
        if math.isfinite(self._now):
            n_active = int(np.count_nonzero(self._last_scan_t >= self._now - float(self.config.max_future_s)))
        else:
            n_active = 0
        return self._first_run(self._pending, n_active)

    def _first_run(self, waiting: list[_Scan], n_active: int) -> tuple[float, float] | None:
        """Oldest and newest time of the first run of ``waiting`` (arrival order) that corroborates
        a clock (else None): two scans, from min(2, ``n_active``) sensors, or four scans."""
        if len(waiting) < 2:
            return None
        for run in self._runs(waiting):
            if len(run) >= 2 and (len({x.sensor for x in run}) >= min(2, n_active) or len(run) >= 4):
                return min(x.t for x in run), max(x.t for x in run)
        return None

    def _reject_scan(self, x: _Scan, reason: str):
        self.stats[reason] += len(x.dets)
        self.stats["accepted"] -= len(x.dets)

    def _insert_scan(self, s: _Scan):
        if any(x is s for x in self._scans):
            return
        keys = [x.key for x in self._scans]
        self._scans.insert(bisect.bisect_right(keys, s.key), s)

    # ------------------------------------------------------------------ rollback / replay
    def _state(self):
        init = self.initiator
        init_state = init.snapshot() if hasattr(init, "snapshot") else copy.deepcopy(init)
        return ({k: v.copy() for k, v in self._cols.items()}, self._next_id, init_state, self._now, self._last_key,
                self._last_scan_t.copy(), dict(self._holds), self._next_hold,
                {k: self.stats[k] for k in self._event_stats})

    def _restore(self, st):
        cols, self._next_id, init_state, self._now, self._last_key, last_scan, holds, self._next_hold, events = st
        self.stats.update(events)
        self._last_scan_t = last_scan.copy()
        self._holds = dict(holds)
        self._cols = {k: v.copy() for k, v in cols.items()}
        if hasattr(self.initiator, "restore"):
            self.initiator.restore(init_state)
        else:
            self.initiator = copy.deepcopy(init_state)

    def _replay_from(self, first_key, scans: list[_Scan]):
        for s in scans:
            self._insert_scan(s)
        # Last checkpoint taken before a scan with key <= first_key.
        cp = None
        for key, st in reversed(self._checkpoints):
            if key <= first_key:
                cp = (key, st)
                break
        if cp is None:  # cannot happen: the empty start is a checkpoint until one lies behind the lag; be safe
            cp = self._checkpoints[0] if self._checkpoints else None
        self.stats["replays"] += 1
        if cp is None:
            for s in self._scans:
                self._run_scan(s)
            return
        key, st = cp
        self._restore(st)
        # Drop checkpoints after it: they are retaken during the replay.
        while self._checkpoints and self._checkpoints[-1][0] > key:
            self._checkpoints.pop()
        self._last_checkpoint_t = self._checkpoints[-1][0][0] if self._checkpoints else -math.inf
        for s in self._scans:
            if s.key >= key:
                if not s.new:
                    self.stats["replayed_scans"] += 1
                self._run_scan(s, checkpoint=s.key != key)

    def _prune_buffers(self):
        horizon = self._now - float(self.config.lag_s)
        # Keep the newest checkpoint at or before the horizon and all after it.
        while len(self._checkpoints) >= 2 and self._checkpoints[1][0][0] <= horizon:
            self._checkpoints.popleft()
        oldest = self._checkpoints[0][0] if self._checkpoints else (horizon, "")
        while self._scans and self._scans[0].key < oldest:
            self._scans.pop(0)
        for s in self._scans:
            s.new = False
        cut = self._now - float(self.config.duplicate_window_s)
        while self._seen_order and self._seen_order[0][0] < cut:
            t, k = self._seen_order.popleft()
            if self._seen.get(k) == t:
                del self._seen[k]

    # ------------------------------------------------------------------ one scan
    def _run_scan(self, scan: _Scan, checkpoint: bool = True):
        if checkpoint and scan.t >= self._last_checkpoint_t + float(self.config.checkpoint_interval_s):
            self._checkpoints.append((scan.key, self._state()))
            self._last_checkpoint_t = scan.t
        t0 = time.perf_counter()
        self._scan_update(scan)
        self._now = max(self._now, scan.t)
        self._last_key = scan.key if self._last_key is None else max(self._last_key, scan.key)
        self.stats["scans"] += 1
        if scan.new:
            self._timings.append(time.perf_counter() - t0)

    def _scan_update(self, scan: _Scan):
        from .measurements import measurement_for

        cfg, rules = self.config, self.rules
        t = scan.t
        self._scan_t = t
        self._used_ids: dict[int, list] = {}
        self._coasted = None
        sensor = self._sensors[scan.sensor]
        self._last_scan_t[self._sensor_index[sensor.id]] = max(self._last_scan_t[self._sensor_index[sensor.id]], t)
        emit = scan.new and self._emit is not None
        self._delete_stale(t, emit)
        c = self._cols
        N = len(c["id"])
        dets = scan.dets
        try:
            meas_all, z_all = measurement_for(sensor, dets)
        except ValueError:
            self.stats["invalid"] += len(dets)
            return
        M = len(dets)
        used_det = np.zeros(M, bool)
        rp_only = np.zeros(M, bool)  # taken by range-parameterised group members alone
        in_conf_gate = np.zeros(M, bool)
        updated = np.zeros(N, bool)
        held_rows = np.zeros(N, bool)
        if N:
            hold = self._cohort_velocity(t, sensor, dets)
            if hold is not None:
                held_rows = hold[0]
            est_cols = self._est.columns()
            pred = self._est.predict({k: c[k] for k in est_cols}, np.maximum(t - c["t"], 0.0), self._vertical_scale(c))
            self._revert_unobserved_height(pred, np.maximum(t - c["t"], 0.0), c["smask"], t - c["t_hgt"])
            x6, P6 = self._est.mean_cov(pred)
            # each track's range beyond the sensor's max_range_m and its sigma along the line
            # of sight, for the coverage gate and the coverage P_D
            reach = (range_beyond_sensor(x6[:, :3], P6[:, :3, :3], sensor.position_array, sensor.max_range_m)
                     if cfg.gate_coverage or cfg.coverage_pd else None)
            pt, pdet, ll, nis, covered = self._gate(sensor, meas_all, z_all, pred, x6, reach)
            det_icao = None
            if sensor.type == "adsb" and cfg.adsb_identity:
                det_icao = np.array([self._identity(d) for d in dets], np.int64)
                keep = _identity_pairs(c["icao"][pt], det_icao[pdet], pdet, M)
                pt, pdet, ll, nis = pt[keep], pdet[keep], ll[keep], nis[keep]
            pd = float(np.clip(sensor.p_detect, 1e-6, 1.0 - 1e-6))
            log_pd = np.full(N, np.log(pd))
            if cfg.coverage_pd and sensor.type != "adsb":
                # P_D of a track = the sensor's P_D x the probability that the target lies
                # within the sensor's range, Phi((max_range - r) / sigma_r) with sigma_r the
                # track's range sigma along the line of sight, x the sensor's fall-off with
                # range where the site states one (pd_half_range_m), averaged over the same
                # range spread (Sensor.log_visibility): a vague track near or beyond the
                # coverage edge is an unlikely source of the sensor's reports.
                excess, sig_r = reach
                log_pd = log_pd + sensor.log_visibility(excess + sensor.max_range_m, np.maximum(sig_r, 1e-6))
            log_clutter = np.full(M, np.log(self._clutter[sensor.id]))
            normal = c["group"] < 0
            # (members of a cohort whose registration is held take no report this scan)
            sel = normal[pt] & ~held_rows[pt]
            cam_vis = None
            log_pd_assoc = log_pd
            if sensor.type == "camera" and self._n_cams:
                cam_vis = self._camera_visibility(sensor, x6, P6)
                lw = c["span_lw"][:, self._cam_slot[self._sensor_index[sensor.id]]]
                p_vis = np.sum(np.exp(lw) * cam_vis, axis=1)
                log_pd_assoc = log_pd + np.log(np.clip(p_vis, 1e-300, 1.0))
            problem = AssociationProblem(N, M, pt[sel], pdet[sel], ll[sel], nis[sel], log_pd_assoc, log_clutter, x6)
            assignment, waiting = self._associate(sensor, problem)
            # A report starts no track when the tracks more likely hold it than not (its
            # association weights sum to at least 1/2; under GNN, when a track took it).
            used_det |= assignment.held_detections(M)
            if waiting is not None:
                # located tracks waiting for a velocity (see _associate): the bearings they
                # gate start no track, and the scan is no opportunity for them (no miss)
                used_det |= waiting[0]
            waiting_rows = waiting[1] if waiting is not None else np.zeros(N, bool)
            if hold is not None:
                used_det |= hold[1]  # the held members' possible reports start no track
            # A detection inside a confirmed track's gate that the track did not take is
            # most likely a second report of it (unresolved targets, multipath): not a new target.
            # A range-measuring sensor reports each object once, so where every confirmed track
            # gating the detection took another report of this scan, the detection is a second
            # object beside them (a formation member whose track was lost, or never started) and
            # may start a track (init.gated_birth: "resolved"; "never" suppresses it as before).
            gating = c["status"][pt] == CONFIRMED
            if cfg.init["gated_birth"] == "resolved" and sensor.type in _LOCALISING:
                took = np.zeros(N, bool)
                took[assignment.track] = True
                gating &= ~took[pt]
            in_conf_gate = np.zeros(M, bool)
            in_conf_gate[pdet[gating]] = True
            # RP group members do not compete: each takes its best remaining gated detection.
            rp = ~normal[pt] & ~used_det[pdet]
            extra_t, extra_d = np.zeros(0, np.int64), np.zeros(0, np.int64)
            if rp.any():
                rt, rd, rl = pt[rp], pdet[rp], ll[rp]
                order = np.lexsort((-rl, rt))
                first = np.ones(len(order), bool)
                first[1:] = rt[order][1:] != rt[order][:-1]
                extra_t, extra_d = rt[order][first], rd[order][first]
                rp_only[extra_d] = True
                used_det[extra_d] = True
            at = np.concatenate([assignment.track, extra_t]).astype(np.int64)
            ad = np.concatenate([assignment.det, extra_d]).astype(np.int64)
            aw = np.concatenate([assignment.weight, np.ones(len(extra_t))])
            hit_gain = np.zeros(N)
            if len(at):
                rows = {k: v[at] for k, v in pred.items()}
                new_cols, ll_rows = self._est.update(rows, meas_all.take(ad), z_all[ad], one_step=c["group"][at] >= 0)
                self._adapt_vertical_noise(rows, new_cols, at, aw)
                gain = np.log(pd) + ll_rows - log_clutter[ad]
                if np.all(aw == 1.0):
                    for k in est_cols:
                        c[k][at] = new_cols[k]
                    hit_gain[at] = gain
                    updated[at] = True
                else:
                    self._mixture_update(pred, new_cols, at, aw, gain, hit_gain, updated)
            hit = updated
            # A covered track whose gated detections all went to other tracks has, under
            # its own "target here" hypothesis, been missed (probability 1 - P_D): the
            # sensors resolve targets (one report each), so a second target there would
            # have produced a second report. Counting the miss is what removes a duplicate
            # of a tracked target (it never gets a report of its own) and a track that
            # lost its target in a crowd (kept "gated" by its neighbours' reports). Only
            # the members of a range-parameterised group, which share their sensor's
            # bearings by design, are exempt while another track took the bearing.
            shadowed = np.zeros(N, bool)
            shadowed[pt[used_det[pdet]]] = True
            shadowed &= c["group"] >= 0
            # Only a sensor that has detected a track before can miss it: a sensor that
            # cannot see this target at all (out of its field of view in practice, a
            # different ambient noise) says nothing about it. For the types in
            # config.shared_visibility the visibility is the target's: an RF emitter that
            # one direction finder hears is heard by every one in range (a drone's sound by
            # every array within its reach, the association P_D holding that reach), so a
            # track any of them has detected can be missed by all (a triangulation ghost of
            # two sensors' bearings is then missed by the third at its rate).
            si = self._sensor_index[sensor.id]
            bit = np.uint64(1 << si)
            seen = (c["smask"] & bit) != 0
            if self._shares[si]:
                # (only tracks that no range-measuring sensor has detected: those are located
                # by their radar / ADS-B reports, whatever bearings of neighbours they took)
                passive_only = (c["smask"] & np.uint64(self._localising_bits)) == 0
                seen |= passive_only & ((c["smask"] & np.uint64(self._share_type_bits[sensor.type])) != 0)
            if cam_vis is not None:
                # each track's likelihood ratio of this frame, its object seen against not
                # seen: the gated reports no other track took (Tracker._update_span_posterior)
                taken_by = np.full(M, -1, np.int64)
                taken_by[ad] = at
                free = (taken_by[pdet] < 0) | (taken_by[pdet] == pt)
                lr = np.zeros(N)
                np.add.at(lr, pt[free], np.exp(np.clip(ll[free] - log_clutter[pdet[free]], -700.0, 700.0)))
                self._update_span_posterior(self._cam_slot[si], cam_vis, covered, lr, np.exp(log_pd))
            opp = (((covered & ~shadowed) & seen) | hit) & ~held_rows & ~waiting_rows
            if sensor.type == "radar":
                # Every physical object reflects: a radar scan that covered a track is
                # remembered whether or not the radar has detected it (see _localised).
                c["rmask"][covered & ~shadowed & ~held_rows] |= bit
            # Scores and histories of every track this scan could have detected.
            idx = np.flatnonzero(opp)
            c["hist"][idx], c["n_opp"][idx], _ = record_opportunity(
                c["hist"][idx], c["n_opp"][idx], c["misses"][idx], hit[idx], rules.n)
            c["smiss"][idx, si] = np.where(hit[idx], 0, c["smiss"][idx, si] + 1)
            # Log-probability, under the track, of this sensor's current run of misses: each
            # miss has probability 1 - P_D x P(inside the sensor's range), the association's
            # P_D (delete.miss_run_prob).
            c["mrun"][idx, si] = np.where(hit[idx], 0.0, c["mrun"][idx, si] + np.log1p(-np.exp(log_pd[idx])))
            c["llr"][idx] += np.where(hit[idx], hit_gain[idx], np.log(1.0 - pd))
            c["llr_max"] = np.maximum(c["llr_max"], c["llr"])
            c["t"][updated] = t
            c["t_hit"][updated] = t
            c["smask"][updated] |= bit
            if self._height_bits & (1 << si):
                c["t_hgt"][updated] = t
            if sensor.type in _LOCALISING:
                c["n_loc"][updated] += 1
            # Consecutive misses of a track: the fewest among the sensors that have seen it.
            c["misses"] = self._lost_count(c)
            if det_icao is not None and len(at):
                code = det_icao[ad]
                c["icao"][at[code >= 0]] = code[code >= 0]
            self._used_ids = {}
            for i, j in zip(at.tolist(), ad.tolist()):
                self._used_ids.setdefault(i, []).append(dets[j])
            # Missed opportunities: reported (report_coasting) as the prediction to the scan time.
            self._coasted = (opp & ~hit, pred)
            if sensor.type in _LOCALISING:
                self._formation_velocity(t)
            self._prune_groups()
            self._confirm_and_delete(t, emit, scan)
        # Initiation from what no track took (and no confirmed track gated).
        self.stats["gated_not_initiated"] += int(np.sum(~used_det & in_conf_gate))
        free = [dets[j] for j in np.flatnonzero(~used_det & ~in_conf_gate)]
        cap = int(cfg.max_unassociated_per_scan)
        if len(free) > cap:
            order = sorted(range(len(free)), key=lambda j: -float(free[j].confidence))
            self.stats["clutter_flood"] += len(free) - cap
            free = [free[j] for j in sorted(order[:cap])]
        # A bearing that only range hypotheses took is still unexplained in range: with
        # init.rp_share_bearings it joins triangulation too (not new range-parameterised
        # groups), so a drone whose every sensor's bearings fed a group is still
        # triangulated once three sensors see it; the triangulated track then takes the
        # bearings first and the group, starved, expires.
        held = []
        if self._initiator_takes_held and cfg.init["rp_share_bearings"]:
            held = [dets[j] for j in np.flatnonzero(rp_only & ~in_conf_gate)]
        if free or held:
            try:
                born = self.initiator.propose(t, free, held=held) if held else self.initiator.propose(t, free)
            except (ValueError, np.linalg.LinAlgError):
                self.stats["initiation_errors"] += 1
                born = []
            if born:
                self._add_tracks(born)

    def _camera_visibility(self, sensor, x6, P6) -> np.ndarray:
        r"""P(the camera's detector can see the object | its span is bin j), (N, J).

        A detector reports an object only when its image spans at least the sensor's
        ``min_object_px`` pixels (the Johnson criterion for detection is about 2 px
        across the target): an object of span :math:`L` at depth :math:`Z` along the
        optical axis spans :math:`w = f_x L / Z` px, so it is visible iff
        :math:`\ln L \ge \ln(w_{min} Z / f_x)`. The track's depth is uncertain (sigma
        :math:`\sigma_Z`, along the optical axis), so the step is smoothed to
        :math:`\Phi((\ln L - \ln L_{req}) / \sqrt{(\sigma_Z/Z)^2 + s^2})` with ``s`` =
        ``camera_detectability.softness`` (detectors do not cut at one width).
        """
        from scipy.special import ndtr

        cd = self.config.camera_detectability
        cam = self._cam_model[sensor.id]
        K = sensor.intrinsics
        axis_pt = cam.to_camera(x6[:, :3])
        Z = axis_pt[:, 2]
        a = cam.R_cam_to_enu[:, 2]  # the optical axis in ENU: depth sigma sqrt(a^T P a)
        sZ = np.sqrt(np.maximum(np.einsum("i,nij,j->n", a, P6[:, :3, :3], a), 0.0))
        w_min = float(sensor.min_object_px)
        Zp = np.maximum(Z, 1e-3)
        log_req = np.log(w_min * Zp / float(K.fx))
        s = np.sqrt((sZ / Zp) ** 2 + float(cd["softness"]) ** 2)
        v = ndtr((self._span_log_m[None, :] - log_req[:, None]) / s[:, None])
        return np.where((Z > 0)[:, None], v, 0.0)

    def _update_span_posterior(self, slot, vis, covered, lr, pd_eff):
        r"""Bayes update of each covered track's span posterior by this camera frame (in place).

        Given span bin j the frame's reports in the track's gate have likelihood, against
        all of them being clutter, :math:`1 - P_D v_j + P_D v_j \Lambda` with
        :math:`\Lambda = \sum_k N(y_k; 0, S_k) / \lambda_k` over the gated reports no
        other track took (the marginal over which of them, if any, is the object's, as in
        IPDA's visibility update). It does not depend on what the associator chose: a
        report left out because the camera's P_D for the track was low still raises it,
        so a drone that has come close enough is not locked out by its own history of
        misses, while a lone clutter box in the gate is outweighed by the empty frames
        around it.
        """
        c = self._cols
        upd = covered | (lr > 0)
        if not upd.any():
            return
        from scipy.special import logsumexp

        pv = pd_eff[upd][:, None] * vis[upd]
        lw = c["span_lw"][upd, slot] + np.log(np.maximum(1.0 - pv + pv * lr[upd][:, None], 1e-300))
        c["span_lw"][np.flatnonzero(upd), slot] = lw - logsumexp(lw, axis=1, keepdims=True)

    def _associate(self, sensor, problem: AssociationProblem) -> tuple[Assignment, tuple | None]:
        r"""The scan's assignment: the configured associator, except for the reports of a
        direction finder (``config.soft_association``, default RF) on tracks that a
        range-measuring sensor (radar, ADS-B) has detected.

        A bearing of 2 deg is 14-24 m across at 400-700 m; the members of a formation 20-30
        m apart sit inside each other's bearing gates with likelihoods a fraction of a
        sigma apart, so which member's track a hard assignment gives a bearing to is
        decided by the noise, and every bearing given to the wrong member pulls its track
        by its gain times 1-2 sigma. Such a report's origin is uncertain, and the
        update that holds that uncertainty is the mixture over origins
        (``config.located_bearings``, default JPDA: each located track is updated with
        the marginal probability of each report, :meth:`_mixture_update`). The radar's
        reports, which fix the tracks, stay with the configured associator. Measured on
        ``crossing-wedge`` seeds 2 / 4 / 6 (docs/tracker.md, "Bearings on located tracks"):
        with hard-assigned bearings the tracks were worse than with no RF sensor at all.
        The reports of the ``config.passive_soft_association`` types (RF and acoustic) on
        passive-only tracks (no range-measuring hit) go to ``config.passive_bearings``
        (default JPDA; None: the configured associator): bearings of two drones sit in
        each other's gates for seconds, and a hard assignment then leaves the tracks
        over-confident (on a site of passive sensors only, JPDA brought the mean NEES of
        passive-only seeds 1-40 inside its interval on 31 of 40 against 17 under GNN;
        docs/tracker.md, "Passive-only tracks: soft association"). Located
        pairs are associated first; a report whose marginal weight on located tracks is at
        least one half is then no longer offered to the other tracks.

        A located track whose velocity is still the population prior (one range-measuring
        report) and which has another track within the cohort links' reach
        (``init.cohort_radius_m``: a formation, where a bearing's origin is ambiguous;
        ``config.bearings_wait_for_velocity``) takes part in the located association, so
        that the reports it may have made are claimed (they start no track, and are not
        offered to passive-only tracks), but is not updated by them:
        its position is fixed by the radar far better than by a bearing (5 m against
        15-35 m), so what a bearing 0.5 s later would mostly tell it is its velocity, and
        which member of a formation a bearing comes from is least certain while the
        velocity is unknown (the gate holds the neighbours' bearings, and those of
        members no track has yet are explained by the tracks there rather than by
        clutter). One wrong bearing then sets the velocity on which the track slides along
        the formation at the next radar scan; the radar's second report, associated by
        the cohort registration (:meth:`_cohort_velocity`) or under the prior, gives the
        velocity instead. Nor do they count as the track's hits, and the scan is no
        opportunity for it (no miss): a bearing is explained by anything on its ray, and
        the confirmation rule already asks for the radar's second report
        (``_localised``). Returns the assignment and, where some track waits, a pair of
        boolean masks: the detections claimed that way, and the waiting tracks.
        """
        cfg = self.config
        soft_loc = self._located_associator is not None and sensor.type in cfg.soft_association
        soft_pas = self._passive_associator is not None and sensor.type in cfg.passive_soft_association
        if not (soft_loc or soft_pas) or len(problem.pair_track) == 0:
            return self.associator.associate(problem), None
        located = (self._cols["smask"] & np.uint64(self._localising_bits)) != 0
        lp = located[problem.pair_track]
        if not lp.any() and not soft_pas:
            return self.associator.associate(problem), None
        waiting = None
        if not lp.any():
            a_loc, taken = Assignment.empty(), np.zeros(problem.n_detections, bool)
        elif soft_loc:
            a_loc, waiting, taken = self._located_assignment(problem, lp)
        else:
            a_loc = self.associator.associate(_sub_problem(problem, lp))
            taken = a_loc.held_detections(problem.n_detections)
        rest = ~lp & ~taken[problem.pair_det]
        if not rest.any():
            return a_loc, waiting
        a_rest = (self._passive_associator if soft_pas else self.associator).associate(_sub_problem(problem, rest))
        return Assignment(np.concatenate([a_loc.track, a_rest.track]).astype(np.int64),
                          np.concatenate([a_loc.det, a_rest.det]).astype(np.int64),
                          np.concatenate([a_loc.weight, a_rest.weight])), waiting

    def _located_assignment(self, problem: AssociationProblem, lp: np.ndarray):
        """The located tracks' pairs ``lp`` through ``config.located_bearings``: their
        assignment, the waiting masks of :meth:`_associate` (tracks whose velocity is still
        the prior's, whose pairs the assignment then leaves out), and the detections the
        located tracks took (marginal weight at least one half, the waiting tracks' too)."""
        a_loc = self._located_associator.associate(_sub_problem(problem, lp))
        taken = a_loc.held_detections(problem.n_detections)
        waiting = None
        if self.config.bearings_wait_for_velocity and len(a_loc.track):
            from scipy.spatial import cKDTree

            rows, inv = np.unique(a_loc.track, return_inverse=True)
            c = self._cols
            x_all, P_all = self._est.mean_cov({k: c[k] for k in self._est.columns()})
            wait = self._velocity_is_prior(c["n_loc"][rows], P_all[rows])
            if wait.any():
                # another live track within the cohort links' reach (positions at their last update)
                live = c["status"] != DELETED
                counts = cKDTree(x_all[live, :3]).query_ball_point(x_all[rows[wait], :3], self._cohort_link_m(),
                                                                    return_length=True)
                wait[wait] = np.asarray(counts) >= 2  # itself and another
            wait = wait[inv]
            if wait.any():
                waiting = (np.zeros(problem.n_detections, bool), np.zeros(problem.n_tracks, bool))
                waiting[0][a_loc.det[wait]] = True
                waiting[1][a_loc.track[wait]] = True
                a_loc = Assignment(a_loc.track[~wait], a_loc.det[~wait], a_loc.weight[~wait])
        return a_loc, waiting, taken

    def _cohort_link_m(self) -> float:
        """Reach of the cohort links (m): ``init.cohort_radius_m``, default twice ``group_radius_m``."""
        ip = self.config.init
        return 2.0 * float(ip["group_radius_m"]) if ip["cohort_radius_m"] is None else float(ip["cohort_radius_m"])

    def _velocity_is_prior(self, n_loc: np.ndarray, P: np.ndarray) -> np.ndarray:
        """Boolean per track: its velocity is still the population prior.

        At most one range-measuring report (``n_loc``) and a horizontal velocity variance
        (``P``, the tracks' 6-D covariances) above a quarter of the prior's
        (``init.velocity_sigma_mps``) on both axes (a track born beside a formation with
        its neighbours' velocity as prior, :meth:`_group_velocity_prior`, has a velocity
        already). The cohort registration's candidates and the bearings' wait
        (:meth:`_associate`) use this one test. Frame: ENU, m/s.
        """
        sv = float(self.config.init["velocity_sigma_mps"])
        return (n_loc <= 1) & (np.minimum(P[:, 3, 3], P[:, 4, 4]) > 0.25 * sv**2)

    def _cohort_velocity(self, t: float, sensor, dets):
        r"""Common velocity of a cohort of tracks whose velocities are still the prior (in place).

        A single radar/ADS-B report (or a first triangulation) carries no velocity, so a
        track starts with the population prior :math:`N(0, P_0)`, :math:`P_0 =
        \mathrm{diag}(\sigma_v^2, \sigma_v^2, \sigma_{v,z}^2)` (``init.velocity_sigma_mps``,
        ``velocity_sigma_vertical_mps``), and its next report is associated under that
        prior. Inside a formation (members 20 m apart, a 10 m/s group, cross-range sigma
        12 m) every member's first gate then holds its neighbours' reports, which report
        goes to which young track is decided by the noise, and a wrong pairing gives a
        wrong velocity on which the track slides onto a neighbour. The reports of drones
        flying together move as a set, though: whichever member made which, this scan's
        reports are the members' birth reports shifted by :math:`v\,\Delta t`. So before
        a radar/ADS-B scan is associated, the cohort's common velocity is estimated
        without deciding the association (registration of two point sets):

        * cohort: the connected sets (links within ``init.group_radius_m``) of at least
          ``init.group_min_tracks`` + 1 tracks with at most one localising report and a
          horizontal velocity sigma still above half the prior's;
        * model: member m's birth report :math:`p_m` (covariance :math:`R_{0,m}`, time
          :math:`t_m`) and report j: :math:`z_j = p_m + v \Delta t_m + e`,
          :math:`e \sim N(0, C_{mj} = R_{0,m} + R_j)`, or member m missed,
          :math:`\kappa_m = \lambda_m (1 - P_D) / P_D` (:math:`\lambda_m` the clutter
          density in ENU volume at the member);
        * mode: the likelihood is multimodal (shifts by one spacing), so the start is the
          best of the velocities pairing each member with each report (and 0), scored by
          the best one-to-one assignment of reports to members plus the prior; then EM
          (E-step: the one-to-one association marginals of the ratios
          :math:`N(z_j; p_m + v\Delta t_m, C_{mj}) / \kappa_m`, by loopy belief propagation,
          :func:`~droneshield.tracking.association.association_marginals_bp`; M-step the
          information-weighted least squares);
        * identified only if no candidate outside the ``gate_probability`` chi-square gate
          of the mode scores within :math:`\ln(P_G / (1 - P_G))` of it
          (``stats["cohort_ambiguous"]`` counts the rest). An ambiguous cohort is held
          (``init.cohort_hold``; ``stats["cohort_held"]`` counts the members): its members
          take no report of the scan, the reports within their reach start no track, and at
          the sensor's next scan the cohort is registered on both scans (each scan's
          association independent given v; one-to-one within each scan). At most one scan
          is held;
        * cohort links reach ``init.cohort_radius_m`` (default twice ``group_radius_m``), so
          a chain stays one cohort across a member the first scan missed;
        * each member's new prior is the *other* members' posterior :math:`N(m_{-i},
          C_{-i} + \Sigma_\delta)` (its own report is not counted twice), with
          :math:`C_{-i}^{-1}` the observed information (Louis: each member's complete-data
          information less the variance of its pair scores under the weights, so an
          ambiguous association informs less) plus :math:`P_0^{-1}`, :math:`m_{-i}` one
          Newton step from the joint mode, and :math:`\Sigma_\delta = \sigma_f^2 I` +
          the part of the sample covariance of the members' own displacement velocities
          that their noise does not explain (a crowd that is not a formation keeps a wide
          prior);
        * that prior replaces :math:`N(0, P_0)` exactly: a velocity pseudo-measurement z of
          information :math:`W = G^{-1} - P_0^{-1}` with :math:`W z = G^{-1} m_{-i}` on
          every IMM mode (negative part of W clipped: where the cohort knows less than
          the prior, the prior stays). ``stats["cohort_velocity"]`` counts the members.

        Frame: ENU m, m/s. ``init.cohort_velocity: false`` disables. Returns ``None`` or
        ``(held_rows (N,) bool, held_dets (len(dets),) bool)`` for the scan's association.
        """
        ip = self.config.init
        radius = float(ip["group_radius_m"])
        need = int(ip["group_min_tracks"])
        if radius <= 0 or not ip["cohort_velocity"] or sensor.type not in _LOCALISING:
            return
        c = self._cols
        if self._holds:
            # A held scan waits for the sensor's next one; it expires with its members and
            # after delete.tentative_max_coast_s.
            live = set(c["hold"][c["hold"] >= 0].tolist())
            stale = [h for h, rec in self._holds.items()
                     if h not in live or t - rec[0] > float(self.rules.tentative_max_coast_s)]
            for h in stale:
                del self._holds[h]
            if stale:
                c["hold"][np.isin(c["hold"], stale)] = -1
        N = len(c["id"])
        if N < need + 1 or not len(dets):
            return
        sv = float(ip["velocity_sigma_mps"])
        svz = sv if ip["velocity_sigma_vertical_mps"] is None else float(ip["velocity_sigma_vertical_mps"])
        cand0 = np.flatnonzero((c["group"] < 0) & (c["n_loc"] <= 1) & (c["t"] < t))
        if len(cand0) < need + 1:
            return
        xn, Pn = self._est.mean_cov({k: c[k][cand0] for k in self._est.columns()})
        unknown = self._velocity_is_prior(c["n_loc"][cand0], Pn)
        cand, xn, Pn = cand0[unknown], xn[unknown], Pn[unknown]
        if len(cand) < need + 1:
            return
        from scipy.optimize import linear_sum_assignment
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components
        from scipy.spatial import cKDTree

        max_candidates = 64
        max_anchors = 16
        # Links up to cohort_radius_m (default twice group_radius_m): a chain of members stays
        # one cohort across a member the first scan missed.
        pairs = cKDTree(xn[:, :3]).query_pairs(self._cohort_link_m(), output_type="ndarray")
        if len(pairs) == 0:
            return
        n = len(cand)
        g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        _, label = connected_components(g, directed=False)
        core = np.bincount(label)[label] >= need + 1
        if not core.any():
            return
        # Report positions in ENU and their covariances (the single-point map).
        try:
            Xz, Pz = single_points(sensor, dets, sv, self.site.origin)
        except (ValueError, TypeError):  # some report does not map: one by one, NaN for those
            Xz, Pz = np.full((len(dets), 6), np.nan), np.tile(np.eye(6), (len(dets), 1, 1))
            for k, d in enumerate(dets):
                try:
                    Xz[k], Pz[k] = single_point(sensor, d, sv, self.site.origin)
                except (ValueError, TypeError):
                    pass
        Z, RZ = Xz[:, :3], Pz[:, :3, :3]
        okz = np.all(np.isfinite(Z), axis=1)
        if not okz.any():
            return
        Z, RZ = Z[okz], RZ[okz]
        pd = float(np.clip(sensor.p_detect, 1e-6, 1.0 - 1e-6))
        lam_meas = float(self._clutter[sensor.id])
        vmax = float(ip["max_speed_mps"])
        P0 = np.diag([sv**2, sv**2, svz**2])
        P0i = np.linalg.inv(P0)
        sigma_f = float(ip["formation_sigma_mps"])
        ztree = cKDTree(Z)
        det_of_z = np.flatnonzero(okz)  # row of Z -> index into dets
        held_rows = np.zeros(N, bool)
        held_dets = np.zeros(len(dets), bool)
        for lab in np.unique(label[core]):
            mem = np.flatnonzero((label == lab) & core)
            if len(mem) < need + 1:
                continue
            # Each member's birth report (position p0, covariance R0, at its birth time):
            # a report of it at time t lies at p0 + v (t - t_born), whatever happened between
            # (the updates since then may have taken other members' bearings).
            rows_m = cand[mem]
            dt = t - c["born"][rows_m]
            if np.any(dt <= 0):
                continue
            a_m = c["p0"][rows_m]
            Cp = c["R0"][rows_m]
            p = xn[mem, :3] + xn[mem, 3:] * (t - c["t"][rows_m])[:, None]
            reach = vmax * dt + 4.0 * np.sqrt(np.trace(Cp, axis1=1, axis2=2))
            near = ztree.query_ball_point(p, reach)
            js = np.unique(np.concatenate([np.asarray(h, np.int64) for h in near]))
            if len(js) < need:
                continue
            # The scans registered: this one, and the scan an earlier registration of these
            # members found ambiguous and held (init.cohort_hold), each report set
            # independent given v. A "pseudo-member" is one member in one scan.
            scans = [(t, Z[js], RZ[js], np.arange(len(mem)))]
            hid = c["hold"][rows_m]
            for h in np.unique(hid[hid >= 0]).tolist():
                rec = self._holds.get(h)
                if rec is None or rec[3] != sensor.id or not rec[0] < t:
                    continue
                ms = np.flatnonzero((hid == h) & (c["born"][rows_m] < rec[0]))
                if len(ms):
                    scans.append((rec[0], rec[1], rec[2], ms))
            S = len(scans)
            n_rep = max(len(s[1]) for s in scans)
            Zs = np.zeros((S, n_rep, 3))
            Rs = np.broadcast_to(np.eye(3), (S, n_rep, 3, 3)).copy()
            mask = np.zeros((S, n_rep), bool)
            for s_, (_, zz, rr, _) in enumerate(scans):
                Zs[s_, :len(zz)], Rs[s_, :len(zz)], mask[s_, :len(zz)] = zz, rr, True
            r_m = np.concatenate([s[3] for s in scans])  # member of each pseudo-member
            r_s = np.concatenate([np.full(len(s[3]), i) for i, s in enumerate(scans)])  # its scan
            dt_r = np.concatenate([s[0] - c["born"][rows_m[s[3]]] for s in scans])
            B = dt_r[:, None, None] * np.eye(3)
            D = Zs[r_s] - a_m[r_m][:, None, :]  # (r, k, 3): = B v + noise
            C = Cp[r_m][:, None] + Rs[r_s]  # (r, k, 3, 3)
            Ci = np.linalg.inv(C)
            BtCi = np.swapaxes(B, -1, -2)[:, None] @ Ci  # (r, k, 3, 3)
            A = BtCi @ B[:, None]  # velocity information of a pair
            BD = (BtCi @ D[..., None])[..., 0]
            live = mask[r_s]  # (r, k): a real report of that scan
            rng = np.linalg.norm(p - sensor.position_array, axis=1)
            if sensor.type == "radar":
                cos_el = np.maximum(np.hypot(*(p - sensor.position_array)[:, :2].T) / np.maximum(rng, 1.0), 1e-3)
                lam = lam_meas / np.maximum(rng**2 * cos_el, 1.0)
            else:
                lam = np.full(len(mem), lam_meas)
            kappa = (lam * (1.0 - pd) / pd)[r_m]
            logdet = np.linalg.slogdet(C)[1]

            # The Mahalanobis form of a pair at velocity v, y = D - dt v (B = dt I), expanded:
            # q = D'C^-1 D - 2 dt (C^-1 D).v + dt^2 v'C^-1 v, so that each candidate costs two
            # matrix products over the pairs instead of a 3-vector and a 3x3 form per pair.
            q0 = np.einsum("rki,rkij,rkj->rk", D, Ci, D)
            CiD = (Ci @ D[..., None])[..., 0]
            iu, ju = np.triu_indices(3)
            Ci6 = Ci[..., iu, ju] * np.where(iu == ju, 1.0, 2.0)

            def loglik(vs):
                # log p(reports | common velocity) + log prior, for each candidate velocity (n_v, 3).
                vv6 = vs[:, iu] * vs[:, ju]
                q = (q0[None] - 2.0 * dt_r[None, :, None] * np.tensordot(vs, CiD, axes=([1], [2]))
                     + (dt_r**2)[None, :, None] * np.tensordot(vv6, Ci6, axes=([1], [2])))
                lik = np.exp(-0.5 * (q + logdet[None]) - 1.5 * np.log(2.0 * np.pi)) * live[None]
                return (np.log(lik.sum(axis=2) + kappa[None]).sum(axis=1)
                        - 0.5 * np.einsum("vi,ij,vj->v", vs, P0i, vs)), lik
            # The likelihood of a common velocity is multimodal (a lattice of shifts by one
            # spacing): start from the best of the velocities that pair each member with
            # each report (and zero), at the posterior mode over them, then refine by EM.
            # (in a large cohort, from the pairs of its max_anchors best-located members only:
            # each member pairs with its own report, so the truth's neighbourhood is among them,
            # and the cost stays linear in the cohort's size)
            anchor = live.copy()
            if len(mem) > max_anchors:
                best_m = np.argsort(np.trace(Cp, axis1=1, axis2=2), kind="stable")[:max_anchors]
                anchor &= np.isin(r_m, best_m)[:, None]
            cands = np.linalg.solve(np.broadcast_to(B[:, None], A.shape), D[..., None])[..., 0][anchor]
            cands = np.vstack([np.zeros((1, 3)), cands[np.all(np.abs(cands) <= vmax, axis=1)]])
            # Each report comes from at most one member: score a candidate by its best
            # one-to-one assignment in each scan (log-likelihood ratio of a pair against a
            # miss), for the best max_candidates by the cheaper score that lets members share.
            ll_c, lik_c = loglik(cands)
            if len(cands) > max_candidates:
                keep = np.argsort(-ll_c, kind="stable")[:max_candidates]
                cands, ll_c, lik_c = cands[keep], ll_c[keep], lik_c[keep]
            blocks = [(np.flatnonzero(r_s == s_), np.flatnonzero(mask[s_])) for s_ in range(S)]

            def assigned_score(vs, liks):
                # (liks: loglik(vs)[1], the pair likelihoods of each candidate)
                gain = np.maximum(np.log(np.maximum(liks, 1e-300)) - np.log(kappa)[None, :, None], 0.0)
                out = np.zeros(len(vs))
                for q in range(len(vs)):
                    for rr_, kk_ in blocks:
                        g_ = gain[q][np.ix_(rr_, kk_)]
                        r_, c_ = linear_sum_assignment(-g_)
                        out[q] += g_[r_, c_].sum()
                return out - 0.5 * np.einsum("vi,ij,vj->v", vs, P0i, vs)

            # Branch and bound: the shared score less sum(log kappa) bounds the one-to-one
            # score from above (log(1 + sum_k psi_k) >= max(0, log psi_k) per member), so in
            # the order of that bound the assignments stop where the bound falls more than the
            # ambiguity margin below the best score found: no later candidate can be the best
            # or its rival (those the final test needs are scored there).
            gp = float(self.config.gate_probability)
            margin = np.log(gp / (1.0 - gp))
            upper = ll_c - np.log(kappa).sum()
            score = np.full(len(cands), -np.inf)
            run = -np.inf
            for q in np.argsort(-upper, kind="stable").tolist():
                if upper[q] < run - margin:
                    break
                score[q] = assigned_score(cands[q:q + 1], lik_c[q:q + 1])[0]
                run = max(run, score[q])
            v = cands[int(np.argmax(score))]
            msgs = [np.ones((len(rr_), len(kk_))) for rr_, kk_ in blocks]  # BP messages, warm across EM steps
            for it in range(10):
                _, lik = loglik(v[None])
                lik = lik[0]
                # E-step: each scan's association marginals under the one-to-one constraint.
                w = np.zeros_like(lik)
                for b_, (rr_, kk_) in enumerate(blocks):
                    ix = np.ix_(rr_, kk_)
                    w[ix], _, msgs[b_] = association_marginals_bp(lik[ix] / np.maximum(kappa[rr_], 1e-300)[:, None],
                                                                  tol=1e-6, messages=msgs[b_])
                # M-step: information-weighted least squares of the common velocity.
                Im = np.einsum("rk,rkij->rij", w, A)
                bm = np.einsum("rk,rki->ri", w, BD)
                I_all, b_all = Im.sum(0), bm.sum(0)
                v_new = np.linalg.solve(I_all + P0i, b_all)
                if np.max(np.abs(v_new - v)) < 1e-3:
                    v = v_new
                    break
                v = v_new
            # Identified only if no distinct velocity (outside the gate of the estimate's
            # covariance) explains the reports nearly as well: posterior odds of the best
            # mode against any rival at least gate_probability / (1 - gate_probability).
            Cv_all = np.linalg.inv(I_all + P0i)
            dv = cands - v
            far = np.einsum("vi,ij,vj->v", dv, np.linalg.inv(Cv_all), dv) > chi2_gate(3, gp)
            best = assigned_score(v[None], loglik(v[None])[1])[0]
            late = ~np.isfinite(score) & far & (upper > best - margin)
            if late.any():
                score[late] = assigned_score(cands[late], lik_c[late])
            if far.any() and np.max(score[far]) > best - margin:
                self.stats["cohort_ambiguous"] += 1
                if S == 1 and ip["cohort_hold"]:
                    # Hold the decision: these members take no report of this scan, and the
                    # reports they could have made start no track; the next scan is registered
                    # together with this one (a lattice shift that fits one scan's noise seldom
                    # fits two, and a member missed in one is seldom missed in both).
                    h = self._next_hold
                    self._next_hold += 1
                    self._holds[h] = (t, Z[js].copy(), RZ[js].copy(), sensor.id)
                    c["hold"][rows_m] = h
                    held_rows[rows_m] = True
                    held_dets[det_of_z[js]] = True
                    self.stats["cohort_held"] += len(mem)
                else:
                    c["hold"][rows_m] = -1
                continue
            c["hold"][rows_m] = -1
            # Per member: its information and pair scores summed over its scans.
            Im_m = np.zeros((len(mem), 3, 3))
            bm_m = np.zeros((len(mem), 3))
            np.add.at(Im_m, r_m, Im)
            np.add.at(bm_m, r_m, bm)
            has = np.zeros(len(mem), bool)
            now = r_s == 0
            has[r_m[now]] = w[now].sum(axis=1) > 0.5  # members whose report this scan most likely holds
            if has.sum() < need + 1:
                continue
            # Members' own displacement velocities and their noise: the spread not explained by noise.
            Im_h, bm_h = Im_m[has], bm_m[has]
            u = np.linalg.solve(Im_h, bm_h[..., None])[..., 0]
            Cu = np.linalg.inv(Im_h)
            Su = np.cov(u.T, bias=False).reshape(3, 3) - Cu.mean(axis=0)
            ev, evec = np.linalg.eigh(0.5 * (Su + Su.T))
            spread = (evec * np.maximum(ev, 0.0)) @ evec.T + sigma_f**2 * np.eye(3)
            # Pair scores (gradients of the pair log-likelihood at v) and their spread.
            sc_mj = BD - (A @ v)  # (r, k, 3)
            sbar_r = np.einsum("rk,rki->ri", w, sc_mj)
            Iobs_r = Im - (np.einsum("rk,rki,rkj->rij", w, sc_mj, sc_mj) - sbar_r[:, :, None] * sbar_r[:, None, :])
            Iobs_m = np.zeros((len(mem), 3, 3))
            sbar = np.zeros((len(mem), 3))
            np.add.at(Iobs_m, r_m, Iobs_r)
            np.add.at(sbar, r_m, sbar_r)
            I_obs = Iobs_m.sum(0)
            for a in range(len(mem)):
                # The others' posterior of the common velocity (population prior included),
                # widened by the members' spread about it: this member's new prior N(m_o, G).
                # Information observed, not complete-data: the association is not known, so
                # each member's information loses the variance of its pair scores under the
                # association weights (Louis' missing information); one Newton step from the
                # joint mode v drops the member's own score.
                Io = I_obs - Iobs_m[a] + P0i
                eo, evo = np.linalg.eigh(0.5 * (Io + Io.T))
                Cv_o = (evo / np.maximum(eo, 1.0 / (vmax**2))) @ evo.T
                m_o = v - Cv_o @ sbar[a]
                G = Cv_o + spread
                Gi = np.linalg.inv(G)
                # It replaces the population prior N(0, P0) the track holds: a pseudo-
                # measurement z of information W = G^-1 - P0^-1 with W z = G^-1 m_o (the
                # negative part of W clipped: where the cohort knows less than the prior,
                # e.g. vertically at long range, the prior stays).
                ew, evw = np.linalg.eigh(0.5 * (Gi - P0i + (Gi - P0i).T))
                keep = ew > 1e-12 * max(float(ew[-1]), 1e-300)
                if not keep.any() or ew[-1] <= 0.0:
                    continue
                W = (evw[:, keep] * ew[keep]) @ evw[:, keep].T
                v_o = (evw[:, keep] / ew[keep]) @ (evw[:, keep].T @ (Gi @ m_o))
                row = cand[mem[a]]
                x, P = c["x"][row], c["P"][row]  # (M, d) / (M, d, d) for an IMM, else (d,) / (d, d)
                # Information-form gain (W may be singular): K = P H^T (I + W H P H^T)^-1 W.
                K = P[..., :, 3:6] @ np.linalg.solve(np.eye(3) + W @ P[..., 3:6, 3:6], np.broadcast_to(W, P[..., 3:6, 3:6].shape))
                x = x + (K @ (v_o - x[..., 3:6])[..., None])[..., 0]
                P = P - K @ P[..., 3:6, :]
                c["x"][row], c["P"][row] = x, 0.5 * (P + np.swapaxes(P, -1, -2))
                self.stats["cohort_velocity"] += 1
        return held_rows, held_dets

    def _vertical_scale(self, c):
        """Each track's factor (n,) on the up-axis process noise, or None when not adapted."""
        vn = self.config.vertical_noise
        if not vn["adapt"]:
            return None
        return np.clip(np.exp(c["log_qv"]), float(vn["min_scale"]), float(vn["max_scale"]))

    def _adapt_vertical_noise(self, prior, post, at, aw):
        r"""Covariance matching of each updated track's vertical process-noise level (in place).

        A consistent filter's height correction :math:`\delta_k = u^+_k - u^-_k` is
        zero-mean with variance :math:`V_k = P^-_{uu} - P^+_{uu}` (:math:`K S K^T` of the
        height row), and successive corrections are independent (its innovations are
        white). A velocity error does not show in one correction (a 3 m/s error moves the
        height 0.3 m between 0.1 s reports against metres of elevation noise), but in a run
        of same-signed ones, so the statistic is the fading-memory sum (memory ``T`` =
        ``vertical_noise.memory_s``, :math:`a = e^{-\Delta t/T}`, weights :math:`w_k`):

        .. math::

            m_k = a\, m_{k-1} + w_k \delta_k,\qquad v_k = a^2 v_{k-1} + w_k^2 V_k,\qquad
            \epsilon_k = m_k^2 / v_k

        with mean 1 when the filter is consistent, above 1 for a drone whose climb rate
        changes faster than the up-axis densities allow. The log of the track's factor
        ``s`` on every mode's up-axis density takes a Robbins-Monro step towards
        :math:`E[\epsilon] = 1`:

        .. math::

            \log s \leftarrow \operatorname{clip}\left(\log s + g\, w_k
            (\min(\epsilon_k, \epsilon_{max}) - 1),\ -\log s_{max}, \log s_{max}\right)

        with :math:`w_k = \beta_k (1 - P^+_{uu} / P^-_{uu})`, the association weight
        :math:`\beta_k` times the fraction of the height variance the update removed (an
        azimuth-only report, which says little of the height, moves ``s`` little). The
        factor applied at prediction is ``s`` clipped to ``[min_scale, max_scale]``
        (:meth:`_vertical_scale`).
        Range-parameterised group members, and tracks updated by several weighted
        hypotheses of one scan (a soft associator's), are left alone.
        """
        vn = self.config.vertical_noise
        if not vn["adapt"] or not len(at):
            return
        c = self._cols
        x0, P0 = self._est.mean_cov(prior)
        x1, P1 = self._est.mean_cov(post)
        v0, v1 = P0[:, 2, 2], P1[:, 2, 2]
        dv = v0 - v1
        ok = (dv > 1e-3 * v0) & (c["group"][at] < 0) & (np.bincount(at, minlength=len(c["id"]))[at] == 1)
        if not np.any(ok):
            return
        # Fading-memory sum of the corrections and its variance (the corrections of a
        # consistent filter are independent: its innovations are white).
        a = np.exp(-np.maximum(self._scan_t - c["t"][at], 0.0) / float(vn["memory_s"]))
        w = np.where(ok, dv / v0, 0.0) * aw
        c["dz_sum"][at] = a * c["dz_sum"][at] + w * (x1[:, 2] - x0[:, 2])
        c["dz_var"][at] = a * a * c["dz_var"][at] + w * w * np.where(ok, dv, 0.0)
        eps = np.where(ok, c["dz_sum"][at] ** 2 / np.maximum(c["dz_var"][at], 1e-12), 1.0)
        eps = np.minimum(eps, float(vn["max_normalised_correction"]))
        step = float(vn["gain"]) * w * (eps - 1.0)
        hi = np.log(float(vn["max_scale"]))
        lo = -hi
        c["log_qv"][at] = np.clip(c["log_qv"][at] + step, lo, hi)

    def _revert_unobserved_height(self, pred, dt_s: np.ndarray, smask: np.ndarray, since_height_s=None):
        """Height of tracks that only azimuth-only sensors have seen: an Ornstein–Uhlenbeck
        reversion to the initiation prior, in place on the predicted columns.

        Azimuths say nothing about height, so such a track's height is known only through
        the prior ``init.height_prior_m`` +- ``height_sigma_m`` (vertical velocity: 0 +-
        ``velocity_sigma_vertical_mps``, a drone's climb rate; ``velocity_sigma_mps`` when
        null); under the motion model's random walk alone its variance
        grows without bound (hundreds of metres after a minute), and an acoustic false
        alarm's elevation then gates it and lifts it kilometres. Drones fly within a
        bounded height band: exact OU discretisation over ``dt`` with time constant
        ``init.height_reversion_s`` (``a = exp(-dt/tau)``):

        .. math:: u' = u_0 + a (u - u_0),\\quad P' = A P A^T + (1 - a^2)\\,\\sigma_u^2 e_u e_u^T

        (and likewise the vertical velocity towards 0), so the variance tends to the
        prior's instead of growing. Tracks with a height-measuring hit are left alone
        while it is recent: a passive track (no radar/ADS-B hit) whose last elevation hit
        is older than ``init.height_memory_s`` (``since_height_s``, s) reverts again. One
        elevation report, often an acoustic false alarm that gated a track whose height
        was the prior's (the array's clutter falls anywhere in elevation, the track's
        predicted elevation spans tens of degrees, so the likelihood ratio cannot tell),
        would otherwise hold the height hundreds of metres off for as long as only
        azimuths follow; a real acoustic track is hit every scan and is left alone.
        """
        ip = self.config.init
        tau = float(ip["height_reversion_s"])
        if tau <= 0 or not len(smask):
            return
        unobserved = (smask & np.uint64(self._height_bits)) == 0
        mem = ip["height_memory_s"]
        mem = tau if mem is None else float(mem)
        if since_height_s is not None and mem >= 0:
            passive = (smask & np.uint64(self._localising_bits)) == 0
            unobserved |= passive & (since_height_s > mem)
        sel = np.flatnonzero(unobserved)
        if not len(sel):
            return
        a = np.exp(-dt_s[sel] / tau)
        x, P = pred["x"], pred["P"]
        shape = (len(sel),) + (1,) * (x.ndim - 2)  # broadcast over IMM modes
        ab = a.reshape(shape)
        for i, mean, sig in ((2, float(ip["height_prior_m"]), float(ip["height_sigma_m"])),
                             (5, 0.0, float(ip["velocity_sigma_mps"] if ip["velocity_sigma_vertical_mps"] is None
                                            else ip["velocity_sigma_vertical_mps"]))):
            x[sel, ..., i] = mean + ab * (x[sel, ..., i] - mean)
            Ps = P[sel]
            Ps[..., i, :] *= ab[..., None]
            Ps[..., :, i] *= ab[..., None]
            Ps[..., i, i] += (1.0 - ab**2) * sig**2
            P[sel] = Ps

    def _gate(self, sensor, meas_all, z_all, pred, x6, reach=None):
        """Gated pairs (track, det), their log-likelihood and NIS, and the coverage mask.

        ``reach``: ``(excess_m, sigma_r_m)`` of :func:`range_beyond_sensor` for the tracks
        (None: no coverage gate)."""
        cfg = self.config
        N, M = len(x6), len(z_all)
        meas0 = meas_all.take(np.zeros(1, np.int64)) if getattr(meas_all, "n_rows", 1) > 1 else meas_all
        zhat = np.asarray(meas0.h(x6), float)
        dim = zhat.shape[1]
        gamma = chi2_gate(dim, float(cfg.gate_probability))
        rel = x6[:, :3] - sensor.position_array
        rng = np.linalg.norm(rel, axis=1)
        finite = np.all(np.isfinite(zhat), axis=1)
        covered = finite & (rng <= sensor.coverage_range_m)
        # A sensor reports only targets inside its range: a track whose range from the
        # sensor exceeds max_range_m by more than the gate's sigmas of its range
        # uncertainty (sqrt(u^T P u) along the line of sight u) cannot be the source of
        # this sensor's detections. Without this, a track whose unobserved height has
        # grown vague (azimuth-only sensors) is pulled anywhere by an acoustic false
        # alarm's elevation from far outside the array's reach.
        reachable = np.ones(N, bool)
        if cfg.gate_coverage and reach is not None and N:
            excess, sig_r = reach
            reachable = excess <= np.sqrt(chi2_gate(1, float(cfg.gate_probability))) * sig_r
        if sensor.type == "camera":
            cam = self._cam_model[sensor.id]
            uv, front = cam.project(x6[:, :3])
            covered &= front & cam.in_image(uv)
        R_all = np.asarray(meas_all.R(), float)
        R_all = R_all if R_all.ndim == 3 else R_all[None]
        rdiag = np.diagonal(R_all, axis1=1, axis2=2)
        scale = np.sqrt(rdiag.max(axis=0))
        # Each track's mode-matched predictions, once: y0 (N, M, dim) is the combined
        # prediction's offset from each mode's own, S0 = A + R0 its innovation covariance
        # with the first report's noise R0.
        shared = (
            getattr(self._est.filter, "additive_noise", False)
            and getattr(meas_all, "prediction_row_invariant", lambda: False)()
        )
        if cfg.spatial_gate or shared:
            y0, S0, logc0 = self._est.mode_innovations(pred, meas0, zhat)
            R0m = np.asarray(meas0.R(), float).reshape(-1, dim, dim)[0]
        if cfg.spatial_gate:
            # The ball must hold every mode's gate ellipse (see below): each mode's own
            # predicted measurement is offset from the combined one by y0.
            R0 = np.diagonal(R0m)
            sdiag = np.diagonal(S0, axis1=-2, axis2=-1) + (rdiag.max(axis=0) - R0)
            off = np.linalg.norm(np.where(np.isfinite(y0), y0, 0.0) / scale, axis=-1)
            radius = np.max(off + np.sqrt(gamma * np.max(sdiag / scale**2, axis=-1)), axis=1) * 1.0001
            radius = np.where(finite & np.isfinite(radius), radius, 0.0)
            angle_dims = np.flatnonzero(getattr(meas_all, "angle_mask", np.zeros(dim, bool)))
            zq = np.where(finite[:, None], zhat, 1e12)
            pt, pdet = coarse_gate_pairs(zq, radius, z_all, scale, angle_dims)
        else:
            pt = np.repeat(np.arange(N), M)
            pdet = np.tile(np.arange(M), N)
        if len(pt) == 0:
            e = np.zeros(0)
            return pt, pdet, e, e.copy(), covered
        # An IMM's predicted measurement density is the mixture sum_j c_j N(y_j; 0, S_j),
        # not the Gaussian of its first two moments: a manoeuvre that only the
        # high-noise mode explains lies in that mode's tail-heavy component but outside
        # the moment-matched ellipse (whose weight on that mode is c_j). So a pair is
        # gated if it lies inside any mode's chi-square gate (the mixture mass outside
        # this union is at most 1 - gate_probability), and its log-likelihood is the
        # mixture's, as in the IMM update. Without an IMM, M = 1 and this is the usual gate.
        if shared:
            # Every report of the scan predicts the same h(x) and Jacobian and the filter's
            # noise is additive, so a pair's innovation is y = (z_j - zhat_i) + y0_i (angles
            # wrapped) and S = (S0_i - R0) + R_j: no pair is linearised again.
            y = meas_all.residual(z_all[pdet][:, None, :] - zhat[pt][:, None, :] + y0[pt], 0.0)
            S = S0[pt] + (R_all[pdet] if len(R_all) > 1 else R_all)[:, None] - R0m
            logc = logc0[pt]
        else:
            rows = {k: v[pt] for k, v in pred.items()}
            y, S, logc = self._est.mode_innovations(rows, meas_all.take(pdet), z_all[pdet])
        # Pairs whose prior is diffuse in a measured angle are gated (and weighed) by the
        # Laplace approximation at their iterated posterior mode, as their update is made
        # (EKF.refine_innovation): not by the prior linearisation, which is far off there.
        # Range-parameterised group members keep the one-step update (Tracker._scan_update)
        # and so their prior linearisation here too.
        # Pairs beyond _REFINE_GATE_FACTOR gates under the prior linearisation are left
        # as they are: they are most of the diffuse pairs (at 300 drones 17k of 27k
        # pair-modes a run) and their mode search is what costs (a few ms a scan there).
        y, S = self._est.refine_pair_innovations(pred, pt, pdet, meas_all, z_all, y, S,
                                                 skip=self._cols["group"][pt] >= 0,
                                                 max_nis=_REFINE_GATE_FACTOR * gamma)
        # Jitter only the (rare) innovation covariances that do not factor, never crash.
        nis_m, logdet, jitter = nis_logdet(y.reshape(-1, dim), S.reshape(-1, dim, dim))
        nis_m, logdet = nis_m.reshape(y.shape[:2]), logdet.reshape(y.shape[:2])
        self.stats["jittered_innovations"] += int(np.count_nonzero(jitter))
        ll_m = -0.5 * (nis_m + logdet + dim * np.log(2.0 * np.pi)) + logc
        top = np.max(np.where(np.isfinite(ll_m), ll_m, -np.inf), axis=1, keepdims=True)
        top = np.where(np.isfinite(top), top, 0.0)
        ll = top[:, 0] + np.log(np.sum(np.exp(ll_m - top), axis=1))
        nis = np.min(np.where(np.isfinite(nis_m), nis_m, np.inf), axis=1)
        ok = np.isfinite(nis) & (nis <= gamma) & np.isfinite(ll) & reachable[pt]
        return pt[ok], pdet[ok], ll[ok], nis[ok], covered

    def _mixture_update(self, pred, new_cols, at, aw, gain, hit_gain, updated):
        """JPDA update: moment-matched mixture of 'missed' and each weighted pair.

        With an IMM, hypothesis h (miss, or pair) of weight w_h leaves mode j with
        probability mu_h[j] (the predicted mode probabilities for the miss, the updated
        ones for a pair), so p(h, j | Z) = w_h mu_h[j]. The track's mode probabilities
        are the sums over h, and mode j's state is the mixture over h with the weights
        p(h | j, Z) = w_h mu_h[j] / sum_h' w_h' mu_h'[j] (IMM-PDA, Blom & Bloem 2000):
        a report that only the manoeuvre mode explains moves that mode's state, and
        leaves the hover mode's at its prediction instead of spreading it over both."""
        c = self._cols
        est_cols = self._est.columns()
        tracks = np.unique(at)
        local = np.searchsorted(tracks, at)
        miss_w = np.clip(1.0 - np.bincount(local, weights=aw, minlength=len(tracks)), 0.0, 1.0)
        owner = np.concatenate([np.arange(len(tracks)), local])
        w = np.concatenate([miss_w, aw])
        xs = np.concatenate([pred["x"][tracks], new_cols["x"]])
        Ps = np.concatenate([pred["P"][tracks], new_cols["P"]])
        if "mu" in est_cols:
            mus = np.concatenate([pred["mu"][tracks], new_cols["mu"]])
            mean, cov, c["mu"][tracks] = _imm_hypothesis_mixture(xs, Ps, mus, w, owner, len(tracks))
        else:
            mean, cov = _gauss_mixture(xs, Ps, np.maximum(w, 1e-300), owner, len(tracks))
        c["x"][tracks], c["P"][tracks] = mean, cov
        is_hit = (1.0 - miss_w) >= 0.5
        best = np.full(len(tracks), -np.inf)
        np.maximum.at(best, local, gain)
        hit_gain[tracks[is_hit]] = best[is_hit]
        updated[tracks[is_hit]] = True
        # Every mixed state now refers to the scan time, hit or (mostly) missed.
        c["t"][tracks] = self._scan_t

    def _formation_velocity(self, t: float):
        r"""Group-motion pseudo-measurement of each confirmed track's velocity (in place).

        Members of a formation fly one velocity: model a track's velocity as the
        group's plus a station-keeping spread, :math:`v_i = v_g + \delta_i`,
        :math:`\delta_i \sim N(0, \sigma_f^2 I)` (``init.formation_sigma_mps``).
        The confirmed tracks within ``init.group_radius_m`` of track i (at least
        ``init.group_min_tracks``) estimate :math:`v_g` by their mean
        :math:`\bar v`; the track is updated with the linear pseudo-measurement

        .. math::  z = \bar v = H x + w,\quad H = [0\ I_3\ 0],\quad
                   R = C + \sigma_f^2 I_3 + \bar P_v

        (C the sample covariance of the neighbours' velocities; :math:`\bar P_v`
        their mean velocity covariance, not divided by their number: their errors
        are correlated through the reports they share, and fully correlated errors
        leave the mean as uncertain as one of them). Neighbours that disagree make
        R large, and a track whose velocity is outside the
        ``gate_probability`` chi-square gate of :math:`\bar v` is not a member and
        is left alone; so is a neighbour whose velocity differs from the track's
        beyond the chi-square gate of :math:`P_{v,i} + P_{v,j} + 2\sigma_f^2 I` (a
        different group). A swapped report can then not carry a member's velocity
        (and with it the track) onto a neighbour: the mean velocity of a group is
        the same whichever member took which report. Run once per scan of a
        range-measuring sensor; Joseph-form update of every IMM mode but the one of
        largest process noise (leaving the formation), mode probabilities
        unchanged. Frame: ENU m/s.
        """
        cfg = self.config
        radius = float(cfg.init["group_radius_m"])
        need = int(cfg.init["group_min_tracks"])
        sigma_f = float(cfg.init["formation_sigma_mps"])
        c = self._cols
        conf = np.flatnonzero((c["status"] == CONFIRMED) & (c["group"] < 0))
        if radius <= 0 or sigma_f <= 0 or len(conf) < need + 1:
            return
        xn, Pn = self._est.mean_cov({k: c[k][conf] for k in self._est.columns()})
        pos = xn[:, :3] + xn[:, 3:] * (t - c["t"][conf])[:, None]
        from scipy.spatial import cKDTree

        pairs = cKDTree(pos).query_pairs(radius, output_type="ndarray")
        if len(pairs) == 0:
            return
        v = xn[:, 3:]
        gp = float(cfg.gate_probability)
        # Neighbours of one formation fly one velocity: a pair whose velocities differ by
        # more than the chi-square gate of P_v,a + P_v,b + 2 sigma_f^2 I are two groups.
        a, b = pairs[:, 0], pairs[:, 1]
        dv = v[a] - v[b]
        Sp = Pn[a, 3:, 3:] + Pn[b, 3:, 3:] + 2.0 * sigma_f**2 * np.eye(3)
        pairs = pairs[np.einsum("ni,ni->n", dv, np.linalg.solve(Sp, dv[..., None])[..., 0]) <= chi2_gate(3, gp)]
        if len(pairs) == 0:
            return
        i = np.concatenate([pairs[:, 0], pairs[:, 1]])
        j = np.concatenate([pairs[:, 1], pairs[:, 0]])
        m = len(conf)
        n = np.bincount(i, minlength=m).astype(float)
        sv = np.zeros((m, 3))
        np.add.at(sv, i, v[j])
        svv = np.zeros((m, 3, 3))
        np.add.at(svv, i, v[j][:, :, None] * v[j][:, None, :])
        sP = np.zeros((m, 3, 3))
        np.add.at(sP, i, Pn[j, 3:, 3:])
        k = np.flatnonzero(n >= max(need, 2))
        if not len(k):
            return
        nk = n[k]
        vbar = sv[k] / nk[:, None]
        C = (svv[k] - nk[:, None, None] * vbar[:, :, None] * vbar[:, None, :]) / (nk - 1.0)[:, None, None]
        Pbar = sP[k] / nk[:, None, None]
        # The neighbours' errors are correlated (they share ambiguous reports), so their
        # mean is bounded as uncertain as one of them (Pbar, not Pbar / n).
        R = C + sigma_f**2 * np.eye(3) + Pbar
        # Membership: the track's own velocity inside the chi-square gate of the group's.
        y = vbar - xn[k, 3:]
        S = Pn[k, 3:, 3:] + R
        member = np.einsum("ni,ni->n", y, np.linalg.solve(S, y[..., None])[..., 0]) <= chi2_gate(3, gp)
        k, vbar, R = k[member], vbar[member], R[member]
        if not len(k):
            return
        rows = conf[k]
        x, P = c["x"][rows], c["P"][rows]
        d = x.shape[-1]
        if x.ndim == 3:  # IMM: (n, M, d), every mode updated with the same pseudo-measurement
            R = np.broadcast_to(R[:, None], (len(k), x.shape[1], 3, 3))
            vbar = np.broadcast_to(vbar[:, None], (len(k), x.shape[1], 3))
        S = P[..., 3:6, 3:6] + R
        K = P[..., :, 3:6] @ np.linalg.inv(S)
        x = x + (K @ (vbar - x[..., 3:6])[..., None])[..., 0]
        H = np.zeros((3, d))
        H[:, 3:6] = np.eye(3)
        IKH = np.eye(d) - K @ H
        P = IKH @ P @ np.swapaxes(IKH, -1, -2) + K @ R @ np.swapaxes(K, -1, -2)
        P = 0.5 * (P + np.swapaxes(P, -1, -2))
        if x.ndim == 3:
            # Station keeping is a property of the formation-flying modes; the mode of
            # largest process noise (the manoeuvre: leaving the formation) keeps its own
            # estimate, so a drone that breaks away is followed by the IMM as before.
            f = self._free_mode
            x[:, f], P[:, f] = c["x"][rows][:, f], c["P"][rows][:, f]
        c["x"][rows], c["P"][rows] = x, P
        self.stats["formation_updates"] += len(rows)

    def _prune_groups(self):
        c = self._cols
        g = c["group"]
        if not np.any(g >= 0):
            return
        if float(self.config.init["rp_merge_overlap"]) > 0:
            self._merge_group_members()
        grp = np.flatnonzero((g >= 0) & (c["status"] != DELETED))
        if not len(grp):
            return
        labels, inv = np.unique(g[grp], return_inverse=True)
        best = np.full(len(labels), -np.inf)
        np.maximum.at(best, inv, c["llr"][grp])
        drop = c["llr"][grp] < best[inv] - float(self.config.init["rp_prune_llr"])
        seen_by = np.bitwise_count(c["smask"][grp])
        mp = float(self.config.init["rp_merge_probability"])
        if mp > 0 and len(grp) > 1:
            # Hypotheses that a second sensor's bearings have brought to the same point are
            # one hypothesis: each new bearing now has the same likelihood under both, so
            # their score gap is frozen and pruning by score would never decide. A member
            # whose position is inside the chi-square(3) quantile mp of the summed
            # covariances about the group's best member (both seen by two sensors, so the
            # range is observed) goes; the best carries the group on.
            order = np.lexsort((-c["llr"][grp], inv))
            head = np.r_[True, inv[order][1:] != inv[order][:-1]]
            best_local = np.zeros(len(labels), np.int64)
            best_local[inv[order][head]] = order[head]
            x6, P6 = self._est.mean_cov({k: c[k][grp] for k in self._est.columns()})
            b = best_local[inv]
            d = x6[:, :3] - x6[b, :3]
            S = P6[:, :3, :3] + P6[b, :3, :3]
            m2 = np.einsum("ni,ni->n", d, np.linalg.solve(S, d[..., None])[..., 0])
            same = (m2 <= chi2_gate(3, mp)) & (np.arange(len(grp)) != b) & (seen_by >= 2) & (seen_by[b] >= 2)
            drop |= same
        c["status"][grp[drop]] = DELETED
        alive = ~drop
        counts = np.bincount(inv[alive], minlength=len(labels))
        # The last hypothesis leaves its group once a second sensor has seen it
        # (range becomes observable); it then earns confirmation like any new track.
        release = alive & (counts[inv] == 1) & (seen_by >= 2)
        rel = grp[release]
        if len(rel) and self.config.init["rp_duplicate_gate"]:
            dup = self._duplicates_ordinary(rel)
            c["status"][rel[dup]] = DELETED
            self.stats["rp_duplicates"] += int(dup.sum())
            rel = rel[~dup]
        c["group"][rel] = -1
        c["hist"][rel] = np.uint64(1)
        c["n_opp"][rel] = 1

    def _duplicates_ordinary(self, rows: np.ndarray) -> np.ndarray:
        """Bool per row: its position lies in an ordinary track's chi-square gate.

        A range-parameterised group starts from bearings no track took; when its last
        hypothesis would leave the group at a point an ordinary (non-group) track
        already holds -- position difference inside the ``gate_probability`` quantile
        of chi-square(3) under the summed covariances -- it is that track's target,
        and releasing it would make a second track that splits the target's bearings
        with the first (each miss of one is the other's hit, so neither is deleted).
        """
        c = self._cols
        other = np.flatnonzero((c["group"] < 0) & (c["status"] != DELETED))
        if not len(other):
            return np.zeros(len(rows), bool)
        x6, P6 = self._est.mean_cov({k: c[k][np.concatenate([rows, other])] for k in self._est.columns()})
        n = len(rows)
        d = x6[:n, None, :3] - x6[None, n:, :3]
        S = P6[:n, None, :3, :3] + P6[None, n:, :3, :3]
        m2 = np.einsum("rni,rni->rn", d, np.linalg.solve(S, d[..., None])[..., 0])
        return np.any(m2 <= chi2_gate(3, float(self.config.gate_probability)), axis=1)

    def _merge_group_members(self):
        r"""Merge the members of a range-parameterised group whose posteriors overlap (in place).

        A group is one target's Gaussian-mixture posterior over range: component
        :math:`i` has weight :math:`w_i \propto e^{\ell_i}` (its score; the members
        start with equal prior weights) and state :math:`N(x_i, P_i)`. Once a second
        sensor's bearings pull two members onto the same point, they are the same
        component: every new bearing has the same likelihood under both, so their score
        gap no longer grows and pruning by ``init.rp_prune_llr`` never decides. Overlap
        is the Bhattacharyya coefficient of the two 6-D posteriors,

        .. math::  BC = e^{-D_B},\quad D_B = \tfrac18 d^T \bar P^{-1} d
                   + \tfrac12 \ln \frac{|\bar P|}{\sqrt{|P_i||P_j|}},\quad
                   \bar P = \tfrac12 (P_i + P_j),

        (1 for identical posteriors; ``BC / 2`` bounds the error of the best test
        telling them apart). A member updated by this scan whose BC with the group's
        best (highest score, also updated by it) is at least ``init.rp_merge_overlap``,
        both seen by two sensors (range observed), is merged into it by moment matching
        per IMM mode (component weights :math:`w_i \mu_{i,r}`), and the merged score is
        that of the union of the two hypotheses, :math:`\ln((e^{\ell_i} + e^{\ell_j}) / 2)`.
        A group left with one member is released as an ordinary track (see
        ``_prune_groups``).
        """
        c = self._cols
        t = self._scan_t
        seen2 = np.bitwise_count(c["smask"]) >= 2
        cand = np.flatnonzero((c["group"] >= 0) & (c["status"] != DELETED) & (c["t"] == t) & seen2)
        if len(cand) < 2:
            return
        labels, inv = np.unique(c["group"][cand], return_inverse=True)
        order = np.lexsort((-c["llr"][cand], inv))
        head = np.r_[True, inv[order][1:] != inv[order][:-1]]
        best_local = np.zeros(len(labels), np.int64)
        best_local[inv[order][head]] = order[head]
        b = best_local[inv]
        other = np.flatnonzero(np.arange(len(cand)) != b)
        if not len(other):
            return
        x6, P6 = self._est.mean_cov({k: c[k][cand] for k in self._est.columns()})
        i, j = other, b[other]
        d = x6[i] - x6[j]
        Pm = 0.5 * (P6[i] + P6[j])
        try:
            m2 = np.einsum("ni,ni->n", d, np.linalg.solve(Pm, d[..., None])[..., 0])
        except np.linalg.LinAlgError:
            return
        ld_m, ld_i, ld_j = (np.linalg.slogdet(A)[1] for A in (Pm, P6[i], P6[j]))
        bc = np.exp(-(m2 / 8.0 + 0.5 * (ld_m - 0.5 * (ld_i + ld_j))))
        ok = bc >= float(self.config.init["rp_merge_overlap"])
        if self.config.init["rp_merge_located"]:
            # Members that the bearings of init.min_sensors distinct passive sensors have
            # located (every one of them has hit both) no longer stand for different ranges:
            # the range is observed, and what keeps two of them apart is where their
            # linearisations and priors left them (passive seed 16: two members 40-60 m apart,
            # both at sigma 50-60 m, score gap 4.4 for 20 s, the drone unconfirmed). They are
            # merged when the merged posterior is itself located (horizontal sigma within the
            # confirmation bound): moment matching keeps their spread in the covariance.
            npass = np.bitwise_count(c["smask"][cand] & np.uint64(self._passive_bits))
            loc = (npass[i] >= self._passive_need) & (npass[j] >= self._passive_need) & ~ok
            if loc.any():
                wi = 1.0 / (1.0 + np.exp(np.clip(c["llr"][cand[j]] - c["llr"][cand[i]], -700, 700)))
                xbar = wi[:, None] * x6[i] + (1.0 - wi)[:, None] * x6[j]
                di, dj = x6[i] - xbar, x6[j] - xbar
                Pmix = (wi[:, None, None] * (P6[i] + di[:, :, None] * di[:, None, :])
                        + (1.0 - wi)[:, None, None] * (P6[j] + dj[:, :, None] * dj[:, None, :]))
                ok |= loc & (_horizontal_var_max(Pmix) <= self._confirm_sigma_m**2)
        if not ok.any():
            return
        src, dst = cand[i[ok]], cand[j[ok]]
        heads = np.unique(dst)
        rows = np.concatenate([heads, src])
        owner = np.searchsorted(heads, np.concatenate([heads, dst]))
        llr = c["llr"][rows]
        top = np.full(len(heads), -np.inf)
        np.maximum.at(top, owner, llr)
        w = np.exp(llr - top[owner])
        tot = np.bincount(owner, weights=w, minlength=len(heads))
        cnt = np.bincount(owner, minlength=len(heads))
        if "mu" in c:
            x, P, mu = c["x"][rows], c["P"][rows], c["mu"][rows]
            n, M = mu.shape
            a = (w[:, None] * mu).reshape(-1)
            own = (owner[:, None] * M + np.arange(M)[None]).reshape(-1)
            xm, Pmix = _gauss_mixture(x.reshape(n * M, -1), P.reshape((n * M,) + P.shape[2:]),
                                      np.maximum(a, 1e-300), own, len(heads) * M)
            mum = np.bincount(own, weights=a, minlength=len(heads) * M).reshape(len(heads), M)
            c["x"][heads] = xm.reshape((len(heads), M) + x.shape[2:])
            c["P"][heads] = Pmix.reshape((len(heads), M) + P.shape[2:])
            c["mu"][heads] = mum / mum.sum(1, keepdims=True)
        else:
            c["x"][heads], c["P"][heads] = _gauss_mixture(c["x"][rows], c["P"][rows], w, owner, len(heads))
        c["llr"][heads] = top + np.log(tot / cnt)
        for k, fn in (("smask", np.bitwise_or), ("rmask", np.bitwise_or), ("t_hit", np.maximum),
                      ("t_hgt", np.maximum), ("n_loc", np.maximum), ("var0", np.maximum)):
            fn.at(c[k], dst, c[k][src])
        np.minimum.at(c["smiss"], dst, c["smiss"][src])
        np.maximum.at(c["mrun"], dst, c["mrun"][src])
        c["llr_max"][heads] = np.maximum(c["llr_max"][heads], c["llr"][heads])
        c["status"][src] = DELETED
        self.stats["rp_merged"] += len(src)

    def _confirm_and_delete(self, t: float, emit: bool, scan: _Scan):
        c, rules = self._cols, self.rules
        # A track that left the coverage of every sensor (margin 1.5x) cannot be updated again.
        x6_all, P6_all = self._est.mean_cov({k: c[k] for k in self._est.columns()})
        pos = x6_all[:, :3]
        outside = self._beyond_every_sensor(pos)
        # A track whose horizontal position is this uncertain no longer locates anything.
        # Largest eigenvalue of the 2x2 horizontal covariance, in closed form.
        lam_max = _horizontal_var_max(P6_all)
        vague = lam_max > rules.max_position_sigma_m**2
        tent = (c["status"] == TENTATIVE) & (c["group"] < 0) & ~outside
        exists = rules.confirms(c["hist"], c["llr"])
        by_cov = bool(self.config.confirm["require_covariance"])
        unlocated = lam_max > self._confirm_sigma_m**2
        loc = self._localised(c)
        newly = tent & exists & loc & (~unlocated if by_cov else True)
        c["status"][newly] = CONFIRMED
        self.stats["tracks_confirmed"] += int(newly.sum())
        dt = t - c["t_hit"]
        in_group = c["group"] >= 0
        drops = rules.drops_tentative(c["n_opp"], dt, c["llr"])
        tent_vague = vague
        if by_cov:
            # Not yet located by its covariance but passing the existence test (M of its
            # last N opportunities hit, or the score): it waits for the covariance to shrink
            # rather than expire after N opportunities; it goes when its hits stop (coast,
            # or the M-of-N window fails) or when it grows vaguer than it was born.
            waiting = tent & unlocated & (rules.hits_in_window(c["hist"]) >= rules.m)
            drops = np.where(waiting, dt > rules.tentative_max_coast_s, drops)
        if self.config.confirm["wait_for_radar_scan"]:
            # Born of a radar/ADS-B report and passing the existence test on other sensors'
            # reports, but not yet located (a second range report is needed): it waits for
            # the radar's next scan of it, at most tentative_max_coast_s from its birth. Its N
            # opportunities may otherwise pass before that scan -- five frames of a 10 Hz
            # camera are half a second of a 1 Hz radar -- and it is dropped, to be reborn of
            # the next radar report and dropped again (attack's bird B2, docs/tracker.md).
            not_scanned = (c["rmask"] & np.uint64(self._radar_bits)) == 0
            wait = (tent & ~loc & (c["n_loc"] >= 1) & not_scanned
                    & (rules.hits_in_window(c["hist"]) >= rules.m) & (t - c["born"] <= rules.tentative_max_coast_s))
            drops = np.where(wait, dt > rules.tentative_max_coast_s, drops)
            tent_vague = vague & (lam_max > c["var0"])
        drop = (c["status"] == TENTATIVE) & np.where(in_group, dt > rules.tentative_max_coast_s, drops)
        drop |= (c["status"] == TENTATIVE) & (outside | (tent_vague & (c["group"] < 0)))
        conf = c["status"] == CONFIRMED
        unseen = self._unseen(c)
        drop |= (c["status"] == TENTATIVE) & (c["group"] < 0) & unseen
        kill = conf & (rules.deletes_confirmed(c["misses"], dt, c["llr"], c["llr_max"]) | outside | vague | unseen)
        self.stats["dropped_unseen"] += int(np.sum(drop & unseen & (c["status"] == TENTATIVE)))
        if kill.any():
            k = np.flatnonzero(kill)
            self.stats["deleted_unseen"] += int(np.sum(unseen[k]))
            self.stats["deleted_misses"] += int(np.sum(c["misses"][k] >= rules.max_misses))
            self.stats["deleted_coast"] += int(np.sum(dt[k] > rules.max_coast_s))
            self.stats["deleted_score"] += int(np.sum((c["llr"][k] < c["llr_max"][k] - rules.llr_drop) | (c["llr"][k] < rules.llr_floor)))
            self.stats["deleted_outside"] += int(np.sum(outside[k]))
            self.stats["deleted_vague"] += int(np.sum(vague[k]))
        drop |= self._duplicates(kill | drop)
        # Snapshots of confirmed tracks updated by this scan.
        upd = np.flatnonzero(conf & ~kill & ~drop & (c["t_hit"] == t))
        if emit and len(upd):
            self._emit.extend(self._snapshots(c, upd, self._used_ids))
        # ... and of confirmed tracks this scan covered but did not detect: a miss is an
        # update too (the track's score fell by ln(1 - P_D)); the snapshot is the
        # prediction to the scan time, with its grown covariance and no detections, so a
        # consumer sees the track at every opportunity rather than a stale last fix.
        # "range" (default): only for a sensor that locates the track alone (radar,
        # ADS-B), whose scans are a radar track's only update opportunities; a passive
        # track is reported at its many bearing hits, and reporting it at each bearing
        # sensor's miss only prolongs ghosts (passive_crlb: false tracks 0.80 -> 0.88/step).
        missed, pred = self._coasted or (None, None)
        coast = self.config.report_coasting
        if coast == "range":  # only misses by a sensor that locates the track alone
            coast = self._sensors[scan.sensor].type in _LOCALISING
        if emit and coast and missed is not None and len(missed) == len(c["id"]):
            # (not a track this scan removes: deleted, or dropped as another track's duplicate)
            cst = np.flatnonzero(conf & ~kill & ~drop & missed & (c["t_hit"] != t))
            if len(cst):
                cols = {**c, **pred, "t": np.full(len(c["id"]), t)}
                self._emit.extend(self._snapshots(cols, cst, None))
        self._coasted = None
        self._remove(drop | kill | (c["status"] == DELETED), kill | (drop & conf), t, emit)

    def _unseen(self, c) -> np.ndarray:
        """Bool per track: a sensor that would see it has missed it too long for it to be there.

        For the sensor types of ``config.shared_visibility`` (RF: a drone's link is heard by
        every direction finder in range; acoustic: its sound by every array within reach) a track that one sensor of the type has detected
        is a target every sensor of the type covering it detects with its P_D. A run of
        misses of one of them whose probability under the track (the product of
        ``1 - P_D x P(inside its range)``, ``mrun``) falls below
        ``delete.miss_run_prob`` rejects the track: the bearings of the other sensors that
        keep it alive meet at a point where no target is (a triangulation ghost of other
        targets' bearings). Only for tracks no range-measuring sensor has detected (a
        radar or ADS-B report locates a track whatever the bearings say) and outside
        range-parameterised groups, whose members share their one sensor's bearings.
        """
        p = float(self.config.delete["miss_run_prob"])
        n = len(c["id"])
        if p <= 0.0 or not n or not len(self._shared_idx):
            return np.zeros(n, bool)
        passive_only = (c["smask"] & np.uint64(self._localising_bits)) == 0
        typed = (c["smask"] & self._shared_bits) != 0
        return passive_only & typed & (c["group"] < 0) & (c["mrun"][:, self._shared_idx].min(axis=1) < np.log(p))

    def _localised(self, c) -> np.ndarray:
        """Bool per track: its detections fix a point, not just a direction.

        A bearing is explained by any point on its ray, so hits of one passive
        sensor confirm only that *something* lies in that direction -- typically
        a target already tracked, whose bearings then confirm a radar false alarm
        or a range hypothesis on the same ray. A track may confirm only when the
        hits it earned locate it: two reports of a range-measuring sensor (radar,
        ADS-B; the birth report counts), or bearings of ``init.min_sensors``
        distinct passive sensors (fewer when the site has fewer, but at least
        two: one sensor's bearings never fix a range), whose rays must
        intersect at the track for all of them to have gated it. And a track
        that a radar's scans covered confirms only once that radar detected it.
        """
        if not self.config.confirm["require_localised"]:
            return np.ones(len(c["id"]), bool)
        passive = np.bitwise_count(c["smask"] & np.uint64(self._passive_bits)).astype(np.int64)
        located = (c["n_loc"] >= 2) | (passive >= self._passive_need)
        # Where a radar has scanned the track, it must have detected it: every drone
        # reflects, so bearings intersecting in radar coverage with no radar report
        # there (P = (1 - P_D)^k for a real target) are a ghost intersection.
        radar_bits = np.uint64(self._radar_bits)
        unseen_by_radar = ((c["rmask"] & radar_bits) != 0) & ((c["smask"] & radar_bits) == 0)
        if len(self._radar_idx) and len(c["id"]):
            # A live radar (reported within init.silent_after_s) whose coverage holds the
            # track will scan it: confirmation waits for its report.
            x6, _ = self._est.mean_cov({k: c[k] for k in self._est.columns()})
            ri = self._radar_idx
            alive = self._last_scan_t[ri] >= self._scan_t - float(self.config.init["silent_after_s"])
            d = np.linalg.norm(x6[:, None, :3] - self._sensor_pos[ri][None], axis=2)
            in_radar = np.any((d <= self._sensor_range[ri][None]) & alive[None], axis=1)
            unseen_by_radar |= in_radar & ((c["smask"] & radar_bits) == 0)
        return located & ~unseen_by_radar

    def _duplicates(self, gone: np.ndarray) -> np.ndarray:
        """Tracks that duplicate a better one (same target): the younger, or the tentative, of a pair.

        Two tracks are one target when their 6-D state difference is inside the
        ``merge_probability`` chi-square quantile of the summed covariances
        (two tracks of one target share measurements, so their difference is far
        smaller than that bound; two targets 20 m apart tracked to a few metres are
        far outside it). Candidate pairs come from a k-d tree on positions.
        """
        c = self._cols
        out = np.zeros(len(c["id"]), bool)
        live = np.flatnonzero(~gone & (c["group"] < 0))
        if len(live) < 2 or self.config.merge_probability <= 0:
            return out
        x6, P6 = self._est.mean_cov({k: c[k][live] for k in self._est.columns()})
        from scipy.spatial import cKDTree

        pairs = cKDTree(x6[:, :3]).query_pairs(float(self.config.merge_radius_m), output_type="ndarray")
        if len(pairs) == 0:
            return out
        i, j = pairs[:, 0], pairs[:, 1]
        d = x6[i] - x6[j]
        S = P6[i] + P6[j]
        try:
            m2 = np.einsum("ni,ni->n", d, np.linalg.solve(S, d[..., None])[..., 0])
        except np.linalg.LinAlgError:
            return out
        same = m2 <= chi2_gate(6, float(self.config.merge_probability))
        if not same.any():
            return out
        i, j = live[i[same]], live[j[same]]
        # Keep the confirmed one, else the older one (smaller id).
        rank_i = (c["status"][i] == CONFIRMED).astype(int) * 2 + (c["id"][i] < c["id"][j])
        rank_j = (c["status"][j] == CONFIRMED).astype(int) * 2 + (c["id"][j] < c["id"][i])
        loser = np.where(rank_i >= rank_j, j, i)
        out[loser] = True
        self.stats["merged"] += len(np.unique(loser))
        return out

    def _delete_stale(self, t: float, emit: bool):
        c, rules = self._cols, self.rules
        if not len(c["id"]):
            return
        dt = t - c["t_hit"]
        conf = c["status"] == CONFIRMED
        kill = conf & (dt > rules.max_coast_s)
        drop = (c["status"] == TENTATIVE) & (dt > rules.tentative_max_coast_s)
        if kill.any() or drop.any():
            self._remove(kill | drop, kill, t, emit)

    def _remove(self, mask: np.ndarray, confirmed_killed: np.ndarray, t: float, emit: bool):
        if not mask.any():
            return
        c = self._cols
        k = np.flatnonzero(confirmed_killed & mask)
        if emit and len(k) and self._emit is not None:
            snaps = self._snapshots(c, k, None, status="deleted")
            self._emit.extend(snaps)
        self.stats["tracks_deleted"] += len(k)
        keep = ~mask
        self._cols = {name: v[keep] for name, v in c.items()}

    def _beyond_every_sensor(self, pos_m: np.ndarray) -> np.ndarray:
        """Bool (n,): ENU points (n, 3) farther than 1.5x the range of every sensor (no sensor can update them)."""
        dist = np.linalg.norm(pos_m[:, None, :] - self._sensor_pos[None], axis=2)
        return ~np.any(dist <= 1.5 * self._sensor_range[None], axis=1)

    def _add_tracks(self, born: Sequence[NewTrack]):
        # A birth that _confirm_and_delete would drop as "outside" (beyond 1.5x the range
        # of every sensor), or whose covariance is not a covariance (non-finite, not
        # positive definite), locates nothing; it is not added. Such a state is an
        # initiator's near-singular information matrix inverted: two elevations of 90 deg
        # put the intersection at 1e19 m with a height variance of 1e67 m^2, and until the
        # next scan deleted it, every innovation covariance of it (H P H^T + R at that
        # scale) was indefinite in floating point: stats["jittered_innovations"].
        P_all = np.array([b.P for b in born], float).reshape(len(born), 6, 6)
        x_all = np.array([b.x for b in born], float).reshape(len(born), 6)
        good = np.all(np.isfinite(P_all.reshape(len(born), -1)), axis=1) & np.all(np.isfinite(x_all), axis=1)
        good &= ~self._beyond_every_sensor(np.where(good[:, None], x_all[:, :3], 0.0))
        if good.any():
            sym = 0.5 * (P_all[good] + np.swapaxes(P_all[good], -1, -2))
            good[good] = np.linalg.eigvalsh(sym)[:, 0] > 0.0
        if not good.all():
            self.stats["rejected_births"] += int(np.count_nonzero(~good))
            born = [b for b, g in zip(born, good) if g]
            if not born:
                return
        k = len(born)
        x6 = np.array([b.x for b in born], float).reshape(k, 6)
        P6 = np.array([b.P for b in born], float).reshape(k, 6, 6)
        self._group_velocity_prior(born, x6, P6)
        new = self._est.init(x6, P6)
        rules = self.rules
        bh = np.array([rules.birth_hits(len(b.detections)) for b in born], np.int64)
        groups = np.array([b.group for b in born], np.int64)
        # Groups get ids unique within this tracker.
        gmap: dict[int, int] = {}
        gid = np.full(k, -1, np.int64)
        for i, g in enumerate(groups.tolist()):
            if g >= 0:
                if g not in gmap:
                    gmap[g] = self._next_id + 10_000_000_000
                gid[i] = gmap[g]
        new.update(
            id=np.arange(self._next_id, self._next_id + k, dtype=np.int64),
            t=np.array([b.t for b in born], float),
            status=np.full(k, TENTATIVE, np.int8),
            llr=np.zeros(k),
            llr_max=np.zeros(k),
            hist=((np.uint64(1) << bh.astype(np.uint64)) - np.uint64(1)).astype(np.uint64),
            n_opp=bh.copy(),
            misses=np.zeros(k, np.int64),
            group=gid,
            born=np.array([b.t for b in born], float),
            t_hit=np.array([b.t for b in born], float),
            smask=np.array([self._sensor_bits(b.detections) for b in born], np.uint64),
            smiss=np.zeros((k, self._n_sensors), np.int64),
            mrun=np.zeros((k, self._n_sensors)),
            n_loc=np.array([sum(self._sensors[d.sensor].type in _LOCALISING for d in b.detections) for b in born], np.int64),
            rmask=np.zeros(k, np.uint64),
            var0=_horizontal_var_max(P6),
            # The birth position and its covariance (Tracker._cohort_velocity).
            p0=np.array([b.x[:3] for b in born], float).reshape(k, 3),
            R0=np.array([b.P[:3, :3] for b in born], float).reshape(k, 3, 3),
            hold=np.full(k, -1, np.int64),
            t_hgt=np.array([b.t if self._sensor_bits(b.detections) & self._height_bits else -np.inf for b in born], float),
            log_qv=np.zeros(k), dz_sum=np.zeros(k), dz_var=np.zeros(k),
            span_lw=np.full((k, self._n_cams, len(self._span_log_m)), -np.log(len(self._span_log_m))),
            icao=np.array([max((self._identity(d) for d in b.detections), default=-1) for b in born], np.int64),
        )
        self._next_id += k
        self.stats["tracks_started"] += k
        self._cols = {name: np.concatenate([self._cols[name], new[name]]) for name in self._cols}

    def _group_velocity_prior(self, born: Sequence[NewTrack], x6: np.ndarray, P6: np.ndarray):
        """Velocity prior of a single-report birth beside confirmed tracks: their motion (in place).

        One radar/ADS-B report says nothing about velocity, so such a track starts
        with the population prior N(0, init.velocity_sigma_mps^2 I). Born within
        ``init.group_radius_m`` of at least ``init.group_min_tracks`` confirmed
        tracks, it most likely flies with them (a formation member whose track was
        lost or never started): its prior becomes the neighbours' mean velocity
        with covariance their mean velocity covariance plus their sample spread,
        so a member of another group passing by (a wide spread) keeps a wide prior.
        Frame: ENU m, m/s.
        """
        radius = float(self.config.init["group_radius_m"])
        need = int(self.config.init["group_min_tracks"])
        c = self._cols
        conf = np.flatnonzero(c["status"] == CONFIRMED)
        if radius <= 0 or len(conf) < need:
            return
        single = [i for i, b in enumerate(born)
                  if len(b.detections) == 1 and b.group < 0 and self._sensors[b.detections[0].sensor].type in _LOCALISING]
        if not single:
            return
        xn, Pn = self._est.mean_cov({k: c[k][conf] for k in self._est.columns()})
        for i in single:
            pos = xn[:, :3] + xn[:, 3:] * (born[i].t - c["t"][conf])[:, None]
            near = np.linalg.norm(pos - x6[i, :3], axis=1) <= radius
            if near.sum() < need:
                continue
            v = xn[near, 3:]
            vbar = v.mean(axis=0)
            Sv = Pn[near, 3:, 3:].mean(axis=0) + np.cov(v.T, bias=False).reshape(3, 3)
            x6[i, 3:] = vbar
            P6[i, 3:, 3:] = 0.5 * (Sv + Sv.T)
            P6[i, :3, 3:] = 0.0
            P6[i, 3:, :3] = 0.0
            self.stats["group_velocity_prior"] += 1

    def _lost_count(self, c) -> np.ndarray:
        """Consecutive misses of the sensors that still *locate* the track.

        A range-measuring sensor (radar, ADS-B) locates a track alone; passive
        bearings locate it only in pairs (one bearing leaves the range free, so
        bearings of one sensor fit any point on the ray -- in a dense scene the
        bearings of other targets on that ray keep such a track "hit" forever).
        The count is the fewest consecutive misses of the range sensors that
        have seen the track (their misses are counted only while they cover
        it); for a track no range sensor has seen, the second fewest among the
        passive sensors that have seen it (the fewest when only one has, as for
        range-parameterised tracks): such a track is lost when fewer than two
        passive sensors still detect it. Tracks
        kept alive only by imprecise sensors grow vague and go by
        ``max_position_sigma_m``."""
        if not self._n_sensors or not len(c["smask"]):
            return np.zeros(len(c["smask"]), np.int64)
        seen = ((c["smask"][:, None] >> np.arange(self._n_sensors, dtype=np.uint64)[None]) & np.uint64(1)) != 0
        big = np.iinfo(np.int64).max
        miss = np.where(seen, c["smiss"], big)
        passive = np.zeros(self._n_sensors, bool)
        passive[[i for i in range(self._n_sensors) if (self._passive_bits >> i) & 1]] = True
        active_min = np.where(passive[None], big, miss).min(axis=1)
        pm = np.sort(np.where(passive[None], miss, big), axis=1)
        n_seen_passive = (seen & passive[None]).sum(axis=1)
        second = pm[:, 1] if pm.shape[1] >= 2 else np.full(len(pm), big)
        passive_lost = np.where(n_seen_passive >= 2, second, pm[:, 0])
        # A range sensor that has seen the track decides alone: its misses while it
        # covers the track (P_D^-style evidence, (1 - P_D)^k) outweigh bearings, which
        # in a crowd are as likely another target's on the same ray.
        m = np.where(active_min < big, active_min, passive_lost)
        return np.where(m == big, 0, m).astype(np.int64)

    def _identity(self, d) -> int:
        """The aircraft identity of an ADS-B report as an integer (its 24-bit ``icao24``
        address; another string: a stable 62-bit hash of it; -1: none or not ADS-B)."""
        if not self.config.adsb_identity or d.icao24 is None or self._sensors[d.sensor].type != "adsb":
            return -1
        a = str(d.icao24).strip().lower()
        if not a:
            return -1
        try:
            return int(a, 16) if 0 < len(a) <= 6 else _stable_hash(a)
        except ValueError:
            return _stable_hash(a)

    def _sensor_bits(self, dets) -> int:
        bits = 0
        for d in dets:
            bits |= 1 << self._sensor_index[d.sensor]
        return bits

    def _snapshots(self, cols, idx, used: dict | None, status: str | None = None) -> list[TrackState]:
        idx = np.asarray(idx, dtype=np.int64)
        sub = {k: cols[k][idx] for k in self._est.columns()}
        x6, P6 = self._est.mean_cov(sub)
        # Plain Python floats in bulk (tolist) rather than element by element.
        xs, Ps = x6.tolist(), P6.tolist()
        ts, ids = cols["t"][idx].tolist(), cols["id"][idx].tolist()
        st, llr = cols["status"][idx].tolist(), cols["llr"][idx].tolist()
        out = []
        for n, i in enumerate(idx.tolist()):
            dets = used.get(i, ()) if used else ()
            x = xs[n]
            out.append(TrackState(
                t=ts[n],
                track=ids[n],
                status=status or STATUS_NAMES[st[n]],
                position=(x[0], x[1], x[2]),
                velocity=(x[3], x[4], x[5]),
                covariance=tuple(map(tuple, Ps[n])),
                detections=tuple(d.id for d in dets),
                sensors=tuple(sorted({d.sensor for d in dets})),
                extra={"score": llr[n]},
            ))
        return out


def _sub_problem(problem: AssociationProblem, keep: np.ndarray) -> AssociationProblem:
    """The association problem restricted to the gated pairs ``keep`` (bool over pairs)."""
    return AssociationProblem(problem.n_tracks, problem.n_detections, problem.pair_track[keep],
                              problem.pair_det[keep], problem.log_lik[keep], problem.nis[keep],
                              problem.log_pd, problem.log_clutter, problem.track_positions)


def _horizontal_var_max(P6: np.ndarray) -> np.ndarray:
    """Largest eigenvalue (m^2) of each 2x2 horizontal position covariance, in closed form."""
    a_, b_, d_ = P6[:, 0, 0], P6[:, 0, 1], P6[:, 1, 1]
    return 0.5 * (a_ + d_) + np.sqrt(0.25 * (a_ - d_) ** 2 + b_**2)


def _stable_hash(text: str) -> int:
    import hashlib

    return (1 << 24) + (int.from_bytes(hashlib.blake2b(text.encode(), digest_size=8).digest(), "little") >> 3)


def _identity_pairs(track_code: np.ndarray, det_code: np.ndarray, pdet: np.ndarray, M: int) -> np.ndarray:
    """Mask of the gated (track, ADS-B report) pairs an aircraft's identity allows.

    A track that took a report of aircraft A is A's: it takes no report of another aircraft;
    and a report of A that A's track gated goes to no other track. Reports and tracks
    without an identity (-1) pair as before.
    """
    keep = (track_code < 0) | (det_code < 0) | (track_code == det_code)
    own = np.zeros(M, bool)
    own[pdet[(det_code >= 0) & (track_code == det_code)]] = True
    return keep & ~(own[pdet] & (track_code != det_code))


def _hashable(x):
    if isinstance(x, list):
        return tuple(x)
    try:
        hash(x)
    except TypeError:
        return repr(x)
    return x


def track_file(site: Site, detections: Iterable[Detection], config: Any = None, **overrides) -> list[TrackState]:
    """Track a whole recording: detections sorted by time, processed scan by scan.

    Returns every snapshot the streaming tracker emits (confirmed tracks at
    each update, ``deleted`` records), in processing order. Frame: ENU m, s.
    """
    tracker = Tracker(site, config, **overrides)
    dets = sorted((d for d in detections), key=lambda d: (float(d.t) if _is_num(d) else 0.0, str(d.sensor)))
    out: list[TrackState] = []
    batch: list[Detection] = []
    last_t = None
    for d in dets:
        t = float(d.t) if _is_num(d) else None
        if batch and t is not None and last_t is not None and t != last_t:
            out.extend(tracker.process(batch))
            batch = []
        batch.append(d)
        last_t = t if t is not None else last_t
    if batch:
        out.extend(tracker.process(batch))
    out.extend(tracker.drain())
    tracker.flush()
    track_file.last_tracker = tracker
    return out


def _is_num(d) -> bool:
    try:
        return math.isfinite(float(d.t))
    except (TypeError, ValueError, AttributeError):
        return False
