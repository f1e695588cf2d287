"""Gating and association: GNN on hand-made costs, JPDA marginals, coarse/chi-square gates."""
import itertools

import numpy as np
from droneshield.tracking.association import (
    GNN,
    JPDA,
    AssociationProblem,
    association_marginals_bp,
    chi2_gate,
    coarse_gate_pairs,
)
from scipy.stats import chi2


def _problem(llr_matrix, pd=0.9):
    """A problem whose pair LLRs equal ``llr_matrix`` entries (NaN = not gated)."""
    L = np.asarray(llr_matrix, float)
    ti, dj = np.nonzero(np.isfinite(L))
    log_pd = np.full(L.shape[0], np.log(pd))
    log_clutter = np.zeros(L.shape[1])
    # llr = log pd + log_lik - log clutter - log(1 - pd)  =>  log_lik = llr - log pd + log(1 - pd)
    log_lik = L[ti, dj] - np.log(pd) + np.log(1 - pd)
    return AssociationProblem(L.shape[0], L.shape[1], ti, dj, log_lik, np.zeros(len(ti)), log_pd, log_clutter)


def _brute_force_gnn(L):
    nt, nd = L.shape
    best, best_set = 0.0, set()
    for perm in itertools.product(range(-1, nd), repeat=nt):
        used = [d for d in perm if d >= 0]
        if len(used) != len(set(used)):
            continue
        vals = [L[i, d] for i, d in enumerate(perm) if d >= 0]
        if any(not np.isfinite(v) for v in vals):
            continue
        total = sum(v for v in vals)
        if total > best + 1e-12:
            best, best_set = total, {(i, d) for i, d in enumerate(perm) if d >= 0 and L[i, d] > 0}
    return best_set


def test_gnn_assignment_on_hand_made_cost_is_the_global_optimum():
    nan = np.nan
    # Greedy would give track 0 detection 0 (llr 9) and leave track 1 with only 1 (llr 1);
    # the optimum is 0->1 and 1->0 (8 + 8 = 16 > 9 + 1).
    L = np.array([[9.0, 8.0, nan], [8.0, 1.0, nan], [nan, nan, 5.0]])
    a = GNN().associate(_problem(L))
    got = set(zip(a.track.tolist(), a.det.tolist()))
    assert got == {(0, 1), (1, 0), (2, 2)} == _brute_force_gnn(L)
    assert np.all(a.weight == 1.0)


def test_gnn_matches_brute_force_on_random_sparse_problems():
    rng = np.random.default_rng(4)
    for _ in range(40):
        L = rng.normal(2.0, 3.0, size=(4, 4))
        L[rng.random((4, 4)) < 0.4] = np.nan
        a = GNN().associate(_problem(L))
        got = set(zip(a.track.tolist(), a.det.tolist()))
        score = sum(L[i, d] for i, d in got)
        ref = _brute_force_gnn(L)
        assert abs(score - sum(L[i, d] for i, d in ref)) < 1e-9


def test_gnn_leaves_a_pair_unassigned_when_miss_plus_clutter_is_more_likely():
    a = GNN().associate(_problem(np.array([[-0.5]])))
    assert len(a.track) == 0


def test_jpda_marginals_equal_the_enumerated_joint_events():
    L = np.array([[2.0, 1.0], [1.5, np.nan]])
    w = np.exp(L)
    # events: {} , {00}, {01}, {10}, {00,?}: track 1 can only take det 0.
    events = {(): 1.0, ((0, 0),): w[0, 0], ((0, 1),): w[0, 1], ((1, 0),): w[1, 0], ((0, 1), (1, 0)): w[0, 1] * w[1, 0]}
    total = sum(events.values())
    beta = {p: sum(v for e, v in events.items() if p in e) / total for p in [(0, 0), (0, 1), (1, 0)]}
    a = JPDA().associate(_problem(L))
    got = {(i, d): wt for i, d, wt in zip(a.track.tolist(), a.det.tolist(), a.weight.tolist())}
    for p, b in beta.items():
        assert abs(got[p] - b) < 1e-12


