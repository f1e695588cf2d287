"""Geometry of the shared vocabulary: compass azimuth, elevation, wrap-around,
camera projection and back-projection, geodetic <-> ENU."""
import numpy as np
import pytest

from droneshield.core.angles import (
    angle_diff_deg,
    az_el_from_enu,
    az_el_range_from_enu,
    circular_mean_deg,
    unit_vector_from_az_el,
    wrap_deg_180,
    wrap_deg_360,
)
from droneshield.core.camera import CameraModel, Intrinsics, rotation_camera_to_enu
from droneshield.core.frames import GeodeticOrigin, enu_to_geodetic, geodetic_to_enu


@pytest.mark.parametrize(
    "delta, az, el",
    [
        ((0, 100, 0), 0.0, 0.0),  # due north
        ((100, 0, 0), 90.0, 0.0),  # due east: compass bearing, clockwise
        ((0, -100, 0), 180.0, 0.0),
        ((-100, 0, 0), 270.0, 0.0),
        ((100, 100, 0), 45.0, 0.0),
        ((0, 100, 100), 0.0, 45.0),
        ((-50, 50 * np.sqrt(3), 0), 330.0, 0.0),
        ((0, 100, -100 * np.sqrt(3)), 0.0, -60.0),
    ],
)
def test_az_el_of_known_points(delta, az, el):
    a, e = az_el_from_enu(np.array(delta, float))
    assert angle_diff_deg(float(a), az) == pytest.approx(0.0, abs=1e-12)
    assert float(e) == pytest.approx(el, abs=1e-12)
    assert 0.0 <= float(a) < 360.0


def test_range_is_euclidean_distance():
    _, _, r = az_el_range_from_enu(np.array([3.0, 4.0, 12.0]))
    assert float(r) == pytest.approx(13.0, abs=1e-12)


def test_wrap_around_359_and_1_are_two_degrees_apart():
    assert angle_diff_deg(1.0, 359.0) == pytest.approx(2.0)
    assert angle_diff_deg(359.0, 1.0) == pytest.approx(-2.0)
    assert abs(angle_diff_deg(180.0, 0.0)) == pytest.approx(180.0)
    assert wrap_deg_360(-30.0) == pytest.approx(330.0)
    assert wrap_deg_360(720.0) == 0.0
    assert wrap_deg_360(-1e-17) == 0.0  # never returns 360
    assert wrap_deg_180(190.0) == pytest.approx(-170.0)
    assert circular_mean_deg([350.0, 10.0]) == pytest.approx(0.0, abs=1e-9)


def test_wrap_is_vectorised_and_stays_in_range():
    a = np.linspace(-1000, 1000, 2001)
    w = wrap_deg_360(a)
    assert np.all((w >= 0) & (w < 360))
    assert np.allclose(np.cos(np.radians(w)), np.cos(np.radians(a)))
    d = angle_diff_deg(a, 0.0)
    assert np.all((d >= -180) & (d < 180))


def test_unit_vector_inverts_az_el():
    rng = np.random.default_rng(1)
    az = rng.uniform(0, 360, 500)
    el = rng.uniform(-89, 89, 500)
    v = unit_vector_from_az_el(az, el)
    assert np.allclose(np.linalg.norm(v, axis=-1), 1.0)
    a2, e2 = az_el_from_enu(v * rng.uniform(1, 5000, (500, 1)))
    assert np.max(np.abs(angle_diff_deg(a2, az))) < 1e-9
    assert np.max(np.abs(e2 - el)) < 1e-9


def _camera(distortion=(-0.25, 0.08, 0.0015, -0.001, -0.01), yaw=37.0, pitch=8.0, roll=3.0):
    K = Intrinsics(fx=1400.0, fy=1380.0, cx=955.0, cy=545.0, width=1920, height=1080, distortion=distortion)
    return CameraModel(position=(12.0, -40.0, 3.0), yaw_deg=yaw, pitch_deg=pitch, roll_deg=roll, intrinsics=K)


