"""Strapdown inertial mechanization in the ENU navigation frame from IMU increments.

Algorithm (one step per IMU sample, interval ``dt_k`` ending at ``t_k``; ``dtheta_k``,
``dvel_k`` are the body-frame (RFU) angle and velocity increments over it):

1. Earth model at the start of the interval (WGS-84, :mod:`nav.earth`): radii R_M, R_N,
   normal gravity g(L, h), earth rate omega_ie^n, transport rate omega_en^n.
2. Attitude (quaternion q_nb = C_b^n):
   ``phi_k = dtheta_k + (1/12) dtheta_{k-1} x dtheta_k`` (two-sample coning correction),
   ``zeta_k = (omega_ie^n + omega_en^n) dt_k`` (n-frame rotation over the interval),
   ``q_k = q(-zeta_k) * q_{k-1} * q(phi_k)``.
   P. G. Savage, "Strapdown inertial navigation integration algorithm design part 1:
   attitude algorithms", J. Guidance Control Dyn. 21(1), 1998, eqs. 7, 11, 41 (the
   one-previous-sample coning algorithm, eq. 47 with a single subinterval).
3. Velocity:
   ``dv_sf^b = dvel_k + 1/2 dtheta_k x dvel_k`` (rotation compensation)
   ``+ 1/12 (dtheta_{k-1} x dvel_k + dvel_{k-1} x dtheta_k)`` (two-sample sculling),
   ``dv_sf^n = (I - 1/2 [zeta_k x]) C_b^n(k-1) dv_sf^b``,
   ``v_k = v_{k-1} + dv_sf^n + (g^n - (2 omega_ie^n + omega_en^n) x v_{k-1}) dt_k``.
   Savage, "... part 2: velocity and position algorithms", JGCD 21(2), 1998, eqs. 10,
   18, 56 (sculling), and Savage, "Strapdown Analytics", 2000, sec. 7.2; the same scheme
   in Yan Gongmin, "Strapdown Inertial Navigation Algorithm", NWPU Press 2016, eq. 4.1-32.
4. Position with the trapezoidal mean velocity:
   ``lat += v_N dt / (R_M + h)``, ``lon += v_E dt / ((R_N + h) cos lat)``, ``h += v_U dt``.

The vertical channel (``vertical=``)
------------------------------------
Free inertial height is unstable (time constant sqrt(R / 2g) ~ 570 s), so a pure-INS run
of hours needs a constraint.  Three choices:

``"hold"`` (default)
    ``v_U = 0`` and ``h = h_ref`` at every step (``h_ref`` defaults to the start height).
    The right choice for a land vehicle without an altimeter when height errors do not
    matter; horizontal channels are then unaffected by the vertical instability.
``"damped"``
    A second-order loop toward ``h_ref`` (like a baro-inertial loop with a constant
    reference): ``dv_U -= k2 (h - h_ref) dt``, ``dh = (v_U - k1 (h - h_ref)) dt`` with
    ``k1 = 2 / tau``, ``k2 = 1 / tau^2 + 2 g / R`` (critically damped, time constant
    ``tau = vertical_tau_s``, default 100 s); vertical velocity follows the specific force
    on short time scales (grades) while the height stays bounded.
    W. S. Widnall and P. K. Sinha, "Optimizing the gains of the baro-inertial vertical
    channel", JGCD 3(2), 1980.
``"free"``
    No constraint (for short runs, tests, and filters that aid the height).

The state carries the previous increments for the two-sample corrections, so a filter
can call :func:`integrate` block by block (e.g. 20 IMU samples between updates), apply
its corrections with :meth:`NavState.replace` and continue without loss of accuracy.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ldvsig.errors import InputError
from nav import _kernels, earth
from nav import rotations as rot

__all__ = ["NavState", "StrapdownHistory", "initial_state", "integrate",
           "integrate_reference", "velocity_increment_b", "VERTICAL_MODES"]

VERTICAL_MODES = {"free": _kernels.VERTICAL_FREE, "hold": _kernels.VERTICAL_HOLD,
                  "damped": _kernels.VERTICAL_DAMPED}


@dataclass(frozen=True, eq=False)
class NavState:
    """Strapdown state at time ``t``.

    Attributes
    ----------
    t : float
        Time (s).
    lat, lon : float
        Geodetic latitude and longitude (rad).
    h : float
        Height above the ellipsoid (m).
    vel_n : ndarray (3,)
        Velocity East, North, Up (m/s).
    quat_nb : ndarray (4,)
        Attitude quaternion of C_b^n, scalar first.
    dtheta_prev, dvel_prev : ndarray (3,)
        The last angle (rad) and velocity (m/s) increments, for the two-sample
        coning and sculling corrections (zeros at a cold start).
    h_ref : float
        Reference height (m) of the ``"hold"`` and ``"damped"`` vertical channels.
    """

    t: float
    lat: float
    lon: float
    h: float
    vel_n: np.ndarray
    quat_nb: np.ndarray
    dtheta_prev: np.ndarray
    dvel_prev: np.ndarray
    h_ref: float

    @property
    def mat_nb(self):
        """C_b^n (3, 3)."""
        return rot.quat_to_mat(self.quat_nb)

    @property
    def euler(self):
        """``[pitch, roll, heading]`` (rad)."""
        return rot.quat_nb_to_euler(self.quat_nb)

    @property
    def lla_deg(self):
        """``[lat_deg, lon_deg, h_m]``."""
        return np.array([np.degrees(self.lat), np.degrees(self.lon), self.h])

    def replace(self, **changes):
        """A copy with fields changed (e.g. after a filter's feedback correction)."""
        return dataclasses.replace(self, **changes)

    def packed(self):
        """The state as the kernel's packed float64 vector (length 18)."""
        s = np.empty(_kernels.STATE_LEN)
        s[0] = self.t
        s[1] = self.lat
        s[2] = self.lon
        s[3] = self.h
        s[4:7] = self.vel_n
        s[7:11] = self.quat_nb
        s[11:14] = self.dtheta_prev
        s[14:17] = self.dvel_prev
        s[17] = self.h_ref
        return s

    @classmethod
    def from_packed(cls, s):
        """Inverse of :meth:`packed`."""
        s = np.array(s, dtype=float)  # own copy; the fields are views of it
        return cls(float(s[0]), float(s[1]), float(s[2]), float(s[3]), s[4:7], s[7:11],
                   s[11:14], s[14:17], float(s[17]))


def initial_state(*, lat, lon, h, t=0.0, vel_n=(0.0, 0.0, 0.0), mat_nb=None, quat_nb=None,
                  euler=None, dtheta_prev=None, dvel_prev=None, h_ref=None):
    """Make a :class:`NavState`.

    Parameters
    ----------
    lat, lon : float
        Latitude and longitude (rad).
    h : float
        Height (m).
    t : float
        Time of the state (s).
    vel_n : array_like (3,)
        ENU velocity (m/s).
    mat_nb, quat_nb, euler : optional
        Attitude as C_b^n, quaternion, or ``[pitch, roll, heading]`` (rad); exactly one.
    dtheta_prev, dvel_prev : array_like (3,), optional
        Increments of the sample before ``t`` (default zeros).
    h_ref : float, optional
        Reference height of the vertical channel (default ``h``).
    """
    given = [x is not None for x in (mat_nb, quat_nb, euler)]
    if sum(given) != 1:
        raise InputError("give exactly one of mat_nb, quat_nb, euler", field="attitude")
    if euler is not None:
        e = np.asarray(euler, dtype=float)
        q = rot.euler_to_quat_nb(e[0], e[1], e[2])
    elif mat_nb is not None:
        q = rot.mat_to_quat(np.asarray(mat_nb, dtype=float))
    else:
        q = rot.quat_normalize(np.asarray(quat_nb, dtype=float))
    z = np.zeros(3)
    return NavState(float(t), float(lat), float(lon), float(h),
                    np.array(vel_n, dtype=float).reshape(3), np.asarray(q, float).reshape(4),
                    z.copy() if dtheta_prev is None else np.array(dtheta_prev, float).reshape(3),
                    z.copy() if dvel_prev is None else np.array(dvel_prev, float).reshape(3),
                    float(h if h_ref is None else h_ref))


@dataclass(frozen=True, eq=False)
class StrapdownHistory:
    """Output of :func:`integrate` besides the final state.

    Attributes
    ----------
    t : ndarray (m,)
        Times of the history rows (s): every ``decimate``-th step.
    lat, lon, h : ndarray (m,)
        Position (rad, rad, m).
    vel_n : ndarray (m, 3)
        ENU velocity (m/s).
    quat_nb : ndarray (m, 4)
        Attitude quaternion.
    f_n_mean : ndarray (3,)
        Mean specific force in n over the block (m/s^2): sum of dv_sf^n over the summed
        dt (what a filter's F matrix needs).
    omega_ib_b_mean, f_b_mean : ndarray (3,)
        Mean body angular rate (rad/s) and specific force (m/s^2) over the block.
    duration_s : float
        Summed dt of the block (s).
    """

    t: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    h: np.ndarray
    vel_n: np.ndarray
    quat_nb: np.ndarray
    f_n_mean: np.ndarray
    omega_ib_b_mean: np.ndarray
    f_b_mean: np.ndarray
    duration_s: float

    @property
    def lla_deg(self):
        """(m, 3) latitude (deg), longitude (deg), height (m)."""
        return np.column_stack([np.degrees(self.lat), np.degrees(self.lon), self.h])

    @property
    def euler(self):
        """(m, 3) pitch, roll, heading (rad)."""
        return rot.quat_nb_to_euler(self.quat_nb)


def _vertical_gains(vertical, tau_s, lat, h):
    if vertical not in VERTICAL_MODES:
        raise InputError("unknown vertical channel mode; use free, hold or damped",
                         field="vertical", value=vertical)
    if vertical != "damped":
        return VERTICAL_MODES[vertical], 0.0, 0.0
    if not tau_s > 0:
        raise InputError("vertical damping time constant must be > 0",
                         field="vertical_tau_s", value=tau_s)
    r_m, r_n = earth.radii(lat)
    ws2 = 2.0 * float(earth.gravity(lat, h)) / float(np.sqrt(r_m * r_n) + h)
    return VERTICAL_MODES[vertical], 2.0 / tau_s, 1.0 / tau_s**2 + ws2


def _prepare(state, dtheta, dvel, dt, t):
    dtheta = np.ascontiguousarray(dtheta, dtype=float)
    dvel = np.ascontiguousarray(dvel, dtype=float)
    if dtheta.ndim != 2 or dtheta.shape[1] != 3 or dvel.shape != dtheta.shape:
        raise InputError("dtheta and dvel must both have shape (n, 3)", field="dtheta/dvel",
                         value=(dtheta.shape, dvel.shape))
    n = dtheta.shape[0]
    if (dt is None) == (t is None):
        raise InputError("give exactly one of dt (interval) and t (sample end times)",
                         field="dt")
    if t is not None:
        t = np.asarray(t, dtype=float)
        if t.shape != (n,):
            raise InputError(f"t must have shape ({n},)", field="t", value=t.shape)
        dts = np.diff(t, prepend=state.t)
    elif isinstance(dt, (float, int)):
        if not dt > 0:
            raise InputError("IMU interval must be positive", field="dt", value=dt)
        return dtheta, dvel, np.full(n, float(dt))
    else:
        dts = np.asarray(dt, dtype=float)
        dts = np.full(n, float(dts)) if dts.ndim == 0 else np.ascontiguousarray(dts)
        if dts.shape != (n,):
            raise InputError(f"dt must be a scalar or have shape ({n},)", field="dt",
                             value=dts.shape)
    if n and not np.all(dts > 0):
        i = int(np.argmin(dts))
        raise InputError("IMU intervals must be positive", field="dt", value=(i, dts[i]))
    return dtheta, dvel, dts


def _history(h, sums):
    dur = float(sums[9])
    m = sums[:9] * (1.0 / dur if dur > 0 else 0.0)
    return StrapdownHistory(h[:, 0], h[:, 1], h[:, 2], h[:, 3], h[:, 4:7], h[:, 7:11],
                            m[0:3], m[3:6], m[6:9], dur)


def velocity_increment_b(dtheta_prev, dtheta, dvel_prev, dvel, *, sculling=True):
    """Specific-force velocity increment in the body frame at the start of the interval.

    ``dv_sf^b = dvel + 1/2 dtheta x dvel + 1/12 (dtheta_prev x dvel + dvel_prev x dtheta)``
    (rotation compensation and two-sample sculling; Savage, JGCD 21(2), 1998, eqs. 18, 56).
    Vectorised over (..., 3); the reference of the kernel's inlined formula.
    """
    dtheta = np.asarray(dtheta, dtype=float)
    dvel = np.asarray(dvel, dtype=float)
    out = dvel + 0.5 * np.cross(dtheta, dvel)
    if sculling:
        out = out + (np.cross(dtheta_prev, dvel) + np.cross(dvel_prev, dtheta)) / 12.0
    return out


def integrate(state, dtheta, dvel, dt=None, *, t=None, vertical="hold", vertical_tau_s=100.0,
              coning=True, sculling=True, decimate=1):
    """Integrate the strapdown equations over a block of IMU samples (numba kernel).

    Parameters
    ----------
    state : NavState
        State at the start of the block (at ``state.t``).
    dtheta, dvel : array_like (n, 3)
        Body angle (rad) and velocity (m/s) increments.
    dt : float or array_like (n,), optional
        Sample intervals (s).  Alternatively ``t``.
    t : array_like (n,), optional
        End time of each sample interval (s); ``dt = diff(t, prepend=state.t)``.
    vertical : {"hold", "damped", "free"}
        Vertical channel (see the module docstring).
    vertical_tau_s : float
        Time constant of the ``"damped"`` loop (s).
    coning, sculling : bool
        Apply the two-sample coning / sculling corrections (for tests and benchmarks).
    decimate : int
        Keep every ``decimate``-th step in the history (0: no history).

    Returns
    -------
    state : NavState
        State at the end of the block.
    history : StrapdownHistory
        Decimated per-step history and block means.
    """
    dtheta, dvel, dts = _prepare(state, dtheta, dvel, dt, t)
    vmode, k1, k2 = _vertical_gains(vertical, vertical_tau_s, state.lat, state.h_ref)
    out, hist, sums = _kernels.strapdown_kernel(state.packed(), dtheta, dvel, dts, vmode,
                                                k1, k2, bool(coning), bool(sculling),
                                                int(decimate))
    # ``out`` is a fresh array owned by this call: the state's fields can be views of it
    return NavState(float(out[0]), float(out[1]), float(out[2]), float(out[3]), out[4:7],
                    out[7:11], out[11:14], out[14:17], float(out[17])), _history(hist, sums)


def integrate_reference(state, dtheta, dvel, dt=None, *, t=None, vertical="hold",
                        vertical_tau_s=100.0, coning=True, sculling=True, decimate=1):
    """Plain NumPy reference of :func:`integrate` (same algorithm, DCM form; slow).

    Uses :mod:`nav.earth` and :mod:`nav.rotations` instead of inlined formulas, and a
    DCM attitude update ``C_k = R(-zeta) C_{k-1} R(phi)`` instead of quaternions.
    """
    dtheta, dvel, dts = _prepare(state, dtheta, dvel, dt, t)
    vmode, k1, k2 = _vertical_gains(vertical, vertical_tau_s, state.lat, state.h_ref)
    c_con = 1.0 / 12.0 if coning else 0.0
    tt, lat, lon, h = state.t, state.lat, state.lon, state.h
    v = state.vel_n.copy()
    c_nb = rot.quat_to_mat(state.quat_nb)
    tp, vp = state.dtheta_prev.copy(), state.dvel_prev.copy()
    rows = []
    s_fn = np.zeros(3)
    s_th = np.zeros(3)
    s_dv = np.zeros(3)
    s_dt = 0.0
    for k in range(dtheta.shape[0]):
        d = dts[k]
        th, dv = dtheta[k], dvel[k]
        r_m, r_n = earth.radii(lat)
        w_ie = earth.omega_ie_n(lat)
        w_en = earth.omega_en_n(lat, h, v)
        zeta = (w_ie + w_en) * d
        g_n = earth.gravity_n(lat, h)
        phi = th + c_con * np.cross(tp, th)
        dvb = velocity_increment_b(tp, th, vp, dv, sculling=sculling)
        dvn = c_nb @ dvb
        dvn = dvn - 0.5 * np.cross(zeta, dvn)
        v1 = v + dvn + (g_n - np.cross(2.0 * w_ie + w_en, v)) * d
        dh = h - state.h_ref
        if vmode == _kernels.VERTICAL_HOLD:
            v1[2] = 0.0
        elif vmode == _kernels.VERTICAL_DAMPED:
            v1[2] -= k2 * dh * d
        vm = 0.5 * (v + v1)
        lat1 = lat + vm[1] * d / (r_m + h)
        lon1 = lon + vm[0] * d / ((r_n + h) * np.cos(lat))
        if vmode == _kernels.VERTICAL_HOLD:
            h1 = state.h_ref
        elif vmode == _kernels.VERTICAL_DAMPED:
            h1 = h + (vm[2] - k1 * dh) * d
        else:
            h1 = h + vm[2] * d
        c_nb = rot.rotvec_to_mat(-zeta) @ c_nb @ rot.rotvec_to_mat(phi)
        lat, lon, h, v = lat1, lon1, h1, v1
        tt += d
        tp, vp = th.copy(), dv.copy()
        s_fn += dvn
        s_th += th
        s_dv += dv
        s_dt += d
        if decimate > 0 and (k + 1) % decimate == 0:
            rows.append(np.concatenate([[tt, lat, lon, h], v, rot.mat_to_quat(c_nb)]))
    c_nb = rot.orthonormalize(c_nb)
    q = rot.mat_to_quat(c_nb)
    final = NavState(float(tt), float(lat), float(lon), float(h), v, q, tp, vp, state.h_ref)
    hist = np.array(rows).reshape(-1, _kernels.HIST_LEN)
    sums = np.concatenate([s_fn, s_th, s_dv, [s_dt]])
    return final, _history(hist, sums)
