"""IMM: reduces to the mode-matched filter when modes agree, mixes exactly as
Bar-Shalom's equations say, updates a subset of tracks without touching the
rest, and on a drone that cruises, turns and hovers beats every single CV
filter while its mode probabilities follow the switches."""

import numpy as np
import pytest

from droneshield.tracking.filters import EKF, UKF
from droneshield.tracking.imm import IMM, ImmState
from droneshield.tracking.measurements import AzElRangeModel, PositionModel
from droneshield.tracking.motion import ConstantVelocity, CoordinatedTurn, ModeSet, NearHover, default_mode_set


def random_spd(rng, n, d, scale=10.0):
    A = rng.normal(size=(n, d, d))
    return scale * (A @ np.swapaxes(A, 1, 2) + d * np.eye(d))


@pytest.mark.parametrize("filt", [EKF(), UKF()], ids=["ekf", "ukf"])
def test_imm_with_identical_modes_equals_the_single_filter(filt):
    rng = np.random.default_rng(0)
    n = 8
    cv = ConstantVelocity(1.0)
    imm = IMM(ModeSet((cv, ConstantVelocity(1.0, name="cv2")), sojourn_s=(3.0, 5.0)), filt)
    x = np.concatenate([rng.normal(0, 500, (n, 3)), rng.normal(0, 10, (n, 3))], -1)
    P = random_spd(rng, n, 6)
    radar = AzElRangeModel([0.0, 0.0, 0.0], 0.5, 0.5, 4.0)
    st = imm.init(x, P)
    for _ in range(3):
        z = radar.h(x) + rng.normal(size=(n, 3)) * [0.01, 0.01, 4.0]
        x, P = filt.predict(cv, x, P, np.full(n, 0.7))
        r = filt.update(radar, x, P, z)
        x, P = r.x, r.P
        st = imm.predict(st, 0.7)
        st, ll = imm.update(radar, st, z)
        xc, Pc = imm.combine(st)
        np.testing.assert_allclose(xc, x, atol=1e-8)
        np.testing.assert_allclose(Pc, P, atol=1e-8)
        np.testing.assert_allclose(ll, r.log_likelihood, atol=1e-9)
        np.testing.assert_allclose(st.mu.sum(1), 1.0, rtol=1e-12)


