"""`droneshield validate` as a specification: every bad line reported once, exit 0/1/2, stdin."""
import io
import json
import re
import subprocess
import sys

import numpy as np
import pytest
from droneshield.core import formats as F
from droneshield.core.camera import Intrinsics
from droneshield.core.types import (
    Assessment,
    Detection,
    Orientation,
    Sensor,
    Site,
    TrackState,
    TruthState,
)

from droneshield.cli import main

ISSUE = re.compile(r"^(?P<file>.+):(?P<line>\d+): (?P<field>[^:]+): (?P<msg>.+)$")


def make_site():
    return Site(
        sensors=(
            Sensor("rf1", "rf", (0.0, 0.0, 3.0), sigma_az_deg=2.0),
            Sensor("rad1", "radar", (0.0, 30.0, 8.0), sigma_az_deg=1.0, sigma_el_deg=1.5, sigma_range_m=5.0),
            Sensor("cam1", "camera", (10.0, -5.0, 6.0), orientation=Orientation(45.0, 5.0, 0.0),
                   intrinsics=Intrinsics(1400.0, 1400.0, 960.0, 540.0, 1920, 1080), sigma_px=2.5),
        )
    )


def good_detection(rng, i):
    kind = i % 3
    if kind == 0:
        return Detection(t=0.1 * i, sensor="rf1", id=i, az_deg=float(rng.uniform(0, 360)), confidence=float(rng.uniform(0, 1)))
    if kind == 1:
        return Detection(t=0.1 * i, sensor="rad1", id=i, az_deg=float(rng.uniform(0, 360)), el_deg=float(rng.uniform(-10, 60)),
                         range_m=float(rng.uniform(50, 3000)))
    u, v = rng.uniform(0, 1800), rng.uniform(0, 1000)
    return Detection(t=0.1 * i, sensor="cam1", id=i, bbox=(float(u), float(v), float(u + 40), float(v + 30)), cls="drone")


# One fault of each kind the task names; each is exactly one issue on its line.
FAULTS = [
    ("malformed JSON", lambda: '{"t": 1.0, "sensor": "rf1", "az_deg": 12.0', "json"),
    ("NaN", lambda: '{"t": 1.0, "sensor": "rf1", "az_deg": NaN}', "az_deg"),
    ("missing field", lambda: json.dumps({"sensor": "rf1", "az_deg": 12.0}), "t"),
    ("wrong type", lambda: json.dumps({"t": 1.0, "sensor": "rad1", "az_deg": 1.0, "el_deg": [2.0], "range_m": 100.0}), "el_deg"),
    ("unknown sensor", lambda: json.dumps({"t": 1.0, "sensor": "rf7", "az_deg": 12.0}), "sensor"),
    ("az out of range", lambda: json.dumps({"t": 1.0, "sensor": "rf1", "az_deg": 361.0}), "az_deg"),
    ("el out of range", lambda: json.dumps({"t": 1.0, "sensor": "rad1", "az_deg": 1.0, "el_deg": 95.0, "range_m": 100.0}), "el_deg"),
    ("confidence > 1", lambda: json.dumps({"t": 1.0, "sensor": "rf1", "az_deg": 12.0, "confidence": 1.5}), "confidence"),
    ("bad bbox", lambda: json.dumps({"t": 1.0, "sensor": "cam1", "bbox": [500.0, 10.0, 400.0, 40.0]}), "bbox"),
    ("string number", lambda: json.dumps({"t": 1.0, "sensor": "rad1", "az_deg": 1.0, "el_deg": 2.0, "range_m": "850"}), "range_m"),
]


@pytest.fixture
def thousand_lines(tmp_path):
    """site.json and a 1,000-line detections.jsonl with exactly 10 bad lines; returns paths and {line: field}."""
    rng = np.random.default_rng(7)
    bad_lines = sorted(rng.choice(np.arange(1, 1001), size=len(FAULTS), replace=False).tolist())
    expected = {}
    lines = []
    fault_at = dict(zip(bad_lines, FAULTS))
    for lineno in range(1, 1001):
        if lineno in fault_at:
            _, make, field = fault_at[lineno]
            lines.append(make())
            expected[lineno] = field
        else:
            buf = io.StringIO()
            F.write_detections(buf, [good_detection(rng, lineno - 1)])
            lines.append(buf.getvalue().rstrip("\n"))
    det = tmp_path / "detections.jsonl"
    det.write_text("\n".join(lines) + "\n")
    site = tmp_path / "site.json"
    F.write_site(site, make_site())
    return site, det, expected


