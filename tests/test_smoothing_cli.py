"""`droneshield smooth`, `droneshield calibrate` and `droneshield track --smooth` on small files."""
import json
from collections import Counter
from dataclasses import replace

import numpy as np
from _smoothing_helpers import errors, passive_site, recording
from droneshield.core import formats

from droneshield.cli import main


def _files(tmp_path, bias=None, seed=0):
    site = passive_site(rf_el=True)
    dets, X, rows = recording(site, duration_s=20.0, seed=seed, bias_deg=bias)
    formats.write_site(tmp_path / "site.json", site)
    formats.write_detections(tmp_path / "det.jsonl", dets)
    formats.write_tracks(tmp_path / "tracks.jsonl", rows)
    return site, dets, X, rows


def test_smooth_writes_smoothed_rows_in_the_tracks_format(tmp_path, capsys):
    _site, _dets, X, rows = _files(tmp_path)
    rc = main(["smooth", "--site", str(tmp_path / "site.json"), "--detections", str(tmp_path / "det.jsonl"),
               "--tracks", str(tmp_path / "tracks.jsonl"), "--out", str(tmp_path / "sm.jsonl"), "--q-mps2", "1"])
    assert rc == 0
    out = formats.read_tracks(tmp_path / "sm.jsonl")
    assert not out.issues and len(out.records) == len(rows)
    assert all(r.extra.get("smoothed") for r in out.records)
    # the default is the per-segment process noise (4 s segments)
    assert all(len(r.extra["q_segment_scales"]) == 2 for r in out.records)
    ef, _ = errors(rows, X)
    es, _ = errors(out.records, X)
    assert np.mean(np.sum(es**2, 1)) < np.mean(np.sum(ef**2, 1))
    summary = json.loads(capsys.readouterr().err.strip().splitlines()[-1].split(": ", 1)[1])
    assert summary["smoothed"] == 1 and summary["bad_lines"] == 0 and summary["q_segment_s"] == 4.0


def test_smooth_with_q_segment_s_zero_uses_one_fixed_model(tmp_path, capsys):
    _site, _dets, X, rows = _files(tmp_path)
    base = ["smooth", "--site", str(tmp_path / "site.json"), "--detections", str(tmp_path / "det.jsonl"),
            "--tracks", str(tmp_path / "tracks.jsonl"), "--q-mps2", "1"]
    assert main(base + ["--out", str(tmp_path / "fixed.jsonl"), "--q-segment-s", "0"]) == 0
    summary = json.loads(capsys.readouterr().err.strip().splitlines()[-1].split(": ", 1)[1])
    assert summary["q_segment_s"] is None
    out = formats.read_tracks(tmp_path / "fixed.jsonl").records
    assert all(r.extra.get("smoothed") and "q_segment_scales" not in r.extra for r in out)
    ef, _ = errors(rows, X)
    es, _ = errors(out, X)
    assert np.mean(np.sum(es**2, 1)) < np.mean(np.sum(ef**2, 1))
    # --adapt-q alone selects the fixed model with one evidence-chosen scale per track
    assert main(base + ["--out", str(tmp_path / "adapt.jsonl"), "--adapt-q", "--quiet"]) == 0
    out = formats.read_tracks(tmp_path / "adapt.jsonl").records
    assert all("q_scale" in r.extra and "q_segment_scales" not in r.extra for r in out)
    assert main(base + ["--out", "-", "--q-segment-s", "-1"]) == 1
    assert "--q-segment-s must be >= 0" in capsys.readouterr().err


def test_smooth_reports_bad_lines_and_missing_ids_but_writes_everything(tmp_path, capsys):
    _site, _dets, _X, rows = _files(tmp_path)
    with open(tmp_path / "det.jsonl", "a") as f:
        f.write('{"t": "soon", "sensor": "rf1", "az_deg": 10}\n')
    rows = rows + [replace(rows[-1], t=rows[-1].t + 0.1, detections=("ghost-id",))]
    formats.write_tracks(tmp_path / "tracks.jsonl", rows)
    rc = main(["smooth", "--site", str(tmp_path / "site.json"), "--detections", str(tmp_path / "det.jsonl"),
               "--tracks", str(tmp_path / "tracks.jsonl"), "--out", str(tmp_path / "sm.jsonl")])
    err = capsys.readouterr().err
    assert rc == 1
    assert "det.jsonl:" in err and "'ghost-id'" in err
    assert len(formats.read_tracks(tmp_path / "sm.jsonl").records) == len(rows)


