"""The fused threat score, paper Eq. 2, with missing modalities made explicit.

.. math::

    T = \\alpha R + \\beta A + \\gamma V + \\delta C_{context},
    \\qquad \\alpha + \\beta + \\gamma + \\delta = 1            \\quad (2)

A modality that no sensor could observe (the camera at night, RF against a
frequency-hopping or silent link) carries *no* evidence; reading it as zero
would punish a drone for the site's blind spot. We therefore renormalise the
weights over the available components ``k \\in S``:

.. math::

    T = \\frac{\\sum_{k \\in S} w_k e_k}{\\sum_{k \\in S} w_k}

which is Eq. 2 exactly when every modality is available. The output always
states which components the score was renormalised over. When nothing at all is
available the score is 0 and ``available`` is empty (said, never hidden).

Evidence values are probabilities in [0, 1]; anything else (NaN, inf, outside
the interval) is rejected with :class:`EvidenceError` naming the component.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "COMPONENTS",
    "PAPER_WEIGHTS",
    "EvidenceError",
    "FusedScore",
    "FusionWeights",
    "check_evidence",
    "evidence_arrays",
    "fuse",
    "fuse_arrays",
]

#: Evidence components in the order of Eq. 2 (R, A, V, C).
COMPONENTS: tuple[str, ...] = ("rf", "acoustic", "visual", "context")


class EvidenceError(ValueError):
    """An evidence value is not a probability (NaN, inf, outside [0, 1]) or is malformed."""


@dataclass(frozen=True)
class FusionWeights:
    """Weights (alpha, beta, gamma, delta) of Eq. 2 on the probability simplex."""

    rf: float
    acoustic: float
    visual: float
    context: float

    def __post_init__(self):
        w = self.array
        if not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError(f"fusion weights must be finite and >= 0, got {self.as_dict()}")
        if abs(float(w.sum()) - 1.0) > 1e-6:
            raise ValueError(f"fusion weights must sum to 1 (Eq. 2), got sum {float(w.sum()):.6f}")

    @property
    def array(self) -> np.ndarray:
        """The weights as a (4,) array in :data:`COMPONENTS` order."""
        return np.array([self.rf, self.acoustic, self.visual, self.context], dtype=float)

    @classmethod
    def from_array(cls, w: Sequence[float], normalise: bool = False) -> FusionWeights:
        w = np.asarray(w, dtype=float)
        if w.shape != (4,):
            raise ValueError(f"fusion weights need 4 components {COMPONENTS}, got shape {w.shape}")
        if normalise:
            w = w / w.sum()
        return cls(*(float(v) for v in w))

    @classmethod
    def from_mapping(cls, m: Mapping[str, float]) -> FusionWeights:
        missing = [k for k in COMPONENTS if k not in m]
        if missing:
            raise ValueError(f"fusion weights lack component(s) {missing}")
        return cls(*(float(m[k]) for k in COMPONENTS))

    def as_dict(self) -> dict:
        return {k: float(v) for k, v in zip(COMPONENTS, self.array)}


#: The paper's initial weights (Section IV-D): alpha=0.35, beta=0.25, gamma=0.30, delta=0.10.
PAPER_WEIGHTS = FusionWeights(0.35, 0.25, 0.30, 0.10)


@dataclass(frozen=True)
class FusedScore:
    """Result of Eq. 2: ``threat`` in [0, 1] and the components it used."""

    threat: float
    available: tuple[str, ...]
    effective_weights: Mapping[str, float]

    @property
    def renormalised(self) -> bool:
        return len(self.available) < len(COMPONENTS)


def check_evidence(evidence: Mapping[str, float | None], where: str = "evidence") -> dict:
    """Validate an evidence mapping {rf, acoustic, visual, context} -> value in [0, 1] or None.

    ``None`` means *missing* (no sensor could observe it). Raises
    :class:`EvidenceError` naming every bad component. Returns a clean dict.
    """
    if not isinstance(evidence, Mapping):
        raise EvidenceError(f"{where}: expected an object with keys {list(COMPONENTS)}, got {type(evidence).__name__}")
    problems, out = [], {}
    unknown = sorted(set(evidence) - set(COMPONENTS))
    if unknown:
        problems.append(f"{where}: unknown component(s) {unknown} (expected {list(COMPONENTS)})")
    for k in COMPONENTS:
        v = evidence.get(k)
        if v is None:
            out[k] = None
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
            problems.append(f"{where}.{k}: expected a number in [0, 1] or null, got {v!r}")
            continue
        v = float(v)
        if not math.isfinite(v):
            problems.append(f"{where}.{k}: not finite ({v!r}); use null for a missing modality")
        elif not 0.0 <= v <= 1.0:
            problems.append(f"{where}.{k}: {v!r} outside [0, 1]")
        else:
            out[k] = v
    if problems:
        raise EvidenceError("; ".join(problems))
    return out


def evidence_arrays(rows: Sequence[Mapping[str, float | None]]) -> tuple[np.ndarray, np.ndarray]:
    """Validated evidence rows -> ``(values (n, 4), available (n, 4) bool)``.

    Missing components get value 0 and ``available`` False.
    """
    n = len(rows)
    values = np.zeros((n, 4))
    avail = np.zeros((n, 4), dtype=bool)
    for i, row in enumerate(rows):
        clean = check_evidence(row, where=f"row {i}")
        for j, k in enumerate(COMPONENTS):
            if clean[k] is not None:
                values[i, j] = clean[k]
                avail[i, j] = True
    return values, avail


def fuse_arrays(values: np.ndarray, available: np.ndarray, weights) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised Eq. 2 with renormalisation over available components.

    ``values`` (n, 4) in [0, 1] (entries where ``available`` is False are
    ignored), ``available`` (n, 4) bool, ``weights`` a :class:`FusionWeights`
    or (4,) / (m, 4) array on the simplex (m weight vectors broadcast against
    n rows when m == n or m == 1). Returns ``(threat (n,), weight_mass (n,))``;
    ``weight_mass`` is sum of the weights of the available components (0 ->
    nothing available, threat 0).
    """
    w = weights.array if isinstance(weights, FusionWeights) else np.asarray(weights, dtype=float)
    v = np.where(available, np.asarray(values, dtype=float), 0.0)
    bad = available & ~((v >= 0.0) & (v <= 1.0))
    if np.any(bad):
        i, j = np.argwhere(bad)[0]
        raise EvidenceError(f"row {i}: {COMPONENTS[j]} = {values[i, j]!r} is not in [0, 1]")
    a = available.astype(float)
    mass = np.sum(a * w, axis=-1)
    num = np.sum(v * w, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        threat = np.where(mass > 0, num / np.where(mass > 0, mass, 1.0), 0.0)
    return np.clip(threat, 0.0, 1.0), mass


def fuse(evidence: Mapping[str, float | None], weights: FusionWeights = PAPER_WEIGHTS) -> FusedScore:
    """Eq. 2 for one evidence mapping; ``None`` components are missing and renormalised away."""
    clean = check_evidence(evidence)
    avail = tuple(k for k in COMPONENTS if clean[k] is not None)
    w = weights.as_dict()
    mass = sum(w[k] for k in avail)
    if mass <= 0:
        return FusedScore(0.0, (), {k: 0.0 for k in COMPONENTS})
    threat = sum(w[k] * clean[k] for k in avail) / mass
    eff = {k: (w[k] / mass if k in avail else 0.0) for k in COMPONENTS}
    return FusedScore(float(min(1.0, max(0.0, threat))), avail, eff)
