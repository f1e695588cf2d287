"""`droneshield assess` and `droneshield fusion learn` end to end, including bad input."""
import json
from pathlib import Path

import numpy as np
import pytest
from droneshield.core import formats
from droneshield.core.types import Asset, Detection, Sensor, Site, TrackState

from droneshield.cli import main

COV = tuple(tuple(float(i == j) for j in range(6)) for i in range(6))


@pytest.fixture()
def scene(tmp_path):
    """A drone flying in on the asset, seen by RF and acoustic, written through core.formats."""
    site = Site(
        sensors=(
            Sensor("rf1", "rf", (0.0, 0.0, 0.0), sigma_az_deg=2.0, p_detect=0.9, max_range_m=3000.0, scan_period_s=1.0),
            Sensor("ac1", "acoustic", (0.0, 0.0, 0.0), sigma_az_deg=3.0, sigma_el_deg=3.0, p_detect=0.9,
                   max_range_m=600.0, scan_period_s=1.0),
        ),
        assets=(Asset("hq", (0.0, 0.0, 0.0), 100.0),),
    )
    dets, snaps = [], []
    for k in range(60):
        t = float(k)
        p = (0.0, 1000.0 - 15.0 * t, 60.0)
        ids = [f"r{k}"]
        dets.append(Detection(t, "rf1", f"r{k}", confidence=0.9, az_deg=0.0))
        if np.linalg.norm(p) < 280:
            dets.append(Detection(t, "ac1", f"a{k}", confidence=0.8, az_deg=0.0, el_deg=10.0))
            ids.append(f"a{k}")
        snaps.append(TrackState(t, 1, "confirmed", p, (0.0, -15.0, 0.0), COV, tuple(ids), ("rf1",)))
    paths = {k: str(tmp_path / f"{k}") for k in ("site.json", "detections.jsonl", "tracks.jsonl")}
    formats.write_site(paths["site.json"], site)
    formats.write_detections(paths["detections.jsonl"], dets)
    formats.write_tracks(paths["tracks.jsonl"], snaps)
    return tmp_path, paths


def _assess(paths, out, *extra):
    return main(["assess", "--site", paths["site.json"], "--tracks", paths["tracks.jsonl"],
                 "--detections", paths["detections.jsonl"], "--out", out, *extra])


def test_assess_writes_valid_rows_and_the_drone_escalates_to_critical(scene, capsys):
    tmp, paths = scene
    out = str(tmp / "assessments.jsonl")
    assert _assess(paths, out, "--timeline") == 0
    res = formats.read_assessments(out)
    assert res.issues == [] and len(res.records) == 60
    assert res.records[0].evidence["visual"] is None  # no camera on this site: missing, not zero
    assert res.records[-1].alert == "CRITICAL"
    assert all(r.intent is None and r.forecast is None and r.swarm is None for r in res.records)
    err = capsys.readouterr().err
    assert "alert timeline" in err and "CRITICAL" in err and "Emergency protocol" in err


def _incidents(path, rows):
    with open(path, "w") as f:
        f.writelines((r if isinstance(r, str) else json.dumps(r)) + "\n" for r in rows)


def test_fusion_learn_writes_versioned_weights_that_assess_loads(scene, tmp_path):
    _, paths = scene
    rng = np.random.default_rng(0)
    rows = []
    for i in range(40):
        e = rng.random(4)
        rows.append({"track": i, "evidence": dict(zip(("rf", "acoustic", "visual", "context"), e.tolist())),
                     "outcome": int(rng.random() < e @ [0.35, 0.25, 0.30, 0.10])})
    inc = str(tmp_path / "incidents.jsonl")
    _incidents(inc, rows)
    w = str(tmp_path / "weights.json")
    assert main(["fusion", "learn", "--incidents", inc, "--out", w]) == 0
    doc = json.loads(Path(w).read_text())
    assert doc["format"] == "droneshield-fusion-weights" and doc["version"] == 1 and doc["n_incidents"] == 40
    assert sum(doc["weights"].values()) == pytest.approx(1.0)
    assert _assess(paths, str(tmp_path / "a.jsonl"), "--weights", w) == 0


def test_bad_incidents_are_reported_and_the_clean_rest_is_learned(tmp_path, capsys):
    good = {"track": 1, "evidence": {"rf": 0.9, "acoustic": 0.5, "visual": None, "context": 0.2}, "outcome": 1}
    inc = str(tmp_path / "incidents.jsonl")
    _incidents(inc, [good, {**good, "outcome": 0}, {**good, "track": 2, "evidence": {**good["evidence"], "rf": 7}},
                     {**good, "track": 3}, {**good, "track": 3}])
    w = str(tmp_path / "w.json")
    assert main(["fusion", "learn", "--incidents", inc, "--out", w]) == 1
    err = capsys.readouterr().err
    assert "incidents.jsonl:1: outcome: contradictory" in err and "incidents.jsonl:2: outcome: contradictory" in err
    assert "incidents.jsonl:3: evidence.rf" in err and "incidents.jsonl:5: <line>: duplicate of line 4" in err
    assert json.loads(Path(w).read_text())["n_incidents"] == 1


