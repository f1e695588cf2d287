"""Property tests of the update path: for random states, covariances and
measurements of every measurement model -- including nearly degenerate
geometry (target on top of the sensor, straight above it, behind a camera)
and huge innovations -- every EKF, UKF and IMM update returns finite states
and symmetric positive definite covariances."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from droneshield.core.camera import CameraModel, Intrinsics
from droneshield.tracking.filters import EKF, UKF
from droneshield.tracking.imm import IMM
from droneshield.tracking.measurements import (
    AcousticAzElModel,
    AcousticAzimuthModel,
    AzElModel,
    AzElRangeModel,
    AzimuthModel,
    AzRangeModel,
    BBoxSizeModel,
    CameraPixelModel,
    PositionModel,
)
from droneshield.tracking.motion import default_mode_set

CAM = CameraModel(
    (0.0, 0.0, 10.0),
    45.0,
    10.0,
    0.0,
    Intrinsics(900.0, 900.0, 640.0, 360.0, 1280, 720, (-0.2, 0.05, 0.001, 0.001, 0.0)),
)
SENSOR = np.array([[0.0, 0.0, 2.0]])


def make_model(kind):
    return {
        "az": lambda: AzimuthModel(SENSOR, 1.0),
        "azel": lambda: AzElModel(SENSOR, 0.5, 0.5),
        "radar": lambda: AzElRangeModel(SENSOR, 0.2, 0.2, 2.0),
        "radar2d": lambda: AzRangeModel(SENSOR, 0.2, 2.0),
        "acoustic_az": lambda: AcousticAzimuthModel(SENSOR, 3.0),
        "acoustic_azel": lambda: AcousticAzElModel(SENSOR, 3.0, 3.0),
        "camera": lambda: CameraPixelModel(CAM, 2.0),
        "bbox": lambda: BBoxSizeModel(CAM, 0.35, 15.0, 1.0),
        "position": lambda: PositionModel(5.0),
    }[kind]()


KINDS = ["az", "azel", "radar", "radar2d", "acoustic_az", "acoustic_azel", "camera", "bbox", "position"]
finite = dict(allow_nan=False, allow_infinity=False)


@st.composite
def geometry(draw):
    """A state: anywhere, or nearly on top of / straight above the sensor."""
    where = draw(st.sampled_from(["anywhere", "near_sensor", "overhead"]))
    if where == "anywhere":
        p = draw(arrays(float, 3, elements=st.floats(-5000, 5000, **finite)))
    elif where == "near_sensor":
        p = SENSOR[0] + draw(arrays(float, 3, elements=st.floats(-1e-3, 1e-3, **finite)))
    else:
        p = SENSOR[0] + np.array([0.0, 0.0, draw(st.floats(1.0, 3000.0))])
    v = draw(arrays(float, 3, elements=st.floats(-300, 300, **finite)))
    return np.concatenate([p, v])


@st.composite
def covariance(draw):
    """SPD 6x6: standard deviations over 4 decades, random correlations."""
    log_sd = draw(arrays(float, 6, elements=st.floats(-1.0, 3.0, **finite)))
    A = draw(arrays(float, (6, 6), elements=st.floats(-1.0, 1.0, **finite)))
    C = A @ A.T + 1e-2 * np.eye(6)
    d = 1.0 / np.sqrt(np.diag(C))
    C = d[:, None] * C * d[None, :]
    sd = 10.0**log_sd
    return sd[:, None] * C * sd[None, :]


@st.composite
def measurement(draw, model, x):
    """Either a plausible noisy measurement or a wild one (huge innovation)."""
    zt = model.h(x[None])[0]
    if draw(st.booleans()):
        noise = draw(arrays(float, zt.shape, elements=st.floats(-3.0, 3.0, **finite)))
        return zt + noise * np.sqrt(np.diagonal(model.R()[0]))
    wild = draw(arrays(float, zt.shape, elements=st.floats(-1e6, 1e6, **finite)))
    return np.where(model.angle_mask, np.mod(wild, 2 * np.pi), wild)


def assert_spd_and_finite(x, P):
    assert np.all(np.isfinite(x)), x
    assert np.all(np.isfinite(P)), P
    np.testing.assert_array_equal(P, np.swapaxes(P, -1, -2))
    # Positive definite: a Cholesky factor exists (eigenvalues > 0 to working precision).
    np.linalg.cholesky(P)


COMMON = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@COMMON
@given(kind=st.sampled_from(KINDS), x=geometry(), P=covariance(), data=st.data())
def test_ekf_update_keeps_covariance_spd_and_state_finite(kind, x, P, data):
    model = make_model(kind)
    z = data.draw(measurement(model, x))
    r = EKF().update(model, x[None], P[None], z[None])
    assert_spd_and_finite(r.x, r.P)
    assert np.all(np.isfinite(r.log_likelihood)) and np.all(r.nis >= 0)
    # The update never adds uncertainty: P+ <= P- in the Loewner order (up to rounding).
    gap = np.linalg.eigvalsh(P - r.P[0])
    assert gap.min() > -1e-7 * np.abs(np.linalg.eigvalsh(P)).max()


@COMMON
@given(kind=st.sampled_from(KINDS), x=geometry(), P=covariance(), data=st.data())
def test_ukf_update_keeps_covariance_spd_and_state_finite(kind, x, P, data):
    model = make_model(kind)
    z = data.draw(measurement(model, x))
    r = UKF().update(model, x[None], P[None], z[None])
    assert_spd_and_finite(r.x, r.P)
    assert np.all(np.isfinite(r.log_likelihood)) and np.all(r.nis >= 0)


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kind=st.sampled_from(KINDS), x=geometry(), P=covariance(), dt=st.floats(0.0, 10.0), data=st.data())
def test_imm_cycle_keeps_every_mode_spd_and_probabilities_valid(kind, x, P, dt, data):
    model = make_model(kind)
    z = data.draw(measurement(model, x))
    imm = IMM(default_mode_set())
    s = imm.predict(imm.init(x[None], P[None]), dt)
    s, ll = imm.update(model, s, z[None])
    assert_spd_and_finite(s.x.reshape(-1, 6), s.P.reshape(-1, 6, 6))
    assert np.all(np.isfinite(s.mu)) and np.all(s.mu >= 0) and np.isclose(s.mu.sum(), 1.0)
    xc, Pc = imm.combine(s)
    assert_spd_and_finite(xc, Pc)
    assert np.all(np.isfinite(ll))


@settings(max_examples=25, deadline=None)
@given(x=geometry(), P=covariance(), n_updates=st.integers(5, 30), data=st.data())
def test_repeated_updates_with_the_same_precise_measurement_stay_spd(x, P, n_updates, data):
    # Many updates without a predict drive P towards singular in the measured directions.
    model = AzElRangeModel(SENSOR, 0.01, 0.01, 0.1)
    z = model.h(x[None])
    xs, Ps = x[None], P[None]
    for _ in range(n_updates):
        r = EKF().update(model, xs, Ps, z)
        xs, Ps = r.x, r.P
    assert_spd_and_finite(xs, Ps)


def test_an_azimuth_a_fraction_of_a_millimetre_from_its_sensor_leaves_every_imm_mode_spd():
    # Found by the property test above: 0.4 mm from the sensor the azimuth fixes one direction
    # to 1e-11 m^2 against a 1e7 m^2 prior, and the Joseph form's rounding left the turn mode
    # with an eigenvalue of -3e-10 (Cholesky failed). Loaded just enough to factor now.
    x = np.array([-0.00028558, -0.00028558, -0.00028558, 0.0, 0.0, 0.0])
    imm = IMM(default_mode_set())
    s = imm.predict(imm.init(x[None], 1e6 * np.eye(6)[None]), 3.0)
    s, ll = imm.update(make_model("az"), s, np.array([[4.20910209]]))
    assert_spd_and_finite(s.x.reshape(-1, 6), s.P.reshape(-1, 6, 6))
    assert np.all(np.linalg.eigvalsh(s.P.reshape(-1, 6, 6))[:, 0] < 1e-4)  # still that precise
    xc, Pc = imm.combine(s)
    assert_spd_and_finite(xc, Pc)
    assert np.all(np.isfinite(ll))
