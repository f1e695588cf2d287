r"""Posterior Cramér–Rao bound of a simulated trajectory: filtering and smoothing.

Frame and units: ENU m, m/s, s; sensor sigmas as in :class:`Sensor`.

Given the truth trajectory and the measurement schedule (which sensor
reports at which time), the Fisher information of the whole trajectory is
block tridiagonal: a prior on the first state, the motion model's
:math:`(F_k, Q_k)` between consecutive times, and
:math:`H_k^T R_k^{-1} H_k` at each report with the Jacobian of the tracker's
own measurement model evaluated on the truth (Tichavský, Muravchik, Nehorai
1998; the expectation over the state replaced by its value on the truth).

* **Filtering bound** (the information recursion of
  :func:`droneshield.evaluation.crlb.posterior_crlb`, here for any linear
  6-D motion model):
  :math:`J_{k+1} = (Q_k + F_k J_k^{-1} F_k^T)^{-1} + \sum H^T R^{-1} H`.
* **Smoothing bound**: the diagonal blocks of the inverse of the full
  trajectory information. For this linear-Gaussian structure they are
  exactly the Rauch–Tung–Striebel backward pass run on the filtering bounds:
  :math:`B^s_k = B_k + C_k (B^s_{k+1} - B_{k+1|k}) C_k^T`,
  :math:`C_k = B_k F_k^T B_{k+1|k}^{-1}`.

Shared pieces (the sensors' Jacobians and noise covariances) are imported
from :mod:`droneshield.evaluation.crlb`.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from droneshield.core.types import Site

from .crlb import measurement_covariance, state_jacobian

__all__ = ["PcrlbBounds", "trajectory_pcrlb"]


@dataclass(frozen=True)
class PcrlbBounds:
    """Bounds at times ``t_s`` (K,): covariances (K, 6, 6) and position RMSE bounds (K,) m."""

    t_s: np.ndarray
    filter_cov: np.ndarray
    smooth_cov: np.ndarray

    @property
    def filter_rmse_pos_m(self) -> np.ndarray:
        return np.sqrt(np.trace(self.filter_cov[:, :3, :3], axis1=1, axis2=2))

    @property
    def smooth_rmse_pos_m(self) -> np.ndarray:
        return np.sqrt(np.trace(self.smooth_cov[:, :3, :3], axis1=1, axis2=2))


def trajectory_pcrlb(
    site: Site,
    t_s,
    states_enu,
    reports: Sequence[Sequence[str]] | Mapping[int, Sequence[str]],
    motion=None,
    prior_cov: np.ndarray | None = None,
) -> PcrlbBounds:
    """Filtering and smoothing PCRLB along a true trajectory.

    ``t_s`` (K,) increasing times (s); ``states_enu`` (K, 6) true states at
    those times; ``reports[k]``: the sensor ids that report at ``t_s[k]``
    (possibly none). ``motion``: a 6-D linear motion model (default
    constant velocity, q = 1 m^2/s^3). ``prior_cov`` (6, 6): bound before the
    first report (default 1e6 m^2, 1e4 m^2/s^2: nearly no prior).
    """
    from droneshield.tracking.motion import ConstantVelocity

    motion = ConstantVelocity() if motion is None else motion
    t = np.asarray(t_s, dtype=float)
    X = np.asarray(states_enu, dtype=float).reshape(-1, 6)
    K = t.size
    sensors = site.sensors_by_id()
    B0 = np.diag([1e6] * 3 + [1e4] * 3) if prior_cov is None else np.asarray(prior_cov, dtype=float)
    filt = np.empty((K, 6, 6))
    pred = np.empty((K, 6, 6))
    F = np.asarray(motion.transition(np.diff(t)), float)[:, :6, :6] if K > 1 else np.zeros((0, 6, 6))
    Q = np.asarray(motion.process_noise(np.diff(t)), float)[:, :6, :6] if K > 1 else np.zeros((0, 6, 6))
    J = np.linalg.inv(B0)
    for k in range(K):
        if k > 0:
            Bp = F[k - 1] @ filt[k - 1] @ F[k - 1].T + Q[k - 1]
            pred[k] = 0.5 * (Bp + Bp.T)
            J = np.linalg.inv(pred[k])
        else:
            pred[k] = B0
        for sid in reports[k]:
            s = sensors[sid]
            H = state_jacobian(s, X[k : k + 1])[0]
            J = J + H.T @ np.linalg.solve(measurement_covariance(s), H)
        J = 0.5 * (J + J.T)
        filt[k] = np.linalg.inv(J)
    smooth = filt.copy()
    for k in range(K - 2, -1, -1):
        C = np.linalg.solve(pred[k + 1], F[k] @ filt[k]).T
        S = filt[k] + C @ (smooth[k + 1] - pred[k + 1]) @ C.T
        smooth[k] = 0.5 * (S + S.T)
    return PcrlbBounds(t, filt, smooth)
