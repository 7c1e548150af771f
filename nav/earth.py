"""WGS-84 earth model in the ENU navigation frame.

Constants and formulas
----------------------
- WGS-84 defining constants: NIMA TR8350.2, "Department of Defense World Geodetic
  System 1984", 3rd ed., 2000, Tables 3.1-3.4 (a, 1/f, GM, omega).
- Radii of curvature: meridian ``R_M = a (1 - e^2) / (1 - e^2 sin^2 L)^(3/2)`` and
  prime vertical ``R_N = a / sqrt(1 - e^2 sin^2 L)`` (Titterton & Weston, "Strapdown
  Inertial Navigation Technology", 2nd ed., IEE 2004, eqs. 3.83-3.84).
- Normal gravity on the ellipsoid: Somigliana's closed formula, NIMA TR8350.2 eq. 4-1,
  ``g0 = g_e (1 + k sin^2 L) / sqrt(1 - e^2 sin^2 L)``, and its height term,
  eq. 4-3: ``g(h) = g0 [1 - 2/a (1 + f + m - 2 f sin^2 L) h + 3 h^2 / a^2]``.
- Earth rate in n: ``omega_ie_n = [0, Omega cos L, Omega sin L]``; transport rate
  ``omega_en_n = [-v_N/(R_M + h), v_E/(R_N + h), v_E tan L/(R_N + h)]``
  (Titterton & Weston 2004, eq. 3.72 in ENU order).

All functions are vectorised: ``lat`` and ``h`` broadcast, vector outputs have a
trailing axis of 3 in ENU order.  Latitude and longitude are in rad, height in m
above the ellipsoid, unless a name says ``_deg``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "A", "F", "B", "E2", "GM", "OMEGA_IE", "G_EQUATOR", "G_POLE", "K_SOMIGLIANA", "M_RATIO",
    "radii", "gravity", "gravity_n", "omega_ie_n", "omega_en_n",
    "lla_to_ecef", "ecef_to_lla", "mat_en", "enu_offset_m",
]

#: semi-major axis (m)
A = 6378137.0
#: flattening
F = 1.0 / 298.257223563
#: semi-minor axis (m)
B = A * (1.0 - F)
#: first eccentricity squared
E2 = F * (2.0 - F)
#: earth's gravitational constant incl. atmosphere (m^3/s^2)
GM = 3.986004418e14
#: earth rotation rate (rad/s)
OMEGA_IE = 7.292115e-5
#: normal gravity at the equator (m/s^2), NIMA TR8350.2 Table 3.4
G_EQUATOR = 9.7803253359
#: normal gravity at the poles (m/s^2)
G_POLE = 9.8321849378
#: Somigliana's constant k = (b g_p) / (a g_e) - 1, as published (TR8350.2 Table 3.4)
K_SOMIGLIANA = 0.00193185265241
#: m = omega^2 a^2 b / GM
M_RATIO = OMEGA_IE**2 * A**2 * B / GM


def radii(lat):
    """Meridian and prime-vertical radii of curvature.

    Parameters
    ----------
    lat : float or array_like
        Geodetic latitude (rad).

    Returns
    -------
    r_m, r_n : ndarray
        Meridian radius R_M and prime-vertical radius R_N (m), shape of ``lat``.
    """
    s2 = np.sin(np.asarray(lat, dtype=float)) ** 2
    w = 1.0 - E2 * s2
    r_n = A / np.sqrt(w)
    r_m = A * (1.0 - E2) / (w * np.sqrt(w))
    return r_m, r_n


def gravity(lat, h=0.0):
    """Magnitude of WGS-84 normal gravity (Somigliana with the height term).

    Parameters
    ----------
    lat : float or array_like
        Geodetic latitude (rad).
    h : float or array_like
        Height above the ellipsoid (m).

    Returns
    -------
    ndarray
        Normal gravity (m/s^2), broadcast shape of ``lat`` and ``h``.
    """
    lat = np.asarray(lat, dtype=float)
    h = np.asarray(h, dtype=float)
    s2 = np.sin(lat) ** 2
    g0 = G_EQUATOR * (1.0 + K_SOMIGLIANA * s2) / np.sqrt(1.0 - E2 * s2)
    return g0 * (1.0 - 2.0 / A * (1.0 + F + M_RATIO - 2.0 * F * s2) * h + 3.0 * h * h / A**2)


def gravity_n(lat, h=0.0):
    """Normal gravity vector in ENU, ``[0, 0, -g(lat, h)]`` (m/s^2), shape (..., 3).

    Normal gravity (gravitation plus centrifugal) is along the ellipsoid normal, so
    it has no horizontal components in n.
    """
    g = gravity(lat, h)
    out = np.zeros(g.shape + (3,))
    out[..., 2] = -g
    return out


def omega_ie_n(lat):
    """Earth rate in ENU ``[0, Omega cos L, Omega sin L]`` (rad/s), shape (..., 3)."""
    lat = np.asarray(lat, dtype=float)
    out = np.zeros(lat.shape + (3,))
    out[..., 1] = OMEGA_IE * np.cos(lat)
    out[..., 2] = OMEGA_IE * np.sin(lat)
    return out


def omega_en_n(lat, h, vel_n):
    """Transport rate of the ENU frame over the earth (rad/s), shape (..., 3).

    Parameters
    ----------
    lat : float or array_like
        Latitude (rad).
    h : float or array_like
        Height (m).
    vel_n : array_like, shape (..., 3)
        Velocity over the earth in ENU (m/s).

    Returns
    -------
    ndarray, shape (..., 3)
        ``[-v_N/(R_M + h), v_E/(R_N + h), v_E tan L/(R_N + h)]``.
    """
    lat = np.asarray(lat, dtype=float)
    h = np.asarray(h, dtype=float)
    vel_n = np.asarray(vel_n, dtype=float)
    r_m, r_n = radii(lat)
    ve = vel_n[..., 0]
    vn = vel_n[..., 1]
    shape = np.broadcast_shapes(lat.shape, h.shape, ve.shape)
    out = np.zeros(shape + (3,))
    out[..., 0] = -vn / (r_m + h)
    out[..., 1] = ve / (r_n + h)
    out[..., 2] = ve * np.tan(lat) / (r_n + h)
    return out


def lla_to_ecef(lat, lon, h):
    """Geodetic latitude, longitude (rad), height (m) to ECEF x, y, z (m), shape (..., 3)."""
    lat = np.asarray(lat, dtype=float)
    lon = np.asarray(lon, dtype=float)
    h = np.asarray(h, dtype=float)
    _, r_n = radii(lat)
    cl = np.cos(lat)
    x = (r_n + h) * cl * np.cos(lon)
    y = (r_n + h) * cl * np.sin(lon)
    z = (r_n * (1.0 - E2) + h) * np.sin(lat)
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_lla(xyz):
    """ECEF (m), shape (..., 3), to geodetic ``(lat, lon, h)`` (rad, rad, m).

    Bowring's initial value followed by Newton-like fixed-point iterations on the
    latitude (converges to < 1e-12 rad in 4 steps for terrestrial points).

    Returns
    -------
    lat, lon, h : ndarray
        Each of shape ``xyz.shape[:-1]``.
    """
    xyz = np.asarray(xyz, dtype=float)
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    # Bowring (1976) starting value via the parametric latitude
    ep2 = E2 / (1.0 - E2)
    beta = np.arctan2(z * A, p * B)
    lat = np.arctan2(z + ep2 * B * np.sin(beta) ** 3, p - E2 * A * np.cos(beta) ** 3)
    for _ in range(4):
        _, r_n = radii(lat)
        s = np.sin(lat)
        c = np.cos(lat)
        # height from the larger of the two well-conditioned forms
        h = np.where(np.abs(c) > 1e-3, p / np.where(c == 0, 1.0, c) - r_n,
                     z / np.where(s == 0, 1.0, s) - r_n * (1.0 - E2))
        lat = np.arctan2(z, p * (1.0 - E2 * r_n / (r_n + h)))
    _, r_n = radii(lat)
    s = np.sin(lat)
    c = np.cos(lat)
    h = p * c + z * s - A * A / r_n  # exact for the final latitude
    return lat, lon, h


def mat_en(lat, lon):
    """DCM C_e^n taking ECEF vectors to local ENU, shape (..., 3, 3)."""
    lat = np.asarray(lat, dtype=float)
    lon = np.asarray(lon, dtype=float)
    sl, cl = np.sin(lat), np.cos(lat)
    so, co = np.sin(lon), np.cos(lon)
    sl, cl, so, co = np.broadcast_arrays(sl, cl, so, co)
    z = np.zeros_like(sl)
    rows = [
        np.stack([-so, co, z], axis=-1),
        np.stack([-sl * co, -sl * so, cl], axis=-1),
        np.stack([cl * co, cl * so, sl], axis=-1),
    ]
    return np.stack(rows, axis=-2)


def enu_offset_m(lla_deg_ref, lla_deg):
    """Local ENU offset (m) of positions from reference positions.

    Parameters
    ----------
    lla_deg_ref : array_like, shape (..., 3)
        Reference latitude (deg), longitude (deg), height (m); broadcasts against
        ``lla_deg`` (one reference point or one per row).
    lla_deg : array_like, shape (..., 3)
        Positions (deg, deg, m).

    Returns
    -------
    ndarray, shape (..., 3)
        East, north, up of ``lla_deg`` relative to ``lla_deg_ref``, in the ENU frame
        of the reference (m); exact (via ECEF), so also valid for long baselines.
    """
    ref = np.asarray(lla_deg_ref, dtype=float)
    pos = np.asarray(lla_deg, dtype=float)
    lat0, lon0 = np.radians(ref[..., 0]), np.radians(ref[..., 1])
    e0 = lla_to_ecef(lat0, lon0, ref[..., 2])
    e1 = lla_to_ecef(np.radians(pos[..., 0]), np.radians(pos[..., 1]), pos[..., 2])
    d = e1 - e0
    return np.einsum("...ij,...j->...i", mat_en(lat0, lon0), d)