def test_mixing_matches_the_textbook_equations_track_by_track():
    rng = np.random.default_rng(1)
    n, modes = 4, default_mode_set()
    M = modes.n_modes
    imm = IMM(modes)
    mu = rng.dirichlet(np.ones(M), n)
    st = ImmState(rng.normal(size=(n, M, 6)) * 20, random_spd(rng, n * M, 6).reshape(n, M, 6, 6), mu)
    dt = np.array([0.2, 1.0, 2.5, 0.0])
    x0, P0, c = imm.mix(st, dt)
    for t in range(n):
        Pi = modes.transition_matrix(dt[t : t + 1])[0]
        for j in range(M):
            cj = sum(Pi[i, j] * mu[t, i] for i in range(M))
            w = [Pi[i, j] * mu[t, i] / cj for i in range(M)]
            xj = sum(w[i] * st.x[t, i] for i in range(M))
            Pj = sum(w[i] * (st.P[t, i] + np.outer(st.x[t, i] - xj, st.x[t, i] - xj)) for i in range(M))
            assert c[t, j] == pytest.approx(cj, rel=1e-12)
            np.testing.assert_allclose(x0[t, j], xj, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(P0[t, j], Pj, rtol=1e-12, atol=1e-9)


def test_a_mode_of_probability_zero_keeps_its_own_state_over_a_zero_step():
    # Mode probabilities can underflow to exactly 0; over dt = 0 the transition law is the
    # identity, no mode reaches them, and the textbook weights are 0 / 0.
    rng = np.random.default_rng(2)
    modes = default_mode_set()
    M = modes.n_modes
    imm = IMM(modes)
    mu = np.zeros((1, M))
    mu[0, 1] = 1.0
    st = ImmState(rng.normal(size=(1, M, 6)) * 300, random_spd(rng, M, 6).reshape(1, M, 6, 6), mu)
    x0, P0, c = imm.mix(st, 0.0)
    np.testing.assert_allclose(c[0], mu[0])
    np.testing.assert_allclose(x0, st.x, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(P0, st.P, rtol=1e-12, atol=1e-9)
    pred = imm.predict(st, 0.0)
    assert np.all(np.linalg.eigvalsh(pred.P[0]) > 0)


def test_update_of_a_subset_changes_only_those_tracks_and_equals_updating_them_alone():
    rng = np.random.default_rng(2)
    n = 10
    imm = IMM(default_mode_set())
    x = np.concatenate([rng.normal(0, 300, (n, 3)), rng.normal(0, 5, (n, 3))], -1)
    st = imm.predict(imm.init(x, random_spd(rng, n, 6)), 1.0)
    idx = np.array([1, 4, 7])
    meas = PositionModel(3.0)
    z = x[idx, :3] + rng.normal(size=(3, 3)) * 3.0
    full, ll = imm.update(meas, st, z, index=idx)
    alone, ll_alone = imm.update(meas, st.take(idx), z)
    np.testing.assert_allclose(full.x[idx], alone.x)
    np.testing.assert_allclose(full.mu[idx], alone.mu)
    np.testing.assert_allclose(ll, ll_alone)
    others = np.setdiff1d(np.arange(n), idx)
    np.testing.assert_array_equal(full.x[others], st.x[others])
    np.testing.assert_array_equal(full.P[others], st.P[others])
    np.testing.assert_array_equal(full.mu[others], st.mu[others])
    mask = np.zeros(n, bool)
    mask[idx] = True
    by_mask, _ = imm.update(meas, st, z, index=mask)
    np.testing.assert_allclose(by_mask.x, full.x)
    y, S = imm.innovation(meas, st, z, index=idx)
    assert y.shape == (3, 3) and S.shape == (3, 3, 3)


def cruise_turn_hover(dt_s=0.5, cruise_s=30.0, turn_s=12.0, hover_s=30.0, speed_mps=15.0, turn_dps=15.0):
    """Truth sampled every dt_s: straight at speed, a turn_dps right turn, then a stop (1 s decay) and hover."""
    h = 0.01
    sub = int(round(dt_s / h))
    steps = int(round((cruise_s + turn_s + hover_s) / h))
    p, v = np.array([-300.0, 200.0, 80.0]), np.array([speed_mps, 0.0, 0.0])
    states, phase = [], []
    for k in range(steps + 1):
        t = k * h
        seg = 0 if t < cruise_s else (1 if t < cruise_s + turn_s else 2)
        if k % sub == 0:
            states.append(np.concatenate([p, v]))
            phase.append(seg)
        if seg == 0:
            a = np.zeros(3)
        elif seg == 1:
            a = np.radians(turn_dps) * np.array([v[1], -v[0], 0.0])  # clockwise rotation of v
        else:
            a = -v / 1.0
        v = v + a * h
        p = p + v * h
    return np.array(states), np.array(phase)


def _monte_carlo_start(radar, truth, runs, rng, vz_err, vz_sigma):
    """Noisy reports of ``truth`` for ``runs`` independent runs and every run's start: 5 m / 1 m/s off
    (``vz_err`` m/s vertically), with a 20 m / 5 m/s prior (``vz_sigma`` vertically)."""
    sig = np.sqrt(np.diagonal(radar.R()[0]))
    Z = [radar.h(np.broadcast_to(s, (runs, 6))) + rng.normal(size=(runs, 3)) * sig for s in truth]
    x0 = np.broadcast_to(truth[0] + [5.0, 5.0, 5.0, 1.0, 1.0, vz_err], (runs, 6)).copy()
    P0 = np.broadcast_to(np.diag([20.0, 20.0, 20.0, 5.0, 5.0, vz_sigma]) ** 2, (runs, 6, 6)).copy()
    return Z, x0, P0


@pytest.mark.parametrize("filt", [EKF(), UKF()], ids=["ekf", "ukf"])
def test_imm_beats_every_single_cv_filter_and_its_modes_follow_cruise_turn_hover(filt):
    # the turn at the default turn modes' rate (30 deg/s: half a g at 10 m/s)
    truth, phase = cruise_turn_hover(speed_mps=10.0, turn_dps=abs(default_mode_set().models[2].omega_dps))
    runs, dt = 30, 0.5
    rng = np.random.default_rng(3)
    radar = AzElRangeModel([0.0, 0.0, 5.0], 0.3, 0.3, 5.0)
    Z, x0, P0 = _monte_carlo_start(radar, truth, runs, rng, vz_err=1.0, vz_sigma=5.0)

    def rmse_cv(q):
        x, P, se = x0, P0, []
        for k in range(1, len(truth)):
            x, P = filt.predict(ConstantVelocity(q), x, P, np.full(runs, dt))
            r = filt.update(radar, x, P, Z[k])
            x, P = r.x, r.P
            se.append(np.sum((x[:, :3] - truth[k, :3]) ** 2, 1))
        return np.sqrt(np.mean(se))

    imm = IMM(default_mode_set(), filt)
    st, se, mus = imm.init(x0, P0), [], []
    for k in range(1, len(truth)):
        st = imm.predict(st, dt)
        st, _ = imm.update(radar, st, Z[k])
        x, _ = imm.combine(st)
        se.append(np.sum((x[:, :3] - truth[k, :3]) ** 2, 1))
        mus.append(st.mu.mean(0))
    rmse_imm = np.sqrt(np.mean(se))
    rmse_cvs = {q: rmse_cv(q) for q in (0.1, 0.5, 2.0, 5.0, 20.0)}
    assert rmse_imm < min(rmse_cvs.values()), (rmse_imm, rmse_cvs)

    mus, ph = np.array(mus), phase[1:]
    names = imm.mode_names
    settle = int(3.0 / dt)  # the IMM needs a few updates to notice a switch
    for seg, expected in ((0, "cruise"), (1, "turn_right"), (2, "hover")):
        mean_mu = mus[np.flatnonzero(ph == seg)[settle:]].mean(0)
        assert names[int(np.argmax(mean_mu))] == expected, (seg, dict(zip(names, mean_mu.round(3))))
        assert mean_mu[names.index(expected)] > 0.5


def test_mode_probabilities_stay_valid_after_a_wild_measurement():
    imm = IMM(ModeSet((ConstantVelocity(0.5), CoordinatedTurn.left(15.0), NearHover(2.0))))
    st = imm.predict(imm.init(np.zeros((2, 6)), np.broadcast_to(np.eye(6), (2, 6, 6)).copy()), 1.0)
    st2, ll = imm.update(PositionModel(1.0), st, np.array([[1e7, -1e7, 1e7], [0.1, 0.0, 0.0]]))
    assert np.all(np.isfinite(st2.mu)) and np.allclose(st2.mu.sum(1), 1.0)
    assert np.all(np.isfinite(ll)) and ll[0] < ll[1]


class MinimalRadar:
    """A measurement model with only the protocol's members (no take / n_rows)."""

    def __init__(self, inner):
        self.inner, self.dim, self.angle_mask = inner, inner.dim, inner.angle_mask

    def h(self, x):
        return self.inner.h(x)

    def jacobian(self, x):
        return self.inner.jacobian(x)

    def residual(self, z, zhat):
        return self.inner.residual(z, zhat)

    def R(self):
        return self.inner.R()


def test_a_model_with_only_the_protocol_gives_the_same_update_as_a_full_one():
    rng = np.random.default_rng(6)
    n = 6
    imm = IMM(default_mode_set())
    x = np.concatenate([rng.normal(0, 500, (n, 3)), rng.normal(0, 10, (n, 3))], -1)
    st = imm.predict(imm.init(x, random_spd(rng, n, 6)), 0.5)
    radar = AzElRangeModel(rng.normal(0, 20, (n, 3)), 0.4, 0.4, 3.0)
    z = radar.h(x)
    full = imm.update_result(radar, st, z)
    minimal = imm.update_result(MinimalRadar(radar), st, z)
    for a, b in ((full.x, minimal.x), (full.P, minimal.P), (full.state.mu, minimal.state.mu)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(full.log_likelihood, minimal.log_likelihood, rtol=1e-12)


def test_a_level_turn_does_not_let_the_manoeuvre_mode_move_the_altitude():
    # A drone at constant height 785 m from a 1 deg radar (14 m of elevation noise per
    # report) turns at 30 deg/s. Whatever weight the turn gives the manoeuvre mode, its up
    # axis (2 m^2/s^3 against 20 horizontally) keeps the altitude estimate from following
    # the elevation noise: paired on the same reports, the altitude error is below the
    # isotropic manoeuvre mode's, and the horizontal error is the same to 2 %.
    truth, phase = cruise_turn_hover(dt_s=1.0, cruise_s=20.0, turn_s=12.0, hover_s=0.01, speed_mps=10.0, turn_dps=30.0)
    truth = truth[phase < 2]
    truth[:, :3] += [900.0, 300.0, 0.0]
    runs, rng = 40, np.random.default_rng(7)
    radar = AzElRangeModel([0.0, 0.0, 5.0], 1.0, 1.0, 5.0)
    Z, x0, P0 = _monte_carlo_start(radar, truth, runs, rng, vz_err=0.5, vz_sigma=2.0)

    def rmse(modes):
        imm = IMM(modes, EKF())
        st, ez, eh = imm.init(x0, P0), [], []
        for k in range(1, len(truth)):
            st, _ = imm.update(radar, imm.predict(st, 1.0), Z[k])
            x, _ = imm.combine(st)
            ez.append((x[:, 2] - truth[k, 2]) ** 2)
            eh.append(np.sum((x[:, :2] - truth[k, :2]) ** 2, 1))
        return np.sqrt(np.mean(ez)), np.sqrt(np.mean(eh))

    z_new, h_new = rmse(default_mode_set())
    z_iso, h_iso = rmse(default_mode_set(q_manoeuvre_vertical_mps2=None))
    assert z_new < z_iso, (z_new, z_iso)
    assert abs(h_new / h_iso - 1.0) < 0.02, (h_new, h_iso)
