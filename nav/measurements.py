"""Measurement objects of the ``beam20`` filter: LDV beam, Janus pair, NHC, ZUPT, GNSS.

Each aiding source is one object with ``measure(ctx)`` returning a :class:`Measurement`
(residual ``z``, matrix ``H`` over the layout's error states, noise ``R``) or None, so the
run loop of :mod:`nav.navigate` applies every source the same way (gate, update, count) and
does not grow per sensor.  Conventions: :mod:`nav.error_model` (errors are computed minus
true; ``z`` is the predicted measurement minus the measured one, ``z = H x + v``).

LDV beam (``shared/spec/formats.md``, "LDV beam and reading")
--------------------------------------------------------------
A beam at angle theta in the LDV's forward-down plane reports the forward-positive speed

    s = (1 + K) g . v_L,   g = u - tan(theta) w  (forward beam),  u + tan(theta) w  (aft)
    v_L = C^T v^n + omega_eb^b x r

with u, w the LDV's forward and up axes for mount yaw y and pitch p, r the lever arm from
the IMU to the head, and the frame tagged t measuring the interval centred on
``t - latency``.  The prediction uses the INS's own velocity (all three components, so
grades and suspension heave enter with gain tan(theta) exactly as they do in the LDV) at
the frame's effective time ``t - tau~``.  Linearised (``C~ = (I - [phi x]) C``,
``omega~ = omega + eps``, ``a = (1 + K~) C~ g``)::

    z = a . dv - (a x v~) . phi - (1 + K~) (g x r) . eps + (g . v_L) dK
        + (1 + K~) (dg/dy . v_L) dy + (1 + K~) (dg/dp . v_L) dp - (ds/dt) dtau + noise

The epoch's residual is the mean over its frames; it is referred to the epoch end as the
velocity update of :mod:`nav.navigate` is (exact for the attitude coupling of the velocity
error, first order for the rest).  Because the vehicle moves along its own forward axis and
not along the LDV's, a mount pitch p reads as an apparent scale ``tan(theta) p``: with one
beam only ``(1 + K)(1 + tan(theta)(p - p_v))`` is observable (p_v: pitch of the motion in
b); a Janus pair reads ``1 +- tan(theta)(p - p_v)`` and separates them.

Mount yaw enters a beam only as cos(y) (second order): the filter's ``ldv_dyaw`` is the yaw
of the direction of motion in b (the frame of the non-holonomic constraints), taken as the
LDV's own yaw; in files where the vehicle moves along the LDV axis (all files before the
beam model) the two are equal.

Non-holonomic constraints (NHC)
-------------------------------
A car does not slide sideways or leave the road: in its motion frame (b turned by the yaw
``ldv_dyaw`` and pitch ``veh_dpitch``, ``C_bv = R(yaw, pitch)`` as the spec's mount formula)
the lateral and vertical components of the velocity are zero up to slip and suspension
motion (G. Dissanayake et al., "The aiding of a low-cost strapdown inertial measurement
unit using vehicle model constraints for land vehicle applications", IEEE Trans. Robotics
and Automation 17(5), 2001; Groves 2013, sec. 16.3).  The epoch mean of
``e . C_bv^T C~^T v~`` over the IMU samples is the residual, with the 1-sigma of slip and
heave over an epoch as noise.

GNSS position
-------------
``z = p~ + C~ l - p_gnss`` in metres ENU for the antenna lever arm l, with a chi-square
gate (outliers) and the receiver's sigma.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from . import _kernels
from . import rotations as rot
from .earth import OMEGA_IE, radii
from .error_model import FULL_LABELS

__all__ = ["Measurement", "EpochContext", "beam_vector", "beam_reading", "LdvBeam",
           "JanusPair", "Nhc", "Zupt", "GnssPosition", "refer_to_epoch_end",
           "refer_to_epoch_end_reference"]


@dataclasses.dataclass(frozen=True)
class Measurement:
    """One measurement: residual (m,), H (m, n), R (m, m), and its kind label."""

    z: np.ndarray
    h: np.ndarray
    r: np.ndarray
    kind: str


@dataclasses.dataclass
class EpochContext:
    """What a measurement object needs of one epoch (built by the run loop).

    Attributes
    ----------
    t_a, t_b : float
        Epoch start and end, s.
    th : ndarray (k+1,)
        Strapdown history times (the epoch start, then every IMU sample), s.
    vh : ndarray (k+1, 3)
        INS velocity, ENU m/s, at ``th``.
    qh : ndarray (k+1, 4)
        INS attitude quaternions at ``th``.
    omega_b : ndarray (k+1, 3)
        Bias-compensated body rate over the earth ``omega_eb^b`` (rad/s) of the sample
        ending at each ``th`` (row 0 repeats row 1).
    filt : nav.filter.ErrorStateFilter
        The filter (its LDV parameters, layout, last F, nominal state at t_b).
    g_mps2 : float
        Local gravity, m/s^2.
    vertical_aided : bool
        False when the strapdown's vertical channel is held or damped: the vertical
        velocity used by the predictions is then the one of motion along the vehicle's
        forward axis, and the vertical error states get no measurement columns.
    """

    t_a: float
    t_b: float
    th: np.ndarray
    vh: np.ndarray
    qh: np.ndarray
    omega_b: np.ndarray
    filt: object
    g_mps2: float
    vertical_aided: bool = True

    def state_at(self, tq):
        """INS velocity (m, 3), DCM C_b^n (m, 3, 3) and body rate (m, 3) at times ``tq``."""
        th = self.th
        i = np.clip(np.searchsorted(th, tq, side="left"), 1, len(th) - 1)
        w = ((tq - th[i - 1]) / np.maximum(th[i] - th[i - 1], 1e-12))[:, None]
        v = self.vh[i - 1] * (1.0 - w) + self.vh[i] * w
        q = self.qh[i - 1] * (1.0 - w) + self.qh[i] * w
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        return v, rot.quat_to_mat(q), self.omega_b[i]


def beam_vector(yaw, pitch, beam_angle_rad, beam="forward"):
    """g = u -+ tan(theta) w of a beam and its derivatives w.r.t. yaw and pitch (rad).

    Returns
    -------
    g, dg_dyaw, dg_dpitch : ndarray (3,)
        The reading of a head velocity v_L is ``(1 + K) g . v_L`` (forward-positive).
    """
    sy, cy, sp, cp = math.sin(yaw), math.cos(yaw), math.sin(pitch), math.cos(pitch)
    u = np.array([sy * cp, cy * cp, sp])
    w = np.array([-sy * sp, -cy * sp, cp])
    du_y, du_p = np.array([cy * cp, -sy * cp, 0.0]), np.array([-sy * sp, -cy * sp, cp])
    dw_y, dw_p = np.array([-cy * sp, sy * sp, 0.0]), np.array([-sy * cp, -cy * cp, -sp])
    k = math.tan(beam_angle_rad) * (-1.0 if beam == "forward" else 1.0)
    return u + k * w, du_y + k * dw_y, du_p + k * dw_p


def beam_reading(vel_b, omega_b, *, lever_arm_m, scale_error, yaw, pitch, beam_angle_rad,
                 beam="forward"):
    """The spec's LDV reading of body velocities: ``(1 + K) g . (v_b + omega x r)``, m/s.

    Parameters
    ----------
    vel_b, omega_b : ndarray (m, 3)
        Body-frame velocity at the IMU (m/s) and rate over the earth (rad/s).
    lever_arm_m : array_like (3,)
    scale_error, yaw, pitch, beam_angle_rad : float
    beam : {"forward", "aft"}
    """
    g, _, _ = beam_vector(yaw, pitch, beam_angle_rad, beam)
    v_l = np.asarray(vel_b) + _cross(omega_b, np.asarray(lever_arm_m, dtype=float))
    return (1.0 + scale_error) * (v_l @ g)


def _cross(a, b):
    """Row-wise cross product of (..., 3) arrays (np.cross is slow for small stacks)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    a, b = np.broadcast_arrays(a, b)
    out = np.empty(a.shape)
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def refer_to_epoch_end(ctx, h_mean, a_mean, t_mean, v_mean):
    """Refer a window-mean H (rows over the layout) to the epoch end (numba kernel
    ``nav._kernels.refer_kernel``; the plain twin :func:`refer_to_epoch_end_reference`
    documents the algebra)."""
    f = ctx.filt
    lay = f.layout
    lag = float(ctx.t_b - t_mean)
    dvw = np.array(ctx.vh[-1] - v_mean, dtype=float)
    dvw[2] += ctx.g_mps2 * lag
    ia = lay.full_index[0:3]
    ia = ia[ia >= 0]
    iv = lay.full_index[3:6]
    iv = iv[iv >= 0]
    return _kernels.refer_kernel(np.ascontiguousarray(h_mean, dtype=float),
                        np.ascontiguousarray(a_mean, dtype=float), dvw, lag,
                        np.ascontiguousarray(f.last_f, dtype=float), ia, iv)


