"""Motion models: exact discrete F and Q (checked against Van Loan's matrix
exponential and filterpy), vectorised over tracks, and behaving as their
physics says (a coordinated turn keeps speed and turns at its rate)."""

import numpy as np
import pytest
import scipy.linalg
from filterpy.common import Q_continuous_white_noise

from droneshield.tracking.motion import (
    ConstantAcceleration,
    ConstantVelocity,
    CoordinatedTurn,
    ModeSet,
    NearHover,
    default_mode_set,
    motion_model_from_config,
)

DTS = np.array([0.0, 1e-5, 3e-3, 0.1, 0.5, 1.0, 2.5, 7.0])


def van_loan(A, Qc, dt):
    """Exact discrete (F, Q) of dx = A x dt + dw, E[dw dw^T] = Qc dt (Van Loan 1978)."""
    d = A.shape[0]
    M = np.zeros((2 * d, 2 * d))
    M[:d, :d], M[:d, d:], M[d:, d:] = -A, Qc, A.T
    E = scipy.linalg.expm(M * dt)
    F = E[d:, d:].T
    return F, F @ E[:d, d:]


def kinematic_A(d=6):
    A = np.zeros((d, d))
    A[0:3, 3:6] = np.eye(3)
    if d == 9:
        A[3:6, 6:9] = np.eye(3)
    return A