def test_jpda_star_keeps_only_the_likeliest_of_events_that_are_permutations_of_each_other():
    # Two tracks, two reports, every pair gated. The two full events {0->0, 1->1} and
    # {0->1, 1->0} give the same reports to the same tracks: JPDA* keeps the likelier.
    L = np.array([[2.0, 1.0], [1.2, 1.5]])
    w = np.exp(L)
    singles = {((0, 0),): w[0, 0], ((0, 1),): w[0, 1], ((1, 0),): w[1, 0], ((1, 1),): w[1, 1]}
    straight, crossed = w[0, 0] * w[1, 1], w[0, 1] * w[1, 0]
    assert straight > crossed
    events = {(): 1.0, **singles, ((0, 0), (1, 1)): straight}
    total = sum(events.values())
    beta = {p: sum(v for e, v in events.items() if p in e) / total for p in [(0, 0), (0, 1), (1, 0), (1, 1)]}
    star = JPDA(star=True, min_weight=0.0).associate(_problem(L))
    got = {(i, d): wt for i, d, wt in zip(star.track.tolist(), star.det.tolist(), star.weight.tolist())}
    for p, b in beta.items():
        assert abs(got[p] - b) < 1e-12
    # against plain JPDA the pairs of the likelier permutation gain, the others lose
    plain = JPDA(min_weight=0.0).associate(_problem(L))
    ref = {(i, d): wt for i, d, wt in zip(plain.track.tolist(), plain.det.tolist(), plain.weight.tolist())}
    assert got[(0, 0)] > ref[(0, 0)] and got[(1, 1)] > ref[(1, 1)]
    assert got[(0, 1)] < ref[(0, 1)] and got[(1, 0)] < ref[(1, 0)]
    # a cluster with no two events permuting the same reports is unchanged
    L1 = np.array([[2.0, 1.0], [1.5, np.nan]])
    a, b = JPDA(star=True).associate(_problem(L1)), JPDA().associate(_problem(L1))
    np.testing.assert_allclose(a.weight, b.weight, rtol=0, atol=1e-15)


def test_coarse_gate_keeps_every_pair_inside_the_chi_square_gate_across_the_azimuth_seam():
    rng = np.random.default_rng(7)
    n, m, sigma = 60, 400, np.radians(1.0)
    zhat = np.column_stack([rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 0.5, n)])
    zhat[:5, 0] = 2 * np.pi - 0.002  # tracks just west of north
    z = np.column_stack([rng.uniform(0, 2 * np.pi, m), rng.uniform(0, 0.5, m)])
    z[:5, 0] = 0.001  # detections just east of north
    z[:5, 1] = zhat[:5, 1]
    S = np.eye(2) * (3 * sigma) ** 2
    gamma = chi2_gate(2, 0.999)
    radius = np.full(n, np.sqrt(gamma * 9.0))
    pt, pd = coarse_gate_pairs(zhat, radius, z, np.array([sigma, sigma]), angle_dims=[0])
    found = set(zip(pt.tolist(), pd.tolist()))
    d = z[None, :, :] - zhat[:, None, :]
    d[..., 0] = (d[..., 0] + np.pi) % (2 * np.pi) - np.pi
    nis = np.einsum("nmi,ij,nmj->nm", d, np.linalg.inv(S), d)
    inside = set(zip(*np.nonzero(nis <= gamma)))
    assert inside <= found
    assert {(i, i) for i in range(5)} <= found  # the seam pairs
    # ... and the candidate list stays far below all n x m pairs.
    assert len(found) < 0.05 * n * m


def test_gate_threshold_is_the_chi_square_quantile():
    assert abs(chi2_gate(2, 0.999) - chi2.ppf(0.999, 2)) < 1e-12
    assert abs(chi2_gate(3, 0.99) - chi2.ppf(0.99, 3)) < 1e-12


