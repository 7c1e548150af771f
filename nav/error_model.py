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
    d_g   = [0, 0, -dg/dh dh - dg/dL dL]   (normal gravity's height and latitude gradients)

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

__all__ = ["StateLayout", "PAPER14", "EXTENDED18", "BEAM20", "LAYOUTS", "layout_for",
           "system_matrix", "discretize", "gravity_gradients", "process_noise_density",
           "FULL_LABELS", "N_FULL"]

#: labels of the full 18-state vector (the order of :func:`system_matrix` before selection)
FULL_LABELS = ("phi_E", "phi_N", "phi_U", "dv_E", "dv_N", "dv_U", "dL", "dlambda", "dh",
               "eps_x", "eps_y", "eps_z", "nabla_x", "nabla_y", "nabla_z",
               "ldv_dK", "ldv_dyaw", "ldv_dpitch", "ldv_dtau", "veh_dpitch")
#: number of full states
N_FULL = len(FULL_LABELS)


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

    def __post_init__(self):
        k = np.asarray(self.keep)
        object.__setattr__(self, "_labels", tuple(FULL_LABELS[i] for i in self.keep))
        object.__setattr__(self, "_pos", {lab: i for i, lab in enumerate(self._labels)})
        object.__setattr__(self, "sel_rows", k[:, None])
        object.__setattr__(self, "sel_cols", k[None, :])
        full = np.full(len(FULL_LABELS), -1)
        full[k] = np.arange(len(k))
        object.__setattr__(self, "full_index", full)

    @property
    def n(self):
        """Number of states."""
        return len(self.keep)

    @property
    def labels(self):
        """State labels in order."""
        return self._labels

    @property
    def vertical(self):
        """True if the vertical channel (dv_U, dh) is estimated."""
        return 5 in self.keep

    def index(self, label):
        """Position of state ``label`` in this layout, or None if not carried."""
        return self._pos.get(label)

    def indices(self, *labels):
        """Positions of the states ``labels`` that this layout carries (list of int)."""
        return [i for i in (self.index(x) for x in labels) if i is not None]


#: the paper's 14 states: phi (3), dv_E, dv_N, dL, dlambda, eps (3), nabla_x, nabla_y, dK, yaw
PAPER14 = StateLayout("paper14", (0, 1, 2, 3, 4, 6, 7, 9, 10, 11, 12, 13, 15, 16))
#: extended: + dv_U, dh, nabla_z and LDV mount pitch
EXTENDED18 = StateLayout("extended18", tuple(range(18)))
#: the beam model's states: extended18 + the LDV latency error ``ldv_dtau`` (s) and the pitch
#: of the vehicle's direction of motion in b ``veh_dpitch`` (rad, the frame of the
#: non-holonomic constraints; :mod:`nav.measurements`)
BEAM20 = StateLayout("beam20", tuple(range(20)))
#: all layouts by name
LAYOUTS = {lay.name: lay for lay in (PAPER14, EXTENDED18, BEAM20)}


def layout_for(name):
    """The :class:`StateLayout` called ``name`` ("paper14", "extended18" or "beam20")."""
    if name in LAYOUTS:
        return LAYOUTS[name]
    raise ValueError(f"unknown filter layout {name!r}; expected one of {sorted(LAYOUTS)}")


def system_matrix(lat, h, vel_n, mat_nb, f_n, *, layout=EXTENDED18):
    """Continuous-time error-state matrix F (the paper's eq. 5, generalised).

    Vectorised: with a leading axis of k epochs on every input, returns (k, n, n).

    Parameters
    ----------
    lat : float or ndarray (k,)
        Latitude (rad).
    h : float or ndarray (k,)
        Height (m).
    vel_n : array_like, shape (3,) or (k, 3)
        Velocity over the earth, ENU (m/s).
    mat_nb : array_like, shape (3, 3) or (k, 3, 3)
        Body-to-navigation DCM C_b^n.
    f_n : array_like, shape (3,) or (k, 3)
        Specific force in n (m/s^2), e.g. ``C_b^n dvel / dt``.
    layout : StateLayout
        States carried (default the full 18).

    Returns
    -------
    ndarray, shape (layout.n, layout.n) or (k, layout.n, layout.n)
        F such that ``dx/dt = F x`` (units: those of the states per second).
    """
    scalar = np.ndim(lat) == 0
    lat = np.atleast_1d(np.asarray(lat, dtype=float))
    k = lat.shape[0]
    h = np.broadcast_to(np.asarray(h, dtype=float), (k,))
    v = np.asarray(vel_n, dtype=float).reshape(k, 3)
    c = np.asarray(mat_nb, dtype=float).reshape(k, 3, 3)
    f = np.asarray(f_n, dtype=float).reshape(k, 3)
    ve, vn, vu = v[:, 0], v[:, 1], v[:, 2]
    r_m, r_n = radii(lat)
    rm, rn = r_m + h, r_n + h
    sl, cl = np.sin(lat), np.cos(lat)
    tl, secl = sl / cl, 1.0 / cl
    wie_n, wie_u = OMEGA_IE * cl, OMEGA_IE * sl
    wen_e, wen_n, wen_u = -vn / rm, ve / rn, ve * tl / rn
    # height gradient of normal gravity (positive feedback of the vertical channel)
    # (evaluated once per call: it varies by < 1e-6 relative over a block)
    dg_dh, dg_dl = gravity_gradients(float(lat[0]), float(h[0]))
    big = np.zeros((k, N_FULL, N_FULL))
    # --- attitude rows: -[w_in x] phi + d_omega_in - C eps
    wie = (0.0, wie_n, wie_u)
    w_in = (wen_e, wie_n + wen_n, wie_u + wen_u)
    _neg_skew_into(big, 0, 0, w_in)
    big[:, 0, 4] = -1.0 / rm
    big[:, 1, 3] = 1.0 / rn
    big[:, 2, 3] = tl / rn
    # d_omega_ie (dL) + d_omega_en (dL, dh)
    big[:, 1, 6] = -OMEGA_IE * sl
    big[:, 2, 6] = OMEGA_IE * cl + ve * secl**2 / rn
    big[:, 0, 8] = vn / rm**2
    big[:, 1, 8] = -ve / rn**2
    big[:, 2, 8] = -ve * tl / rn**2
    big[:, 0:3, 9:12] = -c
    # --- velocity rows
    # [f x] phi
    big[:, 3, 1], big[:, 3, 2] = -f[:, 2], f[:, 1]
    big[:, 4, 0], big[:, 4, 2] = f[:, 2], -f[:, 0]
    big[:, 5, 0], big[:, 5, 1] = -f[:, 1], f[:, 0]
    # -[(2 w_ie + w_en) x] dv  +  [v x] d_omega_en/d(dv) dv
    _neg_skew_into(big, 3, 3, (wen_e, 2 * wie[1] + wen_n, 2 * wie[2] + wen_u))
    den_dv = np.zeros((k, 3, 3))
    den_dv[:, 0, 1] = -1.0 / rm
    den_dv[:, 1, 0] = 1.0 / rn
    den_dv[:, 2, 0] = tl / rn
    vx = np.zeros((k, 3, 3))
    vx[:, 0, 1], vx[:, 0, 2] = -vu, vn
    vx[:, 1, 0], vx[:, 1, 2] = vu, -ve
    vx[:, 2, 0], vx[:, 2, 1] = -vn, ve
    big[:, 3:6, 3:6] += vx @ den_dv
    # [v x] (2 d_omega_ie + d_omega_en) w.r.t. position
    dp = np.zeros((k, 3, 3))
    dp[:, 1, 0] = -2.0 * OMEGA_IE * sl
    dp[:, 2, 0] = 2.0 * OMEGA_IE * cl + ve * secl**2 / rn
    dp[:, 0, 2] = vn / rm**2
    dp[:, 1, 2] = -ve / rn**2
    dp[:, 2, 2] = -ve * tl / rn**2
    big[:, 3:6, 6:9] = vx @ dp
    big[:, 5, 8] += dg_dh
    # latitude dependence of normal gravity (Somigliana)
    big[:, 5, 6] += dg_dl
    big[:, 3:6, 12:15] = c
    # --- position rows
    big[:, 6, 4] = 1.0 / rm
    big[:, 6, 8] = -vn / rm**2
    big[:, 7, 3] = secl / rn
    big[:, 7, 6] = ve * secl * tl / rn
    big[:, 7, 8] = -ve * secl / rn**2
    big[:, 8, 5] = 1.0
    if layout.n != N_FULL:
        big = big[:, layout.sel_rows, layout.sel_cols]
    return big[0] if scalar else big


def gravity_gradients(lat, h):
    """Height (1/s^2) and latitude (m/s^2/rad) gradients of normal gravity at one point, as
    the F of :func:`system_matrix` uses them (central differences over 1 m and 1e-6 rad;
    returns ``(-dg/dh, -dg/dL)``, the signs of F's vertical row)."""
    g = gravity(np.array([lat, lat, lat - 5e-7, lat + 5e-7]),
                np.array([h - 0.5, h + 0.5, h, h]))
    return float(g[0] - g[1]), float(g[2] - g[3]) / 1e-6


def _neg_skew_into(big, r, c, w):
    """big[:, r:r+3, c:c+3] = -[w x] for the components (wx, wy, wz) (arrays or floats)."""
    wx, wy, wz = w
    big[:, r, c + 1] = wz
    big[:, r, c + 2] = -wy
    big[:, r + 1, c] = -wz
    big[:, r + 1, c + 2] = wx
    big[:, r + 2, c] = wy
    big[:, r + 2, c + 1] = -wx


def process_noise_density(*, layout, arw_radps_rthz, vrw_mps_rthz, gyro_bias_rw, accel_bias_rw,
                          ldv_scale_rw=0.0, ldv_angle_rw=0.0, ldv_latency_rw=0.0):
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
        Random walks of the LDV scale error (1/sqrt(s)) and mount angles (rad/sqrt(s);
        also the vehicle's motion pitch).
    ldv_latency_rw : float
        Random walk of the LDV latency, s/sqrt(s).

    Returns
    -------
    ndarray, shape (layout.n,)
        Diagonal of Qc (state units^2 per second).  The attitude and velocity entries
        apply in n; isotropic sensor noise keeps its form under ``C_b^n``.
    """
    q = np.zeros(N_FULL)
    q[0:3] = arw_radps_rthz**2
    q[3:6] = vrw_mps_rthz**2
    q[9:12] = gyro_bias_rw**2
    q[12:15] = accel_bias_rw**2
    q[15] = ldv_scale_rw**2
    q[16:18] = ldv_angle_rw**2
    q[18] = ldv_latency_rw**2
    q[19] = ldv_angle_rw**2
    return q[np.asarray(layout.keep)]


def discretize(f_mat, qc_diag, dt):
    """Transition matrix and discrete process noise over ``dt`` (s).

    ``Phi = I + F dt + (F dt)^2 / 2`` (second-order Taylor series) and
    ``Q = Qc dt + (F Qc + Qc F^T) dt^2 / 2 + F Qc F^T dt^3 / 3`` (the power series of
    the exact integral to the terms that matter, Groves 2013, eqs. 3.34 and 3.46; the
    dt^3 term gives position states their integrated velocity noise).  Vectorised over
    a leading axis of ``f_mat`` (k, n, n) with ``dt`` of shape (k,).

    Returns
    -------
    phi, q : ndarray, shape (n, n) or (k, n, n)
    """
    n = f_mat.shape[-1]
    dt = np.asarray(dt, dtype=float)
    d = dt[..., None, None]
    fdt = f_mat * d
    phi = fdt + 0.5 * (fdt @ fdt)
    diag = np.arange(n)
    phi[..., diag, diag] += 1.0
    fq = f_mat * qc_diag                      # F Qc (Qc diagonal)
    qd = (0.5 * d * d) * (fq + np.swapaxes(fq, -1, -2)) \
        + (d**3 / 3.0) * (fq @ np.swapaxes(f_mat, -1, -2))
    qd[..., diag, diag] += qc_diag * d[..., 0]
    return phi, qd
