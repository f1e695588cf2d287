"""Interacting Multiple Model (IMM) estimator, vectorised over tracks.

Frame and units: ENU metres and m/s, as in :mod:`.motion`; time steps in
seconds. An :class:`ImmState` holds, for ``n`` tracks and ``M`` motion modes,
mode-matched states ``x`` (n, M, d), covariances ``P`` (n, M, d, d) and mode
probabilities ``mu`` (n, M). The mode-matched filter is any
:class:`~droneshield.tracking.filters.Filter` (EKF or UKF); the modes and
their Markov switching law are a :class:`~droneshield.tracking.motion.ModeSet`.

One cycle (Bar-Shalom, Li & Kirubarajan 2001, sec. 11.6.6), for all tracks at
once, with :math:`\\pi_{ij}(\\Delta t)` the mode transition probabilities:

.. math::

    c_j = \\sum_i \\pi_{ij}\\mu_i,\\qquad \\mu_{i|j} = \\pi_{ij}\\mu_i / c_j

    x^0_j = \\sum_i \\mu_{i|j} x_i,\\qquad
    P^0_j = \\sum_i \\mu_{i|j}\\left[P_i + (x_i - x^0_j)(x_i - x^0_j)^T\\right]

    (x_j, P_j) \\leftarrow \\text{predict}_j(x^0_j, P^0_j),\\quad
    \\Lambda_j = \\mathcal N(y_j; 0, S_j)\\ \\text{(mode-matched update)}

    \\mu_j^+ = \\frac{\\Lambda_j c_j}{\\sum_k \\Lambda_k c_k},\\qquad
    \\hat x = \\sum_j \\mu_j x_j,\\quad
    \\hat P = \\sum_j \\mu_j\\left[P_j + (x_j - \\hat x)(x_j - \\hat x)^T\\right]

Mixing happens in :meth:`IMM.predict` (so a track that is predicted several
times without a measurement keeps mixing correctly); after a predict ``mu``
holds the predicted probabilities :math:`c_j`. :meth:`IMM.update` can update
a subset of the tracks (``index``), with one measurement row per selected
track.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .filters import EKF, cholesky_with_jitter, filter_from_config, gaussian_log_likelihood, lower_inverse
from .motion import ModeSet, default_mode_set

__all__ = ["IMM", "ImmState", "ImmUpdateResult", "combine_modes"]

_MU_FLOOR = 1e-300


@dataclass(frozen=True)
class ImmState:
    """IMM state of ``n`` tracks over ``M`` modes: ``x`` (n, M, d), ``P`` (n, M, d, d), ``mu`` (n, M).

    ENU metres and m/s; ``mu`` rows sum to one.
    """

    x: np.ndarray
    P: np.ndarray
    mu: np.ndarray

    @property
    def n(self) -> int:
        return self.x.shape[0]

    @property
    def n_modes(self) -> int:
        return self.x.shape[1]

    def take(self, index) -> "ImmState":
        """The tracks selected by ``index`` (integer or boolean)."""
        return ImmState(self.x[index], self.P[index], self.mu[index])

    def with_rows(self, index, rows: "ImmState") -> "ImmState":
        """A copy with the tracks at ``index`` replaced by ``rows``."""
        x, P, mu = self.x.copy(), self.P.copy(), self.mu.copy()
        x[index], P[index], mu[index] = rows.x, rows.P, rows.mu
        return ImmState(x, P, mu)


@dataclass(frozen=True)
class ImmUpdateResult:
    """Outcome of :meth:`IMM.update_result` for the ``k`` updated tracks ``index``.

    ``state``: the full IMM state (all ``n`` tracks, those in ``index`` updated);
    ``x`` (k, d), ``P`` (k, d, d): combined posterior of the updated tracks;
    ``innovation`` (k, dim) and ``S`` (k, dim, dim): moment-matched mixture of
    the mode-matched innovations under the predicted mode probabilities;
    ``log_likelihood`` (k,): log of the mixture likelihood
    :math:`\\sum_j c_j \\Lambda_j`; ``nis`` (k,) of the combined innovation;
    ``mode_log_likelihood`` (k, M); ``jitter`` (k,) the largest loading any mode
    needed to factor its S.
    """

    state: ImmState
    index: np.ndarray
    x: np.ndarray
    P: np.ndarray
    innovation: np.ndarray
    S: np.ndarray
    log_likelihood: np.ndarray
    nis: np.ndarray
    mode_log_likelihood: np.ndarray
    jitter: np.ndarray


def combine_modes(x: np.ndarray, P: np.ndarray, mu: np.ndarray):
    """Moment-matched Gaussian of a mixture: ``x`` (n, M, d), ``P`` (n, M, d, d), weights ``mu`` (n, M).

    Units are those of ``x`` (ENU m, m/s for states; measurement units for
    innovations). Returns the mean (n, d) and covariance (n, d, d), symmetrised.
    """
    n, M, d = x.shape
    xc = (mu[:, None, :] @ x)[:, 0, :]
    dx = x - xc[:, None, :]
    # sum_j mu_j P_j + sum_j mu_j dx_j dx_j^T, both as batched matrix products.
    Pc = (mu[:, None, :] @ P.reshape(n, M, d * d)).reshape(n, d, d) + np.swapaxes(dx * mu[:, :, None], 1, 2) @ dx
    return xc, 0.5 * (Pc + np.swapaxes(Pc, -1, -2))


def _logsumexp(a: np.ndarray, axis: int = -1) -> np.ndarray:
    m = np.max(a, axis=axis, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    return (m + np.log(np.sum(np.exp(a - m), axis=axis, keepdims=True))).squeeze(axis)


class IMM:
    """Vectorised IMM over the modes of a :class:`ModeSet` with a mode-matched ``filt`` (EKF or UKF).

    The tracker drives it like a filter: :meth:`init`, :meth:`predict`,
    :meth:`innovation` (gating on the combined estimate), :meth:`update`
    (returns ``(state, log_likelihood)``) and :meth:`combine`.
    """

    name = "imm"
    state_type = ImmState

    def __init__(self, modes: ModeSet | None = None, filt: Any = None):
        self.modes = default_mode_set() if modes is None else modes
        self.filter = EKF() if filt is None else filter_from_config(filt)
        self.state_dim = self.modes.state_dim

    @property
    def mode_names(self):
        return self.modes.mode_names

    def init(self, x0, P0, mu0=None) -> ImmState:
        """IMM state with every mode at ``x0`` (n, d), ``P0`` (n, d, d).

        ``mu0`` (M,) or (n, M); default the ModeSet's prior probabilities.
        """
        x0 = np.asarray(x0, dtype=float)
        P0 = np.asarray(P0, dtype=float)
        n, d = x0.shape
        if d != self.state_dim or P0.shape != (n, d, d):
            raise ValueError(f"IMM.init expects x0 (n, {self.state_dim}) and P0 (n, d, d), got {x0.shape}, {P0.shape}")
        M = self.modes.n_modes
        mu = self.modes.initial_mu() if mu0 is None else np.asarray(mu0, dtype=float)
        mu = np.broadcast_to(mu, (n, M)).copy()
        x = np.repeat(x0[:, None, :], M, axis=1)
        P = np.repeat(P0[:, None, :, :], M, axis=1)
        return ImmState(x, P, mu)

    # -- prediction with mixing ------------------------------------------------
    def mix(self, state: ImmState, dt_s):
        """Mixed initial conditions ``x0`` (n, M, d), ``P0`` (n, M, d, d) and predicted ``c`` (n, M)."""
        n = state.n
        dt = np.broadcast_to(np.atleast_1d(np.asarray(dt_s, dtype=float)), (n,))
        Pi = self.modes.transition_matrix(dt)  # (n, i, j)
        joint = Pi * state.mu[:, :, None]
        c = joint.sum(axis=1)  # (n, j)
        w = joint / np.maximum(c, _MU_FLOOR)[:, None, :]  # mu_{i|j}
        # A mode no mode can reach (c_j = 0: its probability underflowed to 0 and the
        # transition law over dt = 0 is the identity) keeps its own state; with w_j = 0 its
        # mixed covariance below would be -xr xr^T, and the gate (which takes every mode's
        # ellipse) would lose the whole track.
        dead = c <= _MU_FLOOR
        if dead.any():
            w = np.where(dead[:, None, :], np.eye(state.x.shape[1])[None], w)
        wT = np.swapaxes(w, 1, 2)  # (n, j, i)
        x0 = wT @ state.x  # (n, j, d)
        # P0_j = sum_i w_ij [P_i + (x_i - x0_j)(.)^T], evaluated about the track's
        # mode-averaged mean xr so the outer products stay small (no cancellation):
        # = sum_i w_ij [P_i + dx_i dx_i^T] - dm_j dm_j^T, dx_i = x_i - xr, dm_j = x0_j - xr.
        n, M, d = state.x.shape
        xr = (state.mu[:, None, :] @ state.x)[:, 0, :]
        dx = state.x - xr[:, None, :]
        dm = x0 - xr[:, None, :]
        second = (state.P + dx[..., :, None] * dx[..., None, :]).reshape(n, M, d * d)
        P0 = (wT @ second).reshape(n, M, d, d) - dm[..., :, None] * dm[..., None, :]
        P0 = 0.5 * (P0 + np.swapaxes(P0, -1, -2))
        return x0, P0, c / np.sum(c, axis=1, keepdims=True)

    def predict(self, state: ImmState, dt_s) -> ImmState:
        """Mix, then predict each mode over ``dt_s`` (scalar or (n,) s) with its own motion model."""
        x0, P0, c = self.mix(state, dt_s)
        dt = np.broadcast_to(np.atleast_1d(np.asarray(dt_s, dtype=float)), (state.n,))
        x, P = np.empty_like(x0), np.empty_like(P0)
        for j, model in enumerate(self.modes.models):  # loop over the few modes, vectorised over tracks
            x[:, j], P[:, j] = self.filter.predict(model, x0[:, j], P0[:, j], dt)
        return ImmState(x, P, c)

    # -- combination and gating ------------------------------------------------
    def combine(self, state: ImmState):
        """Combined mean (n, d) and covariance (n, d, d) of each track's mode mixture."""
        return combine_modes(state.x, state.P, state.mu)

    def innovation(self, meas, state: ImmState, z, index=None):
        """Innovation ``y`` (k, dim) and ``S`` (k, dim, dim) of the combined estimate, for gating."""
        st = state if index is None else state.take(index)
        x, P = self.combine(st)
        return self.filter.innovation(meas, x, P, z)

    # -- measurement update ----------------------------------------------------
    def _mode_updates(self, meas, st: ImmState, z):
        """Mode-matched updates of every (track, mode) pair of ``st``.

        All k*M pairs go through one filter call (the measurement rows repeated
        per mode) when the model supports ``take``; otherwise one call per mode.
        Returns x (k, M, d), P (k, M, d, d), log-likelihoods (k, M), innovations
        (k, M, dim), S (k, M, dim, dim) and the largest jitter per track (k,).
        """
        k, M, d = st.x.shape
        n_rows = getattr(meas, "n_rows", None)
        if n_rows is not None and (n_rows == 1 or hasattr(meas, "take")):
            rows = meas if n_rows == 1 else meas.take(np.repeat(np.arange(k), M))
            r = self.filter.update(rows, st.x.reshape(k * M, d), st.P.reshape(k * M, d, d), np.repeat(z, M, axis=0))
            dim = r.innovation.shape[-1]
            return (
                r.x.reshape(k, M, d),
                r.P.reshape(k, M, d, d),
                r.log_likelihood.reshape(k, M),
                r.innovation.reshape(k, M, dim),
                r.S.reshape(k, M, dim, dim),
                r.jitter.reshape(k, M).max(axis=1),
            )
        results = [self.filter.update(meas, st.x[:, j], st.P[:, j], z) for j in range(M)]
        return (
            np.stack([r.x for r in results], 1),
            np.stack([r.P for r in results], 1),
            np.stack([r.log_likelihood for r in results], 1),
            np.stack([r.innovation for r in results], 1),
            np.stack([r.S for r in results], 1),
            np.max(np.stack([r.jitter for r in results], 1), axis=1),
        )

    def update_result(self, meas, state: ImmState, z, index=None) -> ImmUpdateResult:
        """Mode-matched updates, mode probabilities and the combined estimate for tracks ``index``.

        ``meas`` and ``z`` (k, dim) have one row per selected track (all tracks
        when ``index`` is None).
        """
        idx = np.arange(state.n) if index is None else np.asarray(index)
        if idx.dtype == bool:
            idx = np.flatnonzero(idx)
        st = state.take(idx)
        z = np.asarray(z, dtype=float)
        xs, Ps, ll, Y, SS, jit = self._mode_updates(meas, st, z)
        c = st.mu
        log_joint = np.log(np.maximum(c, _MU_FLOOR)) + np.where(np.isfinite(ll), ll, -np.inf)
        total = _logsumexp(log_joint, axis=1)
        ok = np.isfinite(total)
        mu = np.where(ok[:, None], np.exp(log_joint - np.where(ok, total, 0.0)[:, None]), c)
        mu = mu / np.sum(mu, axis=1, keepdims=True)
        post = ImmState(xs, Ps, mu)
        x, P = self.combine(post)
        # Innovation of the mixture under the predicted mode probabilities.
        y, S = combine_modes(Y, SS, c)
        L, _ = cholesky_with_jitter(S)
        _, nis = gaussian_log_likelihood(y, L, lower_inverse(L))
        return ImmUpdateResult(state.with_rows(idx, post), idx, x, P, y, S, total, nis, ll, jit)

    def update(self, meas, state: ImmState, z, index=None):
        """Update tracks ``index`` (default all) with ``z`` (k, dim); returns ``(state, log_likelihood (k,))``."""
        r = self.update_result(meas, state, z, index)
        return r.state, r.log_likelihood
