"""The file formats as a specification: round trips, every validation rule, the schemas, speed."""
import io
import json
import math
import sys
import time

import numpy as np
import pytest
from droneshield.core import formats as F
from droneshield.core.camera import Intrinsics
from droneshield.core.config import ConfigError, load_config, merge_config
from droneshield.core.types import (
    Assessment,
    Asset,
    Detection,
    Orientation,
    Sensor,
    Site,
    TrackState,
    TruthState,
)

# Floats whose shortest repr is long or extreme: a lossy writer would change them.
AWKWARD = (0.1 + 0.2, 1e-300, 123456.78901234567, -0.0, 2.0**-1074)


def make_site(origin=(-1.9441, 30.0619, 1567.0)):
    return Site(
        sensors=(
            Sensor("rf1", "rf", (0.0, 0.0, 3.0), sigma_az_deg=2.0, extra={"vendor": "acme"}),
            Sensor("rf2", "rf", (400.0, 0.0, 3.0), sigma_az_deg=2.0, sigma_el_deg=4.0),
            Sensor("ac1", "acoustic", (-50.0, 20.0, 1.5), sigma_az_deg=3.0, sigma_el_deg=5.0, speed_of_sound_mps=340.0),
            Sensor(
                "cam1", "camera", (10.0, -5.0, 6.0), orientation=Orientation(45.0, 5.0, 0.5),
                intrinsics=Intrinsics(1400.0, 1400.0, 960.0, 540.0, 1920, 1080, (-0.1, 0.01, 0.001, -0.002, 0.0)),
                sigma_px=2.5, extra={"intrinsics": {"model": "IMX477"}, "fov_note": "wide"},
            ),
            Sensor("rad1", "radar", (0.0, 30.0, 8.0), sigma_az_deg=1.0, sigma_el_deg=1.5, sigma_range_m=AWKWARD[0], scan_period_s=0.5),
            Sensor("ads", "adsb", (0.0, 0.0, 0.0), sigma_pos_m=15.0, p_detect=0.99, max_range_m=50000.0),
        ),
        assets=(Asset("hq", (0.0, 0.0, 0.0), 150.0, extra={"priority": 1}),),
        origin=origin,
        extra={"name": "test site", "origin": {"datum": "WGS84"}},
    )


def site_text(site=None) -> str:
    buf = io.StringIO()
    F.write_site(buf, site or make_site())
    return buf.getvalue()


def site_issues(doc) -> list:
    text = json.dumps(doc, indent=2) if not isinstance(doc, str) else doc
    return F.read_site_result(io.StringIO(text)).issues


def det_issues(lines, site=None) -> list:
    text = "\n".join(x if isinstance(x, str) else json.dumps(x) for x in lines) + "\n"
    return F.read_detections(io.StringIO(text), site=site).issues


# --------------------------------------------------------------------------- round trips


def test_site_round_trip_is_exact_and_keeps_extra_fields_at_every_level():
    site = make_site()
    text = site_text(site)
    back = F.read_site(io.StringIO(text))
    assert back == site
    assert back.extra == site.extra
    assert [s.extra for s in back.sensors] == [s.extra for s in site.sensors]
    assert back.assets[0].extra == {"priority": 1}
    assert back.sensor("rad1").sigma_range_m == AWKWARD[0]  # exact, not 0.30000000000000004 +- eps
    cam = back.sensor("cam1")
    assert cam.orientation == Orientation(45.0, 5.0, 0.5) and cam.intrinsics.width == 1920
    # Written again it is byte-identical: nothing was lost or re-ordered.
    assert site_text(back) == text
    doc = json.loads(text)
    assert doc["sensors"][3]["intrinsics"]["model"] == "IMX477"
    assert doc["origin"] == {"lat": -1.9441, "lon": 30.0619, "alt": 1567.0, "datum": "WGS84"}


def test_site_without_origin_and_assets_round_trips():
    site = Site(sensors=(Sensor("rf1", "rf", (0.0, 0.0, 1.0), sigma_az_deg=1.0),))
    assert F.read_site(io.StringIO(site_text(site))) == site


def all_kinds_of_detection():
    return [
        Detection(t=AWKWARD[0], sensor="rf1", id=0, confidence=0.7, az_deg=359.9999999999, cls="dji", extra={"snr_db": 12.5}),
        Detection(t=1.0, sensor="rf2", id="rf2-17", az_deg=0.0, el_deg=-90.0, sigma_az_deg=1.5, sigma_el_deg=3.0),
        Detection(t=0.5, sensor="ac1", id=2, az_deg=123.456, el_deg=90.0, confidence=0.0),
        Detection(t=2.0, sensor="cam1", id=3, bbox=(100.5, 200.25, 180.0, 260.0), sigma_px=4.0, cls="drone"),
        Detection(t=2.0, sensor="rad1", id=4, az_deg=10.0, el_deg=5.0, range_m=1234.5, sigma_range_m=3.0),
        Detection(t=3.0, sensor="ads", id=5, lat=-1.95, lon=30.07, alt_m=2500.0, icao24="04c1a2", callsign="RWD401"),
        Detection(t=3.0, sensor="ads", id=6, position=(1000.0, -2000.0, 900.0), icao24="ABCDEF", sigma_pos_m=30.0),
        Detection(t=AWKWARD[1], sensor="rf1", id=7, az_deg=AWKWARD[2] % 360, confidence=AWKWARD[4]),
    ]


def test_detections_round_trip_every_sensor_type_with_extras_and_exact_floats():
    dets = all_kinds_of_detection()
    buf = io.StringIO()
    assert F.write_detections(buf, dets) == len(dets)
    res = F.read_detections(io.StringIO(buf.getvalue()), site=make_site())
    assert res.issues == []
    assert res.records == dets
    assert [d.extra for d in res.records] == [d.extra for d in dets]
    assert res.records[7].confidence == AWKWARD[4] and res.records[7].t == AWKWARD[1]


