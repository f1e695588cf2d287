"""Measurement models: analytic Jacobians agree with central differences for
every model on random geometries (incl. the acoustic delay and the distorted
camera), residuals wrap, guards keep degenerate geometry finite, and the
factory turns Detections of each sensor type into (model, z)."""

import numpy as np
import pytest

from droneshield.core.angles import az_el_range_from_enu
from droneshield.core.camera import CameraModel, Intrinsics
from droneshield.core.types import Detection, Orientation, Sensor
from droneshield.tracking.measurements import (
    DRONE_SIZE_M,
    AcousticAzElModel,
    AcousticAzimuthModel,
    AzElModel,
    AzElRangeModel,
    AzimuthModel,
    AzRangeModel,
    BBoxSizeModel,
    CameraPixelModel,
    PositionModel,
    bbox_size_for,
    measurement_for,
)

RNG = np.random.default_rng(20261212)
N = 200
INTR = Intrinsics(1000.0, 1010.0, 640.0, 360.0, 1280, 720, (-0.12, 0.03, 0.001, -0.002, 0.004))
CAM = CameraModel((5.0, -3.0, 10.0), 30.0, 5.0, 2.0, INTR)


def random_states(n=N):
    pos = RNG.normal(0.0, 800.0, (n, 3))
    vel = RNG.normal(0.0, 25.0, (n, 3))
    return np.concatenate([pos, vel], -1)


def numeric_jacobian(model, x, eps_pos=1e-4, eps_vel=1e-4):
    """Central differences of the wrapped residual, column by column."""
    cols = []
    z0 = model.h(x)
    for k in range(6):
        e = eps_pos if k < 3 else eps_vel
        dx = np.zeros(6)
        dx[k] = e
        cols.append((model.residual(model.h(x + dx), z0) - model.residual(model.h(x - dx), z0)) / (2 * e))
    return np.stack(cols, -1)


def assert_jacobian_matches(model, x, rtol=1e-6):
    J = model.jacobian(x)
    Jn = numeric_jacobian(model, x)
    assert J.shape == Jn.shape == (x.shape[0], model.dim, 6)
    # Central differences err by O(eps^2 h''') ~ 1e-8 of the entry scale per row.
    scale = np.abs(Jn).max(axis=(1, 2), keepdims=True)
    err = np.abs(J - Jn) / (scale + 1e-300)
    assert err.max() < rtol, f"worst relative Jacobian error {err.max():.2e}"


SENSORS = RNG.normal(0.0, 100.0, (N, 3))


@pytest.mark.parametrize(
    "model",
    [
        AzimuthModel(SENSORS, 1.0),
        AzElModel(SENSORS, 1.0, 2.0),
        AzElRangeModel(SENSORS, 0.5, 0.5, 5.0),
        AzRangeModel(SENSORS, 0.5, 5.0),
        AcousticAzimuthModel(SENSORS, 2.0),
        AcousticAzElModel(SENSORS, 2.0, 3.0, 343.0),
        PositionModel(3.0),
    ],
    ids=lambda m: type(m).__name__,
)
def test_analytic_jacobian_matches_central_differences(model):
    assert_jacobian_matches(model, random_states())


def points_in_view(n):
    uv = np.column_stack([RNG.uniform(20, 1260, n), RNG.uniform(20, 700, n)])
    rays = CAM.back_project(uv)
    pos = np.asarray(CAM.position) + rays * RNG.uniform(30.0, 800.0, (n, 1))
    return np.concatenate([pos, RNG.normal(0, 10, (n, 3))], -1), uv


def test_camera_model_projects_like_core_camera_and_its_jacobian_is_exact():
    x, uv = points_in_view(N)
    model = CameraPixelModel(CAM, 2.0)
    np.testing.assert_allclose(model.h(x), uv, atol=1e-6)  # round trip through undistortion
    np.testing.assert_allclose(model.h(x), CAM.project(x[:, :3])[0], atol=1e-9)
    assert_jacobian_matches(model, x)
    for i in range(5):
        np.testing.assert_allclose(
            model.jacobian(x[i : i + 1])[0, :, :3], CAM.projection_jacobian(x[i, :3]), rtol=1e-10
        )


