"""Tracker configuration and the registries of swappable components.

:class:`TrackerConfig` is a frozen dataclass holding every tunable of the
multi-target tracker with its default. It is built from a dict, a YAML/JSON
file, or keyword overrides; unknown keys are an error that names them.

Components are named in the config (``"motion": "imm"``, ``"filter": "ekf"``,
``"associator": "gnn"``, ``"initiator": "auto"``) and resolved through small
registries. An algorithm developer adds one by writing one class and naming
it::

    from droneshield.tracking.config import register

    @register("associator", "nearest")
    class NearestNeighbour:
        def __init__(self, **params): ...
        def associate(self, problem): ...

after which ``{"associator": "nearest"}`` (or ``{"associator": {"name":
"nearest", ...params}}``) selects it. Motion models and filters not found
here are looked up in :func:`droneshield.tracking.motion.motion_model_from_config`
and :func:`droneshield.tracking.filters.filter_from_config`.

Units: seconds for every ``*_s`` key, metres for ``*_m``, m/s for ``*_mps``.
"""
from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Tuple

from droneshield.core.types import SENSOR_TYPES

__all__ = [
    "DEFAULT_CONFIRM",
    "DEFAULT_DELETE",
    "DEFAULT_INIT",
    "DEFAULT_CAMERA_DETECTABILITY",
    "DEFAULT_VERTICAL_NOISE",
    "REGISTRY",
    "TrackerConfig",
    "load_tracker_config",
    "register",
    "resolve",
]

DEFAULT_CONFIRM: Mapping[str, Any] = {
    # M-of-N over detection opportunities (scans of a sensor that covers the track).
    "m": 3,
    "n": 5,
    # Confirmation by the track score (log-likelihood ratio, clutter density of each
    # sensor included; see tracking/scoring.py): "wald" (Wald's sequential test: the
    # upper threshold ln((1 - missed_track_prob) / false_track_prob)), a number (that
    # threshold), or None (M-of-N only).
    "llr_confirm": "wald",
    "false_track_prob": 1e-4,
    "missed_track_prob": 0.1,
    # How the two tests combine: "mofn", "llr" or "either" (the first to pass); None:
    # "llr" when llr_confirm is set, else "mofn".
    "rule": "either",
    # ... and only once the track's hits locate it: two radar/ADS-B reports, or bearings
    # of init.min_sensors distinct passive sensors (see Tracker._localised).
    "require_localised": True,
    # ... and only once its covariance locates it: horizontal sigma (largest axis) at most
    # delete.max_position_sigma_m. A passive triangulation at long range starts elongated
    # (hundreds of metres along the range); such a tentative track is kept while its hits
    # pass the existence test and its sigma stays within its birth value, and confirms
    # when temporal integration has shrunk it (False: tentative tracks above the sigma
    # bound are dropped at once, and confirmation ignores the covariance).
    "require_covariance": True,
    # The horizontal sigma (m) below which the covariance locates the track (None:
    # delete.max_position_sigma_m, the bound beyond which a track is deleted as vague).
    "max_position_sigma_m": None,
    # A tentative track born of a radar/ADS-B report whose other sensors' hits pass the
    # existence test, but which no radar scan has covered since, waits for that scan (at
    # most delete.tentative_max_coast_s from its birth) instead of being dropped when its N
    # opportunities pass first (five frames of a 10 Hz camera before a 1 Hz radar's next).
    "wait_for_radar_scan": True,
}

DEFAULT_DELETE: Mapping[str, Any] = {
    # Confirmed track: deleted after this many consecutive missed opportunities ...
    "max_misses": 6,
    # ... or when no detection updated it for this long (covers silent sensors) ...
    "max_coast_s": 6.0,
    # ... or when its LLR score falls this far below its running maximum (a high-rate
    # sensor's short run of misses costs ln(1 - PD) each, so keep this generous) ...
    "llr_drop": 100.0,
    # ... or below this absolute floor (no more likely a target than clutter).
    "llr_floor": 0.0,
    # Tentative track: dropped when it can no longer reach M-of-N, or after this long without update.
    "tentative_max_coast_s": 3.0,
    # Any track whose horizontal position sigma (largest axis, m) exceeds this is dropped;
    # also the sigma a tentative track must reach to confirm (confirm.max_position_sigma_m
    # None). 120 m admits the far field of a passive site: three RF azimuths (1.5 deg) at
    # 1.5-2.4 km have a posterior CRLB of up to 122 m 10 s after the drone enters their
    # coverage (above 80 m on 12 of passive-only seeds 1-20, `benchmarks/passive_crlb.py`),
    # so a bound of 80 m could not confirm such a drone within 10 s however good the
    # estimator (docs/tracker.md, "The confirmation sigma").
    "max_position_sigma_m": 120.0,
    # A track of passive sensors only is dropped when one sensor of a shared_visibility type
    # (RF, acoustic) that covers it has missed it in a run whose probability under the track,
    # prod(1 - P_D x P(inside range)), is below this (6 misses at P_D 0.9; 0 disables):
    # the bearings that keep it alive meet where no target is (Tracker._unseen).
    "miss_run_prob": 1e-6,
}