def test_detection_writer_uses_documented_key_order_with_extras_last_and_class_for_cls():
    det = Detection(t=1.0, sensor="cam1", id=9, bbox=(1.0, 2.0, 3.0, 4.0), cls="bird", sigma_px=2.0, extra={"zzz": 1, "a": 2})
    d = F.detection_to_dict(det)
    assert list(d) == ["t", "sensor", "id", "confidence", "bbox", "class", "sigma_px", "zzz", "a"]
    line = io.StringIO()
    F.write_detections(line, [det])
    assert line.getvalue() == '{"t":1.0,"sensor":"cam1","id":9,"confidence":1.0,"bbox":[1.0,2.0,3.0,4.0],"class":"bird","sigma_px":2.0,"zzz":1,"a":2}\n'


def test_truth_round_trip_keeps_optional_labels_and_extras():
    states = [
        TruthState(0.0, "d1", (1.0, 2.0, 30.0), (5.0, 0.0, -1.0), kind="drone", intent="ATTACK_VECTOR", target_asset="hq"),
        TruthState(0.1, "s1-3", AWKWARD[:3], (0.0, 0.0, 0.0), kind="drone", swarm="s1", formation="wedge",
                   collective_intent="coordinated_attack", extra={"role": "leader"}),
        TruthState(0.2, 42, (0.0, 0.0, 3000.0), (200.0, 0.0, 0.0), kind="aircraft"),
    ]
    buf = io.StringIO()
    F.write_truth(buf, states)
    res = F.read_truth(io.StringIO(buf.getvalue()))
    assert res.issues == [] and res.records == states
    assert res.records[1].extra == {"role": "leader"}


def spd_covariance(seed=0):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(6, 6))
    P = A @ A.T + 6 * np.eye(6)
    return tuple(tuple(float(x) for x in row) for row in P)


def test_tracks_round_trip_with_covariance_bit_exact():
    tracks = [
        TrackState(1.0, 1, "tentative", (1.0, 2.0, 3.0), (0.1, 0.2, 0.3), spd_covariance(1), detections=(0, 5), sensors=("rf1", "cam1")),
        TrackState(2.0, "T-2", "confirmed", (10.0, 20.0, 30.0), (1.0, 2.0, 3.0), spd_covariance(2), extra={"score": 3.5}),
        TrackState(3.0, 1, "deleted", (1.0, 2.0, 3.0), (0.0, 0.0, 0.0), tuple((0.0,) * 6 for _ in range(6))),
    ]
    buf = io.StringIO()
    F.write_tracks(buf, tracks)
    res = F.read_tracks(io.StringIO(buf.getvalue()), site=make_site())
    assert res.issues == [] and res.records == tracks
    assert np.array_equal(res.records[0].covariance_array, np.array(spd_covariance(1)))
    assert res.records[1].extra == {"score": 3.5}


def test_assessments_round_trip_with_nulls_forecast_and_swarm():
    rows = [
        Assessment(
            1.0, 7, 0.83, "CRITICAL", {"rf": 0.9, "acoustic": None, "visual": 0.4, "context": 0.7},
            intent={"class": "ATTACK_VECTOR", "probs": {"ATTACK_VECTOR": 0.7, "AREA_RECONNAISSANCE": 0.2, "CIVILIAN_DELIVERY": 0.1}},
            forecast={"30": (1.0, 2.0, 3.0), "60": (2.0, 4.0, 6.0), "120": (4.0, 8.0, 12.0)},
            swarm={"id": "s1", "members": [7, 8, 9], "formation": "wedge", "collective_intent": "coordinated_attack",
                   "target_asset": "hq", "time_to_target_s": 42.5},
            extra={"model": "bice-1"},
        ),
        Assessment(2.0, "T-2", 0.1, "BASELINE", {"rf": None, "acoustic": None, "visual": None, "context": 0.1}),
    ]
    buf = io.StringIO()
    F.write_assessments(buf, rows)
    res = F.read_assessments(io.StringIO(buf.getvalue()))
    assert res.issues == [] and res.records == rows
    assert res.records[0].extra == {"model": "bice-1"}
    assert json.loads(buf.getvalue().splitlines()[1])["intent"] is None


def test_dash_means_stdout_for_writers_and_stdin_for_readers(monkeypatch):
    dets = all_kinds_of_detection()[:3]
    out = io.StringIO()
    monkeypatch.setattr(sys, "stdout", out)
    F.write_detections("-", dets)
    monkeypatch.setattr(sys, "stdin", io.StringIO(out.getvalue()))
    res = F.read_detections("-")
    assert res.records == dets
    out2 = io.StringIO()
    monkeypatch.setattr(sys, "stdout", out2)
    F.write_site("-", make_site())
    monkeypatch.setattr(sys, "stdin", io.StringIO(out2.getvalue()))
    assert F.read_site("-") == make_site()


def test_paths_are_read_and_written(tmp_path):
    p = tmp_path / "detections.jsonl"
    F.write_detections(p, all_kinds_of_detection())
    assert F.read_detections(str(p)).records == all_kinds_of_detection()
    assert p.read_text().count("\n") == len(all_kinds_of_detection())


def test_writers_accept_numpy_values_and_refuse_nan():
    det = Detection(t=np.float64(1.5), sensor="ads", id=np.int64(3), position=np.array([1.0, 2.0, 3.0], dtype=np.float32))
    buf = io.StringIO()
    F.write_detections(buf, [det])
    d = json.loads(buf.getvalue())
    assert d == {"t": 1.5, "sensor": "ads", "id": 3, "confidence": 1.0, "position": [1.0, 2.0, 3.0]}
    with pytest.raises(ValueError, match="record 2"):
        F.write_detections(io.StringIO(), [det, Detection(t=math.nan, sensor="rf1", id=1, az_deg=1.0)])


