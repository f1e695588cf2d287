"""Eq. 2 and the explicit handling of missing modalities."""
import math

import numpy as np
import pytest
from droneshield.fusion.score import (
    PAPER_WEIGHTS,
    EvidenceError,
    FusionWeights,
    check_evidence,
    fuse,
    fuse_arrays,
)


def test_complete_evidence_is_exactly_eq2_with_paper_weights():
    ev = {"rf": 0.8, "acoustic": 0.6, "visual": 0.9, "context": 0.2}
    s = fuse(ev)
    assert s.threat == pytest.approx(0.35 * 0.8 + 0.25 * 0.6 + 0.30 * 0.9 + 0.10 * 0.2, abs=1e-12)
    assert s.available == ("rf", "acoustic", "visual", "context")
    assert not s.renormalised


def test_missing_modality_is_renormalised_away_not_read_as_zero():
    # Night: camera missing. T = (0.35 R + 0.25 A + 0.10 C) / 0.70.
    s = fuse({"rf": 0.9, "acoustic": 0.8, "visual": None, "context": 0.5})
    assert s.threat == pytest.approx((0.35 * 0.9 + 0.25 * 0.8 + 0.10 * 0.5) / 0.70, abs=1e-12)
    assert "visual" not in s.available and s.renormalised
    assert s.effective_weights["visual"] == 0.0
    assert sum(s.effective_weights.values()) == pytest.approx(1.0)
    # Reading the missing camera as zero evidence would have given a lower score.
    assert s.threat > fuse({"rf": 0.9, "acoustic": 0.8, "visual": 0.0, "context": 0.5}).threat


def test_nothing_available_gives_zero_and_says_so():
    s = fuse({"rf": None, "acoustic": None, "visual": None, "context": None})
    assert s.threat == 0.0 and s.available == ()


@pytest.mark.parametrize("bad", [1.2, -0.1, float("nan"), float("inf"), "0.5", True])
def test_evidence_outside_unit_interval_or_not_a_number_is_a_clear_error(bad):
    with pytest.raises(EvidenceError, match="rf"):
        check_evidence({"rf": bad, "acoustic": 0.5, "visual": 0.5, "context": 0.5})


def test_unknown_component_is_reported():
    with pytest.raises(EvidenceError, match="unknown component"):
        check_evidence({"rf": 0.1, "radar": 0.5})


def test_vectorised_fusion_matches_scalar_fusion_row_by_row():
    rng = np.random.default_rng(3)
    values = rng.random((200, 4))
    avail = rng.random((200, 4)) > 0.3
    t, mass = fuse_arrays(values, avail, PAPER_WEIGHTS)
    for i in range(200):
        ev = {k: (float(values[i, j]) if avail[i, j] else None) for j, k in enumerate(("rf", "acoustic", "visual", "context"))}
        assert t[i] == pytest.approx(fuse(ev).threat, abs=1e-12)
        assert mass[i] == pytest.approx(float(np.sum(PAPER_WEIGHTS.array * avail[i])), abs=1e-12)


def test_weights_must_lie_on_the_simplex():
    with pytest.raises(ValueError, match="sum to 1"):
        FusionWeights(0.5, 0.5, 0.5, 0.0)
    with pytest.raises(ValueError, match=">= 0"):
        FusionWeights(1.2, -0.2, 0.0, 0.0)
    assert math.isclose(sum(PAPER_WEIGHTS.as_dict().values()), 1.0)