def parse_issues(stderr: str):
    out = []
    for line in stderr.splitlines():
        m = ISSUE.match(line)
        assert m, f"not an issue line: {line!r}"
        out.append((m["file"], int(m["line"]), m["field"], m["msg"]))
    return out


def test_thousand_line_file_with_ten_bad_lines_reports_exactly_those_ten(thousand_lines, capsys):
    site, det, expected = thousand_lines
    rc = main(["validate", str(site), str(det)])
    cap = capsys.readouterr()
    issues = parse_issues(cap.err)
    assert rc == 1
    assert sorted((line, field) for _, line, field, _ in issues) == sorted(expected.items())
    assert {f for f, *_ in issues} == {str(det)}
    assert cap.out.splitlines() == [f"{site}: 1 records, 0 errors", f"{det}: 990 records, 10 errors"]


def test_without_a_site_only_the_site_dependent_fault_goes_unnoticed(thousand_lines, capsys):
    _, det, expected = thousand_lines
    rc = main(["validate", str(det)])
    issues = parse_issues(capsys.readouterr().err)
    unknown_sensor_line = next(line for line, field in expected.items() if field == "sensor")
    assert rc == 1
    assert sorted(line for _, line, *_ in issues) == sorted(set(expected) - {unknown_sensor_line})


def test_site_option_checks_sensor_ids_like_a_site_argument(thousand_lines, capsys):
    site, det, expected = thousand_lines
    rc = main(["validate", str(det), "--site", str(site)])
    cap = capsys.readouterr()
    assert rc == 1
    assert sorted(line for _, line, *_ in parse_issues(cap.err)) == sorted(expected)
    assert cap.out.splitlines() == [f"{det}: 990 records, 10 errors"]


def test_stdin_dash_with_format(thousand_lines, capsys, monkeypatch):
    site, det, expected = thousand_lines
    monkeypatch.setattr(sys, "stdin", io.StringIO(det.read_text()))
    rc = main(["validate", "-", "--format", "detections", "--site", str(site)])
    cap = capsys.readouterr()
    issues = parse_issues(cap.err)
    assert rc == 1 and {f for f, *_ in issues} == {"<stdin>"}
    assert sorted(line for _, line, *_ in issues) == sorted(expected)
    assert cap.out.strip() == "<stdin>: 990 records, 10 errors"


def test_stdin_through_a_real_pipe_to_the_console_command(tmp_path):
    good = "".join(json.dumps({"t": float(i), "sensor": "rf1", "az_deg": 1.0 * i}) + "\n" for i in range(5))
    site = tmp_path / "site.json"
    F.write_site(site, make_site())
    proc = subprocess.run(
        [sys.executable, "-m", "droneshield", "validate", "-", str(site), "--format", "detections"],
        input=good + '{"t": 1, "sensor": "rf1", "az_deg": 720}\n', capture_output=True, text=True, timeout=120, check=False,
    )
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.strip() == "<stdin>:6: az_deg: expected a number in [0, 360), got 720"
    assert "<stdin>: 5 records, 1 errors" in proc.stdout


def test_clean_files_of_every_format_exit_zero(tmp_path, capsys):
    site = tmp_path / "site.json"
    F.write_site(site, make_site())
    F.write_detections(tmp_path / "detections_run1.jsonl", [Detection(t=0.0, sensor="rf1", id=0, az_deg=3.0)])
    F.write_truth(tmp_path / "truth.jsonl", [TruthState(0.0, "d1", (0.0, 0.0, 10.0), (1.0, 0.0, 0.0), kind="drone")])
    cov = tuple(tuple(float(i == j) for j in range(6)) for i in range(6))
    F.write_tracks(tmp_path / "tracks.jsonl", [TrackState(0.0, 1, "confirmed", (0.0, 0.0, 10.0), (1.0, 0.0, 0.0), cov, (0,), ("rf1",))])
    F.write_assessments(tmp_path / "assessments.jsonl", [Assessment(0.0, 1, 0.2, "BASELINE", dict.fromkeys(F.EVIDENCE_KEYS))])
    files = [site] + [tmp_path / n for n in ("detections_run1.jsonl", "truth.jsonl", "tracks.jsonl", "assessments.jsonl")]
    rc = main(["validate", *map(str, files)])
    cap = capsys.readouterr()
    assert rc == 0 and cap.err == ""
    assert cap.out.splitlines() == [f"{p}: 1 records, 0 errors" for p in files]


