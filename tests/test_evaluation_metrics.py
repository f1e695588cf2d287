"""Tracking metrics and Cramér–Rao bounds on hand-made cases whose values follow from the definitions."""
import math

import numpy as np
import pytest
from droneshield.core.types import (
    Intrinsics,
    Orientation,
    Sensor,
    Site,
    TrackState,
    TruthState,
)
from scipy.stats import chi2

from droneshield.evaluation.crlb import (
    crlb_rmse_m,
    horizontal_crlb,
    position_jacobian,
    posterior_crlb,
    single_scan_crlb,
)
from droneshield.evaluation.tracking_metrics import (
    evaluate_tracks,
    gospa,
    nees_interval,
    ospa,
)

C = 50.0


# ----------------------------------------------------------------------------- set metrics


def test_gospa_splits_into_localisation_and_missed_terms():
    # one truth matched at 5 m (3-4-5), one truth with no estimate: 25 + c^2/2
    g = gospa([[0, 0, 0], [100, 0, 0]], [[3, 4, 0]], cutoff_m=C)
    assert g.localisation_m2 == pytest.approx(25.0)
    assert g.missed_m2 == pytest.approx(C * C / 2)
    assert g.false_m2 == 0.0
    assert g.distance_m == pytest.approx(math.sqrt(25.0 + 1250.0))
    assert g.assignment == ((0, 0),)


def test_gospa_pair_beyond_cutoff_counts_as_one_missed_and_one_false():
    g = gospa([[0, 0, 0]], [[60, 0, 0]], cutoff_m=C)
    assert (g.n_missed, g.n_false) == (1, 1)
    assert g.localisation_m2 == 0.0
    assert g.distance_m == pytest.approx(C)  # sqrt(c^2/2 + c^2/2)


def test_gospa_picks_the_optimal_assignment_not_the_greedy_one():
    # d(0,0)=1, d(0,1)=2, d(1,0)=2, d(1,1)=5: greedy takes the 1 m pair and pays
    # 1 + 25 = 26; the optimum pairs (0,1) and (1,0) for 4 + 4 = 8
    X = [[0, 0, 0], [3, 0, 0]]
    Y = [[1, 0, 0], [-2, 0, 0]]
    g = gospa(X, Y, cutoff_m=C)
    assert g.localisation_m2 == pytest.approx(8.0)


def test_ospa_normalises_by_the_larger_set():
    o = ospa([[0, 0, 0]], [[3, 4, 0], [200, 0, 0]], cutoff_m=C)
    assert o == pytest.approx(math.sqrt((25.0 + C * C) / 2))
    assert ospa(np.zeros((0, 3)), np.zeros((0, 3)), C) == 0.0
    assert ospa([[0, 0, 0]], np.zeros((0, 3)), C) == C


def test_nees_interval_is_the_chi_square_quantile_over_n():
    lo, hi = nees_interval(10, 6)
    assert lo == pytest.approx(chi2.ppf(0.025, 60) / 10)
    assert hi == pytest.approx(chi2.ppf(0.975, 60) / 10)
    assert lo < 6 < hi


# ----------------------------------------------------------------------------- over time


def _truth_line(oid, t, x0, v):
    x0, v = np.asarray(x0, float), np.asarray(v, float)
    return [TruthState(t=float(s), id=oid, position=tuple(x0 + v * s), velocity=tuple(v), kind="drone") for s in t]


def _track(tid, t, pos, vel, sigma_m=1.0, sigma_v=1.0, status="confirmed"):
    cov = np.diag([sigma_m**2] * 3 + [sigma_v**2] * 3)
    return TrackState(t=float(t), track=tid, status=status, position=tuple(pos), velocity=tuple(vel),
                      covariance=tuple(map(tuple, cov)))


