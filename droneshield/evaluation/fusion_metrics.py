"""Evaluation of the fusion layer against simulated truth (paper Tables VI-B, VII, D-I, D-II, App. C).

Unit of evaluation: the **track**. Its score is the mean over its assessment
rows of the fused threat T (Eq. 2, missing components renormalised away, see
:func:`droneshield.fusion.score.fuse_arrays`); ablations recompute T on every
row with the left-out modalities treated as missing. For learning weights a
track is one incident whose evidence is the mean of every component over the
rows where it was available (missing if it never was). Labels come
from truth (evaluation only): a track's truth object is the majority
``truth_id`` of the detections it used (detection ``extra``); no majority
object (clutter) -> label 0. Tasks:

* ``detection``: 1 for a drone, 0 for birds, aircraft and clutter tracks;
* ``threat``: 1 for a drone whose intent is hostile (:data:`HOSTILE_INTENTS`).

Metrics: ROC and AUC (Mann-Whitney, ties counted half), TPR at FAR 1/5/10%
(the best TPR whose FPR does not exceed the FAR), accuracy and FAR (= false
positives / negatives) at the default threshold (the Table D-III HIGH trigger,
0.45). Ablations (Tables VI-B/VII): each sensing modality alone, each pair,
all three; **every row keeps C_context** (site knowledge, not a sensor).
Deployment configurations (Table D-I) are the modality sets of its rows.
Weight sensitivity (Table D-II): the paper's weight vectors plus weights
learned from 5 incidents. Appendix C: stratified 5-fold cross-validation (the
fold's weights learned from its training tracks as incidents) with the
corrected resampled t-test interval (Eq. C.1), and McNemar's test (Eq. C.2) of
full fusion against every ablation row, Bonferroni-corrected.
"""
from __future__ import annotations

import json
import math
from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from droneshield.fusion.alerts import PRESETS
from droneshield.fusion.score import (
    COMPONENTS,
    PAPER_WEIGHTS,
    FusionWeights,
    fuse_arrays,
)

__all__ = [
    "ABLATIONS",
    "DEPLOYMENTS",
    "HOSTILE_INTENTS",
    "SENSITIVITY_WEIGHTS",
    "TrackSet",
    "ablation_table",
    "accuracy_far",
    "auc",
    "concat_tracksets",
    "corrected_t_interval",
    "cross_validate",
    "deployment_table",
    "dumps",
    "evaluate_assessments",
    "evaluate_scores",
    "label_tracks",
    "label_tracks_by_position",
    "make_trackset",
    "markdown_table",
    "mcnemar",
    "mcnemar_table",
    "plot_roc",
    "roc_curve",
    "sensitivity_table",
    "tpr_at_far",
    "track_evidence",
]

HOSTILE_INTENTS = frozenset({"PERIM_SURVEILLANCE", "AREA_RECONNAISSANCE", "ATTACK_VECTOR", "SWARM_COORDINATION"})
DEFAULT_THRESHOLD = PRESETS["default"].high
FARS = (0.01, 0.05, 0.10)

# Rows of Table VI-B / VII: name -> sensing modalities used (context always kept).
ABLATIONS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("RF only", ("rf",)),
    ("Acoustic only", ("acoustic",)),
    ("Visual only", ("visual",)),
    ("RF + Acoustic", ("rf", "acoustic")),
    ("RF + Visual", ("rf", "visual")),
    ("Acoustic + Visual", ("acoustic", "visual")),
    ("Full fusion", ("rf", "acoustic", "visual")),
)
DEPLOYMENTS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("Full Urban / Peri-Urban (RF + Acoustic + Visual)", ("rf", "acoustic", "visual")),
    ("Rapid Deployment (RF + Visual)", ("rf", "visual")),
    ("TinyML Sensor Node (RF only)", ("rf",)),
    ("Night / Low-Visibility (RF + Acoustic)", ("rf", "acoustic")),
)
SENSITIVITY_WEIGHTS: tuple[tuple[str, FusionWeights], ...] = (
    ("Default (0.35, 0.25, 0.30, 0.10)", PAPER_WEIGHTS),
    ("RF-dominant (0.55, 0.20, 0.20, 0.05)", FusionWeights(0.55, 0.20, 0.20, 0.05)),
    ("Visual-dominant (0.20, 0.20, 0.55, 0.05)", FusionWeights(0.20, 0.20, 0.55, 0.05)),
    ("Equal weighting (0.25, 0.25, 0.25, 0.25)", FusionWeights(0.25, 0.25, 0.25, 0.25)),
    ("Acoustic-dominant (0.20, 0.55, 0.20, 0.05)", FusionWeights(0.20, 0.55, 0.20, 0.05)),
)


