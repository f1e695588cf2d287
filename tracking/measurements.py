"""Measurement models, vectorised over (state, detection) pairs.

Frame and units: states are ENU ``[e, n, u, ve, vn, vu]`` (m, m/s) about the
site origin; sensor positions ENU metres. **Angles are radians inside these
models**: azimuth is the compass bearing ``atan2(de, dn)`` in [0, 2 pi)
(clockwise from north), elevation ``atan2(du, hypot(de, dn))``. Ranges m,
pixels px (``u`` right, ``v`` down, top-left origin).

Every model is built from per-row sensor parameters (``(n, 3)`` positions,
``(n,)`` sigmas; a single row broadcasts), so one instance serves a batch of
detections from several sensors. ``h`` and ``jacobian`` are pure functions of
their array argument and broadcast: ``x`` may be ``(n, 6)`` or ``(k, n, 6)``
(the UKF passes sigma points that way), returning ``(..., dim)`` and
``(..., dim, 6)``. ``residual`` wraps the angle components (``angle_mask``)
to [-pi, pi); ``R()`` returns ``(n, dim, dim)``.

Geometry guards (documented, tested): the azimuth Jacobian is singular at
zero horizontal range; it is evaluated with the horizontal range clamped to
:data:`MIN_HORIZONTAL_RANGE_M` so values stay finite (the bearing carries no
information there). Camera points at or behind the image plane are clamped to
a depth of :data:`MIN_CAMERA_DEPTH_M`, and points far outside the image (beyond
:data:`CAMERA_FOV_MARGIN` times the corner's normalised radius, where the
distortion polynomial is meaningless) radially onto that cone; there the
Jacobian is zero. :meth:`CameraPixelModel.valid` says which rows are inside,
so the tracker can gate the others out.

The equations are in ``docs/tracking_models.md``.
"""

from __future__ import annotations

import copy
import math
from typing import Any, Optional, Protocol, Sequence, Tuple, runtime_checkable

import numpy as np

from droneshield.core.angles import wrap_rad_pi
from droneshield.core.camera import CameraModel, _distort, _distort_jacobian
from droneshield.core.types import Detection, Sensor

__all__ = [
    "MeasurementModel",
    "AzimuthModel",
    "AzElModel",
    "AzElRangeModel",
    "AzRangeModel",
    "AcousticAzimuthModel",
    "AcousticAzElModel",
    "CameraPixelModel",
    "BBoxSizeModel",
    "PositionModel",
    "DRONE_SIZE_M",
    "MIN_HORIZONTAL_RANGE_M",
    "MIN_CAMERA_DEPTH_M",
    "CAMERA_FOV_MARGIN",
    "measurement_for",
    "bbox_size_for",
    "drone_size_m",
    "range_beyond_sensor",
]

#: Horizontal range (m) below which the azimuth Jacobian is evaluated at this range.
MIN_HORIZONTAL_RANGE_M = 1e-3
#: Camera-frame depth (m) to which points at or behind the image plane are clamped.
MIN_CAMERA_DEPTH_M = 1e-3
#: The camera model is trusted out to this multiple of the image corner's normalised radius.
CAMERA_FOV_MARGIN = 1.5

#: Typical span (m) of drone classes, for bbox-width range evidence: a small
#: quadcopter (DJI Mavic/Phantom class, motor-to-motor diagonal) 0.35 m; a
#: hexacopter 0.6 m; a small fixed-wing (wingspan) 1.2 m; the generic detector
#: class "drone" 0.45 m, the middle of the 0.3-0.6 m of common small UAS (the
#: simulator draws drone spans uniformly from that range).
DRONE_SIZE_M = {
    "drone": 0.45,
    "quadcopter": 0.35,
    "hexacopter": 0.6,
    "fixed_wing": 1.2,
}


def drone_size_m(cls: Optional[str]) -> Optional[float]:
    """Physical size (m) of a detection class from :data:`DRONE_SIZE_M`, or None if unknown.

    Class names are matched case-insensitively with ``-`` and spaces read as ``_``.
    """
    if not cls:
        return None
    return DRONE_SIZE_M.get(str(cls).strip().lower().replace("-", "_").replace(" ", "_"))


@runtime_checkable
class MeasurementModel(Protocol):
    """What the filters need from a measurement model (angles in radians inside).

    ``angle_mask`` (dim,) marks angle components (wrapped residuals, circular
    means in the UKF).
    """

    dim: int
    angle_mask: np.ndarray

    def h(self, x: np.ndarray) -> np.ndarray: ...

    def jacobian(self, x: np.ndarray) -> np.ndarray: ...

    def residual(self, z: np.ndarray, zhat: np.ndarray) -> np.ndarray: ...

    def R(self) -> np.ndarray: ...


