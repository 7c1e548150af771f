"""numba kernels of :mod:`ldvsig` (the package's one numba module).

Every kernel here has a plain NumPy twin in ``tests/`` that it must equal.
The kernels release the GIL (``nogil=True``) so frames can be analysed in
threads; none keeps state.

Spectral kernels (EST)
----------------------
segment_fill       overlapping segments -> mean-removed, windowed rows of a
                   preallocated FFT input buffer (the Welch "detrend='constant'"
                   step and the window multiply fused in one pass)
accumulate_power   sum of |X|^2 over the segments of each frame

Noise-floor kernels (EST)
-------------------------
trimmed_sorted_floors  trimmed-mean floor of sorted bin blocks of every frame
                   (the vectorised NumPy estimator's arithmetic, bit for bit)
loglog_segments    piecewise-linear (log-log) interpolation of the block floors
                   to every bin, per frame

Line estimation (EST)
---------------------
moment_sums        floor-removed PSD, its running moment sums and boxcar peak
matched_peak       box matched filter over the floor profile and its peak, per frame

Sample checks (EST)
-------------------
block_extrema      minimum and maximum of every sub-block of every frame, one pass,
                   and the samples at the frame's extremes

Tone kernels (EST)
------------------
dtft_at            DFT of each frame at a few fractional bins (phasor recurrence)
"""

from __future__ import annotations

import sys

import numba
import numpy as np

__all__ = ["segment_fill", "accumulate_power", "dtft_at", "trimmed_sorted_floors",
           "loglog_segments", "block_extrema",
           "moment_sums", "matched_peak"]

_BLAS = "scipy.linalg.cython_blas"


def _start_numba():
    """Set up numba's CPU target now, without importing ``scipy.linalg``.

    The first call of any jitted function (even one loaded from the cache) sets up
    numba's typing and target contexts, which imports ``numba.np.arraymath``; that
    module probes for a BLAS by importing ``scipy.linalg.cython_blas``, i.e. all of
    ``scipy.linalg`` and SciPy's array-API layer: 0.3-0.5 s of a 1.3 s ``ldv
    process`` start-up, for kernels that use no BLAS.  The probe is made to fail
    (the module hidden for the set-up, as in :func:`ldvsig.spectrum.import_pyfftw`),
    so numba's ``np.correlate`` / ``np.convolve`` use its own inner-product loop
    instead of BLAS in this process; every other linear-algebra function of numba
    imports ``scipy.linalg`` itself when compiled, unaffected.  Nothing is hidden if
    ``scipy.linalg`` is already imported.
    """
    if _BLAS in sys.modules or "scipy.linalg" in sys.modules:
        return
    from numba.core.registry import cpu_target

    sys.modules[_BLAS] = None  # import of it raises ImportError
    try:
        cpu_target.typing_context.refresh()
        cpu_target.target_context.refresh()
    finally:
        if sys.modules.get(_BLAS, 0) is None:
            del sys.modules[_BLAS]


_start_numba()


@numba.njit(cache=True, nogil=True, fastmath=True)
def segment_fill(x, r0, nrows, nseg, step, window, buf):
    """Fill ``buf[:nrows, :nperseg]`` with mean-removed, windowed segments.

    Row ``i`` of ``buf`` receives segment ``r = r0 + i`` of the flattened
    (frame, segment) index: frame ``r // nseg``, segment ``s = r % nseg``
    starting at sample ``s * step``.  Columns ``nperseg:`` (zero padding) are
    left untouched.  The segment mean is accumulated in float64 and applied in
    the buffer's precision (keeps the loop in float32 SIMD lanes).

    Parameters
    ----------
    x : ndarray, shape (nframes, n), float32 or float64
        Samples, one frame per row.
    r0, nrows : int
        First flattened segment index and number of rows to fill.
    nseg, step : int
        Segments per frame and hop between segment starts, samples.
    window : ndarray, shape (nperseg,)
        Window, same dtype as ``buf``.
    buf : ndarray, shape (>= nrows, nfft)
        FFT input buffer, written in place.
    """
    nperseg = window.shape[0]
    mean_buf = np.empty(1, dtype=buf.dtype)
    for i in range(nrows):
        r = r0 + i
        f = r // nseg
        start = (r - f * nseg) * step
        seg = x[f, start:start + nperseg]
        acc = 0.0
        for j in range(nperseg):
            acc += seg[j]
        mean_buf[0] = acc / nperseg
        mean = mean_buf[0]
        out = buf[i]
        for j in range(nperseg):
            out[j] = (seg[j] - mean) * window[j]


