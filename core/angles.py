"""Angles and line-of-sight geometry in the local ENU frame.

Frame: ENU metres (x east, y north, z up). Azimuth is a compass bearing in
degrees clockwise from north, [0, 360); elevation is degrees above the
horizontal plane. Radians are used only inside the ``*_rad`` kernels.
All functions accept scalars or NumPy arrays and broadcast.
"""
from __future__ import annotations

import numpy as np

__all__ = [
    "wrap_deg_360",
    "wrap_deg_180",
    "wrap_rad_pi",
    "angle_diff_deg",
    "az_el_from_enu",
    "az_el_range_from_enu",
    "unit_vector_from_az_el",
    "circular_mean_deg",
]


def _like(result, *inputs):
    """Return a Python float when every input was a scalar, else the array."""
    if all(np.ndim(x) == 0 and not isinstance(x, np.ndarray) for x in inputs):
        return float(result)
    return result


def wrap_deg_360(angle_deg):
    """Wrap degrees into [0, 360)."""
    a = np.mod(np.asarray(angle_deg, dtype=float), 360.0)
    # np.mod(-1e-17, 360) rounds to 360.0; fold it back to 0.
    a = np.where(a >= 360.0, 0.0, a)
    return _like(a, angle_deg)


def wrap_deg_180(angle_deg):
    """Wrap degrees into [-180, 180)."""
    a = np.mod(np.asarray(angle_deg, dtype=float) + 180.0, 360.0)
    a = np.where(a >= 360.0, 0.0, a) - 180.0
    return _like(a, angle_deg)


def wrap_rad_pi(angle_rad):
    """Wrap radians into [-pi, pi). Used for angle residuals inside filters."""
    return np.mod(np.asarray(angle_rad) + np.pi, 2.0 * np.pi) - np.pi


def angle_diff_deg(a_deg, b_deg):
    """Signed smallest difference ``a - b`` in degrees, in [-180, 180).

    ``angle_diff_deg(1, 359) == 2``: wrap-around is handled.
    """
    d = wrap_deg_180(np.asarray(a_deg, dtype=float) - np.asarray(b_deg, dtype=float))
    return _like(d, a_deg, b_deg)


def az_el_range_from_enu(delta_enu):
    """Azimuth (deg, compass), elevation (deg) and range (m) of ENU offsets.

    ``delta_enu``: (..., 3) target minus observer, ENU metres.
    Returns three arrays of shape (...). At zero horizontal range the azimuth
    is 0 by convention.
    """
    d = np.asarray(delta_enu, dtype=float)
    e, n, u = d[..., 0], d[..., 1], d[..., 2]
    horiz = np.hypot(e, n)
    az = np.mod(np.degrees(np.arctan2(e, n)), 360.0)
    az = np.where(az >= 360.0, 0.0, az)
    el = np.degrees(np.arctan2(u, horiz))
    rng = np.sqrt(horiz * horiz + u * u)
    return az, el, rng


def az_el_from_enu(delta_enu):
    """Azimuth and elevation (deg) of ENU offsets; see :func:`az_el_range_from_enu`."""
    az, el, _ = az_el_range_from_enu(delta_enu)
    return az, el


def unit_vector_from_az_el(az_deg, el_deg):
    """Unit line-of-sight vector(s) in ENU for compass azimuth and elevation (deg).

    Returns shape (..., 3): ``[sin(az)cos(el), cos(az)cos(el), sin(el)]``.
    """
    az = np.radians(np.asarray(az_deg, dtype=float))
    el = np.radians(np.asarray(el_deg, dtype=float))
    ce = np.cos(el)
    return np.stack([np.sin(az) * ce, np.cos(az) * ce, np.sin(el)], axis=-1)


def circular_mean_deg(angles_deg, weights=None):
    """Circular mean of compass angles in degrees, [0, 360)."""
    a = np.radians(np.asarray(angles_deg, dtype=float))
    w = np.ones_like(a) if weights is None else np.asarray(weights, dtype=float)
    s, c = np.sum(w * np.sin(a)), np.sum(w * np.cos(a))
    return wrap_deg_360(float(np.degrees(np.arctan2(s, c))))