def _rows(a, width: Optional[int] = None, name: str = "value") -> np.ndarray:
    """Per-row parameter array: scalars become (1,), (width,) vectors become (1, width)."""
    arr = np.asarray(a, dtype=float)
    if width is None:
        arr = np.atleast_1d(arr)
        if arr.ndim != 1:
            raise ValueError(f"{name} must be a scalar or a 1-D array, got shape {arr.shape}")
    else:
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != width:
            raise ValueError(f"{name} must have shape (n, {width}) or ({width},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {_offenders(~np.isfinite(arr), arr)}")
    return arr


def _offenders(bad: np.ndarray, arr: np.ndarray, limit: int = 5) -> str:
    """'row i: value' for the first few offending rows (messages stay short for big batches)."""
    rows = np.flatnonzero(bad.reshape(bad.shape[0], -1).any(axis=1))
    shown = ", ".join(f"row {i}: {arr[i].tolist()}" for i in rows[:limit])
    return shown + (f" (and {len(rows) - limit} more rows)" if len(rows) > limit else "")


def _positive(arr: np.ndarray, name: str) -> np.ndarray:
    if np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0, got {_offenders(arr <= 0, arr)}")
    return arr


class _RowModel:
    """Shared plumbing: per-row arrays, residual wrapping, diagonal R, row selection."""

    _row_arrays: Tuple[str, ...] = ()
    angle_mask: np.ndarray
    dim: int

    @property
    def n_rows(self) -> int:
        """Number of rows (1 means it broadcasts over any batch)."""
        return max(getattr(self, a).shape[0] for a in self._row_arrays)

    def _check_rows(self):
        sizes = {getattr(self, a).shape[0] for a in self._row_arrays} - {1}
        if len(sizes) > 1:
            raise ValueError(f"{type(self).__name__}: per-row parameters disagree in length: {sorted(sizes)}")

    #: per-row arrays that set only the noise R, not the prediction h(x) or its Jacobian
    _noise_arrays: Tuple[str, ...] = ("sigma",)

    def prediction_row_invariant(self) -> bool:
        """True if every row predicts the same ``h(x)`` and Jacobian (rows differ in R only).

        Holds for one sensor's scan: the geometry arrays (sensor position, camera
        intrinsics, speed of sound) repeat on every row and only the noise varies.
        The tracker's gate then linearises each track once, not once per pair.
        """
        for a in self._row_arrays:
            if a in self._noise_arrays:
                continue
            arr = getattr(self, a)
            if arr.shape[0] > 1 and not np.array_equal(arr, np.broadcast_to(arr[:1], arr.shape)):
                return False
        return True

    def take(self, index) -> "_RowModel":
        """A model for the selected rows (integer or boolean index)."""
        out = copy.copy(self)
        out.__dict__.pop("_R_cache", None)
        n = self.n_rows
        for a in self._row_arrays:
            arr = getattr(self, a)
            if arr.shape[0] == n and n > 1:
                setattr(out, a, arr[index])
        return out

    def residual(self, z, zhat):
        """``z - zhat`` with angle components wrapped to [-pi, pi) (radians)."""
        y = np.asarray(z, dtype=float) - np.asarray(zhat, dtype=float)
        if np.any(self.angle_mask):
            y = y.copy()
            y[..., self.angle_mask] = wrap_rad_pi(y[..., self.angle_mask])
        return y

    def R(self):
        """Measurement noise covariance (n, dim, dim), diagonal (radians^2, m^2, px^2).

        Each model's ``_sigmas()`` gives the (n, dim) standard deviations. The
        array is computed once per model and returned read-only.
        """
        R = self.__dict__.get("_R_cache")
        if R is None:
            s = self._sigmas()
            R = s[:, :, None] * np.eye(self.dim)[None] * s[:, None, :]
            R.setflags(write=False)
            self._R_cache = R
        return R


def _spherical(d: np.ndarray, components: Tuple[str, ...]):
    """Az / el / range of ENU offsets ``d`` (..., 3) and their Jacobian (..., dim, 3)."""
    de, dn, du = d[..., 0], d[..., 1], d[..., 2]
    rho2 = de * de + dn * dn
    rho2s = np.maximum(rho2, MIN_HORIZONTAL_RANGE_M**2)
    rhos = np.sqrt(rho2s)
    r2s = rho2s + du * du
    values, rows = [], []
    zero = np.zeros_like(de)
    for c in components:
        if c == "az":
            values.append(np.mod(np.arctan2(de, dn), 2.0 * np.pi))
            rows.append(np.stack([dn / rho2s, -de / rho2s, zero], -1))
        elif c == "el":
            values.append(np.arctan2(du, np.sqrt(rho2)))
            k = -du / (r2s * rhos)
            rows.append(np.stack([k * de, k * dn, rhos / r2s], -1))
        elif c == "range":
            r = np.sqrt(rho2 + du * du)
            rs = np.sqrt(r2s)
            values.append(r)
            rows.append(np.stack([de / rs, dn / rs, du / rs], -1))
        else:  # pragma: no cover - components are fixed by the classes below
            raise ValueError(c)
    return np.stack(values, -1), np.stack(rows, -2)