def test_truth_is_interpolated_to_the_track_time():
    t = np.arange(0.0, 5.0, 1.0)
    truth = _truth_line("a", t, [0, 0, 50], [10, 0, 0])
    # track reported half-way between truth samples, exactly on the true path
    tracks = [_track(1, s + 0.5, [10 * (s + 0.5), 0, 50], [10, 0, 0]) for s in t[:-1]]
    sc = evaluate_tracks(truth, tracks, cutoff_m=C)
    assert sc.rmse_m == pytest.approx(0.0, abs=1e-9)
    # the first truth step (t=0) has no track yet: one missed object of 5 steps
    assert sc.summary()["gospa_missed"] == pytest.approx(C * C / 2 / 5)
    assert sc.id_switches == 0


def test_id_switch_counted_when_a_truth_changes_track_and_mota_follows():
    t = np.arange(0.0, 10.0, 1.0)
    truth = _truth_line("a", t, [0, 0, 50], [5, 0, 0])
    # track 1 follows 'a' at 3 m offset for t < 5; track 2 takes over for t >= 5
    tracks = [_track(1 if s < 5 else 2, s, [5 * s, 3, 50], [5, 0, 0]) for s in t]
    # track 1 keeps reporting a far-off ghost after t=5 within max_age: it becomes a false track
    sc = evaluate_tracks(truth, tracks, cutoff_m=C, max_age_s=0.5)
    assert sc.id_switches == 1
    assert sc.rmse_m == pytest.approx(3.0)
    assert sc.motp_m == pytest.approx(3.0)
    # GT = 10, no misses, no false tracks, one switch -> MOTA = 1 - 1/10
    assert sc.mota == pytest.approx(0.9)
    assert sc.summary()["gospa_mean"] == pytest.approx(3.0)


def test_stale_tracks_expire_after_max_age_and_become_misses():
    t = np.arange(0.0, 6.0, 1.0)
    truth = _truth_line("a", t, [0, 0, 0], [0, 0, 0])
    tracks = [_track(1, 0.0, [0, 0, 0], [0, 0, 0])]
    sc = evaluate_tracks(truth, tracks, cutoff_m=C, max_age_s=2.0)
    # matched at t = 0, 1, 2; missed at 3, 4, 5
    assert list(sc.n_matched_t) == [1, 1, 1, 0, 0, 0]
    assert sc.mota == pytest.approx(0.5)


def test_deleted_record_ends_a_track_and_tentative_ones_are_ignored():
    t = np.arange(0.0, 4.0, 1.0)
    truth = _truth_line("a", t, [0, 0, 0], [0, 0, 0])
    tracks = [
        _track(1, 0.0, [0, 0, 0], [0, 0, 0]),
        _track(1, 1.0, [0, 0, 0], [0, 0, 0], status="deleted"),
        _track(2, 2.0, [100, 0, 0], [0, 0, 0], status="tentative"),
    ]
    sc = evaluate_tracks(truth, tracks, cutoff_m=C, max_age_s=10.0)
    assert list(sc.n_matched_t) == [1, 0, 0, 0]
    assert list(sc.n_tracks_t) == [1, 0, 0, 0]


def test_false_track_and_gospa_false_term():
    t = np.arange(0.0, 3.0, 1.0)
    truth = _truth_line("a", t, [0, 0, 0], [0, 0, 0])
    tracks = [_track(1, s, [0, 0, 0], [0, 0, 0]) for s in t] + [_track(9, s, [500, 0, 0], [0, 0, 0]) for s in t]
    sc = evaluate_tracks(truth, tracks, cutoff_m=C)
    s = sc.summary()
    assert s["gospa_false"] == pytest.approx(C * C / 2)
    assert s["false_tracks_per_step"] == pytest.approx(1.0)
    assert s["mota"] == pytest.approx(0.0)  # 1 - 3 FP / 3 GT