def test_camera_axes_are_right_handed_and_forward_is_yaw_pitch():
    R = rotation_camera_to_enu(37.0, 8.0, 3.0)
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    az, el = az_el_from_enu(R[:, 2])
    assert float(az) == pytest.approx(37.0)
    assert float(el) == pytest.approx(8.0)
    # With no roll, the image's "down" axis has a negative up-component.
    assert rotation_camera_to_enu(0.0, 0.0, 0.0)[2, 1] == pytest.approx(-1.0)


def test_optical_axis_projects_to_principal_point():
    cam = _camera()
    uv, ok = cam.project(np.asarray(cam.position) + 250.0 * cam.R_cam_to_enu[:, 2])
    assert ok
    assert np.allclose(uv, [955.0, 545.0], atol=1e-9)


def test_point_to_the_right_lands_right_of_centre_and_above_lands_higher():
    cam = _camera(distortion=(0, 0, 0, 0, 0), roll=0.0, pitch=0.0, yaw=0.0)
    c = np.asarray(cam.position)
    uv_right, _ = cam.project(c + [10.0, 100.0, 0.0])  # east of the north-looking axis
    uv_up, _ = cam.project(c + [0.0, 100.0, 10.0])
    assert uv_right[0] > 955.0 and uv_right[1] == pytest.approx(545.0)
    assert uv_up[1] < 545.0  # pixel v grows downward


def test_camera_projection_back_projection_round_trip_to_1e9():
    cam = _camera()
    rng = np.random.default_rng(7)
    # points spread over the image, at ranges 20 m .. 3 km
    u = rng.uniform(0, 1920, 400)
    v = rng.uniform(0, 1080, 400)
    rays = cam.back_project(np.stack([u, v], axis=-1))
    ranges = rng.uniform(20, 3000, (400, 1))
    pts = np.asarray(cam.position) + rays * ranges
    uv, ok = cam.project(pts)
    assert ok.all()
    assert np.max(np.abs(uv - np.stack([u, v], axis=-1))) < 1e-9
    # and the other way: world point -> pixel -> ray points at the world point
    d = pts - np.asarray(cam.position)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    assert np.max(np.abs(cam.back_project(uv) - d)) < 1e-9


def test_points_behind_the_camera_are_flagged():
    cam = _camera()
    behind = np.asarray(cam.position) - 100.0 * cam.R_cam_to_enu[:, 2]
    uv, ok = cam.project(behind)
    assert not ok and np.all(np.isnan(uv))


def test_projection_jacobian_matches_numeric():
    cam = _camera()
    p = np.asarray(cam.position) + 300.0 * unit_vector_from_az_el(45.0, 12.0)
    J = cam.projection_jacobian(p)
    eps = 1e-4
    Jn = np.column_stack(
        [(cam.project(p + eps * e)[0] - cam.project(p - eps * e)[0]) / (2 * eps) for e in np.eye(3)]
    )
    assert np.allclose(J, Jn, rtol=1e-6, atol=1e-8)


def test_geodetic_enu_round_trip():
    origin = GeodeticOrigin(lat=-1.9441, lon=30.0619, alt=1567.0)  # Kigali
    enu = np.array([[0.0, 0.0, 0.0], [1000.0, -2500.0, 120.0], [-300.0, 40.0, 5.0]])
    lat, lon, alt = enu_to_geodetic(enu, origin)
    assert lat[0] == pytest.approx(origin.lat) and lon[0] == pytest.approx(origin.lon)
    back = geodetic_to_enu(lat, lon, alt, origin)
    assert np.max(np.abs(back - enu)) < 1e-6
    # 1 km east is ~0.009 deg of longitude near the equator
    assert lon[1] - origin.lon == pytest.approx(1000.0 / (6378137.0 * np.cos(np.radians(origin.lat))) * 180 / np.pi, rel=1e-2)
