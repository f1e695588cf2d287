"""Kalman filters (EKF, UKF) vectorised over tracks.

Frame and units: states ``x`` (n, d) in ENU metres and m/s (first six
components ``[e, n, u, ve, vn, vu]``; a 9-D constant-acceleration state
appends m/s^2), covariances ``P`` (n, d, d) in those units. Measurements
``z`` (n, dim) in the measurement model's units (angles in radians, ranges m,
pixels px). Row ``i`` of ``x``, ``P`` and ``z`` is one (track, detection)
pair; the measurement model's rows broadcast against them.

Both filters predict through the motion model (linear dynamics, so the
unscented transform of the prediction would be exact and is not needed) and
differ in the update:

* :class:`EKF`: linearised at the predicted state, Joseph-form covariance update;
  rows whose prior is diffuse in a measured angle (``iterate_spread_rad``) are
  iterated to the posterior mode (Gauss-Newton, the iterated EKF).
* :class:`UKF`: Merwe scaled sigma points for all rows at once, circular
  weighted means of angle components, wrapped residuals, and the
  statistically linearised Joseph form (PSD by construction).

Innovation covariances ``S`` are factored by a batched Cholesky; where it
fails (ill-conditioned or indefinite ``S``) the smallest jitter that makes it
factorable is added to those rows only and reported in ``UpdateResult.jitter``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = [
    "EKF",
    "UKF",
    "Filter",
    "UpdateResult",
    "cholesky_with_jitter",
    "filter_from_config",
    "gaussian_log_likelihood",
]

_LOG_2PI = float(np.log(2.0 * np.pi))
_GATE_ITERATIONS = 3


@dataclass(frozen=True)
class UpdateResult:
    """Outcome of a batched measurement update (row ``i``: one track/detection pair).

    ``x`` (n, d), ``P`` (n, d, d) posterior; ``innovation`` (n, dim) wrapped
    residual ``z - h(x)``; ``S`` (n, dim, dim) its covariance; ``log_likelihood``
    (n,) the Gaussian log-density of the innovation; ``nis`` (n,) the normalised
    innovation squared ``y^T S^-1 y``; ``jitter`` (n,) diagonal loading added to
    ``S`` to factor it (0 for healthy rows).
    """

    x: np.ndarray
    P: np.ndarray
    innovation: np.ndarray
    S: np.ndarray
    log_likelihood: np.ndarray
    nis: np.ndarray
    jitter: np.ndarray


@runtime_checkable
class Filter(Protocol):
    """A vectorised Bayesian filter: predict, update and gating innovations."""

    def predict(self, motion: Any, x: np.ndarray, P: np.ndarray, dt_s: np.ndarray) -> tuple: ...

    def update(self, meas: Any, x: np.ndarray, P: np.ndarray, z: np.ndarray) -> UpdateResult: ...

    def innovation(self, meas: Any, x: np.ndarray, P: np.ndarray, z: np.ndarray) -> tuple: ...


# A filter whose class sets ``additive_noise = True`` promises that ``innovation`` returns
# ``y = z - zhat(x, P)`` (wrapped) and ``S = A(x, P) + R``, with ``zhat`` and ``A`` independent
# of ``z`` and ``R``: the tracker's gate then computes them once per track and forms each
# (track, detection) pair's innovation from them, instead of linearising every pair.


def _sym(A: np.ndarray) -> np.ndarray:
    return 0.5 * (A + np.swapaxes(A, -1, -2))


def _positive_definite(P: np.ndarray) -> np.ndarray:
    """Symmetrised posterior covariances (n, d, d), each loaded just enough to factor.

    The Joseph form is symmetric positive semi-definite in exact arithmetic, but where a
    measurement fixes a direction far better than the prior knew it (an azimuth 1 mm from
    its sensor: 1e-11 m^2 against a 1e7 m^2 prior, a condition number past 1e16) rounding
    leaves that eigenvalue at about -1e-10. Where some row does not factor, the rows whose
    smallest eigenvalue is under 1e-12 of their mean variance get the smallest diagonal load
    that factors (``cholesky_with_jitter``: there, 1e-6 m^2 against 1e5 m^2); every other row,
    and every row of a batch that factors, is returned as it was, bit for bit.
    """
    P = _sym(P)
    try:
        np.linalg.cholesky(P)  # the usual case: one batched factorisation, nothing to mend
        return P
    except np.linalg.LinAlgError:
        pass
    _, jit = cholesky_with_jitter(P)
    return P + jit[:, None, None] * np.eye(P.shape[-1])


def cholesky_with_jitter(A: np.ndarray, rel_floor: float = 1e-12):
    """Lower Cholesky factors of symmetric (n, m, m) ``A``; adds jitter only where needed.

    Rows whose factorisation fails get ``A + j I`` with ``j`` the smallest of
    ``(|lambda_min| + rel_floor * trace / m) * 10^k`` (k = 0, 1, ...) that
    factors. Returns ``(L, jitter)`` with ``jitter`` (n,) the loading added.
    """
    A = _sym(np.asarray(A, dtype=float))
    n, m = A.shape[0], A.shape[-1]
    jitter = np.zeros(n)
    try:
        return np.linalg.cholesky(A), jitter
    except np.linalg.LinAlgError:
        pass
    L = np.empty_like(A)
    eye = np.eye(m)
    # Find the failing rows without a Python loop over all of them.
    finite = np.all(np.isfinite(A.reshape(n, -1)), axis=1)
    lam_min = np.full(n, -np.inf)
    lam_min[finite] = np.linalg.eigvalsh(A[finite])[:, 0]
    scale = np.abs(np.trace(A, axis1=-2, axis2=-1)) / m
    scale = np.where(np.isfinite(scale) & (scale > 0), scale, 1.0)
    tiny = rel_floor * scale
    ok = finite & (lam_min > tiny)
    if ok.any():
        L[ok] = np.linalg.cholesky(A[ok])
    for i in np.flatnonzero(~ok):  # only the ill-conditioned rows, usually none
        Ai = A[i] if finite[i] else np.where(np.isfinite(A[i]), A[i], 0.0)
        j = max(-float(lam_min[i]), 0.0) + float(tiny[i]) if np.isfinite(lam_min[i]) else float(scale[i])
        for _ in range(40):
            try:
                L[i] = np.linalg.cholesky(Ai + j * eye)
                break
            except np.linalg.LinAlgError:
                j *= 10.0
        else:  # unreachable for finite input: j has grown past every eigenvalue
            L[i] = np.sqrt(j) * eye
        jitter[i] = j
    return L, jitter


def _mv(A: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Batched matrix-vector product (matmul is much faster than einsum for small stacks)."""
    return (A @ v[..., None])[..., 0]