DEFAULT_INIT: Mapping[str, Any] = {
    # Passive bearings wait at most this long for partners from other sensors.
    "window_s": 1.5,
    # Distinct passive sensors that must agree before a triangulated track starts
    # (ghost rejection); reduced to what covers the point when fewer sensors see it.
    "min_sensors": 3,
    # Largest target speed (m/s): sets the time-misalignment allowance of asynchronous bearings.
    "max_speed_mps": 40.0,
    # Prior on height above the site (m) for azimuth-only triangulation (height unobservable).
    # It is also the birth density's height: a triangulation whose height an elevation set more
    # than the consistency_probability quantile (3.3 sigma of prior and estimate together,
    # about 550 m at the defaults) from it is not started (an acoustic false alarm on the
    # azimuths' intersection); raise height_sigma_m where drones fly higher.
    "height_prior_m": 60.0,
    "height_sigma_m": 150.0,
    # Tracks seen only by azimuth-only sensors: their height (and vertical velocity) revert
    # to the prior with this time constant (s), so the height variance stays bounded by the
    # prior's instead of growing without bound (0 disables; see Tracker._revert_unobserved_height).
    "height_reversion_s": 5.0,
    # ... and so do passive tracks (no radar/ADS-B hit) whose last height-measuring hit
    # (acoustic elevation, camera) is older than this (s; None: height_reversion_s, the
    # prior's own memory; a negative value: only tracks never hit by such a sensor, as before).
    # A single elevation report -- often an acoustic false alarm gating a track whose
    # height is the prior's +-150 m -- otherwise fixes the height for good.
    "height_memory_s": None,
    # Prior 1-sigma of each velocity component of a new track (m/s).
    "velocity_sigma_mps": 20.0,
    # ... and of its vertical component (m/s; None: velocity_sigma_mps): drones climb and descend at a
    # few m/s. Used by every start (single-point, triangulated, range-parameterised) and as the
    # vertical velocity the height reversion of azimuth-only tracks reverts to.
    "velocity_sigma_vertical_mps": 5.0,
    # A detection inside a confirmed track's gate that no track took: "never" starts no track
    # (taken as a second report of that target); "resolved" starts one from a range-measuring
    # sensor (radar, ADS-B: one report per object) when every confirmed track gating it took
    # another report of the scan -- then it is a second object beside them.
    "gated_birth": "resolved",
    # Formations. A single radar/ADS-B report born within group_radius_m of at least
    # group_min_tracks confirmed tracks takes their velocity (mean, covariance + spread)
    # as its prior; and at each radar/ADS-B scan every confirmed track with that many
    # confirmed neighbours gets their mean velocity as a pseudo-measurement, with the
    # station-keeping spread formation_sigma_mps (m/s) of members' velocities about the
    # group's (see Tracker._formation_velocity). group_radius_m 0 or formation_sigma_mps 0
    # disables (the latter only the pseudo-measurement).
    "group_radius_m": 50.0,
    "group_min_tracks": 3,
    "formation_sigma_mps": 0.5,
    # Tracks whose velocity is still the prior's (at most one radar/ADS-B report), a
    # cohort of at least group_min_tracks + 1 within group_radius_m of each other: before
    # a radar/ADS-B scan is associated, their common velocity is estimated from the scan's
    # reports without deciding which member made which (EM of a common translation) and
    # becomes each member's velocity prior (see Tracker._cohort_velocity). False disables.
    "cohort_velocity": True,
    # Links of that cohort (m; None: 2 x group_radius_m, so that a chain of members the
    # first scan saw stays one cohort across a member it missed).
    "cohort_radius_m": None,
    # ... and where that registration is ambiguous (another velocity explains the scan about
    # as well), the members take no report of the scan and the reports they could have made
    # start no track; the next scan of the sensor is registered with this one (at most one
    # scan held). False: the members are associated as any track (their velocity the prior's).
    "cohort_hold": True,
    # Chi-square probability of the consistency test of a candidate tuple.
    "consistency_probability": 0.999,
    # Test a further sensor's azimuth against the pair intersection's covariance projected
    # on its cross-range direction (False: the intersection's worst-axis sigma, isotropic).
    "projected_consistency": True,
    # Exact S-D assignment (largest summed score of disjoint tuples) within each group of
    # candidates sharing bearings, up to this many candidates (larger groups, or 0: greedy).
    "sd_exact_max": 30,
    # A birth whose member bearing has an alternative report of the same sensor that also
    # fits the tuple is a mixture over those origins (AutoInitiator._origin_mixtures).
    "birth_origin_mixture": True,
    # A triangulated tuple that a non-member sensor covers but has not scanned since the
    # tuple's first report waits (at most that sensor's scan_period_s) for its scan.
    # Off by default: on passive seeds 1-40 it removes seed 28's start-up ghosts (latency
    # 19.3 -> 2.8 s, false tracks 0.209 -> 0.071) and seed 31's late confirmation, but
    # seeds 26 / 37 get new ones (false tracks 0.008 / 0.039 -> 0.124 / 0.209): floor
    # failures 12 -> 13 (docs/tracker.md, "A tuple waits for a scan").
    "birth_waits_for_scans": False,
    # A sensor with no report for this long no longer counts as covering a candidate
    # (so a silent sensor does not block initiation); at stream start all count.
    "silent_after_s": 5.0,
    # Unassociated bearings kept per sensor while waiting for partners.
    "max_pending_per_sensor": 400,
    # Range-parameterised initiation of a bearing only one sensor sees.
    "range_parameterised": True,
    "rp_hypotheses": 6,
    "rp_min_range_m": 40.0,
    # A lone bearing waits this long (s) before a range-parameterised group starts from it.
    "rp_delay_s": 1.0,
    # A hypothesis of a group is pruned when its score falls this far below the group's best.
    "rp_prune_llr": 8.0,
    # ... or when a second sensor's bearings have brought it to the same point as the group's
    # best (position inside this chi-square(3) quantile of the summed covariances; 0: off).
    "rp_merge_probability": 0.0,
    # ... or merged into it by moment matching (score-weighted) when the two 6-D posteriors
    # overlap: Bhattacharyya coefficient at least this (1: identical; 0: off).
    "rp_merge_overlap": 0.9,
    # ... and members that bearings of min_sensors distinct passive sensors have all hit
    # (the range is observed) are merged when the merged posterior is located (horizontal
    # sigma within the confirmation bound), however little they overlap.
    "rp_merge_located": True,
    # The last hypothesis of a group is dropped, not released, when an ordinary track's
    # gate (gate_probability, 3-D positions) holds it: a second track of that target.
    "rp_duplicate_gate": True,
    # Bearings taken only by range-parameterised hypotheses still join triangulation.
    "rp_share_bearings": False,
}