def test_weights_file_of_another_version_is_an_error_not_a_fallback(scene, tmp_path, capsys):
    _, paths = scene
    w = tmp_path / "old.json"
    w.write_text(json.dumps({"format": "droneshield-fusion-weights", "version": 0,
                             "weights": {"rf": 0.25, "acoustic": 0.25, "visual": 0.25, "context": 0.25}}))
    out = tmp_path / "a.jsonl"
    assert _assess(paths, str(out), "--weights", str(w)) == 1
    assert "version" in capsys.readouterr().err and not out.exists()


def test_prior_strength_below_the_concavity_bound_is_refused(tmp_path, capsys):
    inc = str(tmp_path / "i.jsonl")
    _incidents(inc, [{"evidence": {"rf": 0.5, "acoustic": 0.5, "visual": 0.5, "context": 0.5}, "outcome": 1}])
    assert main(["fusion", "learn", "--incidents", inc, "--out", str(tmp_path / "w.json"), "--prior-strength", "4"]) == 1
    assert ">= 1" in capsys.readouterr().err


def test_evaluate_assessments_prints_auc_tpr_at_far_and_the_ablation_table(tmp_path, capsys):
    from droneshield.core.types import Assessment, TruthState

    dets, snaps, rows, truth = [], [], [], []
    for k in range(8):  # tracks 0-3 drones (high R), 4-7 birds (low R)
        drone = k < 4
        tid = f"{'D' if drone else 'B'}{k}"
        truth.append(TruthState(0.0, tid, (0.0, 100.0 * k, 50.0), (0.0, 0.0, 0.0), kind="drone" if drone else "bird",
                                intent="ATTACK_VECTOR" if drone else None))
        dets.append(Detection(0.0, "rf1", f"d{k}", confidence=0.9, az_deg=0.0, extra={"truth_id": tid}))
        snaps.append(TrackState(0.0, k, "confirmed", (0.0, 100.0 * k, 50.0), (0.0, 0.0, 0.0), COV, (f"d{k}",), ("rf1",)))
        r = (0.7 + 0.05 * k) if drone else (0.1 + 0.05 * k)
        rows.append(Assessment(0.0, k, r, "HIGH" if drone else "BASELINE",
                               {"rf": r, "acoustic": None, "visual": None, "context": 0.1}))
    p = {n: str(tmp_path / n) for n in ("truth.jsonl", "detections.jsonl", "tracks.jsonl", "assessments.jsonl")}
    formats.write_truth(p["truth.jsonl"], truth)
    formats.write_detections(p["detections.jsonl"], dets)
    formats.write_tracks(p["tracks.jsonl"], snaps)
    formats.write_assessments(p["assessments.jsonl"], rows)
    roc = str(tmp_path / "roc.png")
    assert main(["evaluate", "--truth", p["truth.jsonl"], "--tracks", p["tracks.jsonl"], "--detections",
                 p["detections.jsonl"], "--assessments", p["assessments.jsonl"], "--roc-plot", roc, "--no-cv"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["auc"] == 1.0 and out["n_assessed_tracks"] == 8  # drones' R all above the birds'
    assert set(out["tpr_at_far"]) == {"0.01", "0.05", "0.10"}
    assert [r["configuration"] for r in out["ablation"]][-1] == "Full fusion"
    assert Path(roc).stat().st_size > 1000


def test_swarm_verdict_file_raises_swarm_critical(scene):
    tmp, paths = scene
    verdicts = tmp / "swarm.json"
    verdicts.write_text(json.dumps({"1": {"collective_intent": "coordinated_attack"}}))
    out = str(tmp / "a.jsonl")
    assert _assess(paths, out, "--swarm", str(verdicts)) == 0
    assert formats.read_assessments(out).records[-1].alert == "SWARM_CRITICAL"


def test_bad_track_lines_are_reported_by_file_and_line_and_the_rest_is_assessed(scene, capsys):
    tmp, paths = scene
    with open(paths["tracks.jsonl"], "a", encoding="utf-8") as f:
        f.write('{"t": NaN, "track": 9, "status": "confirmed"}\n{not json\n')
    out = str(tmp / "a.jsonl")
    assert _assess(paths, out) == 1
    err = capsys.readouterr().err
    assert "tracks.jsonl:61:" in err and "tracks.jsonl:62:" in err
    assert len(formats.read_assessments(out).records) == 60


def test_rf_silence_reads_through_the_stated_share_or_as_missing(scene, tmp_path, capsys):
    _, paths = scene
    # The same track with its RF reports removed: RF covered it (3 km) and heard nothing.
    dets = [d for d in formats.read_detections(paths["detections.jsonl"]).records if d.sensor != "rf1"]
    quiet = str(tmp_path / "quiet.jsonl")
    formats.write_detections(quiet, dets)
    args = ["assess", "--site", paths["site.json"], "--tracks", paths["tracks.jsonl"], "--detections", quiet]
    out = str(tmp_path / "a.jsonl")
    assert main(args + ["--out", out]) == 0
    last = formats.read_assessments(out).records[-1]
    p0 = 0.2 + 0.8 * np.exp(-9.0)  # 10 s window, 1 s scans, P_D 0.9: 9 reports expected
    assert last.evidence["rf"] == pytest.approx(p0 / (1 + p0))
    assert main(args + ["--out", out, "--rf-silent-share", "missing"]) == 0
    assert formats.read_assessments(out).records[-1].evidence["rf"] is None
    capsys.readouterr()
    assert main(args + ["--out", out, "--rf-silent-share", "2"]) == 2
    assert "--rf-silent-share" in capsys.readouterr().err
