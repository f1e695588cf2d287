"""NEES diagnostics: the chi-square tail / body split and the NEES by the truth's motion."""
import numpy as np
import pytest
from scipy.stats import chi2

from droneshield.core.types import TrackState, TruthState
from droneshield.evaluation import (
    MOTION_CLASSES,
    TruthTable,
    evaluate_tracks,
    nees_by_truth_motion,
    nees_tail_breakdown,
    truth_motion_class,
)


def test_a_matched_filters_nees_has_the_chi_square_tail_and_body():
    rng = np.random.default_rng(3)
    x = rng.chisquare(6, 400_000)
    b = nees_tail_breakdown(x, 6, 0.99)
    assert b["quantile"] == pytest.approx(chi2.ppf(0.99, 6))
    assert b["fraction_above"] == pytest.approx(0.01, abs=1e-3)
    # the closed form d F_{d+2}(q) / F_d(q) against the samples' own truncated mean
    assert b["body_mean_expected"] == pytest.approx(np.mean(x[x <= b["quantile"]]), abs=0.01)
    assert b["body_mean"] == pytest.approx(b["body_mean_expected"], abs=0.01)
    assert b["contribution_above"] == pytest.approx(b["contribution_above_expected"], abs=0.01)
    assert b["body_mean_expected"] * 0.99 + b["contribution_above_expected"] == pytest.approx(6.0)
    # body and tail add up to the mean
    assert b["body_mean"] * (1 - b["fraction_above"]) + b["contribution_above"] == pytest.approx(x.mean())


def test_a_conservative_body_with_a_heavy_tail_is_told_apart_from_a_matched_filter():
    rng = np.random.default_rng(4)
    # 94% of samples with covariances 1.6x too wide, 6% with errors 3x (in sigma) too big:
    # the mean is near 6, the split is not
    x = np.r_[rng.chisquare(6, 94_000) / 1.6, 9.0 * rng.chisquare(6, 6_000)]
    assert 5.0 < x.mean() < 7.0
    b = nees_tail_breakdown(x, 6, 0.99)
    assert b["fraction_above"] > 0.03
    assert b["body_mean"] < 0.8 * b["body_mean_expected"]
    assert b["contribution_above"] > 1.5


def test_tail_breakdown_rejects_a_bad_probability_and_handles_no_samples():
    with pytest.raises(ValueError, match="probability"):
        nees_tail_breakdown([1.0, 2.0], 6, 1.0)
    with pytest.raises(ValueError, match="dim"):
        nees_tail_breakdown([1.0], 0)
    b = nees_tail_breakdown([], 6)
    assert b["samples"] == 0 and b["fraction_above"] is None and b["body_mean"] is None


def test_motion_classes_of_velocities_and_accelerations():
    v = np.array([[0.1, 0, 0], [10, 0, 0], [10, 0, 0], [10, 0, 0], [10, 0, 2.0], [0.2, 0, 0]])
    a = np.array([[0.1, 0, 0], [0, 0, 0], [0, 3.0, 0], [3.0, 0, 0], [0, 0, 0], [2.0, 0, 0]])
    names = [MOTION_CLASSES[c] for c in truth_motion_class(v, a)]
    # the last: slow but accelerating (leaving a hover)
    assert names == ["hover", "cruise", "turn", "accel", "climb", "accel"]


def _flight():
    """ENU truth at 10 Hz: hover 0-10 s, accelerate east at 2 m/s^2 10-15 s, a level turn at 10 m/s and
    0.3 rad/s (3 m/s^2) 15-25 s, then a straight climb at 2 m/s 25-35 s."""
    out, p = [], np.array([0.0, 0.0, 50.0])
    heading = 0.0  # rad from east
    for k in range(351):
        t = 0.1 * k
        if t < 10:
            v = np.zeros(3)
        elif t < 15:
            v = np.array([2.0 * (t - 10), 0.0, 0.0])
        elif t < 25:
            heading = 0.3 * (t - 15)
            v = 10.0 * np.array([np.cos(heading), np.sin(heading), 0.0])
        else:
            v = 10.0 * np.array([np.cos(3.0), np.sin(3.0), 0.0]) + np.array([0.0, 0.0, 2.0])
        if k:
            p = p + 0.1 * v
        out.append((t, p.copy(), v))
    return out


