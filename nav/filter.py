"""Error-state Kalman filter algebra: prediction, gated Joseph-form update, covariance guards.

The navigation driver (:mod:`nav.navigate`) runs the filter closed loop: the strapdown
solution is the nominal trajectory, the filter estimates its errors
(:mod:`nav.error_model`), and after every update the estimates are fed back into the
strapdown state and the sensor/LDV compensation terms, and the error state is reset to
zero (Groves 2013, "Principles of GNSS, Inertial, and Multisensor Integrated Navigation
Systems", 2nd ed., sec. 14.1.1 "closed-loop correction").  What is here is the
frame-independent part: it works on any linear Gaussian model and is tested on synthetic
linear systems.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.special

from . import _kernels
from .error_model import N_FULL

__all__ = ["UpdateResult", "predict", "update", "update_reference", "guard_covariance",
           "guard_covariance_reference", "chi2_threshold",
           "GateCounter", "FilterTuning", "ErrorStateFilter", "correct_nominal"]


@dataclasses.dataclass(frozen=True)
class UpdateResult:
    """Outcome of one measurement update.

    Attributes
    ----------
    x, p : ndarray
        A-posteriori state (n,) and covariance (n, n) (unchanged if rejected).
    innovation : ndarray
        ``z - H x`` (m,).
    s : ndarray
        Innovation covariance (m, m).
    nis : float
        Normalised innovation squared ``nu^T S^-1 nu`` (chi-square, m dof).
    accepted : bool
        False if the gate rejected the measurement.
    """

    x: np.ndarray
    p: np.ndarray
    innovation: np.ndarray
    s: np.ndarray
    nis: float
    accepted: bool


def chi2_threshold(probability, dof):
    """Chi-square gate threshold: ``P(chi2_dof <= threshold) = probability``."""
    if not 0.0 < probability < 1.0:
        raise ValueError(f"gate probability must lie in (0, 1), got {probability!r}")
    # chdtri(k, q) is the inverse of the chi-square survival function (scipy.stats' chi2.ppf
    # without importing scipy.stats, which costs 0.8 s of every command's start-up)
    return float(scipy.special.chdtri(dof, 1.0 - probability))


def guard_covariance(p, *, floor=0.0):
    """Symmetrise ``p`` and keep its diagonal non-negative (returns a new array).

    Negative diagonal entries (round-off after many updates) are raised to ``floor``
    and their row and column zeroed, so the matrix stays usable by the gate and the
    smoother.  (numba kernel; plain twin :func:`guard_covariance_reference`.)
    """
    return _kernels.guard_covariance_kernel(_f64(p), float(floor))


def guard_covariance_reference(p, *, floor=0.0):
    """Plain NumPy twin of :func:`guard_covariance` (the kernel's test reference)."""
    p = 0.5 * (p + p.T)
    d = np.diagonal(p)
    bad = d < floor
    if np.any(bad):
        p[bad, :] = 0.0
        p[:, bad] = 0.0
        i = np.flatnonzero(bad)
        p[i, i] = floor
    return p


def predict(x, p, phi, q):
    """Kalman prediction ``x = Phi x``, ``P = Phi P Phi^T + Q`` (symmetrised).

    Parameters
    ----------
    x : ndarray, shape (n,)
    p, phi, q : ndarray, shape (n, n)

    Returns
    -------
    x, p : ndarray
    """
    x = phi @ x
    p = phi @ p @ phi.T + q
    return x, 0.5 * (p + p.T)


def update(x, p, z, h, r, *, gate=None):
    """Measurement update in Joseph form, optionally chi-square gated (numba kernel).

    Same parameters, result and algebra as :func:`update_reference` (its plain NumPy
    twin, which documents them); computed by ``nav._kernels.joseph_update_kernel``.
    """
    x_new, p_new, nu, s, nis, ok = _kernels.joseph_update_kernel(
        _f64(x, 1), _f64(p, 2), _f64(z, 1), _f64(h, 2), _f64(r, 2),
        -1.0 if gate is None else float(gate))
    if not ok:
        return UpdateResult(x, p, nu, s, float(nis), False)
    return UpdateResult(x_new, p_new, nu, s, float(nis), True)


def _f64(a, ndim=None):
    """``a`` as a C-contiguous float64 array (at least ``ndim``-D); no copy if it is one."""
    if not (type(a) is np.ndarray and a.dtype == np.float64 and a.flags.c_contiguous
            and (ndim is None or a.ndim == ndim)):
        a = np.ascontiguousarray(a, dtype=float)
        if ndim == 1:
            a = np.atleast_1d(a)
        elif ndim == 2:
            a = np.ascontiguousarray(np.atleast_2d(a))
    return a


def update_reference(x, p, z, h, r, *, gate=None):
    """Measurement update in Joseph form, optionally chi-square gated (plain NumPy).

    Parameters
    ----------
    x : ndarray, shape (n,)
        A-priori state.
    p : ndarray, shape (n, n)
        A-priori covariance.
    z : ndarray, shape (m,)
        Measurement (for an error-state filter: the measurement residual).
    h : ndarray, shape (m, n)
        Measurement matrix, ``z = H x + v``.
    r : ndarray, shape (m, m)
        Measurement noise covariance.
    gate : float, optional
        Reject the update if the normalised innovation squared exceeds this value
        (see :func:`chi2_threshold`).

    Returns
    -------
    UpdateResult

    Notes
    -----
    Joseph form ``P = (I - K H) P (I - K H)^T + K R K^T`` (Bucy & Joseph 1968; Groves
    2013, eq. 3.58) keeps P symmetric positive semi-definite for any gain; the result is
    symmetrised.
    """
    z = np.atleast_1d(np.asarray(z, dtype=float))
    h = np.atleast_2d(h)
    nu = z - h @ x
    ph = p @ h.T
    s = h @ ph + r
    s = 0.5 * (s + s.T)
    try:
        s_inv = np.linalg.inv(s)
    except np.linalg.LinAlgError:
        return UpdateResult(x, p, nu, s, float("inf"), False)
    nis = float(nu @ s_inv @ nu)
    if not (np.isfinite(nis) and nis >= 0.0 and np.all(np.diagonal(s) > 0)):
        return UpdateResult(x, p, nu, s, float("inf"), False)
    if gate is not None and nis > gate:
        return UpdateResult(x, p, nu, s, nis, False)
    k = ph @ s_inv
    x = x + k @ nu
    ikh = -k @ h
    ikh[np.diag_indices_from(ikh)] += 1.0
    p = ikh @ p @ ikh.T + k @ r @ k.T
    return UpdateResult(x, 0.5 * (p + p.T), nu, s, nis, True)


class GateCounter:
    """Counts of accepted and rejected updates and the NIS sum, per measurement kind.

    A small mutable tally owned by one filter run (state is real here).
    """

    def __init__(self):
        self._c = {}

    def add(self, kind, result):
        """Record an :class:`UpdateResult` of measurement kind ``kind``."""
        c = self._c.setdefault(kind, {"accepted": 0, "rejected": 0, "nis_sum": 0.0, "dof": 0})
        if result.accepted:
            c["accepted"] += 1
            c["nis_sum"] += result.nis
            c["dof"] += len(result.innovation)
        else:
            c["rejected"] += 1

    def summary(self):
        """Dict kind -> {accepted, rejected, mean_nis_per_dof}."""
        out = {}
        for k, c in self._c.items():
            out[k] = {"accepted": c["accepted"], "rejected": c["rejected"],
                      "mean_nis_per_dof": c["nis_sum"] / c["dof"] if c["dof"] else float("nan")}
        return out


# ------------------------------------------------------------------------------------------
# The closed-loop INS error-state filter
# ------------------------------------------------------------------------------------------
_DEG = np.pi / 180.0
_DEG_H = _DEG / 3600.0
_MG = 9.80665e-3


@dataclasses.dataclass(frozen=True)
class FilterTuning:
    """Sensor noise and initial uncertainties of the filter, in datasheet units.

    Attributes
    ----------
    arw_deg_rt_h : float
        Gyro angle random walk, deg/sqrt(h).
    vrw_mps_rt_h : float
        Accelerometer velocity random walk, m/s/sqrt(h).
    gyro_bias_deg_h : float
        Initial 1-sigma of the gyro drift states (turn-on bias), deg/h.
    gyro_bias_instability_deg_h, gyro_bias_tau_s : float
        Bias instability (deg/h) and its correlation time (s): drives the gyro drift
        random walk ``B sqrt(2 / tau)``.
    accel_bias_mg : float
        Initial 1-sigma of the accelerometer bias states, mg (1 mg = 9.80665e-3 m/s^2).
    accel_bias_instability_mg, accel_bias_tau_s : float
        Accelerometer bias instability (mg) and correlation time (s).
    ldv_scale_sigma : float
        Initial 1-sigma of the LDV scale error (dimensionless).
    ldv_yaw_sigma_deg, ldv_pitch_sigma_deg : float
        Initial 1-sigma of the LDV mount yaw and pitch, deg.
    ldv_scale_rw, ldv_angle_rw : float
        Random walks of the LDV scale error (1/sqrt(s)) and mount angles (rad/sqrt(s)).
    ldv_latency_sigma_s, ldv_latency_rw : float
        Initial 1-sigma of the LDV latency about the file's nominal ``latency_s`` (s) and
        its random walk (s/sqrt(s)); ``beam20`` layout only.
    veh_pitch_sigma_deg : float
        Initial 1-sigma of the pitch of the vehicle's direction of motion in b about zero
        (the spec's vehicle moves along body y), deg; ``beam20`` only.
    ldv_rel_pitch_sigma_deg : float or None
        Initial 1-sigma of the LDV's pitch relative to the direction of motion (``beam20``;
        None: the LDV pitch and the motion's pitch start independent, with
        ``ldv_pitch_sigma_deg`` and ``veh_pitch_sigma_deg``).  A single beam reads the scale
        and this relative pitch almost only as ``(1 + K)(1 + tan(theta) (p_L - p_v))``
        (vertical motion of the head separates them weakly), so with one beam the scale
        estimate keeps a sigma of about tan(theta) times this value unless it is set small
        (the user then asserts the LDV's nominal pitch relative to the motion, and the scale
        estimate becomes the apparent scale); a Janus pair reads
        ``1 +- tan(theta)(p_L - p_v)`` and separates the two.
    """

    arw_deg_rt_h: float = 0.001
    vrw_mps_rt_h: float = 0.003
    gyro_bias_deg_h: float = 0.01
    gyro_bias_instability_deg_h: float = 0.0005
    gyro_bias_tau_s: float = 3600.0
    accel_bias_mg: float = 0.5
    accel_bias_instability_mg: float = 0.005
    accel_bias_tau_s: float = 3600.0
    ldv_scale_sigma: float = 5e-3
    ldv_yaw_sigma_deg: float = 1.0
    ldv_pitch_sigma_deg: float = 1.0
    ldv_scale_rw: float = 1e-9
    ldv_angle_rw: float = 1e-9
    ldv_latency_sigma_s: float = 0.01
    ldv_latency_rw: float = 1e-7
    veh_pitch_sigma_deg: float = 1.0
    ldv_rel_pitch_sigma_deg: float | None = None

    def qc(self, layout):
        """Diagonal continuous process noise density of ``layout`` (see error_model)."""
        from .error_model import process_noise_density

        return process_noise_density(
            layout=layout, arw_radps_rthz=self.arw_deg_rt_h * _DEG / 60.0,
            vrw_mps_rthz=self.vrw_mps_rt_h / 60.0,
            gyro_bias_rw=self.gyro_bias_instability_deg_h * _DEG_H
            * np.sqrt(2.0 / self.gyro_bias_tau_s),
            accel_bias_rw=self.accel_bias_instability_mg * _MG
            * np.sqrt(2.0 / self.accel_bias_tau_s),
            ldv_scale_rw=self.ldv_scale_rw, ldv_angle_rw=self.ldv_angle_rw,
            ldv_latency_rw=self.ldv_latency_rw)

    def sensor_sigmas(self, layout):
        """Initial 1-sigma of the sensor and LDV states of ``layout`` (dict label -> sigma)."""
        d = {}
        for lab in ("eps_x", "eps_y", "eps_z"):
            d[lab] = self.gyro_bias_deg_h * _DEG_H
        for lab in ("nabla_x", "nabla_y", "nabla_z"):
            d[lab] = self.accel_bias_mg * _MG
        d["ldv_dK"] = self.ldv_scale_sigma
        d["ldv_dyaw"] = self.ldv_yaw_sigma_deg * _DEG
        d["ldv_dpitch"] = self.ldv_pitch_sigma_deg * _DEG
        d["ldv_dtau"] = self.ldv_latency_sigma_s
        d["veh_dpitch"] = self.veh_pitch_sigma_deg * _DEG
        return {k: v for k, v in d.items() if k in layout.labels}


class ErrorStateFilter:
    """Closed-loop error-state Kalman filter around the strapdown mechanization.

    The nominal trajectory is a :class:`nav.strapdown.NavState` integrated from the IMU
    increments compensated by the current sensor-bias estimates; the filter carries the
    error states of ``layout`` (:mod:`nav.error_model`) plus ``n_aux`` measurement
    accumulator states (the displacement-increment model of :mod:`nav.aiding`).
    After each update, :meth:`feedback` moves the estimates into the nominal state
    (attitude ``C = (I + [phi x]) C~`` as an exact rotation, ``v = v~ - dv``,
    ``L = L~ - dL``, ``lambda = lambda~ - dlambda``, ``h = h~ - dh``: Ying et al. 2017
    eqs. 6-7), into the bias compensation (``eps^ += deps``, ``nabla^ += dnabla``) and
    into the LDV parameters (``K = K~ - dK``, ``yaw = yaw~ - dyaw``: eq. 8), and resets
    the error state.  The state is mutable on purpose: one instance is one filter run.

    Parameters
    ----------
    layout : nav.error_model.StateLayout
    tuning : FilterTuning
    nav_state : nav.strapdown.NavState
        Initial nominal state.
    p0_sigma : dict
        Initial 1-sigma by state label (missing labels get 0).
    ldv_params : tuple of float
        Initial LDV scale error, mount yaw (rad) and mount pitch (rad), optionally followed
        by the latency (s) and the vehicle's motion pitch (rad).
    vertical : str
        Vertical channel of the strapdown ("hold", "damped" or "free").
    n_aux : int
        Number of accumulator states appended to the error state.
    """

    def __init__(self, layout, tuning, nav_state, p0_sigma, *, ldv_params=(0.0, 0.0, 0.0),
                 vertical="hold", n_aux=0):
        self.layout = layout
        self.tuning = tuning
        self.nav = nav_state
        self.vertical = vertical
        self.n_aux = int(n_aux)
        n = layout.n + self.n_aux
        self.x = np.zeros(n)
        sig = np.zeros(n)
        for i, lab in enumerate(layout.labels):
            sig[i] = p0_sigma.get(lab, 0.0)
        self.p = np.diag(sig**2)
        self.gyro_bias = np.zeros(3)
        self.accel_bias = np.zeros(3)
        lp = [float(v) for v in ldv_params] + [0.0, 0.0]
        self.ldv_scale, self.ldv_yaw, self.ldv_pitch, self.ldv_latency, self.veh_pitch = lp[:5]
        self._qc = tuning.qc(layout)
        self._keep = np.asarray(layout.keep, dtype=np.int64)
        self.last_f = np.zeros((layout.n, layout.n))

    @property
    def n(self):
        """Number of error states (without accumulators)."""
        return self.layout.n

    def integrate(self, imu_t, dtheta, dvel, dt):
        """Integrate a block of IMU samples (bias-compensated) into the nominal state.

        Parameters
        ----------
        imu_t : ndarray, shape (k,)
            End times of the samples (s), after ``self.nav.t``.
        dtheta, dvel : ndarray, shape (k, 3)
            Raw increments (rad, m/s); the bias estimates are removed here.
        dt : ndarray, shape (k,)
            Sample intervals (s).

        Returns
        -------
        hist : nav.strapdown.StrapdownHistory
            The strapdown history (every sample) of the block.
        dvel_c : ndarray, shape (k, 3)
            The compensated velocity increments (m/s).
        """
        from .strapdown import integrate

        dth = dtheta - dt[:, None] * self.gyro_bias
        dv = dvel - dt[:, None] * self.accel_bias
        self.nav, hist = integrate(self.nav, dth, dv, dt=dt, vertical=self.vertical)
        return hist, dv

    def propagate(self, lat, h, vel_n, mat_nb, f_n, dt, *, aux_h=None, total=True):
        """Propagate the error state and covariance over k consecutive sub-steps.

        Without accumulator states this runs ``nav._kernels.error_state_propagate_kernel``
        (F, Phi, Qd and the propagation in one compiled loop); its plain NumPy twin is
        :meth:`propagate_reference`, which documents the parameters.  ``total=False``
        skips the product of the sub-steps' Phi (returns None), for callers that do not
        keep it.
        """
        if self.n_aux:
            return self.propagate_reference(lat, h, vel_n, mat_nb, f_n, dt, aux_h=aux_h)
        lat = _f64(lat, 1)
        k = lat.shape[0]
        h = _f64(h if np.ndim(h) else np.full(k, float(h)), 1)
        dt = _f64(dt if np.ndim(dt) else np.full(k, float(dt)), 1)
        x, p, tot, f_last = _kernels.error_state_propagate_kernel(
            lat, h, _f64(np.reshape(vel_n, (k, 3))), _f64(np.reshape(mat_nb, (k, 3, 3))),
            _f64(np.reshape(f_n, (k, 3))), dt, self._qc, self._keep, self.x, self.p,
            bool(total))
        self.x, self.p, self.last_f = x, p, f_last
        return tot if total else None

    def propagate_reference(self, lat, h, vel_n, mat_nb, f_n, dt, *, aux_h=None):
        """Propagate the error state and covariance over k consecutive sub-steps (NumPy).

        Parameters
        ----------
        lat, h : ndarray, shape (k,)
            Nominal latitude (rad) and height (m) at the end of each sub-step.
        vel_n : ndarray, shape (k, 3)
            Nominal velocity (m/s).
        mat_nb : ndarray, shape (k, 3, 3)
            Nominal attitude.
        f_n : ndarray, shape (k, 3)
            Mean specific force in n over each sub-step (m/s^2).
        dt : ndarray, shape (k,)
            Sub-step lengths (s).
        aux_h : ndarray, shape (k, n_aux, n), optional
            Per sub-step, the sum of ``H_v(t_j) dt_j`` over the LDV frames in it (the
            accumulators' rate matrix); None: accumulators unchanged.

        Returns
        -------
        phi : ndarray, shape (n + n_aux, n + n_aux)
            Transition matrix over all k sub-steps.
        """
        from .error_model import discretize, system_matrix

        f_mat = system_matrix(lat, h, vel_n, mat_nb, f_n, layout=self.layout)
        self.last_f = f_mat[-1]
        phi, q = discretize(f_mat, self._qc, dt)
        k = len(dt)
        if self.n_aux:
            n, m = self.n, self.n_aux
            pa = np.zeros((k, n + m, n + m))
            pa[:, :n, :n] = phi
            pa[:, n:, n:] = np.eye(m)
            qa = np.zeros((k, n + m, n + m))
            qa[:, :n, :n] = q
            if aux_h is not None:
                pa[:, n:, :n] = aux_h @ phi
                hq = aux_h @ q
                qa[:, n:, :n] = hq
                qa[:, :n, n:] = np.swapaxes(hq, 1, 2)
                qa[:, n:, n:] = hq @ np.swapaxes(aux_h, 1, 2)
            phi, q = pa, qa
        x, p = self.x, self.p
        total = phi[0]
        for j in range(k):
            x = phi[j] @ x
            p = phi[j] @ p @ phi[j].T + q[j]
            if j:
                total = phi[j] @ total
        self.x, self.p = x, 0.5 * (p + p.T)
        return total

    def pad(self, h):
        """Extend a measurement matrix over the error states to the accumulators (zeros)."""
        if not self.n_aux:
            return h
        return np.hstack([h, np.zeros((h.shape[0], self.n_aux))])

    def update(self, z, h, r, *, gate=None):
        """Gated Joseph-form update (see :func:`update`); H over all states incl. aux."""
        res = update(self.x, self.p, z, h, r, gate=gate)
        if res.accepted:
            self.x, self.p = res.x, _kernels.guard_covariance_kernel(res.p, 0.0)
        return res

    def feedback(self):
        """Feed the error estimate back into the nominal state; returns the correction.

        Returns
        -------
        ndarray, shape (n + n_aux,)
            The error estimate removed (accumulator entries are reported but kept).
        """
        x = self.x
        nav = self.nav
        # correct_nominal for this one epoch (same arithmetic; the attitude in a kernel)
        lay = self.layout
        full = np.zeros(N_FULL)
        have = lay.full_index >= 0
        full[have] = x[lay.full_index[have]]
        q = _kernels.correct_attitude_kernel(full[0:3], np.asarray(nav.quat_nb, dtype=float))
        self.nav = nav.replace(quat_nb=q, vel_n=nav.vel_n - full[3:6],
                               lat=float(nav.lat - full[6]), lon=float(nav.lon - full[7]),
                               h=float(nav.h - full[8]))
        self.gyro_bias = self.gyro_bias + full[9:12]
        self.accel_bias = self.accel_bias + full[12:15]
        ldv = np.array(self.ldv_params) - full[15:20]
        (self.ldv_scale, self.ldv_yaw, self.ldv_pitch, self.ldv_latency,
         self.veh_pitch) = (float(v) for v in ldv)
        corr = x.copy()
        self.x = np.zeros_like(x)
        if self.n_aux:
            self.x[self.n:] = x[self.n:]
        return corr

    @property
    def ldv_params(self):
        """(scale error, mount yaw rad, mount pitch rad, latency s, vehicle motion pitch rad)."""
        return (self.ldv_scale, self.ldv_yaw, self.ldv_pitch, self.ldv_latency, self.veh_pitch)

    def reset_aux(self):
        """Zero the accumulator states and their covariance (start of a new interval)."""
        if self.n_aux:
            n = self.n
            self.x[n:] = 0.0
            self.p[n:, :] = 0.0
            self.p[:, n:] = 0.0

    def sigma(self, label):
        """1-sigma of error state ``label`` (NaN if not carried)."""
        i = self.layout.index(label)
        return float(np.sqrt(max(self.p[i, i], 0.0))) if i is not None else float("nan")



def correct_nominal(layout, dx, *, lat, lon, h, vel_n, quat_nb, gyro_bias, accel_bias, ldv):
    """Apply error estimates ``dx`` to nominal states (vectorised over epochs).

    Parameters
    ----------
    layout : nav.error_model.StateLayout
    dx : ndarray, shape (N, layout.n)
        Error estimates (computed minus true), in the layout's units.
    lat, lon, h : ndarray, shape (N,)
        Nominal position (rad, rad, m).
    vel_n : ndarray, shape (N, 3)
        Nominal ENU velocity (m/s).
    quat_nb : ndarray, shape (N, 4)
        Nominal attitude quaternion.
    gyro_bias, accel_bias : ndarray, shape (N, 3)
        Bias compensation in use (rad/s, m/s^2, body).
    ldv : ndarray, shape (N, 3) or (N, 5)
        LDV scale error, mount yaw and mount pitch (rad) in use (and latency, s, and the
        vehicle's motion pitch, rad).

    Returns
    -------
    dict
        The corrected arrays under the same names.  Attitude: ``C = (I + [phi x]) C~``
        applied as the exact rotation ``R(phi) C~`` (Ying et al. 2017, eq. 6), position
        ``L = L~ - dL`` etc. (eq. 7), biases ``eps^ + deps``, LDV ``K~ - dK`` (eq. 8).
    """
    from .rotations import quat_from_rotvec, quat_mul, quat_normalize

    dx = np.atleast_2d(dx)
    from .error_model import N_FULL

    full = np.zeros((dx.shape[0], N_FULL))
    have = layout.full_index >= 0
    full[:, have] = dx[:, layout.full_index[have]]
    phi = full[:, 0:3]
    q = quat_normalize(quat_mul(quat_from_rotvec(phi), quat_nb))
    pos = full[:, 6:9]
    return {"lat": lat - pos[:, 0], "lon": lon - pos[:, 1], "h": h - pos[:, 2],
            "vel_n": vel_n - full[:, 3:6], "quat_nb": q,
            "gyro_bias": gyro_bias + full[:, 9:12], "accel_bias": accel_bias + full[:, 12:15],
            "ldv": ldv - full[:, 15:15 + np.shape(ldv)[1]]}
