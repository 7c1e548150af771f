"""The signal pipeline: raw photodetector captures -> velocity track (``ldv process``).

Per output frame (``rate_hz``, 50 Hz by default) of ``frame_len = round(fs /
rate_hz)`` samples:

0. Sample checks (:func:`frame_checks`): constant, clipped, non-finite, partly
   constant (lost samples) and interference-burst frames get a reason code and
   no line -- never a capture error.  Spurs (:mod:`ldvsig.spurs`): stationary
   narrow lines in the whole-frame periodograms of two probe frames per block
   are masked in the Welch spectra (the shift frequency always), so a fixed tone
   is neither acquired nor pulls the estimate, and the line crossing it keeps its
   track.
1. Welch-averaged, windowed real FFT (:class:`ldvsig.spectrum.Welch`: pyfftw
   plans made once, float32, mean removed per segment).  DC and low-frequency
   removal and the band-pass are done in the frequency domain: every later
   step only looks at the bins of the Doppler band (the band of speeds
   ``min_speed_mps..max_speed_mps``, shifted by the acousto-optic frequency
   shift), which is what zeroing the bins outside the band would do, at no cost.
2. Noise floor: a local profile over the band (trimmed means in log-spaced
   blocks, :func:`floor_profile`), so that coloured noise (1/f, RIN roll-off) is
   not taken for a line; the line estimator gets the profile's level at the
   candidate.
3. Coarse full-band peak: a matched filter whose width follows the expected
   speckle line width (``expected_rel_width`` times frequency), expressed as a
   significance in noise sigmas (excess power over the floor divided by its
   standard deviation, using the Welch equivalent degrees of freedom and the
   window's bin correlation).
4. The line's estimate around that peak by the selected estimator
   (:data:`ldvsig.estimators.ESTIMATORS`): the noise-corrected spectral moment
   (iterated in a window of +-``line_sigmas`` line widths), the Whittle
   maximum-likelihood fit, or a tone peak interpolator on the frame's samples;
   the line's significance over the floor (noise sigmas) is computed within
   +-2 line widths.  A line the auto-sized Welch under-resolves (slow frames) is
   estimated again on longer segments (:func:`refine_narrow_lines`).
5. Tracking (:mod:`ldvsig.tracking`): a sequential pass choosing and
   validating the line per frame.

Steps 1-4 are :func:`analyse_frames`, a pure function of a block of whole
frames, run in parallel on ``workers`` threads (the FFT and numba kernels
release the GIL).  Captures are streamed in chunks of whole frames, so memory
stays bounded whatever the capture's length.

The speed along the LDV's forward axis is ``v = k f_D`` with the Doppler
frequency ``f_D = f - f_shift - f_offset`` and the scale factor
``k = wavelength / (2 cos theta)`` (``formats.md``), or the calibrated one
(:class:`ldvsig.ldv_params.Calibration`: ``scale_factor_mps_per_hz``, else
``k0 / (1 + scale_error)``; ``frequency_offset_hz`` is ``f_offset``).
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import functools
import math
import os
import threading
from collections import deque
from pathlib import Path

import numpy as np

from .errors import InputError
from .ldv_params import Calibration, calibration_label, nominal_scale_factor
from .track import Track
from .tracking import (
    REASON_CLIPPED,
    REASON_CONSTANT,
    REASON_DROPOUT,
    REASON_INTERFERENCE,
    REASON_NONFINITE,
    REASON_SPUR,
    REASON_VALID,
    FrameCandidates,
    FrequencyTracker,
    reason_table,
)

__all__ = ["LINE_EDGE_SIGMAS", "ProcessConfig", "FrameResults", "analyse_frames", "doppler_band",
           "auto_nperseg", "window_samples", "plan_capture", "alias_speed_mps", "fit_max_speed",
           "add_chirp_sigma_hz", "floor_profile", "process_capture", "frame_checks",
           "block_spurs", "analyse_block", "analyse_block_file", "TrackStepper",
           "track_columns", "track_attrs",
           "SPECKLE_ESTIMATORS", "TONE_ESTIMATORS"]

SPECKLE_ESTIMATORS = ("moment", "whittle")
TONE_ESTIMATORS = ("parabolic", "gaussian", "jacobsen", "quinn2", "macleod", "candan",
                   "aboutanios")


@dataclasses.dataclass(frozen=True)
class ProcessConfig:
    """Settings of the signal pipeline (SI units; frequencies in Hz).

    Attributes
    ----------
    rate_hz : float
        Output frame rate, Hz (frame length ``round(fs / rate_hz)`` samples).
    estimator : str
        Line estimator: ``"whittle"`` (maximum-likelihood line + floor fit, default:
        the smallest error measured, see ``benchmarks/speckle_accuracy.py``),
        ``"moment"`` (noise-corrected spectral moment) or a tone
        interpolator (``"parabolic"``, ``"gaussian"``, ``"jacobsen"``, ``"quinn2"``,
        ``"macleod"``, ``"candan"``, ``"aboutanios"``).
    nperseg : int or None
        Welch segment length, samples; None picks :func:`auto_nperseg`.
    overlap : float or None
        Welch segment overlap as a fraction of ``nperseg`` (0 <= overlap < 1);
        None: the default of the window (see :meth:`welch_window`).
    window : str, tuple or None
        Welch window (``scipy.signal.get_window`` name or tuple); None: a
        Tukey window (taper 0.25) with 12.5 % overlap for ``"moment"``, Hann with
        50 % overlap otherwise (see :meth:`welch_window`).
    min_speed_mps, max_speed_mps : float
        Speed range, m/s; sets the Doppler band and the aliasing check.
        ``max_speed_mps=None`` (default): :data:`DEFAULT_MAX_SPEED_MPS`, lowered to
        what the capture's sample rate can hold (:func:`fit_max_speed`), so the
        defaults work on any capture, as ``ldv process`` without ``--max-speed``.
    frequency_shift_hz : float or None
        Acousto-optic frequency shift added to the Doppler frequency, Hz (None:
        the capture's ``frequency_shift_hz`` attribute if present, else 0).
    reverse : bool or None
        Also search reverse motion (line below the shift, negative velocity); None:
        whenever there is a frequency shift.
    expected_rel_width : float
        Expected rms width of the speckle line relative to its frequency (sets
        the matched filter and ``auto_nperseg``).
    min_snr_db : float
        Validity: minimum spectral peak over noise floor, dB (not applied with the
        tone estimators, whose ``snr_db`` is the per-sample tone SNR eta).  The
        default -10 dB leaves the decision to ``min_detection``: a 1 % line at -20 dB
        full-band SNR peaks only -1.5 dB over the floor yet is detected at 30 sigma.
    min_detection : float
        Validity: minimum significance of the line's excess power, noise sigmas.
    max_rel_width : float
        Validity: maximum line rms width relative to its frequency.
    max_jump_rel : float
        Tracking gate: smallest allowed deviation from the prediction, relative.
    gate_sigmas : float
        Tracking gate in combined sigmas, when wider.
    search_rel : float
        Half-width of the line estimator's band around the coarse peak (and of
        the predicted search band beyond the gate), relative to frequency.
    line_sigmas : float
        Half-width of the moment estimator's window, in line widths.
    reacquire_after : int
        Invalid frames after which the full band is searched again.
    max_accel_mps2 : float
        Largest acceleration expected, m/s^2 (widens the tracking gate while the
        predictor has too few frames to estimate the acceleration itself).
    workers : int
        Threads analysing frames in parallel.
    threads : int
        FFTW threads per transform (keep 1 when ``workers`` > 1).
    chunk_s : float
        Streaming chunk length, s (whole frames).
    calibration : Calibration or None
        Calibrated scale factor / scale error / frequency offset.
    detect_spurs : bool
        Find stationary narrow lines (spurs) in every block and mask them
        (:mod:`ldvsig.spurs`); speckle estimators only (a tone interpolator's bench
        tone is itself a fixed line).
    clip_fraction, burst_ratio : float
        Bad-frame tests of :func:`frame_checks` (samples at a rail; burst amplitude).
    confirm_m, confirm_n : int
        A new track is valid once ``confirm_m`` of its first ``confirm_n`` frames hold
        the line inside the gate (M-of-N confirmation).
    fft_plan : {"tuned", "estimate"}
        FFT plans of the Welch PSD (:func:`fft_plan_options`): ``"tuned"`` (timed once
        per machine, cached as FFTW wisdom; every process on the machine then uses the
        same plan and agrees to the bit) or ``"estimate"`` (untimed, no cache).
    """

    rate_hz: float = 50.0
    estimator: str = "whittle"
    nperseg: int | None = None
    overlap: float | None = None
    window: str | tuple | None = None
    min_speed_mps: float = 0.5
    max_speed_mps: float | None = None
    frequency_shift_hz: float | None = None
    reverse: bool | None = None
    expected_rel_width: float = 0.005
    min_snr_db: float = -10.0
    min_detection: float = 8.0
    max_rel_width: float = 0.03
    max_jump_rel: float = 0.02
    gate_sigmas: float = 6.0
    search_rel: float = 0.03
    line_sigmas: float = 3.0
    reacquire_after: int = 5
    max_accel_mps2: float = 15.0
    workers: int = 2
    threads: int = 1
    chunk_s: float = 0.5
    calibration: Calibration | None = None
    detect_spurs: bool = True
    clip_fraction: float = 1e-3
    burst_ratio: float = 5.0
    confirm_m: int = 3
    confirm_n: int = 4
    fft_plan: str = "tuned"

    def __post_init__(self):
        def bad(field, msg):
            raise InputError(msg, field=field, value=getattr(self, field))
        if not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            bad("rate_hz", "must be a positive number of Hz")
        allowed = SPECKLE_ESTIMATORS + TONE_ESTIMATORS
        if self.estimator not in allowed:
            bad("estimator", f"must be one of {', '.join(allowed)}")
        if self.nperseg is not None and int(self.nperseg) < 16:
            bad("nperseg", "must be at least 16 samples")
        if self.overlap is not None and not 0 <= self.overlap < 1:
            bad("overlap", "must be in [0, 1)")
        if self.window is not None:
            window_samples(self.window, 64)  # InputError for an unknown window
        if not (np.isfinite(self.min_speed_mps) and self.min_speed_mps >= 0):
            bad("min_speed_mps", "must be >= 0 m/s")
        if self.max_speed_mps is not None and not (
                np.isfinite(self.max_speed_mps) and self.max_speed_mps > self.min_speed_mps):
            bad("max_speed_mps", f"must exceed min_speed_mps={self.min_speed_mps}")
        if self.frequency_shift_hz is not None and not np.isfinite(self.frequency_shift_hz):
            bad("frequency_shift_hz", "must be finite")
        for name in ("expected_rel_width", "max_rel_width", "max_jump_rel", "search_rel",
                     "line_sigmas", "gate_sigmas", "chunk_s", "max_accel_mps2"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                bad(name, "must be positive")
        if int(self.workers) < 1:
            bad("workers", "must be at least 1")
        if int(self.threads) < 1:
            bad("threads", "must be at least 1")
        if int(self.reacquire_after) < 1:
            bad("reacquire_after", "must be at least 1")
        if not 0 < self.clip_fraction < 1:
            bad("clip_fraction", "must be in (0, 1)")
        if not (np.isfinite(self.burst_ratio) and self.burst_ratio > 1):
            bad("burst_ratio", "must exceed 1")
        if int(self.confirm_m) < 1:
            bad("confirm_m", "must be at least 1")
        if int(self.confirm_n) < int(self.confirm_m):
            bad("confirm_n", f"must be at least confirm_m={self.confirm_m}")
        if self.fft_plan not in ("tuned", "estimate"):
            bad("fft_plan", "must be 'tuned' or 'estimate'")

    def welch_window(self):
        """The Welch window and overlap fraction used: ``(window, overlap)``.

        Defaults: for the moment estimator a Tukey window with taper fraction 0.25
        and 12.5 % overlap (the tapers overlap, so every sample is used with nearly
        full weight; the centroid's accuracy equals that of Hann with 50 % overlap
        -- see ``benchmarks/speckle_accuracy.py`` -- for two thirds of the FFT
        work); for the Whittle fit and the tone interpolators Hann with 50 %
        overlap (the Whittle model assumes the compact Hann kernel: with the Tukey
        window's higher sidelobes it loses accuracy on narrow lines at high SNR).
        """
        if self.window is None:
            if self.estimator == "moment":
                return ("tukey", 0.25), (0.125 if self.overlap is None else self.overlap)
            return "hann", (0.5 if self.overlap is None else self.overlap)
        return self.window, (0.5 if self.overlap is None else self.overlap)

    def replace(self, **changes):
        """A copy with ``changes`` applied."""
        return dataclasses.replace(self, **changes)


@dataclasses.dataclass(frozen=True)
class FrameResults:
    """Per-frame analysis of a block of frames (arrays shape (n,) unless noted).

    Attributes
    ----------
    start_index : ndarray of int64
        First sample of each frame (index into the block's capture).
    f_hz, width_hz, sigma_f_hz : ndarray
        Full-band candidate line: centre, rms width, 1-sigma centre uncertainty, Hz.
    snr_db : ndarray
        Spectral peak over noise floor, dB.
    power : ndarray
        Line power (estimator's units, V^2).
    ok : ndarray of bool
        Estimator converged.
    detection : ndarray
        Significance of the line's excess power over the floor, noise sigmas.
    peak_hz, peak_detection : ndarray
        Coarse matched-filter peak of the Doppler band (Hz) and its significance.
    floor : ndarray
        Noise floor, V^2/Hz.
    psd : ndarray, shape (n, nbins) or None
        Welch PSDs (V^2/Hz), kept on request (for re-estimation in a band).
    spectrogram : ndarray, shape (n, spectrogram_bins) or None
        PSD averaged into ``spectrogram_bins`` equal bins over 0..fs/2, V^2/Hz.
    freqs_hz : ndarray, shape (nbins,)
        Bin frequencies of ``psd``, Hz.
    n_averages : float
        Equivalent number of averaged periodograms (Welch dof / 2).
    floor_profile : ndarray, shape (n, nband) or None
        Local noise floor of bins ``band_start:band_start + nband`` (V^2/Hz), kept
        with ``psd``.
    band_start : int
        First bin of the searched band.
    reason : ndarray of uint8 or None
        Sample-level reason code per frame (0 = samples fine; :func:`frame_checks`).
    spurs : tuple of ldvsig.spurs.Spur
        Spurs masked in this block.
    keep : ndarray of bool, shape (nbins,) or None
        Welch bins used (False: masked around a spur; ``psd`` holds them
        interpolated).
    """

    start_index: np.ndarray
    f_hz: np.ndarray
    width_hz: np.ndarray
    sigma_f_hz: np.ndarray
    snr_db: np.ndarray
    power: np.ndarray
    ok: np.ndarray
    detection: np.ndarray
    peak_hz: np.ndarray
    peak_detection: np.ndarray
    floor: np.ndarray
    psd: np.ndarray | None
    spectrogram: np.ndarray | None
    freqs_hz: np.ndarray
    n_averages: float
    floor_profile: np.ndarray | None = None
    band_start: int = 0
    reason: np.ndarray | None = None
    spurs: tuple = ()
    keep: np.ndarray | None = None

    def __len__(self):
        return len(self.start_index)


# ---------------------------------------------------------------------------------------------
def doppler_band(*, scale_mps_per_hz, min_speed_mps, max_speed_mps, frequency_shift_hz=0.0,
                 frequency_offset_hz=0.0):
    """Doppler band (lo_hz, hi_hz) of the speed range: ``f = v / k + f_shift + f_offset``.

    Parameters
    ----------
    scale_mps_per_hz : float
        Scale factor k, m/s per Hz.
    min_speed_mps, max_speed_mps : float
        Speed range, m/s (forward motion).
    frequency_shift_hz, frequency_offset_hz : float
        Acousto-optic shift and calibrated offset, Hz.

    Returns
    -------
    (float, float)
        Band edges, Hz.
    """
    base = frequency_shift_hz + frequency_offset_hz
    return (base + min_speed_mps / scale_mps_per_hz, base + max_speed_mps / scale_mps_per_hz)


def auto_nperseg(fs, frame_len, band_hz, *, expected_rel_width=0.005):
    """Welch segment length: bins about a fifth of the line width at mid band.

    ``df = expected_rel_width * f_mid / 5`` with ``f_mid`` the middle of the
    Doppler band, rounded to a power of two and clipped so that a frame holds at
    least 16 segments (and ``nperseg`` is 256..65536).

    Parameters
    ----------
    fs : float
        Sample rate, Hz.
    frame_len : int
        Frame length, samples.
    band_hz : (float, float)
        Doppler band, Hz.
    expected_rel_width : float
        Expected relative rms line width.

    Returns
    -------
    int
        Segment length, samples.
    """
    f_mid = 0.5 * (band_hz[0] + band_hz[1])
    df = max(expected_rel_width * f_mid / 5.0, fs / 65536)
    n = 2 ** int(round(math.log2(fs / df)))
    n_max = 2 ** int(math.floor(math.log2(max(frame_len / 16, 16))))
    return int(min(max(n, 256), n_max, 65536))


def window_samples(window, n):
    """Periodic window samples: :func:`ldvsig.spectrum.get_window` (kept for callers)."""
    from .spectrum import get_window

    return get_window(window, n)


def _welch(fs, config, frame_len, band_hz, *, iq=False):
    """The Welch instance of a capture: one-sided for real samples, two-sided for I/Q."""
    from .spectrum import Welch

    nperseg = config.nperseg or auto_nperseg(fs, frame_len, band_hz,
                                             expected_rel_width=config.expected_rel_width)
    if nperseg > frame_len:
        raise InputError(f"Welch segment longer than a frame of {frame_len} samples",
                         field="nperseg", value=nperseg)
    window, overlap = config.welch_window()
    noverlap = int(round(overlap * nperseg))
    noverlap = min(noverlap, nperseg - 1)
    return Welch(fs, nperseg=nperseg, noverlap=noverlap,
                 window=window_samples(window, nperseg), threads=config.threads,
                 return_onesided=not iq, **fft_plan_options(config.fft_plan, nperseg))


def fft_plan_options(fft_plan, nfft):
    """:class:`ldvsig.spectrum.Welch` planner options of ``ProcessConfig.fft_plan``.

    ``"tuned"``: the plan FFTW picks by timing (``FFTW_PATIENT`` up to 16384 points,
    1.4 s at 4096 on this project's 2-core machine; ``FFTW_MEASURE`` above, where a
    patient search takes 8 s at 65536), timed once per machine and shape and rebuilt
    from the wisdom cache by every later run (:func:`ldvsig.wisdom.cached_plan`).
    ``"estimate"``: FFTW's untimed choice (``FFTW_ESTIMATE``), 20-35 % slower on the
    pipeline's float32 blocks, but no planning and no cache (:func:`process_capture`
    neither reads nor writes it; wisdom this process already holds is still used).
    """
    if fft_plan == "estimate":
        return {"planner_effort": "FFTW_ESTIMATE"}
    effort = "FFTW_PATIENT" if int(nfft) <= 16384 else "FFTW_MEASURE"
    return {"planner_effort": effort, "cached_plan": True}


def _estimate_band(band_hz, fs, config):
    """Bins the estimators look at: the Doppler band widened by the line's width.

    A band reaching below 0 Hz (I/Q captures: signed Doppler) widens outward on
    both sides and stops at -fs/2.
    """
    lo, hi = band_hz
    m = config.search_rel
    return (max(lo - m * abs(lo), -0.999 * fs / 2 if lo < 0 else 0.0),
            min(hi + m * abs(hi), 0.999 * fs / 2))


def _smear_setting(fs, frame_len, band_hz, zero_hz, config):
    """``smear`` of :func:`_line`: ``(zero_hz, df_hz)``, ``df_hz`` the bin width of the
    auto-sized Welch (:func:`auto_nperseg`, whatever ``config.nperseg``), in which a frame
    is slow when its expected line is under a bin (:mod:`ldvsig.sweep`)."""
    return (zero_hz, fs / auto_nperseg(fs, frame_len, band_hz,
                                       expected_rel_width=config.expected_rel_width))


def _line(freqs, psd, floor, bands, config, lkw, mask=None, method=None, smear=None):
    """Line estimates of PSD rows ``psd`` (n, nbins) in per-row ``bands`` (n, 2), Hz.

    With ``smear = (zero_hz, df_hz)`` (the line frequency of zero speed, the bin width of
    the frame's Welch), Whittle estimates of slow frames whose line a sweep within the
    frame smears are moved to the frame-mean Doppler
    (:func:`ldvsig.sweep.correct_line_estimate`).
    """
    from .estimators import estimate_line

    method = method or config.estimator
    est = estimate_line(freqs, psd, floor=floor, method=method, band=bands,
                        halfwidth=config.line_sigmas, mask=mask, **lkw)
    if smear is not None and method == "whittle":
        from .sweep import correct_line_estimate

        est = correct_line_estimate(est, freqs, psd, zero_hz=smear[0],
                                    slow_df_hz=smear[1],
                                    expected_rel_width=config.expected_rel_width,
                                    line_kwargs=lkw, mask=mask)
    return est


def frame_checks(frames, *, n_sub=64, clip_fraction=1e-3, burst_ratio=5.0):
    """Sample-level reason codes of bad frames (0 = fine; :data:`ldvsig.tracking.REASONS`).

    Each frame is cut into ``n_sub`` sub-blocks; from their minima and maxima:

    * ``REASON_NONFINITE``: NaN or infinite samples (float captures);
    * ``REASON_CONSTANT``: all samples equal (an all-zero or stuck frame);
    * ``REASON_CLIPPED``: at least ``clip_fraction`` of the samples (and 8) sit at the
      frame's largest or smallest value, and more than 4 times as many as at the next
      value inward -- the histogram piles up at the rail, where an unclipped signal's
      tail thins out (works for any ADC width and for float captures);
    * ``REASON_DROPOUT``: a sub-block is constant while the frame is not (lost samples);
    * ``REASON_INTERFERENCE``: a sub-block's peak-to-peak exceeds ``burst_ratio`` times
      the 75th percentile of the frame's sub-blocks (a short burst far above the
      signal and noise; speckle fades change the sub-block amplitude by much less).

    Parameters
    ----------
    frames : ndarray, shape (nframes, frame_len)
        Samples (ADC counts or V).
    n_sub : int
        Sub-blocks per frame.
    clip_fraction : float
        Fraction of samples at a rail that makes a frame clipped.
    burst_ratio : float
        Sub-block peak-to-peak over the frame's 75th percentile that makes a burst.

    Returns
    -------
    ndarray of uint8, shape (nframes,)
    """
    x = np.asarray(frames)
    if x.dtype.kind == "c":  # I/Q: each channel checked; one dead channel is a dropout
        kw = dict(n_sub=n_sub, clip_fraction=clip_fraction, burst_ratio=burst_ratio)
        ri, rq = frame_checks(x.real, **kw), frame_checks(x.imag, **kw)
        one_dead = (ri == REASON_CONSTANT) != (rq == REASON_CONSTANT)
        out = np.where(ri != 0, ri, rq).astype(np.uint8)
        out[one_dead & (out == REASON_CONSTANT)] = REASON_DROPOUT
        return out
    nfr, n = x.shape
    reason = np.zeros(nfr, dtype=np.uint8)
    if x.dtype.kind == "f":
        fin = np.isfinite(x).all(axis=1)
        if not fin.all():
            reason[~fin] = REASON_NONFINITE
            x = np.where(fin[:, None], x, 0).astype(x.dtype)
    n_sub = max(1, min(int(n_sub), n // 16))
    L = n // n_sub
    r = x[:, : n_sub * L].reshape(nfr, n_sub, L)
    nrail = None
    if x.dtype.kind in "iuf" and x.flags.c_contiguous and x.dtype.itemsize <= 8 \
            and x.dtype != np.float16:  # (numba has no float16)
        from . import _kernels

        mn = np.empty((nfr, n_sub), dtype=x.dtype)
        mx = np.empty((nfr, n_sub), dtype=x.dtype)
        nrail = np.empty((nfr, 2), dtype=np.int64)
        _kernels.block_extrema(x, n_sub, L, mn, mx, nrail)  # (one pass for both)
    else:
        mn = r.min(axis=2)
        mx = r.max(axis=2)
    fmn = mn.min(axis=1)
    fmx = mx.max(axis=1)
    const = fmx == fmn
    ptp = mx.astype(np.float64) - mn.astype(np.float64)
    ref = np.percentile(ptp, 75, axis=1)
    burst = ptp.max(axis=1) > burst_ratio * ref
    dropout = (ptp == 0).any(axis=1) & ~const
    need = max(8, int(clip_fraction * n))
    clipped = np.zeros(nfr, dtype=bool)
    check = ~const & (reason == 0)
    if nrail is not None:  # only frames with enough samples at a rail need the full test
        at_hi = (mx == fmx[:, None]).sum(axis=1) * L >= need
        at_lo = (mn == fmn[:, None]).sum(axis=1) * L >= need
        check &= (at_hi & (nrail[:, 0] >= need)) | (at_lo & (nrail[:, 1] >= need))
    for k in np.flatnonzero(check):
        row = x[k]
        for rail, inward, ext in ((fmx[k], np.less, mx[k]), (fmn[k], np.greater, mn[k])):
            # count only in the sub-blocks that reach the rail (one or two, unless clipped)
            at = np.flatnonzero(ext == rail)
            if len(at) * L < need:
                continue
            c = int(np.count_nonzero(r[k, at] == rail))
            if c < need:
                continue
            rest = row[inward(row, rail)]
            nxt = rest.max() if inward is np.less else rest.min()
            if c > 4 * int(np.count_nonzero(row == nxt)):
                clipped[k] = True
                break
    fine = reason == 0
    for code, hit in ((REASON_INTERFERENCE, burst), (REASON_DROPOUT, dropout),
                      (REASON_CLIPPED, clipped), (REASON_CONSTANT, const)):
        reason[hit & fine] = code  # the later, the stronger (constant beats the rest)
    return reason


def _detections(f_hz, width_hz, freqs, psd, floor, k_eff, bin_corr, profile=None):
    """Significance (noise sigmas) of the excess power within +-2 widths of each line.

    The excess is measured against ``profile = (i0, prof)`` (the local floor of bins
    ``i0:`` per frame, see :func:`floor_profile`) where given, else ``floor``.
    """
    df = freqs[1] - freqs[0]
    nfr, nb = psd.shape
    out = np.zeros(nfr)
    good = np.isfinite(f_hz) & np.isfinite(width_hz) & (floor > 0)
    if not good.any():
        return out
    half = np.maximum(2.0 * np.where(good, width_hz, 0.0), 1.5 * df)
    fc = np.where(good, f_hz, 0.0)
    i0 = np.clip(np.ceil((fc - half - freqs[0]) / df), 0, nb).astype(np.int64)
    i1 = np.clip(np.floor((fc + half - freqs[0]) / df) + 1, 0, nb).astype(np.int64)
    if profile is not None:
        p0, prof = profile
        i0 = np.clip(i0, p0, p0 + prof.shape[1])
        i1 = np.clip(i1, p0, p0 + prof.shape[1])
    rows = np.flatnonzero(good & (i1 > i0))
    for k in rows:  # short slices; a cumsum over all bins would cost more
        m = i1[k] - i0[k]
        seg = psd[k, i0[k]:i1[k]].astype(np.float64)
        if profile is not None:
            excess = float(np.mean(seg / prof[k, i0[k] - p0:i1[k] - p0])) - 1.0
        else:
            excess = float(np.mean(seg)) / floor[k] - 1.0
        out[k] = excess * math.sqrt(m * k_eff / bin_corr)
    return out


def floor_profile(psd, freqs_hz, *, keep=None, n_averages=None, rel=0.1, min_bins=12):
    """Local noise floor of each bin: trimmed means in log-spaced blocks, interpolated.

    The band is cut into blocks about ``rel`` of their frequency wide (at least
    ``min_bins`` bins); in each, :func:`ldvsig.spectrum.noise_floor` with
    ``method="trimmed"`` (bins above the gamma 99.9 % quantile -- the line --
    excluded, bias corrected) gives the level; the levels are interpolated in
    log-log between block centres (and extrapolated along the end slopes).  This
    follows coloured noise (1/f, RIN roll-off) that a single median would miss, so
    a dropout frame's flicker noise at the band's low edge is not taken for a line.

    Parameters
    ----------
    psd : ndarray, shape (nframes, nbins)
        Averaged periodograms of the band, V^2/Hz.
    freqs_hz : ndarray, shape (nbins,)
        Their frequencies, Hz (> 0).
    keep : ndarray of bool, shape (nbins,), optional
        Bins to use (others, e.g. a shifter's carrier, are interpolated over).
    n_averages : float, optional
        Equivalent number of averages K (for the bias corrections).
    rel, min_bins : float, int
        Block width relative to frequency, and its minimum in bins.

    Returns
    -------
    ndarray, shape (nframes, nbins)
        Floor density per bin, V^2/Hz.
    """
    f = np.ascontiguousarray(freqs_hz, dtype=float)
    nb = len(f)
    keep = np.ones(nb, dtype=bool) if keep is None else np.asarray(keep, dtype=bool)
    blocks, lc, lf, j = _floor_layout(f.tobytes(), keep.tobytes(), float(rel), int(min_bins))
    from .spectrum import trimmed_floor_blocks

    # every block's trimmed floor for all frames at once: equal to a loop over the blocks
    # to rounding (1e-11 in the track), 12 % less CPU for the whole pipeline
    lev = np.asarray(trimmed_floor_blocks(psd, blocks, n_averages=n_averages), dtype=float)
    lev = lev.reshape(psd.shape[0], len(blocks))
    if len(blocks) == 1:
        return np.repeat(lev, nb, axis=1)
    from . import _kernels

    # linear interpolation in log-log between block centres (np.interp's formula, one
    # segment index per bin for all frames); the half blocks beyond the outer centres
    # follow the end slopes (a 1/f floor keeps rising towards the band's low edge)
    with np.errstate(divide="ignore", invalid="ignore"):
        ll = np.log(lev)
        v = np.empty((psd.shape[0], nb))
        _kernels.loglog_segments(ll, lc, lf, j, v)
        return np.exp(v)


@functools.lru_cache(maxsize=16)
def _floor_layout(f_bytes, keep_bytes, rel, min_bins):
    """The blocks of :func:`floor_profile` for bins ``f`` (Hz) and ``keep``: their bin
    indices, the log of their centres, the log of the bins' frequencies and each bin's
    interpolation segment (cached: the same for every block of a capture)."""
    f = np.frombuffer(f_bytes, dtype=float)
    keep = np.frombuffer(keep_bytes, dtype=bool)
    nb = len(f)
    edges = [0]
    while edges[-1] < nb:
        a = edges[-1]
        b = int(np.searchsorted(f, max(f[a], f[1] - f[0]) * (1.0 + rel)))
        b = max(b, a + min_bins)
        if nb - b < min_bins:
            b = nb
        edges.append(min(b, nb))
    centres, blocks = [], []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        m = keep[a:b]
        if m.sum() < 4:  # (a block inside the hole of a frequency shift)
            continue
        blocks.append(np.arange(a, b)[m])
        centres.append(float(np.mean(f[a:b][m])))
    if not blocks:
        raise InputError("no noise-floor bins in the band", field="band_hz",
                         value=(float(f[0]), float(f[-1])))
    lc = np.log(np.maximum(np.asarray(centres), 1e-9))
    lf = np.log(np.maximum(f, 1e-9))
    j = np.clip(np.searchsorted(lc, lf, side="right") - 1, 0, max(len(lc) - 2, 0))
    for arr in (lc, lf, j, *blocks):
        arr.flags.writeable = False
    return tuple(blocks), lc, lf, j


def block_spurs(frames, reason, fs, *, band_hz):
    """Spurs of a block of frames: stationary narrow lines in two of its clean frames.

    The probes are the first and last frames whose ``reason`` is 0
    (:func:`ldvsig.spurs.probe_indices`); a line found in both
    (:func:`ldvsig.spurs.stationary_lines` of :func:`ldvsig.spurs.narrow_lines` in
    ``band_hz``) is a spur.

    Parameters
    ----------
    frames : ndarray, shape (nframes, frame_len)
        Samples.
    reason : ndarray of uint8, shape (nframes,)
        Sample-level reason codes (:func:`frame_checks`).
    fs : float
        Sample rate, Hz.
    band_hz : (float, float)
        Band searched, Hz.

    Returns
    -------
    list of ldvsig.spurs.Spur
    """
    from .spurs import narrow_lines, probe_indices, stationary_lines

    clean = np.flatnonzero(np.asarray(reason) == REASON_VALID)
    probes = clean[probe_indices(len(clean), 2)]
    if not len(probes):
        return []
    return stationary_lines(narrow_lines(np.asarray(frames)[probes], fs, band_hz=band_hz),
                            min_count=min(2, len(probes)))


def _signed_floor_profile(psd, freqs_hz, *, keep, n_averages):
    """:func:`floor_profile` of a band that may reach below 0 Hz (two-sided I/Q spectra).

    The log-spaced blocks of :func:`floor_profile` need positive frequencies, so
    the negative side is profiled mirrored (blocks growing away from 0 Hz on
    both sides); a side too short for its own blocks takes the other side's
    level nearest 0 Hz.  A band above 0 Hz is passed on unchanged.
    """
    f = np.asarray(freqs_hz, dtype=float)
    neg = f < 0
    if not neg.any():
        return floor_profile(psd, f, keep=keep, n_averages=n_averages)
    pos = ~neg
    out = np.empty(psd.shape)
    sides = []
    for side, sign in ((neg, -1.0), (pos, 1.0)):
        idx = np.flatnonzero(side)
        if sign < 0:
            idx = idx[::-1]  # ascending |f|
        sides.append(idx)
    have = [idx for idx in sides if np.count_nonzero(keep[idx]) >= 24]
    if not have:
        return floor_profile(psd, np.abs(f) + (f[1] - f[0]), keep=keep,
                             n_averages=n_averages)
    for idx in sides:
        if np.count_nonzero(keep[idx]) >= 24:
            out[:, idx] = floor_profile(psd[:, idx], np.abs(f[idx]), keep=keep[idx],
                                        n_averages=n_averages)
    for idx in sides:
        if np.count_nonzero(keep[idx]) < 24 and idx.size:
            other = have[0]
            out[:, idx] = out[:, other[:1]]  # the other side's level nearest 0 Hz
    return out


#: Line rms width (window kernel removed), in bins of the frame's Welch PSD, under which
#: the auto-sized Welch under-resolves the line: :func:`refine_narrow_lines` re-estimates
#: such a frame on segments long enough for 1.5 times this width
REFINE_LINE_BINS = 0.8


def refine_narrow_lines(x, fs, config, welch, cols, ok, bands, floor, *, spurs=(),
                        extra_hz=(), fine_welch=None, min_segments=16, smear=None):
    """Re-estimate, on longer Welch segments, the frames whose line is under-resolved.

    A line narrower than :data:`REFINE_LINE_BINS` bins (rms, kernel removed) of the
    frame's Welch PSD -- with the auto-sized segment (4096 samples at 20 MS/s) a
    0.5 % line below about 3.5 m/s -- is mostly the window's kernel in that PSD.
    Its centre is still unbiased with the kernel-convolved model of the Whittle fit
    (:func:`ldvsig.estimators.estimate_line`), but less accurate than it can be: the
    Whittle information of the centre, ``T int (dS/df0)^2 / S^2 df`` (Whittle 1953;
    Frehlich & Yadlowsky 1994), falls as the kernel widens the observed line (RMS error
    1.5-1.8x that of 16384-sample segments at 1 m/s, 1.15x at 3 m/s,
    ``benchmarks/narrow_line_cost.py``), and its reported sigma is conservative
    (std(error / sigma) 0.8 at 1 m/s).  Such a frame's
    PSD is recomputed with ``2^j`` times longer segments, ``j`` the least making the
    line at least ``1.5 REFINE_LINE_BINS`` bins (up to ``frame_len / min_segments``
    samples and 65536), and the line is estimated again in the same band (same
    estimator, the same spurs masked).  The cost grows only for those frames (about
    one more Welch pass over each).

    ``cols`` (``f_hz``, ``width_hz``, ``sigma_f_hz``, ``power``) is updated in place
    where the new estimate is ok; ``snr_db`` and the detection stay those of the
    frame's PSD (the quality gates are set for it).

    Parameters
    ----------
    x : ndarray, shape (nframes, frame_len)
        The frames' samples.
    fs : float
        Sample rate, Hz.
    config : ProcessConfig
        Pipeline settings.
    welch : ldvsig.spectrum.Welch
        The frames' Welch.
    cols : dict of ndarray
        The frames' line estimates (updated).
    ok : ndarray of bool
        Frames with a usable line estimate.
    bands : ndarray, shape (nframes, 2)
        Search band per frame, Hz.
    floor : ndarray
        Local floor density per frame, V^2/Hz.
    spurs : sequence of ldvsig.spurs.Spur
        Spurs masked.
    extra_hz : sequence of float
        Further frequencies masked (the shifter's carrier).
    fine_welch : callable, optional
        ``fine_welch(nperseg)`` -> the Welch of that segment length (default: the
        pipeline's own, :func:`_welch`).
    min_segments : int
        Fewest segments per frame of the longer Welch.
    smear : (float, float), optional
        ``(zero_hz, df_hz)``: given, smeared lines of slow frames are moved to their
        frame-mean Doppler as in the frame's PSD (:func:`_line`, :mod:`ldvsig.sweep`).

    Returns
    -------
    ndarray of bool
        Frames re-estimated.
    """
    nfr, frame_len = x.shape
    done = np.zeros(nfr, dtype=bool)
    with np.errstate(invalid="ignore", divide="ignore"):
        s_bins = cols["width_hz"] / welch.df_hz
        cand = ok & np.isfinite(s_bins) & (s_bins < REFINE_LINE_BINS)
    if not cand.any():
        return done
    from .spurs import mask_bins

    n_max = min(65536, 2 ** int(math.floor(math.log2(max(frame_len / min_segments, 2)))))
    with np.errstate(divide="ignore", invalid="ignore"):
        j = np.ceil(np.log2(1.5 * REFINE_LINE_BINS / np.maximum(s_bins, 1e-6)))
    n2 = np.minimum(welch.nperseg * 2.0 ** np.clip(np.where(cand, j, 0), 0, 16), n_max)
    for n in np.unique(n2[cand]):
        n = int(n)
        if n <= welch.nperseg:
            continue
        rows = np.flatnonzero(cand & (n2 == n))
        if fine_welch is not None:
            fw = fine_welch(n)
        else:
            fw = _welch_cached(fs, config.replace(nperseg=n), frame_len, (0.0, 0.0),
                               iq=bool(np.iscomplexobj(x)))
        psd = fw(x if rows.size == nfr else x[rows])  # (no copy of a whole block)
        freqs = fw.freqs_hz
        margin = 64 * fw.df_hz
        i0 = max(int(np.searchsorted(freqs, bands[rows, 0].min() - margin)), 0)
        i1 = min(int(np.searchsorted(freqs, bands[rows, 1].max() + margin)), freqs.size)
        if i1 - i0 < 8:
            continue
        keep = mask_bins(freqs, list(spurs), window=fw.window, extra_hz=list(extra_hz))
        keep = keep[i0:i1]
        est = _line(freqs[i0:i1], psd[:, i0:i1], floor[rows], bands[rows], config,
                    fw.line_kwargs(frame_len), mask=None if keep.all() else keep,
                    smear=smear)
        good = np.asarray(est.ok, dtype=bool).reshape(-1)
        for key in ("f_hz", "width_hz", "sigma_f_hz", "power"):
            v = np.asarray(getattr(est, key), dtype=np.float64).reshape(-1)
            cols[key][rows[good]] = v[good]
        done[rows[good]] = True
    return done


def analyse_frames(block, fs, config, *, band_hz, hole_hz=None, zero_hz=0.0, welch=None,
                   keep_psd=False, spectrogram_bins=0, start_index=0, spurs=None,
                   fine_welch=None):
    """Analyse a block of whole frames: Welch PSD, noise floor, full-band line candidate.

    A pure function of the samples (no state), so blocks can be analysed in
    parallel.

    Parameters
    ----------
    block : array_like, shape (n_samples,) or (nframes, frame_len)
        Samples (V, or ADC counts), a whole number of frames; a 1-D block is
        cut into frames of ``round(fs / config.rate_hz)`` samples.
    fs : float
        Sample rate, Hz.
    config : ProcessConfig
        Pipeline settings.
    band_hz : (float, float)
        Doppler band in which lines are searched, Hz.
    hole_hz : (float, float), optional
        Part of the band excluded from the search and the noise floor, Hz (speeds
        below ``min_speed_mps`` around a frequency shift, where the shifter's own
        carrier leaks).
    zero_hz : float
        Line frequency of zero speed (the frequency shift plus calibrated offset),
        Hz: line widths scale with the distance from it.
    welch : ldvsig.spectrum.Welch, optional
        A prepared Welch instance (plans are kept per thread); made if None.
    keep_psd : bool
        Keep the PSDs in the result (for band re-estimation by the tracker).
    spectrogram_bins : int
        If > 0, also return the PSD averaged into this many frequency bins.
    start_index : int
        Sample index of the block's first sample (recorded per frame).
    spurs : sequence of ldvsig.spurs.Spur, optional
        Spurs known from earlier blocks, masked besides those this block finds
        (``config.detect_spurs``: stationary narrow lines in the whole-frame
        periodograms of two probe frames, the block's first and last clean ones,
        :mod:`ldvsig.spurs`).
    fine_welch : callable, optional
        ``fine_welch(nperseg)`` -> Welch for :func:`refine_narrow_lines` (default the
        pipeline's; a stand-in lets the expected-PSD analyses of
        ``benchmarks/linearity.py`` reach it).  Frames whose line the auto-sized Welch
        under-resolves are re-estimated on longer segments (``config.nperseg`` None,
        speckle estimators only).

    Returns
    -------
    FrameResults
        With ``reason`` (per frame: 0, or the sample-level reason code of
        :func:`frame_checks`), ``spurs`` (the spurs masked) and ``keep`` (the Welch
        bins used).

    Notes
    -----
    Bad frames (constant, non-finite, clipped, partly constant, interference
    bursts) never raise: they get their reason code and no line (``ok`` False).
    """
    x = np.asarray(block)
    frame_len = int(round(fs / config.rate_hz))
    if x.ndim == 1:
        nfr = len(x) // frame_len
        if nfr * frame_len != len(x):
            raise InputError(f"block is not a whole number of {frame_len}-sample frames",
                             field="block", value=len(x))
        x = x.reshape(nfr, frame_len)
    elif x.ndim != 2:
        raise InputError("block must be 1-D or (nframes, frame_len)", field="block",
                         value=x.shape)
    nfr, frame_len = x.shape
    if welch is None:
        welch = _welch(fs, config, frame_len, band_hz, iq=np.iscomplexobj(x))
    reason = frame_checks(x, clip_fraction=config.clip_fraction,
                          burst_ratio=config.burst_ratio)
    if np.any(reason == REASON_NONFINITE):  # no NaN into the FFT: zero those frames
        x = np.where((reason == REASON_NONFINITE)[:, None], 0, x).astype(x.dtype)
    psd = welch(x)  # int16 counts are read directly, converted inside the window pass
    freqs = welch.freqs_hz
    df = welch.df_hz
    lkw = welch.line_kwargs(frame_len)
    k_eff = float(lkw["n_averages"])
    bin_corr = float(lkw["bin_correlation"])
    lo_e, hi_e = _estimate_band(band_hz, fs, config)
    i0 = int(np.searchsorted(freqs, lo_e))
    i1 = int(np.searchsorted(freqs, hi_e, side="right"))
    if i1 - i0 < 8:
        raise InputError("Doppler band holds fewer than 8 spectral bins; raise nperseg",
                         field="band_hz", value=(lo_e, hi_e))
    # spurs: stationary narrow lines of this block's probe frames, and those known before
    from .spurs import fill_masked, mask_bins

    spur_list = list(spurs or ())
    # (not with the tone interpolators: their signal -- a bench tone -- is a fixed line)
    if config.detect_spurs and config.estimator not in TONE_ESTIMATORS:
        found = block_spurs(x, reason, fs, band_hz=(lo_e, hi_e))
        tol = 2.0 * fs / frame_len
        spur_list += [sp for sp in found
                      if not any(abs(sp.f_hz - o.f_hz) <= tol for o in spur_list)]
    extra = [zero_hz] if zero_hz > 0 else []  # the shifter's carrier leaks at zero speed
    keep_all = mask_bins(freqs, spur_list, window=welch.window, extra_hz=extra)
    if not keep_all.all():
        psd = psd.copy()
        psd[:, i0:i1] = fill_masked(psd[:, i0:i1], keep_all[i0:i1])
    sub = psd[:, i0:i1]
    fsub = freqs[i0:i1]
    keep = keep_all[i0:i1].copy()
    if hole_hz is not None:
        keep &= (fsub < hole_hz[0]) | (fsub > hole_hz[1])
    prof = _signed_floor_profile(sub, fsub, keep=keep, n_averages=k_eff)
    bad = ~np.all(np.isfinite(prof) & (prof > 0), axis=1)
    reason[bad & (reason == REASON_VALID)] = REASON_CONSTANT  # no noise at all: stuck
    prof_safe = np.where(bad[:, None], 1.0, prof)
    # matched filter: box of about +-expected line width, significance in noise sigmas
    h = np.maximum(1, np.rint(config.expected_rel_width * np.abs(fsub - zero_hz) / df))
    h = h.astype(np.int64)
    idx = np.arange(i1 - i0)
    a = np.clip(idx - h, 0, i1 - i0)
    b = np.clip(idx + h + 1, 0, i1 - i0)
    m = (b - a).astype(np.float64)
    ipk = np.empty(nfr, dtype=np.int64)
    peak_det = np.empty(nfr)
    from . import _kernels

    # z = (cumsum(sub / prof - 1) over [a, b)) / m * sqrt(m K / C), -inf where not finite
    # or not kept, and its first maximum per frame: one pass (NumPy's arithmetic)
    _kernels.matched_peak(np.ascontiguousarray(sub), np.ascontiguousarray(prof_safe, float),
                          a.astype(np.int64), b.astype(np.int64), m,
                          np.sqrt(m * k_eff / bin_corr), np.ascontiguousarray(keep), ipk,
                          peak_det)
    peak_hz = fsub[ipk]
    floor = prof_safe[np.arange(nfr), ipk]  # the local floor at the candidate
    floor[bad] = np.nan

    half = config.search_rel * np.abs(peak_hz - zero_hz) + 3 * df
    bands = np.stack([np.maximum(peak_hz - half, lo_e), np.minimum(peak_hz + half, hi_e)], -1)
    floor_safe = np.where(bad, 1.0, floor)
    if config.estimator in TONE_ESTIMATORS:
        from .estimators import estimate_tone

        if np.iscomplexobj(x):
            raise InputError("tone estimators need real samples; use moment or whittle for "
                             "I/Q captures", field="estimator", value=config.estimator)

        cols = {k: np.full(nfr, np.nan) for k in ("f_hz", "width_hz", "sigma_f_hz", "snr_db",
                                                   "power")}
        ok = np.zeros(nfr, dtype=bool)
        for k in np.flatnonzero(~bad):
            est = estimate_tone(x[k], fs, method=config.estimator, band=tuple(bands[k]))
            for key in cols:
                cols[key][k] = float(np.asarray(getattr(est, key)))
            ok[k] = bool(np.asarray(est.ok))
        # honest sigma: a tone interpolator on a speckle line errs by a fraction of the
        # line's width (its peak bin wanders over the line), far above the tone bound;
        # the Welch moment estimate gives the width and peak SNR of the frame's line
        from .estimators import tone_speckle_sigma_hz

        psd_safe = np.where(bad[:, None], floor_safe[:, None], psd) if bad.any() else psd
        mom = _line(freqs, psd_safe, floor_safe, bands, config, lkw,
                    mask=None if keep_all.all() else keep_all, method="moment")
        w_line = np.where(np.asarray(mom.ok).reshape(nfr),
                          np.asarray(mom.width_hz, float).reshape(nfr), 0.0)
        r_peak = 10 ** (np.asarray(mom.snr_db, float).reshape(nfr) / 10)
        spk = tone_speckle_sigma_hz(w_line, frame_len / fs, r_peak)
        cols["sigma_f_hz"] = np.sqrt(cols["sigma_f_hz"] ** 2 + np.asarray(spk) ** 2)
        cols["width_hz"] = w_line
        # a tone picked on a masked spur is the spur, not the line
        onspur = ~keep_all[np.clip(np.searchsorted(freqs, np.nan_to_num(cols["f_hz"])), 0,
                                   len(freqs) - 1)]
        ok &= ~onspur
    else:
        psd_safe = np.where(bad[:, None], floor_safe[:, None], psd) if bad.any() else psd
        smear = _smear_setting(fs, frame_len, band_hz, zero_hz, config)
        est = _line(freqs, psd_safe, floor_safe, bands, config, lkw,
                    mask=None if keep_all.all() else keep_all, smear=smear)
        cols = {k: np.asarray(getattr(est, k), dtype=np.float64).reshape(nfr)
                for k in ("f_hz", "width_hz", "sigma_f_hz", "snr_db", "power")}
        ok = np.asarray(est.ok, dtype=bool).reshape(nfr) & ~bad
        if config.nperseg is None:  # auto-sized segments: resolve the narrow lines
            refine_narrow_lines(x, fs, config, welch, cols, ok, bands, floor_safe,
                                spurs=spur_list, extra_hz=extra, fine_welch=fine_welch,
                                smear=smear)
    det = _detections(cols["f_hz"], cols["width_hz"], freqs, psd, floor_safe, k_eff, bin_corr,
                      profile=(i0, prof_safe))
    det[bad] = 0.0
    ok &= reason == REASON_VALID
    out = dict(cols, detection=det)
    spec = None
    if spectrogram_bins:
        nb = psd.shape[1] - 1
        s = int(spectrogram_bins)
        per = max(1, nb // s)
        s = nb // per
        spec = psd[:, : s * per].reshape(nfr, s, per).mean(axis=2).astype(np.float32)
    return FrameResults(start_index=start_index + frame_len * np.arange(nfr, dtype=np.int64),
                        ok=ok, peak_hz=peak_hz, peak_detection=peak_det, floor=floor,
                        psd=psd if keep_psd else None, spectrogram=spec, freqs_hz=freqs,
                        n_averages=k_eff, floor_profile=prof_safe if keep_psd else None,
                        band_start=i0, reason=reason, spurs=tuple(spur_list), keep=keep_all,
                        **out)


# ---------------------------------------------------------------------------------------------
def _as_paths(path_or_paths):
    if isinstance(path_or_paths, (str, os.PathLike)):
        return [path_or_paths]
    paths = list(path_or_paths)
    if not paths:
        raise InputError("no capture given", field="captures", value=paths)
    return paths


def _scale(info, calibration):
    k0 = nominal_scale_factor(info.wavelength_m, info.beam_angle_deg)
    if calibration is not None:
        from .ldv_params import check_calibration_geometry

        check_calibration_geometry(calibration, wavelength_m=info.wavelength_m,
                                   beam_angle_deg=info.beam_angle_deg,
                                   where=f"capture {info.path}")
    if calibration is None:
        return k0, 0.0
    if calibration.scale_factor_mps_per_hz is not None:
        k = float(calibration.scale_factor_mps_per_hz)
    else:
        k = k0 / (1.0 + calibration.scale_error)
    return k, float(calibration.frequency_offset_hz)


def _shift_of(info, config):
    """The frequency shift, Hz: ``config.frequency_shift_hz``, else the capture's attribute."""
    if config.frequency_shift_hz is not None:
        return float(config.frequency_shift_hz)
    return float(getattr(info, "frequency_shift_hz", 0.0) or 0.0)


def _check_geometry(infos):
    """Captures of one track in time order: one sample rate, no overlaps, one LDV."""
    from .capture import check_capture_sequence

    ordered = check_capture_sequence(infos)
    first = ordered[0]
    for inf in ordered[1:]:
        for name in ("wavelength_m", "beam_angle_deg", "frequency_shift_hz"):
            a, b = getattr(first, name), getattr(inf, name)
            if not math.isclose(a, b, rel_tol=1e-9):
                raise InputError(f"captures of one track must share {name} ({first.path}: "
                                 f"{a:g})", path=inf.path, field=name, value=b)
    return ordered


#: Top of the default speed range, m/s (``ProcessConfig.max_speed_mps=None``).
DEFAULT_MAX_SPEED_MPS = 40.0

#: The line's upper edge, in rms widths above its centre (the aliasing check).
LINE_EDGE_SIGMAS = 3.0


def alias_speed_mps(info, config):
    """Highest speed whose Doppler line stays below Nyquist for this capture, m/s.

    The inverse of the aliasing check of :func:`plan_capture`: the line's upper
    edge ``f (1 + 3 expected_rel_width)`` with ``f = v / k + f_shift + f_offset``
    must stay below ``fs / 2``.

    Parameters
    ----------
    info : ldvsig.capture.CaptureInfo
        The capture (sample rate, geometry, frequency shift).
    config : ProcessConfig
        Settings (calibration, frequency shift, expected line width).

    Returns
    -------
    float
        Speed, m/s (may be <= 0 if even standstill aliases).
    """
    k, offset = _scale(info, config.calibration)
    edge = 1.0 + LINE_EDGE_SIGMAS * config.expected_rel_width
    f_hi = float(info.sample_rate_hz) / (2.0 * edge)
    return (f_hi - _shift_of(info, config) - offset) * k


def fit_max_speed(config, infos):
    """``config`` with ``max_speed_mps`` lowered to what the captures can resolve.

    The ``ldv process`` default when ``--max-speed`` is not given: the speed range
    is capped at :func:`alias_speed_mps` of the slowest capture, rounded down to
    0.1 m/s, so that a capture sampled too slowly for the 40 m/s default is still
    processed over the range it can hold.  Left unchanged if that cap is not
    above ``min_speed_mps`` (the aliasing error of :func:`plan_capture` follows).

    Parameters
    ----------
    config : ProcessConfig
        Settings.
    infos : sequence of ldvsig.capture.CaptureInfo
        The captures to process.

    Returns
    -------
    ProcessConfig
    """
    if config.max_speed_mps is None:
        config = config.replace(max_speed_mps=DEFAULT_MAX_SPEED_MPS)
    if not infos:
        return config
    v = min(alias_speed_mps(inf, config) for inf in infos)
    v = math.floor(v * 10.0 * (1.0 - 1e-9)) / 10.0
    if config.min_speed_mps < v < config.max_speed_mps:
        return config.replace(max_speed_mps=v)
    return config


def plan_capture(info, config):
    """Frame length, Doppler band, scale and shift of one capture, with the input checks.

    Returns
    -------
    dict
        ``frame_len`` (samples), ``band_hz`` (Hz), ``hole_hz`` (excluded middle of the
        band around the shift when reverse motion is searched, or None), ``scale``
        (m/s per Hz), ``shift_hz``, ``offset_hz``, ``iq`` (complex samples: signed
        Doppler searched on both sides of the zero-speed line, two-sided spectrum).

    Raises
    ------
    InputError
        If the capture is shorter than one frame, or the sample rate is too low
        for ``max_speed_mps`` (the Doppler band would alias).
    """
    if config.max_speed_mps is None:            # the default speed range, as it fits
        config = fit_max_speed(config, [info])
    fs = float(info.sample_rate_hz)
    k, offset = _scale(info, config.calibration)
    shift = _shift_of(info, config)
    band = doppler_band(scale_mps_per_hz=k, min_speed_mps=config.min_speed_mps,
                        max_speed_mps=config.max_speed_mps, frequency_shift_hz=shift,
                        frequency_offset_hz=offset)
    # the line extends a few widths above the band edge; it must stay below Nyquist
    need = 2.0 * band[1] * (1.0 + LINE_EDGE_SIGMAS * config.expected_rel_width)
    if fs < need:
        raise InputError(f"sample rate too low for max speed {config.max_speed_mps:g} m/s "
                         f"(Doppler up to {band[1] / 1e6:.4g} MHz aliases; need at least "
                         f"{need:.6g} Hz, or lower --max-speed)", path=info.path,
                         field="sample_rate_hz", value=fs)
    hole = None
    base = shift + offset
    iq = bool(getattr(info, "iq", False))  # I/Q: signed Doppler, two-sided spectrum
    if iq and config.estimator in TONE_ESTIMATORS:
        raise InputError("tone estimators need real samples; use moment or whittle for I/Q "
                         "captures", path=info.path, field="estimator", value=config.estimator)
    reverse = (shift > 0 or iq) if config.reverse is None else bool(config.reverse)
    if reverse:
        if shift <= 0 and not iq:
            raise InputError("reverse motion needs a frequency shift (direction sense)",
                             path=info.path, field="frequency_shift_hz", value=shift)
        f_min = config.min_speed_mps / k
        lo = base - config.max_speed_mps / k
        if not iq:  # a real signal's line cannot cross 0 Hz
            lo = max(lo, f_min)
        if lo < base - f_min:
            hole = (base - f_min, base + f_min)
            band = (lo, band[1])
    frame_len = int(round(fs / config.rate_hz))
    if frame_len < 64:
        raise InputError(f"frame of {frame_len} samples at rate {config.rate_hz} Hz is too "
                         "short", path=info.path, field="sample_rate_hz", value=fs)
    if info.n_samples < frame_len:
        raise InputError(f"capture shorter than one frame ({frame_len} samples at "
                         f"{config.rate_hz:g} Hz)", path=info.path, field="n_samples",
                         value=int(info.n_samples))
    return {"frame_len": frame_len, "band_hz": band, "hole_hz": hole, "scale": k,
            "shift_hz": shift, "offset_hz": offset, "iq": iq}


def add_chirp_sigma_hz(t, f_hz, sigma_f_hz, width_hz, valid, *, frame_s):
    """Frame sigma with the error of a chirp weighted by speckle fading added, Hz.

    Under acceleration the Doppler frequency sweeps ``df = r T`` within a frame
    (r in Hz/s).  The spectral centroid is then the *power-weighted* mean of the
    instantaneous frequency, and the speckle intensity (exponential, correlation
    time ``1 / (2 sqrt(pi) sigma_s)`` for a Gaussian line of rms width sigma_s)
    weights the sweep unevenly: with ``N = 2 sqrt(pi) sigma_s T`` independent
    speckle cells per frame, the centroid scatters about the time-mean frequency
    by ``var = df^2 / (12 N)`` (variance of a uniform sweep, divided by N;
    :func:`ldvsig.estimators.chirp_sigma_hz`).  The estimators' sigmas assume a
    stationary line, so this is added in quadrature.
    The rate r is the local slope of the track (valid frames, ``np.gradient``),
    the intrinsic width ``sigma_s^2 = width^2 - df^2 / 12``.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Frame centre times, s.
    f_hz, sigma_f_hz, width_hz : ndarray, shape (n,)
        Line frequency, its sigma and the measured rms width, Hz.
    valid : ndarray of bool, shape (n,)
        Valid frames (others are returned unchanged).
    frame_s : float
        Frame length T, s.

    Returns
    -------
    ndarray, shape (n,)
        1-sigma frequency uncertainty per frame, Hz.
    """
    out = np.array(sigma_f_hz, dtype=float, copy=True)
    idx = np.flatnonzero(valid)
    if len(idx) < 2:
        return out
    rate = np.gradient(np.asarray(f_hz, float)[idx], np.asarray(t, float)[idx])
    sweep = rate * frame_s
    w2 = np.asarray(width_hz, float)[idx] ** 2
    sig_s = np.sqrt(np.maximum(w2 - sweep ** 2 / 12.0, 0.25 * w2))
    from .estimators import chirp_sigma_hz as chirp_term  # var = df^2 / (12 N)

    out[idx] = np.sqrt(out[idx] ** 2 + chirp_term(sweep, sig_s, frame_s) ** 2)
    return out


class TrackStepper:
    """The sequential half of :func:`process_capture`: analysed frames -> tracked frames.

    Holds the :class:`ldvsig.tracking.FrequencyTracker` (real state: the predictor's
    history, carried across blocks and captures) set up exactly as ``ldv process``
    sets it; :func:`process_capture` and the live path (:mod:`ldvsig.live`) both feed it
    :class:`FrameResults` blocks in time order, so they make the same decisions frame
    for frame whatever the block sizes.

    Parameters
    ----------
    config : ProcessConfig
        Pipeline settings.
    scale_mps_per_hz : float
        Scale factor k of the (first) capture, m/s per Hz (sets the tracker's rate limit).
    """

    def __init__(self, config, scale_mps_per_hz):
        self.config = config
        self.tone = config.estimator in TONE_ESTIMATORS
        self.tracker = FrequencyTracker(
            min_snr_db=-np.inf if self.tone else config.min_snr_db,
            min_detection=config.min_detection, max_rel_width=config.max_rel_width,
            max_jump_rel=config.max_jump_rel, gate_sigmas=config.gate_sigmas,
            search_rel=config.search_rel, reacquire_after=config.reacquire_after,
            max_gap_s=max(1.5, config.reacquire_after) / config.rate_hz,
            max_rate_hz_per_s=config.max_accel_mps2 / scale_mps_per_hz, band_hz=None,
            confirm_m=config.confirm_m, confirm_n=config.confirm_n)
        from .spurs import SpurMemory

        self.memory = SpurMemory()
        self.spur_log = {}     # spurs seen, by frequency rounded to 10 Hz
        self._cap = None

    def start_capture(self, info, plan, welch):
        """Set up for the frames of one capture (``info``, its :func:`plan_capture` plan and
        the :class:`ldvsig.spectrum.Welch` that analyses it)."""
        config, tr = self.config, self.tracker
        fs = float(info.sample_rate_hz)
        frame_len = plan["frame_len"]
        tr.band_hz = plan["band_hz"]
        tr.hole_hz = plan["hole_hz"]
        tr.zero_hz = plan["shift_hz"] + plan["offset_hz"]
        # the chirp of the largest acceleration over a frame (uniform spread: rms
        # span / sqrt(12)) and two bins of resolution widen slow lines
        chirp_hz = config.max_accel_mps2 / plan["scale"] * frame_len / fs
        tr.width_allowance_hz = chirp_hz / math.sqrt(12.0) + 2.0 * welch.df_hz
        # re-estimates of slow frames get the smeared-line correction of the frame pass
        smear = _smear_setting(fs, frame_len, plan["band_hz"], tr.zero_hz, config)
        self._cap = (float(info.start_time_s), fs, frame_len,
                     _estimate_band(plan["band_hz"], fs, config), welch.line_kwargs(frame_len),
                     welch, smear)

    def step(self, res):
        """Track a block of analysed frames (:class:`FrameResults`, after the previous one).

        Returns
        -------
        t : ndarray, shape (n,)
            Frame centre times, s (``start_time_s + (start_index + frame_len / 2) / fs``).
        decision : ldvsig.tracking.TrackDecision
            With ``reason`` per frame and ``confirmed_earlier``: rows ``(t, f, sigma,
            width, snr, detection, source)`` of frames of earlier blocks that a track
            confirmed now made valid (M-of-N confirmation).
        """
        from .spurs import mask_bins

        t0, fs, frame_len, band_est, lkw, welch, smear = self._cap
        t = t0 + (res.start_index + 0.5 * frame_len) / fs
        pre = res.reason.copy()
        # spurs seen in recent chunks but missed in this one: a candidate on one
        # is the spur
        self.memory.update(float(t[-1]), res.spurs)
        for sp in res.spurs:
            self.spur_log.setdefault(round(sp.f_hz, -1), sp)
        missing = self.memory.missing_from(res.spurs)
        if missing:
            keep_m = mask_bins(res.freqs_hz, missing, window=welch.window)
            ib = np.clip(np.searchsorted(res.freqs_hz, np.nan_to_num(res.f_hz)), 0,
                         len(keep_m) - 1)
            pre[(pre == 0) & ~keep_m[ib]] = REASON_SPUR
        cand = FrameCandidates(t=t, f_hz=res.f_hz, sigma_f_hz=res.sigma_f_hz,
                               width_hz=res.width_hz, snr_db=res.snr_db,
                               detection=res.detection, ok=res.ok, reason=pre)
        dec = self.tracker.update(cand, reestimate=None if self.tone else
                                  _reestimator(res, fs, self.config, band_est, lkw,
                                               smear=smear))
        return t, dec


def track_columns(t, f_line_hz, sigma_f_hz, width_hz, valid, *, plan, frame_s, tone):
    """Track rows from tracked line frequencies: Doppler frequency, speed and its sigma.

    ``f_D = f - f_shift - f_offset``, ``v = k f_D``, ``sigma_v = k sigma_f`` with the
    chirp term of :func:`add_chirp_sigma_hz` (not for tones, which do not fade); NaN
    where invalid.

    Parameters
    ----------
    t, f_line_hz, sigma_f_hz, width_hz : ndarray, shape (n,)
        Frame times (s), line frequency, its sigma and width (Hz).
    valid : ndarray of bool, shape (n,)
    plan : dict
        :func:`plan_capture` plan (``scale``, ``shift_hz``, ``offset_hz``).
    frame_s : float
        Frame length, s.
    tone : bool
        Tone estimator (no chirp term).

    Returns
    -------
    f_doppler_hz, velocity_mps, velocity_sigma_mps : ndarray, shape (n,)
    """
    k = plan["scale"]
    f_d = np.where(valid, f_line_hz - plan["shift_hz"] - plan["offset_hz"], np.nan)
    sigma_f = sigma_f_hz
    if not tone:  # a tone does not fade: no chirp x speckle term
        sigma_f = add_chirp_sigma_hz(t, f_d, sigma_f, width_hz, valid, frame_s=frame_s)
    sigma_f = np.where(valid, sigma_f, np.nan)
    return f_d, k * f_d, k * sigma_f


def track_attrs(config, infos, plans, *, nperseg, n_averages, spurs_hz=()):
    """The ``/track`` attributes ``ldv process`` writes (processing settings)."""
    cal = config.calibration
    info0 = infos[0]
    return {
        "frequency_shift_hz": float(plans[0]["shift_hz"]),
        "frequency_offset_hz": float(plans[0]["offset_hz"]),
        "scale_factor_mps_per_hz": float(plans[0]["scale"]),
        "nperseg": int(nperseg or 0),
        "overlap": float(config.welch_window()[1]),
        "window": str(config.welch_window()[0]),
        "n_averages": float(n_averages or 0.0),
        "min_speed_mps": float(config.min_speed_mps),
        "max_speed_mps": float(config.max_speed_mps),
        "sample_rate_hz": float(info0.sample_rate_hz),
        "frame_len": int(plans[0]["frame_len"]),
        "captures": "\n".join(str(Path(inf.path)) for inf in infos),
        "calibration_source": "" if cal is None else calibration_label(cal),
        "reason_codes": reason_table(),
        "spurs_hz": np.array(spurs_hz, dtype=float),
    }


def _reestimator(res, fs, config, band_est, lkw, smear=None):
    """``reestimate(k, lo, hi)`` for the tracker: the line of frame ``k`` within a band
    (``smear``: as in :func:`_line`, the correction of smeared slow lines)."""
    freqs = res.freqs_hz
    df = freqs[1] - freqs[0]

    def reestimate(k, lo, hi):
        if res.psd is None or res.floor_profile is None:
            return None
        lo, hi = max(lo, band_est[0]), min(hi, band_est[1])
        if hi - lo < 6 * df or not res.floor[k] > 0:
            return None
        psd = res.psd[k:k + 1]
        prof = res.floor_profile[k:k + 1]
        j = int(np.clip(np.searchsorted(freqs, 0.5 * (lo + hi)) - res.band_start, 0,
                        prof.shape[1] - 1))
        floor = prof[:, j]
        est = _line(freqs, psd, floor, np.array([[lo, hi]]), config, lkw, smear=smear)
        f, w = np.asarray(est.f_hz).reshape(1), np.asarray(est.width_hz).reshape(1)
        det = _detections(f, w, freqs, psd, floor, res.n_averages, lkw["bin_correlation"],
                          profile=(res.band_start, prof))
        return (float(f[0]), float(np.asarray(est.sigma_f_hz).reshape(1)[0]), float(w[0]),
                float(np.asarray(est.snr_db).reshape(1)[0]), float(det[0]),
                bool(np.asarray(est.ok).reshape(1)[0]))

    return reestimate


def _wisdom_path():
    from .wisdom import wisdom_path

    return wisdom_path()


def _load_fftw_wisdom():
    """Import FFTW wisdom cached by an earlier run (FFTW's own text; :mod:`ldvsig.wisdom`)."""
    from .wisdom import load_wisdom

    return load_wisdom()


def _save_fftw_wisdom(previous):
    """Cache FFTW's wisdom for the next run if it grew (:mod:`ldvsig.wisdom`)."""
    from .wisdom import save_wisdom

    return save_wisdom(previous)


_READ = threading.local()


def _read_buffer(count, reader):
    """This thread's buffer for :func:`analyse_block`'s samples (reused chunk after chunk:
    no fresh memory, and no page faults, per chunk; the analysis keeps no reference
    to the samples).  None where the reader cannot fill one (it then allocates)."""
    raw_dtype = getattr(reader, "raw_dtype", None)
    if raw_dtype is None:
        return None
    dt = raw_dtype()
    buf = getattr(_READ, "buf", None)
    if buf is None or buf.dtype != dt or buf.size < count:
        buf = _READ.buf = None  # (the old one freed before the new one is made)
        buf = _READ.buf = np.empty(count, dt)
    return buf[:count]


def analyse_block(reader, first_frame, n_frames, *, fs, config, band_hz, hole_hz, zero_hz,
                  frame_len, welch=None):
    """Read frames ``first_frame .. first_frame + n_frames - 1`` of a capture and analyse them.

    The unit of work of :func:`process_capture`: the reading happens in the worker,
    and the int16 -> float32 conversion once, inside the Welch pass (the PSD is then
    in counts^2/Hz; the line estimates do not depend on the scale).

    Parameters
    ----------
    reader : ldvsig.capture.CaptureReader
        The open capture.
    first_frame, n_frames : int
        Block of whole frames of ``frame_len`` samples.
    fs, config, band_hz, hole_hz, zero_hz, frame_len
        As planned by :func:`plan_capture` (sample rate in Hz, Doppler band and its
        excluded middle in Hz, zero-Doppler frequency in Hz, frame length in samples).
    welch : ldvsig.spectrum.Welch, optional
        Reusable spectral estimator (made from ``config`` when absent).

    Returns
    -------
    FrameResults
        With PSDs kept (the tracker re-estimates lines in its predicted band).

    Notes
    -----
    Bad frames (constant, clipped, non-finite, bursts) come back with a reason code
    (``FrameResults.reason``), never as an error.
    """
    if welch is None:
        welch = _welch_cached(fs, config, frame_len, band_hz, bool(reader.info.iq))
    start = first_frame * frame_len
    count = n_frames * frame_len
    frames = reader.read_raw(start, count, check_finite=False,
                             out=_read_buffer(count, reader)).reshape(n_frames, frame_len)
    return analyse_frames(frames, fs, config, band_hz=band_hz, hole_hz=hole_hz, zero_hz=zero_hz,
                          welch=welch, keep_psd=True, start_index=start)


def analyse_block_file(path, group, first_frame, n_frames, *, chunk_frames=None, options=None,
                       **block):
    """:func:`analyse_block` on a capture opened here, for tasks run in other processes.

    ``block`` holds the keyword arguments of :func:`analyse_block` but ``welch``; the
    spectral estimator (FFTW plans) and FFTW's wisdom are made once per process and
    reused by every later task of the same geometry.  ``options``
    (:class:`ldvsig.capture.CaptureOptions`) opens captures that need the format or
    metadata flags (scope CSV, WAV, raw binary, ...).

    Returns
    -------
    list of FrameResults
        One per sub-block of ``chunk_frames`` frames (default: all ``n_frames`` in one),
        so that a long task is analysed in the very blocks a local run uses, and gives
        the same numbers to the last bit (vectorised maths may round the tail of an
        array differently from its body).
    """
    from .capture import open_capture

    _fftw_wisdom_once()
    step = int(chunk_frames or n_frames)
    with open_capture(path, group=group, options=options) as rd:
        return [analyse_block(rd, f0, min(step, first_frame + n_frames - f0), **block)
                for f0 in range(first_frame, first_frame + n_frames, step)]


@functools.lru_cache(maxsize=8)
def _welch_cached(fs, config, frame_len, band_hz, iq=False):
    return _welch(fs, config, frame_len, tuple(band_hz), iq=iq)


@functools.lru_cache(maxsize=1)
def _fftw_wisdom_once():
    return _load_fftw_wisdom() is not None


def _capture_infos(paths, group, options=None):
    """CaptureInfo of every capture to process (a drive file may hold several)."""
    from .capture import capture_format, list_captures, open_capture

    fmt = None if options is None else options.format
    infos = []
    for p in paths:
        if group is None and capture_format(p, fmt) == "hdf5":
            infos.extend(list_captures(p, options=options))
        else:
            with open_capture(p, group=group or "/capture", options=options) as rd:
                infos.append(rd.info)
    return infos


def _reopen_options(options, info):
    """Options that reopen the capture ``info`` describes (its format made explicit)."""
    from .capture import CaptureOptions

    base = CaptureOptions() if options is None else options
    return dataclasses.replace(base, format=info.format)


class _NoBar:
    """The progress bar of :func:`process_capture` when none is shown."""

    def update(self, n=1):
        pass

    def close(self):
        pass


def process_capture(path_or_paths, config=None, *, group=None, progress=False,
                    diagnostics=False, options=None, executor=None, in_flight=None,
                    task_s=4.0):
    """Process one or several captures of a drive into a velocity track.

    Captures are streamed in chunks of whole frames (``config.chunk_s``), analysed
    on ``config.workers`` threads, then tracked in time order; several captures
    are concatenated (in start-time order) into one track, a gap between them
    producing no frames.

    Parameters
    ----------
    path_or_paths : str, os.PathLike or sequence of them
        Capture files (HDF5 ``/capture``, SigMF, ``.npy`` + JSON sidecar, or a
        drive file's ``/ldv/captures/<name>`` group via ``group``).
    config : ProcessConfig, optional
        Pipeline settings (defaults: :class:`ProcessConfig()`).
    group : str, optional
        HDF5 group of the capture inside each file (e.g. ``"/ldv/captures/run1"``);
        None: ``/capture``, or every ``/ldv/captures/*`` group of a drive file.
    progress : bool
        Show a tqdm progress bar on stderr.
    diagnostics : bool
        Also return a dict of per-frame diagnostics: ``source`` (tracking.SOURCE_*),
        ``detection`` (line significance, sigmas), ``f_line_hz`` (candidate line
        frequency, also for invalid frames), ``reason`` (uint8, 0 for valid frames,
        else why not: :data:`ldvsig.tracking.REASONS`; the track's ``reason_codes``
        attribute spells the table).
    options : ldvsig.capture.CaptureOptions, optional
        How to read the captures: format, and metadata that supplies or overrides
        the files' (see :func:`ldvsig.capture.open_capture`).  I/Q (complex)
        captures give a signed Doppler frequency: negative speed when reversing.
    executor : concurrent.futures.Executor-like, optional
        Where the blocks of frames are analysed: anything with ``submit(fn, *args,
        **kwargs)`` returning futures with ``result()`` (a ``ProcessPoolExecutor``, a
        Dask ``Client.get_executor()``).  Each task is :func:`analyse_block_file`: it
        opens the capture itself and returns the block's :class:`FrameResults`; the
        tracking then runs here, in time order, so the track is the same frame for
        frame as with the default local threads (``config.workers``).
    in_flight : int, optional
        Blocks submitted ahead of the one being tracked (with ``executor``; default
        ``4 * config.workers``): bounds the memory of results waiting for tracking.
    task_s : float
        Capture time per task with ``executor``, s (default 4, rounded to whole
        ``config.chunk_s`` blocks: long enough that the overhead of a task, tens of ms,
        stays small against its work).  Each task analyses its frames in the blocks of
        the local run, so the track does not depend on it, to the last bit.

    Returns
    -------
    ldvsig.track.Track
        One row per frame: ``t`` at frame centre in the drive's time base
        (``start_time_s + (k + 0.5) frame_len / fs``), ``f_doppler_hz`` (Doppler
        frequency, shift and calibrated offset removed), ``velocity_mps``,
        ``valid``, ``snr_db``, ``width_hz``, ``velocity_sigma_mps``; invalid
        frames have NaN frequency, velocity and sigma.

    Raises
    ------
    InputError
        Bad capture files (see :func:`ldvsig.capture.open_capture`), captures
        shorter than a frame, a sample rate too low for the speed range,
        captures overlapping in time or of different geometry (bad samples make
        invalid frames with a reason code, not an error).
    """
    from .capture import open_capture
    from .progress import progress_bar, progress_enabled

    config = ProcessConfig() if config is None else config
    paths = _as_paths(path_or_paths)
    infos = _check_geometry(_capture_infos(paths, group, options))
    if config.max_speed_mps is None:            # the default speed range, as it fits
        config = fit_max_speed(config, infos)
    plans = [plan_capture(inf, config) for inf in infos]
    # "estimate": untimed plans, the cache neither read nor written (wisdom read from it
    # would hand FFTW_ESTIMATE the timed plans)
    cache = config.fft_plan != "estimate"
    wisdom = _load_fftw_wisdom() if cache else None
    tone = config.estimator in TONE_ESTIMATORS
    stepper = TrackStepper(config, plans[0]["scale"])
    cols = {k: [] for k in ("t", "f", "sigma", "width", "snr", "valid", "source", "det",
                            "reason")}
    total = sum(int(inf.n_samples) // pl["frame_len"] for inf, pl in zip(infos, plans,
                                                                          strict=True))
    # (no bar wanted: no tqdm import either, ~10 ms of the start-up)
    bar = (progress_bar(total=total, desc="ldv process", unit="frame", enabled=progress)
           if progress_enabled(progress) else _NoBar())
    workers = int(config.workers)
    in_flight = max(1, int(in_flight or 4 * workers))
    pool = (concurrent.futures.ThreadPoolExecutor(max_workers=workers)
            if workers > 1 and executor is None else None)
    nperseg_used = None
    k_eff_used = None
    try:
        for inf, pl in zip(infos, plans, strict=True):
            fs = float(inf.sample_rate_hz)
            frame_len = pl["frame_len"]
            band = pl["band_hz"]
            hole = pl["hole_hz"]
            welch = _welch(fs, config, frame_len, band, iq=pl["iq"])
            nperseg_used = welch.nperseg
            lkw = welch.line_kwargs(frame_len)
            k_eff_used = float(lkw["n_averages"])
            stepper.start_capture(inf, pl, welch)
            fpc = max(1, int(round(config.chunk_s * config.rate_hz)))

            zero = pl["shift_hz"] + pl["offset_hz"]

            block = {"fs": fs, "config": config, "band_hz": band, "hole_hz": hole,
                     "zero_hz": zero, "frame_len": frame_len}

            def work(rd, f0, nf, welch=welch, block=block):
                return analyse_block(rd, f0, nf, welch=welch, **block)

            def consume(res):
                t, dec = stepper.step(res)
                cols["t"].append(t)
                cols["f"].append(dec.f_hz)
                cols["sigma"].append(dec.sigma_f_hz)
                cols["width"].append(dec.width_hz)
                cols["snr"].append(dec.snr_db)
                cols["valid"].append(dec.valid)
                cols["source"].append(dec.source)
                cols["det"].append(dec.detection)
                cols["reason"].append(dec.reason)
                for row in dec.confirmed_earlier:  # a track confirmed now: its first frames
                    for j in range(len(cols["t"]) - 2, -1, -1):
                        hit = np.flatnonzero(cols["t"][j] == row[0])
                        if hit.size:
                            i = int(hit[0])
                            (cols["f"][j][i], cols["sigma"][j][i], cols["width"][j][i],
                             cols["snr"][j][i], cols["det"][j][i]) = row[1:6]
                            cols["valid"][j][i], cols["source"][j][i] = True, row[6]
                            cols["reason"][j][i] = 0
                            break
                bar.update(len(res))

            nframes = int(inf.n_samples) // frame_len
            chunks = [(f0, min(fpc, nframes - f0)) for f0 in range(0, nframes, fpc)]
            if executor is not None:
                # blocks analysed where the executor runs them (e.g. Dask workers); each
                # task opens the capture itself, only the frame summaries travel back
                group_i = inf.group or "/capture"
                fpt = fpc * max(1, int(round(task_s / config.chunk_s)))
                pending = deque()

                def drain(fut):
                    for res in fut.result():
                        consume(res)

                for f0 in range(0, nframes, fpt):
                    nf = min(fpt, nframes - f0)
                    pending.append(executor.submit(analyse_block_file, inf.path, group_i,
                                                   f0, nf, chunk_frames=fpc,
                                                   options=_reopen_options(options, inf),
                                                   **block))
                    while len(pending) > in_flight:
                        drain(pending.popleft())
                while pending:
                    drain(pending.popleft())
                continue
            with open_capture(inf.path, group=inf.group or "/capture",
                              options=_reopen_options(options, inf)) as rd:
                if pool is None:
                    for f0, nf in chunks:
                        consume(work(rd, f0, nf))
                else:
                    pending = deque()
                    for f0, nf in chunks:
                        pending.append(pool.submit(work, rd, f0, nf))
                        while len(pending) > workers:
                            consume(pending.popleft().result())
                    while pending:
                        consume(pending.popleft().result())
    finally:
        bar.close()
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)

    if cache:
        _save_fftw_wisdom(wisdom)

    def cat(key, dtype=float):
        return np.concatenate(cols[key]).astype(dtype) if cols[key] else np.zeros(0, dtype)

    t = cat("t")
    valid = cat("valid", bool)
    f_line = cat("f")
    frame_s = plans[0]["frame_len"] / float(infos[0].sample_rate_hz)
    f_d, v, sigma_v = track_columns(t, f_line, cat("sigma"), cat("width"), valid,
                                    plan=plans[0], frame_s=frame_s, tone=tone)
    info0 = infos[0]
    attrs = track_attrs(config, infos, plans, nperseg=nperseg_used, n_averages=k_eff_used,
                        spurs_hz=sorted(stepper.spur_log))
    rate = float(info0.sample_rate_hz) / plans[0]["frame_len"]
    track = Track(t=t, velocity_mps=v, valid=valid, f_doppler_hz=f_d,
                  snr_db=cat("snr"), width_hz=cat("width"), velocity_sigma_mps=sigma_v,
                  rate_hz=rate, wavelength_m=float(info0.wavelength_m),
                  beam_angle_deg=float(info0.beam_angle_deg), estimator=config.estimator,
                  attrs=attrs)
    if diagnostics:
        return track, {"source": cat("source", np.int8), "detection": cat("det"),
                       "f_line_hz": f_line, "reason": cat("reason", np.uint8)}
    return track
