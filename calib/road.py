"""Road calibration on arrays: LDV dead reckoning against a reference trajectory.

Trajectory similarity (analytic calibration)
--------------------------------------------
With the INS attitude C_b^n(t) and the nominal mount axis u(yaw0, pitch0) =
[sin(yaw) cos(pitch), cos(yaw) cos(pitch), sin(pitch)] (body RFU, the spec's LDV
mount), the LDV dead-reckoned trajectory is

    r_ldv(t) = sum_i C_b^n(t_i) u(yaw, pitch) v_i dt_i          (m, ENU).

The LDV reads (1 + e) times the ground speed, and the true axis is u(yaw0 +
dyaw, pitch0 + dpitch), so over a segment the reference trajectory (GNSS, or the
INS itself early in the drive) is similar to the dead-reckoned one:

    p_ref(t_j) = p0 + kappa r_ldv(t_j; yaw0 + dyaw, pitch0 + dpitch) + noise,
    kappa = 1 / (1 + e):

kappa is the ratio of reference distance to LDV distance, dyaw the angle
between the horizontal displacement vectors (positive: the true motion lies
clockwise of the dead-reckoned one) and dpitch the height mismatch over the
distance.  This is the trajectory-similarity calibration of Gao et al., "A highly
accurate calibration method for terrestrial laser Doppler velocimeter", IEEE
Trans. Instrum. Meas. 66(8), 1994-2003, 2017 (their eqs. for K = D_ref / D_ldv and
the mounting angles from the displacement vectors), with two generalisations:
every reference epoch of the segment enters a weighted least-squares fit (not
only the end points: the per-segment scatter then falls as 1/sqrt(epochs)), and
the mount enters through r_ldv itself, linearised as

    r_ldv(yaw0 + dy, pitch0 + dp) ~ A0 + A_yaw dy + A_pitch dp,
    A_x = sum_i C_b^n(t_i) (du/dx) v_i dt_i,

so that the unknowns (p0, kappa, kappa dy, kappa dp) appear linearly; the fit
is iterated about the new mount (Gauss-Newton) and is exact for any attitude,
not only level straight driving.  Segments are combined robustly: those
further than ``reject_k`` scaled MADs from the median of any parameter are
rejected, the rest averaged with inverse-variance weights; the reported
1-sigma is the larger of the internal one (from the fits) and the external one
(the scatter of the segments, Birge ratio).

The INS attitude errors enter one for one: an INS heading error adds to dyaw,
a pitch error to dpitch.  That is why :mod:`nav.road_calibration` refines the
result with the navigation filter (mount and scale states with GNSS position
updates), which separates them through the INS error dynamics.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ldvsig.errors import InputError
from ldvsig.ldv_params import Calibration

__all__ = ["mount_axis", "mount_axis_derivatives", "dead_reckon", "RoadSegments",
           "RoadResult", "combine_estimates", "analytic_road_calibration", "segment_bounds"]

_ARCSEC = math.pi / 180.0 / 3600.0


def mount_axis(yaw_rad, pitch_rad):
    """LDV forward axis in body RFU: [sin y cos p, cos y cos p, sin p] (the spec's mount)."""
    cy, sy, cp, sp = math.cos(yaw_rad), math.sin(yaw_rad), math.cos(pitch_rad), math.sin(pitch_rad)
    return np.array([sy * cp, cy * cp, sp])


def mount_axis_derivatives(yaw_rad, pitch_rad):
    """Derivatives of :func:`mount_axis` by yaw and by pitch (per rad), each (3,)."""
    cy, sy, cp, sp = math.cos(yaw_rad), math.sin(yaw_rad), math.cos(pitch_rad), math.sin(pitch_rad)
    return np.array([cy * cp, -sy * cp, 0.0]), np.array([-sy * sp, -cy * sp, cp])


def _fill_speed(t, v, valid):
    ok = valid & np.isfinite(v)
    if not ok.any():
        raise InputError("no valid LDV frames", field="/ldv/valid", value=f"0 of {v.size}")
    vf = v.copy()
    vf[~ok] = np.interp(t[~ok], t[ok], v[ok])
    return vf, ok


def _frame_widths(t, frame_s):
    if frame_s is None:
        frame_s = float(np.median(np.diff(t))) if t.size > 1 else 0.02
    return np.full(t.size, float(frame_s))


def dead_reckon(t, speed_mps, mat_nb, *, mount_yaw_rad=0.0, mount_pitch_rad=0.0, valid=None,
                frame_s=None):
    """LDV dead reckoning with the INS attitude: cumulative sum of C_b^n u v dt.

    Parameters
    ----------
    t : array_like, shape (n,)
        LDV frame centre times, s (increasing).
    speed_mps : array_like, shape (n,)
        LDV speed along its axis, m/s (invalid frames are filled by linear
        interpolation in time).
    mat_nb : array_like, shape (n, 3, 3)
        INS attitude C_b^n at the frame times.
    mount_yaw_rad, mount_pitch_rad : float, keyword-only
        Mount angles used, rad.
    valid : array_like of bool, shape (n,), optional, keyword-only
    frame_s : float, optional, keyword-only
        Frame length, s (default: the median frame spacing).

    Returns
    -------
    t_edges : ndarray, shape (n + 1,)
        Frame edge times, s.
    pos_n : ndarray, shape (n + 1, 3)
        Dead-reckoned position at the edges relative to the first edge, m (ENU).
    """
    t = np.asarray(t, float)
    v = np.asarray(speed_mps, float)
    valid = np.ones(t.size, bool) if valid is None else np.asarray(valid, bool)
    vf, _ = _fill_speed(t, v, valid)
    w = _frame_widths(t, frame_s)
    u = mount_axis(mount_yaw_rad, mount_pitch_rad)
    d = np.einsum("nij,j->ni", np.asarray(mat_nb, float), u) * (vf * w)[:, None]
    pos = np.vstack([np.zeros((1, 3)), np.cumsum(d, axis=0)])
    edges = np.concatenate([t - 0.5 * w, [t[-1] + 0.5 * w[-1]]])
    return edges, pos


@dataclasses.dataclass(frozen=True)
class RoadSegments:
    """Per-segment analytic estimates (arrays of shape (s,)).

    Attributes
    ----------
    t_start, t_end : ndarray
        Segment bounds, s.
    distance_m : ndarray
        Distance travelled (LDV), m.
    n_ref : ndarray of int
        Reference epochs in the fit.
    scale_error, dyaw_rad, dpitch_rad : ndarray
        Estimates (dimensionless, rad, rad); dyaw/dpitch relative to the nominal mount.
    sigma_scale_error, sigma_dyaw_rad, sigma_dpitch_rad : ndarray
        Their 1-sigma from the fit.
    rms_m : ndarray
        RMS of the fit residuals, m.
    filled_fraction : ndarray
        Fraction of LDV frames inside the segment that were invalid (filled).
    used : ndarray of bool
        Kept in the combination (False: outlier, too short, too many gaps).
    reason : list of str
        Why a segment was not used ("" when used).
    """

    t_start: np.ndarray
    t_end: np.ndarray
    distance_m: np.ndarray
    n_ref: np.ndarray
    scale_error: np.ndarray
    dyaw_rad: np.ndarray
    dpitch_rad: np.ndarray
    sigma_scale_error: np.ndarray
    sigma_dyaw_rad: np.ndarray
    sigma_dpitch_rad: np.ndarray
    rms_m: np.ndarray
    filled_fraction: np.ndarray
    used: np.ndarray
    reason: list


@dataclasses.dataclass(frozen=True)
class RoadResult:
    """A road calibration: scale error and mount corrections with uncertainty.

    Attributes
    ----------
    scale_error : float
        e: the LDV with nominal parameters reads (1 + e) times the ground speed.
    dyaw_rad, dpitch_rad : float
        Mount corrections (true minus nominal), rad.
    sigma_scale_error, sigma_dyaw_rad, sigma_dpitch_rad : float
        Reported 1-sigma: max(internal, external).
    sigma_internal, sigma_external : ndarray, shape (3,)
        From the fits and from the scatter of the segments (NaN with < 3 segments).
    nominal_yaw_rad, nominal_pitch_rad : float
        Nominal mount, rad.
    segments : RoadSegments
    convergence_t : ndarray, shape (k,)
        End time of the k-th used segment, s.
    convergence : ndarray, shape (k, 3)
        Combined estimate (e, dyaw, dpitch) from the first k used segments.
    convergence_sigma : ndarray, shape (k, 3)
    method : str
    """

    scale_error: float
    dyaw_rad: float
    dpitch_rad: float
    sigma_scale_error: float
    sigma_dyaw_rad: float
    sigma_dpitch_rad: float
    sigma_internal: np.ndarray
    sigma_external: np.ndarray
    nominal_yaw_rad: float
    nominal_pitch_rad: float
    segments: RoadSegments
    convergence_t: np.ndarray
    convergence: np.ndarray
    convergence_sigma: np.ndarray
    method: str = "analytic"

    @property
    def mount_yaw_rad(self):
        """Calibrated (absolute) mount yaw, rad."""
        return self.nominal_yaw_rad + self.dyaw_rad

    @property
    def mount_pitch_rad(self):
        """Calibrated (absolute) mount pitch, rad."""
        return self.nominal_pitch_rad + self.dpitch_rad

    def to_calibration(self, *, k0=None, source="", extra=None):
        """The spec's calibration (absolute mount angles in deg, scale error vs nominal).

        Parameters
        ----------
        k0 : float, optional, keyword-only
            Nominal scale factor, m/s per Hz (gives ``scale_factor_mps_per_hz``).
        source : str, keyword-only
        extra : dict, optional, keyword-only
            Merged into the calibration's extra fields.

        A pitch that was not estimated (``estimate_pitch=False``) is written as
        ``mount_pitch_deg = None`` (the user's nominal value stays in force).
        """
        e = self.scale_error
        has_pitch = math.isfinite(self.sigma_dpitch_rad)
        sig = {"scale_error": self.sigma_scale_error,
               "mount_yaw_deg": math.degrees(self.sigma_dyaw_rad)}
        if has_pitch:
            sig["mount_pitch_deg"] = math.degrees(self.sigma_dpitch_rad)
        k = None
        if k0 is not None and math.isfinite(k0):
            k = k0 / (1.0 + e)
            sig["scale_factor_mps_per_hz"] = k0 * self.sigma_scale_error / (1.0 + e) ** 2
        used = self.segments.used
        x = {"segments_used": int(used.sum()), "segments_total": int(used.size),
             "scale_error_sigma_internal": float(self.sigma_internal[0]),
             "scale_error_sigma_external": _none(self.sigma_external[0]),
             "mount_yaw_sigma_internal_arcsec": float(self.sigma_internal[1] / _ARCSEC),
             "mount_yaw_sigma_external_arcsec": _none(self.sigma_external[1] / _ARCSEC),
             "mount_pitch_sigma_internal_arcsec": _none(self.sigma_internal[2] / _ARCSEC),
             "mount_pitch_sigma_external_arcsec": _none(self.sigma_external[2] / _ARCSEC),
             "nominal_mount_yaw_deg": math.degrees(self.nominal_yaw_rad),
             "nominal_mount_pitch_deg": math.degrees(self.nominal_pitch_rad),
             "distance_m": float(np.sum(self.segments.distance_m[used]))}
        x.update(extra or {})
        return Calibration(scale_error=e, scale_factor_mps_per_hz=k,
                           mount_yaw_deg=math.degrees(self.mount_yaw_rad),
                           mount_pitch_deg=math.degrees(self.mount_pitch_rad) if has_pitch
                           else None, sigmas=sig,
                           method=f"road-{self.method}", source=str(source), extra=x)


def _none(v):
    v = float(v)
    return v if math.isfinite(v) else None


def combine_estimates(values, sigmas, *, reject_k=3.5):
    """Robust inverse-variance combination of per-segment estimates.

    Parameters
    ----------
    values, sigmas : array_like, shape (s, q)
        Estimates and their 1-sigma.
    reject_k : float, keyword-only
        A row is rejected when any of its values lies further than ``reject_k``
        scaled MADs (1.4826 MAD, at least its own 2 sigma) from the column median.

    Returns
    -------
    mean : ndarray, shape (q,)
    sigma_internal, sigma_external : ndarray, shape (q,)
        1 / sqrt(sum w) and the Birge-scaled scatter sqrt(sum w (x - mean)^2 /
        ((m - 1) sum w)) (NaN with fewer than 3 rows).
    used : ndarray of bool, shape (s,)
    """
    x = np.atleast_2d(np.asarray(values, float))
    s = np.atleast_2d(np.asarray(sigmas, float))
    good = np.all(np.isfinite(x) & np.isfinite(s) & (s > 0), axis=1)
    used = good.copy()
    if good.sum() >= 3:
        med = np.median(x[good], axis=0)
        mad = 1.482602218505602 * np.median(np.abs(x[good] - med), axis=0)
        tol = reject_k * np.maximum(mad, 2.0 * np.median(s[good], axis=0) / reject_k)
        used &= np.all(np.abs(x - med) <= tol, axis=1)
    q = x.shape[1]
    if not used.any():
        nan = np.full(q, np.nan)
        return nan, nan, nan, used
    w = 1.0 / s[used] ** 2
    mean = np.sum(w * x[used], axis=0) / np.sum(w, axis=0)
    s_int = 1.0 / np.sqrt(np.sum(w, axis=0))
    m = int(used.sum())
    if m >= 3:
        s_ext = np.sqrt(np.sum(w * (x[used] - mean) ** 2, axis=0) / ((m - 1) * np.sum(w, axis=0)))
    else:
        s_ext = np.full(q, np.nan)
    return mean, s_int, s_ext, used


def segment_bounds(t_first, t_last, *, segment_s):
    """Consecutive segments of ``segment_s`` covering [t_first, t_last] (the last one
    absorbs a remainder shorter than half a segment).  Returns an (s, 2) array, s."""
    span = t_last - t_first
    if span <= 0:
        return np.empty((0, 2))
    n = max(1, int(math.floor(span / segment_s)))
    if span - n * segment_s >= 0.5 * segment_s:
        n += 1
    edges = t_first + np.arange(n + 1) * segment_s
    edges[-1] = t_last
    return np.column_stack([edges[:-1], edges[1:]])


def _fit_segment(t_e, mats, v, w, t_j, p_j, s_j, yaw, pitch, n_iter, with_pitch=True):
    """Gauss-Newton similarity fit of one segment; returns (estimate (3,), sigma (3,), rms).

    With ``with_pitch=False`` only the horizontal (E, N) positions enter and the pitch
    correction is held at 0 (returned as NaN with NaN sigma).
    """
    dy = dp = 0.0
    m = t_j.size
    ax_rows = 3 if with_pitch else 2
    n_par = ax_rows + (3 if with_pitch else 2)
    p_use = p_j[:, :ax_rows]
    for _ in range(n_iter):
        u = mount_axis(yaw + dy, pitch + dp)
        uy, up = mount_axis_derivatives(yaw + dy, pitch + dp)
        vw = (v * w)[:, None]
        cols = []
        for axis in ((u, uy, up) if with_pitch else (u, uy)):
            d = np.einsum("nij,j->ni", mats, axis) * vw
            c = np.vstack([np.zeros((1, 3)), np.cumsum(d, axis=0)])
            cols.append(np.column_stack([np.interp(t_j, t_e, c[:, k])
                                         for k in range(ax_rows)]))
        # unknowns: p0 (ax_rows), kappa, kappa*ddy[, kappa*ddp]
        jac = np.zeros((m, ax_rows, n_par))
        jac[:, :, :ax_rows] = np.eye(ax_rows)
        for k, col in enumerate(cols):
            jac[:, :, ax_rows + k] = col
        jw = (jac / s_j[:, None, None]).reshape(ax_rows * m, n_par)
        yw = (p_use / s_j[:, None]).reshape(ax_rows * m)
        theta, *_ = np.linalg.lstsq(jw, yw, rcond=None)
        kappa = theta[ax_rows]
        ddy = theta[ax_rows + 1] / kappa
        ddp = theta[ax_rows + 2] / kappa if with_pitch else 0.0
        dy += ddy
        dp += ddp
        r = yw - jw @ theta
        dof = max(ax_rows * m - n_par, 1)
        chi2 = float(r @ r) / dof
        cov = np.linalg.inv(jw.T @ jw) * chi2
        if abs(ddy) < 1e-3 * _ARCSEC and abs(ddp) < 1e-3 * _ARCSEC:
            break
    # (kappa, kappa ddy, kappa ddp) -> (e, dy, dp); ddy, ddp ~ 0 at convergence
    q = n_par - ax_rows
    th = theta[ax_rows:]
    kappa = th[0]
    g = np.zeros((q, q))
    g[0, 0] = -1.0 / kappa ** 2
    for k in range(1, q):
        g[k, 0] = -th[k] / kappa ** 2
        g[k, k] = 1.0 / kappa
    cq = g @ cov[ax_rows:, ax_rows:] @ g.T
    resid = p_use - jac @ theta
    rms = float(np.sqrt(np.mean(np.sum(resid ** 2, axis=1))))
    est = np.array([1.0 / kappa - 1.0, dy, dp if with_pitch else np.nan])
    sig = np.full(3, np.nan)
    sig[:q] = np.sqrt(np.diag(cq))
    return est, sig, rms


def analytic_road_calibration(t, speed_mps, mat_nb, t_ref, pos_ref_n, *, mount_yaw_rad=0.0,
                              mount_pitch_rad=0.0, valid=None, sigma_ref_m=2.5, segment_s=300.0,
                              min_distance_m=500.0, max_filled=0.2, t_start=None, t_end=None,
                              reject_k=3.5, n_iter=4, frame_s=None, method="analytic",
                              estimate_pitch=True, progress=False):
    """Analytic (trajectory-similarity) road calibration over segments.

    Parameters
    ----------
    t : array_like, shape (n,)
        LDV frame centre times, s (increasing).
    speed_mps : array_like, shape (n,)
        LDV speed with nominal parameters, m/s.
    mat_nb : array_like, shape (n, 3, 3)
        INS attitude C_b^n at the frame times.
    t_ref : array_like, shape (k,)
        Reference epochs, s.
    pos_ref_n : array_like, shape (k, 3)
        Reference positions, m, in the same fixed Cartesian frame as ``mat_nb``
        (e.g. GNSS offsets from the start in the start's ENU tangent frame, or INS
        positions for the self-contained variant).  Over long drives the local-level
        frame turns with the earth's curvature (1 arcsec per 31 m); use a fixed
        tangent frame, as :mod:`nav.road_calibration` does.
    mount_yaw_rad, mount_pitch_rad : float, keyword-only
        Nominal mount, rad.
    valid : array_like of bool, shape (n,), optional, keyword-only
    sigma_ref_m : float or array_like, shape (k,), keyword-only
        Reference 1-sigma per axis, m.
    segment_s : float, keyword-only
        Segment length, s.
    min_distance_m : float, keyword-only
        Segments shorter than this (LDV distance) are not used.
    max_filled : float, keyword-only
        Segments with a larger fraction of invalid LDV frames are not used.
    t_start, t_end : float, optional, keyword-only
        Calibrate over [t_start, t_end] only (default: the common time span).
    reject_k : float, keyword-only
        Outlier threshold in scaled MADs (see :func:`combine_estimates`).
    n_iter : int, keyword-only
        Gauss-Newton iterations per segment.
    frame_s : float, optional, keyword-only
        LDV frame length, s (default: median spacing).
    method : str, keyword-only
        Label ("analytic" or "self").
    estimate_pitch : bool, keyword-only
        False: fit the horizontal positions only, for references without a usable
        height (e.g. an INS with its vertical channel held); the pitch correction is
        then 0 with NaN sigma.
    progress : bool, keyword-only

    Returns
    -------
    RoadResult

    Raises
    ------
    InputError
        Mismatched shapes, no overlap between the LDV and the reference, no usable
        segment (standing still, too short, all LDV frames invalid).
    """
    from ldvsig.progress import progress_bar

    t = np.asarray(t, float)
    v = np.asarray(speed_mps, float)
    mats = np.asarray(mat_nb, float)
    t_ref = np.asarray(t_ref, float)
    pos = np.asarray(pos_ref_n, float)
    if v.shape != t.shape or mats.shape != (t.size, 3, 3):
        raise InputError("LDV speeds and attitudes must match the frame times",
                         field="mat_nb", value=(t.shape, v.shape, mats.shape))
    if pos.shape != (t_ref.size, 3):
        raise InputError("reference positions must be (k, 3) like the reference times",
                         field="pos_ref_n", value=pos.shape)
    if t.size < 2 or t_ref.size < 2:
        raise InputError("need at least 2 LDV frames and 2 reference epochs", field="t",
                         value=(t.size, t_ref.size))
    sig = np.broadcast_to(np.asarray(sigma_ref_m, float), t_ref.shape).astype(float)
    good_ref = np.all(np.isfinite(pos), axis=1) & np.isfinite(sig) & (sig > 0)
    valid = np.ones(t.size, bool) if valid is None else np.asarray(valid, bool)
    vf, ok = _fill_speed(t, v, valid)
    w = _frame_widths(t, frame_s)
    t_e = np.concatenate([t - 0.5 * w, [t[-1] + 0.5 * w[-1]]])
    lo = max(t_e[0], t_ref[good_ref][0] if good_ref.any() else np.inf)
    hi = min(t_e[-1], t_ref[good_ref][-1] if good_ref.any() else -np.inf)
    if t_start is not None:
        lo = max(lo, float(t_start))
    if t_end is not None:
        hi = min(hi, float(t_end))
    if not hi > lo:
        raise InputError(f"no overlap between LDV times [{t[0]:.6g}, {t[-1]:.6g}] s and "
                         f"reference times [{t_ref[0]:.6g}, {t_ref[-1]:.6g}] s",
                         field="/gnss/t")
    bounds = segment_bounds(lo, hi, segment_s=float(segment_s))
    rows = []
    for a, b in progress_bar(bounds, total=len(bounds), desc="road segments", enabled=progress):
        fsel = (t >= a) & (t < b)
        jsel = good_ref & (t_ref >= a) & (t_ref <= b)
        nf = int(fsel.sum())
        dist = float(np.sum(np.abs(vf[fsel]) * w[fsel])) if nf else 0.0
        filled = float(np.mean(~ok[fsel])) if nf else 1.0
        reason = ""
        if nf < 2 or jsel.sum() < 3:
            reason = "too few frames or reference epochs"
        elif dist < min_distance_m:
            reason = f"distance {dist:.0f} m < {min_distance_m:g} m"
        elif filled > max_filled:
            reason = f"{filled:.0%} of LDV frames invalid"
        if reason:
            rows.append((a, b, dist, int(jsel.sum()), np.full(3, np.nan), np.full(3, np.nan),
                         np.nan, filled, reason))
            continue
        idx = np.flatnonzero(fsel)
        seg_te = np.concatenate([t_e[idx], [t_e[idx[-1] + 1]]])
        tj = t_ref[jsel]
        inside = (tj >= seg_te[0]) & (tj <= seg_te[-1])
        est, s3, rms = _fit_segment(seg_te, mats[idx], vf[idx], w[idx], tj[inside],
                                    pos[jsel][inside], sig[jsel][inside], float(mount_yaw_rad),
                                    float(mount_pitch_rad), int(n_iter),
                                    with_pitch=bool(estimate_pitch))
        rows.append((a, b, dist, int(inside.sum()), est, s3, rms, filled, ""))
    if not rows:
        raise InputError("no segment to calibrate on", field="segment_s", value=segment_s)
    vals = np.array([r[4] for r in rows])
    sigs = np.array([r[5] for r in rows])
    q = 3 if estimate_pitch else 2
    mean, s_int, s_ext, used = combine_estimates(vals[:, :q], sigs[:, :q], reject_k=reject_k)
    if not estimate_pitch:
        mean, s_int, s_ext = (np.append(a, np.nan) for a in (mean, s_int, s_ext))
        mean[2] = 0.0
    reasons = [r[8] if r[8] else ("" if u else "outlier") for r, u in zip(rows, used,
                                                                         strict=True)]
    if not used.any():
        raise InputError("no usable road segment (standing still, too short or LDV invalid): "
                         + "; ".join(sorted(set(reasons))), field="segment_s", value=segment_s)
    seg = RoadSegments(
        t_start=np.array([r[0] for r in rows]), t_end=np.array([r[1] for r in rows]),
        distance_m=np.array([r[2] for r in rows]), n_ref=np.array([r[3] for r in rows]),
        scale_error=vals[:, 0], dyaw_rad=vals[:, 1], dpitch_rad=vals[:, 2],
        sigma_scale_error=sigs[:, 0], sigma_dyaw_rad=sigs[:, 1], sigma_dpitch_rad=sigs[:, 2],
        rms_m=np.array([r[6] for r in rows]), filled_fraction=np.array([r[7] for r in rows]),
        used=used, reason=reasons)
    sig_rep = np.where(np.isfinite(s_ext), np.maximum(s_int, s_ext), s_int)
    # convergence: combine the first k used segments (no re-rejection)
    ui = np.flatnonzero(used)
    conv, conv_s = [], []
    for k in range(1, ui.size + 1):
        mk, sik, sek, _ = combine_estimates(vals[ui[:k], :q], sigs[ui[:k], :q],
                                            reject_k=np.inf)
        sk = np.where(np.isfinite(sek), np.maximum(sik, sek), sik)
        if not estimate_pitch:
            mk, sk = np.append(mk, 0.0), np.append(sk, np.nan)
        conv.append(mk)
        conv_s.append(sk)
    return RoadResult(scale_error=float(mean[0]), dyaw_rad=float(mean[1]),
                      dpitch_rad=float(mean[2]), sigma_scale_error=float(sig_rep[0]),
                      sigma_dyaw_rad=float(sig_rep[1]), sigma_dpitch_rad=float(sig_rep[2]),
                      sigma_internal=s_int, sigma_external=s_ext,
                      nominal_yaw_rad=float(mount_yaw_rad),
                      nominal_pitch_rad=float(mount_pitch_rad), segments=seg,
                      convergence_t=seg.t_end[ui], convergence=np.array(conv),
                      convergence_sigma=np.array(conv_s), method=method)
