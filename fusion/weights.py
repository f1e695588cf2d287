"""Dirichlet-Bayesian fusion weights (paper Eq. 3) and the versioned weights file.

What is estimated: the weight vector :math:`w = (\\alpha, \\beta, \\gamma, \\delta)`
of Eq. 2 on the probability simplex. What constrains it:

* the prior :math:`w \\sim \\mathrm{Dir}(a)`, :math:`a = \\kappa \\, m`, centred on
  the paper's weights :math:`m = (0.35, 0.25, 0.30, 0.10)` with strength
  :math:`\\kappa`; every :math:`a_k \\ge 1` (so :math:`\\kappa \\ge 10`) keeps the
  log-prior concave;
* each confirmed incident i (evidence :math:`e_i`, availability mask
  :math:`s_i`, outcome :math:`y_i \\in \\{0, 1\\}`) contributes a Bernoulli
  likelihood with :math:`p_i = \\varepsilon + (1 - 2\\varepsilon) T_i(w)`, where
  :math:`T_i(w) = e_i \\cdot w / s_i \\cdot w` is Eq. 2 renormalised over the
  modalities available in that incident.

.. math::

    \\mathrm{Dir}(w \\mid \\mathrm{data}) \\propto \\mathrm{Dir}(w; a)
    \\prod_i p_i^{y_i} (1 - p_i)^{1 - y_i}                      \\quad (3)

We depart from "clip :math:`e \\cdot w` into [ε, 1-ε] by constraints" in one
respect: the affine squashing :math:`p = \\varepsilon + (1-2\\varepsilon) T` (a
label-noise model) keeps p in [ε, 1-ε] without constraints that an incident with
all-zero evidence and outcome 1 would make infeasible; it is still concave.

**MAP** (cvxpy). With complete evidence (:math:`s_i = 1`, :math:`s_i \\cdot w = 1`)
the log posterior
:math:`\\sum_i y_i \\log(u_i \\cdot w) + (1-y_i) \\log(l_i \\cdot w) + \\sum_k (a_k-1)\\log w_k`,
:math:`u_i = \\varepsilon s_i + (1-2\\varepsilon) e_i`,
:math:`l_i = \\varepsilon s_i + (1-2\\varepsilon)(s_i - e_i)`, is concave and one
exponential-cone solve finds the global MAP. Incidents with missing modalities
add :math:`-\\log(s_i \\cdot w)` (convex); we maximise by the convex-concave
procedure: linearise that term at the current w (a minoriser, so the objective
rises monotonically) and re-solve until it stops improving.

**Posterior mean and 95% credible intervals**: random-walk Metropolis on the
additive-log-ratio coordinates :math:`z_k = \\log(w_k / w_4)` (target density
includes the Jacobian :math:`\\prod_k w_k`), several chains started at the MAP,
Gaussian proposal from the Laplace-like empirical covariance of a tuning run,
effective sample size from the chains' autocorrelation (Geyer's initial positive
sequence); the result reports ESS and acceptance rate.

**Which estimate the pipeline uses**: the weights file's ``weights`` field is the
*posterior mean* (the Bayes estimate under squared loss, and with few incidents
much closer to the evidence than the mode: with kappa = 10 the prior's own mode
already has delta = 0). The MAP is stored next to it under ``map``.
"""
from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import IO

import numpy as np

from .score import COMPONENTS, PAPER_WEIGHTS, FusionWeights

__all__ = [
    "WEIGHTS_FORMAT",
    "WEIGHTS_VERSION",
    "WeightPosterior",
    "WeightsFileError",
    "dirichlet_prior",
    "learn_weights",
    "log_posterior",
    "map_weights",
    "posterior_summary",
    "read_weights",
    "read_weights_file",
    "sample_posterior",
    "write_weights",
]

WEIGHTS_FORMAT = "droneshield-fusion-weights"
WEIGHTS_VERSION = 1
DEFAULT_EPS = 1e-3
#: Default prior strength kappa: a = (7, 5, 6, 2); the prior weighs about as much as 20 incidents.
DEFAULT_PRIOR_STRENGTH = 20.0


class WeightsFileError(ValueError):
    """A weights file is malformed, of another format, or of another version."""