def test_nees_of_consistent_errors_lies_inside_its_interval_and_inflated_errors_do_not():
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 400.0, 1.0)
    truth = _truth_line("a", t, [0, 0, 0], [0, 0, 0])
    sig = np.array([2.0, 3.0, 1.0, 0.5, 0.5, 0.2])
    for scale, inside in ((1.0, True), (2.0, False)):
        e = rng.normal(size=(t.size, 6)) * sig * scale
        tracks = [
            TrackState(t=float(s), track=1, status="confirmed", position=tuple(e[k, :3]), velocity=tuple(e[k, 3:]),
                       covariance=tuple(map(tuple, np.diag(sig**2))))
            for k, s in enumerate(t)
        ]
        s = evaluate_tracks(truth, tracks, cutoff_m=C).summary()
        lo, hi = s["nees_interval_95"]
        assert s["nees_samples"] == t.size
        assert (lo <= s["nees_mean"] <= hi) is inside
        if not inside:
            assert s["nees_mean"] == pytest.approx(6 * scale**2, rel=0.15)


def _matched_model_kf_nees(rng, n_series, n_steps, dt_s=0.1, q_mps2=1.0, r_m=5.0, burn=20):
    """6-D NEES series (n_steps - burn, n_series) of Kalman filters on CV truth they model exactly
    (white-noise acceleration q per axis, position reports sigma r at 1/dt_s Hz), plus the errors
    and covariances of the last step block for building track snapshots."""
    F = np.array([[1.0, dt_s], [0.0, 1.0]])
    Q = q_mps2 * np.array([[dt_s**3 / 3, dt_s**2 / 2], [dt_s**2 / 2, dt_s]])
    L = np.linalg.cholesky(Q)
    B = 3 * n_series  # three independent axes per series
    x = np.zeros((B, 2))
    x[:, 1] = rng.normal(0.0, 10.0, B)
    xh = np.zeros((B, 2))
    P = np.tile(np.diag([r_m**2, 100.0]), (B, 1, 1))
    nees = np.zeros((n_steps, n_series))
    errs = np.zeros((n_steps, n_series, 6))
    covs = np.zeros((n_steps, n_series, 6))
    for k in range(n_steps):
        x = x @ F.T + rng.normal(size=(B, 2)) @ L.T
        xh = xh @ F.T
        P = F @ P @ F.T + Q
        z = x[:, 0] + rng.normal(0.0, r_m, B)
        S = P[:, 0, 0] + r_m**2
        K = P[:, :, 0] / S[:, None]
        xh = xh + K * (z - xh[:, 0])[:, None]
        P = P - K[:, :, None] * P[:, 0, :][:, None, :]
        e = x - xh
        v = np.einsum("bi,bij,bj->b", e, np.linalg.inv(P), e)
        nees[k] = v.reshape(n_series, 3).sum(axis=1)
        errs[k] = np.concatenate([e[:, 0].reshape(n_series, 3), e[:, 1].reshape(n_series, 3)], axis=1)
        covs[k] = np.concatenate([P[:, 0, 0].reshape(n_series, 3), P[:, 1, 1].reshape(n_series, 3)], axis=1)
    return nees[burn:], errs[burn:], covs[burn:]


def test_time_averaged_nees_of_a_matched_model_filter_needs_the_correlated_interval():
    # 200 runs of 5 tracks x 400 snapshots of an exactly matched Kalman filter: each run's mean 6-D NEES
    # must fall inside the effective-sample-size interval in ~95% of runs; the independent-samples interval
    # (N = all snapshots) holds far fewer, because one track's consecutive errors are correlated
    from scipy.stats import binom

    from droneshield.tracking.smoothing.consistency import nees_interval_correlated

    runs, tracks = 200, 5
    nees, _, _ = _matched_model_kf_nees(np.random.default_rng(11), runs * tracks, 420)
    inside_corr = inside_naive = 0
    for r in range(runs):
        series = [nees[:, r * tracks + k] for k in range(tracks)]
        m = float(np.mean(np.concatenate(series)))
        lo, hi, n_eff = nees_interval_correlated(series, 6)
        assert n_eff < 0.5 * nees.shape[0] * tracks
        inside_corr += lo <= m <= hi
        lo0, hi0 = nees_interval(nees.shape[0] * tracks, 6)
        inside_naive += lo0 <= m <= hi0
    assert inside_corr >= binom.ppf(0.001, runs, 0.95)
    assert inside_naive <= 0.6 * runs