# ------------------------------------------------------------------ reading behaviour


def test_bad_lines_are_reported_and_every_good_line_still_read_in_file_order():
    lines = [
        {"t": 5.0, "sensor": "rf1", "az_deg": 10.0},
        "{not json",
        {"t": 1.0, "sensor": "rf1", "az_deg": 400.0},
        "",
        {"t": 3.0, "sensor": "rf1", "az_deg": 20.0},
    ]
    res = F.read_detections(io.StringIO("\n".join(x if isinstance(x, str) else json.dumps(x) for x in lines)))
    # Not sorted by time; ids default to the 0-based line number (blank lines count as lines).
    assert [(d.t, d.id) for d in res.records] == [(5.0, 0), (3.0, 4)]
    assert [(i.line, i.field) for i in res.issues] == [(2, "json"), (3, "az_deg")]


def test_issue_string_names_file_line_field_and_expected_value(tmp_path):
    p = tmp_path / "detections_x.jsonl"
    p.write_text('{"t": 0, "sensor": "rf1", "az_deg": 10}\n{"t": 0, "sensor": "rf1", "az_deg": 360.5}\n')
    (issue,) = F.read_detections(p).issues
    assert str(issue) == f"{p}:2: az_deg: expected a number in [0, 360), got 360.5"
    assert issue.value == 360.5 and issue.line == 2 and issue.file == str(p)


def test_a_line_that_is_not_utf8_is_reported_and_the_lines_after_it_still_read(tmp_path):
    p = tmp_path / "detections.jsonl"
    p.write_bytes(b'\xef\xbb\xbf{"t": 0, "sensor": "rf1", "az_deg": 10}\n'  # a BOM, then a good line
                  b'{"t": 1, "sensor": "rf1", "az_deg": 1\xff0}\n'       # a byte that is not UTF-8
                  b'{"t": 2, "sensor": "rf1", "az_deg": 20, "class": "caf\xc3\xa9"}\n')  # valid UTF-8
    res = F.read_detections(str(p))
    assert [(d.t, d.az_deg) for d in res.records] == [(0.0, 10.0), (2.0, 20.0)]
    assert res.records[1].cls == "caf\u00e9"
    (issue,) = res.issues
    assert (issue.line, issue.field) == (2, "encoding")
    assert str(issue).startswith(f"{p}:2: encoding: not valid UTF-8: byte 0xff at column 38")


def test_a_whole_document_with_a_byte_that_is_not_utf8_names_its_line(tmp_path):
    text = site_text().encode()
    at = text.index(b"acme")
    p = tmp_path / "site.json"
    p.write_bytes(text[:at] + b"\xe9" + text[at:])
    (issue,) = F.read_site_result(str(p)).issues
    assert issue.field == "encoding" and issue.line == text[:at].count(b"\n") + 1
    with pytest.raises(F.FormatError, match="not valid UTF-8: byte 0xe9"):
        F.read_site(str(p))
    cfg = tmp_path / "c.yaml"
    cfg.write_bytes(b"associator: gnn\n# caf\xe9\n")
    with pytest.raises(ConfigError, match=r"c\.yaml:2: encoding: not valid UTF-8: byte 0xe9 at column 6"):
        load_config(str(cfg))


def test_a_compressed_or_binary_file_is_refused_whole_not_line_by_line(tmp_path):
    import gzip

    p = tmp_path / "detections.jsonl"
    p.write_bytes(gzip.compress(b'{"t": 0, "sensor": "rf1", "az_deg": 10}\n' * 50))
    with pytest.raises(F.BinaryFileError, match="gzip-compressed data, not a UTF-8 text file"):
        F.read_detections(str(p))
    p.write_bytes(b'{"t": 0, "sensor": "rf1", "az_deg": 10}\n\x00\x01\x02\n')
    with pytest.raises(F.BinaryFileError, match="binary data"):
        F.read_detections(str(p))


def test_integers_are_accepted_as_floats_and_stored_as_floats():
    (d,) = F.read_detections(io.StringIO('{"t": 3, "sensor": "rf1", "az_deg": 90, "confidence": 1}\n')).records
    assert (d.t, d.az_deg, d.confidence) == (3.0, 90.0, 1.0) and type(d.t) is float and d.id == 0


def test_iter_detections_streams_lines_as_they_arrive():
    produced = []

    def lines():
        for i in range(3):
            produced.append(i)
            yield json.dumps({"t": float(i), "sensor": "rf1", "az_deg": 1.0}) + "\n"

    it = F.iter_detections(lines(), source="pipe")
    first = next(it)
    assert isinstance(first, Detection) and produced == [0]  # one line read, one record out
    rest = list(it)
    assert [d.t for d in rest] == [1.0, 2.0]


GOOD = {"t": 1.0, "sensor": "rf1", "az_deg": 10.0}

