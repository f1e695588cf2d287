"""Fusion evaluation metrics: ROC/AUC, TPR at FAR, McNemar (Eq. C.2), corrected t (Eq. C.1), ablations."""
import math

import numpy as np
import pytest
from scipy import stats

from droneshield.evaluation.fusion_metrics import (
    TrackSet,
    ablation_table,
    accuracy_far,
    auc,
    corrected_t_interval,
    cross_validate,
    mcnemar,
    mcnemar_table,
    plot_roc,
    roc_curve,
    tpr_at_far,
)


def test_auc_is_the_probability_a_positive_outscores_a_negative_with_ties_half():
    scores = [0.9, 0.8, 0.8, 0.3, 0.2]
    labels = [1, 1, 0, 1, 0]
    # Pairs (pos, neg): (0.9,0.8)=1 (0.9,0.2)=1 (0.8,0.8)=.5 (0.8,0.2)=1 (0.3,0.8)=0 (0.3,0.2)=1 -> 4.5/6
    assert auc(scores, labels) == pytest.approx(4.5 / 6)
    fpr, tpr, _ = roc_curve(scores, labels)
    assert np.trapezoid(tpr, fpr) == pytest.approx(4.5 / 6)


def test_tpr_at_far_takes_the_best_tpr_within_the_false_alarm_budget():
    rng = np.random.default_rng(0)
    neg = rng.normal(0, 1, 20000)
    pos = rng.normal(2, 1, 20000)
    s = np.r_[pos, neg]
    y = np.r_[np.ones_like(pos), np.zeros_like(neg)]
    got = tpr_at_far(s, y)
    for far, key in [(0.01, "0.01"), (0.05, "0.05"), (0.10, "0.10")]:
        expect = stats.norm.sf(stats.norm.isf(far) - 2.0)  # binormal ROC, d' = 2
        assert got[key] == pytest.approx(expect, abs=0.015)  # ~3 binomial s.d. at n=20000
    assert auc(s, y) == pytest.approx(stats.norm.cdf(2 / math.sqrt(2)), abs=0.005)


def test_accuracy_and_far_at_a_threshold():
    acc, far = accuracy_far([0.9, 0.5, 0.4, 0.1], [1, 0, 1, 0], threshold=0.45)
    assert acc == 0.5 and far == 0.5


def test_mcnemar_matches_eq_c2_by_hand():
    a = np.array([1] * 30 + [0] * 5 + [1] * 60, bool)  # b = 30 only-A-right, c = 5 only-B-right
    b = np.array([0] * 30 + [1] * 5 + [1] * 60, bool)
    chi2, p, nb, nc = mcnemar(a, b)
    assert (nb, nc) == (30, 5)
    assert chi2 == pytest.approx((25 - 1) ** 2 / 35)
    assert p == pytest.approx(stats.chi2.sf((24**2) / 35, 1))


def test_corrected_t_interval_is_wider_than_the_naive_one_by_eq_c1():
    x = [0.95, 0.97, 0.96, 0.94, 0.98]
    m, lo, hi = corrected_t_interval(x, 0.25)
    s2 = np.var(x, ddof=1)
    half = stats.t.ppf(0.975, 4) * math.sqrt((1 / 5 + 0.25) * s2)
    assert (m, lo, hi) == pytest.approx((0.96, 0.96 - half, 0.96 + half))
    naive = stats.t.ppf(0.975, 4) * math.sqrt(s2 / 5)
    assert hi - lo > 2 * naive


def _synthetic(n=600, seed=0):
    """Drones: each modality sees it with its own blind spot; confusers: low evidence."""
    rng = np.random.default_rng(seed)
    y = (rng.random(n) < 0.5).astype(float)
    values = np.where(y[:, None] == 1, rng.beta(5, 2, (n, 4)), rng.beta(2, 5, (n, 4)))
    avail = rng.random((n, 4)) > 0.25
    avail[:, 3] = True
    return TrackSet(tuple(range(n)), values, avail, y)


def test_ablation_rows_and_full_fusion_beats_every_subset_on_complementary_modalities():
    ts = _synthetic()
    rows = ablation_table(ts)
    assert [r["configuration"] for r in rows][-1] == "Full fusion"
    full = rows[-1]["auc"]
    assert all(r["auc"] < full for r in rows[:-1])
    mc = mcnemar_table(ts)
    assert mc["comparisons"] == 6 and mc["bonferroni_alpha"] == pytest.approx(0.05 / 6)


def test_cross_validation_reports_eq_c1_intervals_around_the_fold_mean(tmp_path):
    ts = _synthetic(300, seed=1)
    cv = cross_validate(ts, k=5, seed=0)
    for key in ("auc", "accuracy", "far"):
        lo, hi = cv[key]["ci95"]
        assert lo <= cv[key]["mean"] <= hi
        assert cv[key]["mean"] == pytest.approx(np.mean(cv["folds"][key]))
    assert len(cv["learned_weights"]) == 5
    path = plot_roc(ts, str(tmp_path / "roc.png"))
    assert (tmp_path / "roc.png").stat().st_size > 1000 and path.endswith("roc.png")