def test_evaluate_reports_the_correlated_nees_interval_from_each_tracks_own_series():
    from droneshield.tracking.smoothing.consistency import nees_interval_correlated

    n_steps, n_tracks = 300, 2
    _, errs, covs = _matched_model_kf_nees(np.random.default_rng(5), n_tracks, n_steps + 20)
    t = np.arange(n_steps) * 0.1
    truth, tracks = [], []
    for j in range(n_tracks):
        x0 = np.array([0.0, 1000.0 * j, 50.0])
        truth += _truth_line(f"d{j}", t, x0, [0, 0, 0])
        for k, s in enumerate(t):
            e = errs[k, j]
            tracks.append(TrackState(t=float(s), track=j + 1, status="confirmed", position=tuple(x0 + e[:3]),
                                     velocity=tuple(e[3:]), covariance=tuple(map(tuple, np.diag(covs[k, j])))))
    sc = evaluate_tracks(truth, tracks, cutoff_m=C)
    s = sc.summary()
    series = [sc.nees6[sc.nees6_track == i] for i in np.unique(sc.nees6_track)]
    assert [len(x) for x in series] == [n_steps] * n_tracks
    lo, hi, n_eff = nees_interval_correlated(series, 6)
    assert s["nees_interval_95_correlated"] == pytest.approx([lo, hi])
    assert s["nees_effective_samples"] == pytest.approx(n_eff)
    assert s["nees_effective_samples"] < s["nees_samples"]
    lo0, hi0 = s["nees_interval_95"]
    assert lo < lo0 and hi > hi0  # wider than the independent-samples interval
    assert s["nees_pos_interval_95_correlated"][0] < s["nees_pos_interval_95"][0]


def test_id_switches_per_track_minute_uses_matched_time():
    t = np.arange(0.0, 120.0, 1.0)
    truth = _truth_line("a", t, [0, 0, 0], [1, 0, 0])
    tracks = [_track(1 if s < 60 else 2, s, [s, 0, 0], [1, 0, 0]) for s in t]
    sc = evaluate_tracks(truth, tracks, cutoff_m=C, max_age_s=0.5)
    assert sc.track_time_s == pytest.approx(120.0)
    assert sc.id_switches_per_10_track_min == pytest.approx(10.0 * 1 / 2.0)


# ----------------------------------------------------------------------------- Cramér–Rao bounds


def _bearing_sensor(sid, pos, sig_az, sig_el=None, kind="rf"):
    return Sensor(id=sid, type=kind, position=tuple(pos), sigma_az_deg=sig_az, sigma_el_deg=sig_el, max_range_m=5000.0)


def test_crlb_of_two_orthogonal_azel_bearings_equals_the_analytic_value():
    r1, r2, sa, se = 400.0, 900.0, 1.0, 2.0
    a = _bearing_sensor("s", [0, -r1, 0], sa, se)  # looks north at the target
    b = _bearing_sensor("w", [-r2, 0, 0], sa, se)  # looks east at the target
    P = single_scan_crlb([a, b], [[0, 0, 0]])[0]
    ra, re = math.radians(sa), math.radians(se)
    # east is fixed only by a's azimuth, north only by b's; height by both elevations
    assert P[0, 0] == pytest.approx((r1 * ra) ** 2, rel=1e-9)
    assert P[1, 1] == pytest.approx((r2 * ra) ** 2, rel=1e-9)
    assert P[2, 2] == pytest.approx(re**2 * r1**2 * r2**2 / (r1**2 + r2**2), rel=1e-9)
    assert abs(P[0, 1]) < 1e-9 * P[0, 0]


def test_azimuth_only_bearings_bound_the_horizontal_position_and_not_the_height():
    r1, r2, sa = 300.0, 700.0, 1.5
    sensors = [_bearing_sensor("s", [0, -r1, 20], sa), _bearing_sensor("w", [-r2, 0, 20], sa)]
    H = horizontal_crlb(sensors, [[0, 0, 20]])[0]
    assert np.diag(H) == pytest.approx([(r1 * math.radians(sa)) ** 2, (r2 * math.radians(sa)) ** 2], rel=1e-9)
    assert np.isinf(crlb_rmse_m(sensors, [[0, 0, 20]])[0])  # no sensor measures height


