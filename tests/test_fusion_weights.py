"""Dirichlet-Bayesian weight posterior (Eq. 3) and the versioned weights file."""
import io
import json

import numpy as np
import pytest
from droneshield.fusion.score import PAPER_WEIGHTS
from droneshield.fusion.weights import (
    WEIGHTS_VERSION,
    WeightsFileError,
    _alr_to_w,
    dirichlet_prior,
    learn_weights,
    log_posterior,
    map_weights,
    read_weights,
    read_weights_file,
    write_weights,
)
from scipy.optimize import minimize

TRUE_W = np.array([0.10, 0.50, 0.15, 0.25])


def _incidents(n, seed, w=TRUE_W, missing_rf=0.0):
    """Incidents generated from known weights: outcome ~ Bernoulli(T(w)), Eq. 2 renormalised."""
    rng = np.random.default_rng(seed)
    values = rng.beta(0.4, 0.4, (n, 4))
    avail = np.ones((n, 4), bool)
    avail[:, 0] = rng.random(n) >= missing_rf
    t = (np.where(avail, values, 0) @ w) / (avail @ w)
    return values, avail, (rng.random(n) < t).astype(float)


def test_prior_parameters_below_one_are_refused_with_the_reason():
    with pytest.raises(ValueError, match=">= 1"):
        dirichlet_prior(5.0)  # 0.10 * 5 = 0.5 < 1
    assert dirichlet_prior(20.0) == pytest.approx([7.0, 5.0, 6.0, 2.0])


@pytest.mark.parametrize("missing_rf", [0.0, 0.4])
def test_cvxpy_map_is_the_global_maximum_of_the_log_posterior(missing_rf):
    # Compare with an unconstrained Nelder-Mead search on the ALR coordinates.
    values, avail, y = _incidents(60, seed=2, missing_rf=missing_rf)
    alpha = dirichlet_prior(20.0)
    w, _ = map_weights(values, avail, y, alpha)
    f = lambda z: -float(log_posterior(_alr_to_w(z), values, avail, y, alpha))
    ref = minimize(f, np.zeros(3), method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 20000})
    assert float(log_posterior(w, values, avail, y, alpha)) >= -ref.fun - 1e-6
    assert np.allclose(w, _alr_to_w(ref.x), atol=2e-3)


def test_learned_weights_move_toward_the_generating_weights_and_stay_on_the_simplex():
    prior_dist = np.linalg.norm(PAPER_WEIGHTS.array - TRUE_W)
    mean_dist = {}
    for n in (5, 20, 100):
        d = []
        for seed in range(3):
            post = learn_weights(*_incidents(n, seed), prior_strength=20.0, n_steps=800, n_burn=400, seed=seed)
            for est in (post.map.array, post.mean.array):
                assert np.all(est >= 0) and est.sum() == pytest.approx(1.0, abs=1e-9)
            assert np.all(np.array(post.ci_low) <= post.mean.array + 1e-12)
            assert np.all(post.mean.array <= np.array(post.ci_high) + 1e-12)
            d.append(np.linalg.norm(post.mean.array - TRUE_W))
        mean_dist[n] = float(np.mean(d))
    assert prior_dist > mean_dist[5] > mean_dist[20] > mean_dist[100]


def test_posterior_sampler_reports_a_usable_effective_sample_size():
    post = learn_weights(*_incidents(50, 7), seed=1)
    assert post.ess > 400  # enough for 2.5/97.5% quantiles to be stable to about a percent
    assert 0.1 < post.acceptance < 0.6
    # 95% intervals contain the true weights for a well-specified model at n=50 (all four, usually).
    inside = (np.array(post.ci_low) <= TRUE_W) & (TRUE_W <= np.array(post.ci_high))
    assert inside.sum() >= 3


def test_weights_file_round_trips_and_other_versions_are_refused():
    post = learn_weights(*_incidents(20, 1), n_steps=400, n_burn=200)
    buf = io.StringIO()
    write_weights(buf, post)
    doc = json.loads(buf.getvalue())
    assert doc["format"] == "droneshield-fusion-weights" and doc["version"] == WEIGHTS_VERSION
    assert doc["n_incidents"] == 20 and set(doc["credible_intervals"]) == {"rf", "acoustic", "visual", "context"}
    w = read_weights(io.StringIO(buf.getvalue()))
    assert np.allclose(w.array, post.mean.array)

    doc["version"] = 2
    with pytest.raises(WeightsFileError, match="version.*no fallback"):
        read_weights_file(io.StringIO(json.dumps(doc)))
    doc["version"], doc["format"] = 1, "something-else"
    with pytest.raises(WeightsFileError, match="format"):
        read_weights_file(io.StringIO(json.dumps(doc)))
    doc["format"] = "droneshield-fusion-weights"
    doc["weights"]["rf"] = float("nan")
    with pytest.raises(WeightsFileError, match="NaN"):
        read_weights_file(io.StringIO(json.dumps(doc)))
    doc["weights"]["rf"] = 0.9
    with pytest.raises(WeightsFileError, match="sum to 1"):
        read_weights_file(io.StringIO(json.dumps(doc)))