def refer_to_epoch_end_reference(ctx, h_mean, a_mean, t_mean, v_mean):
    """Refer a window-mean H (rows over the layout) to the epoch end (plain NumPy).

    ``x(t) = (I - F~ (t_b - t)) x(t_b)`` with F~ the last transition's F without its
    [f x] block, and the exact attitude coupling of the velocity error
    ``dv(t) = dv(t_b) - [dV x] phi`` with ``dV`` the specific-force velocity change from t
    to t_b (the INS velocity change minus gravity's part); ``a_mean`` (rows, 3) are the dv
    coefficients of the rows.
    """
    f = ctx.filt
    lay = f.layout
    lag = float(ctx.t_b - t_mean)
    dvw = ctx.vh[-1] - v_mean
    dvw = np.array(dvw, dtype=float)
    dvw[2] += ctx.g_mps2 * lag
    ia = lay.indices("phi_E", "phi_N", "phi_U")
    iv = lay.indices("dv_E", "dv_N", "dv_U")
    h = h_mean.copy()
    h[:, ia] -= _cross(a_mean, dvw[None, :])[:, :len(ia)]
    f_mod = f.last_f.copy()
    f_mod[np.ix_(iv, ia)] = 0.0
    return h - lag * (h @ f_mod)


#: columns (positions in FULL_LABELS) of the coefficients of
#: ``nav._kernels.beam_window_kernel``
_BEAM_COLS = np.array([FULL_LABELS.index(x) for x in (
    "dv_E", "dv_N", "dv_U", "phi_E", "phi_N", "phi_U", "eps_x", "eps_y", "eps_z", "ldv_dK",
    "ldv_dyaw", "ldv_dpitch", "ldv_dtau")])
