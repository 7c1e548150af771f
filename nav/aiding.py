"""Measurement models of the error-state filter: ZUPT, LDV velocity, LDV displacement, GNSS.

All models are in the error convention of :mod:`nav.error_model` (computed minus true)
and return a residual ``z`` (computed quantity minus measured one), its matrix ``H``
(``z = H x + v``) and the noise covariance ``R``.  In the 14-state layout (no vertical
channel) only the East and North rows are used.

LDV velocity model
------------------
The LDV reads ``s_m = (1 + K) s`` along its forward axis
``u(yaw, pitch) = [sin y cos p, cos y cos p, sin p]`` in b (``shared/spec/formats.md``).
With the filter's current LDV parameters ``K~``, ``y~``, ``p~`` the LDV velocity in n is
``w = C~_b^n u(y~, p~) s_m / (1 + K~)``.  The residual ``z = v~^n - w`` linearises
(with ``C~ = (I - [phi x]) C``, ``dK = K~ - K``, ``dy = y~ - y``, ``dp = p~ - p``) to::

    z = dv - [w x] phi + w / (1 + K~) dK - C~ (du/dy) s dy - C~ (du/dp) s dp + noise

(the paper's observation ``Z = v_INS - C_b^n v_LDV``, Ying et al. 2017, eq. 4, with its
H_v written out; cf. the odometer model of Groves 2013, eq. 16.54).  The noise is the
speed noise along ``C~ u`` plus an isotropic cross-track term for the vehicle's motion
off the LDV axis (side slip, bounce; zero-mean by assumption).

Displacement increment
----------------------
Over an interval the residual is the integral of the velocity residual,
``z = int (v~ - w) dt = int H_v(t) x(t) dt``.  The filter augments its state with the
accumulator ``y = int H_v x dt`` (``y' = H_v x``) and measures ``y`` directly (``H =
[0 I]``), which carries the correlation of the integrated error with the velocity,
attitude and LDV states exactly (the "delayed-state"/integrated-measurement form of
Maybeck, "Stochastic Models, Estimation and Control", vol. 2, 1982, sec. 8.7; used for
odometer increments by e.g. Wu et al., "Self-calibration for land navigation using
inertial sensors and odometer", IEEE TAES 2012).
"""

from __future__ import annotations

import numpy as np

from .earth import radii

__all__ = ["mount_axis", "ldv_velocity_frames", "ldv_velocity_update", "ldv_jacobian",
           "zupt_update", "gnss_position_update", "horizontal_rows"]


def horizontal_rows(layout):
    """Rows of a 3-vector n-frame measurement that ``layout`` uses ([0, 1] or [0, 1, 2])."""
    return [0, 1, 2] if layout.vertical else [0, 1]


def mount_axis(yaw, pitch):
    """LDV forward axis in b and its derivatives w.r.t. yaw and pitch (rad).

    Returns
    -------
    u, du_dyaw, du_dpitch : ndarray, shape (3,)
    """
    sy, cy, sp, cp = np.sin(yaw), np.cos(yaw), np.sin(pitch), np.cos(pitch)
    u = np.array([sy * cp, cy * cp, sp])
    du_y = np.array([cy * cp, -sy * cp, 0.0])
    du_p = np.array([-sy * sp, -cy * sp, cp])
    return u, du_y, du_p


def ldv_velocity_frames(mat_nb, speed_mps, *, scale_error, mount_yaw, mount_pitch):
    """Per-frame LDV velocity in n and the sensitivities to the mount angles.

    Parameters
    ----------
    mat_nb : ndarray, shape (m, 3, 3)
        INS attitude C~_b^n at the LDV frame times.
    speed_mps : ndarray, shape (m,)
        LDV speed readings s_m (m/s) with the nominal scale.
    scale_error, mount_yaw, mount_pitch : float
        Current LDV parameters K~ (dimensionless) and mount angles (rad).

    Returns
    -------
    w : ndarray, shape (m, 3)
        LDV velocity in n, m/s.
    w_yaw, w_pitch : ndarray, shape (m, 3)
        ``dw/dyaw`` and ``dw/dpitch`` (m/s per rad).
    axis_n : ndarray, shape (m, 3)
        LDV axis in n, ``C~ u`` (unit vectors).
    """
    u, du_y, du_p = mount_axis(mount_yaw, mount_pitch)
    s = np.asarray(speed_mps, dtype=float) / (1.0 + scale_error)
    axis_n = mat_nb @ u
    w = axis_n * s[:, None]
    w_yaw = (mat_nb @ du_y) * s[:, None]
    w_pitch = (mat_nb @ du_p) * s[:, None]
    return w, w_yaw, w_pitch, axis_n


