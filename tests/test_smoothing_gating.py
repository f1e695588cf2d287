"""Smoothing-time gating: a detection its own smoothed track rejects (leave-one-out, tracker's gate) is dropped."""
from dataclasses import replace

import numpy as np
from _smoothing_helpers import passive_site, recording
from droneshield.core.angles import az_el_range_from_enu
from droneshield.tracking.motion import ConstantVelocity
from droneshield.tracking.smoothing import smooth_tracks
from scipy.stats import binom

CV = ConstantVelocity(1.0)
FIXED = {"motion": CV, "q_segment_s": None, "reassociate": False}  # one fixed, matched model


def _az_error_deg(site, d, x):
    s = site.sensors_by_id()[d.sensor]
    p = np.asarray(x[:3], float)
    if s.type == "acoustic":
        p = p - np.asarray(x[3:], float) * float(np.linalg.norm(p - s.position_array)) / s.speed_of_sound_mps
    az, _el, _r = az_el_range_from_enu(p - s.position_array)
    return abs((d.az_deg - float(az) + 180.0) % 360.0 - 180.0)


def test_far_off_bearings_are_gated_out_and_the_track_is_the_smoothing_without_them():
    site = passive_site()
    dets, X, rows = recording(site, duration_s=30.0, seed=3, q_mps2=1.0, outlier_fraction=0.1)
    rep = smooth_tracks(site, dets, rows, **FIXED)
    assert rep.gating is not None
    rejected = set(rep.gating["rejected"].get(1, []))
    # the gate (chi2 0.999, 1-2 components) is about 3.3-3.7 sigma of the predictive spread, which is at most a
    # few degrees here (sigma 1-2 deg): every bearing 20 deg or more off the truth must be out
    far = {d.id for d, x in zip(dets, X) if _az_error_deg(site, d, x) > 20.0}
    assert len(far) >= 5 and far <= rejected
    # the rows no longer list them, and say which they lost
    listed = {d for r in rep.tracks for d in r.detections}
    assert not (listed & rejected)
    assert {d for r in rep.tracks for d in r.extra.get("gated_out", [])} == rejected
    # removal is exact: the same as smoothing rows that never had them
    stripped = [replace(r, detections=tuple(d for d in r.detections if d not in rejected)) for r in rows]
    ref = smooth_tracks(site, dets, stripped, gate_probability=None, **FIXED)
    got = np.array([r.position for r in rep.tracks])
    want = np.array([r.position for r in ref.tracks])
    assert np.max(np.abs(got - want)) < 0.01  # m: the solver's convergence tolerance, far below the 5-30 m errors


def test_clean_detections_are_rejected_at_about_the_gates_false_alarm_rate():
    site = passive_site()
    n = k = 0
    for seed in range(4):
        dets, _X, rows = recording(site, duration_s=30.0, seed=seed, q_mps2=1.0)
        rep = smooth_tracks(site, dets, rows, **FIXED)
        n += len(dets)
        k += rep.gating["rejected_detections"]
    # matched model: the leave-one-out innovation is chi-square, so rejections are Binomial(n, 0.001)
    assert k <= binom.ppf(0.999, n, 0.001)


def test_gating_off_keeps_every_detection():
    site = passive_site()
    dets, _X, rows = recording(site, duration_s=20.0, seed=1, q_mps2=1.0, outlier_fraction=0.1)
    rep = smooth_tracks(site, dets, rows, gate_probability=None, **FIXED)
    assert rep.gating is None
    assert [r.detections for r in rep.tracks] == [r.detections for r in rows]


def test_smooth_command_reports_the_gated_detections_and_no_gate_keeps_them(tmp_path, capsys):
    import json

    from droneshield.cli import main
    from droneshield.core import formats

    site = passive_site()
    dets, _X, rows = recording(site, duration_s=20.0, seed=3, q_mps2=1.0, outlier_fraction=0.1)
    formats.write_site(tmp_path / "site.json", site)
    formats.write_detections(tmp_path / "det.jsonl", dets)
    formats.write_tracks(tmp_path / "tracks.jsonl", rows)
    base = ["smooth", "--site", str(tmp_path / "site.json"), "--detections", str(tmp_path / "det.jsonl"),
            "--tracks", str(tmp_path / "tracks.jsonl"), "--q-segment-s", "0"]
    assert main(base + ["--out", str(tmp_path / "sm.jsonl")]) == 0
    summary = json.loads(capsys.readouterr().err.strip().splitlines()[-1].split(": ", 1)[1])
    n = summary["gating"]["rejected_detections"]
    assert n >= 1 and "rejected" not in summary["gating"]
    out = formats.read_tracks(tmp_path / "sm.jsonl").records
    assert sum(len(r.extra.get("gated_out", [])) for r in out) == n
    assert main(base + ["--out", str(tmp_path / "keep.jsonl"), "--no-gate"]) == 0
    summary = json.loads(capsys.readouterr().err.strip().splitlines()[-1].split(": ", 1)[1])
    assert "gating" not in summary
    assert [r.detections for r in formats.read_tracks(tmp_path / "keep.jsonl").records] == \
        [r.detections for r in rows]