def dirichlet_prior(strength: float, mean: FusionWeights = PAPER_WEIGHTS) -> np.ndarray:
    """Dirichlet parameters ``a = strength * mean`` (4,); each must be >= 1 (concave log prior)."""
    a = float(strength) * mean.array
    if not np.all(np.isfinite(a)) or np.any(a < 1.0 - 1e-12):
        raise ValueError(
            f"prior strength {strength!r} gives Dirichlet parameters {np.round(a, 4).tolist()}; every parameter must be "
            f">= 1 (strength >= {1.0 / mean.array.min():g} for mean {mean.as_dict()})"
        )
    return a


def _design(values: np.ndarray, available: np.ndarray, eps: float):
    s = available.astype(float)
    e = np.where(available, values, 0.0)
    u = eps * s + (1 - 2 * eps) * e
    lo = eps * s + (1 - 2 * eps) * (s - e)
    return u, lo, s


def _check_inputs(values, available, outcomes):
    values = np.asarray(values, float)
    available = np.asarray(available, bool)
    y = np.asarray(outcomes, float)
    if values.ndim != 2 or values.shape[1] != 4 or available.shape != values.shape or y.shape != (values.shape[0],):
        raise ValueError(f"need values (n, 4), available (n, 4), outcomes (n,); got {values.shape}, {available.shape}, {y.shape}")
    if np.any(available & ~np.isfinite(values)) or np.any(available & ((values < 0) | (values > 1))):
        raise ValueError("evidence values must be finite and in [0, 1] where available")
    if not np.all((y == 0) | (y == 1)):
        raise ValueError("outcomes must be 0 or 1")
    keep = available.any(axis=1)
    return values[keep], available[keep], y[keep]