@dataclass(frozen=True)
class TrackSet:
    """Assessment rows grouped by track, with one label per track.

    ``row_values`` / ``row_available`` (R, 4) are the rows' evidence in Eq. 2
    order; ``row_track`` (R,) the index of each row's track. ``values`` /
    ``available`` (n, 4) are per-track means over the rows where a component
    was available (the incident vectors the weights are learned from);
    ``labels`` (n,) 0/1; ``kinds``/``intents`` the truth of each track.
    """

    tracks: tuple
    values: np.ndarray
    available: np.ndarray
    labels: np.ndarray
    kinds: tuple = ()
    intents: tuple = ()
    row_values: np.ndarray | None = None
    row_available: np.ndarray | None = None
    row_track: np.ndarray | None = None

    def subset(self, idx) -> TrackSet:
        idx = np.asarray(idx, int)
        pick = lambda seq: tuple(seq[i] for i in idx) if seq else ()
        rv = ra = rt = None
        if self.row_track is not None:
            remap = np.full(len(self.labels), -1)
            remap[idx] = np.arange(len(idx))
            keep = remap[self.row_track] >= 0
            rv, ra, rt = self.row_values[keep], self.row_available[keep], remap[self.row_track[keep]]
        return TrackSet(pick(self.tracks), self.values[idx], self.available[idx], self.labels[idx],
                        pick(self.kinds), pick(self.intents), rv, ra, rt)


def concat_tracksets(parts: Sequence[TrackSet]) -> TrackSet:
    """One :class:`TrackSet` from several runs (track keys become ``(run, track)``)."""
    offs = np.cumsum([0] + [len(p.labels) for p in parts])
    has_rows = all(p.row_track is not None for p in parts)
    return TrackSet(
        tuple((r, t) for r, p in enumerate(parts) for t in p.tracks),
        np.concatenate([p.values for p in parts]).reshape(-1, 4),
        np.concatenate([p.available for p in parts]).reshape(-1, 4),
        np.concatenate([p.labels for p in parts]),
        tuple(k for p in parts for k in p.kinds),
        tuple(i for p in parts for i in p.intents),
        np.concatenate([p.row_values for p in parts]).reshape(-1, 4) if has_rows else None,
        np.concatenate([p.row_available for p in parts]).reshape(-1, 4) if has_rows else None,
        np.concatenate([p.row_track + o for p, o in zip(parts, offs)]) if has_rows else None,
    )


# -- inputs ----------------------------------------------------------------------
def track_evidence(assessments: Iterable) -> tuple[list[Any], np.ndarray, np.ndarray]:
    """Assessment rows -> (track ids, mean evidence (n, 4), available (n, 4)) per track."""
    sums: dict[Any, np.ndarray] = {}
    cnts: dict[Any, np.ndarray] = {}
    for a in assessments:
        s = sums.setdefault(a.track, np.zeros(4))
        c = cnts.setdefault(a.track, np.zeros(4))
        for j, k in enumerate(COMPONENTS):
            v = a.evidence.get(k)
            if v is not None:
                s[j] += float(v)
                c[j] += 1
    ids = list(sums)
    values = np.array([np.where(cnts[t] > 0, sums[t] / np.maximum(cnts[t], 1), 0.0) for t in ids]).reshape(-1, 4)
    avail = np.array([cnts[t] > 0 for t in ids]).reshape(-1, 4)
    return ids, values, avail


def label_tracks(tracks: Iterable, detections: Iterable, truth: Iterable) -> dict[Any, tuple[str | None, str | None, str | None]]:
    """Track id -> (truth id, kind, intent) from the ``truth_id`` of the detections each track used.

    ``truth_id`` is read from each detection's ``extra`` (the simulator writes it for
    evaluation only; absent = clutter). The track's *kind* is the kind (drone,
    bird, aircraft, or clutter) that produced the plurality of its detections, so
    a track that hops between members of a swarm is still a drone track; its
    truth object is the object of that kind that produced most of them (its
    intent labels the threat task). A clutter plurality -> (None, "clutter", None).
    """
    det_truth = {str(d.id): d.extra.get("truth_id") for d in detections}
    info = _truth_info(truth)
    votes: dict[Any, Counter] = defaultdict(Counter)
    for snap in tracks:
        for i in snap.detections:
            tid = det_truth.get(str(i))
            votes[snap.track][None if tid is None else str(tid)] += 1
    return {track: _label_from_votes(c, info, clutter_wins_ties=True) for track, c in votes.items()}