def test_one_bearing_alone_leaves_the_point_unobservable_and_out_of_range_sensors_add_nothing():
    s = _bearing_sensor("a", [0, 0, 0], 1.0, 1.0)
    assert np.isinf(crlb_rmse_m([s], [[0, 500, 50]])[0])
    far = Sensor(id="far", type="rf", position=(0, -10000.0, 0), sigma_az_deg=1.0, sigma_el_deg=1.0, max_range_m=2000)
    assert np.isinf(crlb_rmse_m([s, far], [[0, 500, 50]])[0])


def test_radar_crlb_is_range_sigma_along_and_r_sigma_across():
    radar = Sensor(id="r", type="radar", position=(0, 0, 0), sigma_az_deg=0.5, sigma_el_deg=1.0,
                   sigma_range_m=5.0, max_range_m=5000)
    r = 1000.0
    P = single_scan_crlb(Site(sensors=(radar,)), [[0, r, 0]])[0]
    assert np.diag(P) == pytest.approx([(r * math.radians(0.5)) ** 2, 25.0, (r * math.radians(1.0)) ** 2], rel=1e-9)


def test_azimuth_elevation_jacobian_matches_finite_differences():
    s = Sensor(id="r", type="radar", position=(10, -20, 5), sigma_az_deg=0.5, sigma_el_deg=1.0,
               sigma_range_m=5.0, max_range_m=5000)
    from droneshield.core.angles import az_el_range_from_enu

    p = np.array([[300.0, 420.0, 80.0], [-250.0, -30.0, 10.0]])
    J = position_jacobian(s, p)
    h = 1e-4
    for a in range(3):
        dp = np.zeros(3)
        dp[a] = h
        up = np.array(az_el_range_from_enu(p + dp - s.position_array)).T
        dn = np.array(az_el_range_from_enu(p - dp - s.position_array)).T
        num = (up - dn) / (2 * h)
        num[:, :2] = np.radians(num[:, :2])
        assert J[:, :, a] == pytest.approx(num, rel=1e-6, abs=1e-10)


def test_camera_pixel_crlb_scales_with_range_over_focal_length():
    K = Intrinsics(fx=1000.0, fy=1000.0, cx=640.0, cy=360.0, width=1280, height=720)
    cam = Sensor(id="c", type="camera", position=(0, 0, 0), orientation=Orientation(yaw=0.0, pitch=0.0),
                 intrinsics=K, sigma_px=2.0, max_range_m=3000)
    ortho = Sensor(id="c2", type="camera", position=(-600, 600, 0), orientation=Orientation(yaw=90.0, pitch=0.0),
                   intrinsics=K, sigma_px=2.0, max_range_m=3000)
    P = single_scan_crlb([cam, ortho], [[0, 600, 0]])[0]
    # on-axis pinhole: a pixel is r/f metres across the line of sight
    assert P[0, 0] == pytest.approx((600 * 2.0 / 1000.0) ** 2, rel=1e-4)
    assert P[1, 1] == pytest.approx((600 * 2.0 / 1000.0) ** 2, rel=1e-4)
    assert P[2, 2] == pytest.approx((600 * 2.0 / 1000.0) ** 2 / 2, rel=1e-4)