class _SphericalModel(_RowModel):
    r"""Angles (and range) of the target seen from the sensor, no propagation delay.

    .. math::

        d = p - s,\quad \mathrm{az} = \operatorname{atan2}(d_e, d_n),\quad
        \mathrm{el} = \operatorname{atan2}(d_u, \sqrt{d_e^2 + d_n^2}),\quad r = \lVert d \rVert
    """

    COMPONENTS: Tuple[str, ...] = ()

    def __init__(self, sensor_pos_m, sigma_az_deg=None, sigma_el_deg=None, sigma_range_m=None):
        self.sensor_pos_m = _rows(sensor_pos_m, 3, "sensor_pos_m")
        sig = {"az": sigma_az_deg, "el": sigma_el_deg, "range": sigma_range_m}
        cols = []
        for c in self.COMPONENTS:
            name = {"az": "sigma_az_deg", "el": "sigma_el_deg", "range": "sigma_range_m"}[c]
            if sig[c] is None:
                raise ValueError(f"{type(self).__name__} needs {name}")
            v = _positive(_rows(sig[c], None, name), name)
            cols.append(np.radians(v) if c != "range" else v)
        n = max(len(c) for c in cols)
        self.sigma = np.stack([np.broadcast_to(c, (n,)) for c in cols], -1)  # (n, dim), rad / m
        self.dim = len(self.COMPONENTS)
        self.angle_mask = np.array([c != "range" for c in self.COMPONENTS])
        self._row_arrays = ("sensor_pos_m", "sigma")
        self._check_rows()

    def _sigmas(self):
        return np.broadcast_to(self.sigma, (self.n_rows, self.dim))

    def h(self, x):
        """Predicted measurement (..., dim): radians (az in [0, 2 pi)) and metres."""
        x = np.asarray(x, dtype=float)
        return _spherical(x[..., 0:3] - self.sensor_pos_m, self.COMPONENTS)[0]

    def jacobian(self, x):
        """Analytic dh/dx (..., dim, 6); zero velocity columns."""
        x = np.asarray(x, dtype=float)
        J3 = _spherical(x[..., 0:3] - self.sensor_pos_m, self.COMPONENTS)[1]
        return np.concatenate([J3, np.zeros(J3.shape[:-1] + (3,))], -1)


class AzimuthModel(_SphericalModel):
    """Azimuth only (rad): passive RF direction finding. ``sigma_az_deg`` in degrees."""

    COMPONENTS = ("az",)

    def __init__(self, sensor_pos_m, sigma_az_deg):
        super().__init__(sensor_pos_m, sigma_az_deg=sigma_az_deg)


class AzElModel(_SphericalModel):
    """Azimuth and elevation (rad). Sigmas in degrees."""

    COMPONENTS = ("az", "el")

    def __init__(self, sensor_pos_m, sigma_az_deg, sigma_el_deg):
        super().__init__(sensor_pos_m, sigma_az_deg=sigma_az_deg, sigma_el_deg=sigma_el_deg)


class AzElRangeModel(_SphericalModel):
    """Radar: azimuth, elevation (rad) and range (m). Sigmas in degrees and metres."""

    COMPONENTS = ("az", "el", "range")

    def __init__(self, sensor_pos_m, sigma_az_deg, sigma_el_deg, sigma_range_m):
        super().__init__(sensor_pos_m, sigma_az_deg, sigma_el_deg, sigma_range_m)


class AzRangeModel(_SphericalModel):
    """2-D radar: azimuth (rad) and slant range (m)."""

    COMPONENTS = ("az", "range")

    def __init__(self, sensor_pos_m, sigma_az_deg, sigma_range_m):
        super().__init__(sensor_pos_m, sigma_az_deg=sigma_az_deg, sigma_range_m=sigma_range_m)


# Speed (fraction of the speed of sound) above which acoustic_delay_s scales a state's
# velocity down: the emission-time equation has no bounded root for a source near or above
# Mach 1, which only the sigma points of a wide velocity covariance reach.
MAX_ACOUSTIC_SOURCE_MACH = 0.9