@numba.njit(cache=True, nogil=True, fastmath=True)
def accumulate_power(spec, r0, nrows, nseg, out):
    """Add ``|spec[i]|^2`` to ``out[frame of row r0 + i]`` for ``i < nrows``.

    Parameters
    ----------
    spec : ndarray, shape (>= nrows, nbins), complex64 or complex128
        FFT output rows (one per segment).
    r0, nrows, nseg : int
        Flattened index of row 0, rows to use, segments per frame.
    out : ndarray, shape (nframes, nbins), float64
        Accumulator, updated in place.
    """
    nbins = spec.shape[1]
    for i in range(nrows):
        f = (r0 + i) // nseg
        for b in range(nbins):
            v = spec[i, b]
            out[f, b] += v.real * v.real + v.imag * v.imag


@numba.njit(cache=True, nogil=True, fastmath=True)
def dtft_at(x, nu, out):
    """``out[f, q] = sum_m x[f, m] exp(-2 pi j nu[f, q] m / n)`` (n = x.shape[1]).

    Four interleaved phasors (samples m, m+1, m+2, m+3, each advanced by the
    4-sample rotation) break the multiply's dependency chain; they are reset
    exactly every 512 samples, so the rounding error stays near 128 ulp.

    Parameters
    ----------
    x : ndarray, shape (nframes, n), float32 or float64
        Samples.
    nu : ndarray, shape (nframes, q), float64
        Frequencies in DFT bins (cycles per n samples).
    out : ndarray, shape (nframes, q), complex128
        Result, written in place.
    """
    nf, n = x.shape
    nq = nu.shape[1]
    for f in range(nf):
        for q in range(nq):
            w = -2.0 * np.pi * nu[f, q] / n
            step4 = complex(np.cos(4.0 * w), np.sin(4.0 * w))
            a0 = 0j
            a1 = 0j
            a2 = 0j
            a3 = 0j
            m0 = 0
            while m0 < n:
                m1 = min(m0 + 512, n)
                z0 = complex(np.cos(w * m0), np.sin(w * m0))
                z1 = complex(np.cos(w * (m0 + 1)), np.sin(w * (m0 + 1)))
                z2 = complex(np.cos(w * (m0 + 2)), np.sin(w * (m0 + 2)))
                z3 = complex(np.cos(w * (m0 + 3)), np.sin(w * (m0 + 3)))
                m = m0
                while m + 3 < m1:
                    a0 += x[f, m] * z0
                    a1 += x[f, m + 1] * z1
                    a2 += x[f, m + 2] * z2
                    a3 += x[f, m + 3] * z3
                    z0 *= step4
                    z1 *= step4
                    z2 *= step4
                    z3 *= step4
                    m += 4
                while m < m1:  # tail of the last block
                    a0 += x[f, m] * complex(np.cos(w * m), np.sin(w * m))
                    m += 1
                m0 = m1
            out[f, q] = (a0 + a1) + (a2 + a3)


def _warm():  # pragma: no cover - convenience for benchmarks
    """Compile the kernels for float32 once (they are cached on disk)."""
    x = np.zeros((1, 8), np.float32)
    buf = np.zeros((1, 4), np.float32)
    segment_fill(x, 0, 1, 1, 4, np.ones(4, np.float32), buf)
    accumulate_power(np.zeros((1, 3), np.complex64), 0, 1, 1, np.zeros((1, 3)))


# --- simulator kernels (SIM) -----------------------------------------------------------------
# synth_speckle_block   speckle-modulated Doppler carrier of ldvsig.simulate, one block
# add_noise_quantize    white noise + DC + int16 ADC with clipping (count returned)
# ar1_bank              sum of AR(1) processes (the simulator's 1/f noise)
# interp_add            linear interpolation of a decimated sequence, accumulated
# NumPy twins in ldvsig.simulate (_synth_block_numpy, _add_noise_quantize_numpy,
# _ar1_bank_numpy, _interp_add_numpy), checked against these in tests/test_simulate.py.
__all__ += ["synth_speckle_block", "add_noise_quantize"]


