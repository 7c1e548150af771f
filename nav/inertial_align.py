"""Stand-still alignment on a swaying base, in inertial frames (coarse and fine).

Why inertial frames
-------------------
The analytic (double-vector) alignment of :func:`nav.align.coarse_align` takes the mean
angular rate over the stand-still as the earth rate.  On a base that sways (wind, people
stepping on a vehicle, an idling engine), the body really turns: the gyros measure tens
of deg/h on the horizontal axes at 1 s averaging, and the net turn over the window adds
to the mean rate.  On the PSINS laser-gyro excerpt (``tests/data``) the base tilts by
0.14 deg about the forward axis in 300 s, 1.7 deg/h in the mean rate, and the
double-vector heading is 7 deg off.  The gyros track that sway exactly, so the remedy is
to keep the body's own attitude history instead of averaging it away.

Frames (all ENU / RFU, :mod:`nav.rotations`)
--------------------------------------------
``i0``: the navigation frame n at the start ``t_s`` of the stand-still, frozen in inertial
space; ``ib0``: the body frame b at ``t_s``, frozen.  Then, at rest on the earth,

    C_b^n(t) = C_i0^n(t) C_ib0^i0 C_b^ib0(t)

with ``C_n^i0(t)`` the earth rotation ``Omega (t - t_s)`` about the earth axis (known from
the latitude), ``C_b^ib0(t)`` integrated from the gyros alone (the sway), and the constant
``C = C_ib0^i0 = C_b^n(t_s)`` the unknown.  Integrating the specific force in both frames,

    V^ib0(t) = int C_b^ib0 f^b dtau,     V^i0(t) = int C_n^i0 [0, 0, g] dtau  (closed form)

gives ``V^i0(t) = C V^ib0(t) + w(t)``, where ``w`` is the inertial-frame velocity of the
base's own linear motion: bounded (millimetres per second for sway), whereas ``V`` grows as
``g t``.  Gravity turns in i0 with the earth, so vectors at different times are not
parallel and fix all three axes.  This is the inertial-frame ("anti-sway") coarse
alignment of Qin Yongyuan (Y. Qin, G. Yan, D. Gu, J. Zheng, "A clever way of SINS coarse
alignment despite rocking ship", J. Northwestern Polytechnical University 23(5), 2005) and
of G. Yan, "Strapdown Inertial Navigation Algorithm and Integrated Navigation Principles",
NWPU Press 2016, sec. 6.1.3 (the PSINS ``alignsb`` idea); see also P. M. G. Silson,
"Coarse alignment of a ship's strapdown inertial attitude reference system using
velocity loci", IEEE TIM 60(6), 2011.  Instead of their two time-separated vectors, all
nodes (every ``node_s``) enter a least-squares fit (Wahba's problem, solved by the SVD:
F. L. Markley, "Attitude determination using vector observations and the singular value
decomposition", J. Astronaut. Sci. 36(3), 1988).

Fine alignment (sway in the measurement model, not in the process)
-------------------------------------------------------------------
With sensor biases (gyro ``eps``, accelerometer ``nabla``, body frame, constant over the
stand-still) and ``C^ = (I - [phi x]) C`` (phi-angle convention of :mod:`nav.align`):

    z(t) = C^ V^ib0~(t) - V^i0(t) = [V^i0 x] phi - C^ A(t) eps + C^ B(t) nabla - w(t),
    B(t) = int C_b^ib0 dtau,   A(t) = int [f^ib0 x] B dtau

(``C_b^ib0~ = (I - [psi x]) C_b^ib0`` with ``psi = -B eps``; first order in the errors).
The sway is the measurement noise ``w``: bounded, not integrated into an attitude or
velocity error, which is why a sway that corrupts a zero-velocity-update filter (the
disturbance enters its velocity error, where a 1 mm/s ZUPT sees it as tilt and bias) does
no harm here.  The nine constants are solved by regularised least squares (a Kalman filter
with constant states, in batch form) with the datasheet priors on the biases; two
Gauss-Newton passes re-integrate the corrected increments.

The noise is generalised-least-squares weighted with a covariance of three parts, the same
and independent on each i0 axis: the sway, white (``sigma_w``) plus a first-order
Gauss-Markov part (``sigma_s``, correlation time ``T_c``: the low frequencies of the sway
are what could mimic the slow bias signatures); the accelerometers' velocity random walk,
``vrw^2 min(t1, t2)``; and on the horizontal axes the gyros' angle random walk tilting the
integrated gravity, ``g^2 arw^2 (t1^2 t2 / 2 - t1^3 / 6)`` (``t1 <= t2``; ARW and VRW from
the datasheet tuning).  The sway parameters are chosen on a small grid by the marginal
likelihood of the data (:func:`_gls`), so the weights and the covariance follow the record.

The same angle random walk also walks the integrated attitude itself: at the end of the
window the gyro-tracked attitude is off by ``psi(T)`` (``arw^2 T`` per axis), correlated with
the data through the tilted gravity above.  The end attitude and its covariance ``cov_end``
take it in as an extra unknown estimated from the fit's residuals (:func:`_gls`).  Its size
is small (1" in 300 s at 0.001 deg/sqrt(h)), but it is exactly the tilt by which the earth
rate signs heading over the window: without it the end covariance claims that heading is
known to 25" once the tilts and horizontal biases are (the first accelerations of a drive
separate them), instead of the gyrocompass limit ``ARW / (Omega cos L sqrt(T))`` with the
east-bias floor, 59" on a residual-class IMU (issue 9).

What is observable.  Level and the horizontal accelerometer biases are separated in two
weak ways: through the direction of the earth rate the gyros see (a north accelerometer
bias tilts the apparent vertical, changing its angle to the rotation axis from
``90 deg - L``, which also a gyro bias can do), and, on a swaying base, through the
base's tilts, which turn the body-fixed bias against gravity (rotation modulation: a
tilt of 0.2 deg about the forward axis puts 0.35 % of an x bias into the vertical).  Over
minutes both are weak, so the priors matter.  The end attitude's level differs from the
accelerometers' own (:func:`accelerometer_level_tracked`) by exactly the horizontal bias
estimates over g.  On the PSINS excerpt the estimates are -0.69 and 0.37 mg (1-sigma
0.51 and 0.60 mg, prior 0.75 mg), so roll is 0.040 deg and pitch 0.021 deg off the
accelerometers' level; the tilt steps carry most of it (with the tilts taken out of the
bias sensitivities, nabla_x is -0.21 +- 0.67 mg and nabla_y 0.00 +- 0.75 mg), and on
simulated tilt steps of that size the estimate recovers a true -0.7 mg bias.  Heading
and the east gyro bias go only together (``eps_E / (Omega cos L)``), the vertical gyro
bias not at all.
(Inertial-frame fine alignment: G. Yan, sec. 6.3; L. Chang, J. Li,
K. Li, "Optimization-based alignment for strapdown inertial navigation system: comparison
and extension", IEEE TAES 52(4), 2016.)

Units: rad, rad/s, m/s, m/s^2, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ldvsig.errors import InputError

from . import earth
from . import rotations as rot

__all__ = ["InertialAlignment", "FineAlignment", "coarse_align_inertial",
           "fine_align_inertial", "attitude_history", "standstill_rows", "static_alignment",
           "reset_filter", "attitude_chain", "attitude_chain_reference",
           "accelerometer_level", "accelerometer_level_tracked"]


@dataclass(frozen=True, eq=False)
class InertialAlignment:
    """Result of :func:`coarse_align_inertial`.

    Attributes
    ----------
    mat_nb_start, mat_nb_end : ndarray (3, 3)
        C_b^n at the start of the first and the end of the last increment.
    t_start, t_end : float
        Those times, s.
    euler_start, euler_end : ndarray (3,)
        ``[pitch, roll, heading]`` (rad) at those times.
    residual_mps : float
        RMS of ``|V^i0 - C V^ib0|`` over the nodes (m/s): the base's linear motion.
    n_nodes : int
    """

    mat_nb_start: np.ndarray
    mat_nb_end: np.ndarray
    t_start: float
    t_end: float
    euler_start: np.ndarray
    euler_end: np.ndarray
    residual_mps: float
    n_nodes: int

    @property
    def euler_end_deg(self):
        """``[pitch, roll, heading]`` at the end (deg)."""
        return np.degrees(self.euler_end)


@dataclass(frozen=True, eq=False)
class FineAlignment:
    """Result of :func:`fine_align_inertial`.

    Attributes
    ----------
    mat_nb_start, mat_nb_end : ndarray (3, 3)
        C_b^n at the start and the end of the stand-still (biases removed).
    t_start, t_end : float
        s.
    euler_start, euler_end : ndarray (3,)
        ``[pitch, roll, heading]`` (rad).
    gyro_bias_radps, accel_bias_mps2 : ndarray (3,)
        Estimated sensor biases, body frame.
    gyro_bias_sigma_radps, accel_bias_sigma_mps2 : ndarray (3,)
        Their 1-sigma.
    gyro_bias_prior_radps, accel_bias_prior_mps2 : ndarray (3,)
        The prior 1-sigma used.
    phi_sigma_start, phi_sigma_end : ndarray (3,)
        1-sigma of the misalignment ``[phi_E, phi_N, phi_U]`` (rad) at start and end.
    cov_start, cov_end : ndarray (9, 9)
        Covariance of ``[phi, eps, nabla]`` (phi of C_b^n at the start) and of
        ``[phi_n(t_end), eps, nabla]`` (the latter with the gyro noise's attitude walk over
        the window, :func:`_gls`).
    euler_sigma_end : ndarray (3,)
        1-sigma of pitch, roll, heading at the end (rad).
    sway_sigma_mps : float
        White part of the chosen sway model, m/s.
    correlation_inflation : float
        Variance of the chosen sway model over its white part,
        ``1 + (sigma_s / sigma_w)^2``.
    coarse : InertialAlignment
    latitude : float
        rad.
    """

    mat_nb_start: np.ndarray
    mat_nb_end: np.ndarray
    t_start: float
    t_end: float
    euler_start: np.ndarray
    euler_end: np.ndarray
    gyro_bias_radps: np.ndarray
    accel_bias_mps2: np.ndarray
    gyro_bias_sigma_radps: np.ndarray
    accel_bias_sigma_mps2: np.ndarray
    gyro_bias_prior_radps: np.ndarray
    accel_bias_prior_mps2: np.ndarray
    phi_sigma_start: np.ndarray
    phi_sigma_end: np.ndarray
    cov_start: np.ndarray
    cov_end: np.ndarray
    euler_sigma_end: np.ndarray
    sway_sigma_mps: float
    correlation_inflation: float
    coarse: InertialAlignment
    latitude: float = float("nan")

    @property
    def euler_end_deg(self):
        """``[pitch, roll, heading]`` at the end (deg)."""
        return np.degrees(self.euler_end)

    @property
    def euler_sigma_end_deg(self):
        """1-sigma of pitch, roll, heading at the end (deg)."""
        return np.degrees(self.euler_sigma_end)


# ------------------------------------------------------------------------------------------
def attitude_chain_reference(dtheta, *, coning=True):
    """Plain-NumPy twin of :func:`nav._kernels.attitude_chain_kernel` (quaternions (n+1, 4)
    of C_b(t_k)^{b(t_0)})."""
    dtheta = np.asarray(dtheta, dtype=float)
    q = np.empty((len(dtheta) + 1, 4))
    q[0] = [1.0, 0.0, 0.0, 0.0]
    for k in range(len(dtheta)):
        r = dtheta[k].copy()
        if coning and k > 0:
            r += np.cross(dtheta[k - 1], dtheta[k]) / 12.0
        q[k + 1] = rot.quat_normalize(rot.quat_mul(q[k], rot.quat_from_rotvec(r)))
    return q


def attitude_chain(dtheta, *, coning=True):
    """Quaternions (n+1, 4) of the body attitude in its own start frame, C_b(t_k)^{b(t_0)}
    (compiled; :func:`attitude_chain_reference` is the plain version)."""
    from ._kernels import attitude_chain_kernel

    return attitude_chain_kernel(np.ascontiguousarray(dtheta, dtype=np.float64), bool(coning))


def _intervals(t, dtheta, dvel, path):
    dtheta = np.asarray(dtheta, dtype=float)
    dvel = np.asarray(dvel, dtype=float)
    t = np.asarray(t, dtype=float)
    if dtheta.ndim != 2 or dtheta.shape[1] != 3 or dvel.shape != dtheta.shape \
            or t.shape != (len(dtheta),):
        raise InputError("t (n,), dtheta and dvel (n, 3) must agree", path=path, field="/imu",
                         value=(t.shape, dtheta.shape, dvel.shape))
    if len(t) < 10:
        raise InputError("stand-still too short for alignment (need >= 10 samples)", path=path,
                         field="/init@static_s", value=len(t))
    dts = np.diff(t)
    if not np.all(dts > 0):
        raise InputError("IMU time stamps must increase", path=path, field="/imu/t")
    dts = np.concatenate([[np.median(dts)], dts])
    if not (np.all(np.isfinite(dtheta)) and np.all(np.isfinite(dvel))):
        raise InputError("non-finite IMU samples in the stand-still", path=path, field="/imu")
    return t, dts, dtheta, dvel


def _earth_rotation(lat, tau):
    """C_n^i0 at the times ``tau`` since the start (n, 3, 3): rotation by Omega tau about
    the earth axis ``[0, cos L, sin L]`` (ENU)."""
    k = np.array([0.0, math.cos(lat), math.sin(lat)])
    return rot.rotvec_to_mat(np.outer(earth.OMEGA_IE * np.asarray(tau), k))


def _gravity_integral(lat, g, tau):
    """V^i0(tau) = int_0^tau C_n^i0 [0, 0, g] ds, closed form, (n, 3)."""
    k = np.array([0.0, math.cos(lat), math.sin(lat)])
    v = np.array([0.0, 0.0, g])
    vpar = k * (k @ v)
    vperp = v - vpar
    kv = np.cross(k, v)
    w = earth.OMEGA_IE
    tau = np.asarray(tau, dtype=float)[:, None]
    return vpar * tau + vperp * (np.sin(w * tau) / w) + kv * ((1.0 - np.cos(w * tau)) / w)


def _node_index(t_start, t, node_s):
    """Indices (into the sample arrays) of the samples closing each node interval."""
    tau = t - t_start
    k = np.floor(tau / node_s + 1e-9).astype(int)
    last = np.flatnonzero(np.diff(np.concatenate([k, [k[-1] + 1]])) > 0)
    last = last[tau[last] >= 0.5 * node_s]
    return last


def _integrate(dts, dtheta, dvel, nodes, *, with_sensitivities):
    """V^ib0 (and B, A) at the node samples; C_b^ib0 at every sample end."""
    q = attitude_chain(dtheta)
    c = rot.quat_to_mat(q)                         # (n+1, 3, 3), c[k] at the end of sample k
    dv_rot = dvel + 0.5 * np.cross(dtheta, dvel)   # rotation compensation
    dv_i = np.einsum("kij,kj->ki", c[:-1], dv_rot)
    v = np.cumsum(dv_i, axis=0)
    out = {"c": c, "v": v[nodes]}
    if with_sensitivities:
        cm = 0.5 * (c[:-1] + c[1:])
        b = np.cumsum(cm * dts[:, None, None], axis=0)
        b_mid = b - 0.5 * cm * dts[:, None, None]
        a = np.cumsum(np.einsum("kij,kjl->kil", rot.skew(dv_i), b_mid), axis=0)
        out["b"] = b[nodes]
        out["a"] = a[nodes]
    return out


def _wahba(v_i, v_b):
    """C minimising sum |v_i - C v_b|^2 (SVD, proper rotation)."""
    m = v_i.T @ v_b
    u, _, vt = np.linalg.svd(m)
    d = np.diag([1.0, 1.0, np.linalg.det(u) * np.linalg.det(vt)])
    return u @ d @ vt


def _prep(t, dtheta, dvel, lat, h, node_s, path):
    t, dts, dtheta, dvel = _intervals(t, dtheta, dvel, path)
    if abs(lat) > math.radians(89.0):
        raise InputError("alignment is undefined near the poles", field="lat",
                         value=math.degrees(lat))
    if not node_s > 0:
        raise InputError("node interval must be > 0 s", field="node_s", value=node_s)
    t_start = float(t[0] - dts[0])
    nodes = _node_index(t_start, t, node_s)
    if len(nodes) < 3:
        raise InputError("stand-still too short for inertial-frame alignment (need at least "
                         f"3 nodes of {node_s:g} s)", path=path, field="/init@static_s",
                         value=float(t[-1] - t_start))
    g = float(earth.gravity(lat, h))
    return t, dts, dtheta, dvel, t_start, nodes, g


def _check_still(f_mean, w_mean, g, path):
    if abs(np.linalg.norm(f_mean) - g) > 0.05 * g:
        raise InputError("specific force over the stand-still differs from gravity by more "
                         "than 5 %: not at rest, or wrong units", path=path,
                         field="/imu/dvel", value=float(np.linalg.norm(f_mean)))
    if np.linalg.norm(w_mean) > math.radians(1.0):
        raise InputError("angular rate over the stand-still exceeds 1 deg/s: not at rest",
                         path=path, field="/imu/dtheta",
                         value=float(np.degrees(np.linalg.norm(w_mean))))


def coarse_align_inertial(dtheta, dvel, *, t, lat, h=0.0, node_s=1.0, check=True, path=None):
    """Inertial-frame (anti-sway) coarse alignment over a stand-still (module docstring).

    Parameters
    ----------
    dtheta, dvel : array_like (n, 3)
        Angle (rad) and velocity (m/s) increments, body RFU.
    t : array_like (n,)
        End time of each increment, s (the first interval taken as the median one).
    lat : float
        Latitude, rad.
    h : float
        Height, m.
    node_s : float
        Spacing of the vector pairs in the least-squares fit, s.
    check : bool
        Raise :class:`InputError` when the data are not a stand-still (|f| off g by 5 %,
        mean rate above 1 deg/s).
    path : str, optional
        File name for error messages.

    Returns
    -------
    InertialAlignment
    """
    t, dts, dtheta, dvel, t_start, nodes, g = _prep(t, dtheta, dvel, lat, h, node_s, path)
    if check:
        total = float(np.sum(dts))
        _check_still(dvel.sum(0) / total, dtheta.sum(0) / total, g, path)
    r = _integrate(dts, dtheta, dvel, nodes, with_sensitivities=False)
    tau = t[nodes] - t_start
    v_i = _gravity_integral(lat, g, tau)
    c0 = _wahba(v_i, r["v"])
    res = v_i - r["v"] @ c0.T
    return _coarse_result(c0, r["c"][-1], lat, t_start, float(t[-1]), res, len(nodes))


def _coarse_result(c0, c_b_end, lat, t_start, t_end, res, n_nodes):
    c_ni = _earth_rotation(lat, [t_end - t_start])[0]
    c_end = c_ni.T @ c0 @ c_b_end
    return InertialAlignment(c0, c_end, t_start, t_end, rot.mat_nb_to_euler(c0),
                             rot.mat_nb_to_euler(c_end),
                             float(np.sqrt(np.mean(np.sum(res**2, axis=1)))), n_nodes)


def fine_align_inertial(dtheta, dvel, *, t, lat, h=0.0, gyro_bias_sigma_radps,
                        accel_bias_sigma_mps2, arw_radps_rthz=0.0, vrw_mps2_rthz=0.0,
                        node_s=1.0, sway_sigma_mps=None, iterations=2, check=True, path=None):
    """Inertial-frame fine alignment with sensor biases; sway as measurement noise.

    Parameters
    ----------
    dtheta, dvel, t, lat, h, check, path
        As :func:`coarse_align_inertial`.
    node_s : float, optional
        Node spacing, s (default: the stand-still over 100, at least 1 s: the sway noise
        is correlated over seconds, so denser nodes add little but cost O(m^3)).
    gyro_bias_sigma_radps, accel_bias_sigma_mps2 : float or array_like (3,)
        Prior 1-sigma of the constant biases (datasheet), rad/s and m/s^2, body axes.
    arw_radps_rthz, vrw_mps2_rthz : float
        Angle and velocity random walk of the sensors (datasheet), rad/sqrt(s) and
        m/s/sqrt(s): their integrated effect is part of the measurement noise.
    sway_sigma_mps : float, optional
        1-sigma of the base's linear velocity (the measurement noise); None: from the
        residual scatter, inflated for its correlation (module docstring).
    iterations : int
        Gauss-Newton passes (each re-integrates the bias-corrected increments).

    Returns
    -------
    FineAlignment
    """
    if node_s is None:
        span = float(np.asarray(t, float)[-1] - np.asarray(t, float)[0])
        node_s = max(1.0, span / 100.0)
    t, dts, dtheta, dvel, t_start, nodes, g = _prep(t, dtheta, dvel, lat, h, node_s, path)
    if check:
        total = float(np.sum(dts))
        _check_still(dvel.sum(0) / total, dtheta.sum(0) / total, g, path)
    sg = np.broadcast_to(np.asarray(gyro_bias_sigma_radps, float), (3,)).copy()
    sa = np.broadcast_to(np.asarray(accel_bias_sigma_mps2, float), (3,)).copy()
    if not (np.all(sg > 0) and np.all(sa > 0)):
        raise InputError("bias prior sigmas must be > 0", field="bias sigma",
                         value=(sg.tolist(), sa.tolist()))
    tau = t[nodes] - t_start
    v_i = _gravity_integral(lat, g, tau)
    r = _integrate(dts, dtheta, dvel, nodes, with_sensitivities=False)
    c_hat = _wahba(v_i, r["v"])
    coarse = _coarse_result(c_hat, r["c"][-1], lat, t_start, float(t[-1]),
                            v_i - r["v"] @ c_hat.T, len(nodes))
    arw, vrw = float(arw_radps_rthz), float(vrw_mps2_rthz)
    eps = np.zeros(3)
    nab = np.zeros(3)
    p0_inv = np.diag(np.concatenate([np.full(3, 1e-12), 1.0 / sg**2, 1.0 / sa**2]))
    m = len(nodes)
    cov = None
    noise = None
    for _ in range(max(1, int(iterations))):
        r = _integrate(dts, dtheta - eps * dts[:, None], dvel - nab * dts[:, None], nodes,
                       with_sensitivities=True)
        z = r["v"] @ c_hat.T - v_i                          # (m, 3)
        hm = np.zeros((m, 3, 9))
        hm[:, :, 0:3] = rot.skew(v_i)
        hm[:, :, 3:6] = -np.einsum("ij,kjl->kil", c_hat, r["a"])
        hm[:, :, 6:9] = np.einsum("ij,kjl->kil", c_hat, r["b"])
        # prior on the bias *totals*: the deltas' prior mean is minus the current estimate
        prior_mean = np.concatenate([np.zeros(3), -eps, -nab])
        if sway_sigma_mps is not None:
            models = [(float(sway_sigma_mps), 0.0, 1.0)]
        elif noise is None:
            models = _noise_grid(tau)
        else:
            models = [noise]
        best = None
        for mdl in models:
            sol = _gls(tau, z, hm, p0_inv, prior_mean, mdl, g=g, arw=arw, vrw=vrw,
                       t_walk=float(t[-1]) - t_start)
            if best is None or sol[2] < best[2]:
                best = sol + (mdl,)
        x, cov, _, walk, noise = best
        c_hat = rot.rotvec_to_mat(x[0:3]) @ c_hat           # C = (I + [phi x]) C^
        eps = eps + x[3:6]
        nab = nab + x[6:9]
    sig_raw, gm_sigma, gm_tau = noise
    infl = 1.0 + (gm_sigma / sig_raw) ** 2 if sig_raw > 0 else 1.0
    # final attitude history with the estimated biases removed
    r = _integrate(dts, dtheta - eps * dts[:, None], dvel - nab * dts[:, None], nodes,
                   with_sensitivities=True)
    c_b_end = r["c"][-1]
    t_end = float(t[-1])
    c_ni_end = _earth_rotation(lat, [t_end - t_start])[0]
    c_end = c_ni_end.T @ c_hat @ c_b_end
    # misalignment at the end: phi_n = C_i0^n (phi - C^ B(T) d eps) (psi = -B eps)
    b_end = np.cumsum(0.5 * (r["c"][:-1] + r["c"][1:]) * dts[:, None, None], axis=0)[-1]
    # ... plus the gyro noise's own walk of the attitude over the window, psi(T) (i0
    # frame), estimated from the fit's residuals with which it is correlated (_gls)
    j_i0 = np.zeros((3, 9))
    j_i0[:, 0:3] = np.eye(3)
    j_i0[:, 3:6] = -c_hat @ b_end
    jac = np.zeros((9, 9))
    jac[0:3] = c_ni_end.T @ (j_i0 - walk["gain"])
    jac[3:9, 3:9] = np.eye(6)
    cov_end = jac @ cov @ jac.T
    cov_end[0:3, 0:3] += c_ni_end.T @ walk["cov"] @ c_ni_end
    c_end = rot.rotvec_to_mat(c_ni_end.T @ walk["mean"]) @ c_end
    phi_sig_end = np.sqrt(np.diag(cov_end)[:3])
    from .align import _euler_sigma

    e_end = rot.mat_nb_to_euler(c_end)
    return FineAlignment(
        mat_nb_start=c_hat, mat_nb_end=c_end, t_start=t_start, t_end=t_end,
        euler_start=rot.mat_nb_to_euler(c_hat), euler_end=e_end,
        gyro_bias_radps=eps, accel_bias_mps2=nab,
        gyro_bias_sigma_radps=np.sqrt(np.diag(cov)[3:6]),
        accel_bias_sigma_mps2=np.sqrt(np.diag(cov)[6:9]),
        gyro_bias_prior_radps=sg, accel_bias_prior_mps2=sa,
        phi_sigma_start=np.sqrt(np.diag(cov)[:3]), phi_sigma_end=phi_sig_end,
        cov_start=cov, cov_end=cov_end, euler_sigma_end=_euler_sigma(phi_sig_end, e_end),
        sway_sigma_mps=sig_raw, correlation_inflation=float(infl), coarse=coarse,
        latitude=float(lat))


def _noise_grid(tau):
    """Candidate sway models ``(white sigma, Gauss-Markov sigma, correlation time)``."""
    span = float(tau[-1])
    out = []
    for w in (0.5e-3, 2e-3, 5e-3):
        out.append((w, 0.0, 1.0))
        for s in (2e-3, 5e-3, 2e-2):
            for tc in (30.0, 300.0, 3000.0):
                if tc <= 10.0 * span:
                    out.append((w, s, tc))
    return out


def noise_covariance(tau, model, *, g=9.8, arw=0.0, vrw=0.0):
    """Covariance of the integrated-velocity data at the nodes ``tau`` (s) of :func:`_gls`.

    ``model`` = (white sigma m/s, Gauss-Markov sigma m/s, correlation time s) of the sway,
    plus the velocity random walk ``vrw`` (m/s/sqrt(s)) and, on the horizontal axes, the
    gravity tilted by the angle random walk ``arw`` (rad/sqrt(s)).  Returns ``(r_v, r_h)``,
    (m, m) each, (m/s)^2: vertical and horizontal axes.
    """
    w, s, tc = model
    r = np.eye(len(tau)) * w**2
    if s > 0:
        r = r + s**2 * np.exp(-np.abs(tau[:, None] - tau[None, :]) / tc)
    t1 = np.minimum(tau[:, None], tau[None, :])
    t2 = np.maximum(tau[:, None], tau[None, :])
    r_v = r + vrw**2 * t1
    return r_v, r_v + (g * arw) ** 2 * (t1**2 * t2 / 2.0 - t1**3 / 6.0)


def _gls(tau, z, hm, p0_inv, prior_mean, model, g=9.8, arw=0.0, vrw=0.0, t_walk=None):
    """Generalised least squares with sway noise ``model`` (white sigma, first-order
    Gauss-Markov sigma and correlation time; the same, independent, on each i0 axis) plus
    the sensors' own noise: the velocity random walk ``vrw`` (m/s/sqrt(s)) on every axis,
    ``cov = vrw^2 min(t1, t2)``, and the angle random walk ``arw`` (rad/sqrt(s)) tilting the
    integrated gravity on the two horizontal axes, ``dV = g int psi``, ``cov = g^2 arw^2
    (t1^2 t2 / 2 - t1^3 / 6)`` for ``t1 <= t2``.

    Returns the solution, its covariance, ``-2 log`` of the marginal likelihood of the
    data (priors on the biases, flat on the attitude: D. A. Harville, "Maximum likelihood
    approaches to variance component estimation", JASA 72(358), 1977), by which the sway
    model is chosen, and the attitude walk at the end (dict, below).

    The attitude walk.  The same gyro noise that tilts the integrated gravity walks the
    attitude itself: at the end of the window ``T`` the integrated attitude is off by
    ``psi(T)`` (i0 frame, ``arw^2 T`` per axis), which the solution's attitude does not
    contain.  With ``f^i0 ~ [0, 0, g]`` the noise on the east and north axes is ``-g int
    psi_N`` and ``+g int psi_E``, so ``cov(n_E(t), psi_N(T)) = -g arw^2 t^2 / 2`` and
    ``cov(n_N(t), psi_E(T)) = +g arw^2 t^2 / 2`` (``t <= T``): the walk is correlated with
    the data.  Writing ``psi = S' R^-1 n + e`` (``S = cov(n, psi)``, ``e`` independent of
    the data), its estimate is ``S' R^-1 (z - H x^)`` and the end attitude error
    ``(J - G) (x - x^) + e`` with ``G = S' R^-1 H``, ``cov(e) = arw^2 T I - S' R^-1 S``
    (best linear estimate of a quantity correlated with the noise: e.g. A. H. Jazwinski,
    "Stochastic Processes and Filtering Theory", Academic Press 1970, sec. 7.2; the same
    walk is the process noise of the attitude in a sequential, Kalman form of this fit).
    Leaving it out makes the end covariance claim that the end tilt, once known (e.g.
    separated from the accelerometer biases by the first accelerations of a drive), fixes
    heading: the earth rate's heading signature over the window is a tilt of the size of
    this walk.  ``t_walk``: ``T`` since the start, s (default: the last node).  Keys:
    ``mean`` (3,) rad, ``gain`` G (3, 9), ``cov`` (3, 3) rad^2.
    """
    from scipy.linalg import cho_factor, cho_solve

    m = len(tau)
    r_v, r_h = noise_covariance(tau, model, g=g, arw=arw, vrw=vrw)
    from ._kernels import cholesky_whiten_kernel

    zw = np.empty_like(z)
    hw = np.empty_like(hm)
    logdet_r = 0.0
    s_walk = g * arw**2 * tau**2 / 2.0          # |cov(n_h(t), psi_h(T))|, t <= T
    sw = np.zeros(m)
    for axes, ra in (((0, 1), r_h), ((2,), r_v)):
        ax = list(axes)
        rhs = np.concatenate([z[:, ax], hm[:, ax, :].reshape(m, -1)], axis=1)
        if len(ax) == 2:
            rhs = np.concatenate([rhs, s_walk[:, None]], axis=1)
        out, ld = cholesky_whiten_kernel(np.ascontiguousarray(ra), np.ascontiguousarray(rhs))
        zw[:, ax] = out[:, :len(ax)]
        hw[:, ax, :] = out[:, len(ax):len(ax) + 9 * len(ax)].reshape(m, len(ax), 9)
        if len(ax) == 2:
            sw = out[:, -1]
        logdet_r += len(axes) * ld
    hh = hw.reshape(3 * m, 9)
    zz = zw.reshape(3 * m)
    info = hh.T @ hh + p0_inv
    rhs = hh.T @ zz + p0_inv @ prior_mean
    cf = cho_factor(info)
    x = cho_solve(cf, rhs)
    res = zz - hh @ x
    dx = x - prior_mean
    logdet_info = 2.0 * float(np.sum(np.log(np.diag(cf[0]))))
    n2ll = float(res @ res + dx @ p0_inv @ dx) + logdet_r + logdet_info
    # the end attitude walk psi(T) (docstring): psi_E from the north axis, psi_N from the
    # east axis (sign -)
    res3 = res.reshape(m, 3)
    gain = np.zeros((3, 9))
    gain[0] = sw @ hw[:, 1, :]
    gain[1] = -(sw @ hw[:, 0, :])
    mean = np.array([sw @ res3[:, 1], -(sw @ res3[:, 0]), 0.0])
    span = float(tau[-1]) if t_walk is None else float(t_walk)
    walk_cov = np.diag([arw**2 * span - sw @ sw, arw**2 * span - sw @ sw, arw**2 * span])
    walk = {"mean": mean, "gain": gain, "cov": np.maximum(walk_cov, 0.0)}
    return x, cho_solve(cf, np.eye(9)), n2ll, walk


def whiten_reference(r, b):
    """Plain twin of :func:`nav._kernels.cholesky_whiten_kernel`: ``(L^-1 b, log det r)``."""
    from scipy.linalg import solve_triangular

    lo = np.linalg.cholesky(r)
    return solve_triangular(lo, b, lower=True), 2.0 * float(np.sum(np.log(np.diag(lo))))


def accelerometer_level(dvel, dt, *, window=None):
    """Pitch and roll (rad) that the mean specific force over the samples implies.

    ``f = C_n^b [0, 0, g]`` gives ``pitch = asin(f_y / |f|)``, ``roll = -atan2(f_x, f_z)``
    (spec Euler angles, :mod:`nav.rotations`); the accelerometers' own level, biases
    included, of the window's mean attitude.  On a swaying base the level of one epoch
    is :func:`accelerometer_level_tracked`.

    Parameters
    ----------
    dvel : array_like (n, 3)
        Velocity increments, m/s.
    dt : float or array_like (n,)
        Intervals, s.
    window : int, optional
        Use only the last ``window`` samples.
    """
    dvel = np.asarray(dvel, float)
    dt = np.broadcast_to(np.asarray(dt, float), (len(dvel),))
    if window is not None:
        dvel, dt = dvel[-window:], dt[-window:]
    f = dvel.sum(0) / dt.sum()
    return (math.asin(float(f[1] / np.linalg.norm(f))), -math.atan2(float(f[0]), float(f[2])))


def accelerometer_level_tracked(dtheta, dvel, *, t, lat, h=0.0, path=None):
    """Pitch and roll (rad) that the raw accelerometers show at the end of the last sample,
    the base's sway tracked by the gyros.

    The level to compare an alignment's end attitude with.  On a base that tilts (people
    stepping on a vehicle), a mean of the specific force over a window is the level of the
    window's mean attitude, not that of its last epoch: on the PSINS excerpt the base
    turns by 0.05 deg in roll during the last 10 s, and the 10-s mean sits 0.010 deg off.
    Here every sample's specific force is carried into the body frame of the last epoch
    through the gyro-tracked attitude relative to the earth,

        f^b(T) = C_n^b(T) sum_k C_b^n(t_k) (dv_k + dtheta_k x dv_k / 2) / sum_k dt_k,

    with ``C_b^n(t) = C_i0^n(t) C C_b^ib0(t)`` (module docstring) and ``C`` from
    :func:`coarse_align_inertial`.  A constant error of ``C`` cancels to first order, so
    this is the accelerometers' own level (their biases included, no bias estimated), as
    :func:`accelerometer_level` is over a still window.

    Parameters
    ----------
    dtheta, dvel, t, lat, h, path
        As :func:`coarse_align_inertial`.

    Returns
    -------
    tuple of float
        ``(pitch, roll)``, rad, spec Euler angles (:mod:`nav.rotations`).
    """
    ca = coarse_align_inertial(dtheta, dvel, t=t, lat=lat, h=h, check=False, path=path)
    t, dts, dtheta, dvel = _intervals(t, dtheta, dvel, path)
    c = rot.quat_to_mat(attitude_chain(dtheta))
    t_start = float(t[0] - dts[0])
    r = _earth_rotation(lat, np.concatenate([[0.0], t - t_start]))
    c_nb = np.einsum("kji,jl,klm->kim", r, ca.mat_nb_start, c)      # C_b^n at sample ends
    f_n = np.einsum("kij,kj->i", c_nb[:-1], dvel + 0.5 * np.cross(dtheta, dvel))
    f = c_nb[-1].T @ f_n
    return (math.asin(float(f[1] / np.linalg.norm(f))), -math.atan2(float(f[0]), float(f[2])))


# ------------------------------------------------------------------------------------------
# the navigator's use (nav.navigate): start from the inertial-frame alignment
# ------------------------------------------------------------------------------------------
_DEG = math.pi / 180.0
_MG = 9.80665e-3


def static_alignment(drive, t_end, tuning, lat, h):
    """Fine alignment over the drive's samples up to ``t_end`` with the filter tuning's bias
    priors (``gyro_bias_deg_h``, ``accel_bias_mg``); for :mod:`nav.navigate`.

    Returns
    -------
    FineAlignment
    """
    sel = drive.imu_t <= t_end + 1e-9
    if sel.sum() < 10:
        raise InputError("stand-still too short for alignment", path=drive.path,
                         field="/init@static_s", value=drive.static_s)
    return fine_align_inertial(drive.dtheta[sel], drive.dvel[sel], t=drive.imu_t[sel],
                               lat=lat, h=h,
                               gyro_bias_sigma_radps=tuning.gyro_bias_deg_h * _DEG / 3600.0,
                               accel_bias_sigma_mps2=tuning.accel_bias_mg * _MG,
                               arw_radps_rthz=tuning.arw_deg_rt_h * _DEG / 60.0,
                               vrw_mps2_rthz=tuning.vrw_mps_rt_h / 60.0,
                               path=drive.path)


def attitude_history(fa, t, dtheta, dt, t_query):
    """C_b^n (k, 3, 3) and the misalignment 1-sigma (k, 3) at the times ``t_query`` inside
    the stand-still of ``fa``: the gyro-tracked sway on the aligned start attitude,
    ``C_b^n(t) = C_i0^n(t) C C_b^ib0(t)``, with the estimated gyro bias removed.

    ``t``, ``dtheta``, ``dt`` are the samples the alignment used (or a superset starting
    with them); each query takes the last sample ending at or before it.
    """
    t = np.asarray(t, float)
    sel = t <= fa.t_end + 1e-9
    dth = np.asarray(dtheta, float)[sel] - fa.gyro_bias_radps * np.asarray(dt, float)[sel,
                                                                                        None]
    c = rot.quat_to_mat(attitude_chain(dth))                     # (n+1, 3, 3)
    dts = np.asarray(dt, float)[sel]
    b = np.concatenate([np.zeros((1, 3, 3)),
                        np.cumsum(0.5 * (c[:-1] + c[1:]) * dts[:, None, None], axis=0)])
    k = np.searchsorted(t[sel], np.asarray(t_query, float) + 1e-9, side="right")
    tq = np.concatenate([[fa.t_start], t[sel]])[k]
    r = _earth_rotation(_lat_of(fa), tq - fa.t_start)
    c_nb = np.einsum("kji,jl,klm->kim", r, fa.mat_nb_start, c[k])
    jac = np.zeros((len(k), 3, 9))
    jac[:, :, 0:3] = np.swapaxes(r, 1, 2)
    jac[:, :, 3:6] = -np.einsum("kji,jl,klm->kim", r, fa.mat_nb_start, b[k])
    cov = np.einsum("kij,jl,kml->kim", jac, fa.cov_start, jac)
    return c_nb, np.sqrt(np.maximum(np.diagonal(cov, axis1=1, axis2=2), 0.0))


def _lat_of(fa):
    return fa.latitude


def standstill_rows(arr, fa, drive, layout):
    """Replace the stand-still rows of a navigator's per-epoch arrays (``nav.navigate``)
    by the fine alignment: attitude (sway tracked), sensor biases and their sigmas."""
    t_rows = arr["t"]
    rows = np.flatnonzero(t_rows <= fa.t_end + 1e-9)
    if len(rows) == 0:
        return arr
    c_nb, phi_sig = attitude_history(fa, drive.imu_t, drive.dtheta, drive.imu_dt,
                                     t_rows[rows])
    out = dict(arr)
    out["quat_nb"] = arr["quat_nb"].copy()
    out["quat_nb"][rows] = rot.mat_to_quat(c_nb)
    out["gyro_bias"] = arr["gyro_bias"].copy()
    out["accel_bias"] = arr["accel_bias"].copy()
    out["gyro_bias"][rows] = fa.gyro_bias_radps
    out["accel_bias"][rows] = fa.accel_bias_mps2
    sig = arr["sig"].copy()
    for j, lab in enumerate(("phi_E", "phi_N", "phi_U")):
        i = layout.index(lab)
        if i is not None:
            sig[rows, i] = phi_sig[:, j]
    for j, lab in enumerate(("eps_x", "eps_y", "eps_z")):
        i = layout.index(lab)
        if i is not None:
            sig[rows, i] = fa.gyro_bias_sigma_radps[j]
    for j, lab in enumerate(("nabla_x", "nabla_y", "nabla_z")):
        i = layout.index(lab)
        if i is not None:
            sig[rows, i] = fa.accel_bias_sigma_mps2[j]
    out["sig"] = sig
    return out


def reset_filter(filt, fa):
    """Replace a filter's attitude, sensor biases and their covariance by the fine
    alignment ``fa`` at the end of the stand-still (the filter's own stand-still estimate
    is discarded: its ZUPT model does not admit sway).  Cross-covariances of these states
    with the others are zeroed; velocity, position and LDV states are kept.

    Returns
    -------
    dict
        Report entries (``fine_alignment_*``) for the /nav attributes.
    """
    labels = ("phi_E", "phi_N", "phi_U", "eps_x", "eps_y", "eps_z", "nabla_x", "nabla_y",
              "nabla_z")
    pos = [filt.layout.index(lab) for lab in labels]
    keep = [k for k, p in enumerate(pos) if p is not None]
    idx = [pos[k] for k in keep]
    filt.nav = filt.nav.replace(quat_nb=rot.mat_to_quat(fa.mat_nb_end))
    filt.gyro_bias = np.array(fa.gyro_bias_radps, float)
    filt.accel_bias = np.array(fa.accel_bias_mps2, float)
    p = filt.p
    p[idx, :] = 0.0
    p[:, idx] = 0.0
    p[np.ix_(idx, idx)] = fa.cov_end[np.ix_(keep, keep)]
    filt.x[idx] = 0.0
    return {"fine_alignment": "inertial frame (anti-sway), nav.inertial_align",
            "fine_alignment_euler_deg": fa.euler_end_deg.tolist(),
            "fine_alignment_euler_sigma_deg": fa.euler_sigma_end_deg.tolist(),
            "fine_alignment_gyro_bias_deg_h": (np.degrees(fa.gyro_bias_radps) * 3600).tolist(),
            "fine_alignment_accel_bias_mg": (fa.accel_bias_mps2 / _MG).tolist(),
            "fine_alignment_sway_sigma_mps": fa.sway_sigma_mps,
            "inertial_coarse_euler_deg": fa.coarse.euler_end_deg.tolist()}