def acoustic_delay_s(x: np.ndarray, sensor_pos_m: np.ndarray, speed_of_sound_mps) -> np.ndarray:
    r"""Propagation delay :math:`\tau` (s) of sound received at the state's time.

    With ``x`` the state at reception time (ENU m, m/s), :math:`d = p - s` and
    constant velocity over :math:`\tau`, the emission point :math:`p - v\tau`
    is :math:`c\tau` from the sensor:

    .. math::

        (v\cdot v - c^2)\,\tau^2 - 2 (d\cdot v)\,\tau + d\cdot d = 0,\qquad
        \tau = \frac{2\, d\cdot d}{-b + \sqrt{b^2 - 4 a\, d\cdot d}}

    (the positive root in the cancellation-free form; :math:`a = v\cdot v - c^2`,
    :math:`b = -2 d\cdot v`).

    A source at or above the speed of sound has no such root outside its Mach cone, and
    near :math:`d \perp v` the root runs to infinity; no drone flies so, but the sigma
    points of a wide velocity covariance do. Speeds above ``MAX_ACOUSTIC_SOURCE_MACH``
    (0.9) are scaled down to it for the delay, which bounds :math:`\tau` by
    :math:`|d| / (0.1 c)`; states below it are untouched.
    """
    x = np.asarray(x, dtype=float)
    d = x[..., 0:3] - sensor_pos_m
    v = x[..., 3:6]
    c = np.asarray(speed_of_sound_mps, dtype=float)
    vv = np.sum(v * v, -1)
    v_max2 = (MAX_ACOUSTIC_SOURCE_MACH * c) ** 2
    fast = vv > v_max2
    if np.any(fast):
        v = v * np.where(fast, np.sqrt(v_max2 / np.where(fast, vv, 1.0)), 1.0)[..., None]
        vv = np.minimum(vv, v_max2)
    a = vv - c * c
    b = -2.0 * np.sum(d * v, -1)
    dd = np.sum(d * d, -1)
    disc = np.maximum(b * b - 4.0 * a * dd, 0.0)
    den = -b + np.sqrt(disc)
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.where(den > 0, 2.0 * dd / np.where(den > 0, den, 1.0), 0.0)
    return tau


class _AcousticModel(_RowModel):
    r"""Acoustic direction of arrival with the propagation delay modelled.

    The DOA received at time :math:`t` points at the emission position
    :math:`q = d - v\tau` (:func:`acoustic_delay_s`); ``h`` gives its angles.
    The Jacobian includes :math:`\partial\tau/\partial x` by implicit
    differentiation of :math:`g(\tau, d, v) = 0`:

    .. math::

        \frac{\partial \tau}{\partial d} = \frac{q}{q\cdot v + c^2\tau},\quad
        \frac{\partial \tau}{\partial v} = \frac{-\tau\, q}{q\cdot v + c^2\tau},\quad
        \frac{\partial q}{\partial p} = I - v \frac{\partial \tau}{\partial d}^{\!T},\quad
        \frac{\partial q}{\partial v} = -\tau I - v \frac{\partial \tau}{\partial v}^{\!T}
    """

    COMPONENTS: Tuple[str, ...] = ()

    def __init__(self, sensor_pos_m, sigma_az_deg, sigma_el_deg=None, speed_of_sound_mps=343.0):
        self.sensor_pos_m = _rows(sensor_pos_m, 3, "sensor_pos_m")
        cols = [np.radians(_positive(_rows(sigma_az_deg, None, "sigma_az_deg"), "sigma_az_deg"))]
        if "el" in self.COMPONENTS:
            if sigma_el_deg is None:
                raise ValueError(f"{type(self).__name__} needs sigma_el_deg")
            cols.append(np.radians(_positive(_rows(sigma_el_deg, None, "sigma_el_deg"), "sigma_el_deg")))
        n = max(len(c) for c in cols)
        self.sigma = np.stack([np.broadcast_to(c, (n,)) for c in cols], -1)
        self.speed_of_sound_mps = _positive(_rows(speed_of_sound_mps, None, "speed_of_sound_mps"), "speed_of_sound_mps")
        self.dim = len(self.COMPONENTS)
        self.angle_mask = np.ones(self.dim, dtype=bool)
        self._row_arrays = ("sensor_pos_m", "sigma", "speed_of_sound_mps")
        self._check_rows()

    def _sigmas(self):
        return np.broadcast_to(self.sigma, (self.n_rows, self.dim))

    def delay_s(self, x):
        """Propagation delay (s) for states ``x`` (..., 6) at reception time."""
        return acoustic_delay_s(x, self.sensor_pos_m, self.speed_of_sound_mps)

    def emission_offset_m(self, x):
        """ENU offset (m) of the emission point from the sensor, ``d - v tau`` (..., 3)."""
        x = np.asarray(x, dtype=float)
        tau = self.delay_s(x)
        return x[..., 0:3] - self.sensor_pos_m - x[..., 3:6] * tau[..., None]

    def h(self, x):
        """DOA angles (rad) of the emission point (..., dim)."""
        return _spherical(self.emission_offset_m(x), self.COMPONENTS)[0]

    def jacobian(self, x):
        """Analytic dh/dx (..., dim, 6) including the delay's dependence on the state."""
        x = np.asarray(x, dtype=float)
        v = x[..., 3:6]
        tau = self.delay_s(x)
        q = x[..., 0:3] - self.sensor_pos_m - v * tau[..., None]
        c = self.speed_of_sound_mps
        den = np.sum(q * v, -1) + c * c * tau
        den = np.where(np.abs(den) > 1e-12, den, 1e-12)
        dtau_dd = q / den[..., None]  # (..., 3)
        dtau_dv = -tau[..., None] * q / den[..., None]
        eye = np.eye(3)
        dq_dp = eye - v[..., :, None] * dtau_dd[..., None, :]
        dq_dv = -tau[..., None, None] * eye - v[..., :, None] * dtau_dv[..., None, :]
        Jq = _spherical(q, self.COMPONENTS)[1]  # (..., dim, 3)
        return np.concatenate([Jq @ dq_dp, Jq @ dq_dv], -1)


