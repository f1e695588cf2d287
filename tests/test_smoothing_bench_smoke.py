"""Smoke run of the smoothing benchmark's quick sections (``make bench-smoke`` selects it by name)."""
import json
import subprocess
import sys
from pathlib import Path


def test_bench_smoke_smoothing_quick_emitter_and_speed():
    root = Path(__file__).resolve().parents[1]
    res = subprocess.run([sys.executable, str(root / "benchmarks" / "smoothing.py"), "--quick", "--only", "emitter",
                          "speed"], capture_output=True, text=True, timeout=300, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    out = [json.loads(line) for line in res.stdout.splitlines() if line.startswith("{")]
    emitter, speed = out
    assert emitter["section"] == "emitter" and 0.0 < emitter["median_sigma_1_m"] < 50.0
    assert speed["batch_stop"] == "converged" and speed["batch_states"] == 1800


def test_bench_smoothed_figures_leave_out_a_track_the_smoother_passed_through():
    """A one-detection track keeps its filter rows; the benchmark's headline figures are over smoothed tracks."""
    import importlib.util
    from dataclasses import replace

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from _smoothing_helpers import passive_site, recording

    from droneshield.tracking.motion import ConstantVelocity
    from droneshield.tracking.smoothing import smooth_tracks

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("bench_smoothing", root / "benchmarks" / "smoothing.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    site = passive_site()
    dets, _X, rows = recording(site, duration_s=5.0, seed=1)
    single = [replace(rows[0], track=9)]
    rep = smooth_tracks(site, dets, rows + single, motion=ConstantVelocity(1.0))
    match = {1: "m1", 9: "m9"}
    assert bench._smoothed_only(rep, match) == {1: "m1"}