def label_tracks_by_position(tracks: Iterable, truth: Iterable, cutoff_m: float = 50.0,
                             detections: Iterable | None = None,
                             ) -> dict[Any, tuple[str | None, str | None, str | None]]:
    """Track id -> (truth id, kind, intent) of the object the track *follows*.

    At each of the track's confirmed snapshots the nearest truth object (truth
    interpolated to the snapshot time, ENU m) within ``cutoff_m`` gets a vote (none
    within: a vote for clutter). The track's kind is the kind with most votes (ties:
    clutter last), its truth object the most-voted object of that kind. Unlike
    :func:`label_tracks` (plurality of the detections used), a bird's track that the
    tracker also hung drones' RF bearings on stays a bird track: the label says what
    the track localises, whatever it was fed. A track hopping between swarm members
    is still a drone track.

    With ``detections`` (whose ``extra["truth_id"]`` the simulator writes), a snapshot
    with no truth object within ``cutoff_m`` votes instead for the object that produced
    the plurality of the track's detections (:func:`label_tracks`; clutter when that
    is clutter): a track fed by a drone's camera and RF reports but placed 100 m off
    along the camera ray is a (badly localised) drone track, not clutter.
    """
    from .tracking_metrics import TruthTable

    tracks = list(tracks)
    truth = list(truth)
    fallback = label_tracks(tracks, detections, truth) if detections is not None else {}
    table = TruthTable.from_states(truth)
    info = _truth_info(truth)
    by_track: dict[Any, list] = defaultdict(list)
    for snap in tracks:
        if snap.status == "confirmed":
            by_track[snap.track].append(snap)
    out = {}
    for track, snaps in by_track.items():
        t = np.array([float(x.t) for x in snaps])
        pos = np.array([x.position for x in snaps], float)
        X = table.at(t)[:, :, 0:3]  # (m, N, 3)
        with np.errstate(invalid="ignore"):
            d = np.linalg.norm(X - pos[:, None, :], axis=2)
        d = np.where(np.isfinite(d), d, np.inf)
        votes: Counter = Counter()
        if d.shape[1]:
            j = np.argmin(d, axis=1)
            near = d[np.arange(len(t)), j] <= cutoff_m
            for jj, ok in zip(j.tolist(), near.tolist()):
                votes[str(table.ids[jj]) if ok else fallback.get(track, (None,))[0]] += 1
        else:
            votes[fallback.get(track, (None,))[0]] += len(t)
        out[track] = _label_from_votes(votes, info, clutter_wins_ties=False)
    return out


def _truth_info(truth: Iterable) -> dict[str, tuple[str | None, str | None]]:
    """Truth id -> (kind, intent), the last non-empty value of each over the rows."""
    info: dict[str, tuple[str | None, str | None]] = {}
    for st in truth:
        kind0, intent0 = info.get(st.id, (None, None))
        info[st.id] = (st.kind or kind0, st.intent or intent0)
    return info


def _label_from_votes(votes: Counter, info: Mapping, clutter_wins_ties: bool) -> tuple[str | None, str | None, str | None]:
    """(truth id, kind, intent) from votes {truth id or None (clutter): count}: the kind with most
    votes, then its most-voted object."""
    by_kind: Counter = Counter()
    for tid, n in votes.items():
        by_kind["clutter" if tid is None else (info.get(tid, (None, None))[0] or "unknown")] += n
    kind = max(sorted(by_kind), key=lambda k: (by_kind[k], (k == "clutter") == clutter_wins_ties))
    if kind == "clutter":
        return (None, "clutter", None)
    tid = max(sorted(t for t in votes if t is not None and info.get(t, (None, None))[0] == kind), key=lambda t: votes[t])
    return (tid, kind, info.get(tid, (None, None))[1])


