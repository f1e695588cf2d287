"""`droneshield track` end to end: stdin/stdout, bad lines, exit codes."""
import io
import json
import sys

from _tracking_helpers import radar, simulate
from droneshield.core import formats
from droneshield.core.types import Site

from droneshield.cli import main


def _files(tmp_path):
    site = Site(sensors=(radar(pd=1.0, clutter=1.0),))
    site_path = tmp_path / "site.json"
    formats.write_site(str(site_path), site)
    dets = simulate(site, [((500.0, 300.0, 100.0), (5.0, 0.0, 0.0))], 12.0, offsets=[0.0], seed=0, clutter=1)
    buf = io.StringIO()
    formats.write_detections(buf, dets)
    return site_path, buf.getvalue(), dets


def test_track_cli_reads_stdin_and_writes_stdout(tmp_path, monkeypatch, capsys):
    site_path, text, dets = _files(tmp_path)
    monkeypatch.setattr(sys, "stdin", io.StringIO(text))
    rc = main(["track", "--site", str(site_path), "--detections", "-", "--out", "-"])
    out, err = capsys.readouterr()
    assert rc == 0
    result = formats.read_tracks(io.StringIO(out))
    assert result.issues == []
    rows = result.records
    assert rows and all(r.status == "confirmed" for r in rows)
    assert len({r.track for r in rows}) == 1
    # Every update carries its covariance, the detection ids used and the sensor.
    ids = {d.id for d in dets}
    for r in rows:
        assert r.covariance_array.shape == (6, 6)
        assert r.sensors == ("r1",) and len(r.detections) == 1 and r.detections[0] in ids
    # confirmed at the 2nd scan (t = 1): in 1 false alarm per scan the second report
    # puts the track score past Wald's ln(0.9 / 1e-4); then one row per scan up to t = 11
    assert [r.t for r in rows] == [float(t) for t in range(1, 12)]
    summary = json.loads(err.strip().splitlines()[-1].split("droneshield track: ", 1)[1])
    assert summary["snapshots_written"] == len(rows) and summary["bad_lines"] == 0


def _track_with_lines_inserted(tmp_path, capsys, inserts):
    """`droneshield track` on the small recording with ``inserts`` ((index, text) in order) put into its
    lines; returns the exit code, stderr and the detections' and tracks' paths."""
    site_path, text, _ = _files(tmp_path)
    lines = text.splitlines()
    for at, line in inserts:
        lines.insert(at, line)
    det_path = tmp_path / "d.jsonl"
    det_path.write_text("\n".join(lines) + "\n")
    out_path = tmp_path / "tracks.jsonl"
    rc = main(["track", "--site", str(site_path), "--detections", str(det_path), "--out", str(out_path)])
    return rc, capsys.readouterr().err, det_path, out_path


def test_track_cli_reports_bad_lines_and_exits_1(tmp_path, capsys):
    rc, err, det_path, out_path = _track_with_lines_inserted(tmp_path, capsys, [
        (3, '{"t": 0.5, "sensor": "r1", "az_deg": "north"}'),
        (5, '{"t": 0.6, "sensor": "nope", "az_deg": 10, "el_deg": 1, "range_m": 100}')])
    assert rc == 1
    assert f"{det_path}:4:" in err  # file:line of the bad line
    assert formats.read_tracks(str(out_path)).records  # the rest was tracked


def test_track_cli_counts_a_line_with_several_problems_once(tmp_path, capsys):
    # line 3: a time that is not a number *and* no measurement (two problems); line 6: not JSON
    rc, err, det_path, _ = _track_with_lines_inserted(tmp_path, capsys, [(2, '{"t": "abc", "sensor": "r1"}'),
                                                                         (5, "not json")])
    assert rc == 1
    reported = [ln for ln in err.splitlines() if ln.startswith(f"{det_path}:")]
    assert {ln.split(":")[1] for ln in reported} == {"3", "6"}
    summary = json.loads(err.strip().splitlines()[-1].split("droneshield track: ", 1)[1])
    assert summary["bad_lines"] == 2
    assert summary["format_issues"] == len(reported) > 2


