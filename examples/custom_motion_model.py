"""Swap an estimator: a user-written motion model passed to the tracker as an object.

A motion model is one small class (see ``droneshield.tracking.motion.MotionModel``):
``name``, ``state_dim``, ``transition(dt_s)`` and ``process_noise(dt_s)`` over an
(n,) array of time steps, and ``predict(x, P, dt_s)`` for all tracks at once.
This one is a constant-velocity model whose acceleration noise is larger
vertically (drones climb and dive harder than they turn).

Run:  python examples/custom_motion_model.py
"""
import numpy as np

from droneshield.sim.scenario import load_scenario, simulate
from droneshield.tracking import Tracker


class AnisotropicCV:
    """Nearly constant velocity in ENU with per-axis white-noise acceleration (m^2/s^3)."""

    name = "anisotropic-cv"
    state_dim = 6

    def __init__(self, q_horizontal_mps2: float = 1.0, q_vertical_mps2: float = 4.0):
        self.q = np.array([q_horizontal_mps2, q_horizontal_mps2, q_vertical_mps2])

    def transition(self, dt_s):
        dt = np.atleast_1d(np.asarray(dt_s, float))
        F = np.tile(np.eye(6), (dt.size, 1, 1))
        F[:, [0, 1, 2], [3, 4, 5]] = dt[:, None]
        return F

    def process_noise(self, dt_s):
        dt = np.atleast_1d(np.asarray(dt_s, float))[:, None]
        Q = np.zeros((dt.shape[0], 6, 6))
        i = np.arange(3)
        Q[:, i, i] = self.q * dt**3 / 3.0  # exact discrete white-noise acceleration
        Q[:, i, i + 3] = Q[:, i + 3, i] = self.q * dt**2 / 2.0
        Q[:, i + 3, i + 3] = self.q * dt
        return Q

    def predict(self, x, P, dt_s):
        F, Q = self.transition(dt_s), self.process_noise(dt_s)
        x = np.einsum("nij,nj->ni", F, x)
        P = F @ P @ np.swapaxes(F, 1, 2) + Q
        return x, 0.5 * (P + np.swapaxes(P, 1, 2))


def main(duration_s: float = 30.0):
    sim = simulate(load_scenario("radar").with_duration(duration_s), seed=3)
    tracker = Tracker(sim.site, motion=AnisotropicCV())
    by_time = {}
    for det in sim.detections:
        by_time.setdefault(det.t, []).append(det)
    for t in sorted(by_time):
        tracker.process(by_time[t])
    confirmed = tracker.tracks("confirmed")
    print(f"{len(confirmed)} confirmed tracks with a user-defined motion model")
    return confirmed


if __name__ == "__main__":
    main()