#: columns of the coefficients of ``nav._kernels.nhc_window_kernel``
_NHC_COLS = np.array([FULL_LABELS.index(x) for x in (
    "dv_E", "dv_N", "dv_U", "phi_E", "phi_N", "phi_U", "ldv_dyaw", "veh_dpitch")])
#: full states without measurement columns when the vertical channel is held or damped
_HELD_VERTICAL = np.array([FULL_LABELS.index(x) for x in ("dv_U", "dh", "nabla_z")])
_NONE = np.zeros(0, dtype=np.int64)


def _place(h_row_full, lay, cols):
    """Put named coefficient arrays into the (m, n) matrix of layout ``lay``."""
    for labs, val in cols:
        idx = [lay.index(x) for x in labs]
        for k, i in enumerate(idx):
            if i is not None:
                h_row_full[:, i] = val[:, k] if np.ndim(val) == 2 else val
    return h_row_full


class LdvBeam:
    """One LDV beam: spec beam model with lever arm, latency, scale and mount pitch.

    Parameters
    ----------
    t, speed, sigma : ndarray (m,)
        Valid frame time tags (s), readings (m/s) and per-frame 1-sigma (m/s).
    beam_angle_deg : float
        theta.
    beam : {"forward", "aft"}
    lever_arm_m : array_like (3,)
        IMU to the head, body RFU, m.
    model_psd : float
        Spectral density of unmodelled reading noise ((m/s)^2 s, e.g. unresolved vibration):
        adds ``model_psd / window`` to the epoch mean's variance.
    model_psd_rel : float
        Relative spectral density (s) of reading noise proportional to the speed, coloured
        over times longer than a frame (speckle and surface texture: a Gauss-Markov fraction
        sigma_c of the reading with correlation time tau_c has the low-frequency density
        ``2 sigma_c^2 tau_c``; ``ldv allan`` reads it as ``(N / v)^2`` at averaging times
        beyond tau_c, N the slope -1/2 coefficient, minus the frames' own white part):
        adds ``model_psd_rel * mean(s^2) / window``.  Treating such noise as white with its
        low-frequency density is what keeps the slowly-observed scale error consistent: its
        information comes from speed changes over minutes, where the coloured noise is
        white with that density (per beam; the beams' speckle is independent).
    min_frames : int
        Fewest frames over an epoch to make a measurement.
    """

    def __init__(self, t, speed, sigma, *, beam_angle_deg, beam="forward", lever_arm_m=(0, 0, 0),
                 model_psd=1e-6, model_psd_rel=0.0, min_frames=3):
        self.t = np.asarray(t, dtype=float)
        self.speed = np.asarray(speed, dtype=float)
        self.sigma = np.asarray(sigma, dtype=float)
        self.theta = math.radians(float(beam_angle_deg))
        self.beam = beam
        self.lever = np.asarray(lever_arm_m, dtype=float).reshape(3)
        self.model_psd = float(model_psd)
        self.model_psd_rel = float(model_psd_rel)
        self.min_frames = int(min_frames)
        self.kind = "ldv_" + beam
        self.dt = float(np.median(np.diff(self.t))) if len(self.t) > 1 else 0.02

    def frames_in(self, ctx):
        """Index range of the frames whose effective time lies in the epoch.

        The first index whose ``t - tau`` exceeds ``t_a`` (``t_b``): searched on ``t`` at
        ``t_a + tau`` and moved to the exact predicate (``t - tau`` is monotone in ``t``),
        which equals ``searchsorted(t - tau, ..., side="right")`` without forming
        ``t - tau`` for the whole track every epoch.
        """
        tau = ctx.filt.ldv_latency
        t = self.t
        n = len(t)
        out = []
        for tq in (ctx.t_a, ctx.t_b):
            j = int(np.searchsorted(t, tq + tau, side="right"))
            while j > 0 and t[j - 1] - tau > tq:
                j -= 1
            while j < n and not t[j] - tau > tq:
                j += 1
            out.append(j)
        return np.array(out)

    def predict(self, ctx, ja, jb):
        """Per-frame predicted readings and Jacobian rows (m, n) at effective times."""
        f = ctx.filt
        lay = f.layout
        te = self.t[ja:jb] - f.ldv_latency
        v, c, om = ctx.state_at(te)
        if not ctx.vertical_aided:
            v = _vertical_from_motion(v, c, f)
        k1 = 1.0 + f.ldv_scale
        g, g_y, g_p = beam_vector(f.ldv_yaw, f.ldv_pitch, self.theta, self.beam)
        v_b = np.einsum("mji,mj->mi", c, v)
        v_l = v_b + _cross(om, self.lever)
        pred = k1 * (v_l @ g)
        a = k1 * (c @ g)                              # dv coefficients (m, 3)
        m = len(te)
        h = np.zeros((m, lay.n))
        cols = [(("dv_E", "dv_N", "dv_U"), a), (("phi_E", "phi_N", "phi_U"), -_cross(a, v)),
                (("eps_x", "eps_y", "eps_z"), np.broadcast_to(-k1 * _cross(g, self.lever),
                                                              (m, 3))),
                (("ldv_dK",), (v_l @ g)[:, None]), (("ldv_dyaw",), (k1 * (v_l @ g_y))[:, None]),
                (("ldv_dpitch",), (k1 * (v_l @ g_p))[:, None])]
        if m >= 3:
            cols.append((("ldv_dtau",), -np.gradient(pred, te, edge_order=2)[:, None]))
        _place(h, lay, cols)
        if not ctx.vertical_aided:
            h[:, lay.indices("dv_U", "dh", "nabla_z")] = 0.0
        return te, v, pred, a, h

    def measure(self, ctx):
        """Epoch-mean beam residual (1 row), or None with too few frames.

        The epoch means of :meth:`predict`'s rows are formed by the numba kernel
        ``nav._kernels.beam_window_kernel`` (tests compare it with :meth:`predict`).
        """
        ja, jb = self.frames_in(ctx)
        if jb - ja < self.min_frames:
            return None
        f = ctx.filt
        te = self.t[ja:jb] - f.ldv_latency
        gv = _kernels.beam_vector_kernel(float(f.ldv_yaw), float(f.ldv_pitch), self.theta,
                                         self.beam != "forward")
        aided = bool(ctx.vertical_aided)
        up_b = np.zeros(3) if aided else \
            np.ascontiguousarray(_motion_frame(f.ldv_yaw, f.veh_pitch)[:, 2])
        zm, coef, a_mean, v_mean, t_mean = _kernels.beam_window_kernel(
            ctx.th, ctx.vh, ctx.qh, ctx.omega_b, te, self.speed[ja:jb], gv[0], gv[1], gv[2],
            self.lever, 1.0 + f.ldv_scale, aided, up_b)
        hm = _kernels.finish_rows_kernel(coef[None, :], _BEAM_COLS, f.layout.full_index,
                                         _NONE if aided else _HELD_VERTICAL, a_mean[None, :],
                                         v_mean, t_mean, ctx.vh[-1], ctx.t_b, ctx.g_mps2,
                                         f.last_f)
        z = np.array([zm])
        m = jb - ja
        window = max(te[-1] - te[0] + self.dt, self.dt)
        psd = self.model_psd + self.model_psd_rel * float(np.mean(self.speed[ja:jb] ** 2))
        r = np.array([[np.sum(self.sigma[ja:jb] ** 2) / m**2 + psd / window]])
        return Measurement(z, hm, r, self.kind)


