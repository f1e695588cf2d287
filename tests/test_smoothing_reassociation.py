"""Smoothing-time re-association (tracking/smoothing/reassociation.py).

Two targets fly parallel tracks 200 m apart, 2.8-3.7 deg apart in rf3's
bearing (sigma 1 deg) and far apart from the other sensors. The "tracker"
rows come from the library EKF on each target's own detections; a swap is
made by construction (rf3's detections of the two targets exchanged between
the two tracks for five scans). The smoother must undo exactly that swap, and
change nothing when there is no swap.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from droneshield.tracking.measurements import measurement_for
from droneshield.tracking.smoothing import smooth_tracks
from droneshield.tracking.smoothing.reassociation import (
    DEFAULT_MARGIN,
    contested_scans,
    leave_one_out,
    scan_costs,
)

from _smoothing_helpers import passive_site, recording

SWAP_T = (12.5, 13.5, 14.5, 15.5, 16.5)  # rf3 scans (round robin rf1, rf2, rf3, ac1 every 0.25 s)


def _two_targets(seed=0):
    site = passive_site()
    kw = dict(duration_s=30.0, dt_s=0.25, q_mps2=0.05)
    da, _xa, ra = recording(site, seed=seed, x0=(400.0, 300.0, 80.0, 5.0, 0.0, 0.0), track_id=1, **kw)
    db, _xb, rb = recording(site, seed=seed + 1, x0=(400.0, 100.0, 60.0, 5.0, 0.0, 0.0), track_id=2,
                            id_offset=10_000, **kw)
    return site, da + db, ra, rb


def _swap(ra, rb, dets):
    """Exchange the two tracks' rf3 detections at SWAP_T; returns the new rows and the swapped id pairs."""
    by_id = {d.id: d for d in dets}
    ida = {r.t: r.detections[0] for r in ra if by_id[r.detections[0]].sensor == "rf3"}
    idb = {r.t: r.detections[0] for r in rb if by_id[r.detections[0]].sensor == "rf3"}
    pairs = [(ida[t], idb[t]) for t in SWAP_T]
    m = {a: b for a, b in pairs} | {b: a for a, b in pairs}

    def sw(rows):
        return [replace(r, detections=tuple(m.get(d, d) for d in r.detections)) for r in rows]

    return sw(ra), sw(rb), pairs


def _assoc(rows):
    return {(r.track, r.t): r.detections for r in rows}


def test_a_swap_made_by_construction_is_undone_and_nothing_else_moves():
    site, dets, ra, rb = _two_targets()
    sa, sb, pairs = _swap(ra, rb, dets)
    rep = smooth_tracks(site, dets, sa + sb, q_segment_s=None)
    st = rep.reassociation
    assert st["reassigned_scans"] == len(SWAP_T)
    assert st["reassigned_detections"] == 2 * len(SWAP_T)
    assert st["runs_accepted"] >= 1 and st["passes"] >= 2  # the last pass finds nothing more
    # every row now lists the detection of its own target: the original (true) association
    assert _assoc(rep.tracks) == _assoc(ra + rb)
    moved = {(c["detection"], c["to_track"]) for c in st["changes"]}
    assert moved == {(a, 1) for a, _ in pairs} | {(b, 2) for _, b in pairs}
    # changed rows record what the tracker had
    rec = {r.t: r.extra["reassociated"] for r in rep.tracks if r.track == 1 and "reassociated" in r.extra}
    assert sorted(rec) == list(SWAP_T)
    assert all(len(v) == 1 for v in rec.values())
    assert {tuple(v[0]) for v in rec.values()} == {(b, a) for a, b in pairs}
    # the smoothed states are those of smoothing the true associations
    true = smooth_tracks(site, dets, ra + rb, q_segment_s=None, reassociate=False)
    X = np.array([r.state for r in rep.tracks])
    Xt = np.array([r.state for r in true.tracks])
    assert np.max(np.abs(X - Xt)) < 1e-3
    # without re-association (and without gating, which drops the swapped bearings it can) the swap is fitted,
    # and the tracks are worse for it
    off = smooth_tracks(site, dets, sa + sb, q_segment_s=None, reassociate=False, gate_probability=None)
    assert off.reassociation is None
    assert _assoc(off.tracks) == _assoc(sa + sb)
    assert np.max(np.abs(np.array([r.state for r in off.tracks])[:, :3] - Xt[:, :3])) > 1.0


def test_default_smoother_undoes_the_swap_too():
    site, dets, ra, rb = _two_targets(seed=3)
    sa, sb, _pairs = _swap(ra, rb, dets)
    rep = smooth_tracks(site, dets, sa + sb)  # per-segment process noise, re-association on: the defaults
    assert rep.reassociation["reassigned_scans"] == len(SWAP_T)
    assert _assoc(rep.tracks) == _assoc(ra + rb)