def test_one_camera_model_serves_rows_from_several_cameras():
    cam2 = CameraModel((100.0, 50.0, 5.0), 200.0, 10.0, -3.0, INTR)
    x1, _ = points_in_view(3)
    model = CameraPixelModel([CAM, CAM, CAM, cam2], 1.5)
    x2 = np.concatenate(
        [np.asarray(cam2.position) + cam2.back_project(np.array([[300.0, 200.0]])) * 90.0, np.zeros((1, 3))], -1
    )
    x = np.concatenate([x1, x2])
    np.testing.assert_allclose(model.h(x)[3], [300.0, 200.0], atol=1e-6)
    assert model.in_front(x).all()
    behind = x2.copy()
    behind[0, :3] = 2 * np.asarray(cam2.position) - x2[0, :3]
    one = model.take([3])
    assert not one.in_front(behind)[0] and not one.valid(behind)[0]
    assert np.all(np.isfinite(one.h(behind)))
    np.testing.assert_array_equal(one.jacobian(behind), 0.0)  # no information from behind the camera
    assert model.valid(x).all()
    assert_jacobian_matches(model, x)


def test_bbox_size_model_shrinks_with_range_and_its_jacobian_is_exact():
    x, _ = points_in_view(N)
    model = BBoxSizeModel(CAM, DRONE_SIZE_M["quadcopter"], 12.0, 1.0)
    depth = CAM.to_camera(x[:, :3])[:, 2]
    np.testing.assert_allclose(model.h(x)[:, 0], 1000.0 * 0.35 / depth, rtol=1e-12)
    assert_jacobian_matches(model, x)


def test_bbox_width_is_what_a_pinhole_camera_shows_of_a_fronto_parallel_drone():
    # Without distortion, the two tips of a 0.45 m span facing the camera project
    # exactly f_x L / Z apart, wherever the drone is in the image.
    cam = CameraModel((5.0, -3.0, 10.0), 30.0, 5.0, 0.0, Intrinsics(1000.0, 1010.0, 640.0, 360.0, 1280, 720))
    centres = np.asarray(cam.position) + cam.back_project(np.array([[640.0, 360.0], [100.0, 650.0]])) * 80.0
    right = cam.R_cam_to_enu[:, 0]
    uv_a = cam.project(centres - 0.225 * right)[0]
    uv_b = cam.project(centres + 0.225 * right)[0]
    width = np.linalg.norm(uv_b - uv_a, axis=1)
    x = np.concatenate([centres, np.zeros((2, 3))], -1)
    np.testing.assert_allclose(BBoxSizeModel(cam, 0.45, 5.0, 1.0).h(x)[:, 0], width, rtol=1e-12)


def test_azimuth_residual_wraps_across_north():
    model = AzimuthModel([0, 0, 0], 1.0)
    y = model.residual(np.radians([[0.1]]), np.radians([[359.9]]))
    assert np.degrees(y[0, 0]) == pytest.approx(0.2, abs=1e-9)
    y = model.residual(np.radians([[359.9]]), np.radians([[0.1]]))
    assert np.degrees(y[0, 0]) == pytest.approx(-0.2, abs=1e-9)
    radar = AzElRangeModel([0, 0, 0], 1.0, 1.0, 1.0)
    y = radar.residual(np.array([[0.001, 0.1, 1000.0]]), np.array([[2 * np.pi - 0.001, 0.1, 990.0]]))
    np.testing.assert_allclose(y, [[0.002, 0.0, 10.0]], atol=1e-12)


def test_angles_follow_compass_convention_of_core():
    x = random_states(50)
    s = SENSORS[:50]
    az, el, rng = az_el_range_from_enu(x[:, :3] - s)
    z = AzElRangeModel(s, 1, 1, 1).h(x)
    np.testing.assert_allclose(np.degrees(z[:, 0]), az, atol=1e-9)
    np.testing.assert_allclose(np.degrees(z[:, 1]), el, atol=1e-9)
    np.testing.assert_allclose(z[:, 2], rng, rtol=1e-12)