# (line, field named in the issue, words in the message): one rule each, no site needed.
DETECTION_RULES = [
    ('{"t": 1.0, "sensor": "rf1", "az_deg": 10.0', "json", "malformed JSON"),
    ("[1, 2, 3]", "json", "expected a JSON object"),
    ('{"t": NaN, "sensor": "rf1", "az_deg": 10.0}', "t", "finite"),
    ('{"t": 1.0, "sensor": "rf1", "az_deg": Infinity}', "az_deg", "finite"),
    ('{"t": 1.0, "sensor": "rf1", "az_deg": -Infinity}', "az_deg", "finite"),
    ('{"sensor": "rf1", "az_deg": 10.0}', "t", "required field missing"),
    ('{"t": 1.0, "az_deg": 10.0}', "sensor", "required field missing"),
    ('{"t": "1.0", "sensor": "rf1", "az_deg": 10.0}', "t", 'got a string "1.0"'),
    ('{"t": 1.0, "sensor": 7, "az_deg": 10.0}', "sensor", "non-empty string"),
    ('{"t": 1.0, "sensor": "", "az_deg": 10.0}', "sensor", "non-empty string"),
    ('{"t": true, "sensor": "rf1", "az_deg": 10.0}', "t", "got a boolean"),
    ('{"t": 1.0, "sensor": "rf1", "az_deg": 360.0}', "az_deg", "[0, 360)"),
    ('{"t": 1.0, "sensor": "rf1", "az_deg": -0.5}', "az_deg", "[0, 360)"),
    ('{"t": 1.0, "sensor": "rf1", "az_deg": 10.0, "el_deg": 90.5}', "el_deg", "[-90, 90]"),
    ('{"t": 1.0, "sensor": "rf1", "az_deg": 10.0, "el_deg": -91}', "el_deg", "[-90, 90]"),
    ('{"t": 1.0, "sensor": "rf1", "az_deg": 10.0, "confidence": 1.01}', "confidence", "[0, 1]"),
    ('{"t": 1.0, "sensor": "rf1", "az_deg": 10.0, "confidence": -0.01}', "confidence", "[0, 1]"),
    ('{"t": 1.0, "sensor": "rad1", "az_deg": 10.0, "range_m": 0}', "range_m", "> 0"),
    ('{"t": 1.0, "sensor": "cam1", "bbox": [50, 10, 40, 20]}', "bbox", "u_min <= u_max"),
    ('{"t": 1.0, "sensor": "cam1", "bbox": [10, 30, 40, 20]}', "bbox", "v_min <= v_max"),
    ('{"t": 1.0, "sensor": "cam1", "bbox": [10, 30, 40]}', "bbox", "array of 4"),
    ('{"t": 1.0, "sensor": "cam1", "bbox": [10, "30", 40, 50]}', "bbox[1]", "finite number"),
    ('{"t": 1.0, "sensor": "ads", "position": [1, 2]}', "position", "array of 3"),
    ('{"t": 1.0, "sensor": "ads", "lat": 1.0, "lon": 2.0}', "alt_m", "come together"),
    ('{"t": 1.0, "sensor": "ads", "lat": 91.0, "lon": 2.0, "alt_m": 3}', "lat", "[-90, 90]"),
    ('{"t": 1.0, "sensor": "ads", "position": [1, 2, 3], "icao24": "XYZ123"}', "icao24", "matching"),
    ('{"t": 1.0, "sensor": "rf1", "el_deg": 3.0}', "az_deg", "el_deg is given"),
    ('{"t": 1.0, "sensor": "rf1"}', "measurement", "expected a measurement"),
    ('{"t": 1.0, "sensor": "rf1", "az_deg": 10.0, "sigma_az_deg": 0}', "sigma_az_deg", "> 0"),
    ('{"t": 1.0, "sensor": "rf1", "az_deg": 10.0, "sigma_el_deg": -1}', "sigma_el_deg", "> 0"),
    ('{"t": 1.0, "sensor": "cam1", "bbox": [1, 2, 3, 4], "sigma_px": 0}', "sigma_px", "> 0"),
    ('{"t": 1.0, "sensor": "ads", "position": [1, 2, 3], "sigma_pos_m": -2}', "sigma_pos_m", "> 0"),
    ('{"t": 1.0, "sensor": "rad1", "az_deg": 1, "el_deg": 1, "range_m": 9, "sigma_range_m": 0}', "sigma_range_m", "> 0"),
    ('{"t": 1.0, "sensor": "rf1", "az_deg": 10.0, "id": 1.5}', "id", "expected an id"),
    ('{"t": 1.0, "sensor": "rf1", "az_deg": 10.0, "class": 3}', "class", "non-empty string"),
    ('{"t": 1.0, "sensor": "rf1", "az_deg": 10.0, "t": 2.0}', "t", "more than once"),
]


@pytest.mark.parametrize("line,field,words", DETECTION_RULES, ids=[f"{r[1]}:{r[2]}" for r in DETECTION_RULES])
def test_each_detection_rule_reports_its_field_and_spares_the_next_line(line, field, words):
    res = F.read_detections(io.StringIO(line + "\n" + json.dumps(GOOD) + "\n"))
    assert [i.line for i in res.issues] == [1] * len(res.issues) and res.issues
    assert any(i.field == field and words in i.message for i in res.issues), [str(i) for i in res.issues]
    assert [d.id for d in res.records] == [1]


SITE_RULES = [
    ({"t": 1.0, "sensor": "nope", "az_deg": 1.0}, "sensor", "unknown sensor id 'nope'"),
    ({"t": 1.0, "sensor": "cam1", "az_deg": 1.0, "bbox": [1, 2, 3, 4]}, "az_deg", "does not fit sensor 'cam1' of type 'camera'"),
    ({"t": 1.0, "sensor": "rf1", "az_deg": 1.0, "range_m": 100.0}, "range_m", "does not fit"),
    ({"t": 1.0, "sensor": "rf1", "az_deg": 1.0, "sigma_px": 1.0}, "sigma_px", "does not fit"),
    ({"t": 1.0, "sensor": "ads", "position": [1, 2, 3], "az_deg": 1.0}, "az_deg", "does not fit"),
    ({"t": 1.0, "sensor": "rad1", "az_deg": 1.0, "el_deg": 2.0}, "range_m", "a radar detection needs az_deg, el_deg, range_m"),
    ({"t": 1.0, "sensor": "rad1", "az_deg": 1.0, "range_m": 2.0}, "el_deg", "required field missing"),
    ({"t": 1.0, "sensor": "cam1", "position": [1, 2, 3]}, "bbox", "required field missing"),
    ({"t": 1.0, "sensor": "ac1", "bbox": [1, 2, 3, 4]}, "az_deg", "required field missing"),
    ({"t": 1.0, "sensor": "ads", "az_deg": 3.0}, "position", "needs position or lat, lon, alt_m"),
    ({"t": 1.0, "sensor": "rf1", "az_deg": 1.0, "el_deg": 2.0}, "el_deg", "measures azimuth only"),
    ({"t": 1.0, "sensor": "rf2", "az_deg": 1.0}, "el_deg", "measures elevation"),
]