@pytest.mark.parametrize("seed", [0, 3])
def test_without_a_swap_nothing_changes(seed):
    site, dets, ra, rb = _two_targets(seed)
    rep = smooth_tracks(site, dets, ra + rb, q_segment_s=None)
    off = smooth_tracks(site, dets, ra + rb, q_segment_s=None, reassociate=False)
    st = rep.reassociation
    assert st["contested_scans"] > 0  # the targets are close in rf3: its scans are scored
    assert st["reassigned_detections"] == 0 and st["changes"] == [] and st["passes"] == 1
    assert rep.tracks == off.tracks
    assert not any("reassociated" in r.extra for r in rep.tracks)


def test_a_larger_margin_than_the_evidence_keeps_the_swap():
    site, dets, ra, rb = _two_targets()
    sa, sb, _pairs = _swap(ra, rb, dets)
    # (gating off: it would drop the swapped bearings that fall outside their track's gate)
    rep = smooth_tracks(site, dets, sa + sb, q_segment_s=None, reassociation_margin=1e6, gate_probability=None)
    assert rep.reassociation["reassigned_detections"] == 0
    assert rep.reassociation["runs"] >= 1  # proposed, never accepted
    assert _assoc(rep.tracks) == _assoc(sa + sb)
    assert DEFAULT_MARGIN == pytest.approx(np.log(19.0))


def test_leave_one_out_state_equals_smoothing_without_that_detection():
    site, dets, ra, rb = _two_targets()
    rep = smooth_tracks(site, dets, ra, q_segment_s=None, reassociate=False, kernel="none")
    res = rep.results[1]
    by_id = {d.id: d for d in dets}
    row = next(r for r in ra if r.t == 12.5)
    d = by_id[row.detections[0]]
    k = int(np.flatnonzero(np.abs(res.state_t - d.t) < 1e-9)[0])
    model, z = measurement_for(site.sensors_by_id()[d.sensor], [d])
    x, P = leave_one_out(model, z[0], res.state_x[k], res.state_P[k], kernel="none")
    # the same track with that detection dropped (its row kept, so the state times are the same)
    rows = [replace(r, detections=()) if r is row else r for r in ra]
    ref = smooth_tracks(site, dets, rows, q_segment_s=None, reassociate=False, kernel="none").results[1]
    assert np.allclose(ref.state_t, res.state_t)
    assert np.allclose(x, ref.state_x[k], atol=0.05)
    assert np.allclose(P, ref.state_P[k], rtol=0.02, atol=1e-4)


def test_scan_costs_score_the_swapped_scans_against_the_leave_one_out_states():
    site, dets, ra, rb = _two_targets()
    sa, sb, pairs = _swap(ra, rb, dets)
    rep = smooth_tracks(site, dets, sa + sb, q_segment_s=None, reassociate=False)
    by_id = {d.id: d for d in dets}
    rbt = {1: sorted(sa, key=lambda r: r.t), 2: sorted(sb, key=lambda r: r.t)}
    scans = contested_scans(rbt, by_id, [1, 2])
    assert len(scans) == 120  # every detection time: both tracks use one detection of each scan
    decisions = scan_costs(site, by_id, rep.results, scans)
    swapped = {t: d for t, d in ((s[1], d) for s, d in zip(scans, decisions)) if t in SWAP_T}
    for t in SWAP_T:
        dec = swapped[t]
        assert dec.best.tolist() == [1, 0]  # each track prefers the other's (its own target's) detection
        assert dec.current_cost - dec.best_cost > 0.0
        assert np.all(np.isfinite(dec.cost))


def test_smooth_command_writes_the_reassociated_ids_and_counts_them(tmp_path, capsys):
    import json

    from droneshield.cli import main
    from droneshield.core import formats

    site, dets, ra, rb = _two_targets()
    sa, sb, pairs = _swap(ra, rb, dets)
    formats.write_site(tmp_path / "site.json", site)
    formats.write_detections(tmp_path / "det.jsonl", dets)
    formats.write_tracks(tmp_path / "tracks.jsonl", sa + sb)
    base = ["smooth", "--site", str(tmp_path / "site.json"), "--detections", str(tmp_path / "det.jsonl"),
            "--tracks", str(tmp_path / "tracks.jsonl"), "--q-segment-s", "0"]
    assert main(base + ["--out", str(tmp_path / "sm.jsonl")]) == 0
    summary = json.loads(capsys.readouterr().err.strip().splitlines()[-1].split(": ", 1)[1])
    assert summary["reassociation"]["reassigned_scans"] == len(SWAP_T)
    assert "changes" not in summary["reassociation"]
    out = formats.read_tracks(tmp_path / "sm.jsonl").records
    assert _assoc(out) == _assoc(ra + rb)  # tracks.jsonl consumers see the detections each state used
    assert sum("reassociated" in r.extra for r in out) == 2 * len(SWAP_T)
    assert main(base + ["--out", str(tmp_path / "keep.jsonl"), "--no-reassociate", "--no-gate"]) == 0
    summary = json.loads(capsys.readouterr().err.strip().splitlines()[-1].split(": ", 1)[1])
    assert "reassociation" not in summary
    assert _assoc(formats.read_tracks(tmp_path / "keep.jsonl").records) == _assoc(sa + sb)
    assert main(base + ["--out", "-", "--reassociation-margin", "-1"]) == 1
    assert "--reassociation-margin must be >= 0" in capsys.readouterr().err
