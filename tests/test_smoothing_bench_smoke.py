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