class JanusPair:
    """Two beams (forward and aft) as one two-row measurement (either alone if the other
    has no frames over the epoch)."""

    kind = "ldv_janus"

    def __init__(self, forward, aft):
        self.beams = (forward, aft)

    def measure(self, ctx):
        ms = [b.measure(ctx) for b in self.beams]
        ms = [m for m in ms if m is not None]
        if not ms:
            return None
        if len(ms) == 1:
            return ms[0]
        return Measurement(np.concatenate([m.z for m in ms]), np.vstack([m.h for m in ms]),
                           np.diag([m.r[0, 0] for m in ms]), self.kind)


def _motion_frame(yaw, pitch):
    """C_v^b of the motion frame (columns: right, forward, up of the vehicle's motion)."""
    return rot.euler_to_mat_nb(pitch, 0.0, yaw)


def _vertical_from_motion(v, c, f):
    """Velocities with the vertical component of motion along the vehicle's forward axis
    (no velocity along the motion frame's up axis): for held/damped vertical channels."""
    cbv = _motion_frame(f.ldv_yaw, f.veh_pitch)
    up_n = c @ cbv[:, 2]                    # motion frame's up axis in n (m, 3)
    v = np.array(v, dtype=float, copy=True)
    uz = np.where(np.abs(up_n[:, 2]) > 1e-6, up_n[:, 2], 1e-6)
    v[:, 2] = -(up_n[:, 0] * v[:, 0] + up_n[:, 1] * v[:, 1]) / uz
    return v