DEFAULT_CAMERA_DETECTABILITY: Mapping[str, Any] = {
    # Which tracks a camera can see at all (see Tracker._camera_visibility): a detector
    # reports an object only when its image is at least the sensor's min_object_px wide,
    # fx L / Z >= min_object_px for an object of span L (m) at depth Z (m). Each track
    # carries, per camera, a posterior over its object's span on a log grid (prior
    # log-uniform over [span_min_m, span_max_m]), updated by every frame that covered it
    # with the likelihood of the reports in its gate (an empty gate: likelier too small;
    # see Tracker._update_span_posterior), and the camera's P_D for the track in
    # association is p_detect x P(big enough | its frames). Without it a small drone far
    # out, never detected, takes the camera's clutter in its gate: the camera's 0.05 deg
    # pixels then pull the track onto the clutter's ray and shrink its covariance across
    # it (docs/tracker.md, "What a camera can see").
    "enabled": True,
    # Span grid (m): from a small quadcopter's rotor to a light aircraft; log-spaced bins.
    "span_min_m": 0.1,
    "span_max_m": 20.0,
    "bins": 24,
    # Smoothing (in ln span) of the detector's width threshold, added in quadrature to the
    # track's relative depth sigma: detectors do not cut at one exact width.
    "softness": 0.1,
}