def assert_matches_van_loan(model, A, Qc):
    F, Q = model.transition(DTS), model.process_noise(DTS)
    assert F.shape == Q.shape == (len(DTS), model.state_dim, model.state_dim)
    for i, dt in enumerate(DTS):
        Fv, Qv = van_loan(A, Qc, dt)
        np.testing.assert_allclose(F[i], Fv, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(Q[i], Qv, rtol=1e-8, atol=1e-12 * max(1.0, np.abs(Qv).max()))


def test_cv_q_is_the_exact_white_noise_acceleration_integral():
    q, qz = 2.0, 0.3
    Qc = np.diag([0, 0, 0, q, q, qz])
    assert_matches_van_loan(ConstantVelocity(q, q_vertical_mps2=qz), kinematic_A(), Qc)


def test_cv_q_equals_filterpy_continuous_white_noise():
    dt, q = 0.7, 1.5
    ref = Q_continuous_white_noise(dim=2, dt=dt, spectral_density=q, block_size=3, order_by_dim=False)
    np.testing.assert_allclose(ConstantVelocity(q).process_noise(np.array([dt]))[0], ref, rtol=1e-12)


def test_ca_is_exact_and_equals_filterpy_for_nine_states():
    q = 0.7
    Qc = np.zeros((9, 9))
    Qc[6:, 6:] = q * np.eye(3)
    assert_matches_van_loan(ConstantAcceleration(q), kinematic_A(9), Qc)
    ref = Q_continuous_white_noise(dim=3, dt=0.4, spectral_density=q, block_size=3, order_by_dim=False)
    np.testing.assert_allclose(ConstantAcceleration(q).process_noise(np.array([0.4]))[0], ref, rtol=1e-12)


@pytest.mark.parametrize("omega_dps", [15.0, -15.0, 3.0, 90.0])
def test_coordinated_turn_f_and_q_are_exact_for_the_rotating_dynamics(omega_dps):
    q, qz = 2.0, 0.5
    w = -np.radians(omega_dps)  # anticlockwise rate in the (e, n) plane
    A = kinematic_A()
    A[3, 4], A[4, 3] = -w, w
    assert_matches_van_loan(CoordinatedTurn(omega_dps, q, q_vertical_mps2=qz), A, np.diag([0, 0, 0, q, q, qz]))


def test_right_turn_keeps_speed_and_increases_compass_heading_at_its_rate():
    ct = CoordinatedTurn.right(15.0)
    x = np.array([[0.0, 0.0, 100.0, 0.0, 20.0, 1.0]])  # heading north at 20 m/s
    dt = 2.0
    x1, _ = ct.predict(x, np.zeros((1, 6, 6)), np.array([dt]))
    heading = np.degrees(np.arctan2(x1[0, 3], x1[0, 4]))
    assert heading == pytest.approx(15.0 * dt, abs=1e-9)
    assert np.hypot(x1[0, 3], x1[0, 4]) == pytest.approx(20.0, rel=1e-12)
    # The position lies on the circle of radius v / omega centred to the right (east).
    radius = 20.0 / np.radians(15.0)
    assert np.hypot(x1[0, 0] - radius, x1[0, 1]) == pytest.approx(radius, rel=1e-12)
    assert x1[0, 2] == pytest.approx(100.0 + 1.0 * dt)
    assert CoordinatedTurn.left(15.0).omega_dps == -15.0


def test_near_hover_velocity_decays_with_its_time_constant_and_q_is_exact():
    tau, q = 2.0, 0.3
    A = kinematic_A()
    A[3:6, 3:6] = -np.eye(3) / tau
    assert_matches_van_loan(NearHover(tau, q), A, np.diag([0, 0, 0, q, q, q]))
    x1, _ = NearHover(tau, q).predict(np.array([[0, 0, 0, 4.0, 0, 0]]), np.zeros((1, 6, 6)), np.array([tau]))
    assert x1[0, 3] == pytest.approx(4.0 / np.e, rel=1e-12)
    assert x1[0, 0] == pytest.approx(4.0 * tau * (1 - 1 / np.e), rel=1e-12)


@pytest.mark.parametrize(
    "model", [ConstantVelocity(1.0), ConstantAcceleration(0.5), CoordinatedTurn(15.0), NearHover(2.0, 0.2)]
)
def test_predict_is_f_x_and_f_p_ft_plus_q_for_every_track_at_once(model):
    rng = np.random.default_rng(3)
    n, d = 40, model.state_dim
    x = rng.normal(size=(n, d)) * 50
    A = rng.normal(size=(n, d, d))
    P = A @ np.swapaxes(A, 1, 2) + np.eye(d)
    dt = rng.uniform(0, 3, n)
    x1, P1 = model.predict(x, P, dt)
    F, Q = model.transition(dt), model.process_noise(dt)
    for i in range(n):
        np.testing.assert_allclose(x1[i], F[i] @ x[i], rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(P1[i], F[i] @ P[i] @ F[i].T + Q[i], rtol=1e-10, atol=1e-9)
    np.testing.assert_array_equal(P1, np.swapaxes(P1, 1, 2))
    assert np.all(np.linalg.eigvalsh(Q[dt > 0])[:, 0] > -1e-12 * np.abs(Q).max())


def test_zero_time_step_is_the_identity_with_no_noise():
    for model in (ConstantVelocity(), ConstantAcceleration(), CoordinatedTurn(), NearHover()):
        d = model.state_dim
        np.testing.assert_allclose(model.transition(np.zeros(1))[0], np.eye(d), atol=1e-15)
        np.testing.assert_allclose(model.process_noise(np.zeros(1))[0], np.zeros((d, d)), atol=1e-15)


def test_mode_transition_matrix_is_row_stochastic_and_follows_sojourn_times():
    ms = default_mode_set()
    dt = np.array([0.0, 0.5, 4.0])
    Pi = ms.transition_matrix(dt)
    assert Pi.shape == (3, 5, 5)
    np.testing.assert_allclose(Pi.sum(-1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(Pi[0], np.eye(5), atol=1e-15)
    np.testing.assert_allclose(np.diagonal(Pi[2]), np.exp(-4.0 / np.array(ms.sojourn_s)), rtol=1e-12)
    fixed = ModeSet((ConstantVelocity(), NearHover()), matrix=((0.9, 0.1), (0.2, 0.8)))
    np.testing.assert_allclose(fixed.transition_matrix(np.array([7.0]))[0], [[0.9, 0.1], [0.2, 0.8]])
    assert ms.mode_names == ("cruise", "turn_left", "turn_right", "hover", "manoeuvre")


def test_stationary_mode_probabilities_are_proportional_to_the_mean_sojourn_times():
    # Balance of the chain pi_ii = exp(-dt/T_i), pi_ij = (1 - pi_ii)/(M - 1): the flow out of
    # mode i, mu_i (1 - pi_ii), is the same for every mode, so mu_i ~ 1 / (1 - pi_ii),
    # which tends to T_i / dt: between detections a drone is a priori in each flight
    # phase for the fraction of time that phase lasts (cruise 20 s of the 41 s total).
    # (The even spread of exits, the default; test_a_hover_ends_in_an_acceleration for
    # hover_exit_manoeuvre.)
    ms = default_mode_set()
    assert ms.exits is None
    T = np.array(ms.sojourn_s)
    for dt, expected in ((1.0, 1.0 / -np.expm1(-1.0 / T)), (1e-4, T)):
        Pi = ms.transition_matrix(np.array([dt]))[0]
        w, V = np.linalg.eig(Pi.T)
        mu = np.real(V[:, np.argmin(np.abs(w - 1.0))])
        mu = mu / mu.sum()
        np.testing.assert_allclose(mu, expected / expected.sum(), rtol=1e-3)
    assert ms.mode_names[int(np.argmax(T))] == "cruise"
    # A target first seen at a random moment starts the IMM with these probabilities.
    np.testing.assert_allclose(ms.initial_mu(), T / T.sum(), rtol=1e-12)
    fixed = ModeSet((ConstantVelocity(), NearHover()), matrix=((0.9, 0.1), (0.2, 0.8)))
    np.testing.assert_allclose(fixed.initial_mu(), [2.0 / 3.0, 1.0 / 3.0], rtol=1e-12)  # 0.1 mu_1 = 0.2 mu_2


def test_a_hover_ends_in_an_acceleration():
    ms = default_mode_set(hover_exit_manoeuvre=0.5)
    names = ms.mode_names
    h, m = names.index("hover"), names.index("manoeuvre")
    dt = np.array([0.1, 2.0])
    Pi = ms.transition_matrix(dt)
    np.testing.assert_allclose(Pi.sum(-1), 1.0, rtol=1e-12)
    # the sojourn times are unchanged; only where the hover's sojourn ends
    np.testing.assert_allclose(np.diagonal(Pi, axis1=1, axis2=2), np.exp(-dt[:, None] / np.array(ms.sojourn_s)), rtol=1e-12)
    leave = 1.0 - Pi[:, h, h]
    np.testing.assert_allclose(Pi[:, h, m], 0.5 * leave, rtol=1e-12)
    for j in set(range(5)) - {h, m}:
        np.testing.assert_allclose(Pi[:, h, j], leave / 6.0, rtol=1e-12)
        np.testing.assert_allclose(Pi[:, 0, j if j else 1], (1.0 - Pi[:, 0, 0]) / 4.0, rtol=1e-12)  # cruise: even
    # initial probabilities: the continuous-time chain's stationary law (rates E_ij / T_i),
    # which the step matrices leave (nearly) unchanged at small steps
    mu = ms.initial_mu()
    np.testing.assert_allclose(mu @ ms.transition_matrix(np.array([1e-4]))[0], mu, atol=1e-9)
    assert mu[m] > default_mode_set().initial_mu()[m]
    # explicit exits and their validation
    cfg = motion_model_from_config({"name": "imm", "modes": ["cv", "hover"], "sojourn_s": [5, 4],
                                    "exits": [[0, 1], [1, 0]]})
    assert cfg.exits == ((0.0, 1.0), (1.0, 0.0))
    with pytest.raises(ValueError, match="exits"):
        ModeSet((ConstantVelocity(), NearHover()), exits=((0.5, 0.5), (1.0, 0.0)))
    with pytest.raises(ValueError, match="not both"):
        ModeSet((ConstantVelocity(), NearHover()), matrix=((0.9, 0.1), (0.2, 0.8)), exits=((0, 1), (1, 0)))
    with pytest.raises(ValueError, match="hover_exit_manoeuvre"):
        default_mode_set(hover_exit_manoeuvre=1.5)


def test_models_are_built_by_name_from_config_and_bad_configs_say_why():
    assert isinstance(motion_model_from_config("cv"), ConstantVelocity)
    assert motion_model_from_config({"name": "cv", "q_mps2": 3.0}).q_mps2 == 3.0
    assert motion_model_from_config({"name": "ct", "direction": "left", "omega_dps": 10}).omega_dps == -10.0
    assert motion_model_from_config("ca").state_dim == 9
    assert isinstance(motion_model_from_config("hover"), NearHover)
    imm = motion_model_from_config({"name": "imm", "modes": ["cv", {"name": "hover", "tau_s": 3}], "sojourn_s": [5, 4]})
    assert isinstance(imm, ModeSet) and imm.n_modes == 2
    assert motion_model_from_config("imm").n_modes == 5
    with pytest.raises(ValueError, match="unknown motion model 'warp'"):
        motion_model_from_config("warp")
    with pytest.raises(ValueError, match="bad parameters for motion model 'cv'"):
        motion_model_from_config({"name": "cv", "q": 1})
    with pytest.raises(ValueError, match="share one state dimension"):
        ModeSet((ConstantVelocity(), ConstantAcceleration()))


def test_negative_or_nan_time_steps_are_rejected_with_a_clear_error():
    for bad in (np.array([0.5, -0.1]), np.array([np.nan]), np.array([np.inf])):
        with pytest.raises(ValueError, match="dt_s must be finite"):
            ConstantVelocity().predict(np.zeros((len(bad), 6)), np.zeros((len(bad), 6, 6)), bad)


def test_default_turn_modes_turn_at_half_a_g_for_a_10_mps_drone():
    # A small multirotor turns with a lateral acceleration of about half a g (a = omega v):
    # at 10 m/s that is omega = 5 / 10 rad/s = 28.6 deg/s, the default 30 deg/s. Over a short
    # step the velocity of the turn modes rotates by omega dt: its change / dt is omega v.
    ms = default_mode_set()
    left, right = ms.models[1], ms.models[2]
    dt = 1e-3
    x = np.array([0.0, 0.0, 50.0, 10.0, 0.0, 0.0])
    for model, sign in ((left, 1.0), (right, -1.0)):
        v1 = (model.transition(np.array([dt]))[0] @ x)[3:5]
        acc = (v1 - x[3:5]) / dt
        np.testing.assert_allclose(np.linalg.norm(acc), np.radians(30.0) * 10.0, rtol=1e-3)
        assert np.sign(acc[1]) == sign  # heading east, a left turn accelerates north
        np.testing.assert_allclose(np.linalg.norm(v1), 10.0, rtol=1e-6)  # speed is kept


def test_default_manoeuvre_mode_spreads_the_vertical_velocity_less_than_the_horizontal():
    # The manoeuvre mode is white-noise acceleration of density 20 m^2/s^3 horizontally: the
    # velocity variance it adds in dt is q dt (4.5 m/s after 1 s). A multirotor's climb and
    # vertical accelerations are a fraction (~1/3) of its horizontal ones, so the up axis has
    # 20 / 9 ~ 2 m^2/s^3: 1.4 m/s after 1 s. None puts the horizontal density there too.
    man = default_mode_set().models[4]
    assert man.name == "manoeuvre"
    for dt in (0.1, 1.0, 2.5):
        Q = man.process_noise(np.array([dt]))[0]
        np.testing.assert_allclose(np.diag(Q)[3:], [20.0 * dt, 20.0 * dt, 2.0 * dt], rtol=1e-12)
        np.testing.assert_allclose(np.diag(Q)[:3], [20.0 * dt**3 / 3, 20.0 * dt**3 / 3, 2.0 * dt**3 / 3], rtol=1e-12)
    iso = default_mode_set(q_manoeuvre_vertical_mps2=None).models[4]
    np.testing.assert_allclose(np.diag(iso.process_noise(np.array([1.0]))[0])[3:], [20.0, 20.0, 20.0], rtol=1e-12)
    # The cruise, turn and hover modes are as before.
    for a, b in zip(default_mode_set().models[:4], default_mode_set(q_manoeuvre_vertical_mps2=None).models[:4]):
        np.testing.assert_array_equal(a.process_noise(np.array([1.0])), b.process_noise(np.array([1.0])))
