"""Spurs: stationary narrow lines of the front end, found and kept out of the Doppler search.

Real LDV front ends add steady tones to the photodetector signal: switching
supplies and their harmonics, the acousto-optic driver leaking at the shift
frequency, ADC clock harmonics, a reflection from the LDV window at zero
Doppler.  A tone stronger than the speckle line would otherwise be acquired as
the line.  Two properties set a spur apart from any Doppler line:

* **narrow**: a speckle line is at least ``min_rel_width`` (0.2 %) of its
  frequency wide (transit-time broadening by the finite spot, Drain, *The
  Laser Doppler Technique*, Wiley 1980, ch. 4), so in the periodogram of a
  whole frame (resolution ``1 / T``, 50 Hz for 20 ms frames) it spreads over
  many bins, each fluctuating as an exponential variate (speckle); a tone
  keeps its power in the window's main lobe (+-2 bins for Hann) and leaves the
  bins a few bins away at the noise floor;
* **stationary**: a tone comes back at the same frequency in every frame,
  while the random peaks of a speckle periodogram move from frame to frame.

:func:`narrow_lines` finds, in the Hann periodogram of each probe frame,
local peaks far above the local floor (block medians / ln 2) whose "ring"
(bins ``ring_bins`` away on both sides) holds almost none of their power
(``ring excess < max(ring_tol, ring_rel * peak excess)``: Hann side lobes are
below -43 dB there, while a speckle peak's neighbours hold a fair share of
its density).  :func:`stationary_lines` keeps the lines found at the same
frequency (+-``tol_bins``) in at least ``min_count`` probe frames.  A spur is
then *masked* in the Welch spectra (:func:`mask_bins`): the bins where the
window's kernel puts its leakage above a small fraction of the floor are
interpolated over before the noise floor, the peak search and the line
estimate, and the maximum-likelihood fit leaves them out of its likelihood.
A Doppler line crossing a spur keeps its track (its flanks carry it); the
spur itself never becomes a speed.

:class:`SpurMemory` keeps the spurs of recent chunks (a spur missed in one
chunk is still masked); it is the only state, carried by the sequential stage.
"""

from __future__ import annotations

import dataclasses
import math
import threading

import numpy as np

__all__ = ["Spur", "narrow_lines", "stationary_lines", "mask_bins", "fill_masked",
           "SpurMemory", "probe_indices"]


@dataclasses.dataclass(frozen=True)
class Spur:
    """A stationary narrow line.

    Attributes
    ----------
    f_hz : float
        Frequency, Hz.
    excess : float
        Peak power over the local floor in the probe periodogram (linear,
        resolution ``df_hz``).
    df_hz : float
        Resolution of the probe periodogram that measured ``excess``, Hz.
    """

    f_hz: float
    excess: float
    df_hz: float

    def welch_excess(self, df_welch_hz):
        """The spur's peak over the floor at another resolution (a tone: ``~ 1 / df``)."""
        return self.excess * self.df_hz / df_welch_hz


def probe_indices(nframes, n_probes=2):
    """Frames of a block used as spur probes: first and last (``n_probes`` evenly spread)."""
    if nframes <= 0:
        return np.zeros(0, dtype=int)
    n = min(int(n_probes), nframes)
    return np.unique(np.rint(np.linspace(0, nframes - 1, n)).astype(int))