def test_position_labels_name_the_object_a_track_follows_not_the_bearings_it_was_fed():
    from droneshield.core.types import Detection, TrackState, TruthState
    from droneshield.evaluation.fusion_metrics import label_tracks, label_tracks_by_position

    times = [float(k) for k in range(10)]
    bird, drone = (0.0, 500.0, 50.0), (300.0, 500.0, 80.0)
    truth = [TruthState(t, "B1", bird, (0.0, 0.0, 0.0), kind="bird") for t in times]
    truth += [TruthState(t, "D1", drone, (0.0, 0.0, 0.0), kind="drone", intent="ATTACK_VECTOR") for t in times]
    dets = [Detection(t, "rad1", f"r{k}", range_m=500.0, extra={"truth_id": "B1"}) for k, t in enumerate(times[:3])]
    dets += [Detection(t, "rf1", f"b{k}", az_deg=31.0, extra={"truth_id": "D1"}) for k, t in enumerate(times)]
    cov = tuple(tuple(float(i == j) for j in range(6)) for i in range(6))
    # Track 1 sits on the bird (3 m off) but was handed the drone's 10 bearings and 3 bird reports;
    # track 2 follows nothing (400 m from both).
    t1 = [TrackState(t, 1, "confirmed", (3.0, 500.0, 50.0), (0.0, 0.0, 0.0), cov,
                     (f"b{k}",) + ((f"r{k}",) if k < 3 else ())) for k, t in enumerate(times)]
    t2 = [TrackState(t, 2, "confirmed", (0.0, 900.0, 50.0), (0.0, 0.0, 0.0), cov, ()) for t in times]
    assert label_tracks(t1, dets, truth)[1] == ("D1", "drone", "ATTACK_VECTOR")  # plurality of detections
    by_pos = label_tracks_by_position(t1 + t2, truth, cutoff_m=50.0)
    assert by_pos[1] == ("B1", "bird", None)
    assert by_pos[2] == (None, "clutter", None)


def test_position_labels_with_detections_fall_back_to_what_fed_a_track_that_follows_nothing():
    from droneshield.core.types import Detection, TrackState, TruthState
    from droneshield.evaluation.fusion_metrics import label_tracks_by_position

    times = [float(k) for k in range(10)]
    bird, drone = (0.0, 500.0, 50.0), (300.0, 500.0, 80.0)
    truth = [TruthState(t, "B1", bird, (0.0, 0.0, 0.0), kind="bird") for t in times]
    truth += [TruthState(t, "D1", drone, (0.0, 0.0, 0.0), kind="drone", intent="ATTACK_VECTOR") for t in times]
    dets = [Detection(t, "rf1", f"b{k}", az_deg=31.0, extra={"truth_id": "D1"}) for k, t in enumerate(times)]
    dets += [Detection(t, "rad1", f"r{k}", range_m=500.0, extra={"truth_id": "B1"}) for k, t in enumerate(times)]
    cov = tuple(tuple(float(i == j) for j in range(6)) for i in range(6))
    # Track 1: the drone's bearings placed 150 m short along the ray (near no object): a badly
    # localised drone track. Track 2: on the bird, fed the drone's bearings and nothing else: a bird
    # track. Track 3: nothing near it and nothing real fed it: clutter.
    t1 = [TrackState(t, 1, "confirmed", (150.0, 250.0, 40.0), (0.0, 0.0, 0.0), cov, (f"b{k}",)) for k, t in enumerate(times)]
    t2 = [TrackState(t, 2, "confirmed", (2.0, 500.0, 50.0), (0.0, 0.0, 0.0), cov, (f"b{k}",)) for k, t in enumerate(times)]
    t3 = [TrackState(t, 3, "confirmed", (0.0, 900.0, 50.0), (0.0, 0.0, 0.0), cov, ()) for t in times]
    labels = label_tracks_by_position(t1 + t2 + t3, truth, cutoff_m=50.0, detections=dets)
    assert labels[1] == ("D1", "drone", "ATTACK_VECTOR")
    assert labels[2] == ("B1", "bird", None)
    assert labels[3] == (None, "clutter", None)
    # Without detections the badly localised drone track is clutter.
    assert label_tracks_by_position(t1, truth, cutoff_m=50.0)[1] == (None, "clutter", None)


def test_cross_validated_ablation_adapts_each_system_to_its_own_modalities_out_of_fold():
    from droneshield.evaluation.fusion_metrics import ABLATIONS, cross_validated_ablation

    ts = _synthetic(n=400, seed=3)
    # RF carries no information here: the adapted systems should learn to down-weight it.
    rng = np.random.default_rng(4)
    ts.values[:, 0] = rng.random(len(ts.labels))
    rows = cross_validated_ablation(ts, k=5, seed=0)
    assert [r["configuration"] for r in rows] == [name for name, _ in ABLATIONS]
    full = rows[-1]
    assert all(r["auc"] < full["auc"] for r in rows[:-1] if "rf" not in r["modalities"] or len(r["modalities"]) == 1)
    for r in rows:
        assert len(r["fold_weights"]) == 5
        for w in r["fold_weights"]:
            assert min(w.values()) >= 0 and sum(w.values()) == pytest.approx(1.0)
    # Full fusion learns RF's weight below its prior mean 0.35 in every fold.
    assert all(w["rf"] < 0.35 for w in full["fold_weights"])
    # Adapted, RF + Acoustic is about Acoustic alone (RF weighed down), not worse by RF's noise.
    assert rows[3]["auc"] == pytest.approx(rows[1]["auc"], abs=0.02)