@numba.njit(cache=True, nogil=True, parallel=True, fastmath=True)
def synth_speckle_block(n, m, fs, k, x_c, v_c, vp_c, phi_c, g_c, field_re, field_im, j0,
                        inv_dx, w_shift, psi0, amp, out):
    """Speckle signal ``amp g Re{a(x) exp(j phase)}`` for ``n`` samples into ``out``.

    The speed is piecewise linear between control points every ``m`` samples
    (``v_c``, m/s), so the displacement since control point ``i`` is
    ``d = v_i tau + (v_{i+1} - v_i) tau^2 / (2 h)`` (``h = m / fs``), the
    position ``x = x_c[i] + d`` (m) and the carrier phase
    ``phi_c[i] + k d_p + psi0 + w_shift s`` (rad; ``k = 4 pi cos(theta) / lambda``,
    rad/m), ``d_p`` the same integral of the reading ``vp_c`` (the speed less
    ``tan(theta)`` times any vertical motion, m/s).  The complex speckle field
    (``field_re + j field_im``, grid step ``1 / inv_dx`` m, first point at grid
    index ``j0``, covering every ``x`` with 3 points to spare) is interpolated at
    ``x`` with a Catmull-Rom cubic; the gain ``g_c`` is linear between control
    points.

    Position and phase are quadratic in the sample index within a control
    interval: the position is evaluated as a polynomial, ``exp(j phase)`` by a
    second-order complex recursion (three sine/cosine pairs per interval,
    re-anchored exactly at every control point) instead of a sine and cosine
    per sample.  Parallel over control intervals.
    """
    h = m / fs
    n_int = (n + m - 1) // m
    for i in numba.prange(n_int):
        q_end = min(m, n - i * m)
        dv = v_c[i + 1] - v_c[i]
        dvp = vp_c[i + 1] - vp_c[i]
        # phase(q) = A + B q + C q^2 and grid position u(q) = u0 + u1 q + u2 q^2, s = i m + q
        a_ph = phi_c[i] + psi0 + w_shift * (i * m)
        b_ph = k * vp_c[i] / fs + w_shift
        c_ph = 0.5 * k * dvp / (h * fs * fs)
        zr = np.cos(a_ph)
        zi = np.sin(a_ph)
        rr = np.cos(b_ph + c_ph)
        ri = np.sin(b_ph + c_ph)
        cr = np.cos(2.0 * c_ph)
        ci = np.sin(2.0 * c_ph)
        u0 = x_c[i] * inv_dx - j0
        u1 = v_c[i] / fs * inv_dx
        u2 = 0.5 * dv / (h * fs * fs) * inv_dx
        g0 = g_c[i]
        dg = (g_c[i + 1] - g0) / m
        for q in range(q_end):
            u = u0 + (u1 + u2 * q) * q
            j = int(u)                      # u > 0: truncation is floor
            mu = u - j
            mu2 = mu * mu
            mu3 = mu2 * mu
            w0 = 0.5 * (-mu + 2.0 * mu2 - mu3)
            w1 = 0.5 * (2.0 - 5.0 * mu2 + 3.0 * mu3)
            w2 = 0.5 * (mu + 4.0 * mu2 - 3.0 * mu3)
            w3 = 0.5 * (-mu2 + mu3)
            ar = (w0 * field_re[j - 1] + w1 * field_re[j] + w2 * field_re[j + 1]
                  + w3 * field_re[j + 2])
            ai = (w0 * field_im[j - 1] + w1 * field_im[j] + w2 * field_im[j + 1]
                  + w3 * field_im[j + 2])
            out[i * m + q] = amp * (g0 + dg * q) * (ar * zr - ai * zi)
            t = zr * rr - zi * ri
            zi = zr * ri + zi * rr
            zr = t
            t = rr * cr - ri * ci
            ri = rr * ci + ri * cr
            rr = t


@numba.njit(cache=True, nogil=True)
def add_noise_quantize(y, w, sigma, dc, inv_vpc, out):
    """``out = clip(floor((y + sigma w + dc) inv_vpc + 1/2), -32768, 32767)`` as int16.

    Rounds to the nearest count (halves up) and returns the number of clipped
    samples.  NumPy twin: ``ldvsig.simulate._add_noise_quantize_numpy``.
    """
    n_clip = 0
    for s in range(y.shape[0]):
        q = np.floor((y[s] + sigma * w[s] + dc) * inv_vpc + 0.5)
        if q > 32767.0:
            q = 32767.0
            n_clip += 1
        elif q < -32768.0:
            q = -32768.0
            n_clip += 1
        out[s] = np.int16(q)
    return n_clip