def lower_inverse(L: np.ndarray) -> np.ndarray:
    """Inverse of batched lower-triangular ``L`` (n, m, m) by forward substitution.

    Loops over the (small) dimension m, vectorised over n; cheaper than a
    batched LU solve for the 1-3 dimensional innovations of the tracker.
    """
    n, m = L.shape[0], L.shape[-1]
    Linv = np.zeros_like(L)
    eye = np.eye(m)
    for i in range(m):
        row = eye[i] - (L[:, i : i + 1, :i] @ Linv[:, :i, :])[:, 0, :] if i else np.broadcast_to(eye[0], (n, m))
        Linv[:, i, :] = row / L[:, i, i : i + 1]
    return Linv


def nis_logdet(y: np.ndarray, S: np.ndarray):
    """NIS ``y^T S^-1 y``, ``log det S`` and the jitter each row needed, for (n, m) ``y``, (n, m, m) ``S``.

    Gating evaluates this for every (track, mode, detection) pair. For m <= 2 the
    well-conditioned rows take the closed forms (``det S > 1e-9 prod diag S``: the
    Cholesky factor exists, the same numbers within rounding); the others, and every
    row for m > 2, are factored by :func:`cholesky_with_jitter`.
    """
    y = np.asarray(y, float)
    S = _sym(np.asarray(S, float))
    n, m = y.shape
    nis, logdet, jitter = np.empty(n), np.empty(n), np.zeros(n)
    rest = np.ones(n, bool)
    if m == 1:
        a = S[:, 0, 0]
        good = np.isfinite(a) & (a > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            nis[good] = y[good, 0] ** 2 / a[good]
            logdet[good] = np.log(a[good])
        rest = ~good
    elif m == 2:
        a, b, d = S[:, 0, 0], S[:, 0, 1], S[:, 1, 1]
        with np.errstate(over="ignore", invalid="ignore"):
            det = a * d - b * b
            good = np.isfinite(det) & (a > 0) & (d > 0) & (det > 1e-9 * a * d)
        y0, y1, ag, bg, dg, detg = y[good, 0], y[good, 1], a[good], b[good], d[good], det[good]
        nis[good] = (dg * y0 * y0 - 2.0 * bg * y0 * y1 + ag * y1 * y1) / detg
        logdet[good] = np.log(detg)
        rest = ~good
    if rest.any():
        L, jitter[rest] = cholesky_with_jitter(S[rest])
        w = np.linalg.solve(L, y[rest][..., None])[..., 0]
        nis[rest] = np.einsum("ni,ni->n", w, w)
        logdet[rest] = 2.0 * np.log(np.diagonal(L, axis1=-2, axis2=-1)).sum(-1)
    return nis, logdet, jitter


def gaussian_log_likelihood(y: np.ndarray, L: np.ndarray, Linv: np.ndarray | None = None):
    """Log N(y; 0, S) and NIS for innovations ``y`` (n, m) with ``S = L L^T``."""
    w = _mv(lower_inverse(L) if Linv is None else Linv, y)
    nis = np.sum(w * w, -1)
    logdet = 2.0 * np.sum(np.log(np.diagonal(L, axis1=-2, axis2=-1)), -1)
    m = y.shape[-1]
    return -0.5 * (nis + logdet + m * _LOG_2PI), nis


def _pad_jacobian(H6: np.ndarray, d: int) -> np.ndarray:
    """Measurement Jacobians over the 6-D kinematic state padded with zeros to d columns."""
    if d == H6.shape[-1]:
        return H6
    H = np.zeros(H6.shape[:-1] + (d,))
    H[..., :6] = H6
    return H


def _broadcast_R(meas, n: int) -> np.ndarray:
    R = np.asarray(meas.R(), dtype=float)
    if R.ndim == 2:
        R = R[None]
    return np.broadcast_to(R, (n,) + R.shape[-2:])


def _as_batch(x, P):
    x = np.asarray(x, dtype=float)
    P = np.asarray(P, dtype=float)
    if x.ndim != 2 or P.ndim != 3 or P.shape != x.shape + (x.shape[1],):
        raise ValueError(f"expected x (n, d) and P (n, d, d), got {x.shape} and {P.shape}")
    return x, P


class EKF:
    r"""Extended Kalman filter, batched over rows.

    .. math::

        y = z \ominus h(\hat x),\quad H = \partial h/\partial x|_{\hat x},\quad
        S = H P H^T + R,\quad K = P H^T S^{-1}

        x^+ = \hat x + K y,\qquad
        P^+ = (I - K H) P (I - K H)^T + K R K^T \ \text{(Joseph form, symmetrised)}

    :math:`\ominus` wraps angle components to :math:`[-\pi, \pi)`.
    """

    name = "ekf"
    additive_noise = True  # S = H P H^T + R (see Filter)

    def __init__(self, iterate_spread_rad: float | None = 0.25, max_iterations: int = 10,
                 laplace_likelihood: bool = True):
        if iterate_spread_rad is not None and not iterate_spread_rad > 0:
            raise ValueError(f"iterate_spread_rad must be > 0 or None, got {iterate_spread_rad!r}")
        if int(max_iterations) < 1:
            raise ValueError(f"max_iterations must be >= 1, got {max_iterations!r}")
        if not isinstance(laplace_likelihood, (bool, np.bool_)):
            raise ValueError(f"laplace_likelihood must be true or false, got {laplace_likelihood!r}")
        self.iterate_spread_rad = None if iterate_spread_rad is None else float(iterate_spread_rad)
        self.max_iterations = int(max_iterations)
        self.laplace_likelihood = bool(laplace_likelihood)

    def predict(self, motion, x, P, dt_s):
        """Propagate (n, d) states and (n, d, d) covariances over ``dt_s`` (n,) seconds."""
        x, P = _as_batch(x, P)
        return motion.predict(x, P, dt_s)

    def _linearise(self, meas, x, P, z):
        n, d = x.shape
        zhat = meas.h(x[:, :6])
        y = meas.residual(np.asarray(z, dtype=float), zhat)
        H = _pad_jacobian(meas.jacobian(x[:, :6]), d)
        R = _broadcast_R(meas, n)
        PHt = P @ np.swapaxes(H, -1, -2)
        S = _sym(H @ PHt + R)
        return y, H, R, PHt, S

    def innovation(self, meas, x, P, z):
        """Wrapped innovation ``y`` (n, dim) and its covariance ``S`` (n, dim, dim), for gating."""
        x, P = _as_batch(x, P)
        y, _, _, _, S = self._linearise(meas, x, P, z)
        return y, S

    def update(self, meas, x, P, z) -> UpdateResult:
        """Batched EKF update of rows (x[i], P[i]) with z[i]; see the class docstring."""
        x, P = _as_batch(x, P)
        n, d = x.shape
        y, H, R, PHt, S = self._linearise(meas, x, P, z)
        L, jitter = cholesky_with_jitter(S)
        S_used = S + jitter[:, None, None] * np.eye(S.shape[-1]) if jitter.any() else S
        Linv = lower_inverse(L)
        K = PHt @ (np.swapaxes(Linv, -1, -2) @ Linv)  # K = P H^T S^-1, S^-1 = L^-T L^-1
        x_new = x + _mv(K, y)
        IKH = np.eye(d) - K @ H
        Kt = np.swapaxes(K, -1, -2)
        P_new = IKH @ P @ np.swapaxes(IKH, -1, -2) + K @ R @ Kt
        ll, nis = gaussian_log_likelihood(y, L, Linv)
        if self.iterate_spread_rad is not None:
            it = self._iterate_diffuse(meas, x, P, z, H, S, x_new, P_new)
            if it is not None:
                rows, bx, bP, yl, Sl = it
                x_new, P_new = x_new.copy(), P_new.copy()
                x_new[rows], P_new[rows] = bx, bP
                if self.laplace_likelihood:
                    Ll, jl = cholesky_with_jitter(Sl)
                    y, S_used = y.copy(), S_used.copy()
                    y[rows], S_used[rows] = yl, Sl + jl[:, None, None] * np.eye(Sl.shape[-1])
                    ll, nis = ll.copy(), nis.copy()
                    ll[rows], nis[rows] = gaussian_log_likelihood(yl, Ll)
                    jitter = jitter.copy()
                    jitter[rows] = np.maximum(jitter[rows], jl)
        return UpdateResult(x_new, _positive_definite(P_new), y, S_used, ll, nis, jitter)

    def refine_innovation(self, meas, x, P, z, y, S):
        r"""Gating innovations of rows whose prior is diffuse in an angle, at the posterior mode.

        ``y`` (n, dim), ``S`` (n, dim, dim) are :meth:`innovation`'s (linearised at the
        prior mean). Rows that :meth:`update` iterates (``iterate_spread_rad``) get
        instead the Laplace approximation of the measurement's marginal density,
        linearised at the iterated posterior mode x*:

        .. math::  \tilde y = z \ominus h(x^*) + H^*(x^* - \hat x),\quad
                   \tilde S = H^* P H^{*T} + R

        so that :math:`\tilde y^T \tilde S^{-1} \tilde y` is the MAP cost (prior term
        plus measurement term) and the gate, the association weights and the IMM's mode
        likelihoods are those of the update that is made. Linearised at the prior mean,
        an elevation 44 deg above a height prior of 60 +- 150 m seen from 600 m is
        3 sigma (NIS 9, inside the gate), while the height it implies is 4.3 sigma of
        the prior. Other rows (and all rows with ``laplace_likelihood`` false) are
        returned as given.
        """
        if self.iterate_spread_rad is None or not self.laplace_likelihood:
            return y, S
        x, P = _as_batch(x, P)
        rows, m = self._diffuse(meas, S)
        if m is None:
            return y, S
        xr, Pr, zr = x[rows], P[rows], np.asarray(z, dtype=float)[rows]
        yr, Hr, Rr, PHt, Sr = self._linearise(m, xr, Pr, zr)
        try:
            K = PHt @ np.linalg.inv(Sr)
        except np.linalg.LinAlgError:
            return y, S
        out = self._gauss_newton(m, xr, Pr, zr, xr + _mv(K, yr), max_iterations=min(self.max_iterations, _GATE_ITERATIONS))
        if out is None:
            return y, S
        _, _, yl, Sl = out
        y, S = np.array(y, dtype=float, copy=True), np.array(S, dtype=float, copy=True)
        y[rows], S[rows] = yl, Sl
        return y, S

    def _iterate_diffuse(self, meas, x, P, z, H, S, x_ekf, P_ekf):
        """Gauss-Newton (iterated EKF) updates for rows whose prior is diffuse in an angle.

        Where the prior spreads a predicted angle by more than ``iterate_spread_rad``
        (sqrt of the diagonal of H P H^T; e.g. the height of an azimuth-only track,
        +-150 m, seen in elevation from 100 m away: +-57 deg), the measurement
        function is far from linear over the prior and the one-step EKF, linearised
        at the prior mean, lands short with a covariance from the wrong slope (an
        elevation of 67 deg moved a 60 m prior height to 142 m +- 9 m; the drone was
        at 225 m). Those rows get the iterated update (the MAP of prior x
        likelihood by Gauss-Newton, Bell & Cathey 1993):
        x_{i+1} = x^- + K_i (z - h(x_i) - H_i (x^- - x_i)), K_i from H_i = dh/dx at
        x_i, and the Joseph covariance with the last K_i, H_i. An iterate is kept
        only if it lowers the MAP cost below the one-step EKF's. With
        ``laplace_likelihood`` the rows' likelihood and NIS are then the Laplace
        approximation at the mode (see :meth:`refine_innovation`, which gives the
        association the same numbers); without it, those of the prior linearisation.

        Returns None (no row iterated) or ``(rows, x, P, y, S)`` for the iterated rows.
        """
        rows, m = self._diffuse(meas, S)
        if m is None:
            return None
        out = self._gauss_newton(m, x[rows], P[rows], np.asarray(z, dtype=float)[rows], x_ekf[rows], P_ekf[rows])
        return None if out is None else (rows,) + out

    def diffuse_rows(self, meas, S) -> np.ndarray:
        """Indices of the rows whose prior spreads a measured angle by more than
        ``iterate_spread_rad`` (sqrt of the diagonal of ``S``, (n, dim, dim), at the angle
        components of ``meas``): the rows :meth:`update` iterates."""
        mask = getattr(meas, "angle_mask", None)
        if self.iterate_spread_rad is None or mask is None or not np.any(mask) or not len(S):
            return np.zeros(0, np.int64)
        spread = np.sqrt(np.maximum(np.diagonal(S, axis1=-2, axis2=-1), 0.0))[..., np.asarray(mask, bool)]
        return np.flatnonzero(np.any(spread > self.iterate_spread_rad, axis=-1))

    def _diffuse(self, meas, S):
        """The diffuse rows and the measurement model of just those rows (None: no row, or a
        per-row model that cannot be subset)."""
        rows = self.diffuse_rows(meas, S)
        if not len(rows):
            return rows, None
        if getattr(meas, "n_rows", 1) == 1:
            return rows, meas
        take = getattr(meas, "take", None)
        return rows, (None if take is None else take(rows))

    def _gauss_newton(self, m, xp, Pp, zr, x_start, P_start=None, max_iterations=None):
        """Gauss-Newton from ``x_start`` (the one-step EKF posterior, covariance ``P_start``)
        to the MAP of N(x; xp, Pp) x N(zr; h(x), R), rows (n, d) at once.

        Returns ``(x*, P*, y*, S*)``: the best iterate (an iterate is kept only where it
        lowers the MAP cost), its Joseph covariance (None when ``P_start`` is None: the
        gate needs none), and the Laplace innovation ``y* = zr - h(x*) + H*(x* - xp)``
        with ``S* = H* Pp H*^T + R`` linearised there; None where the prior does not invert.
        """
        n, d = xp.shape
        R = _broadcast_R(m, n)
        Rinv = np.linalg.inv(R)
        try:
            Pinv = np.linalg.inv(Pp)
        except np.linalg.LinAlgError:
            return None

        def cost(xi):
            r = m.residual(zr, m.h(xi[:, :6]))
            dx = xi - xp
            return np.sum(dx * _mv(Pinv, dx), -1) + np.sum(r * _mv(Rinv, r), -1)

        xi = np.array(x_start, dtype=float, copy=True)
        best_x, best_c = xi.copy(), cost(xi)
        # gain and slope of each row's best iterate: its Joseph covariance is formed once, at the end
        best_K = np.zeros((n, d, R.shape[-1])) if P_start is not None else None
        best_H = np.zeros((n, R.shape[-1], d)) if P_start is not None else None
        improved = np.zeros(n, bool)
        active = np.ones(n, bool)
        for _ in range(self.max_iterations if max_iterations is None else int(max_iterations)):
            Hi = _pad_jacobian(m.jacobian(xi[:, :6]), d)
            r = m.residual(zr, m.h(xi[:, :6]))
            PHt = Pp @ np.swapaxes(Hi, -1, -2)
            Si = _sym(Hi @ PHt + R)
            try:
                Ki = PHt @ np.linalg.inv(Si)
            except np.linalg.LinAlgError:
                break
            x_next = xp + _mv(Ki, r - _mv(Hi, xp - xi))
            c = cost(x_next)
            better = active & np.isfinite(c) & (c < best_c)
            if better.any():
                best_x[better] = x_next[better]
                if best_K is not None:
                    best_K[better], best_H[better] = Ki[better], Hi[better]
                improved |= better
                step = np.abs(best_c[better] - c[better])
                best_c[better] = c[better]
                done = np.zeros(n, bool)
                done[np.flatnonzero(better)[step < 1e-6]] = True
                active &= ~done
            active &= better
            if not active.any():
                break
            xi = np.where(active[:, None], x_next, xi)
        best_P = None
        if P_start is not None:
            best_P = np.array(P_start, dtype=float, copy=True)
            if improved.any():
                K, Hb = best_K[improved], best_H[improved]
                IKH = np.eye(d) - K @ Hb
                best_P[improved] = IKH @ Pp[improved] @ np.swapaxes(IKH, -1, -2) + K @ R[improved] @ np.swapaxes(K, -1, -2)
        Hs = _pad_jacobian(m.jacobian(best_x[:, :6]), d)
        ys = m.residual(zr, m.h(best_x[:, :6])) + _mv(Hs, best_x - xp)
        Ss = _sym(Hs @ Pp @ np.swapaxes(Hs, -1, -2) + R)
        return best_x, best_P, ys, Ss


def _circular_weighted_mean(Z: np.ndarray, w: np.ndarray, angle_mask: np.ndarray) -> np.ndarray:
    """Weighted mean over sigma points (axis 0) of Z (k, n, dim); angles by circular mean."""
    k = Z.shape[0]
    mean = (w @ Z.reshape(k, -1)).reshape(Z.shape[1:])
    if np.any(angle_mask):
        A = Z[..., angle_mask]
        s = (w @ np.sin(A).reshape(k, -1)).reshape(A.shape[1:])
        c = (w @ np.cos(A).reshape(k, -1)).reshape(A.shape[1:])
        mean[..., angle_mask] = np.arctan2(s, c)
    return mean


class UKF:
    r"""Unscented Kalman filter with Merwe scaled sigma points, batched over rows.

    Sigma points :math:`\mathcal X_0 = \hat x`, :math:`\mathcal X_{\pm i} = \hat x \pm
    [\sqrt{(d + \lambda) P}]_i`, :math:`\lambda = \alpha^2 (d + \kappa) - d`, weights
    :math:`W^m_0 = \lambda/(d+\lambda)`, :math:`W^c_0 = W^m_0 + 1 - \alpha^2 + \beta`,
    :math:`W_i = 1/(2(d+\lambda))`. Defaults :math:`\alpha = 1, \beta = 2, \kappa = 0`
    keep every covariance weight non-negative, so the joint sigma-point
    covariance is PSD. Then

    .. math::

        \hat z = \textstyle\sum_i W^m_i \mathcal Z_i \ \text{(angles: }
        \operatorname{atan2}(\sum W^m_i \sin, \sum W^m_i \cos)\text{)},\quad
        S = \textstyle\sum_i W^c_i (\mathcal Z_i \ominus \hat z)(\cdot)^T + R,\quad
        P_{xz} = \textstyle\sum_i W^c_i (\mathcal X_i - \hat x)(\mathcal Z_i \ominus \hat z)^T

    and with the statistical linearisation :math:`H = P_{xz}^T P^{-1}`,
    :math:`R_e = S - H P H^T`, :math:`K = P_{xz} S^{-1}` the Joseph form
    :math:`P^+ = (I-KH)P(I-KH)^T + K R_e K^T` (equal to :math:`P - K S K^T`, but
    PSD by construction).
    """

    name = "ukf"
    additive_noise = True  # S = sum W (Z - zhat)(Z - zhat)^T + R (see Filter)

    def __init__(self, alpha: float = 1.0, beta: float = 2.0, kappa: float = 0.0):
        if not alpha > 0:
            raise ValueError(f"UKF alpha must be > 0, got {alpha!r}")
        self.alpha, self.beta, self.kappa = float(alpha), float(beta), float(kappa)

    def weights(self, d: int):
        """Mean and covariance weights (2d+1,) and the scaling ``d + lambda``."""
        lam = self.alpha**2 * (d + self.kappa) - d
        c = d + lam
        if not c > 0:
            raise ValueError(f"UKF parameters give d + lambda = {c} <= 0 for d = {d}")
        wm = np.full(2 * d + 1, 0.5 / c)
        wc = wm.copy()
        wm[0] = lam / c
        wc[0] = lam / c + 1.0 - self.alpha**2 + self.beta
        return wm, wc, c

    def sigma_points(self, x, P):
        """Sigma points (2d+1, n, d) of rows (x, P), Merwe order (centre, +cols, -cols)."""
        x, P = _as_batch(x, P)
        d = x.shape[1]
        _, _, c = self.weights(d)
        L, _ = cholesky_with_jitter(c * P)
        cols = np.swapaxes(L, -1, -2)  # cols[n, i] = i-th column of L
        return np.concatenate([x[None], x[None] + np.moveaxis(cols, 1, 0), x[None] - np.moveaxis(cols, 1, 0)], 0)

    def predict(self, motion, x, P, dt_s):
        """Propagate through the (linear) motion model: exact, no sigma points needed."""
        x, P = _as_batch(x, P)
        return motion.predict(x, P, dt_s)

    def _transform(self, meas, x, P, z):
        n, d = x.shape
        wm, wc, _ = self.weights(d)
        X = self.sigma_points(x, P)  # (k, n, d)
        Z = meas.h(X[..., :6])  # (k, n, dim)
        angle_mask = np.asarray(getattr(meas, "angle_mask", np.zeros(Z.shape[-1], bool)), dtype=bool)
        zhat = _circular_weighted_mean(Z, wm, angle_mask)
        dZ = meas.residual(Z, zhat[None])
        dX = X - x[None]
        R = _broadcast_R(meas, n)
        dZn = np.moveaxis(dZ, 0, 1)  # (n, k, dim)
        dXw = np.moveaxis(dX * wc[:, None, None], 0, 1)  # (n, k, d), weighted
        S = _sym(np.swapaxes(dZn * wc[None, :, None], 1, 2) @ dZn + R)
        Pxz = np.swapaxes(dXw, 1, 2) @ dZn
        y = meas.residual(np.asarray(z, dtype=float), zhat)
        return y, S, Pxz

    def innovation(self, meas, x, P, z):
        """Wrapped innovation (n, dim) and its unscented covariance (n, dim, dim)."""
        x, P = _as_batch(x, P)
        y, S, _ = self._transform(meas, x, P, z)
        return y, S

    def update(self, meas, x, P, z) -> UpdateResult:
        """Batched unscented update; see the class docstring."""
        x, P = _as_batch(x, P)
        d = x.shape[1]
        y, S, Pxz = self._transform(meas, x, P, z)
        L, jitter = cholesky_with_jitter(S)
        S_used = S + jitter[:, None, None] * np.eye(S.shape[-1]) if jitter.any() else S
        Linv = lower_inverse(L)
        K = Pxz @ (np.swapaxes(Linv, -1, -2) @ Linv)
        x_new = x + _mv(K, y)
        # Statistical linearisation H = Pxz^T P^-1 (P SPD after a predict), R_e = S - H P H^T.
        LP, _ = cholesky_with_jitter(P)
        LPinv = lower_inverse(LP)
        H = np.swapaxes(np.swapaxes(LPinv, -1, -2) @ (LPinv @ Pxz), -1, -2)
        Re = _sym(S_used - H @ Pxz)
        IKH = np.eye(d) - K @ H
        P_new = IKH @ P @ np.swapaxes(IKH, -1, -2) + K @ Re @ np.swapaxes(K, -1, -2)
        ll, nis = gaussian_log_likelihood(y, L, Linv)
        return UpdateResult(x_new, _positive_definite(P_new), y, S_used, ll, nis, jitter)


FILTERS = {"ekf": EKF, "ukf": UKF}


def filter_from_config(spec) -> Any:
    """A filter from a name (``"ekf"``, ``"ukf"``) or ``{"name": "ukf", "alpha": ...}``.

    Objects with ``update`` and ``predict`` are returned unchanged.
    """
    if hasattr(spec, "update") and hasattr(spec, "predict"):
        return spec
    if isinstance(spec, str):
        name, params = spec, {}
    elif isinstance(spec, dict):
        params = dict(spec)
        name = params.pop("name", params.pop("type", None))
    else:
        raise ValueError(f"filter config must be a name or a mapping, got {spec!r}")
    key = str(name).lower()
    if key not in FILTERS:
        raise ValueError(f"unknown filter {name!r}; known: {sorted(FILTERS)}")
    try:
        return FILTERS[key](**params)
    except TypeError as exc:
        raise ValueError(f"bad parameters for filter {name!r}: {exc}") from None
