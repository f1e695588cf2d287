r"""Factors of the smoothing graphs: motion, measurements (every detection kind), static points.

Frame and units: states ``[e, n, u, ve, vn, vu]`` ENU m and m/s; measurement
values in the units of :mod:`droneshield.tracking.measurements` (radians,
metres, pixels); times in seconds.

What each factor constrains:

* **motion** between consecutive states :math:`x_k, x_{k+1}` a time
  :math:`\Delta t` apart: :math:`x_{k+1} - F x_k \sim N(0, Q)` with the exact
  discrete :math:`F, Q` of the motion model (white-noise acceleration for CV;
  turn and hover models are linear too). Whitened with
  :math:`W = L^{-1}`, :math:`L L^T = Q`, so the factor is linear and exact:
  :func:`motion_rows` gives :math:`(-W F, W)`; :func:`motion_factor` wraps the
  same rows as a GTSAM ``JacobianFactor`` inside a ``LinearContainerFactor``
  (linearisation point zero, so its error is exact everywhere).
* **measurement** of one detection on one state: :math:`z - h(x) \sim N(0, R)`
  with ``h``, its Jacobian and the wrapped residual taken from the tracker's
  measurement model (the same code path, including the acoustic propagation
  delay inside ``AcousticAzElModel``), optionally plus a sensor azimuth bias
  variable (:math:`z_{az} = h_{az}(x) + b`) and a sensor position offset
  (:math:`h(p - o)`), with a robust kernel. :func:`measurement_custom_factor`
  builds it as a ``gtsam.CustomFactor`` (Jacobians assigned as ``H[i] = J``
  with exact shape, never appended); :func:`linearised_measurement_factor`
  freezes it at a linearisation point for the incremental smoother.
* **static point**: the same measurement on a 3-D point (an emitter on the
  ground), velocity fixed at zero.
"""
from __future__ import annotations

import gtsam
import numpy as np

from .engine import KERNELS, default_threshold

__all__ = [
    "linearised_measurement_factor",
    "measurement_custom_factor",
    "motion_factor",
    "motion_rows",
    "noise_model",
    "numeric_jacobian",
]


def motion_rows(motion, dt_s) -> tuple:
    """Whitened motion rows ``(A_prev (n, 6, 6), A_next (n, 6, 6))`` for time steps ``dt_s`` (n,) s.

    The residual ``A_prev x_k + A_next x_{k+1}`` is N(0, I) under the model:
    ``A_prev = -W F``, ``A_next = W``, ``W = chol(Q)^-1``.
    """
    dt = np.atleast_1d(np.asarray(dt_s, dtype=float))
    F = np.asarray(motion.transition(dt), dtype=float)[:, :6, :6]
    Q = np.asarray(motion.process_noise(dt), dtype=float)[:, :6, :6]
    Q = 0.5 * (Q + np.swapaxes(Q, 1, 2))
    # a tiny floor keeps W finite for dt -> 0 (simultaneous detections merged into one state)
    Q = Q + np.eye(6)[None] * 1e-12
    W = np.linalg.inv(np.linalg.cholesky(Q))
    return -W @ F, W


def motion_factor(key_prev: int, key_next: int, motion, dt_s: float) -> gtsam.LinearContainerFactor:
    """The motion factor between two 6-D state keys as a GTSAM nonlinear factor (exact, linear)."""
    Aa, Ab = motion_rows(motion, [dt_s])
    jf = gtsam.JacobianFactor(int(key_prev), np.ascontiguousarray(Aa[0]), int(key_next), np.ascontiguousarray(Ab[0]),
                              np.zeros(6), gtsam.noiseModel.Unit.Create(6))
    zero = gtsam.Values()
    zero.insert(int(key_prev), np.zeros(6))
    zero.insert(int(key_next), np.zeros(6))
    return gtsam.LinearContainerFactor(jf, zero)


