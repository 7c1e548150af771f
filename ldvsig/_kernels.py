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
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["segment_fill", "accumulate_power"]


@numba.njit(cache=True, nogil=True)
def segment_fill(x, r0, nrows, nseg, step, window, buf):
    """Fill ``buf[:nrows, :nperseg]`` with mean-removed, windowed segments.

    Row ``i`` of ``buf`` receives segment ``r = r0 + i`` of the flattened
    (frame, segment) index: frame ``r // nseg``, segment ``s = r % nseg``
    starting at sample ``s * step``.  Columns ``nperseg:`` (zero padding) are
    left untouched.  The segment mean is accumulated in float64.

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
    for i in range(nrows):
        r = r0 + i
        f = r // nseg
        start = (r - f * nseg) * step
        acc = 0.0
        for j in range(nperseg):
            acc += x[f, start + j]
        mean = acc / nperseg
        for j in range(nperseg):
            buf[i, j] = (x[f, start + j] - mean) * window[j]


@numba.njit(cache=True, nogil=True)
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


def _warm():  # pragma: no cover - convenience for benchmarks
    """Compile the kernels for float32 once (they are cached on disk)."""
    x = np.zeros((1, 8), np.float32)
    buf = np.zeros((1, 4), np.float32)
    segment_fill(x, 0, 1, 1, 4, np.ones(4, np.float32), buf)
    accumulate_power(np.zeros((1, 3), np.complex64), 0, 1, 1, np.zeros((1, 3)))


# --- simulator kernels (SIM) -----------------------------------------------------------------
# synth_speckle_block   speckle-modulated Doppler carrier of ldvsig.simulate, one block
#                       (NumPy twin: ldvsig.simulate._synth_block_numpy, checked in
#                       tests/test_simulate.py)
__all__ += ["synth_speckle_block"]


@numba.njit(cache=True, nogil=True, parallel=True)
def synth_speckle_block(n, m, fs, k, x_c, v_c, phi_c, g_c, field, j0, inv_dx, w_shift, psi0,
                        amp, out):
    """Speckle signal ``amp g Re{a(x) exp(j phase)}`` for ``n`` samples into ``out``.

    The speed is piecewise linear between control points every ``m`` samples
    (``v_c``, m/s), so the displacement since control point ``i`` is
    ``d = v_i tau + (v_{i+1} - v_i) tau^2 / (2 h)`` (``h = m / fs``), the
    position ``x = x_c[i] + d`` (m) and the carrier phase
    ``phi_c[i] + k d + psi0 + w_shift s`` (rad; ``k = 4 pi cos(theta) / lambda``,
    rad/m).  The complex speckle ``field`` (grid step ``1 / inv_dx`` m, first
    point at grid index ``j0``) is interpolated at ``x`` with a Catmull-Rom
    cubic; the gain ``g_c`` is linear between control points.
    """
    h = m / fs
    for s in numba.prange(n):
        i = s // m
        tau = (s - i * m) / fs
        dv = v_c[i + 1] - v_c[i]
        d = v_c[i] * tau + 0.5 * dv * tau * tau / h
        x = x_c[i] + d
        ph = phi_c[i] + k * d + psi0 + w_shift * s
        u = x * inv_dx - j0
        j = int(np.floor(u))
        mu = u - j
        mu2 = mu * mu
        mu3 = mu2 * mu
        w0 = 0.5 * (-mu + 2.0 * mu2 - mu3)
        w1 = 0.5 * (2.0 - 5.0 * mu2 + 3.0 * mu3)
        w2 = 0.5 * (mu + 4.0 * mu2 - 3.0 * mu3)
        w3 = 0.5 * (-mu2 + mu3)
        a = w0 * field[j - 1] + w1 * field[j] + w2 * field[j + 1] + w3 * field[j + 2]
        g = g_c[i] + (g_c[i + 1] - g_c[i]) * tau / h
        out[s] = amp * g * (a.real * np.cos(ph) - a.imag * np.sin(ph))