def _block_floor(p, block=256):
    """Noise floor per bin of a periodogram ``p`` (nb,): medians of 256-bin blocks / ln 2.

    Piecewise constant (a threshold needs no more: coloured noise changes little
    over a block).
    """
    nb = p.shape[-1]
    nblk = max(1, nb // block)
    L = nb // nblk
    # the median of every 4th bin: as good a level, a quarter of the work; read from
    # rows sorted by NumPy's SIMD sort (np.median's value -- the middle one, or the
    # mean of the middle two -- 6x faster than its partition on these short rows)
    sub = p[: nblk * L].reshape(nblk, L)[:, ::4]
    g = np.sort(sub, axis=1)
    m = g.shape[1]
    if np.isnan(g[:, -1]).any():  # (NaN sorts last; np.median gives NaN there)
        med = np.median(sub, axis=1)
    elif m % 2:
        med = g[:, m // 2]
    else:
        med = (g[:, m // 2 - 1] + g[:, m // 2]) / 2
    med = med / math.log(2.0)
    out = np.repeat(med, L)
    if out.size < nb:
        out = np.concatenate([out, np.full(nb - out.size, med[-1])])
    return np.maximum(out, 1e-30)


_FFT = threading.local()


def _hann32(n):
    """Periodic Hann window of ``n`` samples, float32 (kept per thread and size)."""
    wins = getattr(_FFT, "wins", None)
    if wins is None:
        wins = _FFT.wins = {}
    w = wins.get(n)
    if w is None:
        if len(wins) > 4:
            wins.clear()
        w = wins[n] = (0.5 - 0.5 * np.cos(2 * np.pi * np.arange(n) / n)).astype(np.float32)
    return w


def _rfft(x):
    """Real FFT of a float32 frame: pyfftw (plan kept per thread and size), else scipy.

    ``x`` may be the plan's own input array (:func:`_rfft_input`): then nothing is
    copied.  The result may be the plan's output array (valid until the next call).
    """
    return _rfft_plan(x.shape[-1])(x)


def _rfft_input(n):
    """The input array of this thread's pyfftw plan for ``n`` samples (fill it and pass it
    to :func:`_rfft`: no copy of the frame), or None without pyfftw."""
    return getattr(_rfft_plan(n), "input_array", None)


def _rfft_plan(n):
    plans = getattr(_FFT, "plans", None)
    if plans is None:
        plans = _FFT.plans = {}
    plan = plans.get(n)
    if plan is None:
        try:
            from .spectrum import import_pyfftw  # (without its dask/scipy wrappers: 0.5 s)

            pyfftw = import_pyfftw()
            a = pyfftw.empty_aligned(n, dtype=np.float32)
            plan = pyfftw.builders.rfft(a, threads=1, planner_effort="FFTW_ESTIMATE",
                                        avoid_copy=False)
        except ImportError:  # pragma: no cover - pyfftw is a core dependency
            import scipy.fft

            plan = scipy.fft.rfft
        if len(plans) > 4:
            plans.clear()
        plans[n] = plan
    return plan


def narrow_lines(frames, fs, *, band_hz, threshold=25.0, ring_bins=(4, 20), ring_tol=1.0,
                 ring_rel=3e-3):
    """Narrow lines (tones) in the whole-frame Hann periodogram of each probe frame.

    Parameters
    ----------
    frames : array_like, shape (m, n)
        Probe frames (V or ADC counts).
    fs : float
        Sample rate, Hz.
    band_hz : (float, float)
        Band searched, Hz.
    threshold : float
        Minimum peak power over the local floor (linear; a noise bin exceeds 25
        with probability e^-25).
    ring_bins : (int, int)
        The ring: bins this far (inclusive range) on both sides of the peak.
    ring_tol, ring_rel : float
        A line is narrow if its ring's mean excess over the floor is below
        ``max(ring_tol, ring_rel * peak excess)``.

    Returns
    -------
    list of list of Spur
        Per probe frame, the narrow lines found (``df_hz = fs / n``).
    """
    x = np.asarray(frames)
    if x.ndim != 2 or x.shape[1] < 64 or x.dtype.kind == "c":  # (I/Q: not searched yet)
        return [[] for _ in range(x.shape[0] if x.ndim == 2 else 0)]
    m, n = x.shape
    w = _hann32(n)
    df = fs / n
    a, b = ring_bins
    k0 = max(int(math.floor(band_hz[0] / df)) - b - 2, 1)
    k1 = min(int(math.ceil(band_hz[1] / df)) + b + 3, n // 2)
    out = []
    for j in range(m):
        xj = _rfft_input(n)  # (the plan's input: no new array, no copy in the FFT)
        if xj is None:
            xj = x[j].astype(np.float32)
        else:
            np.copyto(xj, x[j], casting="unsafe")  # (the conversion of astype(float32))
        xj -= np.float32(xj.mean(dtype=np.float64))
        xj *= w
        X = _rfft(xj)[k0:k1]
        p = X.real ** 2 + X.imag ** 2
        if not np.all(np.isfinite(p)):
            out.append([])
            continue
        e = p / _block_floor(p) - 1.0
        nb = e.size
        cand = np.flatnonzero(e[1:-1] > threshold) + 1
        cand = cand[(e[cand] >= e[cand - 1]) & (e[cand] >= e[cand + 1])]
        found = []
        if cand.size:
            cs = np.concatenate([[0.0], np.cumsum(e, dtype=np.float64)])
            lo1, hi1 = np.clip(cand - b, 0, nb), np.clip(cand - a + 1, 0, nb)
            lo2, hi2 = np.clip(cand + a, 0, nb), np.clip(cand + b + 1, 0, nb)
            cnt = (hi1 - lo1) + (hi2 - lo2)
            ring = (cs[hi1] - cs[lo1] + cs[hi2] - cs[lo2]) / np.maximum(cnt, 1)
            narrow = (cnt > 0) & (ring < np.maximum(ring_tol, ring_rel * e[cand]))
            for c in cand[narrow]:
                f = (k0 + c) * df
                if not band_hz[0] <= f <= band_hz[1]:
                    continue
                # refine: centroid of the 3-bin main lobe
                sl = e[c - 1:c + 2]
                f += df * float((sl[2] - sl[0]) / max(sl.sum(), 1e-300))
                found.append(Spur(f_hz=float(f), excess=float(e[c]), df_hz=float(df)))
        out.append(found)
    return out


def stationary_lines(per_probe, *, min_count=2, tol_bins=2.0):
    """Narrow lines found at the same frequency in at least ``min_count`` probes.

    Parameters
    ----------
    per_probe : list of list of Spur
        :func:`narrow_lines` output.
    min_count : int
        Probes that must hold the line.
    tol_bins : float
        Frequency tolerance, probe bins.

    Returns
    -------
    list of Spur
        One per stationary line (mean frequency, largest excess).
    """
    allf = [(s, i) for i, lst in enumerate(per_probe) for s in lst]
    if not allf:
        return []
    allf.sort(key=lambda si: si[0].f_hz)
    groups, cur = [], [allf[0]]
    for si in allf[1:]:
        if si[0].f_hz - cur[-1][0].f_hz <= tol_bins * si[0].df_hz:
            cur.append(si)
        else:
            groups.append(cur)
            cur = [si]
    groups.append(cur)
    out = []
    need = min(int(min_count), len(per_probe))
    for g in groups:
        if len({i for _, i in g}) >= need:
            out.append(Spur(f_hz=float(np.mean([s.f_hz for s, _ in g])),
                            excess=float(max(s.excess for s, _ in g)), df_hz=g[0][0].df_hz))
    return out


def _kernel_profile(window, n_over=16):
    """Normalised power kernel ``|W(nu)|^2 / |W(0)|^2`` of ``window`` at nu = 0, 1/16 ... bins."""
    w = np.asarray(window, dtype=float)
    nfft = len(w) * n_over
    k = np.abs(np.fft.rfft(w, nfft)) ** 2
    return k / k[0]


def mask_bins(freqs_hz, spurs, *, window, leak_tol=0.02, max_half_bins=64, extra_hz=()):
    """Welch bins to leave out around each spur (False = masked).

    A bin is masked while the window's kernel, scaled by the spur's excess at the
    Welch resolution, could leak more than ``leak_tol`` times the floor into it
    (the envelope of the side lobes beyond each distance), plus one bin for the
    spur's offset within its bin; at least +-2 bins.

    Parameters
    ----------
    freqs_hz : ndarray, shape (nb,)
        Welch bin frequencies, Hz.
    spurs : sequence of Spur
        Lines to mask.
    window : ndarray
        The Welch window's samples.
    leak_tol : float
        Leakage left unmasked, relative to the floor.
    max_half_bins : int
        Largest half-width, bins.
    extra_hz : sequence of float
        Further frequencies masked with the smallest half-width (e.g. the shift).

    Returns
    -------
    ndarray of bool, shape (nb,)
    """
    f = np.asarray(freqs_hz, dtype=float)
    keep = np.ones(f.shape, dtype=bool)
    if not len(spurs) and not len(extra_hz):
        return keep
    df = f[1] - f[0]
    kern = _kernel_profile(window)
    n_over = 16
    # envelope: the largest leakage at or beyond each distance
    env = np.maximum.accumulate(kern[::-1])[::-1]
    items = [(s.f_hz, s.welch_excess(df)) for s in spurs] + [(x, 0.0) for x in extra_hz]
    for fs_, exc in items:
        if exc > 0:
            over = np.flatnonzero(env * exc > leak_tol)
            half = (over[-1] + 1) / n_over if over.size else 0.0
        else:
            half = 0.0
        half = int(min(max(math.ceil(half) + 1, 2), max_half_bins))
        c = (fs_ - f[0]) / df
        lo, hi = int(math.floor(c)) - half + 1, int(math.ceil(c)) + half - 1
        keep[max(lo, 0):max(min(hi + 1, len(f)), 0)] = False
    return keep


def fill_masked(psd, keep):
    """PSD rows with the masked bins (``keep`` False) interpolated linearly across each gap."""
    keep = np.asarray(keep, dtype=bool)
    if keep.all() or not keep.any():
        return psd
    out = np.array(psd, dtype=np.float64, copy=True)
    idx = np.arange(keep.size)
    good = idx[keep]
    bad = idx[~keep]
    for r in range(out.shape[0]):
        out[r, bad] = np.interp(bad, good, out[r, good])
    return out


class SpurMemory:
    """Spurs seen recently (the sequential stage's state): kept for ``hold_s`` seconds.

    Parameters
    ----------
    hold_s : float
        How long a spur stays known after it was last seen, s.
    tol_hz : float
        Spurs closer than this are the same spur, Hz.
    """

    def __init__(self, *, hold_s=5.0, tol_hz=200.0):
        self.hold_s = float(hold_s)
        self.tol_hz = float(tol_hz)
        self._spurs = {}  # key -> (Spur, last seen t)

    def reset(self):
        """Forget every spur."""
        self._spurs.clear()

    def update(self, t, spurs):
        """Record the spurs seen at time ``t`` (s) and drop those unseen for ``hold_s``."""
        for s in spurs:
            key = None
            for k, (old, _) in self._spurs.items():
                if abs(old.f_hz - s.f_hz) <= self.tol_hz:
                    key = k
                    break
            if key is None:
                key = s.f_hz
                self._spurs[key] = (s, t)
            else:
                old = self._spurs[key][0]
                best = s if s.excess >= old.excess else Spur(s.f_hz, old.excess, old.df_hz)
                self._spurs[key] = (best, t)
        for k in [k for k, (_, tl) in self._spurs.items() if t - tl > self.hold_s]:
            del self._spurs[k]

    def known(self):
        """The spurs currently known, sorted by frequency."""
        return sorted((s for s, _ in self._spurs.values()), key=lambda s: s.f_hz)

    def missing_from(self, spurs):
        """Known spurs not within ``tol_hz`` of any of ``spurs``."""
        return [k for k in self.known()
                if not any(abs(k.f_hz - s.f_hz) <= self.tol_hz for s in spurs)]