@pytest.mark.parametrize("obj,field,words", SITE_RULES, ids=[f"{r[1]}:{r[2][:20]}" for r in SITE_RULES])
def test_each_site_dependent_detection_rule(obj, field, words):
    issues = det_issues([obj], site=make_site())
    assert any(i.field == field and words in i.message for i in issues), [str(i) for i in issues]
    # Without a site the same line is structurally fine (or fails only for a structural reason).
    assert not any(words in i.message for i in det_issues([obj]))


def test_site_dependent_rules_accept_what_fits():
    ok = [
        {"t": 1.0, "sensor": "rf1", "az_deg": 1.0},
        {"t": 1.0, "sensor": "rf1", "az_deg": 1.0, "el_deg": 2.0, "sigma_el_deg": 3.0},  # per-detection noise makes el usable
        {"t": 1.0, "sensor": "rf2", "az_deg": 1.0, "el_deg": 2.0},
        {"t": 1.0, "sensor": "rad1", "az_deg": 1.0, "el_deg": 2.0, "range_m": 3.0},
        {"t": 1.0, "sensor": "cam1", "bbox": [0, 0, 0, 0]},
        {"t": 1.0, "sensor": "ads", "lat": 0.0, "lon": 0.0, "alt_m": 0.0, "callsign": "X"},
    ]
    assert det_issues(ok, site=make_site()) == []


def test_adsb_lat_lon_needs_a_site_origin():
    obj = {"t": 1.0, "sensor": "ads", "lat": 0.0, "lon": 0.0, "alt_m": 0.0}
    (issue,) = det_issues([obj], site=make_site(origin=None))
    assert "origin" in issue.message
    assert det_issues([obj], site=make_site()) == []


def test_detection_from_dict_raises_listing_every_issue_and_respects_default_id():
    with pytest.raises(F.FormatError) as e:
        F.detection_from_dict({"t": "x", "sensor": "rf1", "az_deg": 400})
    assert {i.field for i in e.value.issues} == {"t", "az_deg"}
    assert F.detection_from_dict({"t": 0, "sensor": "rf1", "az_deg": 1}, default_id=17).id == 17


# --------------------------------------------------------------------------- site rules


def test_duplicate_sensor_ids_are_reported_at_the_duplicate_with_its_line():
    doc = json.loads(site_text())
    doc["sensors"][4]["id"] = "rf1"
    text = json.dumps(doc, indent=2)
    issues = site_issues(text)
    assert [i.field for i in issues] == ["sensors[4].id"]
    expected_line = 1 + text[: text.index('"id": "rf1"', text.index('"id": "cam1"'))].count("\n")
    assert issues[0].line == expected_line and "duplicate id 'rf1'" in issues[0].message


def test_duplicate_asset_ids_are_reported():
    doc = json.loads(site_text())
    doc["assets"].append({"id": "hq", "position": [1, 2, 3], "radius_m": 5})
    assert [i.field for i in site_issues(doc)] == ["assets[1].id"]


@pytest.mark.parametrize(
    "mutate,field,words",
    [
        (lambda d: d["sensors"][0].pop("sigma_az_deg"), "sensors[0].sigma_az_deg", "required for a sensor of type rf"),
        (lambda d: d["sensors"][4].pop("sigma_range_m"), "sensors[4].sigma_range_m", "radar"),
        (lambda d: d["sensors"][3].pop("intrinsics"), "sensors[3].intrinsics", "camera"),
        (lambda d: d["sensors"][3].pop("sigma_px"), "sensors[3].sigma_px", "camera"),
        (lambda d: d["sensors"][3].pop("orientation_deg"), "sensors[3].orientation_deg", "camera"),
        (lambda d: d["sensors"][5].pop("sigma_pos_m"), "sensors[5].sigma_pos_m", "adsb"),
        (lambda d: d["sensors"][0].update(type="lidar"), "sensors[0].type", "one of rf, acoustic"),
        (lambda d: d["sensors"][0].update(sigma_az_deg=0), "sensors[0].sigma_az_deg", "> 0"),
        (lambda d: d["sensors"][0].update(sigma_az_deg="2"), "sensors[0].sigma_az_deg", "expected a number"),
        (lambda d: d["sensors"][0].update(p_detect=1.5), "sensors[0].p_detect", "<= 1"),
        (lambda d: d["sensors"][0].update(clutter_per_scan=-1), "sensors[0].clutter_per_scan", ">= 0"),
        (lambda d: d["sensors"][0].update(position=[1, 2]), "sensors[0].position", "array of 3"),
        (lambda d: d["sensors"][0].pop("id"), "sensors[0].id", "required field missing"),
        (lambda d: d["sensors"][3]["intrinsics"].update(width=1920.5), "sensors[3].intrinsics.width", "integer"),
        (lambda d: d["sensors"][3]["intrinsics"].update(fx=-1), "sensors[3].intrinsics.fx", "> 0"),
        (lambda d: d["sensors"][3]["intrinsics"].update(distortion=[0, 0]), "sensors[3].intrinsics.distortion", "array of 5"),
        (lambda d: d["sensors"][3]["orientation_deg"].update(yaw=360), "sensors[3].orientation_deg.yaw", "< 360"),
        (lambda d: d["sensors"][3]["orientation_deg"].update(pitch=-95), "sensors[3].orientation_deg.pitch", ">= -90"),
        (lambda d: d["origin"].update(lat=100), "origin.lat", "<= 90"),
        (lambda d: d["origin"].pop("alt"), "origin.alt", "required field missing"),
        (lambda d: d["assets"][0].update(radius_m=0), "assets[0].radius_m", "> 0"),
        (lambda d: d.pop("sensors"), "sensors", "required field missing"),
        (lambda d: d.update(sensors={}), "sensors", "expected an array"),
    ],
)
def test_each_site_rule_names_the_json_path(mutate, field, words):
    doc = json.loads(site_text())
    mutate(doc)
    issues = site_issues(doc)
    assert any(i.field == field and words in i.message for i in issues), [str(i) for i in issues]
    with pytest.raises(F.FormatError):
        F.site_from_dict(doc)


