"""Analytic coarse alignment on a stand-still, and the alignment-error theory.

Coarse alignment (double vector / TRIAD)
----------------------------------------
At rest the accelerometers measure the specific force ``f^b = C_n^b [0, 0, g]`` (f = -g^n,
ENU) and the gyros the earth rate ``omega^b = C_n^b [0, Omega cos L, Omega sin L]``.  With
the two non-parallel vectors known in both frames, C_b^n follows from the orthonormal
triads built on them, gravity first (the better-known vector):

    v1 = f / |f|,   v2 = (f x omega) / |f x omega|,   v3 = v1 x v2     (in n and in b)
    C_b^n = [v1^n v2^n v3^n] [v1^b v2^b v3^b]^T

K. R. Britting, "Inertial Navigation Systems Analysis", Wiley 1971, ch. 10; M. D. Shuster
and S. D. Oh, "Three-axis attitude determination from vector observations", JGCD 4(1),
1981 (TRIAD); D. H. Titterton and J. L. Weston, "Strapdown Inertial Navigation
Technology", 2nd ed., IEE 2004, sec. 10.3.1, eqs. 10.4-10.9.  Mean increments over the
stand-still are used (sum of dvel / T, sum of dtheta / T), which averages white noise
and vehicle sway.

Misalignment convention (shared with the filter)
------------------------------------------------
The computed attitude is ``C_b^n' = (I - [phi x]) C_b^n`` with the small misalignment
vector ``phi = [phi_E, phi_N, phi_U]`` (rad) of the computed frame n' relative to n
(the "phi-angle" convention of Titterton & Weston 2004 sec. 12.2 and of the seed paper).
A positive phi_U is a heading error of +phi_U (computed heading too far clockwise).

Steady-state errors of the double-vector alignment (first order in the sensor errors;
Britting 1971 sec. 10.3, Titterton & Weston 2004 eqs. 10.10-10.12), with the sensor
errors resolved in n (eps: gyro bias, nabla: accelerometer bias):

    phi_E = -nabla_N / g
    phi_N =  nabla_E / g
    phi_U =  nabla_E tan(L) / g - eps_E / (Omega cos L)

The heading error is dominated by the east gyro bias: 0.01 deg/h at 34 deg latitude
gives 0.01 / (15.041 cos 34 deg) rad = 8.0e-4 rad = 2.76 arcmin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ldvsig.errors import InputError
from nav import earth
from nav import rotations as rot

__all__ = ["CoarseAlignment", "AlignmentErrors", "coarse_align", "predicted_alignment_errors",
           "misalignment", "misalignment_to_euler_error", "stationary_error_model",
           "stationary_error_response"]


@dataclass(frozen=True, eq=False)
class CoarseAlignment:
    """Result of :func:`coarse_align`.

    Attributes
    ----------
    mat_nb : ndarray (3, 3)
        C_b^n.
    euler : ndarray (3,)
        ``[pitch, roll, heading]`` (rad).
    euler_sigma : ndarray (3,)
        1-sigma of pitch, roll, heading (rad): sensor noise over the stand-still
        (from the scatter of the increments) combined with the given bias sigmas.
    phi_sigma : ndarray (3,)
        1-sigma of the misalignment ``[phi_E, phi_N, phi_U]`` (rad).
    f_b_mean, omega_b_mean : ndarray (3,)
        Mean specific force (m/s^2) and angular rate (rad/s) in b over the stand-still.
    duration_s : float
        Length of the averaging window (s).
    n_samples : int
    gravity_residual_mps2 : float
        ``|f| - g(L, h)``: a quality figure (vehicle moving, scale errors).
    earth_rate_residual_radps : float
        ``|omega| - Omega``: a quality figure (gyro bias, vehicle turning).
    """

    mat_nb: np.ndarray
    euler: np.ndarray
    euler_sigma: np.ndarray
    phi_sigma: np.ndarray
    f_b_mean: np.ndarray
    omega_b_mean: np.ndarray
    duration_s: float
    n_samples: int
    gravity_residual_mps2: float
    earth_rate_residual_radps: float

    @property
    def quat_nb(self):
        """Attitude quaternion (scalar first)."""
        return rot.mat_to_quat(self.mat_nb)

    @property
    def euler_deg(self):
        """``[pitch, roll, heading]`` (deg)."""
        return np.degrees(self.euler)

    @property
    def euler_sigma_deg(self):
        """1-sigma of pitch, roll, heading (deg)."""
        return np.degrees(self.euler_sigma)


@dataclass(frozen=True, eq=False)
class AlignmentErrors:
    """Result of :func:`predicted_alignment_errors` (rad).

    Attributes
    ----------
    phi_n : ndarray (..., 3)
        Misalignment ``[phi_E, phi_N, phi_U]`` (module docstring convention).
    heading : ndarray (...)
        Heading error (= phi_U), rad, positive clockwise.
    level : ndarray (..., 2)
        ``[phi_E, phi_N]``.
    heading_from_gyro, heading_from_accel : ndarray (...)
        The two terms of phi_U: ``-eps_E / (Omega cos L)`` and ``nabla_E tan L / g``.
    """

    phi_n: np.ndarray
    heading: np.ndarray
    level: np.ndarray
    heading_from_gyro: np.ndarray
    heading_from_accel: np.ndarray


def _triad(v1, v2):
    a = v1 / np.linalg.norm(v1)
    b = np.cross(v1, v2)
    nb = np.linalg.norm(b)
    if nb < 1e-300:
        raise InputError("specific force and angular rate are parallel: no heading",
                         field="omega")
    b = b / nb
    return np.column_stack([a, b, np.cross(a, b)])


def _dcm_from_vectors(f_b, w_b, f_n, w_n):
    return _triad(f_n, w_n) @ _triad(f_b, w_b).T


def coarse_align(dtheta, dvel, dt=None, *, t=None, lat, h=0.0, gyro_bias_sigma_radps=0.0,
                 accel_bias_sigma_mps2=0.0, check=True, path=None):
    """Analytic (double-vector) coarse alignment from stand-still IMU increments.

    Parameters
    ----------
    dtheta, dvel : array_like (n, 3)
        Angle (rad) and velocity (m/s) increments in b over the stand-still.
    dt : float or array_like (n,), optional
        Sample intervals (s); or ``t``.
    t : array_like (n,), optional
        Sample end times (s); the first interval is taken equal to the second.
    lat : float
        Latitude (rad).
    h : float
        Height (m).
    gyro_bias_sigma_radps, accel_bias_sigma_mps2 : float or array_like (3,)
        1-sigma of the (unknown) sensor biases, per axis (rad/s, m/s^2), added to the
        noise-based uncertainty through :func:`predicted_alignment_errors`.
    check : bool
        Raise :class:`InputError` when the data do not look like a stand-still:
        ``| |f| - g | > 0.05 g`` or ``|omega| > 1 deg/s``.
    path : str, optional
        File name for error messages.

    Returns
    -------
    CoarseAlignment
    """
    dtheta = np.asarray(dtheta, dtype=float)
    dvel = np.asarray(dvel, dtype=float)
    if dtheta.ndim != 2 or dtheta.shape[1] != 3 or dvel.shape != dtheta.shape:
        raise InputError("dtheta and dvel must both have shape (n, 3)", path=path,
                         field="/imu", value=(dtheta.shape, dvel.shape))
    n = dtheta.shape[0]
    if n < 2:
        raise InputError("stand-still too short for alignment (need >= 2 samples)",
                         path=path, field="/init/static_s", value=n)
    if (dt is None) == (t is None):
        raise InputError("give exactly one of dt and t", field="dt")
    if t is not None:
        t = np.asarray(t, dtype=float)
        dts = np.diff(t)
        dts = np.concatenate([[dts[0]], dts])
    else:
        dts = np.broadcast_to(np.asarray(dt, dtype=float), (n,))
    if not np.all(dts > 0):
        raise InputError("IMU intervals must be positive", path=path, field="/imu/t")
    if not (np.all(np.isfinite(dtheta)) and np.all(np.isfinite(dvel))):
        raise InputError("non-finite IMU samples in the stand-still", path=path, field="/imu")
    if abs(lat) > np.radians(89.0):
        raise InputError("gyrocompassing is undefined near the poles", field="lat",
                         value=np.degrees(lat))
    total = float(np.sum(dts))
    f_b = dvel.sum(axis=0) / total
    w_b = dtheta.sum(axis=0) / total
    g = float(earth.gravity(lat, h))
    f_n = np.array([0.0, 0.0, g])
    w_n = earth.omega_ie_n(lat)
    g_res = float(np.linalg.norm(f_b) - g)
    w_res = float(np.linalg.norm(w_b) - earth.OMEGA_IE)
    if check:
        if abs(g_res) > 0.05 * g:
            raise InputError("specific force over the stand-still differs from gravity by "
                             "more than 5 %: not at rest, or wrong units", path=path,
                             field="/imu/dvel", value=float(np.linalg.norm(f_b)))
        if np.linalg.norm(w_b) > np.radians(1.0):
            raise InputError("angular rate over the stand-still exceeds 1 deg/s: not at rest",
                             path=path, field="/imu/dtheta",
                             value=float(np.degrees(np.linalg.norm(w_b))))
    c_nb = _dcm_from_vectors(f_b, w_b, f_n, w_n)
    euler = rot.mat_nb_to_euler(c_nb)
    # noise of the means from the scatter of the per-sample rates (white-noise model)
    if n > 2:
        sf = np.std(dvel / dts[:, None], axis=0, ddof=1) * np.sqrt(np.mean(dts) / total)
        sw = np.std(dtheta / dts[:, None], axis=0, ddof=1) * np.sqrt(np.mean(dts) / total)
    else:
        sf = np.zeros(3)
        sw = np.zeros(3)
    # project body-axis sigmas to n (independent axes): var_n = C^2 var_b
    c2 = c_nb**2
    sf_n = np.sqrt(c2 @ (sf**2 + np.broadcast_to(accel_bias_sigma_mps2, 3) ** 2))
    sw_n = np.sqrt(c2 @ (sw**2 + np.broadcast_to(gyro_bias_sigma_radps, 3) ** 2))
    cl = np.cos(lat)
    phi_sigma = np.array([
        sf_n[1] / g,
        sf_n[0] / g,
        np.hypot(sf_n[0] * np.tan(lat) / g, sw_n[0] / (earth.OMEGA_IE * cl)),
    ])
    euler_sigma = _euler_sigma(phi_sigma, euler)
    return CoarseAlignment(c_nb, euler, euler_sigma, phi_sigma, f_b, w_b, total, n, g_res,
                           w_res)


def _euler_sigma(phi_sigma, euler):
    """Map independent phi sigmas to pitch/roll/heading sigmas by linearisation."""
    c = rot.euler_to_mat_nb(*euler)
    jac = np.empty((3, 3))
    eps = 1e-7
    for i in range(3):
        d = np.zeros(3)
        d[i] = eps
        jac[:, i] = misalignment_to_euler_error(d, c) / eps
    return np.sqrt((jac**2) @ (phi_sigma**2))


def misalignment(mat_nb_computed, mat_nb_true):
    """Misalignment ``phi`` (rad, (..., 3)) with ``C_computed = (I - [phi x]) C_true``.

    Exact for any size: ``phi = -rotvec(C_computed C_true^T)``.
    """
    m = np.asarray(mat_nb_computed) @ np.swapaxes(np.asarray(mat_nb_true), -1, -2)
    return -rot.mat_to_rotvec(m)


def misalignment_to_euler_error(phi_n, mat_nb):
    """Errors ``[d pitch, d roll, d heading]`` (rad) of the attitude ``(I - [phi x]) C``.

    Parameters
    ----------
    phi_n : array_like (..., 3)
        Misalignment (rad).
    mat_nb : array_like (..., 3, 3)
        True attitude.
    """
    phi_n = np.asarray(phi_n, dtype=float)
    mat_nb = np.asarray(mat_nb, dtype=float)
    e0 = rot.mat_nb_to_euler(mat_nb)
    e1 = rot.mat_nb_to_euler(rot.rotvec_to_mat(-phi_n) @ mat_nb)
    d = e1 - e0
    return np.angle(np.exp(1j * d))


def predicted_alignment_errors(gyro_bias_radps, accel_bias_mps2, lat, *, mat_nb=None, h=0.0):
    """Steady-state misalignment left by the double-vector alignment (module docstring).

    Parameters
    ----------
    gyro_bias_radps, accel_bias_mps2 : array_like (..., 3)
        Sensor biases (rad/s, m/s^2): in b if ``mat_nb`` is given, else already in n
        (ENU), i.e. ``[eps_E, eps_N, eps_U]`` and ``[nabla_E, nabla_N, nabla_U]``.
    lat : float or array_like
        Latitude (rad).
    mat_nb : array_like (3, 3), optional
        Attitude used to resolve body-frame biases in n.
    h : float
        Height (m) for g.

    Returns
    -------
    AlignmentErrors
    """
    eps = np.asarray(gyro_bias_radps, dtype=float)
    nab = np.asarray(accel_bias_mps2, dtype=float)
    if mat_nb is not None:
        c = np.asarray(mat_nb, dtype=float)
        eps = np.einsum("...ij,...j->...i", c, eps)
        nab = np.einsum("...ij,...j->...i", c, nab)
    lat = np.asarray(lat, dtype=float)
    g = earth.gravity(lat, h)
    phi_e = -nab[..., 1] / g
    phi_n = nab[..., 0] / g
    from_acc = nab[..., 0] * np.tan(lat) / g
    from_gyro = -eps[..., 0] / (earth.OMEGA_IE * np.cos(lat))
    phi_u = from_acc + from_gyro
    phi = np.stack(np.broadcast_arrays(phi_e, phi_n, phi_u), axis=-1)
    return AlignmentErrors(phi, phi[..., 2], phi[..., :2], from_gyro, from_acc)


def stationary_error_model(lat, h=0.0):
    """Linear pure-INS error dynamics of a stationary system, vertical channel held.

    State ``x = [phi_E, phi_N, phi_U, dv_E, dv_N, dlat, dlon]`` (rad, m/s, rad) driven by
    constant sensor errors ``u = [eps_E, eps_N, eps_U, nabla_E, nabla_N]`` resolved in n
    (gyro measures omega + eps, accelerometer f + nabla):

        phi'  = phi x omega_ie + d omega_in - eps
        dv'   = f x phi - 2 omega_ie x dv + nabla,      f = [0, 0, g]
        dlat' = dv_N / (R_M + h),   dlon' = dv_E / ((R_N + h) cos L)

    with ``d omega_in = [-dv_N/(R_M+h), dv_E/(R_N+h) - Omega sin L dlat,
    dv_E tan L/(R_N+h) + Omega cos L dlat]`` (phi-angle model; Titterton & Weston 2004,
    eqs. 12.6, 12.14 and 12.17-12.18 in ENU form; Britting 1971 ch. 8).  Its modes are the
    Schuler oscillation (period 2 pi sqrt(R/g) = 84.4 min), modulated at the Foucault rate
    Omega sin L, and the 24 h earth-rate oscillation.

    Returns
    -------
    F : ndarray (7, 7)
    G : ndarray (7, 5)
        ``x' = F x + G u``.
    """
    r_m, r_n = earth.radii(lat)
    rm, rn = float(r_m) + h, float(r_n) + h
    g = float(earth.gravity(lat, h))
    wn, wu = earth.OMEGA_IE * np.cos(lat), earth.OMEGA_IE * np.sin(lat)
    F = np.zeros((7, 7))
    # phi' = phi x w_ie + d w_in
    F[0, 1], F[0, 2] = wu, -wn
    F[1, 0] = -wu
    F[2, 0] = wn
    F[0, 4] = -1.0 / rm
    F[1, 3] = 1.0 / rn
    F[1, 5] = -wu
    F[2, 3] = np.tan(lat) / rn
    F[2, 5] = wn
    # dv' = f x phi - 2 w_ie x dv
    F[3, 1] = -g
    F[4, 0] = g
    F[3, 4] = 2 * wu
    F[4, 3] = -2 * wu
    F[5, 4] = 1.0 / rm
    F[6, 3] = 1.0 / (rn * np.cos(lat))
    G = np.zeros((7, 5))
    G[0, 0] = G[1, 1] = G[2, 2] = -1.0
    G[3, 3] = G[4, 4] = 1.0
    return F, G


def stationary_error_response(t, *, lat, h=0.0, gyro_bias_n=(0, 0, 0),
                              accel_bias_n=(0, 0, 0), x0=None):
    """Closed-form solution of :func:`stationary_error_model` for constant sensor errors.

    ``x(t) = e^{F t} x0 + (integral_0^t e^{F s} ds) G u``, evaluated exactly with the
    matrix exponential of the augmented system (Van Loan, IEEE TAC 23(3), 1978).

    Parameters
    ----------
    t : array_like (m,)
        Times since the start (s).
    lat, h : float
        Latitude (rad), height (m).
    gyro_bias_n, accel_bias_n : array_like (3,)
        Sensor errors resolved in ENU (rad/s, m/s^2); the up accelerometer term is unused
        (vertical channel held).
    x0 : array_like (7,), optional
        Initial error state.

    Returns
    -------
    dict of ndarray
        ``phi_n`` (m, 3) rad, ``dvel_en`` (m, 2) m/s, ``dpos_en`` (m, 2) m (east, north
        position errors ``dlon (R_N+h) cos L``, ``dlat (R_M+h)``).
    """
    from scipy.linalg import expm

    F, G = stationary_error_model(lat, h)
    u = np.concatenate([np.asarray(gyro_bias_n, float), np.asarray(accel_bias_n, float)[:2]])
    x0 = np.zeros(7) if x0 is None else np.asarray(x0, float)
    aug = np.zeros((8, 8))
    aug[:7, :7] = F
    aug[:7, 7] = G @ u
    z0 = np.concatenate([x0, [1.0]])
    t = np.asarray(t, dtype=float)
    xs = np.array([(expm(aug * ti) @ z0)[:7] for ti in t.ravel()])
    r_m, r_n = earth.radii(lat)
    dpos = np.column_stack([xs[:, 6] * (float(r_n) + h) * np.cos(lat),
                            xs[:, 5] * (float(r_m) + h)])
    return {"phi_n": xs[:, :3], "dvel_en": xs[:, 3:5], "dpos_en": dpos}
