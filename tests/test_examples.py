"""The examples run and do what their docstrings say."""
import importlib.util
import pathlib

import numpy as np

from droneshield.sim.scenario import load_scenario, simulate

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_quickstart_tracks_every_passive_drone_within_tens_of_metres(capsys):
    scores = _load("quickstart").main("passive-only", seed=1, duration_s=25.0)
    assert scores["rmse_m"] is not None and scores["rmse_m"] < 30.0
    assert "track" in capsys.readouterr().out


def test_a_user_written_motion_model_plugs_into_the_tracker():
    mod = _load("custom_motion_model")
    model = mod.AnisotropicCV(1.0, 4.0)
    x = np.array([[0.0, 0, 0, 1, 2, 3]])
    P = np.eye(6)[None]
    x1, P1 = model.predict(x, P, np.array([2.0]))
    assert np.allclose(x1[0, :3], [2.0, 4.0, 6.0])
    assert np.all(np.linalg.eigvalsh(P1[0]) > 0)
    confirmed = mod.main(duration_s=20.0)
    n_drones = len(simulate(load_scenario("radar").with_duration(20.0), seed=3).object_ids)
    assert 0.8 * n_drones <= len(confirmed) <= 1.2 * n_drones