DEFAULT_VERTICAL_NOISE: Mapping[str, Any] = {
    # Per-track level of the vertical process noise (see Tracker._adapt_vertical_noise):
    # every motion mode's up-axis density is multiplied by a track's factor s, estimated
    # from its height corrections by covariance matching (a fading sum of corrections,
    # normalised by its variance, has mean 1 in a consistent filter). A drone that reverses
    # its climb rate every few seconds gets a larger s, so its vertical covariance follows
    # its climbs. False (default): s = 1 for every track (the motion model's densities as
    # given). Off by default: on passive seeds 1-20 it brings more mean NEES inside their
    # interval (15 vs 13) but blows up on a few (seed 18 NEES 6.6 -> 11.8, RMSE 10.9 -> 13.5
    # m; swarm-wedge-10 seed 1 14 -> 109) when the factor jumps after one bad height
    # update, and it pushes the conservative seed 2 below its interval (docs/tracker.md).
    "adapt": False,
    # Step of log s per unit of (normalised statistic - 1), weighted by the fraction of
    # the prior height variance the update removed (a weak update moves s little).
    "gain": 0.1,
    # Memory (s) of the fading sum of height corrections: a velocity error shows as a run
    # of same-signed corrections long before any single one stands out of the measurement
    # noise (climb-rate changes of these drones come every few seconds).
    "memory_s": 2.0,
    # The factor applied is the estimate clipped to [min_scale, max_scale]; the estimate
    # itself is kept in [1/max_scale, max_scale], so that with min_scale 1 (inflation
    # only) a consistent track's estimate is not pushed up by the clip (a random walk
    # reflected at 1 drifts upwards). Below 1, a track that held its altitude for a while
    # is over-confident when it then climbs or dives (passive-only seed 1, the attack
    # drone's dive: vertical-velocity NEES 2.5 -> 5.2 with min_scale 0.1).
    "min_scale": 1.0,
    "max_scale": 10.0,
    # The normalised statistic is clipped here before it moves s (a clutter report that
    # gated should not throw the level off by itself): chi-square(1) at 0.997.
    "max_normalised_correction": 9.0,
}

