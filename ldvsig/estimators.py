"""Line estimators: speckle Doppler lines on Welch PSDs, tones on one DFT.

Speckle line (on an averaged periodogram, see :class:`ldvsig.spectrum.Welch`)
-------------------------------------------------------------------------------
``"moment"``
    Noise-corrected spectral moments: centroid and width of ``P - floor`` in a
    window of +-3 widths about the line, iterated (Zrnic, "Estimation of
    spectral moments for weather echoes", IEEE Trans. Geosci. Electron. 17(4)
    113-128, 1979; Frehlich & Yadlowsky, "Performance of mean-frequency
    estimators for Doppler radar and lidar", J. Atmos. Oceanic Technol. 11(5)
    1217-1230, 1994).  The truncation of the window and the window's
    spectral kernel are corrected for.
``"whittle"``
    Maximum-likelihood fit of ``N + A exp(-(f - f0)^2 / (2 s^2))`` to the
    averaged periodogram on a local band, using the gamma likelihood of a
    K-average periodogram bin (each bin ``S chi2(2K) / 2K``): minimise
    ``sum_k ln S_k + P_k / S_k`` (Whittle, "Estimation and information in
    stationary time series", Ark. Mat. 2, 423-434, 1953; the K-average
    periodogram is gamma distributed, Percival & Walden 1993).  Fisher scoring in
    ``(f0, ln s, ln A, ln N)``; the covariance is the inverse Fisher
    information ``K sum_k dS_k dS_k^T / S_k^2``, inflated by the window's bin
    correlation factor.  A line narrower than :data:`NARROW_LINE_BINS` is fitted as
    the Gaussian convolved with the window's spectral kernel (the periodogram's
    expectation, :class:`SpectralKernel`) when the kernel is given: the Gaussian of
    the kernel-broadened width would misplace it with its place between bins.

Tones (on the DFT of one frame)
-------------------------------
``"parabolic"`` (on ``|X|``), ``"gaussian"`` (parabola on ``ln |X|``),
``"jacobsen"``, ``"quinn2"``, ``"macleod"``, ``"candan"``, ``"aboutanios"``;
references in :func:`estimate_tone`.

Bounds
------
:func:`tone_crb_hz` (Rife & Boorstyn 1974), :func:`centroid_limit_hz`
(Frehlich & Yadlowsky 1994) and :func:`speckle_crb_hz` (Whittle information of
a Gaussian line in white noise).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import _special  # not scipy.special: 0.2-0.4 s to import
from .errors import InputError

__all__ = ["LineEstimate", "estimate_line", "SpectralKernel", "spectral_kernel",
           "NARROW_LINE_BINS", "estimate_tone", "tone_crb_hz", "tone_sigma_hz",
           "tone_speckle_sigma_hz", "TONE_EFFICIENCY",
           "centroid_limit_hz", "centroid_limit", "speckle_crb_hz", "chirp_sigma_hz",
           "ESTIMATORS",
           "SPECKLE_ESTIMATORS", "TONE_ESTIMATORS"]

SPECKLE_ESTIMATORS = ("moment", "whittle")
TONE_ESTIMATORS = ("parabolic", "gaussian", "jacobsen", "quinn2", "macleod", "candan",
                   "aboutanios")
ESTIMATORS = SPECKLE_ESTIMATORS + TONE_ESTIMATORS

_SQRT2PI = np.sqrt(2.0 * np.pi)

#: Gauss-Hermite order of the kernel-convolved line model (a Gaussian line of rms width
#: up to ``NARROW_LINE_BINS`` convolved with the window's kernel): 24 nodes hold the
#: Hann model to 2e-8 of its peak there (5e-7 at 1.2 bins; tests/test_estimators.py)
_GH_NODES = 24
#: Line rms width (kernel removed), bins, below which the Whittle fit models the line
#: as a Gaussian convolved with the window's spectral kernel (:class:`SpectralKernel`)
#: instead of a Gaussian of the kernel-broadened variance.  Above it the two agree: the
#: Gaussian model's bias falls with the width like the aliasing of a sampled Gaussian,
#: measured under 1e-4 bins from 0.9 bins (``benchmarks/linearity.py``).
NARROW_LINE_BINS = 1.0


@dataclasses.dataclass(frozen=True, eq=False)
class SpectralKernel:
    """A window's spectral kernel ``|W(nu)|^2``, unit area, on a fine grid of bins.

    The expected periodogram of a stationary process of spectrum ``S`` is ``S``
    convolved with this kernel (Percival & Walden, "Spectral Analysis for Physical
    Applications", CUP 1993, ch. 6; overlap and averaging leave the expectation
    unchanged): a Welch bin ``k`` of a line of power ``P`` (V^2) and shape ``g`` reads
    ``P / df int g(nu) K(k - nu) dnu`` on top of the floor.  Values and slopes are
    tabulated every ``step_bins`` over ``|nu| <= radius_bins`` (zero beyond) and
    read by cubic Hermite interpolation (:meth:`__call__`).  Made by
    :func:`spectral_kernel` (``Welch.spectral_kernel``).

    Attributes
    ----------
    step_bins : float
        Grid step, bins.
    radius_bins : float
        Half-width of the table, bins.
    values : ndarray
        ``K(nu)`` on ``nu = -radius_bins + i step_bins``, 1/bin (unit area over all nu).
    slopes : ndarray
        ``dK/dnu`` there, 1/bin^2.
    """

    step_bins: float
    radius_bins: float
    values: np.ndarray
    slopes: np.ndarray

    def __post_init__(self):
        # cubic Hermite coefficients per grid interval, a zero interval padded each side
        h = self.step_bins
        y0, y1 = self.values[:-1], self.values[1:]
        m0, m1 = self.slopes[:-1] * h, self.slopes[1:] * h
        c = np.stack([y0, m0, 3 * (y1 - y0) - 2 * m0 - m1, 2 * (y0 - y1) + m0 + m1])
        c = np.pad(c, ((0, 0), (1, 1)))
        object.__setattr__(self, "_coef", c)

    def __call__(self, nu):
        """``(K(nu), dK/dnu(nu))`` by cubic Hermite interpolation (0 outside the table)."""
        h = self.step_bins
        c = self._coef
        z = (np.asarray(nu, dtype=float) + self.radius_bins) / h + 1.0
        z = np.clip(z, 0.0, c.shape[1] - 1e-9)
        i = z.astype(np.intp)
        t = z - i
        c0, c1, c2, c3 = c[0, i], c[1, i], c[2, i], c[3, i]
        k = ((c3 * t + c2) * t + c1) * t + c0
        dk = ((3 * c3 * t + 2 * c2) * t + c1) / h
        return k, dk


def spectral_kernel(window, nfft=None, *, oversample=32, radius_bins=64):
    """The spectral kernel of a Welch window: :class:`SpectralKernel`.

    ``K(nu) = |W(nu)|^2 / (nfft sum w^2)`` with ``W(nu) = sum_n w_n e^{-2 pi j nu n /
    nfft}`` the window's DTFT at ``nu`` bins, and its slope ``2 Re(conj(W) dW/dnu)``,
    both exact on the grid (zero-padded FFTs of ``w_n`` and ``n w_n``).  By Parseval
    ``K`` has unit area over all ``nu``.

    Parameters
    ----------
    window : array_like, shape (nperseg,)
        Window samples.
    nfft : int, optional
        FFT length (default ``nperseg``).
    oversample : int
        Grid points per bin.
    radius_bins : int
        Half-width of the table, bins.
    """
    w = np.asarray(window, dtype=float)
    if w.ndim != 1 or w.size < 2:
        raise InputError("window must be 1-D with at least 2 samples", field="window",
                         value=w.shape)
    nfft = w.size if nfft is None else int(nfft)
    over = int(oversample)
    rad = int(radius_bins)
    nfine = nfft * over
    n = np.arange(w.size)
    wf = np.fft.fft(w, nfine)
    dwf = np.fft.fft(-2j * np.pi * n / nfft * w, nfine)
    idx = np.arange(-rad * over, rad * over + 1) % nfine
    norm = nfft * float((w * w).sum())
    vals = np.abs(wf[idx]) ** 2 / norm
    slopes = 2.0 * np.real(np.conj(wf[idx]) * dwf[idx]) / norm
    return SpectralKernel(step_bins=1.0 / over, radius_bins=float(rad), values=vals,
                          slopes=slopes)


@dataclasses.dataclass(frozen=True)
class LineEstimate:
    """A spectral line's estimate, one entry per frame (arrays of the frames' shape).

    Attributes
    ----------
    f_hz : ndarray
        Line frequency (centroid / fitted centre / tone frequency), Hz.
    width_hz : ndarray
        Line standard deviation (Gaussian sigma, window kernel removed), Hz;
        0 for tones.
    snr_db : ndarray
        Spectral peak over noise floor, dB (the track's ``snr_db``): for lines
        the fitted peak density over the floor density, for tones
        ``eta = A^2 / (2 sigma^2)`` (per-sample SNR).
    sigma_f_hz : ndarray
        1-sigma uncertainty of ``f_hz``, Hz (NaN if ``n_averages`` unknown).
    power : ndarray
        Line power, V^2 (tones: ``A^2 / 2``).
    ok : ndarray of bool
        Estimate computed and the line detected; False means: do not use.
    floor : ndarray
        Noise floor density used or fitted, V^2/Hz.
    n_iter : ndarray of int
        Iterations used.
    method : str
        Estimator name.
    """

    f_hz: np.ndarray
    width_hz: np.ndarray
    snr_db: np.ndarray
    sigma_f_hz: np.ndarray
    power: np.ndarray
    ok: np.ndarray
    floor: np.ndarray
    n_iter: np.ndarray
    method: str = ""

    def __getitem__(self, idx):
        """The estimate of frame(s) ``idx``."""
        vals = {f.name: getattr(self, f.name)[idx] for f in dataclasses.fields(self)
                if f.name != "method"}
        return LineEstimate(method=self.method, **vals)


# ----------------------------------------------------------------------- bounds
def tone_crb_hz(snr_linear_eta, n, fs):
    """Cramer-Rao bound on the frequency of a real tone in white noise (1 sigma, Hz).

    ``var(omega) >= 12 / (eta N (N^2 - 1))`` rad^2/sample^2 with
    ``eta = A^2 / (2 sigma^2)`` (Rife & Boorstyn, "Single-tone parameter
    estimation from discrete-time observations", IEEE Trans. Inf. Theory 20(5)
    591-598, 1974); in Hz ``sigma_f = sqrt(var) fs / (2 pi)``.

    Parameters
    ----------
    snr_linear_eta : float or array_like
        eta = A^2 / (2 sigma^2), linear.
    n : int
        Number of samples.
    fs : float
        Sample rate, Hz.
    """
    eta = np.asarray(snr_linear_eta, dtype=float)
    n = float(n)
    with np.errstate(divide="ignore"):
        return np.sqrt(12.0 / (eta * n * (n * n - 1.0))) * fs / (2.0 * np.pi)


def centroid_limit_hz(sigma_f_hz, T_s, *, snr_peak=None, halfwidth=None):
    """Standard deviation of the spectral-centroid frequency estimate, Hz.

    With no noise and an unlimited window this is the speckle limit
    ``sqrt(sigma_f / (4 sqrt(pi) T))`` of Frehlich & Yadlowsky (J. Atmos.
    Oceanic Technol. 11, 1217, 1994, high-SNR limit).  For a finite peak
    SNR ``r = S(f0) / N`` and a window of +-``halfwidth`` sigmas it is the same
    periodogram calculation with the noise kept:
    ``var = sigma / (2 pi r^2 T) int_{-a}^{a} u^2 (r e^{-u^2/2} + 1)^2 du``
    (bins independent, resolution 1/T; reduces to the above for r, a -> inf).

    Parameters
    ----------
    sigma_f_hz : float or array_like
        Line standard deviation, Hz.
    T_s : float
        Observation time, s.
    snr_peak : float, optional
        Peak spectral density over noise density (linear); None = no noise.
    halfwidth : float, optional
        Window half-width in sigmas (default: unlimited, or 3 with noise).
    """
    sig = np.asarray(sigma_f_hz, dtype=float)
    if snr_peak is None and halfwidth is None:
        return np.sqrt(sig / (4.0 * np.sqrt(np.pi) * T_s))
    a = 3.0 if halfwidth is None else float(halfwidth)
    u = np.linspace(-a, a, 4001)
    du = u[1] - u[0]
    if snr_peak is None:
        integrand = u ** 2 * np.exp(-u ** 2)
        integral = np.sum(integrand) * du
        return np.sqrt(sig / (2 * np.pi * T_s) * integral)
    r = np.asarray(snr_peak, dtype=float)[..., None]
    integral = np.sum(u ** 2 * (r * np.exp(-u ** 2 / 2) + 1) ** 2, axis=-1) * du
    return np.sqrt(sig / (2 * np.pi * T_s) * integral / np.asarray(snr_peak, float) ** 2)


centroid_limit = centroid_limit_hz


def speckle_crb_hz(sigma_f_hz, T_s, snr_peak):
    """Cramer-Rao bound on the centre of a Gaussian speckle line in white noise, Hz.

    Whittle's asymptotic Fisher information of a Gaussian process with
    one-sided spectrum ``S(f) + N``, ``S = r N exp(-(f - f0)^2 / (2 sigma^2))``,
    observed for T seconds: ``I = T int (dS/df0)^2 / (S + N)^2 df``
    (Whittle's asymptotic information, Ark. Mat. 2, 1953; the bound discussed for
    Doppler lidar by Frehlich & Yadlowsky 1994 and Rye & Hardesty, IEEE Trans.
    Geosci. Remote Sens. 31(1) 16-27, 1993), i.e.
    ``I = T / sigma int u^2 r^2 e^{-u^2} / (1 + r e^{-u^2/2})^2 du``.  It falls
    below :func:`centroid_limit_hz` as r grows: the line's flanks carry the
    information the centroid wastes.

    Parameters
    ----------
    sigma_f_hz : float
        Line standard deviation, Hz.
    T_s : float
        Observation time, s.
    snr_peak : float or array_like
        Peak density over noise density r, linear.
    """
    r = np.atleast_1d(np.asarray(snr_peak, dtype=float))
    out = np.empty(r.shape)
    for i, ri in enumerate(r.ravel()):
        lim = np.sqrt(2 * np.log(max(ri, 1.0))) + 10.0
        u = np.linspace(-lim, lim, 20001)
        g = u ** 2 * ri ** 2 * np.exp(-u ** 2) / (1 + ri * np.exp(-u ** 2 / 2)) ** 2
        info = T_s / sigma_f_hz * np.sum(g) * (u[1] - u[0])
        out.flat[i] = 1.0 / np.sqrt(info)
    return out.reshape(np.shape(snr_peak)) if np.ndim(snr_peak) else float(out[0])


def chirp_sigma_hz(chirp_hz, sigma_f_hz, T_s):
    """Extra 1-sigma frequency error of a frame whose Doppler line chirps, Hz.

    Under an acceleration the frame's spectrum is the sweep ``f(t)`` weighted by
    the speckle intensity ``I(t) = |a(t)|^2``, so a spectral estimate measures
    the intensity-weighted mean ``f(t_w)`` with ``t_w = int t I / int I``
    instead of the frame mean: error ``c (t_w - T/2) / T`` for a chirp of ``c``
    Hz across the frame.  For a fully developed speckle field with Gaussian
    spectrum (standard deviation ``sigma_f``) the intensity correlation is
    ``exp(-(2 pi sigma_f tau)^2)`` with integral ``1 / (2 sqrt(pi) sigma_f)``, so
    for ``T >> 1 / sigma_f``

        var = c^2 / (24 sqrt(pi) sigma_f T)         (capped at c^2 / 12).

    (Derived here from the speckle statistics of Goodman, "Speckle Phenomena in
    Optics", 2007, ch. 3; checked against ``ldvsig.simulate`` ramps.)  Add it in
    quadrature to ``sigma_f_hz`` of :func:`estimate_line`, which assumes a
    stationary line.

    Parameters
    ----------
    chirp_hz : float or array_like
        Doppler frequency change across the frame, Hz.
    sigma_f_hz : float or array_like
        Speckle line standard deviation (without the chirp), Hz.
    T_s : float
        Frame length, s.
    """
    c = np.asarray(chirp_hz, dtype=float)
    sf = np.maximum(np.asarray(sigma_f_hz, dtype=float), 1e-300)
    frac = np.minimum(1.0, 1.0 / (2.0 * np.sqrt(np.pi) * sf * T_s))
    return np.sqrt(c * c / 12.0 * frac)


# ------------------------------------------------------------- speckle lines
def _trunc_var_factor(a):
    """Variance of a N(0,1) truncated to [-a, a]: ``1 - 2 a phi(a) / (2 Phi(a) - 1)``."""
    a = np.maximum(a, 1e-3)
    phi = np.exp(-a * a / 2) / _SQRT2PI
    mass = _special.erf(a / np.sqrt(2.0))
    return 1.0 - 2.0 * a * phi / mass


def _prep_band(freqs, band, lead):
    """Band edges as inclusive bin indices per frame, and which frames' bands are usable.

    A single band narrower than 5 bins is bad input; per-frame bands that narrow
    (data-dependent) are widened to 5 bins and flagged, so their frames are not ok.
    """
    nb = freqs.shape[0]
    if band is None:
        return np.full(lead, 1), np.full(lead, nb - 2), np.ones(lead, dtype=bool)
    b = np.asarray(band, dtype=float)
    if b.shape[-1:] != (2,):
        raise InputError("band must be (lo_hz, hi_hz) or an array (..., 2)", field="band",
                         value=band)
    single = b.ndim == 1
    b = np.broadcast_to(b, lead + (2,))
    df = freqs[1] - freqs[0]
    with np.errstate(invalid="ignore"):
        lo = np.clip(np.ceil((b[..., 0] - freqs[0]) / df - 1e-9), 1, nb - 2)
        hi = np.clip(np.floor((b[..., 1] - freqs[0]) / df + 1e-9), 1, nb - 2)
    usable = np.isfinite(lo) & np.isfinite(hi) & (hi - lo >= 4)
    if single and not np.all(usable):
        raise InputError("band must span at least 5 bins", field="band", value=tuple(b.flat[:2]))
    if not np.all(usable):
        mid = np.where(np.isfinite(lo + hi), 0.5 * (lo + hi), nb / 2)
        mid = np.clip(np.rint(mid), 3, nb - 4)
        lo = np.where(usable, lo, mid - 2)
        hi = np.where(usable, hi, mid + 2)
    return lo.astype(int), hi.astype(int), usable


def _frac_window(lo, hi, mu, h):
    """Continuous window [mu - h, mu + h] within bins lo..hi: edge bins, their weights.

    Bin k covers [k - 1/2, k + 1/2); the window takes each bin with the fraction
    of it inside, so the sums move continuously with mu and h (no bin flips).
    """
    A = np.clip(mu - h, lo - 0.5, hi + 0.5)
    B = np.clip(mu + h, lo - 0.5, hi + 0.5)
    B = np.maximum(B, A + 1e-9)
    kl = np.clip(np.floor(A + 0.5), lo, hi).astype(int)
    kh = np.clip(np.floor(B + 0.5), lo, hi).astype(int)
    single = kl == kh
    wl = np.where(single, B - A, kl + 0.5 - A)
    wh = np.where(single, 0.0, B - (kh - 0.5))
    return kl, kh, wl, wh, A, B


def _window_sums(q, cs, kl, kh, wl, wh):
    """Weighted sums ``sum_k w_k k^j q_k`` (j = 0, 1, 2) over a fractional window."""
    idx = np.arange(q.shape[0])
    out = []
    ql, qh = q[idx, kl], q[idx, kh]
    for j, c in enumerate(cs):
        inner = np.where(kh > kl, c[idx, kh] - c[idx, np.minimum(kl + 1, kh)], 0.0)
        out.append(inner + wl * kl.astype(float) ** j * ql + wh * kh.astype(float) ** j * qh)
    return out


def estimate_line(freqs_hz, psd, *, floor, method="moment", band=None, n_averages=None,
                  bin_correlation=35.0 / 18.0, kernel_var_hz2=None, halfwidth=3.0,
                  smooth_bins=5, n_iter=None, min_significance=5.0, init=None, mask=None,
                  kernel=None):
    """Estimate a speckle (Gaussian) Doppler line on averaged periodograms.

    Parameters
    ----------
    freqs_hz : array_like, shape (nbins,)
        Evenly spaced bin frequencies, Hz (``Welch.freqs_hz``).
    psd : array_like, shape (..., nbins)
        One-sided PSDs, V^2/Hz (one frame per row).
    floor : float or array_like, shape (...)
        Noise floor density per frame, V^2/Hz (:func:`ldvsig.spectrum.noise_floor`).
    method : {"moment", "whittle"}
        Estimator (see the module docstring).
    band : (lo_hz, hi_hz) or array (..., 2), optional
        Search band per frame, Hz (default: all bins but DC and Nyquist).
    n_averages : float, optional
        Equivalent number of averages K = ``Welch.dof(n) / 2``; sigma_f_hz is
        NaN without it.
    bin_correlation : float, optional
        Variance inflation of smooth functionals from correlated bins
        (``Welch.bin_correlation``; 35/18 for Hann, nfft = nperseg).
    kernel_var_hz2 : float, optional
        Variance of the window's spectral kernel, Hz^2 (``Welch.kernel_var_hz2``;
        default Hann: ``df^2 / 3``), removed from the width.
    halfwidth : float, optional
        Moment window half-width in line sigmas (default 3).
    smooth_bins : int, optional
        Boxcar length for the peak search, bins.
    n_iter : int, optional
        Iterations (default 6 moment, 12 Whittle).
    min_significance : float, optional
        ``ok`` requires the windowed line power to exceed this many standard
        deviations of its noise.
    init : LineEstimate, optional
        Starting point for "whittle" (default: the moment estimate).
    mask : array_like of bool, shape (nbins,), optional
        Bins to use (False: left out, e.g. a spur's leakage, see
        :func:`ldvsig.spurs.mask_bins`): the moment estimator sees them linearly
        interpolated from their neighbours, the Whittle fit leaves them out of its
        likelihood (the maximum-likelihood estimate from the remaining bins).
    kernel : SpectralKernel, optional
        The Welch window's spectral kernel (``Welch.spectral_kernel``; in
        ``Welch.line_kwargs``).  Given, "whittle" fits lines narrower than
        :data:`NARROW_LINE_BINS` (rms, kernel removed) with the Gaussian line
        convolved with it -- the periodogram's expectation -- instead of a Gaussian of
        the broadened width, which misplaces a sub-bin line's centre by up to 1e-2 bins
        depending on where it falls between bins (scalloping; ``benchmarks/linearity.py``).

    Returns
    -------
    LineEstimate
        Arrays of shape ``psd.shape[:-1]``.

    Notes
    -----
    Tip: ``estimate_line(w.freqs_hz, psd, floor=fl, **w.line_kwargs(n))`` for
    a :class:`ldvsig.spectrum.Welch` ``w`` and frames of ``n`` samples.
    """
    if method not in SPECKLE_ESTIMATORS:
        raise InputError(f"line estimator must be one of {SPECKLE_ESTIMATORS}",
                         field="method", value=method)
    freqs = np.asarray(freqs_hz, dtype=float)
    p = np.asarray(psd)
    if p.ndim == 0 or p.shape[-1] != freqs.shape[0] or freqs.ndim != 1:
        raise InputError(f"psd must end with {freqs.shape[0]} bins", field="psd",
                         value=p.shape)
    if freqs.shape[0] < 8:
        raise InputError("need at least 8 bins", field="freqs_hz", value=freqs.shape[0])
    lead = p.shape[:-1]
    p2 = p.reshape(-1, p.shape[-1]).astype(np.float64)
    keep = None
    if mask is not None:
        keep = np.asarray(mask, dtype=bool)
        if keep.shape != freqs.shape:
            raise InputError(f"mask must have {freqs.shape[0]} bins", field="mask",
                             value=keep.shape)
        from .spurs import fill_masked

        p2 = fill_masked(p2, keep)
    fl = np.broadcast_to(np.asarray(floor, dtype=float), lead).reshape(-1)
    lo, hi, usable = _prep_band(freqs, band, lead)
    lo, hi, usable = lo.reshape(-1), hi.reshape(-1), usable.reshape(-1)
    df = freqs[1] - freqs[0]
    kv = (df * df / 3.0 if kernel_var_hz2 is None else float(kernel_var_hz2)) / (df * df)
    res = _moment(p2, fl, lo, hi, kv, halfwidth, smooth_bins, n_averages, bin_correlation,
                  6 if n_iter is None or method == "whittle" else int(n_iter),
                  min_significance)
    if method == "whittle":
        if init is not None:
            mu0 = (np.asarray(init.f_hz, float).reshape(-1) - freqs[0]) / df
            s0 = np.sqrt(np.asarray(init.width_hz, float).reshape(-1) ** 2 / df ** 2 + kv)
            res = dict(res, mu=mu0, s_obs=s0)
        res = _whittle(p2, fl, lo, hi, kv, res, n_averages, bin_correlation,
                       12 if n_iter is None else int(n_iter), keep=keep, kernel=kernel)
    mu, s_obs = res["mu"], res["s_obs"]
    width = np.sqrt(np.maximum(s_obs ** 2 - kv, 0.0)) * df
    peak = res["peak"]
    with np.errstate(divide="ignore", invalid="ignore"):
        snr_db = 10 * np.log10(np.maximum(peak, 1e-300) / res["floor"])
    ok = res["ok"] & usable & np.isfinite(mu) & np.isfinite(width)
    shape = lead

    def r(a):
        return np.asarray(a).reshape(shape)

    return LineEstimate(f_hz=r(freqs[0] + mu * df), width_hz=r(width), snr_db=r(snr_db),
                        sigma_f_hz=r(res["sigma_mu"] * df),
                        power=r(peak * _SQRT2PI * s_obs * df), ok=r(ok),
                        floor=r(res["floor"]), n_iter=r(res["n_iter"]), method=method)


def _moment(p, fl, lo, hi, kv, halfwidth, smooth_bins, n_averages, bin_corr, n_iter, zmin):
    from . import _kernels

    nf, nb = p.shape
    # q = p - floor, its running sums of k^m q (m = 0, 1, 2) and the peak of a
    # boxcar-smoothed q within the band, in one pass (NumPy's arithmetic, bit for bit)
    L = max(1, int(smooth_bins))
    q = np.empty((nf, nb))
    c0, c1, c2 = np.empty((3, nf, nb + 1))
    kpk = np.empty(nf, dtype=np.int64)
    _kernels.moment_sums(np.ascontiguousarray(p, dtype=np.float64),
                         np.ascontiguousarray(fl, dtype=np.float64),
                         np.ascontiguousarray(lo, dtype=np.int64),
                         np.ascontiguousarray(hi, dtype=np.int64), L, q, c0, c1, c2, kpk)
    mu = kpk.astype(float)
    h = np.full(nf, max(3.0, 2.0 * L))
    s_obs = np.full(nf, h[0] / halfwidth)
    cs = (c0, c1, c2)
    good = np.zeros(nf, dtype=bool)
    for _ in range(n_iter):
        kl, kh, wl, wh, A, B = _frac_window(lo, hi, mu, h)
        s0, s1, s2 = _window_sums(q, cs, kl, kh, wl, wh)
        with np.errstate(divide="ignore", invalid="ignore"):
            m1 = s1 / s0
            var = s2 / s0 - m1 * m1
        cen_ok = (s0 > 0) & np.isfinite(m1) & (m1 >= A) & (m1 <= B)
        good = cen_ok & (var > 0)
        mu = np.where(cen_ok, m1, mu)
        # truncation of the observed (kernel-broadened) Gaussian by the window
        half_w = 0.5 * (B - A)
        v = np.where(good, var, 1.0)
        s_new = np.sqrt(v)
        for _ in range(3):
            a_eff = half_w / np.maximum(s_new, 1e-6)
            s_new = np.sqrt(v / _trunc_var_factor(a_eff))
        # damped: a noisy variance must not open the window (more noise, wider still);
        # no positive variance (noise dominates the window's flanks): shrink the window
        s_new = np.clip(s_new, 0.5 * s_obs, 1.5 * s_obs)
        s_obs = np.where(good, s_new, np.maximum(0.5 * s_obs, 0.5))
        h = np.maximum(halfwidth * s_obs, 2.0)
    kl, kh, wl, wh, A, B = _frac_window(lo, hi, mu, h)
    s0 = _window_sums(q, (c0,), kl, kh, wl, wh)[0]
    mass = 0.5 * (_special.erf((B - mu) / np.maximum(s_obs, 1e-6) / np.sqrt(2.0))
                  + _special.erf((mu - A) / np.maximum(s_obs, 1e-6) / np.sqrt(2.0)))
    power_bins = s0 / np.maximum(mass, 1e-12)  # line power / df
    peak = power_bins / (_SQRT2PI * s_obs)
    # per-bin weights of the final window (1 inside, fractions at the edges)
    nwin = kh - kl + 1
    width_max = int(np.max(nwin)) if nf else 1
    off = np.arange(width_max)[None, :]
    kidx = kl[:, None] + off
    wts = np.where(off < nwin[:, None], 1.0, 0.0)
    wts[:, 0] = wl
    wts[np.arange(nf), nwin - 1] = np.where(nwin > 1, wh, wl)
    sw2 = (wts ** 2).sum(axis=1)
    kk = n_averages
    if kk is None:
        sigma_mu = np.full(nf, np.nan)
        z = s0 / (fl * np.sqrt(sw2 * bin_corr))  # K = 1: conservative
    else:
        # Var(centroid) = C/K sum w_k^2 (k - mu)^2 M_k^2 / S0^2, M = floor + model line
        model = fl[:, None] + peak[:, None] * np.exp(
            -0.5 * ((kidx - mu[:, None]) / s_obs[:, None]) ** 2)
        vs = (wts ** 2 * (kidx - mu[:, None]) ** 2 * model ** 2).sum(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            sigma_mu = np.sqrt(bin_corr / kk * vs) / s0
        z = s0 / (fl * np.sqrt(sw2 * bin_corr / kk))
    ok = good & (s0 > 0) & (z >= zmin) & np.isfinite(mu) & (fl > 0)
    return {"mu": mu, "s_obs": s_obs, "peak": peak, "floor": fl.copy(), "sigma_mu": sigma_mu,
            "ok": ok, "n_iter": np.full(nf, n_iter)}


def _whittle(p, fl, lo, hi, kv, start, n_averages, bin_corr, n_iter, span=6.0, keep=None,
             kernel=None, narrow_bins=NARROW_LINE_BINS):
    """Fisher scoring of the gamma (Whittle) likelihood on a local band per frame.

    Frames whose starting line width (kernel removed) is under ``narrow_bins`` are
    fitted with the kernel-convolved line model when ``kernel`` is given
    (:func:`_whittle_fit` with ``kernel``), the others with the Gaussian model of the
    kernel-broadened width.
    """
    nf = p.shape[0]
    if kernel is None or nf == 0:
        return _whittle_fit(p, fl, lo, hi, kv, start, n_averages, bin_corr, n_iter, span,
                            keep)
    s_line = np.sqrt(np.maximum(np.asarray(start["s_obs"], float) ** 2 - kv, 0.0))
    narrow = s_line < float(narrow_bins)
    if not narrow.any():
        return _whittle_fit(p, fl, lo, hi, kv, start, n_averages, bin_corr, n_iter, span,
                            keep)
    out = None
    for rows, kern in ((np.flatnonzero(~narrow), None), (np.flatnonzero(narrow), kernel)):
        if rows.size == 0:
            continue
        sub = {k: np.asarray(v)[rows] for k, v in start.items()}
        res = _whittle_fit(p[rows], fl[rows], lo[rows], hi[rows], kv, sub, n_averages,
                           bin_corr, n_iter, span, keep, kernel=kern)
        if out is None:
            out = {k: np.zeros(nf, dtype=np.asarray(v).dtype) for k, v in res.items()}
        for k, v in res.items():
            out[k][rows] = v
    return out


def _whittle_fit(p, fl, lo, hi, kv, start, n_averages, bin_corr, n_iter, span=6.0, keep=None,
                 kernel=None):
    """Fisher scoring of the Whittle likelihood of one line model on a local band per frame.

    ``kernel`` None: the line is ``A exp(-(k - mu)^2 / (2 s^2))`` in bins, ``s`` the
    kernel-broadened width, parameters ``(mu, ln s, ln A, ln N)``.  With a
    :class:`SpectralKernel` ``K``: the line is the expected Welch periodogram of a
    Gaussian line of rms ``s_l`` bins and power ``Pb df``,
    ``Pb int phi((nu - mu) / s_l) / s_l K(k - nu) dnu`` (the line convolved with the
    window's kernel, Percival & Walden 1993 ch. 6), by Gauss-Hermite quadrature over
    the Gaussian (:data:`_GH_NODES` nodes; ``int phi(u) f(u) du ~ sum_j w_j f(u_j)``,
    Abramowitz & Stegun 25.4.46), parameters ``(mu, ln s_l, ln Pb, ln N)``.  On a line
    narrower than a bin the Gaussian of the broadened width misplaces the centre with
    the line's place between bins (scalloping); the convolved model is the
    periodogram's exact expectation, so the fit is unbiased there.
    """
    nf, nb = p.shape
    mu = start["mu"].copy()
    s = np.maximum(start["s_obs"], 0.5)
    A = np.maximum(start["peak"], 1e-3 * fl)
    N = fl.copy()
    ok0 = start["ok"].copy()
    hw = np.ceil(np.maximum(span * s, s + 8)).astype(int)
    hw_max = int(np.max(hw)) if nf else 1
    off = np.arange(-hw_max, hw_max + 1)[None, :]
    kidx = np.rint(mu).astype(int)[:, None] + off
    mask = (np.abs(off) <= hw[:, None]) & (kidx >= lo[:, None]) & (kidx <= hi[:, None])
    kidx = np.clip(kidx, 0, nb - 1)
    if keep is not None:
        mask &= keep[kidx]
    P = np.take_along_axis(p, kidx, axis=1)
    kf = kidx.astype(float)
    if kernel is None:
        theta = np.stack([mu, np.log(s), np.log(A), np.log(N)], axis=1)
    else:
        s_l = np.sqrt(np.maximum(s * s - kv, 0.05 ** 2))
        theta = np.stack([mu, np.log(s_l), np.log(A * _SQRT2PI * s), np.log(N)], axis=1)
        gh_u, gh_w = np.polynomial.hermite_e.hermegauss(_GH_NODES)
        gh_w = gh_w / gh_w.sum()
    theta[~np.isfinite(theta)] = 0.0

    def model(th, deriv=False):
        """``S`` (floor + line) and, with ``deriv``, its Jacobian in ``th``."""
        if kernel is None:
            sg = np.exp(th[:, 1:2])
            u = (kf - th[:, :1]) / sg
            line = np.exp(th[:, 2:3]) * np.exp(-0.5 * (u * u))
            S = np.exp(th[:, 3:4]) + line
            if not deriv:
                return S, None
            return S, np.stack([line * u / sg, line * u * u, line,
                                np.broadcast_to(np.exp(th[:, 3:4]), line.shape)], axis=2)
        sl = np.exp(th[:, 1:2])
        arg = (kf - th[:, :1])[:, :, None] - sl[:, :, None] * gh_u
        kv_, dk = kernel(arg)
        pb = np.exp(th[:, 2:3])
        line = pb * (kv_ @ gh_w)
        S = np.exp(th[:, 3:4]) + line
        if not deriv:
            return S, None
        d_mu = -pb * (dk @ gh_w)
        d_ls = -pb * sl * (dk @ (gh_w * gh_u))
        return S, np.stack([d_mu, d_ls, line,
                            np.broadcast_to(np.exp(th[:, 3:4]), line.shape)], axis=2)

    def nll(th):
        S, _ = model(th)
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            return np.where(mask, np.log(S) + P / S, 0.0).sum(axis=1)

    cur = nll(theta)
    it = np.zeros(nf, dtype=int)
    active = ok0 & np.isfinite(cur)
    eye = np.eye(4) * 1e-12
    ls_min = np.log(1e-3)  # kernel model: widths under 1e-3 bins are all the kernel
    for _ in range(n_iter):
        if not active.any():
            break
        S, J = model(theta, deriv=True)
        J = J * mask[:, :, None]
        w = 1.0 / (S * S)
        g = np.einsum("fm,fmi->fi", (S - P) * w, J)
        F = np.einsum("fm,fmi,fmj->fij", w, J, J) + eye
        try:
            step = -np.linalg.solve(F, g[:, :, None])[:, :, 0]
        except np.linalg.LinAlgError:
            break
        step[~active] = 0.0
        step[:, 0] = np.clip(step[:, 0], -2.0, 2.0)
        step[:, 1:] = np.clip(step[:, 1:], -1.0, 1.0)
        if kernel is not None:
            step[:, 1] = np.maximum(step[:, 1], ls_min - theta[:, 1])
        lam = np.ones(nf)
        new = theta + step
        val = nll(new)
        for _ in range(6):
            worse = active & ~(val <= cur)
            if not worse.any():
                break
            lam[worse] *= 0.5
            new[worse] = theta[worse] + lam[worse, None] * step[worse]
            val[worse] = nll(new)[worse]
        accept = active & (val <= cur)
        small = np.abs(step[:, 0] * lam) < 1e-5
        if kernel is not None:  # a sub-bin width is weakly coupled to the centre: both
            small &= np.abs(step[:, 1] * lam) < 1e-4
        theta[accept] = new[accept]
        cur[accept] = val[accept]
        it[active] += 1
        active &= ~small & accept
    S, J = model(theta, deriv=True)
    J = J * mask[:, :, None]
    F = np.einsum("fm,fmi,fmj->fij", 1.0 / (S * S), J, J) + eye
    if n_averages is None:
        sigma_mu = np.full(nf, np.nan)
    else:
        with np.errstate(invalid="ignore"):
            cov = np.linalg.inv(F) * (bin_corr / float(n_averages))
            sigma_mu = np.sqrt(np.abs(cov[:, 0, 0]))
    mu, N = theta[:, 0], np.exp(theta[:, 3])
    if kernel is None:
        s, A = np.exp(theta[:, 1]), np.exp(theta[:, 2])
    else:  # report the kernel-broadened width and its Gaussian peak, as the other model
        s = np.sqrt(np.exp(2 * theta[:, 1]) + kv)
        A = np.exp(theta[:, 2]) / (_SQRT2PI * s)
    inside = (mu >= lo) & (mu <= hi)
    ok = ok0 & inside & np.isfinite(cur) & (s < hw_max)
    return {"mu": mu, "s_obs": s, "peak": A, "floor": N, "sigma_mu": sigma_mu, "ok": ok,
            "n_iter": it}


# ---------------------------------------------------------------------- tones
def _dirichlet(nu, n):
    """``D(nu) = sum_{m<n} e^{2 pi j nu m / n}`` (bins), with ``D(0) = n``."""
    nu = np.asarray(nu, dtype=float)
    s = np.sin(np.pi * nu / n)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(np.abs(s) < 1e-12, n * np.cos(np.pi * nu) / np.cos(np.pi * nu / n),
                         np.sin(np.pi * nu) / s)
    return np.exp(1j * np.pi * nu * (n - 1) / n) * ratio


def _tau(x):
    # Quinn (1997): tau(x) of the second estimator
    r = np.sqrt(2.0 / 3.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return 0.25 * np.log(3 * x * x + 6 * x + 1) - np.sqrt(6) / 24 * np.log(
            (x + 1 - r) / (x + 1 + r))


def _am_iterate(x, kap, n_iter):
    """Aboutanios-Mulgrew iterations from fractional bins kap, real-tone image removed.

    ``kap += Re[(X_{+} + X_{-}) / (X_{+} - X_{-})] / 2`` with ``X_{+-}`` the DFT at
    ``kap +- 1/2`` (Aboutanios & Mulgrew 2005), each first cleared of the
    image ``conj(a) D(-kap - (kap +- 1/2))`` of the negative-frequency component, ``a``
    solved from ``X(kap) = a n + conj(a) D(-2 kap)`` (D the Dirichlet kernel).
    """
    from . import _kernels  # numba: imported by the tone estimators only

    n = x.shape[-1]
    out = np.empty((x.shape[0], 3), complex)
    for _ in range(n_iter):
        _kernels.dtft_at(x, np.stack([kap, kap + 0.5, kap - 0.5], axis=1), out)
        x0, xp, xm = out[:, 0], out[:, 1], out[:, 2]
        dd = _dirichlet(-2 * kap, n)
        amp = (x0 - dd * np.conj(x0) / n) / (n - np.abs(dd) ** 2 / n)
        xp = xp - np.conj(amp) * _dirichlet(-2 * kap - 0.5, n)
        xm = xm - np.conj(amp) * _dirichlet(-2 * kap + 0.5, n)
        with np.errstate(invalid="ignore", divide="ignore"):
            step = 0.5 * np.real((xp + xm) / (xp - xm))
        kap = kap + np.where(np.isfinite(step), np.clip(step, -1.0, 1.0), 0.0)
    return kap


def _tone_fit(x, kap):
    """Least squares ``d + c cos + s sin`` at fractional bins kap: power, noise variance."""
    from . import _kernels  # numba: imported by the tone estimators only

    n = x.shape[-1]
    xk = np.empty((x.shape[0], 1), complex)
    _kernels.dtft_at(x, kap[:, None], xk)
    xk = xk[:, 0]
    d1 = _dirichlet(kap, n)  # sum e^{j theta_m}
    d2 = _dirichlet(2 * kap, n)
    # Gram matrix of [1, cos, sin] from Dirichlet sums; rhs from the DFT at kap
    gram = np.empty((x.shape[0], 3, 3))
    gram[:, 0, 0] = n
    gram[:, 0, 1] = gram[:, 1, 0] = d1.real
    gram[:, 0, 2] = gram[:, 2, 0] = d1.imag
    gram[:, 1, 1] = 0.5 * (n + d2.real)
    gram[:, 2, 2] = 0.5 * (n - d2.real)
    gram[:, 1, 2] = gram[:, 2, 1] = 0.5 * d2.imag
    rhs = np.stack([x.sum(axis=1, dtype=np.float64), xk.real, -xk.imag], axis=1)
    coef = np.linalg.solve(gram, rhs[:, :, None])[:, :, 0]
    resid = np.einsum("fm,fm->f", x, x, dtype=np.float64) - (coef * rhs).sum(1)
    power = 0.5 * (coef[:, 1] ** 2 + coef[:, 2] ** 2)
    sig2 = np.maximum(resid / max(n - 4, 1), 1e-30 * np.maximum(power, 1e-300))
    return power, sig2


def estimate_tone(x, fs, *, method, band=None, window=None, n_iter=2):
    """Frequency of a real tone in white noise by interpolating one DFT.

    Parameters
    ----------
    x : array_like, shape (..., n)
        Samples, V (one frame per row).
    fs : float
        Sample rate, Hz.
    method : str
        One of :data:`TONE_ESTIMATORS` (``k`` = peak bin, ``X`` the DFT,
        ``delta`` the offset from ``k`` in bins):

        ``"parabolic"``  parabola through ``|X_{k-1}|, |X_k|, |X_{k+1}|``:
            ``delta = (a - c) / (2 (a - 2b + c))`` (Smith & Serra, "PARSHL",
            Proc. ICMC 1987; default Hann window);
        ``"gaussian"``  the same on ``ln |X|`` (Gasior & Gonzalez, "Improving
            FFT frequency measurement resolution by parabolic and Gaussian
            spectrum interpolation", AIP Conf. Proc. 732, 276, 2004;
            default Hann window);
        ``"jacobsen"``  ``Re[(X_{k-1} - X_{k+1}) / (2 X_k - X_{k-1} - X_{k+1})]``
            (Jacobsen & Kootsookos, "Fast, accurate frequency estimators",
            IEEE Signal Process. Mag. 24(3) 123-125, 2007);
        ``"candan"``  Jacobsen times ``tan(pi/n) / (pi/n)`` (Candan, "A method
            for fine resolution frequency estimation from three DFT samples",
            IEEE Signal Process. Lett. 18(6) 351-354, 2011);
        ``"quinn2"``  Quinn's second estimator (Quinn, "Estimation of frequency,
            amplitude, and phase from the DFT of a time series", IEEE Trans.
            Signal Process. 45(3) 814-817, 1997);
        ``"macleod"``  three-point estimator of Macleod ("Fast nearly ML
            estimation of the parameters of real or complex single tones or
            resolved multiple tones", IEEE Trans. Signal Process. 46(1)
            141-148, 1998);
        ``"aboutanios"``  Aboutanios & Mulgrew, "Iterative frequency estimation
            by interpolation on Fourier coefficients", IEEE Trans. Signal
            Process. 53(4) 1237-1242, 2005: ``n_iter`` passes of
            ``delta += Re[(X_{+1/2} + X_{-1/2}) / (X_{+1/2} - X_{-1/2})] / 2``
            with the coefficients at +-1/2 bin from the estimate; the
            negative-frequency image of the real tone is subtracted from them
            (its amplitude from the coefficient at the estimate).

        The three-bin formulas are derived for a complex tone; on a real tone the
        negative-frequency image biases "quinn2" and "macleod" by O(1/k) bins
        (k the peak bin: about 1e-3 bins at k = 200), which dominates their error
        above about 30 dB at N = 1024; "jacobsen"/"candan" are nearly immune.
    band : (lo_hz, hi_hz), optional
        Peak search band, Hz (default: all bins but DC and Nyquist).
    window : str or None, optional
        Window before the DFT (``scipy.signal.get_window`` name); default Hann
        for "parabolic" and "gaussian", rectangular for the others (they are
        derived for it).
    n_iter : int, optional
        Iterations of "aboutanios" (default 2).

    Returns
    -------
    LineEstimate
        ``f_hz``; ``snr_db`` = eta = A^2 / (2 sigma^2) estimated from the tone's
        amplitude and the residual; ``sigma_f_hz`` = :func:`tone_crb_hz` at that
        eta, scaled by the method's efficiency (:func:`tone_sigma_hz`; on a speckle
        line use :func:`tone_speckle_sigma_hz`); ``power`` = A^2 / 2 (V^2);
        ``floor`` = 2 sigma^2 / fs (V^2/Hz);
        ``width_hz`` = 0.
    """
    if method not in TONE_ESTIMATORS:
        raise InputError(f"tone estimator must be one of {TONE_ESTIMATORS}", field="method",
                         value=method)
    fs = float(fs)
    xa = np.asarray(x)
    if xa.dtype != np.float32:  # float32 stays float32 (faster FFT); the rest -> float64
        xa = xa.astype(np.float64)
    if xa.ndim == 0 or xa.shape[-1] < 8:
        raise InputError("need at least 8 samples per frame", field="x", value=np.shape(x))
    lead = xa.shape[:-1]
    n = xa.shape[-1]
    x2 = xa.reshape(-1, n)
    nf = x2.shape[0]
    if window is None and method in ("parabolic", "gaussian"):
        window = "hann"
    if window is not None and window != "boxcar":
        from scipy.signal import get_window  # lazy: scipy.signal imports slowly

        w = get_window(window, n, fftbins=True)
    else:
        w = None
    # remove the mean: a window spreads an offset over the low bins, and even without
    # one the offset leaks into the Aboutanios-Mulgrew half-bin coefficients (DTFT at
    # fractional bins sees the DC term's Dirichlet tail)
    xc = x2 - x2.mean(axis=1, keepdims=True, dtype=np.float64).astype(x2.dtype)
    xw = (xc * w).astype(x2.dtype) if w is not None else xc
    import scipy.fft  # lazy: only the tone estimators use it (~0.15 s to import)

    X = scipy.fft.rfft(xw, axis=-1).astype(np.complex128)
    nb = X.shape[1]
    freqs = np.arange(nb) * fs / n
    lo, hi, usable = _prep_band(freqs, band, (nf,))
    mag2 = X.real ** 2 + X.imag ** 2
    kk = np.arange(nb)[None, :]
    mag2 = np.where((kk >= lo[:, None]) & (kk <= hi[:, None]), mag2, -1.0)
    k = np.argmax(mag2, axis=1)
    k = np.clip(k, 1, nb - 2)
    rows = np.arange(nf)
    Xm, X0, Xp = X[rows, k - 1], X[rows, k], X[rows, k + 1]
    it = np.ones(nf, dtype=int)
    with np.errstate(divide="ignore", invalid="ignore"):
        if method in ("parabolic", "gaussian"):
            a, b, c = np.abs(Xm), np.abs(X0), np.abs(Xp)
            if method == "gaussian":
                a, b, c = np.log(a), np.log(b), np.log(c)
            delta = 0.5 * (a - c) / (a - 2 * b + c)
        elif method in ("jacobsen", "candan"):
            delta = np.real((Xm - Xp) / (2 * X0 - Xm - Xp))
            if method == "candan":
                delta = delta * np.tan(np.pi / n) / (np.pi / n)
        elif method == "quinn2":
            d0 = (X0.real ** 2 + X0.imag ** 2)
            ap = (Xp.real * X0.real + Xp.imag * X0.imag) / d0
            am = (Xm.real * X0.real + Xm.imag * X0.imag) / d0
            dp = -ap / (1 - ap)
            dm = am / (1 - am)
            delta = 0.5 * (dp + dm) + _tau(dp * dp) - _tau(dm * dm)
        elif method == "macleod":
            r0 = X0.real ** 2 + X0.imag ** 2
            rm = Xm.real * X0.real + Xm.imag * X0.imag
            rp = Xp.real * X0.real + Xp.imag * X0.imag
            d = (rm - rp) / (2 * r0 + rm + rp)
            delta = np.where(np.abs(d) < 1e-12, d,
                             (np.sqrt(1 + 8 * d * d) - 1) / (4 * np.where(d == 0, 1, d)))
        else:  # aboutanios
            kap = _am_iterate(xw, k.astype(float), int(n_iter))
            delta = kap - k
            it[:] = int(n_iter)
    delta = np.where(np.isfinite(delta), np.clip(delta, -1.0, 1.0), 0.0)
    kap = k + delta
    f_hz = kap * fs / n
    # amplitude and noise: least-squares fit of cos and sin at the estimate (exact
    # for a real tone, no image or leakage error), residual variance with 3 dof used
    # (at an A-M-refined frequency, so a method's bias does not pose as noise)
    refine = {"aboutanios": 0, "parabolic": 2, "gaussian": 2}.get(method, 1)
    kap_fit = _am_iterate(xc, kap, refine) if refine else kap
    power, sig2 = _tone_fit(xc, kap_fit)
    eta = power / sig2
    ok = usable & np.isfinite(f_hz) & (eta > 0) & (k > 0) & (k < nb - 1)

    def r(v):
        return np.asarray(v).reshape(lead)

    return LineEstimate(f_hz=r(f_hz), width_hz=r(np.zeros(nf)), snr_db=r(10 * np.log10(eta)),
                        sigma_f_hz=r(tone_sigma_hz(eta, n, fs, method=method)), power=r(power),
                        ok=r(ok), floor=r(2 * sig2 / fs), n_iter=r(it), method=method)


#: Tone interpolators' efficiency: (RMS error / CRB at low and moderate SNR, rms bias
#: floor in bins), measured by ``benchmarks/tone_crb.py`` (N = 1024, uniform offsets,
#: eta 0..30 dB): parabolic and Gaussian interpolation on the Hann DFT are biased by a
#: fraction of a bin that dominates above ~10 dB; the three-bin estimators of the
#: rectangular DFT are unbiased to first order.
TONE_EFFICIENCY = {"parabolic": (2.86, 0.037), "gaussian": (1.97, 0.011),
                   "jacobsen": (1.58, 0.0), "candan": (1.58, 0.0), "quinn2": (1.2, 0.0),
                   "macleod": (1.2, 0.0), "aboutanios": (1.04, 0.0)}


def tone_sigma_hz(snr_linear_eta, n, fs, *, method):
    """Honest 1-sigma frequency error of a tone interpolator on a tone in white noise, Hz.

    ``sigma^2 = (e CRB)^2 + (b fs / n)^2`` with the method's efficiency ``e`` and
    bias floor ``b`` (bins) of :data:`TONE_EFFICIENCY` and the Rife-Boorstyn bound
    :func:`tone_crb_hz`.

    Parameters
    ----------
    snr_linear_eta : float or array_like
        eta = A^2 / (2 sigma^2), linear.
    n : int
        Samples.
    fs : float
        Sample rate, Hz.
    method : str
        One of :data:`TONE_ESTIMATORS`.
    """
    e, b = TONE_EFFICIENCY[method]
    crb = tone_crb_hz(snr_linear_eta, n, fs)
    return np.sqrt((e * crb) ** 2 + (b * fs / n) ** 2)


def _argmax_spread_table():
    """std(argmax) / sigma of a Gaussian speckle line's single periodogram (Monte Carlo).

    Bins ``P_k = (r exp(-u_k^2 / 2) + 1) E_k`` with ``E_k`` unit exponentials (the
    periodogram of a Gaussian process, Percival & Walden 1993), ``u_k = k / (sigma T)``
    over +-6 sigma: the peak a tone interpolator finds on a speckle line wanders over
    the line.  Fixed seed; table over cells per frame ``N = 2 sqrt(pi) sigma T`` and the
    peak density over the floor ``r``.
    """
    rng = np.random.default_rng(12)
    bps = np.array([1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0])
    rr = np.array([0.3, 1.0, 3.0, 10.0, 100.0, 1e4])
    tab = np.empty((len(bps), len(rr)))
    for i, b in enumerate(bps):
        u = np.arange(-int(6 * b), int(6 * b) + 1) / b
        trials = 300 if b < 1000 else 120
        e = rng.exponential(size=(trials, len(u)))
        for j, r in enumerate(rr):
            k = np.argmax((r * np.exp(-u ** 2 / 2) + 1) * e, axis=1)
            tab[i, j] = np.std(u[k])
    return np.log(2 * np.sqrt(np.pi) * bps), np.log(rr), tab


_SPREAD = None


def tone_speckle_sigma_hz(width_hz, T_s, snr_peak):
    """1-sigma error of a tone interpolator on a speckle line of rms width ``width_hz``, Hz.

    A tone interpolator refines the largest bin of one frame's DFT; on a speckle
    line that bin lies anywhere on the line (each bin an exponential variate), so
    the error scales with the line width, not the tone bound: about
    ``1.04 sigma / sqrt(ln N)`` at high SNR for ``N = 2 sqrt(pi) sigma T`` speckle
    cells per frame, more at low peak SNR (a Monte-Carlo table,
    :func:`_argmax_spread_table`, interpolated in ``ln N`` and ``ln r``).

    Parameters
    ----------
    width_hz : float or array_like
        Line rms width (kernel removed), Hz.
    T_s : float
        Frame length, s.
    snr_peak : float or array_like
        Peak line density over the floor, linear.
    """
    global _SPREAD  # a lazily filled constant table (deterministic), not mutable state
    if _SPREAD is None:
        _SPREAD = _argmax_spread_table()
    ln_n, ln_r, tab = _SPREAD
    from scipy.interpolate import RegularGridInterpolator

    w = np.asarray(width_hz, dtype=float)
    x = np.clip(np.log(np.maximum(2 * np.sqrt(np.pi) * w * T_s, 1e-9)), ln_n[0], ln_n[-1])
    y = np.clip(np.log(np.maximum(np.asarray(snr_peak, dtype=float), 1e-9)), ln_r[0], ln_r[-1])
    x, y = np.broadcast_arrays(x, y)
    f = RegularGridInterpolator((ln_n, ln_r), tab)(np.stack([x.ravel(), y.ravel()], -1))
    return (f.reshape(x.shape) * w)[()]