def make_trackset(assessments, labels: Mapping[Any, tuple], task: str = "detection",
                  min_duration_s: float = 0.0) -> TrackSet:
    """Join assessment rows with truth labels for ``task`` ('detection' or 'threat').

    Tracks assessed for less than ``min_duration_s`` (last row time - first row time) are left out.
    """
    rows = [a for a in assessments if a.track in labels]
    span: dict = {}
    for a in rows:
        lo, hi = span.get(a.track, (a.t, a.t))
        span[a.track] = (min(lo, a.t), max(hi, a.t))
    keep_tracks = [t for t in dict.fromkeys(a.track for a in rows) if span[t][1] - span[t][0] >= min_duration_s]
    index = {t: i for i, t in enumerate(keep_tracks)}
    rows = [a for a in rows if a.track in index]
    rv = np.zeros((len(rows), 4))
    ra = np.zeros((len(rows), 4), bool)
    for r, a in enumerate(rows):
        for j, k in enumerate(COMPONENTS):
            v = a.evidence.get(k)
            if v is not None:
                rv[r, j], ra[r, j] = float(v), True
    rt = np.array([index[a.track] for a in rows], int)
    n = len(keep_tracks)
    cnt = np.zeros((n, 4))
    tot = np.zeros((n, 4))
    np.add.at(cnt, rt, ra.astype(float))
    np.add.at(tot, rt, rv * ra)
    values = np.where(cnt > 0, tot / np.maximum(cnt, 1), 0.0)
    y, kinds, intents = [], [], []
    for t in keep_tracks:
        _, kind, intent = labels[t]
        drone = kind == "drone"
        y.append(float(drone if task == "detection" else (drone and (intent or "").upper() in HOSTILE_INTENTS)))
        kinds.append(kind)
        intents.append(intent)
    return TrackSet(tuple(keep_tracks), values, cnt > 0, np.array(y), tuple(kinds), tuple(intents), rv, ra, rt)


# -- metrics ---------------------------------------------------------------------
def roc_curve(scores, labels) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ROC: (fpr, tpr, thresholds), thresholds decreasing; predicted positive = score >= threshold."""
    s = np.asarray(scores, float)
    y = np.asarray(labels, float)
    order = np.argsort(-s, kind="mergesort")
    s, y = s[order], y[order]
    distinct = np.r_[np.where(np.diff(s))[0], len(s) - 1]
    tp = np.cumsum(y)[distinct]
    fp = np.cumsum(1 - y)[distinct]
    P, N = max(y.sum(), 1e-300), max((1 - y).sum(), 1e-300)
    return np.r_[0.0, fp / N], np.r_[0.0, tp / P], np.r_[np.inf, s[distinct]]


def auc(scores, labels) -> float:
    """Area under the ROC curve = P(score of a positive > score of a negative), ties 1/2."""
    s = np.asarray(scores, float)
    y = np.asarray(labels, bool)
    n1, n0 = int(y.sum()), int((~y).sum())
    if n1 == 0 or n0 == 0:
        return float("nan")
    r = stats.rankdata(s)
    return float((r[y].sum() - n1 * (n1 + 1) / 2) / (n1 * n0))


def tpr_at_far(scores, labels, fars: Sequence[float] = FARS) -> dict[str, float]:
    """Best TPR with FPR <= each FAR; keys formatted as "0.01", "0.05", "0.10"."""
    fpr, tpr, _ = roc_curve(scores, labels)
    return {f"{f:.2f}": float(np.max(tpr[fpr <= f + 1e-12])) for f in fars}


def accuracy_far(scores, labels, threshold: float = DEFAULT_THRESHOLD) -> tuple[float, float]:
    """(accuracy, FAR = FP / negatives) with predicted positive = score >= threshold."""
    pred = np.asarray(scores) >= threshold
    y = np.asarray(labels, bool)
    acc = float(np.mean(pred == y)) if y.size else float("nan")
    far = float(np.sum(pred & ~y) / max(np.sum(~y), 1))
    return acc, far


def mcnemar(correct_a, correct_b) -> tuple[float, float, int, int]:
    """McNemar's test with continuity correction (Eq. C.2): (chi2, p, b, c)."""
    a = np.asarray(correct_a, bool)
    b_ = np.asarray(correct_b, bool)
    b = int(np.sum(a & ~b_))
    c = int(np.sum(~a & b_))
    if b + c == 0:
        return 0.0, 1.0, b, c
    chi2 = (abs(b - c) - 1.0) ** 2 / (b + c)  # Eq. C.2
    return float(chi2), float(stats.chi2.sf(chi2, 1)), b, c