def test_jacobians_stay_finite_at_zero_horizontal_range_and_at_the_sensor():
    x = np.array([[0.0, 0.0, 100.0, 1.0, 1.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [1e-9, -1e-9, 50.0, 0, 0, 0]])
    for model in (
        AzimuthModel([0, 0, 0], 1.0),
        AzElModel([0, 0, 0], 1.0, 1.0),
        AzElRangeModel([0, 0, 0], 1.0, 1.0, 1.0),
        AcousticAzElModel([0, 0, 0], 1.0, 1.0),
    ):
        assert np.all(np.isfinite(model.h(x)))
        assert np.all(np.isfinite(model.jacobian(x)))
        # |d az / d p| is bounded by 1 / MIN_HORIZONTAL_RANGE_M.
        assert np.abs(model.jacobian(x)[:, 0, :3]).max() <= 1e3 * (1 + 1e-12)


def test_acoustic_delay_solves_the_emission_time_equation():
    model = AcousticAzElModel(SENSORS, 1.0, 1.0, 343.0)
    x = random_states()
    tau = model.delay_s(x)
    q = model.emission_offset_m(x)
    # The emission point is c * tau from the sensor, and tau > 0.
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 343.0 * tau, rtol=1e-12)
    assert np.all(tau > 0)
    # At rest the delay is range / c and the DOA is the plain geometric one.
    x0 = x.copy()
    x0[:, 3:] = 0.0
    np.testing.assert_allclose(model.delay_s(x0), np.linalg.norm(x0[:, :3] - SENSORS, axis=1) / 343.0, rtol=1e-12)
    np.testing.assert_allclose(model.h(x0), AzElModel(SENSORS, 1, 1).h(x0), atol=1e-12)


def test_acoustic_delay_stays_bounded_for_a_supersonic_sigma_point():
    # A UKF sigma point of a wide velocity covariance can be supersonic, nearly perpendicular
    # to its line of sight: the emission-time root ran to 1e150 s there, and the DOA's
    # spherical terms overflowed. Speeds above Mach 0.9 are scaled to it for the delay.
    import warnings

    model = AcousticAzElModel([0, 0, 0], 1.0, 1.0, 343.0)
    d = np.array([1000.0, 0.0, 50.0])
    rows = [np.r_[d, 1e-300, 5000.0, 0.0], np.r_[d, -1e-12, 400.0, 0.0], np.r_[d, 343.0, 0.0, 0.0],
            np.r_[d, 1e4, 1e4, -1e4]]
    x = np.array(rows)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tau = model.delay_s(x)
        z, J = model.h(x), model.jacobian(x)
    assert np.all(np.isfinite(tau)) and np.all(tau > 0)
    assert np.all(tau <= np.linalg.norm(d) / (0.1 * 343.0) * (1 + 1e-12))
    assert np.all(np.isfinite(z)) and np.all(np.isfinite(J))
    # Below Mach 0.9 nothing changes: the emission point is c * tau from the sensor.
    slow = np.array([np.r_[d, 300.0, 10.0, -5.0]])
    np.testing.assert_allclose(np.linalg.norm(model.emission_offset_m(slow), axis=1), 343.0 * model.delay_s(slow),
                               rtol=1e-12)


def test_acoustic_doa_lags_behind_a_crossing_target_by_the_delay():
    # A target 686 m north moving east at 30 m/s: sound takes ~2 s, so the DOA
    # points at where it was ~60 m ago.
    model = AcousticAzimuthModel([0, 0, 0], 1.0, 343.0)
    x = np.array([[0.0, 686.0, 0.0, 30.0, 0.0, 0.0]])
    tau = model.delay_s(x)[0]
    expected_tau = 686.0 / np.sqrt(343.0**2 - 30.0**2)  # |p - v tau| = c tau with d . v = 0
    assert tau == pytest.approx(expected_tau, rel=1e-12)
    az = model.h(x)[0, 0]
    assert np.degrees(az) == pytest.approx(np.degrees(np.arctan2(-30.0 * tau, 686.0)) % 360.0, abs=1e-9)