@dataclass(frozen=True)
class TrackerConfig:
    """Every tunable of :class:`droneshield.tracking.Tracker`, with defaults.

    Components (name, ``{"name": ..., **params}`` dict, or an object):
    ``motion``, ``filter``, ``associator``, ``initiator``.

    Scalars: ``lag_s`` out-of-sequence window (s); ``gate_probability`` of the
    chi-square gate; ``max_future_s`` how far ahead of the stream time a
    detection may be (s) when the stream contradicts its clock (a report more
    than ``lag_s`` ahead waits for the stream to corroborate or contradict it;
    see ``Tracker._schedule``); ``scan_tolerance_s`` detections of one sensor closer
    than this in time form one scan; ``checkpoint_interval_s`` spacing of the
    rollback checkpoints (s); ``max_unassociated_per_scan`` cap of detections
    of one scan passed to initiation (the rest counted as ``clutter_flood``);
    ``clutter_density_floor`` smallest false-alarm density used in the score,
    as false alarms per scan per unit measurement volume (rad, m, px);
    ``spatial_gate`` enable the coarse k-d tree gate; ``gate_coverage`` gate out
    a sensor's detections for tracks beyond its ``max_range_m`` by more than the
    gate's sigmas of their range uncertainty; ``coverage_pd`` weigh each track's
    detection probability in association by the probability that it lies within
    the sensor's ``max_range_m``, ``Phi((max_range - r) / sigma_r)``, and by the
    sensor's fall-off with range where the site states one (``pd_half_range_m``;
    ``Sensor.log_visibility``); ``shared_visibility`` sensor types whose
    visibility of a target is the target's (an RF link, a drone's sound: every
    such sensor covering a passive-only track that one of them detected counts
    its misses; an acoustic array only where its site entry states its reach,
    ``pd_half_range_m``); ``located_bearings`` the associator (name, dict or
    object; None: the configured ``associator``) of the reports of the
    ``soft_association`` sensor types (default RF direction finders; acoustic arrays
    may be added, see docs/tracker.md "Bearings on located tracks") on tracks
    a range-measuring sensor (radar, ADS-B) has detected: JPDA (default, pairs of
    origin probability under 0.05 dropped) updates each such track with every
    gated bearing weighted by its marginal origin probability, since inside a
    formation a bearing's origin is decided by the noise (see
    ``Tracker._associate``); ``bearings_wait_for_velocity`` a located track
    whose velocity is still the population prior (one radar / ADS-B report) and that
    has another track within ``init.cohort_radius_m`` is not updated by those bearings
    until a second range-measuring report gives it a velocity (the bearings it gates
    are still claimed: they start no track; the scan is no opportunity for it); see
    ``Tracker._associate``; ``passive_bearings`` the associator (name, dict or object;
    default JPDA; None: the configured ``associator``) of the reports of the
    ``passive_soft_association`` sensor types (default RF and acoustic) on tracks that no
    range-measuring sensor has detected, after the located tracks have taken theirs (on a
    site of passive sensors only, ``passive_bearings: jpda`` is ``associator: jpda``; a
    bearing between two drones' tracks is an uncertain origin, and a hard assignment
    leaves the tracks over-confident: measured in docs/tracker.md, "Passive-only tracks:
    soft association"); ``timing_window`` number of
    recent per-scan timings kept for ``stats``; ``duplicate_window_s`` how long
    detection keys are remembered for duplicate detection; ``reject_stale_fixes`` an
    ADS-B report repeating the position of its aircraft's report accepted within
    ``duplicate_window_s`` at a later time (a state-vector feed's last known position) is
    rejected as ``stale``; ``adsb_identity`` a track that took an ADS-B report of an
    aircraft (``icao24``) is that aircraft's: it takes no other aircraft's reports, and a
    report its own track gated goes to no other track; two tracks whose
    6-D states agree inside the ``merge_probability`` chi-square quantile of
    their summed covariances (candidates within ``merge_radius_m``) are one
    target and the younger is dropped (0 disables); ``report_coasting``: a
    confirmed track that a scan covered but did not detect is reported too, as
    its prediction to the scan time (no detections), not only tracks updated
    by a detection: ``"range"`` for scans of sensors that locate a track alone
    (radar, ADS-B), ``True`` for every sensor's, ``False`` never.
    """

    motion: Any = "imm"
    filter: Any = "ekf"
    associator: Any = "gnn"
    initiator: Any = "auto"
    confirm: Mapping[str, Any] = field(default_factory=lambda: dict(DEFAULT_CONFIRM))
    delete: Mapping[str, Any] = field(default_factory=lambda: dict(DEFAULT_DELETE))
    init: Mapping[str, Any] = field(default_factory=lambda: dict(DEFAULT_INIT))
    vertical_noise: Mapping[str, Any] = field(default_factory=lambda: dict(DEFAULT_VERTICAL_NOISE))
    camera_detectability: Mapping[str, Any] = field(default_factory=lambda: dict(DEFAULT_CAMERA_DETECTABILITY))
    lag_s: float = 2.0
    gate_probability: float = 0.999
    max_future_s: float = 30.0
    scan_tolerance_s: float = 1e-6
    checkpoint_interval_s: float = 0.25
    max_unassociated_per_scan: int = 200
    clutter_density_floor: float = 1e-3
    spatial_gate: bool = True
    gate_coverage: bool = True
    coverage_pd: bool = True
    shared_visibility: Tuple[str, ...] = ("rf", "acoustic")
    soft_association: Tuple[str, ...] = ("rf",)
    # (min_weight: a pair whose origin probability is under 5 % moves the mixture by less
    # than 5 % of its innovation; not worth the filter update every kept pair costs)
    located_bearings: Any = field(default_factory=lambda: {"name": "jpda", "min_weight": 0.05})
    passive_soft_association: Tuple[str, ...] = ("rf", "acoustic")
    passive_bearings: Any = "jpda"
    bearings_wait_for_velocity: bool = True
    timing_window: int = 20000
    duplicate_window_s: float = 10.0
    reject_stale_fixes: bool = True
    adsb_identity: bool = True
    merge_probability: float = 0.0
    merge_radius_m: float = 50.0
    report_coasting: Any = "range"

    def __post_init__(self):
        for name, defaults in (("confirm", DEFAULT_CONFIRM), ("delete", DEFAULT_DELETE), ("init", DEFAULT_INIT),
                               ("vertical_noise", DEFAULT_VERTICAL_NOISE),
                               ("camera_detectability", DEFAULT_CAMERA_DETECTABILITY)):
            given = dict(getattr(self, name) or {})
            unknown = sorted(set(given) - set(defaults))
            if unknown:
                raise ValueError(f"tracker config: unknown {name} keys {unknown}; expected some of {sorted(defaults)}")
            object.__setattr__(self, name, {**defaults, **given})
        problems = []
        if not 0.0 < float(self.gate_probability) < 1.0:
            problems.append(f"gate_probability must be in (0, 1), got {self.gate_probability!r}")
        if float(self.lag_s) < 0.0:
            problems.append(f"lag_s must be >= 0, got {self.lag_s!r}")
        if not float(self.max_future_s) >= max(float(self.lag_s), 1.0):
            # the stream clock's runs step at most max_future_s between arrivals (Tracker._runs):
            # below a sensor's scan period a stream resuming after a silence would never corroborate
            problems.append(f"max_future_s must be >= lag_s and >= 1 s, got {self.max_future_s!r}")
        if float(self.checkpoint_interval_s) <= 0.0:
            problems.append(f"checkpoint_interval_s must be > 0, got {self.checkpoint_interval_s!r}")
        c = self.confirm
        if c["rule"] not in (None, "mofn", "llr", "either"):
            problems.append(f"confirm.rule must be mofn, llr, either or null, got {c['rule']!r}")
        elif c["rule"] in ("llr", "either") and c["llr_confirm"] is None:
            problems.append(f"confirm.rule {c['rule']!r} needs confirm.llr_confirm (\"wald\" or a number)")
        if isinstance(c["llr_confirm"], str) and c["llr_confirm"] != "wald":
            problems.append(f"confirm.llr_confirm must be \"wald\", a number or null, got {c['llr_confirm']!r}")
        if not (0.0 < float(c["false_track_prob"]) < 1.0 and 0.0 < float(c["missed_track_prob"]) < 1.0):
            problems.append("confirm.false_track_prob and missed_track_prob must be in (0, 1)")
        if not (1 <= int(c["m"]) <= int(c["n"]) <= 62):
            problems.append(f"confirm needs 1 <= m <= n <= 62, got m={c['m']!r} n={c['n']!r}")
        known_types = set(SENSOR_TYPES)
        for key in ("shared_visibility", "soft_association", "passive_soft_association"):
            sa = getattr(self, key)
            if isinstance(sa, str) or not all(isinstance(x, str) and x in known_types for x in (sa or ())):
                problems.append(f"{key} must be a list of sensor types among {sorted(known_types)}, got {sa!r}")
            else:
                object.__setattr__(self, key, tuple(sa or ()))
        if not isinstance(self.adsb_identity, bool):
            problems.append(f"adsb_identity must be true or false, got {self.adsb_identity!r}")
        if not isinstance(self.reject_stale_fixes, bool):
            problems.append(f"reject_stale_fixes must be true or false, got {self.reject_stale_fixes!r}")
        if not isinstance(self.bearings_wait_for_velocity, bool):
            problems.append(f"bearings_wait_for_velocity must be true or false, got {self.bearings_wait_for_velocity!r}")
        if self.report_coasting not in (True, False, "range"):
            problems.append(f"report_coasting must be true, false or \"range\", got {self.report_coasting!r}")
        if self.init["gated_birth"] not in ("never", "resolved"):
            problems.append(f"init.gated_birth must be \"never\" or \"resolved\", got {self.init['gated_birth']!r}")
        if int(self.init["group_min_tracks"]) < 1:
            problems.append(f"init.group_min_tracks must be >= 1, got {self.init['group_min_tracks']!r}")
        cr = self.init["cohort_radius_m"]
        if cr is not None and not (isinstance(cr, (int, float)) and not isinstance(cr, bool) and math.isfinite(cr) and cr > 0):
            problems.append(f"init.cohort_radius_m must be a positive number or null, got {cr!r}")
        for key in ("cohort_hold", "birth_origin_mixture", "birth_waits_for_scans"):
            if not isinstance(self.init[key], bool):
                problems.append(f"init.{key} must be true or false, got {self.init[key]!r}")
        vn = self.vertical_noise
        if not 0.0 < float(vn["min_scale"]) <= 1.0 <= float(vn["max_scale"]):
            problems.append(f"vertical_noise needs 0 < min_scale <= 1 <= max_scale, got {vn['min_scale']!r}, {vn['max_scale']!r}")
        if float(vn["gain"]) < 0.0 or float(vn["max_normalised_correction"]) <= 1.0:
            problems.append("vertical_noise.gain must be >= 0 and max_normalised_correction > 1")
        cd = self.camera_detectability
        if not (0.0 < float(cd["span_min_m"]) < float(cd["span_max_m"]) and int(cd["bins"]) >= 2
                and float(cd["softness"]) > 0.0):
            problems.append("camera_detectability needs 0 < span_min_m < span_max_m, bins >= 2 and softness > 0, got "
                            f"{cd['span_min_m']!r}, {cd['span_max_m']!r}, {cd['bins']!r}, {cd['softness']!r}")
        if int(self.max_unassociated_per_scan) < 1:
            problems.append("max_unassociated_per_scan must be >= 1")
        if problems:
            raise ValueError("tracker config: " + "; ".join(problems))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None = None, **overrides) -> TrackerConfig:
        """Build from a mapping (e.g. parsed YAML) plus keyword overrides; unknown keys raise ValueError."""
        merged = {**dict(d or {}), **overrides}
        if "tracker" in merged and isinstance(merged["tracker"], Mapping) and len(merged) == 1:
            merged = dict(merged["tracker"])  # a whole-project config file with a tracker: section
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(merged) - names)
        if unknown:
            raise ValueError(f"tracker config: unknown keys {unknown}; expected some of {sorted(names)}")
        return cls(**merged)

    def replace(self, **overrides) -> TrackerConfig:
        """A copy with some keys changed (nested dicts are merged onto the defaults)."""
        return TrackerConfig.from_dict({**self.to_dict(), **overrides})

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (components that are objects appear as their class name)."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, (tuple, list)):
                v = list(v)
            elif not isinstance(v, (str, int, float, bool, dict, type(None))) and not isinstance(v, Mapping):
                v = type(v).__name__
            out[f.name] = dict(v) if isinstance(v, Mapping) else v
        return out


