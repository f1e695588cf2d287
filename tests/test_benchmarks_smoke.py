"""Each benchmark's ``--quick`` run finishes in seconds and prints one JSON object with its keys.

The benchmarks are scripts (``benchmarks/*.py``); they run here in-process
(``main(["--quick"])``) so that the imports are paid once. Selected by
``make bench-smoke`` (``-k bench_smoke``).
"""
import importlib
import json
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def _run(name, capsys, *extra):
    sys.path.insert(0, str(BENCH))
    try:
        mod = importlib.import_module(name)
        rc = mod.main(["--quick", *extra])
    finally:
        sys.path.remove(str(BENCH))
    out = capsys.readouterr().out.strip().splitlines()
    assert rc == 0
    assert len(out) == 1, "a benchmark prints exactly one JSON line"
    return json.loads(out[0])


METRICS = ("gospa_mean", "rmse_m", "nees_mean", "mota", "id_switches")


def test_bench_smoke_stonesoup_radar_compares_both_trackers(capsys):
    pytest.importorskip("stonesoup")
    res = _run("stonesoup_radar", capsys)
    row = res["results"][0]
    for side in ("ours", "stonesoup"):
        for key in METRICS:
            assert key in row[side]
        assert row[side]["time_per_scan"]["n_scans"] > 0
    assert set(row["ratios_ours_over_stonesoup"]) >= {"gospa_mean", "rmse_m", "time_per_scan_mean"}


def test_bench_smoke_scaling_reports_a_row_per_size(capsys):
    pytest.importorskip("stonesoup")
    res = _run("scaling", capsys)
    sizes = [r["n_targets"] for r in res["rows"]]
    assert sizes == sorted(sizes) and len(sizes) >= 2
    assert res["rows"][0]["ours"]["median_ms"] > 0
    assert "stonesoup" in res["rows"][0]


def test_bench_smoke_saturation_reports_median_and_p99(capsys):
    res = _run("saturation", capsys)
    for key in ("per_sensor_scan", "per_window", "radar_scans_only"):
        t = res["rows"][0][key]
        assert 0 < t["median_ms"] <= t["p99_ms"] <= t["max_ms"]


def test_bench_smoke_crossing_reports_id_switch_rate(capsys):
    res = _run("crossing", capsys)
    assert res["track_minutes"] > 0
    assert res["id_switches_per_10_track_min"] == pytest.approx(10 * res["id_switches"] / res["track_minutes"])


def test_bench_smoke_passive_crlb_reports_the_bound_and_latency(capsys):
    res = _run("passive_crlb", capsys)
    run = res["runs"][0]
    for key in ("rmse_m", "crlb_rmse_m", "pcrlb_rmse_m", "nees_mean", "nees_interval_95", "confirm_latency_s",
                "false_tracks_per_step", "false_tracks_per_step_latency_gate", "nees_interval_95_correlated",
                "nees_effective_samples", "far_snapshots"):
        assert key in run
    # time-correlated snapshots: fewer effective samples than snapshots, a wider interval
    assert run["nees_effective_samples"] > 0
    lo, hi = run["nees_interval_95"]
    clo, chi_ = run["nees_interval_95_correlated"]
    assert clo <= lo and chi_ >= hi
    # a wider match gate can only match more tracks: fewer (or as many) false ones
    assert run["false_tracks_per_step_latency_gate"] <= run["false_tracks_per_step"] + 1e-12
    # a drone is localisable (its horizontal posterior bound within the confirmation sigma) no earlier than it
    # enters coverage, so the latency counted from there is at most the one counted from the entry
    assert run["localisable_sigma_m"] > 0
    assert set(run["confirm_latency_after_localisable_s"]) <= set(run["localisable_s"])
    for oid, after in run["confirm_latency_after_localisable_s"].items():
        if after is not None:
            assert after <= run["confirm_latency_s"][oid] + 1e-9
    assert set(res["acceptance"]) == {"every_drone_confirmed_within_10s", "every_drone_matched_within_10s_at_cutoff",
                                      "false_tracks_per_scan_le_0.1", "false_tracks_per_scan_le_0.1_at_cutoff",
                                      "rmse_below_single_scan_crlb", "nees_inside_95_interval",
                                      "nees_inside_95_interval_independent_samples"}


def test_bench_smoke_memory_stream_reports_start_and_end_rss(capsys):
    res = _run("memory_stream", capsys)
    assert res["rss_start_mib"] > 0 and res["rss_end_mib"] > 0
    assert len(res["samples"]) >= 2
    assert res["n_detections"] > 0


def test_bench_smoke_real_adsb_runs_or_says_why_not(capsys):
    pytest.importorskip("pandas")
    res = _run("real_adsb", capsys)
    if "skipped" in res:
        pytest.skip(res["skipped"])
    assert res["n_aircraft"] > 0
    for key in METRICS:
        assert key in res["ours"]
