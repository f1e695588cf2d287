r"""Motion models of the smoother that describe how multirotors fly (ENU m, m/s, s).

:class:`VerticalOUVelocity`: nearly constant velocity horizontally (white-noise
acceleration, as :class:`~droneshield.tracking.motion.ConstantVelocity`), and
an Ornstein–Uhlenbeck (first-order Gauss–Markov, Singer-like) **vertical
velocity**

.. math::
    \dot u = v_u,\qquad \dot v_u = -v_u / \tau_v + w,\qquad w \sim \text{white}(q_z)

so the climb rate reverts to zero with time constant :math:`\tau_v` and has
the stationary spread :math:`\sigma_v^2 = q_z \tau_v / 2`. Why: a multirotor
holds altitude between legs and changes it in bounded climbs and descents
(the simulator's classes: climb / descent rates 2-12 m/s, vertical
accelerations 2-6 m/s^2, ``sim/intents.py`` ``LIMITS``), so a climb rate is
not kept for tens of seconds unless the detections say so. The random-walk
vertical velocity of CV lets a smoother carry a climb rate seen later back
through a stretch where height is unobserved (azimuth-only bearings) and
extrapolate the height linearly; under this model the backward extrapolation
levels off after a few :math:`\tau_v`, with a height variance that grows like
:math:`2 \sigma_v^2 \tau_v \, |\Delta t|` (a random walk of the height) instead
of :math:`q_z |\Delta t|^3 / 3`. Height itself is not pulled towards any value.

Exact discretisation over :math:`\Delta t`, :math:`E = e^{-\Delta t/\tau_v}`
(the same as :class:`~droneshield.tracking.motion.NearHover` on one axis):

.. math::
    u' = u + \tau_v (1 - E)\, v_u,\qquad v_u' = E\, v_u

    Q_{vv} = \tfrac{q_z\tau_v}{2}(1 - E^2),\quad Q_{uv} = \tfrac{q_z\tau_v^2}{2}(1 - E)^2,\quad
    Q_{uu} = q_z\tau_v^3\left[x - 2(1 - E) + \tfrac{1}{2}(1 - E^2)\right],\ x = \Delta t/\tau_v

For :math:`\Delta t \ll \tau_v` this is CV with density :math:`q_z` on the up
axis, so short-term behaviour (the per-segment process-noise scales, the
per-step whitening that keeps the axes apart) is the same as the CV model's.
As :math:`\tau_v \to \infty` it is CV.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..motion import ConstantVelocity, _as_dt, _LinearPredict, _ou_pos_integral

__all__ = ["VerticalOUVelocity"]


@dataclass(frozen=True)
class VerticalOUVelocity(_LinearPredict):
    """CV horizontally (``q_mps2``, m^2/s^3), OU vertical velocity (``q_vertical_mps2``, ``tau_vertical_s``).

    State ``[e, n, u, ve, vn, vu]`` ENU (m, m/s). ``sigma_vertical_mps`` is
    the stationary standard deviation of the climb rate,
    ``sqrt(q_vertical_mps2 * tau_vertical_s / 2)``.
    """

    q_mps2: float = 3.0
    q_vertical_mps2: float = 0.3
    tau_vertical_s: float = 10.0
    name: str = "cv+ou-vertical"
    state_dim: int = field(default=6, init=False)

    def __post_init__(self):
        if not self.tau_vertical_s > 0:
            raise ValueError(f"tau_vertical_s must be > 0 seconds, got {self.tau_vertical_s!r}")
        if not (self.q_mps2 >= 0 and self.q_vertical_mps2 >= 0):
            raise ValueError(f"process-noise densities must be >= 0 m^2/s^3, got {self.q_mps2!r}, "
                             f"{self.q_vertical_mps2!r}")

    @property
    def sigma_vertical_mps(self) -> float:
        return float(np.sqrt(self.q_vertical_mps2 * self.tau_vertical_s / 2.0))

    def _horizontal(self) -> ConstantVelocity:
        return ConstantVelocity(self.q_mps2, q_vertical_mps2=0.0)

    def transition(self, dt_s):
        dt = _as_dt(dt_s)
        F = self._horizontal().transition(dt)
        tau = self.tau_vertical_s
        F[:, 2, 5] = -tau * np.expm1(-dt / tau)
        F[:, 5, 5] = np.exp(-dt / tau)
        return F

    def process_noise(self, dt_s):
        dt = _as_dt(dt_s)
        Q = self._horizontal().process_noise(dt)
        tau, q = self.tau_vertical_s, self.q_vertical_mps2
        x = dt / tau
        om = -np.expm1(-x)  # 1 - E
        Q[:, 5, 5] = 0.5 * q * tau * -np.expm1(-2.0 * x)
        Q[:, 2, 5] = Q[:, 5, 2] = 0.5 * q * tau**2 * om * om
        Q[:, 2, 2] = q * tau**3 * _ou_pos_integral(x)
        return Q

    def first_state_prior(self):
        """The stationary climb rate before any detection: ``v_u ~ N(0, sigma_v^2)`` (``(H, mean, cov)``)."""
        H = np.zeros((1, 6))
        H[0, 5] = 1.0
        return H, np.zeros(1), np.array([[self.sigma_vertical_mps**2]])