class AcousticAzimuthModel(_AcousticModel):
    """Acoustic azimuth (rad) with propagation delay; ``speed_of_sound_mps`` per row."""

    COMPONENTS = ("az",)

    def __init__(self, sensor_pos_m, sigma_az_deg, speed_of_sound_mps=343.0):
        super().__init__(sensor_pos_m, sigma_az_deg, None, speed_of_sound_mps)


class AcousticAzElModel(_AcousticModel):
    """Acoustic azimuth and elevation (rad) with propagation delay."""

    COMPONENTS = ("az", "el")

    def __init__(self, sensor_pos_m, sigma_az_deg, sigma_el_deg, speed_of_sound_mps=343.0):
        super().__init__(sensor_pos_m, sigma_az_deg, sigma_el_deg, speed_of_sound_mps)


class PositionModel(_RowModel):
    """Direct ENU position (m), e.g. ADS-B: ``h(x) = p``; ``sigma_pos_m`` scalar, (n,) or (n, 3)."""

    def __init__(self, sigma_pos_m):
        s = np.asarray(sigma_pos_m, dtype=float)
        if s.ndim == 0:
            s = np.full((1, 3), float(s))
        elif s.ndim == 1 and s.shape[0] != 3:
            s = np.repeat(s[:, None], 3, axis=1)
        s = _positive(_rows(s, 3, "sigma_pos_m"), "sigma_pos_m")
        self.sigma = s
        self.dim = 3
        self.angle_mask = np.zeros(3, dtype=bool)
        self._row_arrays = ("sigma",)

    def _sigmas(self):
        return self.sigma

    def h(self, x):
        """Position (..., 3), ENU m."""
        return np.asarray(x, dtype=float)[..., 0:3].copy()

    def jacobian(self, x):
        """``[I 0]`` broadcast to (..., 3, 6)."""
        x = np.asarray(x, dtype=float)
        H = np.zeros(x.shape[:-1] + (3, 6))
        H[..., 0, 0] = H[..., 1, 1] = H[..., 2, 2] = 1.0
        return H


def _stack_cameras(cameras) -> dict:
    if isinstance(cameras, CameraModel):
        cameras = [cameras]
    cams = list(cameras)
    if not cams:
        raise ValueError("at least one CameraModel is needed")
    K = [c.intrinsics for c in cams]
    return dict(
        position=np.array([c.position for c in cams], dtype=float),
        R_cam_to_enu=np.stack([c.R_cam_to_enu for c in cams]),
        fx=np.array([k.fx for k in K], float),
        fy=np.array([k.fy for k in K], float),
        cx=np.array([k.cx for k in K], float),
        cy=np.array([k.cy for k in K], float),
        distortion=np.array([k.distortion for k in K], float),
        r_max=np.array(
            [
                CAMERA_FOV_MARGIN
                * max(np.hypot(u / k.fx, v / k.fy) for u in (-k.cx, k.width - k.cx) for v in (-k.cy, k.height - k.cy))
                for k in K
            ],
            float,
        ),
    )


