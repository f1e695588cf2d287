"""Quickstart: simulate a scenario, feed the streaming tracker, read snapshots.

Run:  python examples/quickstart.py [scenario] [seed]

Frame: ENU metres about the site origin; times in seconds.
"""
import sys

from droneshield.evaluation.tracking_metrics import evaluate_tracks
from droneshield.sim.scenario import load_scenario, simulate
from droneshield.tracking import Tracker


def main(scenario_name: str = "passive-only", seed: int = 1, duration_s: float = 40.0) -> dict:
    sim = simulate(load_scenario(scenario_name).with_duration(duration_s), seed=seed)

    tracker = Tracker(sim.site, {"motion": "imm", "filter": "ekf", "associator": "gnn"})
    snapshots = []
    # An integrator would feed whatever arrived since the last call; here, one simulated second at a time.
    t_next, batch = 1.0, []
    for det in sim.detections:
        if det.t >= t_next:
            snapshots += tracker.process(batch)
            batch, t_next = [], t_next + 1.0
        batch.append(det)
    snapshots += tracker.process(batch)
    snapshots += tracker.flush()

    for snap in tracker.tracks("confirmed"):
        e, n, u = snap.position
        print(f"track {snap.track}: t={snap.t:6.2f} s  ENU=({e:7.1f}, {n:7.1f}, {u:6.1f}) m  sensors={list(snap.sensors)}")
    scores = evaluate_tracks(sim.truth, [s for s in snapshots if s.status == "confirmed"]).summary()
    print({k: scores[k] for k in ("gospa_mean", "rmse_m", "id_switches", "nees_mean")})
    print("rejected detections:", {k: v for k, v in tracker.stats.get("rejected", {}).items() if v})
    return scores


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "passive-only", int(sys.argv[2]) if len(sys.argv) > 2 else 1)
