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

5. Confirmation (M of N): a line found while no track is held starts a
   *tentative* track, valid once ``confirm_m`` of its first ``confirm_n`` frames
   hold the line inside the gate (then its earlier tentative frames are valid
   too); a tentative track that fails is dropped, so a passing artefact (a burst,
   a spur that escaped the mask) cannot lock the gate and shut out the true line.
   A held track whose full-band candidate is, frame after frame, a much more
   significant good line outside the gate is dropped as a false lock.

Frames that fail are marked invalid with a reason code (:data:`REASONS`: no
line, bad line, gated, unconfirmed, spur, and the sample-level codes of bad
frames handed in with the candidates: constant, clipped, non-finite, dropout,
interference); their candidate's values stay in the decision for diagnosis (the
pipeline writes NaN frequency and velocity); the tracker never invents a
frequency for them (no coasting): a frame inside a signal dropout has no line,
so its detection significance is at noise level and it is rejected.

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
           "SOURCE_NONE", "SOURCE_FULL_BAND", "SOURCE_PREDICTED_BAND", "REASONS",
           "REASON_VALID", "REASON_NO_LINE", "REASON_BAD_LINE", "REASON_GATED",
           "REASON_UNCONFIRMED", "REASON_SPUR", "REASON_CONSTANT", "REASON_CLIPPED",
           "REASON_NONFINITE", "REASON_DROPOUT", "REASON_INTERFERENCE", "reason_table"]

SOURCE_NONE = 0
SOURCE_FULL_BAND = 1
SOURCE_PREDICTED_BAND = 2

# Why a frame is invalid (the track's ``reason`` dataset, uint8; 0 = valid).  Codes 6..10
# come from the frame's samples (:func:`ldvsig.pipeline.frame_checks`), 1..5 from the
# line tests and the tracker.
REASON_VALID = 0         # a trustworthy line (valid)
REASON_NO_LINE = 1       # no significant line (a signal dropout, a fade, no surface)
REASON_BAD_LINE = 2      # a line failing the quality tests (width, SNR, band, convergence)
REASON_GATED = 3         # a line outside the tracking gate, none inside the predicted band
REASON_UNCONFIRMED = 4   # a line on a new track not yet confirmed (M of N frames)
REASON_SPUR = 5          # the only line is a stationary narrow line (spur, fixed tone)
REASON_CONSTANT = 6      # constant samples (all zero, a stuck ADC)
REASON_CLIPPED = 7       # saturated (clipped) samples
REASON_NONFINITE = 8     # NaN or infinite samples
REASON_DROPOUT = 9       # part of the frame is constant (sample dropout, lost data)
REASON_INTERFERENCE = 10  # a burst of interference (amplitude far above the frame's)

#: Code -> name of the ``reason`` codes.
REASONS = {REASON_VALID: "valid", REASON_NO_LINE: "no_line", REASON_BAD_LINE: "bad_line",
           REASON_GATED: "gated", REASON_UNCONFIRMED: "unconfirmed", REASON_SPUR: "spur",
           REASON_CONSTANT: "constant", REASON_CLIPPED: "clipped",
           REASON_NONFINITE: "nonfinite", REASON_DROPOUT: "dropout",
           REASON_INTERFERENCE: "interference"}


def reason_table():
    """The reason codes as one string ``"0=valid,1=no_line,..."`` (the track's attribute)."""
    return ",".join(f"{k}={v}" for k, v in REASONS.items())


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
    reason : ndarray of uint8, optional
        Sample-level reason code per frame (:data:`REASONS`; nonzero: the frame is
        bad and skipped, e.g. clipped); None: all frames fine.
    """

    t: np.ndarray
    f_hz: np.ndarray
    sigma_f_hz: np.ndarray
    width_hz: np.ndarray
    snr_db: np.ndarray
    detection: np.ndarray
    ok: np.ndarray
    reason: np.ndarray | None = None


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
    reason : ndarray of uint8
        0 for valid frames, else why not (:data:`REASONS`).
    confirmed_earlier : tuple of tuple
        Frames of *earlier* chunks that held the line of a tentative track confirmed
        in this chunk: ``(t, f_hz, sigma_f_hz, width_hz, snr_db, detection, source)``
        each; they are valid now (frames of this chunk are set valid directly).  A
        caller that already wrote them out may patch them, or leave them invalid.
    """

    f_hz: np.ndarray
    sigma_f_hz: np.ndarray
    width_hz: np.ndarray
    snr_db: np.ndarray
    detection: np.ndarray
    valid: np.ndarray
    source: np.ndarray
    reason: np.ndarray | None = None
    confirmed_earlier: tuple = ()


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