class CameraPixelModel(_RowModel):
    r"""Bounding-box centre (px) through the posed pinhole camera with distortion.

    ``cameras``: one :class:`~droneshield.core.camera.CameraModel` or one per
    row; ``sigma_px`` scalar or (n,). With :math:`p_c = R^T (p - c)` the
    camera-frame point, :math:`x = X/Z`, :math:`y = Y/Z` and the OpenCV
    distortion :math:`(x_d, y_d) = D(x, y)` of :mod:`droneshield.core.camera`:

    .. math::

        u = f_x x_d + c_x,\quad v = f_y y_d + c_y,\qquad
        \frac{\partial (u, v)}{\partial p} =
        \begin{bmatrix} f_x & 0 \\ 0 & f_y \end{bmatrix}
        \frac{\partial D}{\partial (x, y)}
        \begin{bmatrix} 1/Z & 0 & -X/Z^2 \\ 0 & 1/Z & -Y/Z^2 \end{bmatrix} R^T
    """

    def __init__(self, cameras, sigma_px):
        cam = _stack_cameras(cameras)
        for k, v in cam.items():
            setattr(self, "cam_" + k, v)
        self.sigma = _positive(_rows(sigma_px, None, "sigma_px"), "sigma_px")
        self.dim = 2
        self.angle_mask = np.zeros(2, dtype=bool)
        self._row_arrays = tuple("cam_" + k for k in cam) + ("sigma",)
        self._check_rows()

    def _sigmas(self):
        s = np.broadcast_to(self.sigma, (self.n_rows,))
        return np.stack([s, s], -1)

    def _camera_point(self, x):
        d = np.asarray(x, dtype=float)[..., 0:3] - self.cam_position
        return (d[..., None, :] @ self.cam_R_cam_to_enu)[..., 0, :]  # row form of R^T d

    def in_front(self, x) -> np.ndarray:
        """Boolean (...,): the state's position is in front of its camera (depth > clamp)."""
        return self._camera_point(x)[..., 2] > MIN_CAMERA_DEPTH_M

    def valid(self, x) -> np.ndarray:
        """Boolean (...,): in front of the camera and inside the model's field of validity.

        The validity field is the cone of normalised radius
        ``CAMERA_FOV_MARGIN`` times the image corner's; outside it the
        distortion polynomial means nothing (and overflows far out).
        """
        pc = self._camera_point(x)
        Z = np.maximum(pc[..., 2], MIN_CAMERA_DEPTH_M)
        r = np.hypot(pc[..., 0], pc[..., 1]) / Z
        return (pc[..., 2] > MIN_CAMERA_DEPTH_M) & (r <= self.cam_r_max)

    def _k(self):
        return tuple(self.cam_distortion[:, i] for i in range(5))

    def _normalised(self, x):
        """Clamped normalised coordinates, camera-frame point, depth and the validity mask."""
        pc = self._camera_point(x)
        Z = np.maximum(pc[..., 2], MIN_CAMERA_DEPTH_M)
        xn, yn = pc[..., 0] / Z, pc[..., 1] / Z
        r = np.hypot(xn, yn)
        ok = (pc[..., 2] > MIN_CAMERA_DEPTH_M) & (r <= self.cam_r_max)
        # Radial clamp onto the validity cone: h stays finite and continuous there.
        scale = np.where(r > self.cam_r_max, self.cam_r_max / np.maximum(r, 1e-300), 1.0)
        return xn * scale, yn * scale, pc, Z, ok

    def h(self, x):
        """Pixel coordinates (..., 2) of the bbox centre predicted for ``x``."""
        xn, yn, _, _, _ = self._normalised(x)
        xd, yd = _distort(xn, yn, self._k())
        return np.stack([self.cam_fx * xd + self.cam_cx, self.cam_fy * yd + self.cam_cy], -1)

    def jacobian(self, x):
        """Analytic d(u, v)/dx (..., 2, 6), px per m; zero velocity columns.

        Zero for rows outside :meth:`valid` (behind the camera or far outside
        the image), so an update there cannot move the state.
        """
        xn, yn, pc, Z, ok = self._normalised(x)
        X, Y = pc[..., 0], pc[..., 1]
        a, b, c, d = _distort_jacobian(xn, yn, self._k())
        fx, fy = self.cam_fx, self.cam_fy
        duv_dxy = np.stack([np.stack([fx * a, fx * b], -1), np.stack([fy * c, fy * d], -1)], -2)
        zero = np.zeros_like(Z)
        dxy_dpc = np.stack(
            [np.stack([1.0 / Z, zero, -X / (Z * Z)], -1), np.stack([zero, 1.0 / Z, -Y / (Z * Z)], -1)], -2
        )
        J3 = duv_dxy @ dxy_dpc @ np.swapaxes(self.cam_R_cam_to_enu, -1, -2)
        J3 = np.where(ok[..., None, None], J3, 0.0)
        return np.concatenate([J3, np.zeros(J3.shape[:-1] + (3,))], -1)