def _read_config_file(path: str | Path) -> Mapping[str, Any]:
    """Parse a YAML or JSON config file via the core loader when present."""
    try:
        from droneshield.core.config import (
            load_config,  # written by the formats engineer
        )
    except ImportError:
        load_config = None
    if load_config is not None:
        return load_config(path)
    text = Path(path).read_text()
    if str(path).endswith(".json"):
        return json.loads(text)
    import yaml

    return yaml.safe_load(text) or {}


def load_tracker_config(config: Any = None, **overrides) -> TrackerConfig:
    """A :class:`TrackerConfig` from None (defaults), a dict, a YAML/JSON path, or a config."""
    if isinstance(config, TrackerConfig):
        return config.replace(**overrides) if overrides else config
    if config is None:
        return TrackerConfig.from_dict({}, **overrides)
    if isinstance(config, (str, Path)):
        data = _read_config_file(config)
        if not isinstance(data, Mapping):
            raise ValueError(f"{config}: tracker config must be a mapping, got {type(data).__name__}")  # noqa: TRY004 (the CLI reports ValueError as one line)
        return TrackerConfig.from_dict(data, **overrides)
    if isinstance(config, Mapping):
        return TrackerConfig.from_dict(config, **overrides)
    raise ValueError(f"tracker config must be None, a dict, a path or a TrackerConfig, got {type(config).__name__}")


# kind -> name -> factory(**params)
REGISTRY: dict[str, dict[str, Callable[..., Any]]] = {"motion": {}, "filter": {}, "associator": {}, "initiator": {}}


def register(kind: str, name: str):
    """Class decorator: make ``name`` selectable for component ``kind`` in configs."""
    if kind not in REGISTRY:
        raise ValueError(f"unknown component kind {kind!r}; expected one of {sorted(REGISTRY)}")

    def deco(cls):
        REGISTRY[kind][name] = cls
        return cls

    return deco


def resolve(kind: str, spec: Any) -> Any:
    """The component object for a config ``spec`` (a name, ``{"name": ..., **params}``, or an object)."""
    if not isinstance(spec, (str, Mapping)):
        return spec  # already an object
    name, params = (spec, {}) if isinstance(spec, str) else (spec.get("name"), {k: v for k, v in spec.items() if k != "name"})
    table = REGISTRY[kind]
    if name in table:
        return table[name](**params)
    if kind == "motion":
        from .motion import motion_model_from_config

        return motion_model_from_config(spec)
    if kind == "filter":
        from .filters import filter_from_config

        return filter_from_config(spec)
    raise ValueError(f"unknown {kind} {name!r}; registered: {sorted(table)}")