def corrected_t_interval(fold_values: Sequence[float], n_test_over_n_train: float, level: float = 0.95):
    """Nadeau-Bengio corrected resampled t interval (Eq. C.1): mean +- t * sqrt((1/k + n_te/n_tr) s^2)."""
    x = np.asarray(fold_values, float)
    k = len(x)
    m = float(x.mean())
    if k < 2:
        return m, m, m
    half = stats.t.ppf(0.5 + level / 2, k - 1) * math.sqrt((1.0 / k + n_test_over_n_train) * x.var(ddof=1))
    return m, m - half, m + half


def _scores(ts: TrackSet, weights: FusionWeights, modalities: Sequence[str]) -> np.ndarray:
    """Track scores: the mean over each track's rows of Eq. 2 restricted to ``modalities`` (+ context).

    Without rows (a TrackSet built from per-track evidence only), Eq. 2 on the per-track means.
    """
    mask = np.array([k in modalities or k == "context" for k in COMPONENTS])
    if ts.row_track is None:
        t, _ = fuse_arrays(ts.values, ts.available & mask, weights)
        return t
    t_rows, _ = fuse_arrays(ts.row_values, ts.row_available & mask, weights)
    n = len(ts.labels)
    return np.bincount(ts.row_track, weights=t_rows, minlength=n) / np.maximum(np.bincount(ts.row_track, minlength=n), 1)


def evaluate_scores(scores, labels, threshold: float = DEFAULT_THRESHOLD) -> dict:
    acc, far = accuracy_far(scores, labels, threshold)
    return {"auc": auc(scores, labels), "tpr_at_far": tpr_at_far(scores, labels), "accuracy": acc, "far": far}


def ablation_table(ts: TrackSet, weights: FusionWeights = PAPER_WEIGHTS, rows=ABLATIONS,
                   threshold: float = DEFAULT_THRESHOLD) -> list[dict]:
    """Table VI-B/VII rows: AUC, TPR at FAR 1/5/10%, accuracy and FAR for each modality set."""
    out = []
    for name, mods in rows:
        s = _scores(ts, weights, mods)
        out.append({"configuration": name, "modalities": list(mods), **evaluate_scores(s, ts.labels, threshold)})
    return out


def deployment_table(ts: TrackSet, weights: FusionWeights = PAPER_WEIGHTS, threshold: float = DEFAULT_THRESHOLD):
    """Table D-I: the same metrics for the deployment configurations' modality sets."""
    return ablation_table(ts, weights, DEPLOYMENTS, threshold)


def sensitivity_table(ts: TrackSet, extra: Sequence[tuple[str, FusionWeights]] = (),
                      threshold: float = DEFAULT_THRESHOLD) -> list[dict]:
    """Table D-II: accuracy/FAR/AUC of full fusion under each weight vector."""
    out = []
    for name, w in tuple(SENSITIVITY_WEIGHTS) + tuple(extra):
        s = _scores(ts, w, ("rf", "acoustic", "visual"))
        out.append({"weights_name": name, "weights": w.as_dict(), **evaluate_scores(s, ts.labels, threshold)})
    return out


def mcnemar_table(ts: TrackSet, weights: FusionWeights = PAPER_WEIGHTS, threshold: float = DEFAULT_THRESHOLD,
                  alpha: float = 0.05) -> dict:
    """McNemar of full fusion vs every other ablation row, Bonferroni alpha / m."""
    full = _scores(ts, weights, ("rf", "acoustic", "visual")) >= threshold
    y = ts.labels.astype(bool)
    others = [r for r in ABLATIONS if r[0] != "Full fusion"]
    m = len(others)
    rows = []
    for name, mods in others:
        pred = _scores(ts, weights, mods) >= threshold
        chi2, p, b, c = mcnemar(full == y, pred == y)
        rows.append({"configuration": name, "chi2": chi2, "p_value": p, "b_full_only_right": b,
                     "c_ablation_only_right": c, "significant": bool(p < alpha / m)})
    return {"alpha": alpha, "comparisons": m, "bonferroni_alpha": alpha / m, "rows": rows}


