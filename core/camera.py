"""Pinhole camera with OpenCV (Brown–Conrady) distortion, posed in ENU.

Frames
------
World: ENU metres (x east, y north, z up).
Camera: OpenCV convention, x right, y down, z along the optical axis.
Pixels: ``u`` to the right, ``v`` down, origin at the top-left corner of the
image (so a bbox is ``[u_min, v_min, u_max, v_max]``).

Orientation: ``yaw_deg`` is the compass bearing of the optical axis, ``pitch_deg``
its elevation above the horizontal (up positive), ``roll_deg`` a rotation about
the optical axis, positive when the image's right side dips (clockwise as seen
from behind the camera).

Distortion (OpenCV ``k1, k2, p1, p2, k3``) on normalised coordinates
``x = X/Z, y = Y/Z``, ``r^2 = x^2 + y^2``::

    x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
    y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y
    u = fx x_d + cx,   v = fy y_d + cy
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Intrinsics", "CameraModel", "rotation_camera_to_enu"]


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels; ``distortion`` is OpenCV ``(k1, k2, p1, p2, k3)``."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    distortion: tuple = (0.0, 0.0, 0.0, 0.0, 0.0)

    def __post_init__(self):
        d = tuple(float(x) for x in self.distortion)
        if len(d) < 5:
            d = d + (0.0,) * (5 - len(d))
        object.__setattr__(self, "distortion", d[:5])


def rotation_camera_to_enu(yaw_deg: float, pitch_deg: float, roll_deg: float = 0.0) -> np.ndarray:
    """3x3 rotation whose columns are the camera's x (right), y (down), z (forward) axes in ENU."""
    yaw, pitch, roll = np.radians([yaw_deg, pitch_deg, roll_deg])
    f = np.array([np.sin(yaw) * np.cos(pitch), np.cos(yaw) * np.cos(pitch), np.sin(pitch)])
    r0 = np.array([np.cos(yaw), -np.sin(yaw), 0.0])  # horizontal right-hand direction
    d0 = np.cross(f, r0)  # down in the image when roll = 0
    r = np.cos(roll) * r0 + np.sin(roll) * d0
    d = -np.sin(roll) * r0 + np.cos(roll) * d0
    return np.column_stack([r, d, f])


def _distort(x, y, k):
    k1, k2, p1, p2, k3 = k
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return xd, yd


def _distort_jacobian(x, y, k):
    """d(xd, yd)/d(x, y) as four arrays (a = dxd/dx, b = dxd/dy, c = dyd/dx, d = dyd/dy)."""
    k1, k2, p1, p2, k3 = k
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    dradial_dr2 = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
    a = radial + x * dradial_dr2 * 2.0 * x + 2.0 * p1 * y + p2 * 6.0 * x
    b = x * dradial_dr2 * 2.0 * y + 2.0 * p1 * x + p2 * 2.0 * y
    c = y * dradial_dr2 * 2.0 * x + p1 * 2.0 * x + 2.0 * p2 * y
    d = radial + y * dradial_dr2 * 2.0 * y + p1 * 6.0 * y + 2.0 * p2 * x
    return a, b, c, d


@dataclass(frozen=True)
class CameraModel:
    """A posed camera: ENU position (m), orientation (deg) and intrinsics (px)."""

    position: tuple
    yaw_deg: float
    pitch_deg: float
    roll_deg: float
    intrinsics: Intrinsics
    R_cam_to_enu: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "position", tuple(float(v) for v in self.position))
        object.__setattr__(self, "R_cam_to_enu", rotation_camera_to_enu(self.yaw_deg, self.pitch_deg, self.roll_deg))

    # -- world -> pixels ----------------------------------------------------
    def to_camera(self, points_enu) -> np.ndarray:
        """ENU points (..., 3) to camera-frame coordinates (..., 3), metres."""
        p = np.asarray(points_enu, dtype=float) - np.asarray(self.position)
        return p @ self.R_cam_to_enu  # row-vector form of R^T (p - c)

    def project(self, points_enu):
        """Pixels of ENU points.

        Returns ``(uv, in_front)``: ``uv`` (..., 2) pixels and a boolean mask of
        points in front of the camera (Z > 0). Points behind get NaN pixels.
        """
        pc = self.to_camera(points_enu)
        Z = pc[..., 2]
        in_front = Z > 1e-9
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where(in_front, pc[..., 0] / Z, np.nan)
            y = np.where(in_front, pc[..., 1] / Z, np.nan)
        K = self.intrinsics
        xd, yd = _distort(x, y, K.distortion)
        uv = np.stack([K.fx * xd + K.cx, K.fy * yd + K.cy], axis=-1)
        return uv, in_front

    def in_image(self, uv) -> np.ndarray:
        """Boolean mask of pixels inside the image rectangle."""
        uv = np.asarray(uv, dtype=float)
        K = self.intrinsics
        return (uv[..., 0] >= 0) & (uv[..., 0] <= K.width) & (uv[..., 1] >= 0) & (uv[..., 1] <= K.height)

    def projection_jacobian(self, point_enu) -> np.ndarray:
        """d(u, v)/d(e, n, u) at one ENU point: a 2x3 matrix (pixels per metre)."""
        pc = self.to_camera(point_enu)
        X, Y, Z = pc
        x, y = X / Z, Y / Z
        K = self.intrinsics
        a, b, c, d = _distort_jacobian(x, y, K.distortion)
        dxy_dpc = np.array([[1.0 / Z, 0.0, -X / (Z * Z)], [0.0, 1.0 / Z, -Y / (Z * Z)]])
        duv_dxy = np.array([[K.fx * a, K.fx * b], [K.fy * c, K.fy * d]])
        return duv_dxy @ dxy_dpc @ self.R_cam_to_enu.T

    # -- pixels -> world ray ------------------------------------------------
    def undistort_normalised(self, uv, iterations: int = 50, tol: float = 1e-14):
        """Undistorted normalised coordinates (x, y) of pixels, by Newton's method."""
        uv = np.asarray(uv, dtype=float)
        K = self.intrinsics
        xd = (uv[..., 0] - K.cx) / K.fx
        yd = (uv[..., 1] - K.cy) / K.fy
        x, y = xd.copy(), yd.copy()
        for _ in range(iterations):
            fx_, fy_ = _distort(x, y, K.distortion)
            rx, ry = fx_ - xd, fy_ - yd
            if np.all(np.abs(rx) < tol) and np.all(np.abs(ry) < tol):
                break
            a, b, c, d = _distort_jacobian(x, y, K.distortion)
            det = a * d - b * c
            x = x - (d * rx - b * ry) / det
            y = y - (-c * rx + a * ry) / det
        return x, y

    def back_project(self, uv) -> np.ndarray:
        """Unit ENU line-of-sight ray(s) (..., 3) through pixel(s) ``uv`` (..., 2)."""
        x, y = self.undistort_normalised(uv)
        ray_cam = np.stack([x, y, np.ones_like(x)], axis=-1)
        ray = ray_cam @ self.R_cam_to_enu.T
        return ray / np.linalg.norm(ray, axis=-1, keepdims=True)