def test_smooth_counts_a_line_with_several_problems_once(tmp_path, capsys):
    _files(tmp_path)
    with open(tmp_path / "det.jsonl", "a") as f:
        f.write('{"t": "soon", "sensor": "rf1"}\n')  # a time that is not a number and no measurement
    rc = main(["smooth", "--site", str(tmp_path / "site.json"), "--detections", str(tmp_path / "det.jsonl"),
               "--tracks", str(tmp_path / "tracks.jsonl"), "--out", str(tmp_path / "sm.jsonl")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1
    assert sum(ln.startswith(str(tmp_path / "det.jsonl") + ":") for ln in err) >= 2
    assert json.loads(err[-1].split(": ", 1)[1])["bad_lines"] == 1


def test_calibrate_prints_one_json_object_and_writes_a_corrected_site(tmp_path, capsys):
    _files(tmp_path, bias={"rf2": 2.0}, seed=4)
    rc = main(["calibrate", "--site", str(tmp_path / "site.json"), "--detections", str(tmp_path / "det.jsonl"),
               "--tracks", str(tmp_path / "tracks.jsonl"), "--out", str(tmp_path / "fixed.json"), "--q-mps2", "1"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"rf1", "rf2", "rf3", "ac1"}
    assert abs(out["rf2"]["az_bias_deg"] - 2.0) < 4.0 * out["rf2"]["sigma_deg"]
    fixed = formats.read_site(tmp_path / "fixed.json")
    assert fixed.sensor("rf2").extra["az_bias_deg"] == out["rf2"]["az_bias_deg"]


def test_track_smooth_option_writes_smoothed_tracks(tmp_path):
    from droneshield.sim.scenario import load_scenario, simulate

    sim = simulate(load_scenario("passive-only").with_duration(15.0))
    formats.write_site(tmp_path / "site.json", sim.site)
    formats.write_detections(tmp_path / "det.jsonl", sim.detections)
    rc = main(["track", "--site", str(tmp_path / "site.json"), "--detections", str(tmp_path / "det.jsonl"),
               "--out", str(tmp_path / "t.jsonl"), "--smooth", "--quiet"])
    rows = formats.read_tracks(tmp_path / "t.jsonl").records
    assert rc == 0 and rows
    live = [r for r in rows if r.status != "deleted"]
    assert live and all(r.extra.get("smoothed") for r in live)
    # The same default as `droneshield smooth`: per-segment process-noise scales, for every track
    # with a step to adapt (3 or more states); a shorter one gets the plain smoother's rows.
    n_rows = Counter(r.track for r in live)
    assert any(n >= 3 for n in n_rows.values())
    assert all(("q_segment_scales" in r.extra) == (n_rows[r.track] >= 3) for r in live)


def test_bad_options_are_usage_errors(tmp_path, capsys):
    _files(tmp_path)
    rc = main(["smooth", "--site", str(tmp_path / "site.json"), "--detections", str(tmp_path / "det.jsonl"),
               "--tracks", str(tmp_path / "tracks.jsonl"), "--out", "-", "--q-mps2", "-1"])
    assert rc == 1 and "--q-mps2 must be > 0" in capsys.readouterr().err


def test_smooth_with_segment_process_noise_writes_each_rows_scales(tmp_path):
    _site, _dets, X, rows = _files(tmp_path, seed=3)
    rc = main(["smooth", "--site", str(tmp_path / "site.json"), "--detections", str(tmp_path / "det.jsonl"),
               "--tracks", str(tmp_path / "tracks.jsonl"), "--out", str(tmp_path / "sm.jsonl"), "--q-mps2", "1",
               "--q-segment-s", "5", "--quiet"])
    assert rc == 0
    out = formats.read_tracks(tmp_path / "sm.jsonl")
    assert not out.issues and len(out.records) == len(rows)
    sc = np.array([r.extra["q_segment_scales"] for r in out.records])
    assert sc.shape == (len(rows), 2) and np.all(sc > 0)
    ef, _ = errors(rows, X)
    es, _ = errors(out.records, X)
    assert np.mean(np.sum(es**2, 1)) < np.mean(np.sum(ef**2, 1))