class Nhc:
    """Non-holonomic constraints: lateral and vertical velocity of the motion frame ~ 0.

    A car's sideslip grows with the lateral acceleration (a sideslip angle of about
    0.5-2 deg per g, T. D. Gillespie, "Fundamentals of Vehicle Dynamics", SAE 1992, ch. 6),
    so in turns the lateral row's variance grows by ``(beta_per_g a_lat / g s)^2``: without
    it the slip of every turn is read as a heading error (a 2 cm/s slip at 5 m/s is a
    14 arcmin heading offset), the filter steers its heading away and becomes inconsistent.

    Parameters
    ----------
    sigma_lateral_mps, sigma_vertical_mps : float
        1-sigma of the epoch-mean lateral (slip) and vertical (suspension) velocity on a
        straight road, m/s.
    sideslip_deg_per_g : float
        Sideslip angle per g of lateral acceleration the noise allows for, deg/g.
    stride : int
        Every ``stride``-th IMU sample of the epoch enters the mean.
    """

    kind = "nhc"

    def __init__(self, *, sigma_lateral_mps=0.01, sigma_vertical_mps=0.01,
                 sideslip_deg_per_g=1.0, stride=10):
        self.sig = np.array([sigma_lateral_mps, sigma_vertical_mps], dtype=float)
        self.beta = math.radians(float(sideslip_deg_per_g)) / 9.80665
        self.stride = max(1, int(stride))

    def measure(self, ctx):
        """Epoch-mean lateral and vertical velocity of the motion frame (2 rows), or None."""
        out = self._window(ctx)
        if out is None:
            return None
        z, coef, a, t_mean, v_mean = out
        f = ctx.filt
        hm = _kernels.finish_rows_kernel(coef, _NHC_COLS, f.layout.full_index,
                                         _NONE if ctx.vertical_aided else _HELD_VERTICAL, a,
                                         v_mean, t_mean, ctx.vh[-1], ctx.t_b, ctx.g_mps2,
                                         f.last_f)
        sig = self.sig.copy()
        # sideslip in turns: lateral acceleration ~ forward speed x yaw rate
        s_fwd, w_z = _kernels.nhc_slip_speeds(ctx.qh[-1], v_mean, ctx.omega_b)
        a_lat = s_fwd * w_z
        sig[0] = math.hypot(sig[0], self.beta * a_lat * s_fwd)
        return Measurement(z, hm, np.diag(sig**2), self.kind)

    def window_rows(self, ctx):
        """Window-mean residuals (2,), their H (2, n) about the window's own states, the dv
        coefficients (2, 3), the mean time and the mean velocity; None if too few samples.

        Computed by the numba kernels ``nav._kernels.motion_frame_kernel`` and
        ``nhc_window_kernel``; :meth:`window_rows_reference` is their plain twin.
        """
        out = self._window(ctx)
        if out is None:
            return None
        z, coef, a, t_mean, v_mean = out
        lay = ctx.filt.layout
        h = np.zeros((2, lay.n))
        idx = lay.full_index[_NHC_COLS]
        h[:, idx[idx >= 0]] = coef[:, idx >= 0]
        if not ctx.vertical_aided:
            h[:, lay.indices("dv_U", "dh", "nabla_z")] = 0.0
        return z, h, a, t_mean, v_mean

    def _window(self, ctx):
        """The kernels' window means: z (2,), coefficients (2, 8) of ``_NHC_COLS``, the dv
        coefficients (2, 3), the mean time and the mean velocity; None if too few samples."""
        f = ctx.filt
        sel = slice(1 + (len(ctx.th) - 2) % self.stride, None, self.stride)
        te = ctx.th[sel]
        if len(te) < 2:
            return None
        cbv, d_y, d_p = _kernels.motion_frame_kernel(float(f.ldv_yaw), float(f.veh_pitch),
                                                     1e-6)
        z, coef, a, v_mean = _kernels.nhc_window_kernel(
            np.ascontiguousarray(ctx.vh[sel]), np.ascontiguousarray(ctx.qh[sel]), cbv, d_y,
            d_p, bool(ctx.vertical_aided))
        return z, coef, a, te.mean(), v_mean

    def window_rows_reference(self, ctx):
        """Plain NumPy twin of :meth:`window_rows`."""
        f = ctx.filt
        lay = f.layout
        # every ``stride``-th sample of the epoch (the mean over 1 s needs no more)
        sel = slice(1 + (len(ctx.th) - 2) % self.stride, None, self.stride)
        te = ctx.th[sel]
        if len(te) < 2:
            return None
        v = ctx.vh[sel]
        c = rot.quat_to_mat(ctx.qh[sel] / np.linalg.norm(ctx.qh[sel], axis=1, keepdims=True))
        if not ctx.vertical_aided:
            v = _vertical_from_motion(v, c, f)
        hstep = 1e-6
        cbv = _motion_frame(f.ldv_yaw, f.veh_pitch)
        d_y = (_motion_frame(f.ldv_yaw + hstep, f.veh_pitch)
               - _motion_frame(f.ldv_yaw - hstep, f.veh_pitch)) / (2 * hstep)
        d_p = (_motion_frame(f.ldv_yaw, f.veh_pitch + hstep)
               - _motion_frame(f.ldv_yaw, f.veh_pitch - hstep)) / (2 * hstep)
        v_b = np.einsum("mji,mj->mi", c, v)
        rows_z, rows_h, rows_a = [], [], []
        for col in (0, 2):
            e = cbv[:, col]
            a = c @ e                                     # (m, 3)
            z = v_b @ e
            h = np.zeros((len(te), lay.n))
            cols = [(("dv_E", "dv_N", "dv_U"), a), (("phi_E", "phi_N", "phi_U"), -_cross(a, v)),
                    (("ldv_dyaw",), (v_b @ d_y[:, col])[:, None])]
            cols.append((("veh_dpitch",), (v_b @ d_p[:, col])[:, None]))
            _place(h, lay, cols)
            if not ctx.vertical_aided:
                h[:, lay.indices("dv_U", "dh", "nabla_z")] = 0.0
            rows_z.append(z.mean())
            rows_h.append(h.mean(0))
            rows_a.append(a.mean(0))
        return np.array(rows_z), np.array(rows_h), np.array(rows_a), te.mean(), v.mean(0)


