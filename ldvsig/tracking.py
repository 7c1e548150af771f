"""Frequency tracking: a cheap sequential pass over per-frame line estimates.

Design
------
The expensive part of the pipeline, the Welch spectrum of every frame, is a
pure function of the frame's samples (:func:`ldvsig.pipeline.analyse_frames`)
and runs in parallel.  For every frame it reports the *full-band candidate*:
the strongest line in the whole Doppler band (matched-filter peak of the
averaged spectrum, refined by the selected line estimator).  Tracking then
walks through the frames in time order and only *chooses*:

1. A constant-acceleration predictor (weighted least-squares quadratic in time
   over the last few valid frames; constant, then linear, while fewer frames are
   known) predicts the Doppler frequency of the next frame, with its 1-sigma
   uncertainty (inflated by the fit's reduced chi-square) and, while the history
   is too short for the quadratic, a deterministic allowance for the largest
   expected acceleration.
2. The full-band candidate is accepted if it passes the per-frame quality tests
   of :func:`quality_ok` (detection significance of the line's excess power over
   the local noise floor, SNR, relative width plus an allowance for chirp and
   resolution, estimator convergence, inside the Doppler band) and lies inside
   the gate around the prediction (``gate_sigmas`` times the combined sigma, at
   least ``max_jump_rel`` times the predicted Doppler frequency).
3. Otherwise (e.g. a spurious tone or a fade made another peak the strongest),
   the tracker asks for the line estimate inside the predicted search band.
   That needs no new FFT: the pipeline keeps the spectra of the chunk being
   tracked, so ``reestimate(k, lo_hz, hi_hz)`` only runs the line estimator on a
   few hundred bins.  The band estimate must pass the same tests.
4. After ``reacquire_after`` consecutive invalid frames (or a time gap longer
   than ``max_gap_s``, e.g. between two captures) the track is declared lost,
   the predictor forgets its history and the next frame whose full-band
   candidate passes the quality tests re-acquires the line.

Frames that fail are marked invalid (their candidate's values stay in the
decision for diagnosis; the pipeline writes NaN frequency and velocity); the
tracker never invents a frequency for them (no coasting): a frame inside a
signal dropout has no line, so its detection significance is at noise level and
it is rejected.

Why this split: the alternative -- analysing each frame only in the band the
track predicts -- would make the FFT stage sequential (each frame would wait for
the previous decision) and would need a second full-band pass to re-acquire.
Analysing the full band in parallel and choosing afterwards keeps the costly
stage embarrassingly parallel; keeping the spectra of the chunk being tracked
(about 0.5 s) lets the sequential pass still search the predicted band when the
strongest peak is not the line, at the cost of a line estimate on a few hundred
bins, and the spectra are dropped once the chunk is tracked (bounded memory).

The gate is the validation gate of target tracking (Bar-Shalom, Li &
Kirubarajan, "Estimation with Applications to Tracking and Navigation", Wiley
2001, sec. 3.7 and 11.2), with the prediction from a polynomial (constant
acceleration) fit of the recent track.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque

import numpy as np

__all__ = ["FrameCandidates", "TrackDecision", "FrequencyTracker", "quality_ok",
           "SOURCE_NONE", "SOURCE_FULL_BAND", "SOURCE_PREDICTED_BAND"]

SOURCE_NONE = 0
SOURCE_FULL_BAND = 1
SOURCE_PREDICTED_BAND = 2


@dataclasses.dataclass(frozen=True)
class FrameCandidates:
    """Per-frame line candidates handed to the tracker (all arrays shape (n,)).

    Attributes
    ----------
    t : ndarray
        Frame centre times, s.
    f_hz, sigma_f_hz, width_hz : ndarray
        Line centre, its 1-sigma uncertainty and the line's rms width, Hz.
    snr_db : ndarray
        Spectral peak over the noise floor, dB.
    detection : ndarray
        Significance of the line's excess power over the noise floor, in units of
        the noise standard deviation (about 0 without a line).
    ok : ndarray of bool
        The line estimator converged.
    """

    t: np.ndarray
    f_hz: np.ndarray
    sigma_f_hz: np.ndarray
    width_hz: np.ndarray
    snr_db: np.ndarray
    detection: np.ndarray
    ok: np.ndarray


@dataclasses.dataclass(frozen=True)
class TrackDecision:
    """The tracker's choice per frame (arrays shape (n,)).

    Attributes
    ----------
    f_hz, sigma_f_hz, width_hz, snr_db, detection : ndarray
        The chosen line's values (those of the full-band candidate where no
        line was accepted, for diagnosis only).
    valid : ndarray of bool
        A trustworthy line was found.
    source : ndarray of int8
        ``SOURCE_FULL_BAND`` (1), ``SOURCE_PREDICTED_BAND`` (2) or ``SOURCE_NONE``
        (0, invalid).
    """

    f_hz: np.ndarray
    sigma_f_hz: np.ndarray
    width_hz: np.ndarray
    snr_db: np.ndarray
    detection: np.ndarray
    valid: np.ndarray
    source: np.ndarray


def quality_ok(f_hz, width_hz, snr_db, detection, ok, *, min_snr_db, min_detection,
               max_rel_width, band_hz=None, hole_hz=None, ref_hz=0.0, width_allowance_hz=0.0):
    """Per-frame quality tests of a line candidate (vectorised).

    Parameters
    ----------
    f_hz, width_hz : array_like
        Line centre and rms width, Hz.
    snr_db : array_like
        Spectral peak over noise floor, dB.
    detection : array_like
        Excess-power significance, noise standard deviations.
    ok : array_like of bool
        Estimator convergence flags.
    min_snr_db, min_detection, max_rel_width : float
        Thresholds: SNR (dB), significance (sigma), width / frequency (-).
    band_hz : (float, float), optional
        The line centre must lie inside this band, Hz.
    hole_hz : (float, float), optional
        ... and outside this one, Hz.
    ref_hz : float
        Frequency of zero speed (the frequency shift), Hz: the width is relative to
        ``|f - ref_hz|``.
    width_allowance_hz : float
        Added to the width limit, Hz (the chirp of the largest acceleration within a
        frame and the spectral resolution: at low speed they dominate the width).

    Returns
    -------
    ndarray of bool
    """
    f = np.asarray(f_hz, dtype=float)
    w = np.asarray(width_hz, dtype=float)
    signed = band_hz is not None and band_hz[0] < 0  # I/Q: lines on both sides of 0 Hz
    with np.errstate(invalid="ignore", divide="ignore"):
        good = (np.asarray(ok, dtype=bool) & np.isfinite(f) & np.isfinite(w)
                & ((f > 0) | signed) & (w >= 0)
                & (np.asarray(snr_db, dtype=float) >= min_snr_db)
                & (np.asarray(detection, dtype=float) >= min_detection)
                & (w <= max_rel_width * np.abs(f - ref_hz) + width_allowance_hz))
        if band_hz is not None:
            good &= (f >= band_hz[0]) & (f <= band_hz[1])
        if hole_hz is not None:
            good &= (f < hole_hz[0]) | (f > hole_hz[1])
    return good


class _Predictor:
    """Constant-acceleration predictor: weighted LSQ quadratic over recent valid frames."""

    def __init__(self, history, window_s, max_rate_hz_per_s):
        self.history = int(history)
        self.window_s = float(window_s)
        self.max_rate = float(max_rate_hz_per_s)
        self.points = deque(maxlen=self.history)

    def reset(self):
        self.points.clear()

    def add(self, t, f, sigma):
        self.points.append((float(t), float(f), float(sigma)))

    @property
    def last_t(self):
        return self.points[-1][0] if self.points else None

    def predict(self, t):
        """Predicted (f_hz, sigma_hz, bound_hz) at ``t`` (None without history).

        ``bound_hz`` is a deterministic allowance for unmodelled dynamics, added to
        the gate.
        """
        pts = [p for p in self.points if t - p[0] <= self.window_s]
        if not pts:
            return None
        arr = np.asarray(pts)
        tt = arr[:, 0] - t
        f = arr[:, 1]
        s = np.maximum(arr[:, 2], 1e-9 * np.abs(f).max() + 1e-12)
        n = len(pts)
        deg = 0 if n == 1 else (1 if n < 4 else 2)
        a = np.vander(tt, deg + 1, increasing=True) / s[:, None]
        b = f / s
        cov = np.linalg.pinv(a.T @ a)
        coef = cov @ (a.T @ b)
        f_pred = float(coef[0])
        var = float(cov[0, 0])
        if n > deg + 1:
            # inflate by the fit's reduced chi-square when the model does not explain the data
            resid = b - a @ coef
            chi2 = float(resid @ resid) / (n - deg - 1)
            var *= max(1.0, chi2)
        # unmodelled dynamics while the history is too short for the quadratic: a
        # constant predictor misses up to max_rate * dt, a linear one part of that
        dt = t - arr[-1, 0]
        extra = {0: 1.0, 1: 0.25}.get(deg, 0.0) * self.max_rate * dt
        return f_pred, math.sqrt(max(var, 0.0)), extra


class FrequencyTracker:
    """Sequential frequency tracker over frame candidates (state carried across chunks).

    Parameters
    ----------
    min_snr_db : float
        Minimum spectral peak over noise floor, dB.
    min_detection : float
        Minimum excess-power significance of the line, in noise sigmas.
    max_rel_width : float
        Maximum line rms width relative to its frequency (e.g. 0.03: speckle lines
        are 0.2..1 % wide, chirps within a frame widen them).
    max_jump_rel : float
        Smallest gate half-width around the prediction, relative to the predicted
        frequency.
    gate_sigmas : float
        Gate half-width in combined (candidate and prediction) sigmas, when larger.
    search_rel : float
        Half-width of the predicted search band beyond the gate, relative to the
        predicted frequency (room for the line's own width).
    reacquire_after : int
        Consecutive invalid frames after which the track is lost and the
        full band is searched again.
    history : int
        Number of recent valid frames the predictor uses.
    history_s : float
        ... and only those younger than this, s.
    max_gap_s : float
        A time gap (s) since the last valid frame longer than this also resets the
        predictor (between captures, after long dropouts).
    max_rate_hz_per_s : float
        Largest expected Doppler rate, Hz/s (max acceleration / scale factor); widens
        the gate right after acquisition, while the predictor has too few frames for
        its quadratic.
    band_hz : (float, float), optional
        Accepted line centres, Hz (the Doppler band).
    hole_hz : (float, float), optional
        Rejected line centres inside the band (slow speeds about a frequency shift), Hz.
    zero_hz : float
        Line frequency of zero speed (frequency shift), Hz: widths and the jump gate
        are relative to the distance from it.
    width_allowance_hz : float
        Added to the width limit, Hz (see :func:`quality_ok`).
    """

    def __init__(self, *, min_snr_db=3.0, min_detection=8.0, max_rel_width=0.03,
                 max_jump_rel=0.02, gate_sigmas=6.0, search_rel=0.03, reacquire_after=5,
                 history=8, history_s=0.5, max_gap_s=0.2, max_rate_hz_per_s=0.0,
                 band_hz=None, hole_hz=None, zero_hz=0.0, width_allowance_hz=0.0):
        if reacquire_after < 1:
            raise ValueError(f"reacquire_after must be >= 1, got {reacquire_after!r}")
        self.min_snr_db = float(min_snr_db)
        self.min_detection = float(min_detection)
        self.max_rel_width = float(max_rel_width)
        self.max_jump_rel = float(max_jump_rel)
        self.gate_sigmas = float(gate_sigmas)
        self.search_rel = float(search_rel)
        self.reacquire_after = int(reacquire_after)
        self.max_gap_s = float(max_gap_s)
        self.band_hz = None if band_hz is None else (float(band_hz[0]), float(band_hz[1]))
        self.hole_hz = None if hole_hz is None else (float(hole_hz[0]), float(hole_hz[1]))
        self.zero_hz = float(zero_hz)
        self.width_allowance_hz = float(width_allowance_hz)
        self._pred = _Predictor(history, window_s=history_s,
                                max_rate_hz_per_s=max_rate_hz_per_s)
        self._misses = 0

    @property
    def locked(self):
        """True while the predictor has recent history (the track is not lost)."""
        return len(self._pred.points) > 0

    def reset(self):
        """Forget the track (the next frame is searched in the full band)."""
        self._pred.reset()
        self._misses = 0

    def _quality(self, f, w, snr, det, ok):
        ref = self.zero_hz
        return bool(quality_ok(f, w, snr, det, ok, min_snr_db=self.min_snr_db,
                               min_detection=self.min_detection,
                               max_rel_width=self.max_rel_width, band_hz=self.band_hz,
                               hole_hz=self.hole_hz, ref_hz=ref,
                               width_allowance_hz=self.width_allowance_hz))

    def update(self, cand, reestimate=None):
        """Track one chunk of frames, in time order.

        Parameters
        ----------
        cand : FrameCandidates
            Full-band candidates of the chunk's frames.
        reestimate : callable, optional
            ``reestimate(k, lo_hz, hi_hz)`` returns ``(f_hz, sigma_f_hz, width_hz,
            snr_db, detection, ok)`` of frame ``k`` (index within the chunk) with
            the line searched only in ``[lo_hz, hi_hz]``, or None.

        Returns
        -------
        TrackDecision
        """
        n = len(cand.t)
        out_f = np.array(cand.f_hz, dtype=float, copy=True)
        out_s = np.array(cand.sigma_f_hz, dtype=float, copy=True)
        out_w = np.array(cand.width_hz, dtype=float, copy=True)
        out_snr = np.array(cand.snr_db, dtype=float, copy=True)
        out_det = np.array(cand.detection, dtype=float, copy=True)
        valid = np.zeros(n, dtype=bool)
        source = np.zeros(n, dtype=np.int8)
        for k in range(n):
            t = float(cand.t[k])
            last = self._pred.last_t
            if last is not None and t - last > self.max_gap_s:
                self.reset()
            c = (float(cand.f_hz[k]), float(cand.sigma_f_hz[k]), float(cand.width_hz[k]),
                 float(cand.snr_db[k]), float(cand.detection[k]), bool(cand.ok[k]))
            good = self._quality(c[0], c[2], c[3], c[4], c[5])
            pred = self._pred.predict(t)
            chosen = None
            if pred is None:
                if good:
                    chosen, src = c, SOURCE_FULL_BAND
            else:
                f_p, s_p, extra = pred
                s_c = c[1] if np.isfinite(c[1]) else 0.0
                gate = max(self.gate_sigmas * math.hypot(s_c, s_p),
                           self.max_jump_rel * abs(f_p - self.zero_hz)) + extra
                if good and abs(c[0] - f_p) <= gate:
                    chosen, src = c, SOURCE_FULL_BAND
                elif reestimate is not None:
                    half = gate + self.search_rel * abs(f_p - self.zero_hz)
                    c2 = reestimate(k, f_p - half, f_p + half)
                    if c2 is not None:
                        c2 = tuple(float(v) for v in c2[:5]) + (bool(c2[5]),)
                        gate2 = max(self.gate_sigmas * math.hypot(
                            c2[1] if np.isfinite(c2[1]) else 0.0, s_p),
                            self.max_jump_rel * abs(f_p - self.zero_hz)) + extra
                        if (self._quality(c2[0], c2[2], c2[3], c2[4], c2[5])
                                and abs(c2[0] - f_p) <= gate2):
                            chosen, src = c2, SOURCE_PREDICTED_BAND
            if chosen is not None:
                out_f[k], out_s[k], out_w[k], out_snr[k], out_det[k] = chosen[:5]
                valid[k] = True
                source[k] = src
                self._pred.add(t, chosen[0], chosen[1] if np.isfinite(chosen[1]) else 0.0)
                self._misses = 0
            else:
                self._misses += 1
                if self._misses >= self.reacquire_after:
                    self.reset()
        return TrackDecision(f_hz=out_f, sigma_f_hz=out_s, width_hz=out_w, snr_db=out_snr,
                             detection=out_det, valid=valid, source=source)
