"""Factors of the smoothing graphs: every Jacobian against a numeric one; GTSAM factors agree with ours."""
import json
import subprocess
import sys

import gtsam
import numpy as np
import pytest
from droneshield.core.camera import Intrinsics
from droneshield.core.types import Detection, Orientation, Sensor
from droneshield.tracking.measurements import measurement_for
from droneshield.tracking.motion import ConstantVelocity, CoordinatedTurn, NearHover
from droneshield.tracking.smoothing.engine import (
    LeastSquaresProblem,
    default_threshold,
    robust_loss,
    robust_weight,
)
from droneshield.tracking.smoothing.factors import motion_rows, numeric_jacobian

X = np.array([420.0, 610.0, 95.0, 7.0, -4.0, 1.5])

SENSORS = {
    "rf": (Sensor("rf1", "rf", (10.0, -20.0, 3.0), sigma_az_deg=1.5), {"az_deg": 31.0}),
    "rf_el": (Sensor("rf2", "rf", (10.0, -20.0, 3.0), sigma_az_deg=1.5, sigma_el_deg=2.0), {"az_deg": 31.0, "el_deg": 8.0}),
    "radar": (Sensor("r1", "radar", (0.0, 0.0, 0.0), sigma_az_deg=0.3, sigma_el_deg=0.3, sigma_range_m=3.0),
              {"az_deg": 35.0, "el_deg": 7.0, "range_m": 760.0}),
    "acoustic": (Sensor("a1", "acoustic", (150.0, 150.0, 2.0), sigma_az_deg=2.0, sigma_el_deg=3.0),
                 {"az_deg": 30.0, "el_deg": 9.0}),
    "camera": (Sensor("c1", "camera", (0.0, 0.0, 5.0), sigma_px=2.0, orientation=Orientation(yaw=35.0, pitch=6.0),
                      intrinsics=Intrinsics(1000.0, 1000.0, 960.0, 540.0, 1920, 1080, (-0.1, 0.01, 0.0, 0.0, 0.0))),
               {"bbox": (900.0, 500.0, 940.0, 530.0)}),
    "adsb": (Sensor("ad", "adsb", (0.0, 0.0, 0.0), sigma_pos_m=10.0), {"position": (400.0, 600.0, 100.0)}),
}


def _model(kind):
    sensor, fields = SENSORS[kind]
    return measurement_for(sensor, [Detection(t=0.0, sensor=sensor.id, id=0, **fields)])


def _dense_jacobian(problem, x):
    A, b = problem.linearise(x).jacobian()
    return A, b


@pytest.mark.parametrize("kind", sorted(SENSORS))
def test_measurement_jacobian_matches_numeric_derivative_of_whitened_error(kind):
    model, z = _model(kind)
    sig = np.sqrt(np.diag(np.broadcast_to(model.R(), (1, model.dim, model.dim))[0]))
    p = LeastSquaresProblem()
    v = p.add_variables(X[None])
    p.add_measurements(model, z, v, kernel="none")
    A, b = _dense_jacobian(p, X)

    def whitened_error(x):  # h(x) - z, wrapped, over sigma
        return -model.residual(z, model.h(x[None]))[0] / sig

    assert np.allclose(A, numeric_jacobian(whitened_error, X), rtol=1e-5, atol=1e-7)
    assert np.allclose(b, -whitened_error(X), atol=1e-12)


@pytest.mark.parametrize("kind", ["rf_el", "acoustic", "radar", "camera"])
def test_sensor_offset_and_bias_jacobians_match_numeric(kind):
    model, z = _model(kind)
    sig = np.sqrt(np.diag(np.broadcast_to(model.R(), (1, model.dim, model.dim))[0]))
    p = LeastSquaresProblem()
    v = p.add_variables(X[None])
    off = p.add_variables(np.array([[1.0, -2.0, 0.5]]))
    bias = p.add_variables(np.array([[0.01]])) if kind != "camera" else None
    p.add_measurements(model, z, v, kernel="none", offset_var=off, bias_var=bias)
    x0 = p.flat_initial()
    A, _ = _dense_jacobian(p, x0)

    def err(flat):
        xs = flat[:6].copy()
        xs[:3] -= flat[6:9]
        zh = np.array(model.h(xs[None]))
        if bias is not None:
            zh[0, 0] += flat[9]
        return -model.residual(z, zh)[0] / sig

    assert np.allclose(A, numeric_jacobian(err, x0), rtol=1e-5, atol=1e-7)