def test_track_cli_reports_a_line_that_is_not_utf8_and_tracks_the_rest(tmp_path, capsys):
    site_path, text, dets = _files(tmp_path)
    lines = text.encode().splitlines()
    lines.insert(4, b'{"t": 0.7, "sensor": "r1", "az_deg": 1\xc30, "el_deg": 1, "range_m": 100}')
    det_path = tmp_path / "d.jsonl"
    det_path.write_bytes(b"\n".join(lines) + b"\n")
    out_path = tmp_path / "tracks.jsonl"
    rc = main(["track", "--site", str(site_path), "--detections", str(det_path), "--out", str(out_path)])
    err = capsys.readouterr().err
    assert rc == 1
    assert f"{det_path}:5: encoding: not valid UTF-8: byte 0xc3" in err
    summary = json.loads(err.strip().splitlines()[-1].split("droneshield track: ", 1)[1])
    assert summary["bad_lines"] == 1 and summary["detections"] == len(dets)
    assert formats.read_tracks(str(out_path)).records  # the rest was tracked


def test_track_cli_follows_a_silence_and_ignores_an_outlier_clock_at_the_head(tmp_path, capsys):
    # One line stamped 1e9 s first, then the recording with a 60 s silence in the middle.
    site_path, text, dets = _files(tmp_path)
    lines = text.splitlines()
    head = json.loads(lines[0])
    head.update(t=1e9, id="outlier")
    rows = []
    for ln in lines:
        d = json.loads(ln)
        if d["t"] >= 6.0:
            d["t"] += 60.0
        rows.append(json.dumps(d))
    det_path = tmp_path / "d.jsonl"
    det_path.write_text("\n".join([json.dumps(head), *rows]) + "\n")
    out_path = tmp_path / "tracks.jsonl"
    rc = main(["track", "--site", str(site_path), "--detections", str(det_path), "--out", str(out_path)])
    err = capsys.readouterr().err
    assert rc == 0
    summary = json.loads(err.strip().splitlines()[-1].split("droneshield track: ", 1)[1])
    assert summary["rejected"] == {"future": 1}
    assert summary["stream_clock"]["clock_restarts"] == 1 and summary["stream_clock"]["clock_jumps"] == 1
    tracks = formats.read_tracks(str(out_path)).records
    assert any(r.t < 6.0 for r in tracks) and any(r.t > 66.0 and r.status == "confirmed" for r in tracks)


def test_track_cli_notes_unused_late_detections_and_sort_tracks_a_file_not_in_time_order(tmp_path, capsys):
    site = Site(sensors=(radar("r1", pd=1.0), radar("r2", (600.0, 0.0, 0.0), pd=1.0)))
    site_path = tmp_path / "site.json"
    formats.write_site(str(site_path), site)
    dets = simulate(site, [((500.0, 300.0, 100.0), (5.0, 0.0, 0.0))], 12.0, seed=1)
    by_sensor = sorted(dets, key=lambda d: (d.sensor, d.t))  # a recording written sensor by sensor
    det_path = tmp_path / "d.jsonl"
    formats.write_detections(str(det_path), by_sensor)
    outs = {}
    for flag in ([], ["--sort"]):
        out_path = tmp_path / f"t{len(flag)}.jsonl"
        rc = main(["track", "--site", str(site_path), "--detections", str(det_path), "--out", str(out_path), *flag])
        err = capsys.readouterr().err
        assert rc == 0
        summary = json.loads(next(ln for ln in err.splitlines() if ln.startswith("droneshield track: {")).split(": ", 1)[1])
        outs[bool(flag)] = (summary, err, formats.read_tracks(str(out_path)).records)
    summary, err, _ = outs[False]
    late = summary["rejected"]["too_old"]
    assert late > 0 and f"note: {late} detections lay more than lag_s (2 s) behind" in err and "--sort" in err
    summary, err, rows = outs[True]
    assert summary["rejected"] == {} and "note:" not in err
    assert {s for r in rows for s in r.sensors} == {"r1", "r2"}
