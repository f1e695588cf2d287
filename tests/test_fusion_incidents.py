"""The incidents file: every bad line, duplicate and contradiction reported with file and line."""
import io
import json

from droneshield.fusion.incidents import incidents_to_arrays, read_incidents

GOOD = {"evidence": {"rf": 0.8, "acoustic": None, "visual": 0.6, "context": 0.3}, "outcome": 1, "track": 4, "t": 10.0}


def _file(rows, name="incidents.jsonl"):
    f = io.StringIO("\n".join(r if isinstance(r, str) else json.dumps(r) for r in rows) + "\n")
    f.name = name
    return f


def test_clean_file_reads_with_missing_modalities_kept_as_missing():
    res = read_incidents(_file([GOOD, {**GOOD, "track": 5, "outcome": 0}]))
    assert res.issues == [] and len(res.records) == 2
    _, avail, y = incidents_to_arrays(res.records)
    assert avail.tolist()[0] == [True, False, True, True]
    assert y.tolist() == [1.0, 0.0]


def test_bad_values_are_reported_by_line_and_field_and_the_rest_is_read():
    rows = [
        GOOD,
        {**GOOD, "track": 6, "evidence": {**GOOD["evidence"], "rf": 1.4}},
        '{"evidence": {"rf": NaN, "acoustic": 0.1, "visual": 0.1, "context": 0.1}, "outcome": 0}',
        {**GOOD, "track": 7, "outcome": 2},
        "{not json",
        {**GOOD, "track": 8, "evidence": {"rf": 0.1, "visual": 0.1, "context": 0.1}},
        {**GOOD, "track": 9},
    ]
    res = read_incidents(_file(rows))
    got = {(i.line, i.field) for i in res.issues}
    assert got == {(2, "evidence.rf"), (3, "<line>"), (4, "outcome"), (5, "<line>"), (6, "evidence.acoustic")}
    assert all(str(i).startswith(f"incidents.jsonl:{i.line}: ") for i in res.issues)
    assert [r.track for r in res.records] == [4, 9]


def test_duplicates_are_dropped_and_contradictions_drop_the_whole_group():
    rows = [GOOD, dict(GOOD), {**GOOD, "track": 2}, {**GOOD, "track": 2, "outcome": 0}, {**GOOD, "track": 3}]
    res = read_incidents(_file(rows))
    msgs = {i.line: i.message for i in res.issues}
    assert "duplicate of line 1" in msgs[2]
    assert "contradictory" in msgs[3] and "contradictory" in msgs[4] and "3, 4" in msgs[3]
    assert [r.line for r in res.records] == [1, 5]