class Zupt:
    """Zero-velocity update at the epoch end: ``z = v~``, R = sigma^2 I (3 rows, or the
    horizontal 2 without a vertical channel)."""

    kind = "zupt"

    def __init__(self, *, sigma_mps=0.001):
        self.sigma = float(sigma_mps)

    def measure(self, ctx):
        lay = ctx.filt.layout
        iv = lay.indices("dv_E", "dv_N", "dv_U")
        rows = list(range(len(iv)))
        h = np.zeros((len(rows), lay.n))
        for r_, i in enumerate(iv):
            h[r_, i] = 1.0
        return Measurement(np.asarray(ctx.filt.nav.vel_n, dtype=float)[rows], h,
                           np.eye(len(rows)) * self.sigma**2, self.kind)


class GnssPosition:
    """GNSS position fixes with an antenna lever arm, at the epoch end.

    Parameters
    ----------
    t : ndarray (k,)
        Fix times, s.
    lla_deg : ndarray (k, 3)
        Latitude, longitude (deg) and height (m).
    sigma_m : ndarray (k,) or float
        1-sigma per axis, m.
    lever_arm_m : array_like (3,)
        IMU to the antenna, body RFU, m.
    max_age_s : float
        A fix is used at the first epoch end within this time after it (the INS
        position is extrapolated to the fix time with its velocity).
    """

    kind = "gnss"

    def __init__(self, t, lla_deg, sigma_m, *, lever_arm_m=(0, 0, 0), max_age_s=1.0):
        self.t = np.asarray(t, dtype=float)
        self.lla = np.asarray(lla_deg, dtype=float)
        self.sigma = np.broadcast_to(np.asarray(sigma_m, dtype=float), self.t.shape)
        self.lever = np.asarray(lever_arm_m, dtype=float).reshape(3)
        self.max_age = float(max_age_s)

    def measure(self, ctx):
        ia, ib = np.searchsorted(self.t, [ctx.t_a, ctx.t_b], side="right")
        if ib <= ia:
            return None
        i = ib - 1
        tf = self.t[i]
        if not np.all(np.isfinite(self.lla[i])) or not self.sigma[i] > 0:
            return None
        f = ctx.filt
        nav = f.nav
        lay = f.layout
        lat, lon, h = nav.lat, nav.lon, nav.h
        r_m, r_n = radii(lat)
        c = rot.quat_to_mat(nav.quat_nb)
        arm_n = c @ self.lever
        back = nav.vel_n * (ctx.t_b - tf)      # position at the fix time
        lat_g, lon_g, h_g = np.radians(self.lla[i, 0]), np.radians(self.lla[i, 1]), self.lla[i, 2]
        z = np.array([(lon - lon_g) * (r_n + h) * math.cos(lat), (lat - lat_g) * (r_m + h),
                      h - h_g]) + arm_n - back
        rows = [0, 1, 2] if lay.vertical else [0, 1]
        hm = np.zeros((3, lay.n))
        hm[0, lay.index("dlambda")] = (r_n + h) * math.cos(lat)
        hm[1, lay.index("dL")] = r_m + h
        if lay.index("dh") is not None:
            hm[2, lay.index("dh")] = 1.0
        ia_ = lay.indices("phi_E", "phi_N", "phi_U")
        # C~ l = C l - [phi x] C l = C l + [(C l) x] phi
        sk = np.array([[0.0, -arm_n[2], arm_n[1]], [arm_n[2], 0.0, -arm_n[0]],
                       [-arm_n[1], arm_n[0], 0.0]])
        hm[:, ia_] = sk[:, :len(ia_)]
        return Measurement(z[rows], hm[rows], np.eye(len(rows)) * self.sigma[i] ** 2, self.kind)


def earth_rate_body(c, lat):
    """Earth rate in b for DCMs ``c`` (m, 3, 3) at latitude ``lat`` (rad)."""
    w = np.array([0.0, OMEGA_IE * math.cos(lat), OMEGA_IE * math.sin(lat)])
    return np.einsum("mji,j->mi", c, w)
