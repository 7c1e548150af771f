"""Lines smeared by a frequency sweep within the frame: the frame-mean Doppler of slow frames.

At low speed a small velocity change within one frame sweeps the line by several times
its own width: with vertical motion of the head (heave, 0.05 m/s at 1.5 Hz, beam at
80 deg) the line-of-sight speed at 1 m/s forward moves by up to 5 % within a 20 ms
frame, against a 0.5 % speckle line.  The frame's (Welch, time-averaged) spectrum is
then the instantaneous lines averaged over the sweep, ``S(f) = 1/T int g(f; f_D(t)) dt``:
a flat top for a linear sweep, piled up at the slow end where the sweep turns.  The
frame-mean Doppler that navigation wants, ``1/T int f_D(t) dt``, is the power-weighted
centroid of that averaged line (each instant's line is centred on its own ``f_D(t)``
and carries the same expected power).  A Gaussian fit (the Whittle fit of
:func:`ldvsig.estimators.estimate_line`) follows the densest part instead: +33 ppm at
1 m/s on average over the heave phase (sd 163 ppm, up to +440 ppm in a frame), +2 ppm
at 2 m/s (sd 40), nonlinearity 31 ppm after a scale fit (``benchmarks/linearity.py``,
each instant's line of the forward speed's width), a bias that is not a scale factor.

The misfit cannot be told from speckle noise frame by frame (on the expected PSD the
Whittle score statistic of a skew/kurtosis term, Gram-Charlier ``He3``/``He4``, stays
under 35 at 1 m/s and under 12 at 2 m/s with the frame's averages), so the test used
here is physical: the fitted width against the expected speckle width
(``ProcessConfig.expected_rel_width`` times ``|f - zero|``), in *slow* frames only,
those whose expected line is under :data:`SLOW_LINE_BINS` bins of the auto-sized Welch
(:func:`ldvsig.pipeline.auto_nperseg`, whatever ``nperseg`` is used: below about
4.4 m/s at 20 MS/s, 1550 nm, 80 deg; the
sweep of a given acceleration shrinks relative to the line as the speed grows, and
the bias with it: +4 ppm at 5 m/s).  There the estimate is moved from the Whittle
centre ``m`` towards the noise-corrected centroid ``c`` of the line,

    f = m + w (c - m),      w = clip((r - r0) / (r1 - r0), 0, 1),

``r`` the fitted width over the expected width and ``(r0, r1)`` =
:data:`SMEAR_RATIO`: unchanged for a line of the expected width, the centroid from
``r1`` on, continuous between (no jump of the estimator with noise in the width).  The
centroid ``c = sum k w_k (P_k - N) / S0``, ``S0 = sum w_k (P_k - N)``, is taken over a
continuous window of +-:data:`CENTROID_HALFWIDTH` fitted widths centred on itself
(iterated; bins at its edges enter with the fraction inside, so it moves
continuously), ``N`` the Whittle
fit's floor: the window being centred on the centroid, an error of the floor moves it
only to second order.  This is the spectral-moment (pulse-pair-equivalent) estimator of
the mean Doppler (Zrnic, IEEE Trans. Geosci. Electron. 17(4) 113-128, 1979), unbiased
for any line shape, against the maximum-likelihood fit's efficiency on a Gaussian
line (1.1-1.25x its RMS error at -10..-20 dB, Frehlich & Yadlowsky, J. Atmos. Oceanic
Technol. 11(5) 1217-1230, 1994): hence only where the line is smeared.

The centroid's variance is ``C/K sum_k w_k^2 (k - c)^2 P_k^2 / S0^2`` (the moment
estimator's, :func:`ldvsig.estimators.estimate_line`, with the observed ``P_k`` for
the line model, ``K`` the Welch averages, ``C`` the bin correlation); the ML centre
being efficient, ``cov(m, c) = var(m)`` (Hausman, Econometrica 46(6) 1251-1271, 1978,
lemma 2.1), so the blend's variance is ``(1 - w^2) var(m) + w^2 var(c)``.

Limitation: the expected width is reckoned from the frame's own reading, but the
line's width is set by the forward speed (the spot's transit).  A frame whose reading
heave lifts above the forward speed expects a wider line than it has, and its smear is
then seen late or not at all: on the expected PSD, 1 of 16 heave phases at 1 m/s keeps
-136 ppm (the phase mean is -12.5 ppm against +33 for the fit alone).

Cost, on the simulator's heave captures through ``ldv process`` (8 s, -10 dB,
``benchmarks/linearity.py``): the centroid is unbiased but less efficient on a smeared
line than the (biased) Gaussian fit, RMS error 919 -> 1336 ppm at 1 m/s and 269 -> 316
ppm at 3 m/s, with an honest sigma (std(error / sigma) 0.78 -> 0.95, 0.90 -> 0.92);
most of it is the speckle's intensity weighting of the sweep, which every estimator of
the frame-mean Doppler meets (:func:`ldvsig.estimators.chirp_sigma_hz`).  Ordinary lines
are not touched at 25 m/s (no slow frame) and hardly at low speed (2 of 100 frames of a
0.5 % line at 2 m/s, RMS unchanged to 0.1 ppm, ``benchmarks/narrow_line_cost.py``).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["SMEAR_RATIO", "SLOW_LINE_BINS", "CENTROID_HALFWIDTH", "smear_weight",
           "line_centroid", "correct_smeared", "correct_line_estimate"]

#: Fitted width over the expected speckle width: from ``SMEAR_RATIO[0]`` on the estimate
#: moves from the Whittle centre towards the centroid, reaching it at ``SMEAR_RATIO[1]``
SMEAR_RATIO = (1.05, 1.25)
#: A frame is slow (a sweep within it may smear its line) when its expected speckle line
#: is narrower than this many bins of the frame's Welch PSD
SLOW_LINE_BINS = 1.0
#: Half-width of the centroid's window, fitted (kernel-broadened) line widths
CENTROID_HALFWIDTH = 6.0


def smear_weight(width_hz, expected_hz, df_hz, *, ratio=SMEAR_RATIO,
                 slow_bins=SLOW_LINE_BINS):
    """Weight of the centroid (0..1) per frame: the line wider than expected, slow frame.

    Parameters
    ----------
    width_hz : array_like
        Fitted line rms width (kernel removed), Hz.
    expected_hz : array_like
        Expected speckle rms width of the frame's line, Hz.
    df_hz : float
        Bin width of the frame's Welch PSD, Hz.
    ratio : (float, float)
        Width ratios where the weight starts to rise and reaches 1.
    slow_bins : float
        Frames whose expected width is at least this many bins get weight 0.

    Returns
    -------
    ndarray
        ``clip((width / expected - r0) / (r1 - r0), 0, 1)`` in slow frames, else 0.
    """
    w = np.asarray(width_hz, dtype=float)
    e = np.asarray(expected_hz, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = w / e
        out = np.clip((r - ratio[0]) / (ratio[1] - ratio[0]), 0.0, 1.0)
    good = np.isfinite(out) & (e > 0) & (e < slow_bins * float(df_hz))
    return np.where(good, out, 0.0)


def line_centroid(psd, floor, mu0, s_obs, lo, hi, *, halfwidth=CENTROID_HALFWIDTH, n_iter=30):
    """Noise-corrected centroid of one line on one PSD row, in bins, and its window.

    Parameters
    ----------
    psd : ndarray, shape (nbins,)
        Averaged periodogram, V^2/Hz.
    floor : float
        Noise floor density, V^2/Hz.
    mu0 : float
        Starting centre, bins.
    s_obs : float
        Line rms width (kernel-broadened), bins: the window is +-``halfwidth s_obs``.
    lo, hi : int
        Bins the window must stay within (inclusive).
    halfwidth : float
        Window half-width, widths.
    n_iter : int
        Iterations (stops earlier when the centre moves less than 1e-7 bins).

    Returns
    -------
    (float, ndarray, ndarray, float) or None
        Centroid (bins), the window's bin indices and weights, and ``S0 = sum w (P - N)``;
        None when the line power in the window is not positive.
    """
    h = max(halfwidth * float(s_obs), 2.0)
    m = float(mu0)
    idx = wts = None
    s0 = 0.0
    for _ in range(n_iter):
        a = min(max(m - h, lo - 0.5), hi + 0.5)
        b = min(max(m + h, lo - 0.5), hi + 0.5)
        if b - a < 1.0:
            return None
        ka, kb = int(math.floor(a + 0.5)), int(math.floor(b + 0.5))
        kb = min(kb, hi)
        idx = np.arange(ka, kb + 1)
        wts = np.ones(idx.size)
        wts[0] = ka + 0.5 - a
        wts[-1] = min(b - (kb - 0.5), 1.0) if idx.size > 1 else b - a
        q = (psd[idx] - floor) * wts
        s0 = float(q.sum())
        if not s0 > 0:
            return None
        new = float((q * idx).sum() / s0)
        done = abs(new - m) < 1e-7
        m = new
        if done:
            break
    return m, idx, wts, s0


def correct_smeared(freqs_hz, psd, f_hz, width_hz, sigma_f_hz, floor, ok, expected_hz, *,
                    n_averages, bin_correlation, kernel_var_hz2, mask=None, slow_df_hz=None):
    """Move the estimates of smeared lines in slow frames towards their centroid (in place).

    See the module docstring.  ``f_hz`` and ``sigma_f_hz`` are updated where the weight
    (:func:`smear_weight`) is positive and the centroid exists; the width, power and
    ``ok`` stay those of the Whittle fit.

    Parameters
    ----------
    freqs_hz : ndarray, shape (nbins,)
        Bin frequencies, Hz.
    psd : ndarray, shape (nframes, nbins)
        The PSD rows the estimates were made on, V^2/Hz.
    f_hz, width_hz, sigma_f_hz : ndarray, shape (nframes,)
        Whittle centre, rms width (kernel removed) and sigma, Hz (``f_hz`` and
        ``sigma_f_hz`` updated).
    floor : ndarray, shape (nframes,)
        The Whittle fit's floor density, V^2/Hz.
    ok : ndarray of bool, shape (nframes,)
        Frames with an estimate.
    expected_hz : ndarray, shape (nframes,)
        Expected speckle rms width of each frame's line, Hz.
    n_averages, bin_correlation, kernel_var_hz2 : float
        ``Welch.line_kwargs`` of the PSD.
    mask : ndarray of bool, shape (nbins,), optional
        Bins used (others interpolated across, as the estimators do).
    slow_df_hz : float, optional
        Bin width that :data:`SLOW_LINE_BINS` counts in, Hz (default that of ``freqs_hz``).

    Returns
    -------
    ndarray
        The weight per frame (0 where unchanged).
    """
    freqs = np.asarray(freqs_hz, dtype=float)
    df = freqs[1] - freqs[0]
    wgt = smear_weight(width_hz, expected_hz, df if slow_df_hz is None else slow_df_hz)
    wgt = np.where(np.asarray(ok, dtype=bool) & np.isfinite(f_hz), wgt, 0.0)
    rows = np.flatnonzero(wgt > 0)
    if rows.size == 0:
        return wgt
    p = np.asarray(psd)
    if mask is not None and not np.all(mask):
        from .spurs import fill_masked

        p = fill_masked(np.asarray(p[rows], dtype=np.float64), mask)
        p_rows = {int(r): p[i] for i, r in enumerate(rows)}
    else:
        p_rows = {int(r): np.asarray(p[r], dtype=np.float64) for r in rows}
    nb = freqs.size
    kv = float(kernel_var_hz2) / (df * df)
    for r in rows:
        mu = (f_hz[r] - freqs[0]) / df
        s_obs = math.sqrt((width_hz[r] / df) ** 2 + kv)
        # the window is not held to the search band: that band is centred on the peak,
        # not on the line's mean, and would truncate a wide line
        got = line_centroid(p_rows[int(r)], float(floor[r]), mu, s_obs, 1, nb - 2)
        if got is None:
            wgt[r] = 0.0
            continue
        c, idx, wts, s0 = got
        pr = p_rows[int(r)][idx]
        var_c = bin_correlation / n_averages * float(
            np.sum(wts ** 2 * (idx - c) ** 2 * pr ** 2)) / s0 ** 2 * df * df
        w = wgt[r]
        var_m = float(sigma_f_hz[r]) ** 2
        f_hz[r] = f_hz[r] + w * (freqs[0] + c * df - f_hz[r])
        sigma_f_hz[r] = math.sqrt(max((1 - w * w) * var_m + w * w * var_c, 0.0))
    return wgt


def correct_line_estimate(est, freqs_hz, psd, *, expected_rel_width, zero_hz, slow_df_hz,
                          line_kwargs, mask=None):
    """:func:`correct_smeared` applied to a :class:`ldvsig.estimators.LineEstimate` of rows.

    Parameters
    ----------
    est : LineEstimate
        Whittle estimates of the PSD rows, shape (nframes,).
    freqs_hz, psd : ndarray
        The bins and PSD rows (nframes, nbins) estimated, Hz and V^2/Hz.
    expected_rel_width : float
        Expected relative rms width of the speckle line (``ProcessConfig``).
    zero_hz : float
        Line frequency of zero speed, Hz (the expected width is relative to it).
    slow_df_hz : float
        Bin width of the frame's Welch PSD, Hz (:data:`SLOW_LINE_BINS` counts in it; the
        PSD estimated may be a longer-segment one, :func:`ldvsig.pipeline.refine_narrow_lines`).
    line_kwargs : dict
        ``Welch.line_kwargs`` of the PSD.
    mask : ndarray of bool, optional
        Bins used.

    Returns
    -------
    LineEstimate
        ``est`` with ``f_hz`` and ``sigma_f_hz`` of smeared slow lines replaced.
    """
    import dataclasses

    f = np.array(est.f_hz, dtype=np.float64).reshape(-1)
    sig = np.array(est.sigma_f_hz, dtype=np.float64).reshape(-1)
    width = np.asarray(est.width_hz, dtype=np.float64).reshape(-1)
    expected = expected_rel_width * np.abs(np.nan_to_num(f) - zero_hz)
    wgt = correct_smeared(freqs_hz, np.asarray(psd).reshape(f.size, -1), f, width, sig,
                          np.asarray(est.floor, dtype=np.float64).reshape(-1),
                          np.asarray(est.ok, dtype=bool).reshape(-1), expected,
                          n_averages=float(line_kwargs["n_averages"]),
                          bin_correlation=float(line_kwargs["bin_correlation"]),
                          kernel_var_hz2=float(line_kwargs["kernel_var_hz2"]),
                          mask=mask, slow_df_hz=slow_df_hz)
    if not np.any(wgt > 0):
        return est
    shape = np.shape(est.f_hz)
    return dataclasses.replace(est, f_hz=f.reshape(shape), sigma_f_hz=sig.reshape(shape))