def test_static_point_variable_uses_only_position_columns():
    model, z = _model("rf")
    p = LeastSquaresProblem()
    v = p.add_variables(X[None, :3])
    p.add_measurements(model, z, v, kernel="none", point=True)
    A, _ = _dense_jacobian(p, p.flat_initial())
    sig = np.radians(1.5)
    num = numeric_jacobian(lambda q: -model.residual(z, model.h(np.r_[q, 0, 0, 0][None]))[0] / sig, X[:3])
    assert A.shape == (1, 3) and np.allclose(A, num, rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize("motion", [ConstantVelocity(2.0), CoordinatedTurn.left(10.0, 1.0), NearHover(2.0, 0.2)],
                         ids=["cv", "ct", "hover"])
def test_motion_rows_whiten_the_exact_discrete_process_noise(motion):
    dt = np.array([0.1, 0.5, 2.0])
    Aa, Ab = motion_rows(motion, dt)
    F, Q = motion.transition(dt)[:, :6, :6], motion.process_noise(dt)[:, :6, :6]
    # residual Ab x1 + Aa x0 = W (x1 - F x0): Aa = -Ab F and Ab Q Ab^T = I
    assert np.allclose(Aa, -Ab @ F, atol=1e-9)
    assert np.allclose(Ab @ Q @ np.swapaxes(Ab, 1, 2), np.eye(6)[None], atol=1e-6)


@pytest.mark.parametrize("kernel", ["huber", "cauchy"])
def test_robust_kernels_equal_gtsam_m_estimators(kernel):
    k = default_threshold(kernel, 2)
    est = (gtsam.noiseModel.mEstimator.Huber if kernel == "huber" else gtsam.noiseModel.mEstimator.Cauchy).Create(k)
    e = np.array([0.0, 0.3, 1.0, 1.345, 2.0, 5.0, 40.0])
    assert np.allclose(robust_weight(e, kernel, dim=2), [est.weight(float(v)) for v in e], rtol=1e-12)
    assert np.allclose(robust_loss(e, kernel, dim=2), [est.loss(float(v)) for v in e], rtol=1e-12)
    assert default_threshold(kernel, 1) == pytest.approx({"huber": 1.345, "cauchy": 2.3849}[kernel])


_CUSTOM_FACTOR_SCRIPT = r"""
import json, sys
import numpy as np, gtsam
sys.path.insert(0, {testdir!r})
from test_smoothing_factors import _model, X
from droneshield.tracking.smoothing.factors import measurement_custom_factor, motion_factor
from droneshield.tracking.smoothing.engine import LeastSquaresProblem
from droneshield.tracking.motion import ConstantVelocity
out = {{}}
for kind in ["rf", "rf_el", "radar", "acoustic", "camera", "adsb"]:
    model, z = _model(kind)
    f = measurement_custom_factor(model, z[0], 0, kernel="none")
    g = gtsam.NonlinearFactorGraph(); g.add(f)
    v = gtsam.Values(); v.insert(0, X)
    A1, b1 = g.linearize(v).jacobian()
    p = LeastSquaresProblem(); var = p.add_variables(X[None]); p.add_measurements(model, z, var, kernel="none")
    A2, b2 = p.linearise(X).jacobian()
    out[kind] = [float(np.abs(A1 - A2).max()), float(np.abs(b1 - b2).max()), float(2 * g.error(v) - 2 * p.cost(X))]
mf = motion_factor(0, 1, ConstantVelocity(1.0), 0.5)
g = gtsam.NonlinearFactorGraph(); g.add(mf)
v = gtsam.Values(); v.insert(0, X); x1 = X.copy(); x1[:3] += 0.5 * X[3:] + 0.3; v.insert(1, x1)
p = LeastSquaresProblem(); a = p.add_variables(np.stack([X, x1]))
from droneshield.tracking.smoothing.factors import motion_rows
Aa, Ab = motion_rows(ConstantVelocity(1.0), [0.5]); p.add_linear(a[:1], Aa, np.zeros((1, 6)), a[1:], Ab)
out["motion"] = [float(g.error(v) - p.cost(p.flat_initial()))]
print(json.dumps(out))
"""


def test_gtsam_custom_factors_linearise_like_the_vectorised_engine(tmp_path):
    # in a subprocess: a wrong Jacobian shape in a CustomFactor kills the interpreter, not just the test
    import os

    code = _CUSTOM_FACTOR_SCRIPT.format(testdir=os.path.dirname(__file__))
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    for kind, (dA, db, dcost) in ((k, v) for k, v in out.items() if k != "motion"):
        assert dA < 1e-9 and db < 1e-9 and abs(dcost) < 1e-9, kind
    assert abs(out["motion"][0]) < 1e-9
