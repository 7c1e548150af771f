"""Bench calibration: the LDV against a surface of known speed.

The life cycle follows scikit-rf's calibration classes: measured (the LDV
track) and ideal (the encoder reference) -> fit -> coefficients with their
uncertainty -> apply -> residuals -> save and load (the spec's calibration
JSON, :mod:`ldvsig.ldv_params`).

Model
-----
With nominal parameters the LDV reads v_ldv = k0 f_D, k0 = wavelength /
(2 cos theta).  The real instrument has scale factor k = k0 / (1 + e) and may
keep a frequency offset f_off (residue of an acousto-optic shift), so that
f_D = v / k + f_off and, in speed terms,

    v_ldv(t) = (1 + e) v_ref(t + tau) + c,     c = k0 f_off,

where tau is the lateness of the reference time stamps (the reference sample
stamped t + tau describes the surface at time t).  Steps:

1. tau by cross-correlation of the two speed signals (Pearson coefficient on a
   fine lag grid, sub-grid peak by parabolic interpolation).  It needs speed
   variation; at constant speed it is unobservable.
2. (e, c) by robust weighted least squares: iteratively reweighted least
   squares with Huber's or Tukey's biweight loss (Huber, *Robust Statistics*,
   Wiley 1981, ch. 7; Holland & Welsch, "Robust regression using iteratively
   reweighted least-squares", Commun. Stat. A 6(9), 1977), weights 1/sigma^2 from
   the track's ``velocity_sigma_mps`` or, when absent, from a fitted noise model
   sigma^2(v) = a + b v^2.
3. Uncertainty two ways: the M-estimator sandwich covariance scaled by the
   residuals, with a Bartlett-kernel HAC middle term for autocorrelated
   residuals (Newey & West, "A simple, positive semi-definite,
   heteroskedasticity and autocorrelation consistent covariance matrix",
   Econometrica 55(3), 703-708, 1987), and a moving-block bootstrap (Kuensch,
   "The jackknife and the bootstrap for general stationary observations",
   Ann. Stat. 17(3), 1217-1241, 1989).  Both are reported.
4. Linearity: per-plateau mean residuals against speed (plateaus detected from
   the reference) or, for ramps, residuals binned by speed; residuals against
   time.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from ldvsig.errors import InputError
from ldvsig.hdf5 import open_h5_read
from ldvsig.ldv_params import (
    CALIBRATED_ATTR,
    Calibration,
    applied_calibration,
    calibration_label,
    check_calibration_geometry,
    nominal_scale_factor,
)
from ldvsig.track import Track, read_track

__all__ = [
    "TimeOffset", "ScaleFit", "Plateau", "Linearity", "BenchResult", "BenchSession",
    "estimate_time_offset", "fit_scale", "detect_plateaus", "linearity",
    "calibrate_bench", "load_bench_session", "calibrate_bench_file",
    "apply_calibration", "bench_residuals", "reference_at",
    "CONSTANT_SPEED_REL", "MIN_FRAMES",
]

#: Relative spread (p99 - p1) / median |v| of the reference below which its speed counts as
#: constant: time offset unobservable, scale and frequency offset inseparable.
CONSTANT_SPEED_REL = 0.01
#: Fewest overlapping valid frames a bench fit accepts.
MIN_FRAMES = 10

_HUBER_C = 1.345
_TUKEY_C = 4.685


# --------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class TimeOffset:
    """Time offset between the LDV track and the reference.

    Attributes
    ----------
    offset_s : float
        tau, s: the reference stamped ``t + tau`` matches the LDV frame at ``t``
        (positive when the reference time stamps are late).
    peak_corr : float
        Pearson correlation coefficient at the peak (1 for a perfect match).
    observable : bool
        False when the reference speed is constant (``offset_s`` is then 0).
    lags_s, corr : ndarray
        The lag grid (s) and the correlation coefficient on it.
    """

    offset_s: float
    peak_corr: float
    observable: bool
    lags_s: np.ndarray
    corr: np.ndarray


@dataclasses.dataclass(frozen=True)
class ScaleFit:
    """Robust weighted least-squares fit of v_ldv = (1 + e) v_ref + c.

    Attributes
    ----------
    scale_error : float
        e (dimensionless).
    offset_mps : float
        c, m/s (0 when not fitted).
    fit_offset : bool
        Whether c was a free parameter.
    cov : ndarray, shape (p, p)
        Covariance of (e[, c]) used for the reported sigmas: the sandwich with the
        HAC middle term (equals the iid one for white residuals).
    cov_iid : ndarray, shape (p, p)
        Classical M-estimator covariance assuming independent residuals.
    sigma_bootstrap : ndarray, shape (p,)
        Moving-block bootstrap standard deviations of (e[, c]) (NaN if no bootstrap).
    residual_mps : ndarray, shape (n,)
        v_ldv - (1 + e) v_ref - c for every frame given, m/s.
    sigma_mps : ndarray, shape (n,)
        Prior 1-sigma per frame used for the weights, m/s.
    robust_weight : ndarray, shape (n,)
        Final IRLS weights in [0, 1] (0: rejected as outlier).
    scale_mad : float
        Robust scale of the standardised residuals (1 when the sigmas are right).
    hac_lags : int
        Bandwidth of the Bartlett kernel (0: none needed).
    autocorr_inflation : float
        sqrt(cov[0, 0] / cov_iid[0, 0]).
    block_len : int
        Block length of the bootstrap, frames.
    n_used : int
        Frames with non-zero robust weight.
    loss : str
        "huber", "tukey" or "ls".
    """

    scale_error: float
    offset_mps: float
    fit_offset: bool
    cov: np.ndarray
    cov_iid: np.ndarray
    sigma_bootstrap: np.ndarray
    residual_mps: np.ndarray
    sigma_mps: np.ndarray
    robust_weight: np.ndarray
    scale_mad: float
    hac_lags: int
    autocorr_inflation: float
    block_len: int
    n_used: int
    loss: str

    @property
    def sigma_scale_error(self):
        """1-sigma of e from the covariance."""
        return float(math.sqrt(self.cov[0, 0]))

    @property
    def sigma_offset_mps(self):
        """1-sigma of c from the covariance, m/s (NaN when not fitted)."""
        return float(math.sqrt(self.cov[1, 1])) if self.fit_offset else float("nan")


@dataclasses.dataclass(frozen=True)
class Plateau:
    """A stretch of constant reference speed: times (s) and level (m/s)."""

    t_start: float
    t_end: float
    level_mps: float


@dataclasses.dataclass(frozen=True)
class Linearity:
    """Residuals after the fit, grouped by speed.

    Attributes
    ----------
    kind : str
        "plateau" (groups are the detected plateaus) or "bin" (speed bins).
    speed_mps : ndarray, shape (g,)
        Reference speed of each group, m/s.
    mean_residual_mps, sem_mps, std_mps : ndarray, shape (g,)
        Mean residual, its standard error and the scatter, m/s.
    rel_residual_ppm : ndarray, shape (g,)
        Mean residual over speed, parts per million.
    n : ndarray of int, shape (g,)
        Frames in each group.
    t_start, t_end : ndarray, shape (g,)
        Time span of each group, s (NaN for speed bins).
    """

    kind: str
    speed_mps: np.ndarray
    mean_residual_mps: np.ndarray
    sem_mps: np.ndarray
    std_mps: np.ndarray
    rel_residual_ppm: np.ndarray
    n: np.ndarray
    t_start: np.ndarray
    t_end: np.ndarray

    @property
    def max_abs_ppm(self):
        """Largest |relative mean residual| over the groups, ppm (NaN if none)."""
        r = self.rel_residual_ppm[np.isfinite(self.rel_residual_ppm)]
        return float(np.max(np.abs(r))) if r.size else float("nan")


@dataclasses.dataclass(frozen=True)
class BenchResult:
    """Everything a bench calibration produced.

    Attributes
    ----------
    calibration : ldvsig.ldv_params.Calibration
        The coefficients (what is saved as the calibration JSON).
    time_offset : TimeOffset
    fit : ScaleFit
    linearity : Linearity
    plateaus : list of Plateau
    t : ndarray, shape (n,)
        LDV frame times used in the fit (valid, overlapping), s.
    v_ldv : ndarray, shape (n,)
        Nominal LDV speeds at ``t``, m/s.
    v_ref : ndarray, shape (n,)
        Reference speed at ``t + tau``, m/s.
    residual_mps : ndarray, shape (n,)
        Residual after applying the calibration: corrected LDV minus reference, m/s.
    k0 : float
        Nominal scale factor, m/s per Hz.
    """

    calibration: Calibration
    time_offset: TimeOffset
    fit: ScaleFit
    linearity: Linearity
    plateaus: list
    t: np.ndarray
    v_ldv: np.ndarray
    v_ref: np.ndarray
    residual_mps: np.ndarray
    k0: float


@dataclasses.dataclass(frozen=True)
class BenchSession:
    """A bench session as read from a file: reference and LDV track.

    Attributes
    ----------
    t_ref, reference_mps : ndarray, shape (k,)
        Reference time stamps (s) and surface speed (m/s).
    track : ldvsig.track.Track
        The LDV's velocity track (processed from raw captures if need be).
    path : str or None
    from_captures : bool
        True when the track was made from /ldv/captures by the pipeline.
    truth : dict
        /truth attributes of simulated sessions (empty otherwise).
    """

    t_ref: np.ndarray
    reference_mps: np.ndarray
    track: Track
    path: str | None = None
    from_captures: bool = False
    truth: dict = dataclasses.field(default_factory=dict)


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------
def reference_at(t, t_ref, v_ref, *, offset_s=0.0):
    """Reference speed interpolated (linearly) at ``t + offset_s``, m/s; NaN outside."""
    return np.interp(np.asarray(t, float) + offset_s, t_ref, v_ref, left=np.nan, right=np.nan)


def _mad_sigma(x):
    x = np.asarray(x, float)
    if x.size == 0:
        return float("nan")
    return float(1.482602218505602 * np.median(np.abs(x - np.median(x))))


def _speed_is_constant(v):
    v = np.asarray(v, float)
    lo, hi = np.percentile(v, [1.0, 99.0])
    level = max(float(np.median(np.abs(v))), 1e-12)
    return (hi - lo) / level < CONSTANT_SPEED_REL, (hi - lo), level


def _despike(v, *, k=5.0):
    """Mask of samples not far from a 5-point running median (for the correlation)."""
    from scipy.ndimage import median_filter

    if v.size < 5:
        return np.ones(v.size, bool)
    med = median_filter(v, size=5, mode="nearest")
    d = v - med
    s = _mad_sigma(np.diff(v)) / math.sqrt(2.0)
    if not np.isfinite(s) or s == 0:
        return np.ones(v.size, bool)
    return np.abs(d) <= k * s + 1e-12


# --------------------------------------------------------------------------------------------
# 1. time offset
# --------------------------------------------------------------------------------------------
def estimate_time_offset(t_ldv, v_ldv, t_ref, v_ref, *, max_lag_s=2.0, step_s=None,
                         path=None):
    """Time offset of the reference against the LDV by cross-correlation.

    The Pearson correlation between the LDV speeds at their frame times ``t_i``
    and the reference interpolated at ``t_i + lag`` is evaluated on a lag grid
    of step ``step_s``; the offset is the sub-grid maximum from a parabola
    through the largest value and its two neighbours.  Only frames for which
    ``t_i + lag`` stays inside the reference for every lag are used, so the
    frame set is the same at every lag.

    Parameters
    ----------
    t_ldv, v_ldv : array_like, shape (n,)
        Valid LDV frame times (s) and speeds (m/s).
    t_ref, v_ref : array_like, shape (k,)
        Reference time stamps (s, increasing) and speeds (m/s).
    max_lag_s : float, keyword-only
        Largest |offset| searched, s.
    step_s : float, optional, keyword-only
        Lag grid step, s (default: an eighth of the reference's or the LDV's
        sample interval, whichever is smaller).
    path : str, optional
        File named in errors.

    Returns
    -------
    TimeOffset

    Raises
    ------
    InputError
        If the reference speed is constant (the offset is unobservable) or too few
        frames overlap the reference.
    """
    t_ldv = np.asarray(t_ldv, float)
    v_ldv = np.asarray(v_ldv, float)
    t_ref = np.asarray(t_ref, float)
    v_ref = np.asarray(v_ref, float)
    if not max_lag_s > 0:
        raise InputError("max_lag_s must be positive", field="max_lag_s", value=max_lag_s)
    sel = (t_ldv - max_lag_s >= t_ref[0]) & (t_ldv + max_lag_s <= t_ref[-1])
    sel &= _despike(v_ldv)
    if sel.sum() < MIN_FRAMES:
        raise InputError(f"fewer than {MIN_FRAMES} LDV frames overlap the reference within "
                         f"+-{max_lag_s:g} s lag", path=path, field="/bench/t",
                         value=int(sel.sum()))
    const, spread, level = _speed_is_constant(reference_at(t_ldv[sel], t_ref, v_ref))
    if const:
        raise InputError(f"reference speed is constant (spread {spread:.3g} m/s at "
                         f"{level:.3g} m/s): the time offset is unobservable; give a fixed "
                         "time offset (e.g. 0) or a session with speed changes",
                         path=path, field="/bench/reference_mps")
    tl, vl = t_ldv[sel], v_ldv[sel]
    if step_s is None:
        dt_ref = float(np.median(np.diff(t_ref))) if t_ref.size > 1 else 0.01
        dt_ldv = float(np.median(np.diff(tl))) if tl.size > 1 else 0.02
        step_s = min(dt_ref, dt_ldv) / 8.0
    x = vl - vl.mean()
    xn = math.sqrt(float(x @ x))

    def pearson(lags):
        out = np.empty(lags.size)
        chunk = max(1, int(2_000_000 // max(tl.size, 1)))
        for i0 in range(0, lags.size, chunk):
            lg = lags[i0:i0 + chunk]
            y = np.interp(tl[None, :] + lg[:, None], t_ref, v_ref)
            y -= y.mean(axis=1, keepdims=True)
            yn = np.sqrt(np.einsum("ij,ij->i", y, y))
            with np.errstate(invalid="ignore", divide="ignore"):
                out[i0:i0 + chunk] = (y @ x) / (yn * xn)
        return np.nan_to_num(out, nan=-1.0)

    # coarse grid (8 steps), then the fine grid around its maximum
    coarse = 8.0 * step_s
    n_c = int(math.ceil(max_lag_s / coarse))
    lags_c = np.arange(-n_c, n_c + 1) * coarse
    corr_c = pearson(lags_c)
    i_c = int(np.argmax(corr_c))
    if i_c in (0, lags_c.size - 1):
        raise InputError(f"the correlation peaks at the edge of the +-{max_lag_s:g} s lag "
                         "range: the time offset is larger (raise --max-lag) or the records "
                         "do not match", path=path, field="/bench/t",
                         value=float(lags_c[i_c]))
    centre = lags_c[i_c]
    lags_f = centre + np.arange(-16, 17) * step_s
    corr_f = pearson(lags_f)
    lags = np.concatenate([lags_c, lags_f])
    corr = np.concatenate([corr_c, corr_f])
    order = np.argsort(lags, kind="stable")
    lags, corr = lags[order], corr[order]
    i = int(np.argmax(corr_f))
    off = float(lags_f[i])
    if 0 < i < lags_f.size - 1:
        c_m, c_0, c_p = corr_f[i - 1], corr_f[i], corr_f[i + 1]
        den = c_m - 2 * c_0 + c_p
        if den < 0:
            off += 0.5 * (c_m - c_p) / den * step_s
    i = int(np.argmax(corr))
    return TimeOffset(offset_s=off, peak_corr=float(corr[i]), observable=True, lags_s=lags,
                      corr=corr)


# --------------------------------------------------------------------------------------------
# 2. robust weighted least squares
# --------------------------------------------------------------------------------------------
def _weights(u, loss):
    a = np.abs(u)
    if loss == "huber":
        return np.where(a <= _HUBER_C, 1.0, _HUBER_C / np.maximum(a, 1e-300))
    if loss == "tukey":
        return np.where(a < _TUKEY_C, (1 - (u / _TUKEY_C) ** 2) ** 2, 0.0)
    return np.ones_like(u)


def _psi_prime(u, loss):
    a = np.abs(u)
    if loss == "huber":
        return (a <= _HUBER_C).astype(float)
    if loss == "tukey":
        z = (u / _TUKEY_C) ** 2
        return np.where(a < _TUKEY_C, (1 - z) * (1 - 5 * z), 0.0)
    return np.ones_like(u)


def _irls(xw, yw, loss, *, beta0=None, max_iter=50, tol=1e-12):
    """IRLS on pre-whitened (xw, yw); returns beta, u, w, s."""
    if beta0 is None:
        beta = np.linalg.lstsq(xw, yw, rcond=None)[0]
    else:
        beta = np.asarray(beta0, float)
    losses = ["huber", "tukey"] if loss == "tukey" else [loss]
    s = 1.0
    w = np.ones(yw.size)
    for stage in losses:
        for _ in range(max_iter):
            r = yw - xw @ beta
            s = _mad_sigma(r)
            if not np.isfinite(s) or s <= 0:
                s = float(np.sqrt(np.mean(r ** 2))) or 1e-300
            w = _weights(r / s, stage)
            sw = np.sqrt(w)
            new = np.linalg.lstsq(xw * sw[:, None], yw * sw, rcond=None)[0]
            done = np.all(np.abs(new - beta) <= tol * (1 + np.abs(beta)))
            beta = new
            if done:
                break
    r = yw - xw @ beta
    u = r / s
    return beta, u, _weights(u, losses[-1]), s


def _tau_free_inflation(fit, v_ref, slope, loss):
    """Factor by which the (e[, c]) sigmas grow when the time offset tau is estimated too.

    The fit holds tau fixed at its estimate; but tau came from the same data, and on
    ramps a tau error looks like a scale error (v_ref(t + tau + dtau) = v_ref(t + tau) +
    dv_ref/dt dtau).  Linearising in dtau adds the column (1 + e) dv_ref/dt to the design;
    the ratio of the sandwich covariances with and without it (same weights, residuals and
    HAC lags) is the inflation.  Returns an array (p + 1,), >= 1: for (e[, c]) and, last,
    for tau (its sigma with e[, c] free against e[, c] held).
    """
    p = 2 if fit.fit_offset else 1
    ok = np.isfinite(slope)
    if ok.sum() <= p + 1:
        return np.ones(p + 1)
    sig = fit.sigma_mps[ok]
    cols = [v_ref[ok]] + ([np.ones(int(ok.sum()))] if fit.fit_offset else [])
    u = fit.residual_mps[ok] / sig / fit.scale_mad
    w = _weights(u, loss)
    psi, dpsi = u * w, _psi_prime(u, loss)

    def cov(x):
        xw = x / sig[:, None]
        try:
            bread = np.linalg.inv((xw * dpsi[:, None]).T @ xw)
        except np.linalg.LinAlgError:
            return None
        return bread @ _hac_meat(xw * psi[:, None], fit.hac_lags) @ bread

    fixed = cov(np.column_stack(cols))
    tau_only = cov(slope[ok][:, None])
    free = cov(np.column_stack(cols + [slope[ok]]))
    if fixed is None or free is None or tau_only is None:
        return np.ones(p + 1)
    d = np.diag(free)
    return np.sqrt(np.maximum(np.concatenate([d[:p] / np.diag(fixed), [d[-1] / tau_only[0, 0]]]),
                              1.0))


def _bartlett_lags(g, n):
    """HAC bandwidth: Newey-West's rule, lengthened while the residual ACF is significant."""
    nw = int(math.ceil(4 * (n / 100.0) ** (2.0 / 9.0)))
    if n < 20:
        return 0
    z = g - g.mean()
    var = float(z @ z)
    if var <= 0:
        return 0
    lim = 2.0 / math.sqrt(n)
    maxlag = min(n // 4, 2000)
    acf_lag = 0
    for k in range(1, maxlag):
        rho = float(z[:-k] @ z[k:]) / var
        if rho < lim:
            acf_lag = k - 1
            break
    else:
        acf_lag = maxlag
    if acf_lag == 0:
        # white residuals: no HAC correction needed
        return 0
    return int(min(max(nw, 2 * acf_lag), n // 4))


def _hac_meat(g, lags):
    s = g.T @ g
    for k in range(1, lags + 1):
        wk = 1.0 - k / (lags + 1.0)
        gk = g[:-k].T @ g[k:]
        s += wk * (gk + gk.T)
    return s


def _noise_model(v_ref, r):
    """Fit sigma^2(v) = a + b v^2 (a, b >= 0) to squared residuals, robustly."""
    from scipy.optimize import nnls

    s = _mad_sigma(r)
    keep = np.abs(r - np.median(r)) <= 5 * s if s > 0 else np.ones(r.size, bool)
    a_mat = np.column_stack([np.ones(keep.sum()), v_ref[keep] ** 2])
    coef, _ = nnls(a_mat, r[keep] ** 2)
    sig2 = coef[0] + coef[1] * v_ref ** 2
    if not np.all(sig2 > 0):
        floor = max(float(np.mean(r[keep] ** 2)), 1e-30)
        sig2 = np.maximum(sig2, 1e-6 * floor)
    return np.sqrt(sig2)


def fit_scale(v_ref, v_ldv, *, sigma_mps=None, fit_offset=False, loss="tukey",
              n_bootstrap=200, block_len=None, seed=0, path=None):
    """Robust weighted least-squares fit of v_ldv = (1 + e) v_ref + c.

    Parameters
    ----------
    v_ref, v_ldv : array_like, shape (n,)
        Reference speed at the LDV frame times and the nominal LDV speed, m/s,
        in time order (the HAC and block bootstrap use the order).
    sigma_mps : array_like, shape (n,), optional, keyword-only
        Per-frame 1-sigma of v_ldv, m/s (weights 1/sigma^2).  When absent (or not
        all finite and positive) a noise model sigma^2 = a + b v^2 is fitted to
        the residuals of a first unweighted fit.
    fit_offset : bool, keyword-only
        Also fit the speed offset c (a frequency offset c / k0).
    loss : {"huber", "tukey", "ls"}, keyword-only
        Robust loss (tuning constants 1.345 and 4.685: 95 % efficiency for
        Gaussian residuals) or ordinary weighted least squares.
    n_bootstrap : int, keyword-only
        Moving-block bootstrap replicates (0: none).
    block_len : int, optional, keyword-only
        Bootstrap block length in frames (default: max(2 * HAC lags, n^(1/3))).
    seed : int, keyword-only
        Seed of the bootstrap's generator.
    path : str, optional
        File named in errors.

    Returns
    -------
    ScaleFit

    Raises
    ------
    InputError
        If fewer than ``MIN_FRAMES`` frames are given, or ``fit_offset`` with a
        constant reference speed (scale and offset are then inseparable).
    """
    v_ref = np.asarray(v_ref, float)
    v_ldv = np.asarray(v_ldv, float)
    n = v_ref.size
    if loss not in ("huber", "tukey", "ls"):
        raise InputError("loss must be huber, tukey or ls", field="loss", value=loss)
    if n < MIN_FRAMES:
        raise InputError(f"fewer than {MIN_FRAMES} valid LDV frames overlap the reference",
                         path=path, field="/ldv/valid", value=n)
    if not (np.all(np.isfinite(v_ref)) and np.all(np.isfinite(v_ldv))):
        raise InputError("speeds must be finite", path=path, field="/ldv/velocity_mps")
    const, spread, level = _speed_is_constant(v_ref)
    if fit_offset and const:
        raise InputError(f"reference speed is constant (spread {spread:.3g} m/s at "
                         f"{level:.3g} m/s): scale factor and frequency offset are "
                         "inseparable; record several speeds or do not fit the offset",
                         path=path, field="/bench/reference_mps")
    if not np.any(np.abs(v_ref) > 0):
        raise InputError("reference speed is zero everywhere: the scale is unobservable",
                         path=path, field="/bench/reference_mps")
    x = v_ref[:, None] if not fit_offset else np.column_stack([v_ref, np.ones(n)])
    p = x.shape[1]
    # y - x: the parameter is (e, c) with v_ldv - v_ref = e v_ref + c
    y = v_ldv - v_ref
    sig = None if sigma_mps is None else np.asarray(sigma_mps, float)
    if sig is None or sig.shape != (n,) or not np.all(np.isfinite(sig) & (sig > 0)):
        beta0, u0, w0, s0 = _irls(x, y, loss if loss != "ls" else "huber")
        sig = _noise_model(v_ref, y - x @ beta0)
    xw = x / sig[:, None]
    yw = y / sig
    beta, u, w, s = _irls(xw, yw, loss)
    psi = u * w
    dpsi = _psi_prime(u, loss)
    # classical M-estimator covariance (Huber 1981, eq. 7.6.4 without the K correction)
    xtx = xw.T @ xw
    m_dpsi = max(float(np.mean(dpsi)), 1e-6)
    cov_iid = s ** 2 * (float(psi @ psi) / (n - p)) / m_dpsi ** 2 * np.linalg.inv(xtx)
    # sandwich with a Bartlett HAC middle term
    g = xw * psi[:, None]
    bread = np.linalg.inv((xw * dpsi[:, None]).T @ xw)
    lags = _bartlett_lags(psi, n)
    meat = _hac_meat(g, lags) * n / (n - p)
    cov_hac = s ** 2 * bread @ meat @ bread
    if lags == 0:
        cov = cov_iid
    else:
        cov = cov_hac
    infl = float(math.sqrt(cov[0, 0] / cov_iid[0, 0]))
    # moving-block bootstrap (pairs), refit from the estimate
    if block_len is None:
        block_len = int(max(2 * lags, math.ceil(n ** (1.0 / 3.0)), 1))
    block_len = int(min(max(block_len, 1), n))
    if n_bootstrap and n_bootstrap > 1:
        rng = np.random.default_rng(seed)
        n_blocks = int(math.ceil(n / block_len))
        reps = np.empty((int(n_bootstrap), p))
        offs = np.arange(block_len)
        for b in range(int(n_bootstrap)):
            starts = rng.integers(0, n - block_len + 1, n_blocks)
            idx = (starts[:, None] + offs[None, :]).ravel()[:n]
            reps[b] = _irls(xw[idx], yw[idx], loss, beta0=beta, max_iter=20, tol=1e-9)[0]
        sig_boot = reps.std(axis=0, ddof=1)
    else:
        sig_boot = np.full(p, np.nan)
    resid = y - x @ beta
    return ScaleFit(scale_error=float(beta[0]), offset_mps=float(beta[1]) if fit_offset else 0.0,
                    fit_offset=bool(fit_offset), cov=cov, cov_iid=cov_iid,
                    sigma_bootstrap=sig_boot, residual_mps=resid, sigma_mps=sig,
                    robust_weight=w, scale_mad=float(s), hac_lags=int(lags),
                    autocorr_inflation=infl, block_len=block_len,
                    n_used=int(np.count_nonzero(w > 0)), loss=loss)


# --------------------------------------------------------------------------------------------
# 3. plateaus and linearity
# --------------------------------------------------------------------------------------------
def detect_plateaus(t_ref, v_ref, *, window_s=0.5, min_duration_s=1.0, rel_tol=2e-3,
                    abs_tol_mps=None):
    """Stretches of constant reference speed.

    A reference sample is *still* when the range (max - min) of the reference
    over a centred window of ``window_s`` stays below ``max(abs_tol, rel_tol |v|)``;
    runs of still samples lasting ``min_duration_s`` or more are plateaus.

    Parameters
    ----------
    t_ref, v_ref : array_like, shape (k,)
        Reference time stamps (s) and speeds (m/s).
    window_s, min_duration_s : float, keyword-only
        Window of the range test and shortest plateau, s.
    rel_tol : float, keyword-only
        Relative tolerance of the range test.
    abs_tol_mps : float, optional, keyword-only
        Absolute tolerance, m/s (default: 6 times the reference's sample-to-sample
        noise, estimated from the MAD of its differences, plus 1e-6 m/s).

    Returns
    -------
    list of Plateau
    """
    from scipy.ndimage import maximum_filter1d, minimum_filter1d

    t_ref = np.asarray(t_ref, float)
    v_ref = np.asarray(v_ref, float)
    if t_ref.size < 3:
        return []
    dt = float(np.median(np.diff(t_ref)))
    size = max(3, int(round(window_s / dt)) | 1)
    if abs_tol_mps is None:
        abs_tol_mps = 6.0 * _mad_sigma(np.diff(v_ref)) / math.sqrt(2.0) + 1e-6
    rng = maximum_filter1d(v_ref, size, mode="nearest") - minimum_filter1d(v_ref, size,
                                                                           mode="nearest")
    still = rng <= np.maximum(abs_tol_mps, rel_tol * np.abs(v_ref))
    out = []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        t0, t1 = t_ref[a], t_ref[b - 1]
        if t1 - t0 >= min_duration_s:
            out.append(Plateau(float(t0), float(t1), float(np.median(v_ref[a:b]))))
    return out


def linearity(t, v_ref, residual_mps, *, plateaus=None, n_bins=10, weight=None):
    """Residuals grouped by speed: per plateau when given, else in speed bins.

    Parameters
    ----------
    t, v_ref, residual_mps : array_like, shape (n,)
        Frame times (s, in the LDV's time base), reference speeds and residuals (m/s).
    plateaus : list of Plateau, optional, keyword-only
        Plateaus in the same time base as ``t``.
    n_bins : int, keyword-only
        Speed bins when there are no plateaus.
    weight : array_like of bool, optional, keyword-only
        Frames to include (default all; e.g. the non-rejected ones).

    Returns
    -------
    Linearity
    """
    t = np.asarray(t, float)
    v_ref = np.asarray(v_ref, float)
    r = np.asarray(residual_mps, float)
    keep = np.ones(t.size, bool) if weight is None else np.asarray(weight, bool)
    groups = []
    if plateaus:
        kind = "plateau"
        for p in plateaus:
            m = keep & (t >= p.t_start) & (t <= p.t_end)
            groups.append((m, p.level_mps, p.t_start, p.t_end))
    else:
        kind = "bin"
        vk = v_ref[keep]
        if vk.size:
            bins = np.linspace(vk.min(), vk.max(), n_bins + 1)
            idx = np.clip(np.searchsorted(bins, v_ref, side="right") - 1, 0, n_bins - 1)
            for j in range(n_bins):
                m = keep & (idx == j)
                groups.append((m, float(np.mean(v_ref[m])) if m.any() else np.nan,
                               np.nan, np.nan))
    cols = {k: [] for k in ("speed", "mean", "sem", "std", "ppm", "n", "t0", "t1")}
    for m, level, t0, t1 in groups:
        k = int(m.sum())
        if k == 0:
            continue
        rr = r[m]
        mean = float(rr.mean())
        std = float(rr.std(ddof=1)) if k > 1 else float("nan")
        cols["speed"].append(level)
        cols["mean"].append(mean)
        cols["std"].append(std)
        cols["sem"].append(std / math.sqrt(k) if k > 1 else float("nan"))
        cols["ppm"].append(mean / level * 1e6 if level else float("nan"))
        cols["n"].append(k)
        cols["t0"].append(t0)
        cols["t1"].append(t1)
    a = {k: np.asarray(v, dtype=int if k == "n" else float) for k, v in cols.items()}
    return Linearity(kind=kind, speed_mps=a["speed"], mean_residual_mps=a["mean"],
                     sem_mps=a["sem"], std_mps=a["std"], rel_residual_ppm=a["ppm"], n=a["n"],
                     t_start=a["t0"], t_end=a["t1"])


# --------------------------------------------------------------------------------------------
# the whole session
# --------------------------------------------------------------------------------------------
def _track_k0(track, path=None):
    wl, th = float(track.wavelength_m), float(track.beam_angle_deg)
    if not (math.isfinite(wl) and wl > 0):
        raise InputError("track needs a positive wavelength_m attribute", path=path,
                         field="/ldv wavelength_m", value=wl)
    if not (math.isfinite(th) and 0 <= th < 90):
        raise InputError("track needs beam_angle_deg in [0, 90)", path=path,
                         field="/ldv beam_angle_deg", value=th)
    return nominal_scale_factor(wl, th)


def _check_reference(t_ref, v_ref, path):
    t_ref = np.asarray(t_ref, float)
    v_ref = np.asarray(v_ref, float)
    if t_ref.ndim != 1 or t_ref.size < 2:
        raise InputError("reference needs at least 2 samples", path=path, field="/bench/t",
                         value=int(t_ref.size))
    if v_ref.shape != t_ref.shape:
        raise InputError(f"shape {v_ref.shape} differs from /bench/t's {t_ref.shape}",
                         path=path, field="/bench/reference_mps")
    if not np.all(np.isfinite(t_ref)):
        raise InputError("time stamps must be finite", path=path, field="/bench/t")
    d = np.diff(t_ref)
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0))
        raise InputError("time stamps must increase", path=path, field="/bench/t",
                         value=float(t_ref[i + 1]))
    if not np.all(np.isfinite(v_ref)):
        i = int(np.argmax(~np.isfinite(v_ref)))
        raise InputError("reference speeds must be finite", path=path,
                         field="/bench/reference_mps", value=float(v_ref[i]))
    return t_ref, v_ref


def calibrate_bench(t_ref, reference_mps, track, *, time_offset="auto", fit_offset=False,
                    loss="tukey", n_bootstrap=200, max_lag_s=2.0, seed=0, source="",
                    path=None, progress=False):
    """Bench calibration: time offset, scale (and frequency offset), linearity, uncertainty.

    Parameters
    ----------
    t_ref, reference_mps : array_like, shape (k,)
        Reference time stamps (s, increasing) and surface speed (m/s).
    track : ldvsig.track.Track
        The LDV track with nominal parameters (its wavelength_m and beam_angle_deg
        give k0).
    time_offset : "auto" or float, keyword-only
        "auto": estimate tau by cross-correlation (raises at constant speed);
        a number: use that tau, s.
    fit_offset : bool, keyword-only
        Fit a frequency offset as well (needs several speeds).
    loss : {"huber", "tukey", "ls"}, keyword-only
    n_bootstrap : int, keyword-only
        Block-bootstrap replicates for the second uncertainty estimate.
    max_lag_s : float, keyword-only
        Largest |tau| searched, s.
    seed : int, keyword-only
    source : str, keyword-only
        Recorded as the calibration's source.
    path : str, optional
        File named in errors.
    progress : bool, keyword-only
        Unused (the fit takes well under a second); kept for the common signature.

    Returns
    -------
    BenchResult

    Raises
    ------
    InputError
        No valid frames, no overlap between reference and LDV times, constant
        speed with ``time_offset="auto"`` or ``fit_offset``, too few frames.
    """
    t_ref, v_ref = _check_reference(t_ref, reference_mps, path)
    k0 = _track_k0(track, path)
    ok = track.valid & np.isfinite(track.velocity_mps) & np.isfinite(track.t)
    if not ok.any():
        raise InputError("no valid LDV frames", path=path, field="/ldv/valid",
                         value=f"0 of {len(track)}")
    tl, vl = track.t[ok], track.velocity_mps[ok]
    sl = track.velocity_sigma_mps[ok]
    lo, hi = max(tl[0], t_ref[0]), min(tl[-1], t_ref[-1])
    if hi - lo <= 0 or np.count_nonzero((tl >= t_ref[0]) & (tl <= t_ref[-1])) < MIN_FRAMES:
        raise InputError(f"no overlap between reference times [{t_ref[0]:.6g}, "
                         f"{t_ref[-1]:.6g}] s and valid LDV times [{tl[0]:.6g}, "
                         f"{tl[-1]:.6g}] s", path=path, field="/bench/t")
    if isinstance(time_offset, str):
        if time_offset != "auto":
            raise InputError("time_offset must be 'auto' or a number", field="time_offset",
                             value=time_offset)
        lag = min(float(max_lag_s), 0.25 * (hi - lo))
        tofs = estimate_time_offset(tl, vl, t_ref, v_ref, max_lag_s=lag, path=path)
    else:
        tau = float(time_offset)
        if not math.isfinite(tau):
            raise InputError("time offset must be finite", field="time_offset", value=tau)
        tofs = TimeOffset(offset_s=tau, peak_corr=float("nan"),
                          observable=not _speed_is_constant(v_ref)[0],
                          lags_s=np.empty(0), corr=np.empty(0))
    tau = tofs.offset_s
    dv_ref = np.gradient(v_ref, t_ref)

    def select(tau):
        vr = reference_at(tl, t_ref, v_ref, offset_s=tau)
        inside = np.isfinite(vr)
        if inside.sum() < MIN_FRAMES:
            raise InputError(f"no overlap between reference times [{t_ref[0]:.6g}, "
                             f"{t_ref[-1]:.6g}] s and LDV times shifted by {tau:.4g} s",
                             path=path, field="/bench/t", value=int(inside.sum()))
        return inside, vr[inside]

    inside, r_use = select(tau)
    if isinstance(time_offset, str):
        # Gauss-Newton refinement of tau on the robust fit's residuals (the correlation
        # peak is not the least-squares optimum once the parabola's bias matters)
        for _ in range(6):
            fit0 = fit_scale(r_use, vl[inside], sigma_mps=sl[inside], fit_offset=fit_offset,
                             loss=loss, n_bootstrap=0, path=path)
            slope = (1.0 + fit0.scale_error) * reference_at(tl[inside], t_ref, dv_ref,
                                                            offset_s=tau)
            wgt = fit0.robust_weight / fit0.sigma_mps ** 2
            ok_s = np.isfinite(slope)
            den = float(np.sum(wgt[ok_s] * slope[ok_s] ** 2))
            if den <= 0:
                break
            # joint Gauss-Newton step in (e[, c], tau): on ramps e and tau correlate, and a
            # step in tau alone (e held) would converge only geometrically
            sw = np.sqrt(wgt[ok_s])
            cols = [r_use[ok_s]] + ([np.ones(int(ok_s.sum()))] if fit_offset else []) + \
                [slope[ok_s]]
            sol = np.linalg.lstsq(np.column_stack(cols) * sw[:, None],
                                  fit0.residual_mps[ok_s] * sw, rcond=None)[0]
            step = float(sol[-1])
            step = float(np.clip(step, -2.0 * (tofs.lags_s[1] - tofs.lags_s[0])
                                 if tofs.lags_s.size > 1 else -1e-3,
                                 2.0 * (tofs.lags_s[1] - tofs.lags_s[0])
                                 if tofs.lags_s.size > 1 else 1e-3))
            tau += step
            inside, r_use = select(tau)
            if abs(step) < 1e-7:
                break
        tofs = dataclasses.replace(tofs, offset_s=tau)
    t_use, v_use = tl[inside], vl[inside]
    fit = fit_scale(r_use, v_use, sigma_mps=sl[inside], fit_offset=fit_offset, loss=loss,
                    n_bootstrap=n_bootstrap, seed=seed, path=path)
    e = fit.scale_error
    k = k0 / (1.0 + e)
    f_off = fit.offset_mps / k0 if fit_offset else 0.0
    # the time offset was estimated from the same data: its uncertainty widens (e, c)
    infl_tau = np.ones(3 if fit_offset else 2)
    if tofs.observable and isinstance(time_offset, str):
        slope_tau = (1.0 + e) * reference_at(t_use, t_ref, dv_ref, offset_s=tau)
        infl_tau = _tau_free_inflation(fit, r_use, slope_tau, loss)
    sig_e = fit.sigma_scale_error * float(infl_tau[0])
    sigmas = {"scale_error": sig_e,
              "scale_factor_mps_per_hz": k0 * sig_e / (1.0 + e) ** 2}
    if fit_offset:
        sigmas["frequency_offset_hz"] = fit.sigma_offset_mps * float(infl_tau[1]) / k0
    plateaus_ref = detect_plateaus(t_ref, v_ref)
    # plateaus in the LDV time base: reference time t + tau <-> LDV time t
    plateaus = [Plateau(p.t_start - tau, p.t_end - tau, p.level_mps) for p in plateaus_ref]
    corrected = (v_use - fit.offset_mps) / (1.0 + e)
    resid = corrected - r_use
    lin = linearity(t_use, r_use, resid, plateaus=plateaus, weight=fit.robust_weight > 0)
    # Cramer-Rao-type 1-sigma of tau: the residual noise against the reference's slope
    sig_tau = float("nan")
    if tofs.observable and isinstance(time_offset, str):
        slope = (1.0 + e) * reference_at(t_use, t_ref, dv_ref, offset_s=tau)
        keep = (fit.robust_weight > 0) & np.isfinite(slope)
        info = float(np.sum((slope[keep] / (fit.sigma_mps[keep] * fit.scale_mad)) ** 2))
        if info > 0:
            sig_tau = fit.autocorr_inflation / math.sqrt(info) * float(infl_tau[-1])
    extra = {
        "time_offset_s": float(tau),
        "time_offset_sigma_s": sig_tau,
        "time_offset_observable": bool(tofs.observable),
        "time_offset_peak_corr": tofs.peak_corr,
        "scale_error_sigma_iid": float(math.sqrt(fit.cov_iid[0, 0])),
        "scale_error_sigma_bootstrap": float(fit.sigma_bootstrap[0] * infl_tau[0]),
        "scale_error_sigma_tau_fixed": float(fit.sigma_scale_error),
        "time_offset_sigma_inflation": float(infl_tau[0]),
        "autocorr_inflation": fit.autocorr_inflation,
        "hac_lags": fit.hac_lags,
        "bootstrap_block_len": fit.block_len,
        "n_frames": int(t_use.size),
        "n_used": fit.n_used,
        "n_rejected": int(t_use.size - fit.n_used),
        "residual_rms_mps": float(np.sqrt(np.mean(resid[fit.robust_weight > 0] ** 2))),
        "normalised_residual_scale": fit.scale_mad,
        "loss": loss,
        "nominal_scale_factor_mps_per_hz": k0,
        "wavelength_m": float(track.wavelength_m),
        "beam_angle_deg": float(track.beam_angle_deg),
        "linearity_kind": lin.kind,
        "linearity_max_ppm": lin.max_abs_ppm,
        "linearity": [{"speed_mps": float(s), "mean_residual_mps": float(m),
                       "sem_mps": float(se), "rel_residual_ppm": float(pp), "n": int(nn)}
                      for s, m, se, pp, nn in zip(lin.speed_mps, lin.mean_residual_mps,
                                                  lin.sem_mps, lin.rel_residual_ppm, lin.n,
                                                  strict=True)],
    }
    if fit_offset:
        extra["frequency_offset_hz_sigma_bootstrap"] = float(fit.sigma_bootstrap[1]
                                                             * infl_tau[1] / k0)
    extra = {kk: (None if isinstance(v, float) and not math.isfinite(v) else v)
             for kk, v in extra.items()}
    cal = Calibration(scale_error=e, scale_factor_mps_per_hz=k, frequency_offset_hz=f_off,
                      sigmas=sigmas, method="bench-irls-" + loss, source=str(source),
                      extra=extra)
    return BenchResult(calibration=cal, time_offset=tofs, fit=fit, linearity=lin,
                       plateaus=plateaus, t=t_use, v_ldv=v_use, v_ref=r_use,
                       residual_mps=resid, k0=k0)


# --------------------------------------------------------------------------------------------
# apply and residuals
# --------------------------------------------------------------------------------------------
def apply_calibration(track, cal):
    """The track with calibrated speeds: v = (v_nominal - k0 f_off) / (1 + e).

    ``f_doppler_hz`` is kept (it is what was measured); ``velocity_sigma_mps``
    is scaled by 1 / (1 + e).  The track's attrs record the calibration applied,
    and applying a second one raises.

    Parameters
    ----------
    track : ldvsig.track.Track
        A track with nominal parameters.
    cal : ldvsig.ldv_params.Calibration

    Returns
    -------
    ldvsig.track.Track

    Raises
    ------
    InputError
        If the track already carries a calibration, or a frequency offset must be
        removed but k0 is unknown.
    """
    applied = applied_calibration(track.attrs)
    if applied:
        raise InputError("track already has a calibration applied; applying another would "
                         "scale it twice", field=CALIBRATED_ATTR, value=applied)
    check_calibration_geometry(cal, wavelength_m=track.wavelength_m,
                               beam_angle_deg=track.beam_angle_deg, where="the track")
    e = float(cal.scale_error)
    off = 0.0
    if cal.frequency_offset_hz:
        wl, th = float(track.wavelength_m), float(track.beam_angle_deg)
        if math.isfinite(wl) and math.isfinite(th):
            k0 = nominal_scale_factor(wl, th)
        elif cal.scale_factor_mps_per_hz:
            k0 = cal.scale_factor_mps_per_hz * (1.0 + e)
        else:
            raise InputError("cannot remove a frequency offset: k0 unknown",
                             field="wavelength_m", value=wl)
        off = k0 * float(cal.frequency_offset_hz)
    attrs = dict(track.attrs)
    attrs["calibration_scale_error"] = e
    attrs["calibration_frequency_offset_hz"] = float(cal.frequency_offset_hz)
    attrs["calibration_method"] = cal.method
    attrs[CALIBRATED_ATTR] = calibration_label(cal)      # the one marker (ldvsig.ldv_params)
    return dataclasses.replace(track, velocity_mps=(track.velocity_mps - off) / (1.0 + e),
                               velocity_sigma_mps=track.velocity_sigma_mps / abs(1.0 + e),
                               attrs=attrs)


def bench_residuals(track, t_ref, reference_mps, cal, *, time_offset_s=None):
    """Residuals of a calibrated track against a reference: corrected minus reference.

    Parameters
    ----------
    track : ldvsig.track.Track
        Track with nominal parameters (the calibration is applied here).
    t_ref, reference_mps : array_like
        Reference time stamps (s) and speeds (m/s).
    cal : ldvsig.ldv_params.Calibration
    time_offset_s : float, optional, keyword-only
        tau, s (default: ``cal.extra["time_offset_s"]`` or 0).

    Returns
    -------
    t : ndarray
        Valid frame times inside the reference, s.
    residual_mps : ndarray
        Calibrated LDV speed minus reference, m/s.
    """
    if time_offset_s is None:
        time_offset_s = float(cal.extra.get("time_offset_s") or 0.0)
    cor = apply_calibration(track, cal)
    ok = cor.valid & np.isfinite(cor.velocity_mps)
    vr = reference_at(cor.t[ok], np.asarray(t_ref, float), np.asarray(reference_mps, float),
                      offset_s=time_offset_s)
    m = np.isfinite(vr)
    return cor.t[ok][m], cor.velocity_mps[ok][m] - vr[m]


# --------------------------------------------------------------------------------------------
# files
# --------------------------------------------------------------------------------------------
def load_bench_session(path, *, process_config=None, progress=False):
    """Read a bench session file (the spec's ``/bench`` and ``/ldv``).

    When ``/ldv`` holds raw captures (``/ldv/captures/*``) they are run through
    :func:`ldvsig.pipeline.process_capture` first.

    Parameters
    ----------
    path : str or os.PathLike
    process_config : ldvsig.pipeline.ProcessConfig, optional, keyword-only
        Pipeline settings for raw captures (default: the pipeline's defaults with
        the speed range 0.5 min|v_ref| .. 1.25 max|v_ref|).
    progress : bool, keyword-only

    Returns
    -------
    BenchSession

    Raises
    ------
    InputError
        Missing file, group or dataset; bad time stamps; an /ldv without a track
        or captures.
    """
    path = Path(path)
    with open_h5_read(path) as f:
        for key in ("bench/t", "bench/reference_mps"):
            if key not in f:
                raise InputError("missing dataset of the bench session", path=path,
                                 field=f"/{key}")
        t_ref = np.asarray(f["bench/t"][()], float).ravel()
        v_ref = np.asarray(f["bench/reference_mps"][()], float).ravel()
        if "ldv" not in f:
            raise InputError("missing group of the LDV record", path=path, field="/ldv")
        g = f["ldv"]
        truth = {k: _plain(v) for k, v in f["truth"].attrs.items()} if "truth" in f else {}
        has_track = "t" in g or "velocity_mps" in g
        has_caps = "captures" in g and len(g["captures"]) > 0
        if has_track:
            track = read_track(g, path=str(path))
            attrs = dict(g.attrs)
            if not math.isfinite(track.wavelength_m) and "wavelength_m" in attrs:
                track = dataclasses.replace(track, wavelength_m=float(attrs["wavelength_m"]))
        elif not has_caps:
            raise InputError("/ldv holds neither a velocity track (t, velocity_mps, valid) "
                             "nor captures", path=path, field="/ldv")
    _check_reference(t_ref, v_ref, str(path))
    if has_track:
        return BenchSession(t_ref, v_ref, track, str(path), False, truth)
    track = _process_captures(path, process_config, progress, v_ref)
    return BenchSession(t_ref, v_ref, track, str(path), True, truth)


def _plain(v):
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return v


def _process_captures(path, config, progress, v_ref):
    from ldvsig import pipeline
    from ldvsig.capture import list_captures

    infos = list_captures(path)  # validates the captures (InputError on bad ones)
    if config is None:
        # the Doppler band from the reference's speed range (the bench knows it)
        vmax = float(np.max(np.abs(v_ref)))
        vmin = float(np.min(np.abs(v_ref)))
        config = pipeline.ProcessConfig(min_speed_mps=0.5 * vmin, max_speed_mps=1.25 * vmax)
    track = pipeline.process_capture(str(path), config, progress=progress)
    if not math.isfinite(track.wavelength_m):
        track = dataclasses.replace(track, wavelength_m=infos[0].wavelength_m,
                                    beam_angle_deg=infos[0].beam_angle_deg)
    return track


def calibrate_bench_file(path, *, process_config=None, progress=False, **kwargs):
    """:func:`load_bench_session` then :func:`calibrate_bench`; returns (BenchResult, session)."""
    sess = load_bench_session(path, process_config=process_config, progress=progress)
    res = calibrate_bench(sess.t_ref, sess.reference_mps, sess.track, path=str(path),
                          source=kwargs.pop("source", str(path)), progress=progress, **kwargs)
    return res, sess
