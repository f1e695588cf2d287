"""Gating and data association for one sensor scan.

Frame and units: everything here works in a sensor's measurement space
(angles in radians, ranges and positions in metres, pixels) on arrays; no
track objects.

Pipeline (run by :class:`droneshield.tracking.Tracker` for each scan):

1. **Coarse spatial gate** (:func:`coarse_gate_pairs`): a k-d tree over the
   scan's detections in measurement space (scaled by the sensor sigmas, angles
   wrapped). Each track queries a ball that contains its chi-square ellipse,
   so the number of candidate pairs, and the cost, grows about linearly with
   the number of tracks and detections instead of as their product.
2. **Chi-square gate**: a pair is kept when its normalised innovation squared
   :math:`y^T S^{-1} y \\le \\chi^2_{d}(P_G)` (``gate_probability``).
3. **Association** (an :class:`Associator`) on the gated sparse problem.

Association scores: a pair's log-likelihood ratio against "track missed,
detection is clutter" is

.. math::  \\ell_{ij} = \\ln P_{D,i} + \\ln \\mathcal N(y_{ij}; 0, S_{ij})
           - \\ln \\lambda_j - \\ln(1 - P_{D,i})

(:math:`\\lambda_j` the false-alarm density at detection j). GNN maximises
the sum of :math:`\\ell` over a one-to-one assignment (pairs with
:math:`\\ell \\le 0` are never worth taking); JPDA turns the joint events of a
cluster into marginal association probabilities :math:`\\beta_{ij}`.
Both work per connected cluster of the gated bipartite graph.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Protocol

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from scipy.stats import chi2

from .config import register

__all__ = [
    "GNN",
    "JPDA",
    "Assignment",
    "AssociationProblem",
    "Associator",
    "association_marginals_bp",
    "chi2_gate",
    "clusters",
    "coarse_gate_pairs",
    "pair_llr",
]


@lru_cache(maxsize=64)
def chi2_gate(dim: int, probability: float) -> float:
    """Chi-square gate threshold for a ``dim``-dimensional innovation at ``probability``."""
    return float(chi2.ppf(probability, dim))


@dataclass(frozen=True)
class AssociationProblem:
    """The gated association problem of one scan.

    ``pair_track`` / ``pair_det`` (k,) index the tracks (0..n_tracks-1) and
    detections (0..n_detections-1) of the k gated pairs; ``log_lik`` (k,) is
    :math:`\\ln\\mathcal N(y; 0, S)` and ``nis`` (k,) :math:`y^T S^{-1} y` of
    each pair (measurement units: radians, metres, pixels); ``log_pd``
    (n_tracks,) the log detection probability of each track by this sensor
    and ``log_clutter`` (n_detections,) the log false-alarm density at each
    detection. ``track_positions`` (n_tracks, 3) are the predicted ENU
    positions (m), for associators that want geometry.
    """

    n_tracks: int
    n_detections: int
    pair_track: np.ndarray
    pair_det: np.ndarray
    log_lik: np.ndarray
    nis: np.ndarray
    log_pd: np.ndarray
    log_clutter: np.ndarray
    track_positions: np.ndarray | None = None

    @property
    def llr(self) -> np.ndarray:
        """Per-pair log-likelihood ratio against miss + clutter (see module docstring)."""
        return pair_llr(self)


@dataclass(frozen=True)
class Assignment:
    """Result of association: pairs (``track``, ``det``) with ``weight`` in (0, 1].

    GNN gives weight 1 for each chosen pair. JPDA gives every gated pair its
    marginal probability; a track's miss probability is one minus the sum of
    its weights. A detection in no pair is unassociated (initiation may use it).
    """

    track: np.ndarray
    det: np.ndarray
    weight: np.ndarray

    @classmethod
    def empty(cls) -> Assignment:
        z = np.zeros(0, dtype=np.int64)
        return cls(z, z.copy(), np.zeros(0))

    def associated_detections(self, n_detections: int, min_weight: float = 0.0) -> np.ndarray:
        """Boolean (n_detections,) of detections used (weight > ``min_weight``)."""
        used = np.zeros(n_detections, dtype=bool)
        used[self.det[self.weight > min_weight]] = True
        return used

    def held_detections(self, n_detections: int) -> np.ndarray:
        """Boolean (n_detections,) of detections the tracks more likely hold than not: their
        weights sum to at least one half (under GNN, the chosen ones)."""
        return np.bincount(self.det, weights=self.weight, minlength=n_detections) >= 0.5


class Associator(Protocol):
    """Chooses which gated detections update which tracks in one scan."""

    def associate(self, problem: AssociationProblem) -> Assignment:
        """Return the :class:`Assignment` for ``problem`` (indices into its tracks/detections)."""
        ...


def pair_llr(problem: AssociationProblem) -> np.ndarray:
    """:math:`\\ell_{ij}` of every gated pair (natural log)."""
    pd = np.exp(problem.log_pd[problem.pair_track])
    log_miss = np.log(np.clip(1.0 - pd, 1e-12, None))
    return problem.log_pd[problem.pair_track] + problem.log_lik - problem.log_clutter[problem.pair_det] - log_miss


def _leave_one_out_sum(a: np.ndarray, axis: int) -> np.ndarray:
    """Sum over ``axis`` of every entry but the one in place, for non-negative 2-D ``a``.

    ``a.sum() - a`` cancels catastrophically only at an entry that dominates its line (the
    usual case for a likelihood ratio): there the sum of the others is taken directly, with
    that entry zeroed. Elsewhere the total exceeds the entry by at least the line's largest,
    so the subtraction keeps full relative precision."""
    total = a.sum(axis=axis, keepdims=True)
    out = total - a
    top = np.argmax(a, axis=axis)
    if axis == 1:
        rows = np.arange(a.shape[0])
        b = a.copy()
        b[rows, top] = 0.0
        out[rows, top] = b.sum(axis=1)
    else:
        cols = np.arange(a.shape[1])
        b = a.copy()
        b[top, cols] = 0.0
        out[top, cols] = b.sum(axis=0)
    return out


def association_marginals_bp(ratio, tol: float = 1e-10, max_iter: int = 500, messages=None):
    r"""Marginal association probabilities under the one-to-one constraint, by belief propagation.

    ``ratio`` (m, k), non-negative: :math:`\psi_{ij}`, the likelihood ratio of
    "target i made measurement j" against "target i missed, measurement j came
    from elsewhere" (:math:`e^{\ell_{ij}}`; 0 outside the gate). The exact
    marginals sum over every joint event (each target at most one measurement,
    each measurement at most one target) -- a matrix permanent. Williams & Lau's
    loopy belief propagation on the bipartite graph (IEEE T-AES 50(4), 2014)
    passes, with :math:`\nu_{ji}` initialised to 1,

    .. math::

        \mu_{ij} = \frac{\psi_{ij}}{1 + \sum_{j' \ne j} \psi_{ij'}\nu_{j'i}},\qquad
        \nu_{ji} = \frac{1}{1 + \sum_{i' \ne i} \mu_{i'j}}

    to convergence (it always converges), and returns
    :math:`p_{ij} = \psi_{ij}\nu_{ji} / (1 + \sum_{j'} \psi_{ij'}\nu_{j'i})` (m, k)
    and the miss probabilities :math:`1 / (1 + \sum_{j'} \psi_{ij'}\nu_{j'i})` (m,).
    Exact for one target or one measurement and where no two targets compete; row
    sums never exceed 1, nor (to the tolerance) column sums. Without the constraint,
    :math:`\psi_{ij} / (1 + \sum_{j'} \psi_{ij'})`, two targets can each take most of
    one measurement.

    ``messages`` (m, k): a start for :math:`\nu` (default all 1), e.g. the converged messages
    of a nearby problem (an EM loop whose ratios change a little per iteration); the
    converged messages are then returned as a third value.
    """
    psi = np.asarray(ratio, dtype=float)
    if psi.ndim != 2:
        raise ValueError(f"ratio must be an (m, k) array, got shape {psi.shape}")
    if not np.all(np.isfinite(psi)) or np.any(psi < 0):
        raise ValueError("ratio must be finite and non-negative")
    m, k = psi.shape
    if m == 0 or k == 0:
        return np.zeros((m, k)), np.ones(m)
    psi = np.minimum(psi, 1e200)
    nu = np.ones((m, k)) if messages is None else np.array(messages, dtype=float).reshape(m, k)
    for _ in range(int(max_iter)):
        mu = psi / (1.0 + _leave_one_out_sum(psi * nu, axis=1))
        nu_new = 1.0 / (1.0 + _leave_one_out_sum(mu, axis=0))
        done = np.max(np.abs(nu_new - nu)) < tol
        nu = nu_new
        if done:
            break
    s = psi * nu
    den = 1.0 + s.sum(axis=1)
    if messages is not None:
        return s / den[:, None], 1.0 / den, nu
    return s / den[:, None], 1.0 / den


def clusters(n_tracks: int, n_detections: int, pair_track: np.ndarray, pair_det: np.ndarray):
    """Connected clusters of the gated bipartite graph.

    Returns ``labels`` (k,) the cluster of each pair. Tracks and detections
    sharing no pair with anyone form no cluster.
    """
    k = len(pair_track)
    if k == 0:
        return np.zeros(0, dtype=np.int64)
    n = n_tracks + n_detections
    g = coo_matrix((np.ones(k), (pair_track, n_tracks + pair_det)), shape=(n, n))
    _, node_label = connected_components(g, directed=False)
    return node_label[pair_track]


@register("associator", "gnn")
class GNN:
    """Global nearest neighbour: the one-to-one assignment maximising the summed LLR.

    Solved per connected cluster with :func:`scipy.optimize.linear_sum_assignment`
    on the cluster's dense cost matrix augmented with a "missed" column per
    track; isolated one-track-one-detection pairs (the common case) are
    decided in one vectorised step.
    """

    def associate(self, problem: AssociationProblem) -> Assignment:
        if len(problem.pair_track) == 0:
            return Assignment.empty()
        llr = pair_llr(problem)
        keep = llr > 0.0  # a pair no more likely than miss + clutter is never chosen
        pt, pdet, llr = problem.pair_track[keep], problem.pair_det[keep], llr[keep]
        if len(pt) == 0:
            return Assignment.empty()
        t_deg = np.bincount(pt, minlength=problem.n_tracks)
        d_deg = np.bincount(pdet, minlength=problem.n_detections)
        simple = (t_deg[pt] == 1) & (d_deg[pdet] == 1)
        out_t, out_d = [pt[simple]], [pdet[simple]]
        rest = ~simple
        if rest.any():
            rt, rd, rl = pt[rest], pdet[rest], llr[rest]
            labels = clusters(problem.n_tracks, problem.n_detections, rt, rd)
            order = np.argsort(labels, kind="stable")
            bounds = np.flatnonzero(np.diff(labels[order])) + 1
            for idx in np.split(order, bounds):
                ti, tinv = np.unique(rt[idx], return_inverse=True)
                di, dinv = np.unique(rd[idx], return_inverse=True)
                nt, nd = len(ti), len(di)
                big = 1e9
                cost = np.full((nt, nd + nt), big)
                cost[tinv, dinv] = -rl[idx]
                cost[np.arange(nt), nd + np.arange(nt)] = 0.0  # miss
                rows, cols = linear_sum_assignment(cost)
                ok = (cols < nd) & (cost[rows, cols] < 0.0)
                out_t.append(ti[rows[ok]])
                out_d.append(di[cols[ok]])
        t = np.concatenate(out_t).astype(np.int64)
        d = np.concatenate(out_d).astype(np.int64)
        return Assignment(t, d, np.ones(len(t)))


@register("associator", "jpda")
class JPDA:
    """Joint probabilistic data association for closely spaced targets.

    Within each cluster every feasible joint event (each track at most one
    detection, each detection at most one track) has weight
    :math:`\\prod_{(i,j)} e^{\\ell_{ij}}`; the marginal
    :math:`\\beta_{ij}` is the normalised sum over events containing the pair.
    Clusters whose event count would exceed ``max_events`` use Fitzgerald's
    "cheap JPDA" approximation
    :math:`\\beta_{ij} = w_{ij} / (W_i + V_j - w_{ij} + B)` with ``B = 1``.
    Pairs with :math:`\\beta` below ``min_weight`` are dropped.

    ``star=True`` is Blom & Bloem's JPDA* (IEEE TAC 45(2), 2000): of the joint
    events that give the same set of detections to the same set of tracks (each
    other's permutations), only the likeliest is kept before the marginals are
    taken. Plain JPDA sums all of them, so two tracks of targets closer than their
    gates each take a share of the other's detection and are pulled towards each
    other (track coalescence); JPDA* keeps the uncertainty of whether a detection
    is a target's or clutter, and of which tracks were detected, but not of which
    of two resolved targets is which. (Clusters beyond ``max_events`` use the cheap
    approximation either way.)
    """

    def __init__(self, max_events: int = 20000, min_weight: float = 1e-3, star: bool = False):
        self.max_events = int(max_events)
        self.min_weight = float(min_weight)
        self.star = bool(star)

    def associate(self, problem: AssociationProblem) -> Assignment:
        k = len(problem.pair_track)
        if k == 0:
            return Assignment.empty()
        llr = pair_llr(problem)
        w = np.exp(np.clip(llr, -700.0, 700.0))
        beta = np.zeros(k)
        labels = clusters(problem.n_tracks, problem.n_detections, problem.pair_track, problem.pair_det)
        order = np.argsort(labels, kind="stable")
        bounds = np.flatnonzero(np.diff(labels[order])) + 1
        for idx in np.split(order, bounds):
            beta[idx] = self._cluster_beta(problem.pair_track[idx], problem.pair_det[idx], w[idx], llr[idx])
        keep = beta > self.min_weight
        return Assignment(problem.pair_track[keep].astype(np.int64), problem.pair_det[keep].astype(np.int64), beta[keep])

    def _cluster_beta(self, pt, pd, w, llr) -> np.ndarray:
        if len(pt) == 1:
            return w / (1.0 + w)
        ti, tinv = np.unique(pt, return_inverse=True)
        di, dinv = np.unique(pd, return_inverse=True)
        deg = np.bincount(tinv, minlength=len(ti))
        # (the event count bound prod(deg + 1), compared in logs: it overflows for large clusters)
        if float(np.sum(np.log1p(deg))) > np.log(self.max_events):
            W = np.bincount(tinv, weights=w, minlength=len(ti))
            V = np.bincount(dinv, weights=w, minlength=len(di))
            return w / (W[tinv] + V[dinv] - w + 1.0)
        # Exact enumeration; weights scaled by exp(-max llr) per track to avoid overflow.
        per_track = [np.flatnonzero(tinv == a) for a in range(len(ti))]
        shift = np.array([llr[p].max() if len(p) else 0.0 for p in per_track])
        scale = np.maximum(shift, 0.0)
        ws = np.exp(llr - scale[tinv])
        miss = np.exp(-scale)
        acc = np.zeros(len(pt))
        total = [0.0]
        chosen: list[int] = []
        best: dict[tuple[int, int], tuple[float, tuple[int, ...]]] = {}

        def dfs(a: int, used: int, tracks: int, weight: float):
            if a == len(per_track):
                if self.star:
                    # JPDA*: one event per (detected tracks, used detections)
                    key = (tracks, used)
                    if key not in best or weight > best[key][0]:
                        best[key] = (weight, tuple(chosen))
                    return
                total[0] += weight
                for p in chosen:
                    acc[p] += weight
                return
            dfs(a + 1, used, tracks, weight * miss[a])
            for p in per_track[a]:
                bit = 1 << int(dinv[p])
                if not used & bit:
                    chosen.append(p)
                    dfs(a + 1, used | bit, tracks | (1 << a), weight * ws[p])
                    chosen.pop()

        dfs(0, 0, 0, 1.0)
        for weight, event in best.values():
            total[0] += weight
            for p in event:
                acc[p] += weight
        return acc / total[0]


def coarse_gate_pairs(
    zhat: np.ndarray,
    radius: np.ndarray,
    z: np.ndarray,
    scale: np.ndarray,
    angle_dims: Sequence[int] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """Candidate (track, detection) pairs whose measurements are within a ball.

    ``zhat`` (n, dim) predicted measurements of n tracks, ``z`` (m, dim) the
    scan's detections, ``scale`` (dim,) per-component units (e.g. the sensor
    sigmas) and ``radius`` (n,) each track's ball radius in those scaled
    units. Components listed in ``angle_dims`` are angles in radians and are
    compared modulo 2 pi. Returns two int arrays (track index, detection
    index), sorted by track. Frame: the sensor's measurement space.
    """
    zhat = np.asarray(zhat, float)
    z = np.asarray(z, float)
    n, m = len(zhat), len(z)
    if n == 0 or m == 0:
        e = np.zeros(0, dtype=np.int64)
        return e, e.copy()
    scale = np.asarray(scale, float)
    zs = z / scale
    qs = zhat / scale
    src = np.arange(m)
    rmax = float(np.max(radius))
    for d in angle_dims:
        # Wrap the angle into [-pi, pi) ...
        qs[:, d] = (np.mod(zhat[:, d] + np.pi, 2 * np.pi) - np.pi) / scale[d]
        zs[:, d] = (np.mod(z[:, d] + np.pi, 2 * np.pi) - np.pi) / scale[d]
    for d in angle_dims:
        # ... and replicate detections near the seam one period away.
        period = 2 * np.pi / scale[d]
        near_hi = zs[:, d] > period / 2 - rmax
        near_lo = zs[:, d] < -period / 2 + rmax
        hi, lo = zs[near_hi].copy(), zs[near_lo].copy()
        hi[:, d] -= period
        lo[:, d] += period
        zs = np.concatenate([zs, hi, lo])
        src = np.concatenate([src, src[near_hi], src[near_lo]])
    tree = cKDTree(zs)
    hits = tree.query_ball_point(qs, r=np.asarray(radius, float), return_sorted=False)
    lens = np.fromiter((len(h) for h in hits), dtype=np.int64, count=n)
    if lens.sum() == 0:
        e = np.zeros(0, dtype=np.int64)
        return e, e.copy()
    ti = np.repeat(np.arange(n), lens)
    dj = src[np.concatenate([np.asarray(h, dtype=np.int64) for h in hits if len(h)])]
    # A replicated detection may be hit twice by the same track; keep one.
    key = np.unique(ti * m + dj)
    return key // m, key % m