def test_every_missing_camera_field_is_named():
    doc = json.loads(site_text())
    for k in ("intrinsics", "sigma_px", "orientation_deg"):
        doc["sensors"][3].pop(k)
    fields = sorted(i.field for i in site_issues(doc))
    assert fields == ["sensors[3].intrinsics", "sensors[3].orientation_deg", "sensors[3].sigma_px"]


def test_site_nan_is_reported_with_path_and_line_and_all_issues_are_listed_together():
    text = site_text().replace('"sigma_px": 2.5', '"sigma_px": NaN').replace('"radius_m": 150.0', '"radius_m": -1')
    with pytest.raises(F.FormatError) as e:
        F.read_site(io.StringIO(text))
    got = {(i.field, i.line) for i in e.value.issues}
    lines = text.splitlines()
    nan_line = next(k for k, s in enumerate(lines, 1) if "NaN" in s)
    radius_line = next(k for k, s in enumerate(lines, 1) if '"radius_m": -1' in s)
    assert got == {("sensors[3].sigma_px", nan_line), ("assets[0].radius_m", radius_line)}
    assert "sensors[3].sigma_px: expected a finite number, got NaN" in str(e.value)


def test_site_line_numbers_survive_strings_full_of_json_punctuation():
    doc = json.loads(site_text())
    doc["sensors"][0]["note"] = 'a "quoted" }], {[ string\nwith an escaped newline'
    doc["sensors"][1]["tags"] = [{"k": "]"}, [], {}, None, True, -1.5e-3]
    doc["sensors"][2]["sigma_az_deg"] = -3
    text = json.dumps(doc, indent=1)
    (issue,) = site_issues(text)
    line = next(k for k, s in enumerate(text.splitlines(), 1) if '"sigma_az_deg": -3' in s)
    assert (issue.field, issue.line) == ("sensors[2].sigma_az_deg", line)


def test_malformed_site_json_reports_its_line():
    text = site_text().splitlines()
    text[6] = text[6] + " oops"
    (issue,) = site_issues("\n".join(text))
    assert issue.field == "json" and issue.line == 7 and "malformed JSON" in issue.message


def test_repeated_key_in_site_is_reported():
    text = site_text().replace('"sigma_px": 2.5', '"sigma_px": 2.5, "sigma_px": 3.0')
    (issue,) = site_issues(text)
    assert issue.field == "sensors[3].sigma_px" and "more than once" in issue.message


# ---------------------------------------------------------------- truth / tracks / assessments


def truth_line(**kw):
    d = {"t": 0.0, "id": "d1", "position": [0, 0, 10], "velocity": [1, 0, 0]}
    d.update(kw)
    return json.dumps(d)


@pytest.mark.parametrize(
    "line,field,words",
    [
        (truth_line(kind="plane"), "kind", "one of drone, aircraft, bird"),
        (truth_line(formation="blob"), "formation", "one of column"),
        (truth_line(collective_intent="party"), "collective_intent", "one of reconnaissance"),
        (truth_line(velocity=[1, 0]), "velocity", "array of 3"),
        (truth_line(position=[0, "0", 1]), "position[1]", "finite number"),
        (json.dumps({"t": 0.0, "id": "d1", "position": [0, 0, 0]}), "velocity", "required field missing"),
        (truth_line(id=None), "id", "expected an id"),
    ],
)
def test_truth_rules(line, field, words):
    (issue,) = F.read_truth(io.StringIO(line)).issues
    assert issue.field == field and words in issue.message, str(issue)


def track_line(**kw):
    d = {"t": 0.0, "track": 1, "status": "confirmed", "position": [0, 0, 0], "velocity": [0, 0, 0],
         "covariance": [list(r) for r in spd_covariance()], "detections": [1, "a"], "sensors": ["rf1"]}
    d.update(kw)
    return json.dumps(d)


def asym_cov():
    P = [list(r) for r in spd_covariance()]
    P[0][3] += 1e-3
    return P


def indefinite_cov():
    P = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, -1e-3])
    return P.tolist()


@pytest.mark.parametrize(
    "line,field,words",
    [
        (track_line(status="alive"), "status", "one of tentative, confirmed, deleted"),
        (track_line(covariance=asym_cov()), "covariance", "symmetric"),
        (track_line(covariance=indefinite_cov()), "covariance", "positive semi-definite"),
        (track_line(covariance=[[1.0] * 6] * 5), "covariance", "6x6"),
        (track_line(covariance=[[1.0] * 6] * 5 + [[1.0] * 5]), "covariance[5]", "array of 6 finite numbers"),
        (track_line(covariance=[[1.0] * 6] * 5 + [[1.0] * 5 + [None]]), "covariance[5][5]", "finite number"),
        (track_line(detections=[1.5]), "detections[0]", "expected an id"),
        (track_line(sensors=[3]), "sensors[0]", "non-empty string"),
        (track_line(position=[0, 0, float("nan")]), "position[2]", "finite"),
    ],
)
def test_track_rules(line, field, words):
    (issue,) = F.read_tracks(io.StringIO(line)).issues
    assert issue.field == field and words in issue.message, str(issue)