def ldv_jacobian(layout, w, w_yaw, w_pitch, *, scale_error):
    """H of the LDV velocity residual (3, n) for LDV velocity ``w`` (3,) in n.

    See the module docstring; rows are E, N, U (select with :func:`horizontal_rows`).
    """
    h = np.zeros((3, layout.n))
    w = np.asarray(w, dtype=float)
    ia = layout.indices("phi_E", "phi_N", "phi_U")
    h[:, ia] = -np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    iv = layout.indices("dv_E", "dv_N", "dv_U")
    for r, i in enumerate(iv):
        h[r, i] = 1.0
    i = layout.index("ldv_dK")
    if i is not None:
        h[:, i] = w / (1.0 + scale_error)
    i = layout.index("ldv_dyaw")
    if i is not None:
        h[:, i] = -np.asarray(w_yaw)
    i = layout.index("ldv_dpitch")
    if i is not None:
        h[:, i] = -np.asarray(w_pitch)
    return h


def ldv_velocity_update(layout, vel_ins_n, w, w_yaw, w_pitch, axis_n, speed_sigma_mps, *,
                        scale_error, cross_sigma_mps):
    """Window-averaged LDV velocity residual, H and R.

    Parameters
    ----------
    layout : StateLayout
    vel_ins_n : ndarray, shape (m, 3)
        INS velocity at the m LDV frame times of the window (m/s).
    w, w_yaw, w_pitch, axis_n : ndarray, shape (m, 3)
        From :func:`ldv_velocity_frames`.
    speed_sigma_mps : ndarray, shape (m,)
        1-sigma speed noise of each frame (m/s), taken as independent.
    scale_error : float
        Current LDV scale error K~.
    cross_sigma_mps : float
        1-sigma of the window-mean velocity across the LDV axis (m/s).

    Returns
    -------
    z : ndarray, shape (k,)
        Mean residual ``mean(v~ - w)`` (k = 2 or 3 rows, see :func:`horizontal_rows`).
    h : ndarray, shape (k, n)
    r : ndarray, shape (k, k)
    """
    m = len(w)
    rows = horizontal_rows(layout)
    z = np.mean(vel_ins_n - w, axis=0)
    h = ldv_jacobian(layout, w.mean(0), w_yaw.mean(0), w_pitch.mean(0), scale_error=scale_error)
    sig2 = np.asarray(speed_sigma_mps, dtype=float) ** 2
    r_along = (axis_n * sig2[:, None]).T @ axis_n / m**2
    a = axis_n.mean(0)
    r = r_along + cross_sigma_mps**2 * (np.eye(3) - np.outer(a, a) / max(a @ a, 1e-12))
    r[np.diag_indices(3)] += 1e-12
    return z[rows], h[rows], r[np.ix_(rows, rows)]


def zupt_update(layout, vel_ins_n, *, sigma_mps):
    """Zero-velocity update: ``z = v~`` (true velocity zero), H selects dv, R = sigma^2 I."""
    rows = horizontal_rows(layout)
    iv = layout.indices("dv_E", "dv_N", "dv_U")
    h = np.zeros((len(rows), layout.n))
    for r, i in enumerate(iv):
        h[r, i] = 1.0
    return (np.asarray(vel_ins_n, dtype=float)[rows], h,
            np.eye(len(rows)) * sigma_mps**2)


def gnss_position_update(layout, lat, lon, h, gnss_lat, gnss_lon, gnss_h, *, sigma_m):
    """GNSS position residual in metres (E, N[, U]), for calibration only (never navigate).

    ``z = [(lon~ - lon_g) (R_N + h) cos L, (lat~ - lat_g) (R_M + h), h~ - h_g]``; H maps
    dlambda, dL (rad) and dh (m) to metres.
    """
    r_m, r_n = radii(lat)
    rows = horizontal_rows(layout)
    z = np.array([(lon - gnss_lon) * (r_n + h) * np.cos(lat), (lat - gnss_lat) * (r_m + h),
                  h - gnss_h])
    hm = np.zeros((3, layout.n))
    i = layout.index("dlambda")
    hm[0, i] = (r_n + h) * np.cos(lat)
    i = layout.index("dL")
    hm[1, i] = r_m + h
    i = layout.index("dh")
    if i is not None:
        hm[2, i] = 1.0
    return z[rows], hm[rows], np.eye(len(rows)) * sigma_m**2
