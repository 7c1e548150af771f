"""INS error-state dynamics in the ENU frame (phi-angle model) with LDV parameter states.

Error convention (computed minus true, as in the seed paper)
-------------------------------------------------------------
- Attitude: the computed DCM is ``C~ = (I - [phi x]) C`` so the correction is
  ``C = (I + [phi x]) C~`` (Ying et al., "Application of high-accuracy laser Doppler
  velocimeter in self-contained land navigation system", Chinese J. Lasers 44(12)
  1204003, 2017, eq. 6).  ``phi`` is the misalignment of the computed navigation frame
  ("phi-angle" model, in n).
- Velocity ``dv = v~ - v`` (m/s, ENU), position ``dL = L~ - L``, ``dlambda``
  (rad), ``dh`` (m) (paper eq. 7: ``L = L~ - dL``).
- Sensor errors in the body frame b (RFU): gyro drift ``eps`` (rad/s) with
  ``omega~_ib^b = omega_ib^b + eps`` and accelerometer bias ``nabla`` (m/s^2) with
  ``f~^b = f^b + nabla``.  The body frame is chosen (rather than n) because the biases
  are fixed to the sensor: a turning vehicle sees them rotate in n.  The paper's F
  (eq. 5) uses the same choice (its last column is ``-C_b^n``, its F24 the upper
  2x2 of ``C_b^n``).
- LDV: ``dK = K~ - K`` (estimated minus true scale error, dimensionless), mount yaw
  and pitch errors ``d_yaw = yaw~ - yaw`` (rad) (paper eq. 8).

Error equations (Yan Gongmin, "Strapdown Inertial Navigation Algorithm and Integrated
Navigation Principles", NWPU Press 2016, eqs. 4.2.31, 4.2.38, 4.2.40; equivalently
Titterton & Weston, "Strapdown Inertial Navigation Technology", 2nd ed. 2004, eqs.
12.6-12.12 in ENU, and Groves, "Principles of GNSS, Inertial, and Multisensor Integrated
Navigation Systems", 2nd ed. 2013, eqs. 14.64-14.71 with ``delta psi = -phi``)::

    phi'  = -[omega_in x] phi + d_omega_in - C eps
    dv'   =  [f^n x] phi - [(2 omega_ie + omega_en) x] dv
             + [v x] (2 d_omega_ie + d_omega_en) + C nabla + d_g
    dL'   =  dv_N / (R_M + h) - v_N dh / (R_M + h)^2
    dlam' =  dv_E sec L / (R_N + h) + v_E sec L tan L dL / (R_N + h)
             - v_E sec L dh / (R_N + h)^2
    dh'   =  dv_U
    d_g   = [0, 0, -dg/dh dh] ~ [0, 0, 2 g dh / R]   (normal gravity's height gradient)

with ``d_omega_ie = [0, -Omega sin L dL, Omega cos L dL]`` and ``d_omega_en`` the
differential of the transport rate.  The matrix is assembled from these block formulas
(so the paper's typeset F, whose F22/F23 carry typos, is not transcribed); the 14-state
variant is the 18-state one with the vertical channel (dv_U, dh, nabla_z, mount pitch)
removed, which is the paper's eq. 5 structure.  ``tests/test_error_model.py`` checks F
against finite differences of the nonlinear mechanization.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .earth import OMEGA_IE, gravity, radii

__all__ = ["StateLayout", "PAPER14", "EXTENDED18", "layout_for", "system_matrix",
           "discretize", "process_noise_density", "FULL_LABELS"]

#: labels of the full 18-state vector (the order of :func:`system_matrix` before selection)
FULL_LABELS = ("phi_E", "phi_N", "phi_U", "dv_E", "dv_N", "dv_U", "dL", "dlambda", "dh",
               "eps_x", "eps_y", "eps_z", "nabla_x", "nabla_y", "nabla_z",
               "ldv_dK", "ldv_dyaw", "ldv_dpitch")


@dataclasses.dataclass(frozen=True)
class StateLayout:
    """Which of the full 18 error states a filter carries, and where.

    Attributes
    ----------
    name : str
        ``"paper14"`` or ``"extended18"``.
    keep : tuple of int
        Indices into :data:`FULL_LABELS` of the states carried, in order.
    """

    name: str
    keep: tuple

    @property
    def n(self):
        """Number of states."""
        return len(self.keep)

    @property
    def labels(self):
        """State labels in order."""
        return tuple(FULL_LABELS[i] for i in self.keep)

    @property
    def vertical(self):
        """True if the vertical channel (dv_U, dh) is estimated."""
        return 5 in self.keep

    def index(self, label):
        """Position of state ``label`` in this layout, or None if not carried."""
        lab = self.labels
        return lab.index(label) if label in lab else None

    def indices(self, *labels):
        """Positions of the states ``labels`` that this layout carries (list of int)."""
        return [i for i in (self.index(x) for x in labels) if i is not None]


#: the paper's 14 states: phi (3), dv_E, dv_N, dL, dlambda, eps (3), nabla_x, nabla_y, dK, yaw
PAPER14 = StateLayout("paper14", (0, 1, 2, 3, 4, 6, 7, 9, 10, 11, 12, 13, 15, 16))
#: extended: + dv_U, dh, nabla_z and LDV mount pitch
EXTENDED18 = StateLayout("extended18", tuple(range(18)))


def layout_for(name):
    """The :class:`StateLayout` called ``name`` ("paper14" or "extended18")."""
    for lay in (PAPER14, EXTENDED18):
        if name == lay.name:
            return lay
    raise ValueError(f"unknown filter layout {name!r}; expected 'paper14' or 'extended18'")


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def system_matrix(lat, h, vel_n, mat_nb, f_n, *, layout=EXTENDED18):
    """Continuous-time error-state matrix F (the paper's eq. 5, generalised).

    Parameters
    ----------
    lat : float
        Latitude (rad).
    h : float
        Height (m).
    vel_n : array_like, shape (3,)
        Velocity over the earth, ENU (m/s).
    mat_nb : array_like, shape (3, 3)
        Body-to-navigation DCM C_b^n.
    f_n : array_like, shape (3,)
        Specific force in n (m/s^2), e.g. ``C_b^n dvel / dt``.
    layout : StateLayout
        States carried (default the full 18).

    Returns
    -------
    ndarray, shape (layout.n, layout.n)
        F such that ``dx/dt = F x`` (units: those of the states per second).
    """
    ve, vn, vu = float(vel_n[0]), float(vel_n[1]), float(vel_n[2])
    r_m, r_n = radii(lat)
    rm, rn = float(r_m) + h, float(r_n) + h
    sl, cl = np.sin(lat), np.cos(lat)
    tl, secl = sl / cl, 1.0 / cl
    w_ie = np.array([0.0, OMEGA_IE * cl, OMEGA_IE * sl])
    w_en = np.array([-vn / rm, ve / rn, ve * tl / rn])
    w_in = w_ie + w_en
    v = np.array([ve, vn, vu])
    c = np.asarray(mat_nb, dtype=float)
    # d_omega_ie and d_omega_en as linear maps of (dv, dpos=[dL, dlam, dh])
    die_dp = np.zeros((3, 3))
    die_dp[1, 0] = -OMEGA_IE * sl
    die_dp[2, 0] = OMEGA_IE * cl
    den_dv = np.array([[0.0, -1.0 / rm, 0.0], [1.0 / rn, 0.0, 0.0], [tl / rn, 0.0, 0.0]])
    den_dp = np.array([[0.0, 0.0, vn / rm**2],
                       [0.0, 0.0, -ve / rn**2],
                       [ve * secl**2 / rn, 0.0, -ve * tl / rn**2]])
    # height gradient of normal gravity (positive feedback of the vertical channel)
    dg_dh = float(gravity(lat, h - 0.5) - gravity(lat, h + 0.5))
    big = np.zeros((18, 18))
    a, vv, p, eg, ea = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 15)
    big[a, a] = -_skew(w_in)
    big[a, vv] = den_dv
    big[a, p] = die_dp + den_dp
    big[a, eg] = -c
    big[vv, a] = _skew(np.asarray(f_n, dtype=float))
    big[vv, vv] = -_skew(2.0 * w_ie + w_en) + _skew(v) @ den_dv
    big[vv, p] = _skew(v) @ (2.0 * die_dp + den_dp)
    big[5, 8] += dg_dh
    big[vv, ea] = c
    big[6, 4] = 1.0 / rm
    big[6, 8] = -vn / rm**2
    big[7, 3] = secl / rn
    big[7, 6] = ve * secl * tl / rn
    big[7, 8] = -ve * secl / rn**2
    big[8, 5] = 1.0
    k = np.asarray(layout.keep)
    return big[np.ix_(k, k)]


def process_noise_density(*, layout, arw_radps_rthz, vrw_mps_rthz, gyro_bias_rw, accel_bias_rw,
                          ldv_scale_rw=0.0, ldv_angle_rw=0.0):
    """Diagonal continuous-time process noise spectral density Qc.

    Parameters
    ----------
    layout : StateLayout
    arw_radps_rthz : float
        Angle random walk, rad/sqrt(s) (= deg/sqrt(h) * pi/180 / 60).
    vrw_mps_rthz : float
        Velocity random walk, m/s/sqrt(s) (= m/s/sqrt(h) / 60).
    gyro_bias_rw : float
        Gyro bias random walk, rad/s/sqrt(s): a bias instability ``B`` over a
        correlation time ``tau`` is modelled as ``B * sqrt(2 / tau)`` (first-order
        Gauss-Markov driving noise, with the decay neglected over a drive).
    accel_bias_rw : float
        Accelerometer bias random walk, m/s^2/sqrt(s).
    ldv_scale_rw, ldv_angle_rw : float
        Random walks of the LDV scale error (1/sqrt(s)) and mount angles (rad/sqrt(s)).

    Returns
    -------
    ndarray, shape (layout.n,)
        Diagonal of Qc (state units^2 per second).  The attitude and velocity entries
        apply in n; isotropic sensor noise keeps its form under ``C_b^n``.
    """
    q = np.zeros(18)
    q[0:3] = arw_radps_rthz**2
    q[3:6] = vrw_mps_rthz**2
    q[9:12] = gyro_bias_rw**2
    q[12:15] = accel_bias_rw**2
    q[15] = ldv_scale_rw**2
    q[16:18] = ldv_angle_rw**2
    return q[np.asarray(layout.keep)]


def discretize(f_mat, qc_diag, dt):
    """Transition matrix and discrete process noise over ``dt`` (s).

    ``Phi = I + F dt + (F dt)^2 / 2`` (second-order Taylor series) and the trapezoidal
    ``Q = (Phi Qc Phi^T + Qc) dt / 2`` (Groves 2013, eqs. 3.34 and 3.46).

    Returns
    -------
    phi, q : ndarray, shape (n, n)
    """
    n = f_mat.shape[0]
    fdt = f_mat * dt
    phi = np.eye(n) + fdt + 0.5 * (fdt @ fdt)
    fq = f_mat * qc_diag                      # F Qc (Qc diagonal)
    qd = (0.5 * dt * dt) * (fq + fq.T) + (dt**3 / 3.0) * (fq @ f_mat.T)
    qd[np.diag_indices(n)] += qc_diag * dt
    return phi, qd