def _enumerated_marginals(psi):
    """Exact one-to-one association marginals of ratio matrix psi (m, k) by enumeration."""
    m, k = psi.shape
    total, P = 0.0, np.zeros((m, k))
    for perm in itertools.product(range(-1, k), repeat=m):
        used = [j for j in perm if j >= 0]
        if len(used) != len(set(used)):
            continue
        w = np.prod([psi[i, j] for i, j in enumerate(perm) if j >= 0])
        total += w
        for i, j in enumerate(perm):
            if j >= 0:
                P[i, j] += w
    return P / total


def test_bp_association_marginals_are_close_to_the_enumerated_ones_and_respect_one_to_one():
    # Loopy BP is an approximation on graphs with cycles: small errors typically (about
    # 0.01 here), never large ones; exact on a single target (a tree).
    rng = np.random.default_rng(3)
    errors = []
    for m, k in [(1, 3), (2, 2), (3, 3), (4, 3), (3, 5), (5, 4)]:
        for _ in range(5):
            psi = np.exp(rng.normal(0.0, 2.0, (m, k))) * (rng.random((m, k)) < 0.8)
            P, miss = association_marginals_bp(psi)
            exact = _enumerated_marginals(psi)
            errors.append(np.max(np.abs(P - exact)))
            if m == 1:
                assert errors[-1] < 1e-9
            assert np.allclose(P.sum(axis=1) + miss, 1.0)
            assert np.all(P.sum(axis=0) <= 1.0 + 1e-6)
    assert np.median(errors) < 0.02 and max(errors) < 0.15
    # one target: exact, psi_j / (1 + sum psi)
    psi = np.array([[2.0, 0.5, 0.0]])
    P, miss = association_marginals_bp(psi)
    assert np.allclose(P, psi / 3.5) and np.isclose(miss[0], 1 / 3.5)


def test_bp_marginals_do_not_let_two_targets_share_one_measurement():
    # Two targets, one strong measurement both explain: without the one-to-one constraint
    # each takes ~0.99 of it; with it, the two together take it at most once.
    psi = np.array([[100.0], [100.0]])
    P, _ = association_marginals_bp(psi)
    assert P.sum() <= 1.0 + 1e-9
    assert np.allclose(P, _enumerated_marginals(psi), atol=1e-9)
    naive = psi / (1.0 + psi.sum(axis=1, keepdims=True))
    assert naive.sum() > 1.9


def test_bp_marginals_reject_bad_input_and_accept_empty_problems():
    import pytest

    for bad in (np.array([1.0, 2.0]), np.array([[np.nan]]), np.array([[-1.0]])):
        with pytest.raises(ValueError):
            association_marginals_bp(bad)
    P, miss = association_marginals_bp(np.zeros((2, 0)))
    assert P.shape == (2, 0) and np.all(miss == 1.0)


def test_bp_marginals_warm_started_from_converged_messages_agree_and_return_them():
    rng = np.random.default_rng(8)
    psi = np.exp(rng.normal(0.0, 3.0, (6, 8)))
    P, miss = association_marginals_bp(psi, tol=1e-12)
    P1, miss1, nu = association_marginals_bp(psi, tol=1e-12, messages=np.ones((6, 8)))
    assert np.allclose(P1, P) and np.allclose(miss1, miss)
    # restarting from the converged messages of a slightly different problem converges to the same answer
    P2, _, _ = association_marginals_bp(psi * 1.01, tol=1e-12, messages=nu)
    P3, _ = association_marginals_bp(psi * 1.01, tol=1e-12)
    assert np.allclose(P2, P3, atol=1e-9)


def test_leave_one_out_sums_keep_precision_where_one_entry_dominates():
    from droneshield.tracking.association import _leave_one_out_sum

    a = np.array([[1e200, 1.0, 2.0], [3.0, 4.0, 5.0]])
    got = _leave_one_out_sum(a, axis=1)
    assert np.allclose(got, [[3.0, 1e200 + 2.0, 1e200 + 1.0], [9.0, 8.0, 7.0]], rtol=1e-15)
    assert got[0, 0] == 3.0  # a.sum() - a would give 0
    assert np.allclose(_leave_one_out_sum(a, axis=0), [[3.0, 4.0, 5.0], [1e200, 1.0, 2.0]], rtol=1e-15)