def log_posterior(w: np.ndarray, values, available, outcomes, alpha: np.ndarray, eps: float = DEFAULT_EPS) -> np.ndarray:
    """Unnormalised log posterior (Eq. 3) at weight vector(s) ``w`` (..., 4) on the simplex."""
    values, available, y = _check_inputs(values, available, outcomes)
    u, lo, s = _design(values, available, eps)
    w = np.asarray(w, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        lp = np.sum((alpha - 1.0) * np.log(w), axis=-1)
        lp = np.where(np.isnan(lp), -np.inf, lp)
        sw = w @ s.T
        ll = y * np.log(w @ u.T) + (1 - y) * np.log(w @ lo.T) - np.log(sw)
    return lp + np.sum(ll, axis=-1)


def map_weights(
    values, available, outcomes, alpha: np.ndarray, eps: float = DEFAULT_EPS, max_iter: int = 100, tol_w: float = 1e-6
) -> tuple[np.ndarray, int]:
    """MAP weights of Eq. 3 with cvxpy (convex-concave procedure when modalities are missing).

    Returns ``(w (4,), iterations)``; w is on the simplex up to solver tolerance
    and is projected onto it exactly (clip at 0, renormalise).
    """
    import cvxpy as cp

    values, available, y = _check_inputs(values, available, outcomes)
    u, lo, s = _design(values, available, eps)
    complete = np.all(available, axis=1)
    partial = ~complete
    w_var = cp.Variable(4, nonneg=True)
    grad = cp.Parameter(4)  # gradient of the linearised -log(s.w) terms; a parameter so cvxpy compiles once
    w_cur = _prior_mode(alpha)
    if partial.any():
        w_cur = _warm_start(values, available, y, alpha, eps, w_cur)
    obj = sum(float(alpha[k] - 1.0) * cp.log(w_var[k]) for k in range(4) if alpha[k] > 1.0 + 1e-12)
    pos, neg = y == 1, y == 0
    if pos.any():
        obj = obj + cp.sum(cp.log(u[pos] @ w_var))
    if neg.any():
        obj = obj + cp.sum(cp.log(lo[neg] @ w_var))
    if partial.any():
        obj = obj + grad @ w_var
    # Scaled by 1/n (same maximiser): keeps the interior-point solver well conditioned for many incidents.
    problem = cp.Problem(cp.Maximize(obj / max(len(y), 1)), [cp.sum(w_var) == 1])
    best = -np.inf
    it = 0
    for it in range(1, max_iter + 1):
        if partial.any():
            sw0 = s[partial] @ w_cur
            # Linearisation of the convex term -log(s.w) at w_cur (a minoriser of the objective).
            grad.value = -(s[partial] / sw0[:, None]).sum(axis=0)
        try:
            problem.solve(solver=cp.CLARABEL)
        except cp.SolverError:
            try:
                problem.solve(solver=cp.SCS, eps=1e-7, max_iters=20000)
            except cp.SolverError:
                pass
        if w_var.value is None or problem.status not in ("optimal", "optimal_inaccurate"):
            if it == 1:
                raise RuntimeError(f"MAP weight solve failed: {problem.status}")
            break  # a later convex-concave step failed: keep the best iterate so far
        w_new = np.clip(np.asarray(w_var.value, float), 0.0, None)
        w_new = w_new / w_new.sum()
        if not partial.any():
            w_cur = w_new
            break
        lp = float(log_posterior(np.clip(w_new, 1e-300, None), values, available, y, alpha, eps))
        step = float(np.max(np.abs(w_new - w_cur)))
        if lp >= best:
            best, w_cur = lp, w_new
        if step < tol_w or lp <= best - 1e-12:
            break
    return w_cur, it


def _warm_start(values, available, y, alpha, eps, w0) -> np.ndarray:
    """A start for the convex-concave procedure: a quasi-Newton maximum of the log posterior on
    ALR coordinates (interior only; the CCP that follows can still move onto the boundary)."""
    from scipy.optimize import minimize

    w0 = np.clip(w0, 1e-3, None)
    w0 = w0 / w0.sum()

    def f(z):
        v = float(log_posterior(_alr_to_w(z), values, available, y, alpha, eps))
        return -v if np.isfinite(v) else 1e300

    res = minimize(f, np.log(w0[:3] / w0[3]), method="Nelder-Mead", options={"xatol": 1e-4, "fatol": 1e-6})
    w = _alr_to_w(res.x)
    return w if f(res.x) <= f(np.log(w0[:3] / w0[3])) else w0


def _prior_mode(alpha: np.ndarray) -> np.ndarray:
    m = alpha - 1.0
    if m.sum() <= 0:
        return np.full(4, 0.25)
    m = np.maximum(m, 1e-3)
    return m / m.sum()


def _alr_to_w(z: np.ndarray) -> np.ndarray:
    zz = np.concatenate([z, np.zeros(z.shape[:-1] + (1,))], axis=-1)
    zz = zz - zz.max(axis=-1, keepdims=True)
    ez = np.exp(zz)
    return ez / ez.sum(axis=-1, keepdims=True)


def _ess_1d(chains: np.ndarray) -> float:
    """ESS of a scalar over chains (c, n): Geyer initial positive sequence on the mean autocorrelation."""
    c, n = chains.shape
    x = chains - chains.mean(axis=1, keepdims=True)
    var = np.mean(np.sum(x * x, axis=1) / n)
    if var <= 0:
        return float(c * n)
    f = np.fft.rfft(x, n=2 * n, axis=1)
    acov = np.fft.irfft(f * np.conj(f), axis=1)[:, :n] / n
    rho = acov.mean(axis=0) / var
    tau = -1.0
    for k in range(0, n - 1, 2):
        pair = rho[k] + rho[k + 1]
        if pair <= 0:
            break
        tau += 2.0 * pair
    tau = max(tau, 1.0 / (c * n))
    return float(c * n / tau)


@dataclass(frozen=True)
class WeightPosterior:
    """Learned weights: MAP, posterior mean, 95% credible intervals, prior, sampler diagnostics."""

    map: FusionWeights
    mean: FusionWeights
    ci_low: tuple[float, float, float, float]
    ci_high: tuple[float, float, float, float]
    prior_alpha: tuple[float, float, float, float]
    prior_strength: float
    n_incidents: int
    ess: float
    acceptance: float
    n_samples: int
    map_iterations: int
    eps: float = DEFAULT_EPS


def sample_posterior(
    values,
    available,
    outcomes,
    alpha: np.ndarray,
    w_start: np.ndarray,
    eps: float = DEFAULT_EPS,
    n_chains: int = 8,
    n_steps: int = 2500,
    n_burn: int = 1000,
    seed: int = 0,
):
    """Random-walk Metropolis on ALR coordinates; returns ``(samples (m, 4), acceptance, ess)``."""
    values, available, y = _check_inputs(values, available, outcomes)
    u, lo, s = _design(values, available, eps)
    rng = np.random.default_rng(seed)

    def logp_z(z):
        w = _alr_to_w(z)
        with np.errstate(divide="ignore", invalid="ignore"):
            # Dirichlet log density + log|Jacobian| (prod w_k) = sum a_k log w_k.
            lp = np.sum(alpha * np.log(w), axis=-1)
            ll = y * np.log(w @ u.T) + (1 - y) * np.log(w @ lo.T) - np.log(w @ s.T)
            out = lp + np.sum(ll, axis=-1)
        return np.where(np.isfinite(out), out, -np.inf)

    w0 = np.clip(np.asarray(w_start, float), 1e-4, None)
    w0 = w0 / w0.sum()
    z = np.tile(np.log(w0[:3] / w0[3]), (n_chains, 1)) + 0.01 * rng.standard_normal((n_chains, 3))
    lp = logp_z(z)
    cov = np.eye(3) * 0.05
    scale = 2.38**2 / 3
    tune_hist = []
    accepted = 0
    kept = []
    for step in range(n_burn + n_steps):
        if step < n_burn and step > 0 and step % 100 == 0 and len(tune_hist) > 50:
            h = np.concatenate(tune_hist[-400:])
            cov = np.cov(h.T) + 1e-8 * np.eye(3)
        chol = np.linalg.cholesky(scale * cov)
        prop = z + rng.standard_normal((n_chains, 3)) @ chol.T
        lp_prop = logp_z(prop)
        acc = np.log(rng.random(n_chains)) < (lp_prop - lp)
        z = np.where(acc[:, None], prop, z)
        lp = np.where(acc, lp_prop, lp)
        if step < n_burn:
            tune_hist.append(z.copy())
        else:
            accepted += int(acc.sum())
            kept.append(z.copy())
    zs = np.stack(kept, axis=1)  # (chains, steps, 3)
    ws = _alr_to_w(zs)
    ess = min(_ess_1d(ws[:, :, k]) for k in range(4))
    return ws.reshape(-1, 4), accepted / (n_chains * n_steps), ess


def learn_weights(
    values,
    available,
    outcomes,
    prior_strength: float = DEFAULT_PRIOR_STRENGTH,
    prior_mean: FusionWeights = PAPER_WEIGHTS,
    eps: float = DEFAULT_EPS,
    seed: int = 0,
    n_steps: int = 2500,
    n_burn: int = 1000,
) -> WeightPosterior:
    """Posterior of the fusion weights from incidents (evidence (n, 4), availability (n, 4), outcome (n,))."""
    alpha = dirichlet_prior(prior_strength, prior_mean)
    values, available, y = _check_inputs(values, available, outcomes)
    w_map, iters = map_weights(values, available, y, alpha, eps)
    samples, acc, ess = sample_posterior(values, available, y, alpha, w_map, eps, n_steps=n_steps, n_burn=n_burn, seed=seed)
    mean = samples.mean(axis=0)
    lo, hi = np.quantile(samples, [0.025, 0.975], axis=0)
    return WeightPosterior(
        map=FusionWeights.from_array(w_map, normalise=True),
        mean=FusionWeights.from_array(mean, normalise=True),
        ci_low=tuple(float(v) for v in lo),
        ci_high=tuple(float(v) for v in hi),
        prior_alpha=tuple(float(v) for v in alpha),
        prior_strength=float(prior_strength),
        n_incidents=len(y),
        ess=float(ess),
        acceptance=float(acc),
        n_samples=int(samples.shape[0]),
        map_iterations=int(iters),
        eps=float(eps),
    )


# -- the versioned weights file -------------------------------------------------
def _posterior_to_dict(post: WeightPosterior) -> dict:
    return {
        "format": WEIGHTS_FORMAT,
        "version": WEIGHTS_VERSION,
        "weights": post.mean.as_dict(),
        "estimate": "posterior_mean",
        "map": post.map.as_dict(),
        "credible_intervals": {k: [post.ci_low[i], post.ci_high[i]] for i, k in enumerate(COMPONENTS)},
        "credible_level": 0.95,
        "prior": {
            "family": "dirichlet",
            "strength": post.prior_strength,
            "alpha": dict(zip(COMPONENTS, post.prior_alpha)),
        },
        "n_incidents": post.n_incidents,
        "likelihood": {"model": "bernoulli", "p": "eps + (1 - 2 eps) T(w)", "eps": post.eps},
        "sampler": {
            "method": "random-walk Metropolis on additive-log-ratio coordinates",
            "samples": post.n_samples,
            "ess": post.ess,
            "acceptance": post.acceptance,
        },
    }


def write_weights(path_or_file: str | IO[str], post: WeightPosterior) -> None:
    """Write the versioned weights JSON (``-`` = stdout)."""
    text = json.dumps(_posterior_to_dict(post), indent=2, sort_keys=False) + "\n"
    if hasattr(path_or_file, "write"):
        path_or_file.write(text)
    elif path_or_file == "-":
        import sys

        sys.stdout.write(text)
    else:
        with open(path_or_file, "w", encoding="utf-8") as f:
            f.write(text)


def read_weights_file(path_or_file: str | IO[str]) -> dict:
    """Read and validate a weights file; returns its dict. Raises :class:`WeightsFileError` naming file and field."""
    name = getattr(path_or_file, "name", "<stream>") if hasattr(path_or_file, "read") else str(path_or_file)
    try:
        if hasattr(path_or_file, "read"):
            text = path_or_file.read()
        else:
            with open(path_or_file, "r", encoding="utf-8") as f:
                text = f.read()
    except UnicodeDecodeError as exc:
        raise WeightsFileError(f"{name}: not a valid weights file: byte {exc.start} is not UTF-8") from None
    except OSError as exc:
        raise WeightsFileError(f"{name}: cannot read weights file: {exc}") from exc
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except (json.JSONDecodeError, ValueError) as exc:
        raise WeightsFileError(f"{name}: not a valid weights file (JSON): {exc}") from exc
    if not isinstance(doc, dict):
        raise WeightsFileError(f"{name}: expected a JSON object")
    if doc.get("format") != WEIGHTS_FORMAT:
        raise WeightsFileError(f"{name}: format: expected {WEIGHTS_FORMAT!r}, got {doc.get('format')!r}")
    if doc.get("version") != WEIGHTS_VERSION:
        raise WeightsFileError(
            f"{name}: version: this DroneShield reads weights version {WEIGHTS_VERSION}, the file has "
            f"{doc.get('version')!r}; re-run `droneshield fusion learn` (no fallback to default weights)"
        )
    w = doc.get("weights")
    if not isinstance(w, Mapping):
        raise WeightsFileError(f"{name}: weights: expected an object with {list(COMPONENTS)}")
    problems = []
    for k in COMPONENTS:
        v = w.get(k)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            problems.append(f"{name}: weights.{k}: expected a finite number >= 0, got {v!r}")
    if problems:
        raise WeightsFileError("; ".join(problems))
    total = sum(float(w[k]) for k in COMPONENTS)
    if abs(total - 1.0) > 1e-6:
        raise WeightsFileError(f"{name}: weights: must sum to 1 (Eq. 2), sum is {total:.6f}")
    return doc


def read_weights(path_or_file: str | IO[str]) -> FusionWeights:
    """The fusion weights (the file's ``weights`` field) of a validated weights file."""
    return FusionWeights.from_mapping(read_weights_file(path_or_file)["weights"])


def _reject_constant(name: str):
    raise ValueError(f"non-finite number {name} is not allowed")


def posterior_summary(post: WeightPosterior, true_weights: FusionWeights | None = None) -> dict:
    """JSON-ready summary; with ``true_weights`` adds the L2 distances of MAP/mean to them."""
    out = _posterior_to_dict(post)
    if true_weights is not None:
        out["distance_map_to_true"] = float(np.linalg.norm(post.map.array - true_weights.array))
        out["distance_mean_to_true"] = float(np.linalg.norm(post.mean.array - true_weights.array))
    return out