class BBoxSizeModel(_RowModel):
    r"""Weak range evidence from the bbox width (px) of a drone of known span.

    A fronto-parallel object of span :math:`L` at depth :math:`Z` along the
    optical axis :math:`a` (the pinhole model) spans

    .. math::

        w_{px} = \frac{f_x L}{Z},\quad Z = a^T (p - c),\qquad
        \frac{\partial w}{\partial p} = -\frac{f_x L}{Z^2} a^T,\qquad
        \sigma_w^2 = 2\sigma_{px}^2 + (\kappa\, w_{meas})^2

    ``size_m`` (n,) is the class span :math:`L` (m, :data:`DRONE_SIZE_M`);
    ``measured_px`` (n,) the measured bbox width, used only to set the noise;
    ``relative_sigma`` :math:`\kappa` (default 0.3) covers the unknown aspect
    and the spread of real spans within a class (weak evidence). Depth is
    clamped to :data:`MIN_CAMERA_DEPTH_M` (zero Jacobian behind the camera).
    """

    def __init__(self, cameras, size_m, measured_px, sigma_px, relative_sigma: float = 0.3):
        cam = _stack_cameras(cameras)
        self.cam_position = cam["position"]
        self.cam_axis = cam["R_cam_to_enu"][:, :, 2]  # optical axis in ENU (n, 3)
        self.fx_px = cam["fx"]
        self.size_m = _positive(_rows(size_m, None, "size_m"), "size_m")
        meas = _rows(measured_px, None, "measured_px")
        sig_px = _positive(_rows(sigma_px, None, "sigma_px"), "sigma_px")
        self.sigma = np.sqrt(2.0 * sig_px**2 + (float(relative_sigma) * meas) ** 2)
        self.dim = 1
        self.angle_mask = np.zeros(1, dtype=bool)
        self._row_arrays = ("cam_position", "cam_axis", "fx_px", "size_m", "sigma")
        self._check_rows()

    def _sigmas(self):
        return np.broadcast_to(self.sigma, (self.n_rows,))[:, None]

    def _depth(self, x):
        d = np.asarray(x, dtype=float)[..., 0:3] - self.cam_position
        return np.sum(d * self.cam_axis, axis=-1)

    def h(self, x):
        """Predicted bbox width (..., 1) in px."""
        Z = np.maximum(self._depth(x), MIN_CAMERA_DEPTH_M)
        return (self.fx_px * self.size_m / Z)[..., None]

    def jacobian(self, x):
        """d w_px / dx (..., 1, 6), px per m; zero where the depth is clamped."""
        Zraw = self._depth(x)
        Z = np.maximum(Zraw, MIN_CAMERA_DEPTH_M)
        k = np.where(Zraw > MIN_CAMERA_DEPTH_M, -self.fx_px * self.size_m / (Z * Z), 0.0)
        g = k[..., None] * self.cam_axis
        return np.concatenate([g, np.zeros_like(g)], -1)[..., None, :]


# -- factory ---------------------------------------------------------------


def _sigma_column(sensor: Sensor, detections: Sequence[Detection], field: str) -> np.ndarray:
    """Per-detection sigma (the detection's override, else the sensor's), validated in one pass."""
    default = getattr(sensor, field)
    raw = [getattr(det, field) for det in detections]
    if default is not None and all(v is None for v in raw):
        if not (math.isfinite(float(default)) and float(default) > 0):
            raise ValueError(f"sensor {sensor.id!r}: {field} must be finite and > 0, got {default!r}")
        return np.full(len(raw), float(default))
    out = np.array([np.nan if v is None and default is None else float(default if v is None else v) for v in raw])
    bad = ~(out > 0) | ~np.isfinite(out)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        det = detections[i]
        if raw[i] is None and default is None:
            raise ValueError(f"sensor {sensor.id!r}: {field} is set neither on the sensor nor on detection {det.id!r}")
        got = float(out[i])
        raise ValueError(f"sensor {sensor.id!r}, detection {det.id!r}: {field} must be finite and > 0, got {got!r}")
    return out


def _value_column(sensor: Sensor, detections: Sequence[Detection], field: str) -> np.ndarray:
    """Per-detection measured value, validated (present and finite) in one pass."""
    raw = [getattr(det, field) for det in detections]
    out = np.array([np.nan if v is None else float(v) for v in raw])
    bad = ~np.isfinite(out)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        det = detections[i]
        if raw[i] is None:
            raise ValueError(f"detection {det.id!r} from sensor {sensor.id!r} ({sensor.type}) lacks {field}")
        got = float(out[i])
        raise ValueError(f"detection {det.id!r} from sensor {sensor.id!r}: {field} must be finite, got {got!r}")
    return out


def _uses_elevation(sensor: Sensor, detections: Sequence[Detection]) -> bool:
    if not sensor.measures_elevation:
        return False
    have = [d.el_deg is not None for d in detections]
    if all(have):
        return True
    if not any(have):
        return False
    missing = [d.id for d, h in zip(detections, have) if not h]
    raise ValueError(f"sensor {sensor.id!r}: detections {missing!r} lack el_deg while others in the batch have it")