def test_covariance_symmetry_tolerance_admits_round_off_only():
    P = np.array(spd_covariance())
    noisy = P.copy()
    noisy[0, 3] *= 1 + 1e-15  # float round-off of an unsymmetrised update
    assert F.read_tracks(io.StringIO(track_line(covariance=noisy.tolist()))).issues == []
    noisy[0, 3] += F.tracks.SYMMETRY_RTOL * np.abs(P).max() * 10
    assert F.read_tracks(io.StringIO(track_line(covariance=noisy.tolist()))).issues[0].field == "covariance"


def test_track_sensor_ids_are_checked_against_a_site():
    (issue,) = F.read_tracks(io.StringIO(track_line(sensors=["rf1", "zz"])), site=make_site()).issues
    assert issue.field == "sensors[1]" and "unknown sensor id 'zz'" in issue.message


def assessment_line(**kw):
    d = {"t": 0.0, "track": 1, "threat": 0.5, "alert": "HIGH", "evidence": {"rf": 0.1, "acoustic": None, "visual": 1, "context": 0},
         "intent": {"class": "A", "probs": {"A": 0.75, "B": 0.25}}, "forecast": {"30": [1, 2, 3]}, "swarm": None}
    d.update(kw)
    return json.dumps(d)


@pytest.mark.parametrize(
    "line,field,words",
    [
        (assessment_line(threat=1.2), "threat", "[0, 1]"),
        (assessment_line(alert="RED"), "alert", "one of BASELINE, ELEVATED, HIGH, CRITICAL, SWARM_CRITICAL"),
        (assessment_line(evidence={"rf": 0.1, "acoustic": None, "visual": 1}), "evidence.context", "null when the modality is missing"),
        (assessment_line(evidence={"rf": 1.1, "acoustic": None, "visual": 1, "context": 0}), "evidence.rf", "[0, 1]"),
        (assessment_line(evidence={"rf": "0.1", "acoustic": None, "visual": 1, "context": 0}), "evidence.rf", "string"),
        (assessment_line(intent={"class": "A", "probs": {"A": 0.7, "B": 0.25}}), "intent.probs", "summing to 1"),
        (assessment_line(intent={"class": "C", "probs": {"A": 0.75, "B": 0.25}}), "intent.class", "one of the classes in probs"),
        (assessment_line(intent={"probs": {"A": 1.0}}), "intent.class", "required field missing"),
        (assessment_line(intent={"class": "A", "probs": {"A": 1.5, "B": -0.5}}), "intent.probs.A", "[0, 1]"),
        (assessment_line(forecast={"soon": [1, 2, 3]}), "forecast.soon", "horizon in seconds"),
        (assessment_line(forecast={"30": [1, 2]}), "forecast.30", "array of 3"),
        (assessment_line(swarm={"id": "s", "formation": "wedge"}), "swarm.members", "required field missing"),
        (assessment_line(swarm={"id": "s", "members": [1], "formation": "blob"}), "swarm.formation", "one of column"),
        (assessment_line(swarm={"id": "s", "members": [1], "time_to_target_s": -1}), "swarm.time_to_target_s", ">= 0"),
        (assessment_line(swarm=[1]), "swarm", "expected an object or null"),
    ],
)
def test_assessment_rules(line, field, words):
    issues = F.read_assessments(io.StringIO(line)).issues
    assert any(i.field == field and words in i.message for i in issues), [str(i) for i in issues]


# ---------------------------------------------------------------------------- schemas


@pytest.mark.parametrize("name", ["site", "detection", "truth", "track", "assessment"])
def test_shipped_schemas_are_valid_draft_2020_12(name):
    import jsonschema

    schema = F.load_schema(name)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    jsonschema.Draft202012Validator.check_schema(schema)


def test_schemas_accept_everything_the_writers_write():
    v = {n: F.schema_validator(n) for n in ("site", "detection", "truth", "track", "assessment")}
    assert list(v["site"].iter_errors(json.loads(site_text()))) == []
    for det in all_kinds_of_detection():
        assert list(v["detection"].iter_errors(F.detection_to_dict(det))) == []
    for line in (truth_line(kind="drone", swarm="s1"), track_line(), assessment_line()):
        name = "truth" if '"id"' in line else ("track" if "covariance" in line else "assessment")
        assert list(v[name].iter_errors(json.loads(line))) == [], name


# Python-only rules (a schema cannot say them): finiteness, repeated keys, bbox ordering.
PYTHON_ONLY = ("finite", "more than once", "u_min <= u_max", "v_min <= v_max")
SCHEMA_RULES = [r for r in DETECTION_RULES if r[1] != "json" and not any(w in r[2] for w in PYTHON_ONLY)]


@pytest.mark.parametrize("line,field,words", SCHEMA_RULES, ids=[f"{r[1]}:{r[2]}" for r in SCHEMA_RULES])
def test_detection_schema_rejects_what_the_python_checks_reject(line, field, words):
    obj = json.loads(line)
    assert list(F.schema_validator("detection").iter_errors(obj)), f"schema accepts {line}"


def test_truth_track_assessment_schemas_reject_python_rejects_where_expressible():
    cases = {
        "truth": [truth_line(kind="plane"), truth_line(velocity=[1, 0]), truth_line(id=None)],
        "track": [track_line(status="alive"), track_line(covariance=[[1.0] * 6] * 5), track_line(sensors=[3])],
        "assessment": [assessment_line(threat=1.2), assessment_line(alert="RED"),
                       assessment_line(evidence={"rf": 0.1, "acoustic": None, "visual": 1}),
                       assessment_line(forecast={"soon": [1, 2, 3]}), assessment_line(swarm={"id": "s"})],
    }
    for name, lines in cases.items():
        for line in lines:
            assert list(F.schema_validator(name).iter_errors(json.loads(line))), f"{name} schema accepts {line}"


# ------------------------------------------------------------------------------ speed