def _wls_rows(pts, t, deg):
    """Rows ``a_i = (1, tt_i, tt_i^2)[:deg + 1] / s_i`` and ``b_i = f_i / s_i`` of the
    predictor's weighted least squares (``tt = t_i - t``; sigmas floored)."""
    floor = 1e-9 * max(abs(p[1]) for p in pts) + 1e-12
    rows, rhs = [], []
    for ti, fi, si in pts:
        s = max(si, floor)
        tt = ti - t
        rows.append((1.0 / s, tt / s, tt * tt / s)[:deg + 1])
        rhs.append(fi / s)
    return rows, rhs


def _wls_poly(pts, t, deg):
    """Weighted LSQ polynomial of degree ``deg`` (<= 2) through ``pts`` = (t, f, sigma),
    evaluated at ``t``: ``(f_pred, var_f_pred, rss)`` -- the value, its variance (the
    [0, 0] element of the inverse normal matrix) and the weighted residual sum of
    squares; None if the normal matrix is singular (a pivot of its Cholesky factor at
    rounding level).

    Plain floats, Cholesky factor of the (at most 3 x 3) normal matrix: a tenth of the
    time of NumPy's ``pinv`` on arrays this small, equal to rounding where the matrix is
    regular (the frames' times differ, so it is whenever ``len(pts) > deg``).
    """
    rows, rhs = _wls_rows(pts, t, deg)
    m = deg + 1
    mat = [[math.fsum(r[i] * r[j] for r in rows) for j in range(m)] for i in range(m)]
    vec = [math.fsum(r[i] * b for r, b in zip(rows, rhs, strict=True)) for i in range(m)]
    low = [[0.0] * m for _ in range(m)]
    for i in range(m):
        for j in range(i + 1):
            acc = mat[i][j] - sum(low[i][k] * low[j][k] for k in range(j))
            if i == j:
                if not acc > 1e-12 * mat[i][i]:  # (rounding left of a singular matrix)
                    return None
                low[i][i] = math.sqrt(acc)
            else:
                low[i][j] = acc / low[j][j]
    # var = e0' M^-1 e0 = |L^-1 e0|^2; coef = L'^-1 L^-1 vec
    y = [0.0] * m
    z = [0.0] * m
    for i in range(m):
        y[i] = ((1.0 if i == 0 else 0.0) - sum(low[i][k] * y[k] for k in range(i))) / low[i][i]
        z[i] = (vec[i] - sum(low[i][k] * z[k] for k in range(i))) / low[i][i]
    coef = [0.0] * m
    for i in reversed(range(m)):
        coef[i] = (z[i] - sum(low[k][i] * coef[k] for k in range(i + 1, m))) / low[i][i]
    var = sum(v * v for v in y)
    rss = math.fsum((b - sum(r[i] * coef[i] for i in range(m))) ** 2
                    for r, b in zip(rows, rhs, strict=True))
    return coef[0], var, rss