def test_r_is_diagonal_with_per_row_sigmas_in_radians_and_metres():
    model = AzElRangeModel(np.zeros((2, 3)), [1.0, 2.0], 0.5, 4.0)
    R = model.R()
    assert R.shape == (2, 3, 3)
    np.testing.assert_allclose(
        np.diagonal(R, axis1=1, axis2=2),
        [[np.radians(1) ** 2, np.radians(0.5) ** 2, 16.0], [np.radians(2) ** 2, np.radians(0.5) ** 2, 16.0]],
    )
    assert R[0, 0, 1] == 0.0
    # Row selection keeps each row's own noise.
    assert model.take([1]).R()[0, 0, 0] == pytest.approx(np.radians(2.0) ** 2)
    with pytest.raises(ValueError, match="sigma_az_deg must be > 0"):
        AzimuthModel([0, 0, 0], 0.0)
    with pytest.raises(ValueError, match="disagree in length"):
        AzimuthModel(np.zeros((3, 3)), [1.0, 2.0])


def site_sensors():
    return {
        "rf": Sensor("rf1", "rf", (10.0, 20.0, 2.0), sigma_az_deg=2.0),
        "ac": Sensor("ac1", "acoustic", (-5.0, 0.0, 1.0), sigma_az_deg=3.0, sigma_el_deg=4.0, speed_of_sound_mps=340.0),
        "radar": Sensor("rad", "radar", (0.0, 0.0, 5.0), sigma_az_deg=0.5, sigma_el_deg=0.7, sigma_range_m=3.0),
        "cam": Sensor(
            "cam1", "camera", (5.0, -3.0, 10.0), orientation=Orientation(30.0, 5.0, 2.0), intrinsics=INTR, sigma_px=2.0
        ),
        "adsb": Sensor("adsb", "adsb", (0.0, 0.0, 0.0), sigma_pos_m=15.0),
    }


def test_factory_builds_each_sensor_type_with_per_detection_sigma_overrides():
    s = site_sensors()
    model, z = measurement_for(
        s["rf"], [Detection(1.0, "rf1", 0, az_deg=359.5), Detection(1.0, "rf1", 1, az_deg=10.0, sigma_az_deg=5.0)]
    )
    assert isinstance(model, AzimuthModel) and z.shape == (2, 1)
    np.testing.assert_allclose(np.degrees(z[:, 0]), [359.5, 10.0])
    np.testing.assert_allclose(np.sqrt(model.R()[:, 0, 0]), np.radians([2.0, 5.0]))

    model, z = measurement_for(s["ac"], [Detection(1.0, "ac1", 0, az_deg=-10.0, el_deg=5.0)])
    assert isinstance(model, AcousticAzElModel)
    assert model.speed_of_sound_mps[0] == 340.0
    assert np.degrees(z[0, 0]) == pytest.approx(350.0)

    model, z = measurement_for(
        s["radar"], [Detection(2.0, "rad", 0, az_deg=45.0, el_deg=3.0, range_m=900.0, sigma_range_m=10.0)]
    )
    assert isinstance(model, AzElRangeModel)
    np.testing.assert_allclose(z, [[np.radians(45.0), np.radians(3.0), 900.0]])
    assert model.R()[0, 2, 2] == pytest.approx(100.0)

    model, z = measurement_for(s["cam"], [Detection(1.0, "cam1", 0, bbox=(100.0, 200.0, 120.0, 216.0))])
    assert isinstance(model, CameraPixelModel)
    np.testing.assert_allclose(z, [[110.0, 208.0]])

    model, z = measurement_for(s["adsb"], [Detection(1.0, "adsb", 0, position=(1.0, 2.0, 300.0))])
    assert isinstance(model, PositionModel)
    np.testing.assert_allclose(z, [[1.0, 2.0, 300.0]])
    assert model.R()[0, 0, 0] == pytest.approx(225.0)


def test_factory_uses_elevation_only_when_the_sensor_and_every_detection_have_it():
    rf_el = Sensor("rf2", "rf", (0.0, 0.0, 2.0), sigma_az_deg=2.0, sigma_el_deg=3.0)
    model, z = measurement_for(rf_el, [Detection(1.0, "rf2", 0, az_deg=10.0, el_deg=4.0)])
    assert isinstance(model, AzElModel) and z.shape == (1, 2)
    model, z = measurement_for(rf_el, [Detection(1.0, "rf2", 0, az_deg=10.0)])
    assert isinstance(model, AzimuthModel) and z.shape == (1, 1)
    radar_2d = Sensor("r2d", "radar", (0.0, 0.0, 5.0), sigma_az_deg=0.5, sigma_range_m=3.0)
    model, z = measurement_for(radar_2d, [Detection(1.0, "r2d", 0, az_deg=90.0, range_m=700.0)])
    assert isinstance(model, AzRangeModel)
    np.testing.assert_allclose(z, [[np.pi / 2, 700.0]])