def stratified_folds(labels, k: int, seed: int) -> np.ndarray:
    """Fold index (0..k-1) of each item: each class shuffled (``seed``) and dealt round-robin."""
    labels = np.asarray(labels)
    rng = np.random.default_rng(seed)
    folds = np.zeros(len(labels), int)
    for cls in (0.0, 1.0):
        idx = np.flatnonzero(labels == cls)
        rng.shuffle(idx)
        folds[idx] = np.arange(len(idx)) % k
    return folds


def cross_validate(ts: TrackSet, k: int = 5, seed: int = 0, prior_strength: float = 20.0,
                   threshold: float = DEFAULT_THRESHOLD, learn: bool = True) -> dict:
    """Stratified k-fold CV of full fusion; per fold the weights are learned on the training tracks.

    Returns per-fold AUC/accuracy/FAR and their Eq. C.1 95% intervals.
    """
    from droneshield.fusion.weights import learn_weights

    folds = stratified_folds(ts.labels, k, seed)
    per = {"auc": [], "accuracy": [], "far": []}
    learned = []
    for f in range(k):
        tr, te = np.flatnonzero(folds != f), np.flatnonzero(folds == f)
        w = PAPER_WEIGHTS
        if learn:
            post = learn_weights(ts.values[tr], ts.available[tr], ts.labels[tr], prior_strength=prior_strength,
                                 n_steps=600, n_burn=300, seed=seed + f)
            w = post.mean
            learned.append(w.as_dict())
        s = _scores(ts.subset(te), w, ("rf", "acoustic", "visual"))
        r = evaluate_scores(s, ts.labels[te], threshold)
        for key, vals in per.items():
            vals.append(r[key])
    ratio = 1.0 / (k - 1)  # n_test / n_train for k equal folds
    out = {"k": k, "n_test_over_n_train": ratio, "folds": per, "learned_weights": learned}
    for key, vals in per.items():
        m, lo, hi = corrected_t_interval(vals, ratio)
        out[key] = {"mean": m, "ci95": [lo, hi]}
    return out


def cross_validated_ablation(ts: TrackSet, k: int = 5, seed: int = 0, prior_strength: float = 20.0,
                             rows=ABLATIONS, threshold: float = DEFAULT_THRESHOLD) -> list[dict]:
    """Table VI-B with Bayesian-adapted weights, out of fold: for each row (modality set) and
    each of ``k`` stratified folds the Dirichlet posterior (Eq. 3) is learned on the training
    tracks *with only that row's modalities* (+ context), and the held-out tracks are scored
    with its posterior-mean weights; the metrics are computed on the pooled out-of-fold
    scores. Every system, each pair included, is adapted to its own modalities on data it is
    then not scored on.
    """
    from droneshield.fusion.weights import learn_weights

    folds = stratified_folds(ts.labels, k, seed)
    out = []
    for name, mods in rows:
        mask = np.array([c in mods or c == "context" for c in COMPONENTS])
        scores = np.zeros(len(ts.labels))
        weights = []
        for f in range(k):
            tr, te = np.flatnonzero(folds != f), np.flatnonzero(folds == f)
            post = learn_weights(ts.values[tr], ts.available[tr] & mask, ts.labels[tr], prior_strength=prior_strength,
                                 n_steps=600, n_burn=300, seed=seed + f)
            weights.append(post.mean.as_dict())
            part = _scores(ts.subset(te), post.mean, mods)
            scores[te] = part
        out.append({"configuration": name, "modalities": list(mods), **evaluate_scores(scores, ts.labels, threshold),
                    "fold_weights": weights})
    return out