def measurement_for(sensor: Sensor, detections: Sequence[Detection]) -> Tuple[Any, np.ndarray]:
    """Measurement model and measurement array for detections of one sensor.

    Returns ``(model, z)`` with ``z`` (n, dim): angles in radians (azimuth in
    [0, 2 pi)), ranges m, pixels px, positions ENU m. Per-detection ``sigma_*``
    override the sensor's. Sensor types: ``rf`` -> azimuth (+ elevation when the
    sensor measures it); ``acoustic`` -> the delay model; ``radar`` -> az/el/range
    (az/range without elevation); ``camera`` -> bbox centre pixels; ``adsb`` ->
    ENU position (the formats reader fills ``position`` from lat/lon).
    Raises ValueError naming the sensor, detection and missing field.
    """
    dets = list(detections)
    if not dets:
        raise ValueError(f"sensor {sensor.id!r}: no detections given")
    pos = sensor.position_array
    kind = sensor.type
    if kind in ("rf", "acoustic", "radar"):
        az = np.mod(np.radians(_value_column(sensor, dets, "az_deg")), 2.0 * np.pi)
        s_az = _sigma_column(sensor, dets, "sigma_az_deg")
        use_el = _uses_elevation(sensor, dets)
        cols = [az]
        if use_el:
            cols.append(np.radians(_value_column(sensor, dets, "el_deg")))
            s_el = _sigma_column(sensor, dets, "sigma_el_deg")
        if kind == "rf":
            model = AzElModel(pos, s_az, s_el) if use_el else AzimuthModel(pos, s_az)
        elif kind == "acoustic":
            c = sensor.speed_of_sound_mps
            model = AcousticAzElModel(pos, s_az, s_el, c) if use_el else AcousticAzimuthModel(pos, s_az, c)
        else:
            cols.append(_value_column(sensor, dets, "range_m"))
            s_r = _sigma_column(sensor, dets, "sigma_range_m")
            model = AzElRangeModel(pos, s_az, s_el, s_r) if use_el else AzRangeModel(pos, s_az, s_r)
        return model, np.stack(cols, -1)
    if kind == "camera":
        cam = sensor.camera_model()
        z = []
        for det in dets:
            if det.bbox is None:
                raise ValueError(f"detection {det.id!r} from camera {sensor.id!r} lacks bbox")
            z.append(det.bbox_centre)
        return CameraPixelModel(cam, _sigma_column(sensor, dets, "sigma_px")), np.array(z, dtype=float)
    if kind == "adsb":
        z = []
        for det in dets:
            if det.position is None:
                raise ValueError(f"detection {det.id!r} from ADS-B sensor {sensor.id!r} lacks an ENU position")
            z.append(det.position)
        return PositionModel(_sigma_column(sensor, dets, "sigma_pos_m")), np.array(z, dtype=float)
    raise ValueError(f"sensor {sensor.id!r} has unknown type {kind!r}")


def bbox_size_for(
    sensor: Sensor, detections: Sequence[Detection], relative_sigma: float = 0.3
) -> Tuple[Optional[BBoxSizeModel], np.ndarray, np.ndarray]:
    """Bbox-size range evidence for camera detections whose class size is known.

    Returns ``(model, z, mask)``: ``mask`` (n,) marks detections with a bbox
    and a class in :data:`DRONE_SIZE_M`; ``model`` and ``z`` (k, 1), the bbox
    widths in px, cover those rows only (``model`` is None when there are none).
    """
    dets = list(detections)
    mask = np.array([d.bbox is not None and drone_size_m(d.cls) is not None for d in dets], dtype=bool)
    if not mask.any():
        return None, np.zeros((0, 1)), mask
    sel = [d for d, m in zip(dets, mask) if m]
    meas = np.array([d.bbox[2] - d.bbox[0] for d in sel], dtype=float)
    sizes = np.array([drone_size_m(d.cls) for d in sel])
    model = BBoxSizeModel(
        sensor.camera_model(), sizes, meas, _sigma_column(sensor, sel, "sigma_px"), relative_sigma=relative_sigma
    )
    return model, meas[:, None], mask


def range_beyond_sensor(pos_m, P_pos_m2, sensor_pos_m, max_range_m: float):
    """How far points lie beyond a sensor's range, and their range uncertainty.

    ``pos_m`` (n, 3) ENU m, ``P_pos_m2`` (n, 3, 3) m^2, ``sensor_pos_m`` (3,) ENU m.
    Returns ``(excess_m, sigma_r_m)``, each (n,): range minus ``max_range_m`` (negative
    inside) and the 1-sigma of the range along the line of sight u, sqrt(u^T P u).
    Used to decide whether a track can be the source of a sensor's report.
    """
    rel = np.asarray(pos_m, float) - np.asarray(sensor_pos_m, float)
    rng = np.linalg.norm(rel, axis=1)
    u = rel / np.maximum(rng, 1e-9)[:, None]
    sig = np.sqrt(np.maximum(np.einsum("ni,nij,nj->n", u, np.asarray(P_pos_m2, float), u), 0.0))
    return rng - float(max_range_m), sig