def noise_model(sigmas, kernel: str = "huber", k: float | None = None):
    """Diagonal GTSAM noise model with standard deviations ``sigmas`` and a robust kernel."""
    base = gtsam.noiseModel.Diagonal.Sigmas(np.asarray(sigmas, dtype=float))
    if kernel == "none":
        return base
    if kernel not in KERNELS:
        raise ValueError(f"unknown robust kernel {kernel!r}; known: {sorted(KERNELS)}")
    k = default_threshold(kernel, len(np.atleast_1d(sigmas))) if k is None else float(k)
    if kernel == "huber":
        est = gtsam.noiseModel.mEstimator.Huber.Create(k)
    elif kernel == "cauchy":
        est = gtsam.noiseModel.mEstimator.Cauchy.Create(k)
    else:
        raise ValueError(f"unknown robust kernel {kernel!r}; known: {sorted(KERNELS)}")
    return gtsam.noiseModel.Robust.Create(est, base)


def measurement_custom_factor(model, z, key: int, kernel: str = "huber", point: bool = False,
                              bias_key: int | None = None) -> gtsam.CustomFactor:
    """One detection as a ``gtsam.CustomFactor`` on a 6-D state (or a 3-D point when ``point``).

    ``model`` is a one-row measurement model, ``z`` its (dim,) measurement.
    The error is ``h(x) [+ bias on the azimuth] - z`` (wrapped); GTSAM whitens it
    with the model's R and applies the robust kernel.
    """
    z = np.asarray(z, dtype=float).reshape(1, -1)
    dim = int(model.dim)
    sig = np.sqrt(np.diag(np.broadcast_to(model.R(), (1, dim, dim))[0]))
    keys = [int(key)] + ([int(bias_key)] if bias_key is not None else [])

    def error(this, values, H):
        v = values.atVector(keys[0])
        x = np.concatenate([v, np.zeros(3)])[None] if point else v[None]
        zhat = np.array(model.h(x), dtype=float)
        if bias_key is not None:
            zhat[0, 0] += values.atVector(keys[1])[0]
        e = -model.residual(z, zhat)[0]  # h - z, angles wrapped
        if H is not None:
            J = np.asarray(model.jacobian(x), dtype=float)[0]
            H[0] = np.ascontiguousarray(J[:, :3] if point else J, dtype=np.float64)
            if bias_key is not None:
                Jb = np.zeros((dim, 1))
                Jb[0, 0] = 1.0
                H[1] = Jb
        return e

    return gtsam.CustomFactor(noise_model(sig, kernel), keys, error)


def linearised_measurement_factor(model, z, key: int, x_lin: np.ndarray, kernel: str = "huber") -> gtsam.LinearContainerFactor:
    """One detection linearised at the 6-D state ``x_lin``, as an exact-linear GTSAM factor.

    Used by the fixed-lag smoother, where a Python factor called back from
    inside iSAM2 would cost more than the whole step budget. The robust
    weight is fixed at the linearisation point.
    """
    from .engine import robust_weight

    x = np.asarray(x_lin, dtype=float).reshape(1, 6)
    z = np.asarray(z, dtype=float).reshape(1, -1)
    dim = int(model.dim)
    sig = np.sqrt(np.diag(np.broadcast_to(model.R(), (1, dim, dim))[0]))
    r = model.residual(z, model.h(x))[0] / sig
    J = np.asarray(model.jacobian(x), dtype=float)[0] / sig[:, None]
    sw = np.sqrt(robust_weight(np.linalg.norm(r), kernel, dim=dim))
    # error(x) = J (x - x_lin) - r  ->  JacobianFactor on x with b = J x_lin + r (linearisation point zero)
    jf = gtsam.JacobianFactor(int(key), np.ascontiguousarray(J * sw), (J @ x[0] + r) * sw, gtsam.noiseModel.Unit.Create(dim))
    zero = gtsam.Values()
    zero.insert(int(key), np.zeros(6))
    return gtsam.LinearContainerFactor(jf, zero)


def numeric_jacobian(fun, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian of ``fun`` (R^n -> R^m) at ``x`` (evaluate away from angle wrap-around)."""
    x = np.asarray(x, dtype=float)
    f0 = np.asarray(fun(x), dtype=float)
    J = np.empty((f0.size, x.size))
    for i in range(x.size):
        step = eps * max(1.0, abs(x[i]))
        xp, xm = x.copy(), x.copy()
        xp[i] += step
        xm[i] -= step
        d = np.asarray(fun(xp), dtype=float) - np.asarray(fun(xm), dtype=float)
        J[:, i] = d / (2 * step)
    return J