def test_factory_errors_name_the_sensor_detection_and_field():
    s = site_sensors()
    with pytest.raises(ValueError, match=r"detection 7 from sensor 'rad' \(radar\) lacks range_m"):
        measurement_for(s["radar"], [Detection(1.0, "rad", 7, az_deg=1.0, el_deg=1.0)])
    with pytest.raises(ValueError, match=r"detection 4 from sensor 'rf1': az_deg must be finite, got nan"):
        measurement_for(s["rf"], [Detection(1.0, "rf1", 3, az_deg=1.0), Detection(1.0, "rf1", 4, az_deg=float("nan"))])
    with pytest.raises(ValueError, match=r"sensor 'rf1', detection 5: sigma_az_deg must be finite and > 0, got -1.0"):
        measurement_for(s["rf"], [Detection(1.0, "rf1", 5, az_deg=1.0, sigma_az_deg=-1.0)])
    with pytest.raises(ValueError, match="lacks bbox"):
        measurement_for(s["cam"], [Detection(1.0, "cam1", 3)])
    with pytest.raises(ValueError, match=r"detections \[1\] lack el_deg"):
        measurement_for(
            s["ac"], [Detection(1.0, "ac1", 0, az_deg=1.0, el_deg=1.0), Detection(1.0, "ac1", 1, az_deg=2.0)]
        )


def test_bbox_size_evidence_only_for_classes_of_known_size():
    cam = site_sensors()["cam"]
    dets = [
        Detection(1.0, "cam1", 0, bbox=(100.0, 200.0, 120.0, 216.0), cls="quadcopter"),
        Detection(1.0, "cam1", 1, bbox=(300.0, 200.0, 330.0, 210.0), cls="balloon"),
        Detection(1.0, "cam1", 2, bbox=(400.0, 200.0, 440.0, 215.0), cls="Fixed-Wing"),
    ]
    model, z, mask = bbox_size_for(cam, dets)
    np.testing.assert_array_equal(mask, [True, False, True])
    np.testing.assert_allclose(z[:, 0], [20.0, 40.0])
    np.testing.assert_allclose(model.size_m, [0.35, 1.2])
    # Weak evidence: sigma at least 30 % of the measured width.
    assert np.all(np.sqrt(model.R()[:, 0, 0]) >= 0.3 * z[:, 0])


def test_bbox_size_evidence_shrinks_the_range_uncertainty_of_a_single_camera_track():
    from droneshield.tracking.filters import EKF

    # A quadcopter 60 m out spans ~6 px: the width says the depth to ~20 m.
    r_true = 60.0
    u = CAM.back_project(np.array([[500.0, 300.0]]))[0]
    x_true = np.concatenate([np.asarray(CAM.position) + u * r_true, [5.0, 0.0, 0.0]])[None]
    # Prior: right direction, 40 % range error, 100 m (1 sigma) in every direction.
    x = x_true.copy()
    x[0, :3] = np.asarray(CAM.position) + u * r_true * 1.4
    P = np.diag([100.0**2] * 3 + [5.0**2] * 3)[None]
    ekf = EKF()
    centre = CameraPixelModel(CAM, 1.0)
    r = ekf.update(centre, x, P, centre.h(x_true))
    var_los_before = u @ r.P[0, :3, :3] @ u
    size = BBoxSizeModel(CAM, 0.35, BBoxSizeModel(CAM, 0.35, 1.0, 1.0).h(x_true)[0], 1.0)
    r2 = ekf.update(size, r.x, r.P, size.h(x_true))
    var_los_after = u @ r2.P[0, :3, :3] @ u
    range_before = np.linalg.norm(r.x[0, :3] - np.asarray(CAM.position))
    range_after = np.linalg.norm(r2.x[0, :3] - np.asarray(CAM.position))
    assert var_los_after < 0.5 * var_los_before
    assert abs(range_after - r_true) < abs(range_before - r_true)