def test_nees_by_truth_motion_groups_the_samples_by_what_the_drone_was_doing():
    flight = _flight()
    truth = [TruthState(t=t, id="D1", position=tuple(p), velocity=tuple(v), kind="drone") for t, p, v in flight]
    # a track whose error is 1, 2, 3, 4 sigma (NEES 1, 4, 9, 16) in the hover, acceleration, turn, climb:
    # in position while it hovers and turns, in velocity while it accelerates and climbs
    tracks = []
    for t, p, v in flight:
        k = 1.0 if t < 10 else 2.0 if t < 15 else 3.0 if t < 25 else 4.0
        in_velocity = 10 <= t < 15 or t >= 25
        x = np.r_[p, v] + (np.r_[0, 0, 0, k, 0, 0] if in_velocity else np.r_[k, 0, 0, 0, 0, 0])
        tracks.append(TrackState(t=t, track=7, status="confirmed", position=tuple(x[:3]), velocity=tuple(x[3:]),
                                 covariance=tuple(map(tuple, np.eye(6)))))
    table = TruthTable.from_states(truth)
    scores = evaluate_tracks(table, tracks, cutoff_m=50.0)
    assert scores.nees6_t.size == scores.nees6.size == scores.nees6_truth.size
    out = nees_by_truth_motion(scores, table)
    assert out["hover"]["nees_median"] == pytest.approx(1.0)
    assert out["accel"]["nees_median"] == pytest.approx(4.0)
    assert out["turn"]["nees_median"] == pytest.approx(9.0)
    assert out["climb"]["nees_median"] == pytest.approx(16.0)
    # the 6-D value split into its position and velocity marginals (identity covariance: they add up)
    assert out["hover"]["position_nees_mean"] == pytest.approx(1.0) and out["hover"]["velocity_nees_mean"] == 0.0
    assert out["turn"]["position_nees_mean"] == pytest.approx(9.0, rel=0.01)
    assert out["turn"]["velocity_nees_mean"] < 0.5  # a sample or two at the joins between segments
    assert out["accel"]["velocity_nees_mean"] == pytest.approx(4.0, rel=0.05)
    assert out["accel"]["position_nees_mean"] < 0.5
    assert out["climb"]["velocity_nees_mean"] == pytest.approx(16.0, rel=0.01)
    assert scores.nees6_position.size == scores.nees6_velocity.size == scores.nees6.size
    assert np.allclose(scores.nees6_position + scores.nees6_velocity, scores.nees6)
    assert out["cruise"]["samples"] <= 3  # only the joins between segments
    for name, n in (("hover", 100), ("accel", 50), ("turn", 100), ("climb", 100)):
        assert abs(out[name]["samples"] - n) <= 3, (name, out[name])
    assert sum(c["fraction"] for c in out.values()) == pytest.approx(1.0)


def test_nees_by_truth_motion_needs_the_samples_times():
    from droneshield.evaluation import TrackingScores

    table = TruthTable.from_states([TruthState(t=0.0, id="D1", position=(0, 0, 0), velocity=(0, 0, 0))])
    z = np.zeros(0)
    s = TrackingScores(50.0, 50.0, z, z, z, z, z, z, z, z, z, z, 0, 0.0, 0.0, 0, np.ones(3), np.ones(3), 1, 1, 0.0)
    with pytest.raises(ValueError, match="evaluate_tracks"):
        nees_by_truth_motion(s, table)


def test_evaluate_cli_adds_the_nees_breakdown_on_request(tmp_path, capsys):
    import json

    from droneshield.cli import main
    from droneshield.core import formats

    flight = _flight()
    formats.write_truth(tmp_path / "truth.jsonl",
                        [TruthState(t=t, id="D1", position=tuple(p), velocity=tuple(v), kind="drone")
                         for t, p, v in flight])
    formats.write_tracks(tmp_path / "tracks.jsonl", [
        TrackState(t=t, track=7, status="confirmed", position=tuple(p + [2.0, 0, 0]), velocity=tuple(v),
                   covariance=tuple(map(tuple, np.eye(6)))) for t, p, v in flight])
    args = ["evaluate", "--truth", str(tmp_path / "truth.jsonl"), "--tracks", str(tmp_path / "tracks.jsonl")]
    assert main(args) == 0
    assert "nees_tail" not in json.loads(capsys.readouterr().out)
    assert main(args + ["--nees-breakdown"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["nees_tail"]["fraction_above"] == 0.0 and out["nees_tail"]["body_mean"] == pytest.approx(4.0)
    assert out["nees_by_truth_motion"]["hover"]["nees_mean"] == pytest.approx(4.0)
    assert set(out["nees_by_truth_motion"]) == set(MOTION_CLASSES)