__all__ += ["ar1_bank"]


@numba.njit(cache=True, nogil=True)
def ar1_bank(w, alpha, beta, state, out):
    """Sum of first-order autoregressions driven by ``w``; the 1/f noise of the simulator.

    ``y_q[j] = alpha[q] y_q[j-1] + beta[q] w[j, q]`` and ``out[j] = sum_q y_q[j]``
    (float64 state; ``state`` holds ``y_q[-1]`` on entry and ``y_q[n-1]`` on exit).
    NumPy twin: ``ldvsig.simulate._ar1_bank_numpy``.
    """
    n, nq = w.shape
    for j in range(n):
        acc = 0.0
        for q in range(nq):
            y = alpha[q] * state[q] + beta[q] * w[j, q]
            state[q] = y
            acc += y
        out[j] = acc


__all__ += ["interp_add"]


@numba.njit(cache=True, nogil=True)
def interp_add(grid, dec, out):
    """``out[s] += grid[i] + (grid[i + 1] - grid[i]) (s - i dec) / dec`` with ``i = s // dec``.

    Linear interpolation of a sequence decimated by ``dec`` back to the full
    rate, accumulated into float64 ``out``.  NumPy twin: ``np.interp`` on
    ``arange(n) / dec`` (``ldvsig.simulate._interp_add_numpy``).
    """
    n = out.shape[0]
    inv = 1.0 / dec
    for i in range((n + dec - 1) // dec):
        g0 = grid[i]
        dg = (grid[i + 1] - g0) * inv
        base = i * dec
        for r in range(min(dec, n - base)):
            out[base + r] += g0 + dg * r


# ------------------------------------------------------------- noise-floor kernels (EST)
@numba.njit(cache=True, nogil=True, error_model="numpy")
def trimmed_sorted_floors(g, counts, consts, clip, frac, out):
    """Trimmed noise floor of sorted bin blocks of every row (``trimmed_floor_blocks``).

    Row ``g[f, b]`` holds block ``b``'s ``counts[b]`` values of frame ``f`` sorted
    ascending, padded with +inf (NaN sorted last).  The level: the median (middle
    pair mean) over the gamma median bias, then twice the mean of the values at
    most ``clip`` times the level (a prefix of the row), over the truncated-gamma
    mean ratio ``frac``.  The precisions and the order of the additions (sequential,
    ascending) are those of the vectorised NumPy estimator on frames-innermost
    fancy-indexed blocks, which this equals bit for bit.

    Parameters
    ----------
    g : ndarray, shape (nframes, nblocks, width), float32 or float64
        Sorted, +inf padded block values, V^2/Hz.
    counts : ndarray of int64, shape (nblocks,)
        Values per block (1 <= counts <= width).
    consts : ndarray, shape (4,), ``g.dtype``
        2, the median bias, the clip level and 0, in ``g``'s precision (the first
        pass runs in it, the second in float64).
    clip, frac : float
        Clip level and truncated-gamma mean ratio.
    out : ndarray, shape (nframes, nblocks), float64
        Floor levels, V^2/Hz, written in place.
    """
    nfr, nblk, width = g.shape
    two, bias, clip_p, zero = consts[0], consts[1], consts[2], consts[3]
    for f in range(nfr):
        for b in range(nblk):
            c = counts[b]
            row = g[f, b]
            med = (row[(c - 1) // 2] + row[c // 2]) / two
            med = med / bias
            thr = clip_p * med  # (in g's precision)
            s = zero
            cnt = 0
            while cnt < width and row[cnt] <= thr:
                s += row[cnt]
                cnt += 1
            est = np.float64(s) / cnt / frac if cnt > 0 else np.float64(med)
            thr64 = clip * est
            s = zero
            cnt = 0
            while cnt < width and row[cnt] <= thr64:
                s += row[cnt]
                cnt += 1
            out[f, b] = np.float64(s) / cnt / frac if cnt > 0 else np.float64(med)


# ------------------------------------------------------------- sample checks (EST)
@numba.njit(cache=True, nogil=True)
def block_extrema(x, n_sub, L, mn, mx, nrail):
    """Minimum and maximum of each of the ``n_sub`` blocks of ``L`` samples of every row,
    and how many samples sit at the row's extremes.

    One pass over the samples for the block extrema (NumPy's ``min`` and ``max`` make
    one each), then a count of the samples equal to the row's maximum (minimum) in
    the blocks that reach it -- one or two blocks, unless the row is clipped; exact
    (no arithmetic).

    Parameters
    ----------
    x : ndarray, shape (nframes, n), integer or float (finite), ``n >= n_sub L``
        Samples.
    n_sub, L : int
        Blocks per row and samples per block (``L >= 1``).
    mn, mx : ndarray, shape (nframes, n_sub), ``x.dtype``
        Block minima and maxima, written in place.
    nrail : ndarray of int64, shape (nframes, 2)
        Samples (of the first ``n_sub L``) equal to the row's maximum, and to its
        minimum, written in place.
    """
    nfr = x.shape[0]
    for f in range(nfr):
        for s in range(n_sub):
            seg = x[f, s * L:(s + 1) * L]
            lo = seg[0]
            hi = seg[0]
            for j in range(seg.shape[0]):  # (selects, not min/max: SIMD lanes)
                v = seg[j]
                lo = v if v < lo else lo
                hi = v if v > hi else hi
            mn[f, s] = lo
            mx[f, s] = hi
        fmx = mx[f, 0]
        fmn = mn[f, 0]
        for s in range(1, n_sub):
            fmx = mx[f, s] if mx[f, s] > fmx else fmx
            fmn = mn[f, s] if mn[f, s] < fmn else fmn
        c_hi = 0
        c_lo = 0
        for s in range(n_sub):
            if mx[f, s] == fmx:
                seg = x[f, s * L:(s + 1) * L]
                for j in range(seg.shape[0]):
                    c_hi += seg[j] == fmx
            if mn[f, s] == fmn:
                seg = x[f, s * L:(s + 1) * L]
                for j in range(seg.shape[0]):
                    c_lo += seg[j] == fmn
        nrail[f, 0] = c_hi
        nrail[f, 1] = c_lo


@numba.njit(cache=True, nogil=True, error_model="numpy")
def loglog_segments(ll, lc, lf, j, v):
    """Piecewise-linear interpolation of ``ll[f]`` (at knots ``lc``) to ``lf``, per row.

    Bin ``i`` uses segment ``j[i]`` (``lc[j] <= lf[i] < lc[j + 1]``, clipped to the
    end segments): ``v = s (lf - lc[j]) + ll[j]``, ``s`` the segment's slope;
    beyond the last knot along the last slope from it, and at it exactly its value
    (``np.interp``'s formula, the arithmetic of the NumPy expression it replaces).

    Parameters
    ----------
    ll : ndarray, shape (nframes, nknots), float64
        Values at the knots (log floor levels), ``nknots >= 2``.
    lc : ndarray, shape (nknots,), float64
        Knots, ascending (log frequencies).
    lf : ndarray, shape (nbins,), float64
        Abscissae (log frequencies).
    j : ndarray of int, shape (nbins,)
        Segment of each abscissa, ``0 <= j <= nknots - 2``.
    v : ndarray, shape (nframes, nbins), float64
        Interpolated values, written in place.
    """
    nfr = ll.shape[0]
    nb = lf.shape[0]
    last = lc.shape[0] - 1
    for f in range(nfr):
        for i in range(nb):
            jj = j[i]
            slope = (ll[f, jj + 1] - ll[f, jj]) / (lc[jj + 1] - lc[jj])
            x = lf[i]
            if x > lc[last]:
                v[f, i] = ll[f, last] + slope * (x - lc[last])
            elif x == lc[last]:
                v[f, i] = ll[f, last]
            else:
                v[f, i] = slope * (x - lc[jj]) + ll[f, jj]


# ------------------------------------------------------------- line estimation (EST)
@numba.njit(cache=True, nogil=True, error_model="numpy")
def moment_sums(p, fl, lo, hi, L, q, c0, c1, c2, kpk):
    """Floor-removed PSD, its running moment sums and the boxcar peak in the band, per row.

    ``q = p - fl``; ``c_m[f, i] = sum_{k < i} k^m q[f, k]`` (m = 0, 1, 2; a leading
    zero column); ``kpk[f]`` the first maximum (NumPy's ``argmax``: the first NaN if
    any) of the ``L``-bin boxcar mean of ``q`` (window ``i - L // 2 .. i - L // 2 + L``,
    clipped to the row) over bins ``lo[f] .. hi[f]`` (-inf outside).  One pass per
    row instead of a dozen whole-array NumPy passes; the additions run in NumPy's
    order (sequential cumulative sums), so every value equals NumPy's bit for bit.

    Parameters
    ----------
    p : ndarray, shape (nframes, nbins), float64
        PSD rows, V^2/Hz.
    fl : ndarray, shape (nframes,), float64
        Floor per row, V^2/Hz.
    lo, hi : ndarray of int, shape (nframes,)
        Band edges per row (inclusive bins).
    L : int
        Boxcar length, bins (>= 1).
    q : ndarray, shape (nframes, nbins), float64
        ``p - fl``, written in place.
    c0, c1, c2 : ndarray, shape (nframes, nbins + 1), float64
        Running sums, written in place.
    kpk : ndarray of int64, shape (nframes,)
        Peak bin per row, written in place.
    """
    nf, nb = p.shape
    half = L // 2
    for f in range(nf):
        c0[f, 0] = 0.0
        c1[f, 0] = 0.0
        c2[f, 0] = 0.0
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        for i in range(nb):
            v = p[f, i] - fl[f]
            q[f, i] = v
            k = float(i)
            vk = v * k
            if i == 0:  # (NumPy's cumsum starts from the first element)
                a0, a1, a2 = v, vk, vk * k
            else:
                a0 += v
                a1 += vk
                a2 += vk * k
            c0[f, i + 1] = a0
            c1[f, i + 1] = a1
            c2[f, i + 1] = a2
        best = -np.inf
        ib = 0
        for i in range(nb):
            if lo[f] <= i <= hi[f]:
                a = min(max(i - half, 0), nb)
                b = min(max(i - half + L, 0), nb)
                s = (c0[f, b] - c0[f, a]) / float(b - a)
            else:
                s = -np.inf
            if i == 0:
                best = s
                if np.isnan(s):
                    break
            elif not s <= best:  # (NumPy's argmax: a NaN wins and stops)
                best = s
                ib = i
                if np.isnan(s):
                    break
        kpk[f] = ib


@numba.njit(cache=True, nogil=True, error_model="numpy")
def matched_peak(psd, prof, a, b, m, sq, keep, ipk, peak):
    """Box matched filter of each PSD row over its floor profile, and its first maximum.

    ``r = psd / prof - 1`` (float64), ``z_i = (R[b_i] - R[a_i]) / m_i * sq_i`` with
    ``R`` the running sum of ``r`` (a leading zero), ``m_i = b_i - a_i`` bins and
    ``sq_i = sqrt(m_i K / C)``; ``z`` is -inf where not finite or not ``keep``.
    ``ipk[f]``, ``peak[f]``: the first maximum of ``z`` (index 0 if all -inf) and
    its value.  The NumPy expression's arithmetic, in one pass per row.

    Parameters
    ----------
    psd : ndarray, shape (nframes, nbins), float32 or float64
        PSD rows of the band, V^2/Hz.
    prof : ndarray, shape (nframes, nbins), float64
        Floor profile, V^2/Hz.
    a, b : ndarray of int64, shape (nbins,)
        Box edges per bin (``0 <= a < b <= nbins``).
    m, sq : ndarray, shape (nbins,), float64
        Box lengths (``b - a``) and significance scales.
    keep : ndarray of bool, shape (nbins,)
        Bins searched.
    ipk : ndarray of int64, shape (nframes,)
        Peak bin, written in place.
    peak : ndarray, shape (nframes,), float64
        Peak significance (noise sigmas), written in place.
    """
    nfr, nb = psd.shape
    cs = np.empty(nb + 1)
    for f in range(nfr):
        cs[0] = 0.0
        acc = 0.0
        for i in range(nb):
            r = np.float64(psd[f, i]) / prof[f, i] - 1.0
            acc = r if i == 0 else acc + r  # (NumPy's cumsum starts from the first element)
            cs[i + 1] = acc
        best = -np.inf
        ib = 0
        for i in range(nb):
            z = (cs[b[i]] - cs[a[i]]) / m[i] * sq[i]
            if not keep[i] or not np.isfinite(z):
                z = -np.inf
            if z > best:
                best = z
                ib = i
        ipk[f] = ib
        peak[f] = best