def _wls_poly_pinv(pts, t, deg):
    """:func:`_wls_poly` by NumPy's pseudo-inverse (least-norm fit of singular systems)."""
    rows, rhs = _wls_rows(pts, t, deg)
    a = np.asarray(rows, dtype=float)
    b = np.asarray(rhs, dtype=float)
    cov = np.linalg.pinv(a.T @ a)
    coef = cov @ (a.T @ b)
    resid = b - a @ coef
    return float(coef[0]), float(cov[0, 0]), float(resid @ resid)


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
        n = len(pts)
        deg = 0 if n == 1 else (1 if n < 4 else 2)
        fit = _wls_poly(pts, t, deg)
        if fit is None:  # (singular normal equations: the pseudo-inverse's least norm)
            fit = _wls_poly_pinv(pts, t, deg)
        f_pred, var, rss = fit
        if n > deg + 1:
            # inflate by the fit's reduced chi-square when the model does not explain the data
            chi2 = rss / (n - deg - 1)
            var *= max(1.0, chi2)
        # unmodelled dynamics while the history is too short for the quadratic: a
        # constant predictor misses up to max_rate * dt, a linear one part of that
        dt = t - pts[-1][0]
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
                 band_hz=None, hole_hz=None, zero_hz=0.0, width_allowance_hz=0.0,
                 confirm_m=1, confirm_n=1, stronger_ratio=2.0):
        if reacquire_after < 1:
            raise ValueError(f"reacquire_after must be >= 1, got {reacquire_after!r}")
        if not 1 <= confirm_m <= confirm_n:
            raise ValueError(f"need 1 <= confirm_m <= confirm_n, got {confirm_m!r}, "
                             f"{confirm_n!r}")
        self.confirm_m = int(confirm_m)
        self.confirm_n = int(confirm_n)
        self.stronger_ratio = float(stronger_ratio)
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
        self._confirmed = False
        self._tent_hits = 0
        self._tent_frames = 0
        self._stronger = 0
        self._tent = []  # frames held by the tentative track: (chunk id, k, values, src)
        self._chunk = 0

    @property
    def locked(self):
        """True while the predictor has recent history (the track is not lost)."""
        return len(self._pred.points) > 0

    @property
    def confirmed(self):
        """True while a confirmed (M-of-N) track is held."""
        return self.locked and self._confirmed

    def reset(self):
        """Forget the track (the next frame is searched in the full band)."""
        self._pred.reset()
        self._misses = 0
        self._confirmed = False
        self._tent_hits = 0
        self._tent_frames = 0
        self._stronger = 0
        self._tent = []

    def _fail_reason(self, c):
        """Why candidate ``c`` = (f, sigma, width, snr, det, ok) fails the quality tests."""
        f, _, w, snr, det, ok = c
        if not ok or not np.isfinite(f) or not det >= self.min_detection \
                or not snr >= self.min_snr_db:
            return REASON_NO_LINE
        return REASON_BAD_LINE

    def _quality(self, f, w, snr, det, ok):
        """:func:`quality_ok` of one candidate (floats), in plain Python: the same tests
        in the same float64 arithmetic, without NumPy's per-call cost on scalars."""
        f, w, snr, det = float(f), float(w), float(snr), float(det)
        band, hole = self.band_hz, self.hole_hz
        signed = band is not None and band[0] < 0
        good = (bool(ok) and math.isfinite(f) and math.isfinite(w) and (f > 0 or signed)
                and w >= 0 and snr >= self.min_snr_db and det >= self.min_detection
                and w <= self.max_rel_width * abs(f - self.zero_hz) + self.width_allowance_hz)
        if good and band is not None:
            good = band[0] <= f <= band[1]
        if good and hole is not None:
            good = f < hole[0] or f > hole[1]
        return good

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
            With ``reason`` per frame.

        Notes
        -----
        Confirmation: a line found with no track held starts a *tentative* track;
        it becomes valid once ``confirm_m`` of its first ``confirm_n`` frames hold a
        line inside the gate; then its earlier frames that held the line are valid
        too (in this chunk directly, of earlier chunks via ``confirmed_earlier``),
        while a tentative track that never confirms leaves them
        ``REASON_UNCONFIRMED``; a
        tentative track that misses more than ``confirm_n - confirm_m`` of them is
        dropped, so a passing artefact never locks the gate.  A held track whose
        full-band candidate is, for ``reacquire_after`` frames running, a good line
        outside the gate ``stronger_ratio`` times more significant than the line in
        the gate is dropped too (a false lock on a weak line), and the strong line
        is acquired anew.
        """
        n = len(cand.t)
        out_f = np.array(cand.f_hz, dtype=float, copy=True)
        out_s = np.array(cand.sigma_f_hz, dtype=float, copy=True)
        out_w = np.array(cand.width_hz, dtype=float, copy=True)
        out_snr = np.array(cand.snr_db, dtype=float, copy=True)
        out_det = np.array(cand.detection, dtype=float, copy=True)
        valid = np.zeros(n, dtype=bool)
        source = np.zeros(n, dtype=np.int8)
        reason = np.zeros(n, dtype=np.uint8)
        pre = (np.zeros(n, dtype=np.uint8) if cand.reason is None
               else np.asarray(cand.reason, dtype=np.uint8))
        m_need = self.confirm_m
        earlier = []
        for k in range(n):
            t = float(cand.t[k])
            last = self._pred.last_t
            if last is not None and t - last > self.max_gap_s:
                self.reset()
            if pre[k]:
                reason[k] = pre[k]
                self._miss()
                continue
            c = (float(cand.f_hz[k]), float(cand.sigma_f_hz[k]), float(cand.width_hz[k]),
                 float(cand.snr_db[k]), float(cand.detection[k]), bool(cand.ok[k]))
            good = self._quality(c[0], c[2], c[3], c[4], c[5])
            pred = self._pred.predict(t)
            chosen = None
            why = REASON_VALID if good else self._fail_reason(c)
            if pred is None:
                if good:
                    chosen, src = c, SOURCE_FULL_BAND
                    self._confirmed = m_need <= 1
                    self._tent_hits = 0
                    self._tent_frames = 0
                    self._tent = []
            else:
                f_p, s_p, extra = pred
                s_c = c[1] if np.isfinite(c[1]) else 0.0
                gate = max(self.gate_sigmas * math.hypot(s_c, s_p),
                           self.max_jump_rel * abs(f_p - self.zero_hz)) + extra
                if good and abs(c[0] - f_p) <= gate:
                    chosen, src = c, SOURCE_FULL_BAND
                else:
                    if good:
                        why = REASON_GATED
                    if reestimate is not None:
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
                # a much stronger good line outside the gate, frame after frame: false lock
                if (src == SOURCE_PREDICTED_BAND and good
                        and c[4] > self.stronger_ratio * max(chosen[4], 1e-9)):
                    self._stronger += 1
                else:
                    self._stronger = 0
                self._pred.add(t, chosen[0], chosen[1] if np.isfinite(chosen[1]) else 0.0)
                self._misses = 0
                just = False
                if not self._confirmed:
                    self._tent_hits += 1
                    self._tent_frames += 1
                    self._confirmed = just = self._tent_hits >= m_need
                out_f[k], out_s[k], out_w[k], out_snr[k], out_det[k] = chosen[:5]
                if self._confirmed:
                    valid[k] = True
                    source[k] = src
                    if just:  # the tentative frames held the line: valid after all
                        for cid, kk, vals, s_ in self._tent:
                            if cid == self._chunk:
                                valid[kk], source[kk], reason[kk] = True, s_, REASON_VALID
                            else:
                                earlier.append((float(vals[0]),) + tuple(vals[1:]) + (s_,))
                        self._tent = []
                else:
                    reason[k] = REASON_UNCONFIRMED
                    self._tent.append((self._chunk, k, (t,) + tuple(chosen[:5]), src))
                if self._stronger >= self.reacquire_after:
                    self.reset()
            else:
                reason[k] = why
                self._miss()
        self._chunk += 1
        return TrackDecision(f_hz=out_f, sigma_f_hz=out_s, width_hz=out_w, snr_db=out_snr,
                             detection=out_det, valid=valid, source=source, reason=reason,
                             confirmed_earlier=tuple(earlier))

    def _miss(self):
        """A frame without the line: count it, drop a failing tentative or a lost track."""
        self._misses += 1
        if self.locked and not self._confirmed:
            self._tent_frames += 1
            if self._tent_frames - self._tent_hits > self.confirm_n - self.confirm_m:
                self.reset()
                return
        if self._misses >= self.reacquire_after:
            self.reset()