def test_posterior_crlb_of_position_reports_equals_the_line_fit_variance():
    # ADS-B-like linear position reports, no process noise: the bound at the last of n
    # equally spaced reports is the variance of a straight-line fit's end point,
    # sigma^2 (4n - 2) / (n (n + 1)).
    sig, n = 10.0, 20
    adsb = Sensor(id="a", type="adsb", position=(0, 0, 0), sigma_pos_m=sig, p_detect=1.0, max_range_m=1e6)
    t = np.arange(n, dtype=float)
    X = np.column_stack([100 + 20 * t, 50 + 0 * t, 300 + 0 * t, 20 + 0 * t, 0 * t, 0 * t])
    res = posterior_crlb([adsb], t, X, q_mps2=1e-12, exclude=(), prior_cov=np.diag([1e10] * 3 + [1e8] * 3))
    per_axis = sig**2 * (4 * n - 2) / (n * (n + 1))
    assert res.covariance[-1, 0, 0] == pytest.approx(per_axis, rel=1e-4)
    assert res.rmse_pos_m[-1] == pytest.approx(math.sqrt(3 * per_axis), rel=1e-4)
    assert np.all(np.diff(res.rmse_pos_m[2:]) < 0)  # every report tightens the bound


def test_posterior_crlb_with_process_noise_converges_to_the_riccati_steady_state():
    # linear position reports + CV process noise: the PCRLB recursion is the Kalman
    # information recursion, so it converges to the discrete algebraic Riccati solution
    from scipy.linalg import solve_discrete_are

    from droneshield.evaluation.crlb import cv_process_noise, cv_transition

    sig, q = 5.0, 1.0
    adsb = Sensor(id="a", type="adsb", position=(0, 0, 0), sigma_pos_m=sig, p_detect=1.0, max_range_m=1e6)
    t = np.arange(200, dtype=float)
    X = np.tile([500.0, 200.0, 100.0, 0.0, 0.0, 0.0], (t.size, 1))
    res = posterior_crlb([adsb], t, X, q_mps2=q, exclude=())
    F, Q, H, R = cv_transition(1.0), cv_process_noise(1.0, q), np.hstack([np.eye(3), np.zeros((3, 3))]), sig**2 * np.eye(3)
    Pp = solve_discrete_are(F.T, H.T, Q, R)
    P = Pp - Pp @ H.T @ np.linalg.solve(H @ Pp @ H.T + R, H @ Pp)
    assert res.covariance[-1] == pytest.approx(P, rel=1e-6, abs=1e-9)
    assert res.rmse_pos_m[-1] < math.sqrt(3) * sig  # integration beats a single report


# ----------------------------------------------------------------------------- the CLI


def _write_case(tmp_path, bad_line=False):
    from droneshield.core import formats

    t = np.arange(0.0, 5.0, 1.0)
    truth = _truth_line("a", t, [0, 0, 50], [10, 0, 0])
    tracks = [_track(7, s, [10 * s, 4, 50], [10, 0, 0]) for s in t]
    formats.write_truth(tmp_path / "truth.jsonl", truth)
    formats.write_tracks(tmp_path / "tracks.jsonl", tracks)
    if bad_line:
        with open(tmp_path / "tracks.jsonl", "a", encoding="utf-8") as f:
            f.write('{"t": "soon", "track": 7}\n')
    site = Site(sensors=(_bearing_sensor("s", [0, -400, 0], 1.0, 1.0), _bearing_sensor("w", [-900, 0, 0], 1.0, 1.0)))
    formats.write_site(tmp_path / "site.json", site)
    return site, truth