def test_duplicate_sensor_ids_fail_the_site_and_the_others_are_still_checked(tmp_path, capsys):
    doc = F.site_to_dict(make_site())
    doc["sensors"][2]["id"] = "rf1"
    site = tmp_path / "site_dup.json"
    site.write_text(json.dumps(doc, indent=2))
    det = tmp_path / "detections.jsonl"
    det.write_text('{"t": 0, "sensor": "rf1", "az_deg": 400}\n')
    rc = main(["validate", str(site), str(det)])
    cap = capsys.readouterr()
    assert rc == 1
    assert f"{site}:" in cap.err and "sensors[2].id: duplicate id 'rf1'" in cap.err
    assert f"{det}:1: az_deg:" in cap.err
    assert "sensor ids in the other files are not checked" in cap.err
    assert cap.out.splitlines() == [f"{site}: 0 records, 1 errors", f"{det}: 0 records, 1 errors"]


def test_track_sensor_ids_are_checked_against_the_site(tmp_path, capsys):
    site = tmp_path / "site.json"
    F.write_site(site, make_site())
    cov = tuple(tuple(float(i == j) for j in range(6)) for i in range(6))
    tracks = tmp_path / "tracks.jsonl"
    F.write_tracks(tracks, [TrackState(0.0, 1, "confirmed", (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), cov, (), ("rf1", "ghost"))])
    assert main(["validate", str(site), str(tracks)]) == 1
    assert "tracks.jsonl:1: sensors[1]: unknown sensor id 'ghost'" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv,words",
    [
        (["validate", "-"], "needs --format"),
        (["validate", "{tmp}/notes.txt"], "cannot tell the format"),
        (["validate", "{tmp}/detections_missing.jsonl"], "no such file"),
        (["validate", "{tmp}/missing.txt"], "no such file"),
        (["validate", "{tmp}"], "is a directory"),
        (["validate", "{tmp}", "--format", "truth"], "is a directory"),
        (["validate", "{tmp}/detections.jsonl", "--site", "{tmp}/nosite.json"], "no such file"),
        (["validate", "-", "-", "--format", "truth"], "only once"),
    ],
)
def test_usage_errors_exit_two_with_one_clear_line(tmp_path, capsys, argv, words):
    (tmp_path / "notes.txt").write_text("hello\n")
    (tmp_path / "detections.jsonl").write_text("")
    rc = main([a.replace("{tmp}", str(tmp_path)) for a in argv])
    err = capsys.readouterr().err
    assert rc == 2
    assert words in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_unknown_format_option_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as e:
        main(["validate", "-", "--format", "csv"])
    assert e.value.code == 2 and "invalid choice: 'csv'" in capsys.readouterr().err


def test_format_option_names_files_whose_name_does_not_say(tmp_path, capsys):
    p = tmp_path / "export.log"
    p.write_text('{"t": 0.0, "id": "d1", "position": [0, 0, 1], "velocity": [0, 0]}\n')
    assert main(["validate", str(p), "--format", "truth"]) == 1
    assert f"{p}:1: velocity: expected an array of 3 finite numbers, got an array of 2" in capsys.readouterr().err


def test_binary_garbage_is_reported_without_a_traceback(tmp_path, capsys):
    p = tmp_path / "truth.jsonl"
    p.write_bytes(b"\xff\xfe\x00garbage\n")
    rc = main(["validate", str(p)])
    err = capsys.readouterr().err
    assert rc == 2 and "cannot read" in err and "Traceback" not in err