# -- output ----------------------------------------------------------------------
def plot_roc(ts: TrackSet, path: str, weights: FusionWeights = PAPER_WEIGHTS, title: str = "Fusion ROC") -> str:
    """Write the ROC curves of every ablation row to ``path`` (PNG/PDF by extension, Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 5))
    for name, mods in ABLATIONS:
        s = _scores(ts, weights, mods)
        fpr, tpr, _ = roc_curve(s, ts.labels)
        ax.step(fpr, tpr, where="post", lw=2.0 if name == "Full fusion" else 1.0,
                label=f"{name} (AUC {auc(s, ts.labels):.3f})")
    ax.plot([0, 1], [0, 1], "k:", lw=0.8)
    ax.set_xlabel("false alarm rate (FPR)")
    ax.set_ylabel("true positive rate")
    ax.set_title(title)
    ax.legend(loc="lower right", fontsize=7)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.01)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def markdown_table(rows: Sequence[dict]) -> str:
    """A Table VI-B-like Markdown table from :func:`ablation_table` rows."""
    lines = ["| System | AUC-ROC | TPR @ FAR=1% | TPR @ FAR=5% | TPR @ FAR=10% | Accuracy | FAR |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        t = r["tpr_at_far"]
        lines.append(f"| {r.get('configuration', r.get('weights_name'))} | {r['auc']:.3f} | {100 * t['0.01']:.1f}% | "
                     f"{100 * t['0.05']:.1f}% | {100 * t['0.10']:.1f}% | {100 * r['accuracy']:.1f}% | {100 * r['far']:.1f}% |")
    return "\n".join(lines)


def evaluate_assessments(assessments, tracks, detections, truth, task: str = "detection",
                         weights: FusionWeights = PAPER_WEIGHTS, roc_path: str | None = None,
                         cv: bool = True) -> dict:
    """The ``--assessments`` branch of ``droneshield evaluate``: one JSON-ready dict.

    Keys: ``auc``, ``tpr_at_far`` {"0.01","0.05","0.10"}, ``accuracy``, ``far``
    (full fusion at the default threshold), ``ablation`` (Table VI-B rows),
    ``deployments`` (D-I), ``weight_sensitivity`` (D-II), ``mcnemar``,
    ``cross_validation`` (Eq. C.1 intervals), ``n_assessed_tracks``/``n_positive``,
    ``roc_plot`` (path, when written).
    """
    assessments = list(assessments)
    labels = label_tracks(tracks, detections, truth)
    ts = make_trackset(assessments, labels, task)
    out: dict[str, Any] = {"task": task, "n_assessed_tracks": len(ts.labels), "n_positive": int(ts.labels.sum())}
    if len(ts.labels) == 0 or ts.labels.min() == ts.labels.max():
        out["error"] = "need tracks of both classes to score assessments"
        return out
    abl = ablation_table(ts, weights)
    full = abl[-1]
    out.update({"auc": full["auc"], "tpr_at_far": full["tpr_at_far"], "accuracy": full["accuracy"], "far": full["far"],
                "threshold": DEFAULT_THRESHOLD, "ablation": abl, "deployments": deployment_table(ts, weights),
                "weight_sensitivity": sensitivity_table(ts), "mcnemar": mcnemar_table(ts, weights)})
    if cv and min(int(ts.labels.sum()), int((1 - ts.labels).sum())) >= 5:
        out["cross_validation"] = cross_validate(ts)
    if roc_path:
        out["roc_plot"] = plot_roc(ts, roc_path, weights)
    return out


def dumps(obj) -> str:
    """JSON with NaN/inf written as null."""
    return json.dumps(_clean_nan(obj), allow_nan=False)



def _clean_nan(o):
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: _clean_nan(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean_nan(v) for v in o]
    return o


def evaluate_assessments_cli(args, truth_records) -> tuple[dict, bool]:
    """``droneshield evaluate --assessments A --tracks T --detections D --truth X`` part.

    Returns (result keys, had_issues). Bad lines are printed on stderr. The track
    and detection files give each track its truth object (majority ``truth_id``).
    """
    import sys

    from droneshield.core import formats

    missing = [f"--{n}" for n in ("tracks", "detections") if getattr(args, n, None) is None]
    if missing:
        raise ValueError(f"--assessments needs {' and '.join(missing)} (to find each track's truth object)")
    site = formats.read_site(args.site) if getattr(args, "site", None) else None
    res_a = formats.read_assessments(args.assessments)
    res_t = formats.read_tracks(args.tracks, site=site)
    res_d = formats.read_detections(args.detections, site=site)
    bad = False
    for issue in list(res_a.issues) + list(res_t.issues) + list(res_d.issues):
        print(str(issue), file=sys.stderr)
        bad = True
    out = evaluate_assessments(res_a.records, res_t.records, res_d.records, truth_records,
                               task=getattr(args, "task", "detection") or "detection",
                               roc_path=getattr(args, "roc_plot", None), cv=not getattr(args, "no_cv", False))
    return _clean_nan(out), bad