def test_hundred_thousand_detection_lines_write_and_read_in_a_few_seconds(tmp_path):
    n = 100_000
    dets = [Detection(t=0.1 * i, sensor="rf2", id=i, az_deg=(7.3 * i) % 360.0, el_deg=5.0, confidence=0.8) for i in range(n)]
    p = tmp_path / "detections.jsonl"
    t0 = time.perf_counter()
    F.write_detections(p, dets)
    t1 = time.perf_counter()
    res = F.read_detections(p, site=make_site())
    t2 = time.perf_counter()
    assert len(res.records) == n and res.issues == [] and res.records[-1] == dets[-1]
    # The budget of the task ("a few seconds"); measured ~0.6 s write + ~2 s read on the 2-core dev box.
    assert t1 - t0 < 5.0 and t2 - t1 < 10.0, (t1 - t0, t2 - t1)


# ------------------------------------------------------------------------------ config


def test_config_yaml_and_json_merge_over_defaults(tmp_path):
    defaults = {"tracker": {"gate_probability": 0.99, "max_misses": 3, "model": "cv"}, "seed": 0, "extra": None}
    (tmp_path / "c.yaml").write_text("tracker:\n  max_misses: 5\n  gate_probability: 1\nseed: 7\nextra: [1, 2]\n")
    (tmp_path / "c.json").write_text('{"tracker": {"model": "ca"}}')
    y = load_config(tmp_path / "c.yaml", defaults)
    assert y == {"tracker": {"gate_probability": 1.0, "max_misses": 5, "model": "cv"}, "seed": 7, "extra": [1, 2]}
    assert type(y["tracker"]["gate_probability"]) is float
    assert load_config(tmp_path / "c.json", defaults)["tracker"]["model"] == "ca"
    assert defaults["tracker"]["max_misses"] == 3  # defaults untouched


def test_config_errors_name_file_line_and_key(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("tracker:\n  max_misess: 5\n  gate_probability: high\nseed: 1.5\n")
    defaults = {"tracker": {"gate_probability": 0.99, "max_misses": 3}, "seed": 0}
    with pytest.raises(ConfigError) as e:
        load_config(p, defaults)
    got = [(i.line, i.field) for i in e.value.issues]
    assert got == [(2, "tracker.max_misess"), (3, "tracker.gate_probability"), (4, "seed")]
    assert "did you mean 'max_misses'" in e.value.issues[0].message
    assert str(e.value.issues[2]) == f"{p}:4: seed: expected an integer, got a number 1.5"


@pytest.mark.parametrize(
    "name,text,field,line",
    [
        ("dup.yaml", "a: 1\nb: 2\na: 3\n", "yaml", 3),
        ("nan.yaml", "a:\n  b: .nan\n", "a.b", 2),
        ("list.yaml", "- 1\n- 2\n", "config", 1),
        ("broken.yaml", "a: [1, 2\n", "yaml", 2),
        ("broken.json", '{"a": 1,\n "b": }', "json", 2),
        ("nan.json", '{"a": {"b": Infinity}}', "a.b", 1),
    ],
)
def test_config_files_that_cannot_be_used_are_refused_with_their_line(tmp_path, name, text, field, line):
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_config(p)
    (issue,) = e.value.issues
    assert (issue.field, issue.line) == (field, line), str(issue)


def test_merge_config_rejects_a_scalar_where_a_mapping_belongs():
    with pytest.raises(ConfigError) as e:
        merge_config({"tracker": {"a": 1}}, {"tracker": 3}, source="cfg")
    assert str(e.value.issues[0]) == "cfg:1: tracker: expected a mapping, got an integer 3"


def test_every_example_in_docs_formats_md_is_valid():
    import pathlib
    import re

    text = (pathlib.Path(__file__).resolve().parents[1] / "docs" / "formats.md").read_text(encoding="utf-8")
    site_block, *line_blocks = re.findall(r"```json\n(.*?)```", text, re.DOTALL)
    site = F.read_site(io.StringIO(site_block))
    readers = [
        lambda s: F.read_detections(s, site=site),
        F.read_truth,
        lambda s: F.read_tracks(s, site=site),
        F.read_assessments,
    ]
    assert len(line_blocks) == len(readers)
    for block, read in zip(line_blocks, readers):
        res = read(io.StringIO(block))
        assert res.issues == [] and len(res.records) == block.strip().count("\n") + 1


def _finite(lo=None, hi=None, **kw):
    from hypothesis import strategies as st

    return st.floats(min_value=lo, max_value=hi, allow_nan=False, allow_infinity=False, **kw)


def test_any_valid_detection_round_trips_bit_exactly():
    from hypothesis import given, settings
    from hypothesis import strategies as st

    az = _finite(0.0, 360.0, exclude_max=True)
    el = _finite(-90.0, 90.0)

    @settings(max_examples=200, deadline=None)
    @given(t=_finite(), az=az, el=el, rng=_finite(0.0, 1e7, exclude_min=True), conf=_finite(0.0, 1.0),
           ident=st.one_of(st.integers(), st.text(min_size=1, max_size=8)),
           extra=st.dictionaries(st.text(min_size=1, max_size=5).filter(lambda k: k not in F.detections.KNOWN),
                                 st.one_of(st.none(), st.integers(), _finite(), st.text(max_size=5)), max_size=3))
    def check(t, az, el, rng, conf, ident, extra):
        det = Detection(t=t, sensor="rad1", id=ident, confidence=conf, az_deg=az, el_deg=el, range_m=rng, extra=extra)
        buf = io.StringIO()
        F.write_detections(buf, [det])
        res = F.read_detections(io.StringIO(buf.getvalue()), site=make_site())
        assert res.issues == []
        (back,) = res.records
        assert back == det and back.extra == extra
        assert math.copysign(1.0, back.t) == math.copysign(1.0, t)  # even the sign of -0.0 survives

    check()