def test_evaluate_cli_prints_one_json_object_with_the_required_keys(tmp_path, capsys):
    import json

    from droneshield.cli import main

    site, truth = _write_case(tmp_path)
    rc = main(["evaluate", "--truth", str(tmp_path / "truth.jsonl"), "--tracks", str(tmp_path / "tracks.jsonl"),
               "--site", str(tmp_path / "site.json"), "--cutoff-m", "30"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("gospa_mean", "gospa_loc", "gospa_missed", "gospa_false", "ospa_mean", "mota", "motp_m",
                "id_switches", "rmse_m", "nees_mean", "nees_interval_95", "n_truth", "n_tracks", "duration_s",
                "crlb_rmse_m"):
        assert key in out, key
    assert out["rmse_m"] == pytest.approx(4.0)
    assert out["gospa_mean"] == pytest.approx(4.0)
    assert out["cutoff_m"] == 30.0
    assert (out["n_truth"], out["n_tracks"], out["duration_s"]) == (1, 1, 4.0)
    pts = np.array([s.position for s in truth])
    assert out["crlb_rmse_m"] == pytest.approx(float(np.sqrt(np.mean(crlb_rmse_m(site, pts) ** 2))))


def test_evaluate_cli_reports_a_bad_line_and_scores_the_rest(tmp_path, capsys):
    import json

    from droneshield.cli import main

    _write_case(tmp_path, bad_line=True)
    rc = main(["evaluate", "--truth", str(tmp_path / "truth.jsonl"), "--tracks", str(tmp_path / "tracks.jsonl")])
    cap = capsys.readouterr()
    assert rc == 1
    assert "tracks.jsonl:6:" in cap.err
    assert json.loads(cap.out)["rmse_m"] == pytest.approx(4.0)


def test_no_tracks_at_all_scores_every_truth_as_missed_and_stays_json():
    import json

    t = np.arange(0.0, 3.0, 1.0)
    truth = _truth_line("a", t, [0, 0, 0], [1, 0, 0]) + _truth_line("b", t, [100, 0, 0], [1, 0, 0])
    s = evaluate_tracks(truth, [], cutoff_m=C).summary()
    assert s["gospa_missed"] == pytest.approx(2 * C * C / 2)
    assert s["gospa_mean"] == pytest.approx(C)
    assert s["mota"] == pytest.approx(0.0)
    assert s["rmse_m"] is None and s["nees_interval_95"] == [None, None]
    json.dumps(s, allow_nan=False)


def test_acoustic_array_bounds_a_static_point_like_an_azel_sensor():
    # a hovering drone: the sound left the same point, so the delay model's Jacobian equals az/el's
    ac = Sensor(id="a", type="acoustic", position=(0, 0, 2), sigma_az_deg=2.0, sigma_el_deg=3.0, max_range_m=2000)
    rf = Sensor(id="r", type="rf", position=(0, 0, 2), sigma_az_deg=2.0, sigma_el_deg=3.0, max_range_m=2000)
    p = [[300.0, 400.0, 80.0]]
    assert position_jacobian(ac, p) == pytest.approx(position_jacobian(rf, p), rel=1e-9, abs=1e-15)


def test_evaluate_cli_step_subsamples_the_evaluation_times(tmp_path, capsys):
    import json

    from droneshield.cli import main

    _write_case(tmp_path)
    rc = main(["evaluate", "--truth", str(tmp_path / "truth.jsonl"), "--tracks", str(tmp_path / "tracks.jsonl"),
               "--step-s", "2"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert out["n_steps"] == 3  # t = 0, 2, 4
    assert out["rmse_m"] == pytest.approx(4.0)


def test_gospa_agrees_with_stone_soups_gospa_metric_on_random_sets():
    pytest.importorskip("stonesoup")
    import datetime

    from stonesoup.measures import Euclidean
    from stonesoup.metricgenerator.ospametric import GOSPAMetric
    from stonesoup.types.state import State

    rng = np.random.default_rng(11)
    now = datetime.datetime(2026, 1, 1)
    metric = GOSPAMetric(p=2, c=C, measure=Euclidean(mapping=(0, 1, 2)))
    for _ in range(5):
        X = rng.uniform(-60, 60, (int(rng.integers(1, 6)), 3))  # Stone Soup needs one state for the time
        Y = rng.uniform(-60, 60, (int(rng.integers(0, 6)), 3))
        single, _ = metric.compute_gospa_metric([State(y.reshape(3, 1), timestamp=now) for y in Y],
                                             [State(x.reshape(3, 1), timestamp=now) for x in X])
        ref = single.value
        g = gospa(X, Y, cutoff_m=C)
        assert g.distance_m == pytest.approx(ref["distance"], rel=1e-9, abs=1e-9)
        assert g.localisation_m2 == pytest.approx(ref["localisation"], rel=1e-9, abs=1e-9)
        assert g.missed_m2 == pytest.approx(ref["missed"], rel=1e-9, abs=1e-9)
        assert g.false_m2 == pytest.approx(ref["false"], rel=1e-9, abs=1e-9)
