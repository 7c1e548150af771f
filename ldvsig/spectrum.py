"""Welch-averaged windowed real FFTs (pyfftw plans made once) and noise floors.

Scalings (names as in scipy.signal.welch and pyfar's ``normalization``):

``"density"`` (default)
    One-sided power spectral density in V^2/Hz:
    ``P_k = c_k |X_k|^2 / (fs sum(w^2))`` averaged over segments, with
    ``c_k = 2`` except at DC and Nyquist (``c_k = 1``).  A white noise of
    variance s^2 reads ``2 s^2 / fs``; a band's power is ``sum(P) df``.
    (Welch, IEEE Trans. Audio Electroacoust. 15(2) 70-73, 1967;
    Heinzel, Ruediger & Schilling, "Spectrum and spectral density estimation
    by the DFT", MPI Hannover 2002, PSD normalisation.)
``"spectrum"``
    One-sided power spectrum in V^2: ``P_k = c_k |X_k|^2 / (sum w)^2``; a
    sinusoid of amplitude A centred on a bin reads ``A^2 / 2`` (Heinzel et al.
    2002, PS normalisation).

Two-sided spectra (``Welch(..., return_onesided=False)``, as scipy.signal.welch's
``return_onesided``): for complex (I/Q) samples, whose positive and negative
frequencies differ, every bin has ``c_k = 1`` and the bins run in ascending
order from ``-fs/2`` to ``fs/2 - fs/nfft`` (fftshifted); a complex white noise
of ``E|x|^2 = s^2`` reads ``s^2 / fs``.

The two differ by the equivalent noise bandwidth,
``ENBW = fs sum(w^2) / (sum w)^2`` (Hz; Harris, Proc. IEEE 66(1) 51-83, 1978,
ENBW definition): ``spectrum = density * ENBW``.
"""

from __future__ import annotations

import functools
import importlib.util
import threading

import numpy as np

from . import _special
from .errors import InputError

# scipy.fft (~0.15 s to import), pyfftw and the numba kernels (:mod:`ldvsig._kernels`,
# numba's import and start-up ~0.5 s) are imported where first used: the pyfftw plans
# in Welch._machine, the kernels in Welch.__call__, scipy.fft in the fallback and
# bandpass_fd.  The gamma functions come from :mod:`ldvsig._special` (importing
# scipy.special costs 0.2-0.4 s).
__all__ = ["Welch", "noise_floor", "band_mask", "bandpass_fd", "median_bias", "get_window",
           "HAVE_PYFFTW", "import_pyfftw", "expected_psd", "trimmed_floor_blocks"]

HAVE_PYFFTW = importlib.util.find_spec("pyfftw") is not None

# pyfftw's package __init__ imports its ``interfaces`` wrappers, which import dask.array
# and scipy.fftpack when installed: about 0.5 s of a 1.4 s start-up, for modules the
# workbench never uses (it calls pyfftw.FFTW and the wisdom functions only)
_PYFFTW_SKIP = ("dask.array", "scipy.fftpack")
_pyfftw_lock = threading.Lock()


def import_pyfftw():
    """``import pyfftw``, without the dask and scipy.fftpack wrappers it would load.

    While pyfftw's package is first imported, ``dask.array`` and ``scipy.fftpack``
    (if not imported already) are hidden, so its optional ``interfaces.dask_fft``
    and ``interfaces.scipy_fftpack`` wrappers are skipped as when those packages
    are absent; both stay importable afterwards.  ``pyfftw.FFTW``, the builders
    and the wisdom functions are unaffected.

    Returns
    -------
    module
        The pyfftw package.
    """
    import sys

    mod = sys.modules.get("pyfftw")
    if mod is not None:
        return mod
    with _pyfftw_lock:
        hidden = [name for name in _PYFFTW_SKIP if name not in sys.modules]
        for name in hidden:
            sys.modules[name] = None  # import of it raises ImportError
        try:
            import pyfftw
        finally:
            for name in hidden:
                if sys.modules.get(name, 0) is None:
                    del sys.modules[name]
    return pyfftw


_BLOCK_BYTES = 1 << 18  # FFT input rows per block: about 256 KiB, stays in L2
# sample types the segment kernel reads directly (no float copy of the input)
_DIRECT_DTYPES = tuple(np.dtype(t) for t in (np.int16, np.int32, np.float32, np.float64))


def get_window(window, n):
    """Periodic (DFT-even) window samples, as ``scipy.signal.get_window(window, n)``.

    Hann (``"hann"``), rectangular (``"boxcar"``) and Tukey (``("tukey", alpha)``)
    are computed with NumPy (importing ``scipy.signal`` costs about a second at
    start-up); other names and tuples are passed to ``scipy.signal.get_window``.

    Parameters
    ----------
    window : str or tuple
        Window name, or (name, parameter).
    n : int
        Number of samples.

    Returns
    -------
    ndarray, shape (n,)
        Window samples (dimensionless).

    Raises
    ------
    InputError
        For a window scipy does not know.
    """
    name, arg = (window[0], window[1:]) if isinstance(window, tuple) else (window, ())
    if name in ("hann", "hanning") and not arg:
        return 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(n) / n)
    if name in ("boxcar", "rect", "rectangular", "ones") and not arg:
        return np.ones(n)
    if name == "tukey" and len(arg) <= 1:
        alpha = float(arg[0]) if arg else 0.5
        if alpha <= 0:
            return np.ones(n)
        if alpha >= 1:
            return get_window("hann", n)
        m = n + 1  # periodic: the symmetric window of n + 1 samples without its last one
        k = np.arange(m)
        width = int(np.floor(alpha * (m - 1) / 2.0))
        w = np.ones(m)
        k1 = k[: width + 1]
        w[: width + 1] = 0.5 * (1 + np.cos(np.pi * (-1 + 2.0 * k1 / alpha / (m - 1))))
        k3 = k[m - width - 1:]
        w[m - width - 1:] = 0.5 * (1 + np.cos(np.pi * (-2.0 / alpha + 1 + 2.0 * k3 / alpha
                                                       / (m - 1))))
        return w[:n]
    import scipy.signal

    try:
        return scipy.signal.get_window(window, n, fftbins=True)
    except (ValueError, TypeError) as e:
        raise InputError(f"unknown window ({e})", field="window", value=window,
                         show_value=False) from None


class Welch:
    """Welch-averaged one-sided PSD of real samples, with FFT plans made once.

    Segments of ``nperseg`` samples hop by ``nperseg - noverlap``; each has its
    mean removed (scipy's ``detrend="constant"``), is windowed, zero padded to
    ``nfft`` and real-FFTed; ``|X|^2`` is averaged over the segments of a frame
    (Welch 1967).  The window multiply and mean removal are fused in one numba
    pass (reading the input in its own type, so int16 ADC counts need no float
    copy) into a preallocated, aligned buffer, transformed in blocks of rows
    small enough to stay in cache by a pyfftw plan made at first use (scipy.fft
    if pyfftw is missing); ``|X|^2`` is accumulated by a second numba pass.

    Parameters
    ----------
    fs : float
        Sample rate, Hz.
    nperseg : int
        Segment length, samples.
    noverlap : int, optional
        Overlap between segments, samples (default ``nperseg // 2``).
    window : str, tuple or array_like, optional
        Window (``scipy.signal.get_window`` name, periodic) or its samples.
    nfft : int, optional
        FFT length >= ``nperseg`` (default ``nperseg``).
    threads : int, optional
        FFTW threads per transform (default 1: parallelise over frames instead).
    dtype : {numpy.float32, numpy.float64}, optional
        Working precision (default float32); the PSD has this dtype.
    scaling : {"density", "spectrum"}, optional
        V^2/Hz or V^2 (see the module docstring).
    planner_effort : str, optional
        FFTW planner flag (default ``"FFTW_ESTIMATE"``: the plan is chosen without
        timing, the same in every process; ``"FFTW_MEASURE"`` / ``"FFTW_PATIENT"``
        time candidate algorithms, whose rounding differs at 1e-7, so two processes
        may differ in the last bits unless ``cached_plan`` is set).
    cached_plan : bool, optional
        Make the plan with :func:`ldvsig.wisdom.cached_plan`: timed with
        ``planner_effort`` once per machine and shape, recorded in the wisdom
        cache, and rebuilt from it by every later process (so they agree to the
        bit).  The pipeline's setting (``ProcessConfig.fft_plan="tuned"``).
    use_pyfftw : bool, optional
        False forces the scipy.fft path.
    return_onesided : bool, optional
        True (default): one-sided PSD of real samples on ``0..fs/2``.  False:
        two-sided PSD on ``-fs/2..fs/2`` (ascending), for complex (I/Q) samples
        whose sign of frequency is the sign of the Doppler shift; real samples
        are accepted too (their spectrum is then symmetric).

    Notes
    -----
    An instance keeps its buffers and plans per thread (``threading.local``),
    so one instance may be shared by threads; it pickles without them (for
    process pools).  Calling it never changes the results of another call.
    """

    def __init__(self, fs, *, nperseg, noverlap=None, window="hann", nfft=None, threads=1,
                 dtype=np.float32, scaling="density", planner_effort="FFTW_ESTIMATE",
                 use_pyfftw=True, return_onesided=True, cached_plan=False):
        fs = float(fs)
        if not np.isfinite(fs) or fs <= 0:
            raise InputError("sample rate must be a positive number of Hz", field="fs",
                             value=fs)
        nperseg = int(nperseg)
        if nperseg < 2:
            raise InputError("nperseg must be at least 2 samples", field="nperseg",
                             value=nperseg)
        noverlap = nperseg // 2 if noverlap is None else int(noverlap)
        if not 0 <= noverlap < nperseg:
            raise InputError(f"noverlap must be in [0, nperseg={nperseg})", field="noverlap",
                             value=noverlap)
        nfft = nperseg if nfft is None else int(nfft)
        if nfft < nperseg:
            raise InputError(f"nfft must be >= nperseg={nperseg}", field="nfft", value=nfft)
        dtype = np.dtype(dtype)
        if dtype not in (np.dtype(np.float32), np.dtype(np.float64)):
            raise InputError("dtype must be float32 or float64", field="dtype", value=str(dtype))
        if scaling not in ("density", "spectrum"):
            raise InputError("scaling must be 'density' or 'spectrum'", field="scaling",
                             value=scaling)
        if isinstance(window, (str, tuple)):
            win = get_window(window, nperseg)
        else:
            win = np.asarray(window, dtype=float)
            if win.shape != (nperseg,):
                raise InputError(f"window must have nperseg={nperseg} samples",
                                 field="window", value=win.shape)
        self.fs = fs
        self.nperseg = nperseg
        self.noverlap = noverlap
        self.step = nperseg - noverlap
        self.nfft = nfft
        self.nbins = nfft // 2 + 1
        self.threads = int(threads)
        self.dtype = dtype
        self.scaling = scaling
        self.planner_effort = planner_effort
        self.cached_plan = bool(cached_plan)
        self.use_pyfftw = bool(use_pyfftw) and HAVE_PYFFTW
        self.window_name = window if isinstance(window, (str, tuple)) else "custom"
        self.window = win.astype(dtype)
        self._win64 = win
        s1, s2 = win.sum(), (win ** 2).sum()
        self.onesided = bool(return_onesided)
        norm = fs * s2 if scaling == "density" else s1 ** 2
        if self.onesided:
            self.freqs_hz = np.fft.rfftfreq(nfft, 1.0 / fs)
            one_sided = np.full(self.nbins, 2.0)
            one_sided[0] = 1.0
            if nfft % 2 == 0:
                one_sided[-1] = 1.0
            self._scale = one_sided / norm
        else:  # two-sided, ascending: -fs/2 .. fs/2 - df
            self.nbins = nfft
            self.freqs_hz = np.fft.fftshift(np.fft.fftfreq(nfft, 1.0 / fs))
            self._scale = np.full(nfft, 1.0 / norm)
        self.enbw_hz = float(fs * s2 / s1 ** 2)
        self._block_rows = max(1, _BLOCK_BYTES // (nfft * dtype.itemsize))
        self._local = threading.local()

    # ------------------------------------------------------------------ info
    @property
    def df_hz(self):
        """Bin spacing fs / nfft, Hz."""
        return self.fs / self.nfft

    def n_averages(self, n):
        """Number of segments averaged for a frame of ``n`` samples."""
        n = int(n)
        if n < self.nperseg:
            return 0
        return 1 + (n - self.nperseg) // self.step

    def dof(self, n):
        """Equivalent degrees of freedom of the averaged PSD for ``n`` samples.

        ``nu = 2 K / (1 + 2 sum_{m=1}^{K-1} (1 - m/K) rho(m)^2)`` with
        ``rho(m) = sum_t w_t w_{t+mS} / sum_t w_t^2`` the window's overlap
        correlation at hop ``S`` (Welch 1967; Percival & Walden,
        "Spectral Analysis for Physical Applications", CUP 1993, WOSA
        equivalent degrees of freedom).
        Each bin (away from DC and Nyquist) is then ``S chi2(nu) / nu``, i.e.
        gamma with shape ``nu / 2`` -- the ``n_averages`` the estimators want.
        """
        k = self.n_averages(n)
        if k == 0:
            return 0.0
        w = self._win64
        s2 = (w ** 2).sum()
        total = 0.0
        for m in range(1, k):
            lag = m * self.step
            if lag >= self.nperseg:
                break
            rho = (w[:-lag] * w[lag:]).sum() / s2
            total += (1.0 - m / k) * rho ** 2
        return 2.0 * k / (1.0 + 2.0 * total)

    @property
    def bin_correlation(self):
        """Sum over lags l of the correlation of |X_k|^2 and |X_{k+l}|^2 (white noise).

        ``sum_l |sum_n w_n^2 e^{-2 pi j l n / nfft}|^2 / (sum w^2)^2
        = nfft sum(w^4) / (sum w^2)^2`` (Parseval); 35/18 for Hann with
        ``nfft = nperseg``, 1 for a rectangular window.  A smooth linear
        functional of the PSD has its naive (independent-bin) variance
        multiplied by this factor (Parseval on the window's squared spectrum).
        """
        w = self._win64
        return float(self.nfft * (w ** 4).sum() / (w ** 2).sum() ** 2)

    @property
    def kernel_var_hz2(self):
        """Second central moment of the window's spectral kernel |W(f)|^2, Hz^2.

        A line of variance s^2 reads ``s^2 + kernel_var_hz2`` in the PSD
        (convolution adds variances).  Computed as
        ``(fs / 2 pi)^2 sum(w'_n^2) / sum(w_n^2)`` with ``w'`` the window's
        derivative from its spectrum (Hann: ``1 / (3 T^2)``, T = nperseg / fs).
        """
        w = self._win64
        n = len(w)
        wf = np.fft.fft(w)
        nu = np.fft.fftfreq(n)  # cycles per sample
        num = (np.abs(wf) ** 2 * nu ** 2).sum()
        den = (np.abs(wf) ** 2).sum()
        return float(num / den * self.fs ** 2)

    @property
    def spectral_kernel(self):
        """The window's spectral kernel, :class:`ldvsig.estimators.SpectralKernel` (cached)."""
        kern = self.__dict__.get("_spectral_kernel")
        if kern is None:
            from .estimators import spectral_kernel

            kern = spectral_kernel(self._win64, self.nfft)
            self._spectral_kernel = kern  # a pure function of the window: a cache
        return kern

    def line_kwargs(self, n):
        """Keyword arguments for :func:`ldvsig.estimators.estimate_line` for ``n`` samples."""
        return {"n_averages": self.dof(n) / 2.0, "bin_correlation": self.bin_correlation,
                "kernel_var_hz2": self.kernel_var_hz2, "kernel": self.spectral_kernel}

    # ------------------------------------------------------------- buffers
    def __getstate__(self):
        state = self.__dict__.copy()
        state.pop("_local", None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._local = threading.local()

    def _machine(self):
        loc = self._local
        m = getattr(loc, "machine", None)
        if m is None:
            rows, nfft = self._block_rows, self.nfft
            cdtype = np.complex64 if self.dtype == np.float32 else np.complex128
            if self.use_pyfftw:
                pyfftw = import_pyfftw()
                inbuf = pyfftw.empty_aligned((rows, nfft), dtype=self.dtype)
                outbuf = pyfftw.empty_aligned((rows, self.nbins), dtype=cdtype)
                def build(flags):
                    return pyfftw.FFTW(inbuf, outbuf, axes=(-1,), direction="FFTW_FORWARD",
                                       flags=tuple(flags) + ("FFTW_DESTROY_INPUT",),
                                       threads=self.threads)

                if self.cached_plan and self.planner_effort != "FFTW_ESTIMATE":
                    from .wisdom import cached_plan

                    plan = cached_plan(build, effort=self.planner_effort)
                else:
                    plan = build((self.planner_effort,))
                inbuf[...] = 0
            else:
                inbuf = np.zeros((rows, nfft), dtype=self.dtype)
                outbuf = np.empty((rows, self.nbins), dtype=cdtype)
                plan = None
            m = (inbuf, outbuf, plan)
            loc.machine = m
        return m

    # ---------------------------------------------------------------- call
    def __call__(self, x):
        """Welch PSD of ``x`` along its last axis.

        Samples of type int16, int32, float32 or float64 are read as they are
        by the segment kernel, which converts them while it removes the mean and
        applies the window: ADC counts need no float copy (a full extra pass
        over the samples, about as costly as the FFTs at 20 MS/s).  Other real
        types are converted to :attr:`dtype` first.

        Parameters
        ----------
        x : array_like, shape (..., n)
            Samples (V, or ADC counts), ``n >= nperseg``; non-finite samples give
            NaN PSDs.

        Returns
        -------
        psd : ndarray, shape (..., nfft // 2 + 1), ``self.dtype``
            One-sided PSD (V^2/Hz for ``scaling="density"``, V^2 for
            ``"spectrum"``; counts^2/Hz or counts^2 for counts) at
            :attr:`freqs_hz`.
        """
        x = np.asarray(x)
        if x.ndim == 0:
            raise InputError("samples must have at least one axis", field="x", value=x)
        n = x.shape[-1]
        if n < self.nperseg:
            raise InputError(f"need at least nperseg={self.nperseg} samples per frame",
                             field="x", value=n)
        lead = x.shape[:-1]
        if not self.onesided:
            return self._twosided(x, n, lead)
        if x.dtype.kind not in "iuf":
            hint = (" for a one-sided spectrum (complex I/Q samples need "
                    "return_onesided=False)" if x.dtype.kind == "c" else "")
            raise InputError(f"samples must be real numbers{hint}", field="x",
                             value=str(x.dtype))
        x2 = x.reshape(-1, n)
        x2 = np.ascontiguousarray(x2, dtype=x2.dtype if x2.dtype in _DIRECT_DTYPES
                                  else self.dtype)
        nframes = x2.shape[0]
        nseg = self.n_averages(n)
        acc = np.zeros((nframes, self.nbins))
        inbuf, outbuf, plan = self._machine()
        from . import _kernels

        rows = self._block_rows
        total = nframes * nseg
        for r0 in range(0, total, rows):
            nr = min(rows, total - r0)
            _kernels.segment_fill(x2, r0, nr, nseg, self.step, self.window, inbuf)
            if plan is not None:
                plan.execute()
            else:
                import scipy.fft

                outbuf[:nr] = scipy.fft.rfft(inbuf[:nr], axis=-1, workers=self.threads)
            _kernels.accumulate_power(outbuf, r0, nr, nseg, acc)
        acc *= self._scale / nseg
        return acc.astype(self.dtype, copy=False).reshape(lead + (self.nbins,))

    def _twosided(self, x, n, lead):
        """Two-sided Welch PSD (complex FFT, ascending bins) of real or complex ``x``.

        Same segmentation, per-segment mean removal and window as the one-sided
        path, with NumPy segment views and ``scipy.fft.fft`` in blocks of about
        ``_BLOCK_BYTES`` of segments.
        """
        import scipy.fft

        if x.dtype.kind not in "iufc":
            raise InputError("samples must be real or complex numbers", field="x",
                             value=str(x.dtype))
        cdtype = np.complex64 if self.dtype == np.float32 else np.complex128
        x2 = x.reshape(-1, n)
        nframes = x2.shape[0]
        nseg = self.n_averages(n)
        acc = np.zeros((nframes, self.nfft))
        rows_per_block = max(1, self._block_rows // max(nseg, 1))
        for f0 in range(0, nframes, rows_per_block):
            blk = np.asarray(x2[f0:f0 + rows_per_block], dtype=cdtype)
            seg = np.lib.stride_tricks.sliding_window_view(blk, self.nperseg, axis=-1)
            seg = seg[:, ::self.step][:, :nseg]
            seg = (seg - seg.mean(axis=-1, keepdims=True)) * self.window
            spec = scipy.fft.fft(seg, n=self.nfft, axis=-1, workers=self.threads)
            acc[f0:f0 + len(blk)] = (spec.real ** 2 + spec.imag ** 2).sum(axis=1)
        acc *= self._scale / nseg
        acc = np.fft.fftshift(acc, axes=-1)
        return acc.astype(self.dtype, copy=False).reshape(lead + (self.nbins,))


def expected_psd(welch, f_hz, weights, *, line_power, noise_density=0.0, oversample=32):
    """Expected Welch PSD of a stationary line of given spectrum in white noise, V^2/Hz.

    For a stationary process of one-sided spectrum ``S``, the expected
    periodogram of a windowed segment is ``S`` convolved with the window's spectral
    kernel: ``E[P_k] = int S(f) |W(f_k - f)|^2 df / (fs sum w^2)``, ``W`` the DTFT of
    the window (Percival & Walden 1993, ch. 6, the expected value of a direct
    spectral estimator; Welch 1967); overlap and averaging do not change it.
    ``|W|^2`` is taken from a zero-padded FFT of the window (``oversample`` times
    ``nfft``), the line as point masses on that grid (a smooth line sampled there
    keeps its moments); the negative-frequency image is left out (lines far above
    the kernel's width from 0 Hz).

    Parameters
    ----------
    welch : Welch
        The estimator whose expectation is wanted (window, nfft, fs, scaling "density").
    f_hz : array_like, shape (m,)
        Frequencies of the line's samples, Hz (rounded to the grid ``fs / (nfft
        oversample)``).
    weights : array_like, shape (m,)
        The line's power fractions at ``f_hz`` (normalised to sum 1 here).
    line_power : float
        Line power, V^2.
    noise_density : float
        White one-sided noise density added, V^2/Hz.
    oversample : int
        Kernel grid refinement.

    Returns
    -------
    ndarray, shape (nbins,)
        Expected PSD at :attr:`Welch.freqs_hz`, V^2/Hz (float64).
    """
    if welch.scaling != "density":
        raise InputError("expected_psd needs a density-scaled Welch", field="scaling",
                         value=welch.scaling)
    over = int(oversample)
    win = welch._win64
    nfine = welch.nfft * over
    kern = getattr(welch, "_kern_cache", None)
    if kern is None or kern.size != nfine:
        kern = np.abs(np.fft.fft(win, nfine)) ** 2
        welch._kern_cache = kern
    p = np.asarray(weights, dtype=float)
    p = p / p.sum()
    j = np.rint(np.asarray(f_hz, dtype=float) / (welch.fs / nfine)).astype(np.int64)
    out = np.full(welch.nbins, float(noise_density))
    reach = 64 + (welch.nfft // max(welch.nperseg, 1)) * 64  # kernel tails kept, bins
    lo = max(int(j.min() // over) - reach, 0)
    hi = min(int(j.max() // over) + reach, welch.nbins)
    k = np.arange(lo, hi)
    idx = (k[:, None] * over - j[None, :]) % nfine
    # E|X_k|^2 = (P / 2) sum_j p_j |W(f_k - f_j)|^2 for a real line of power P (its image
    # at -f holds the other half); the PSD scale turns it into V^2/Hz
    out[lo:hi] += float(line_power) * welch._scale[lo:hi] / 2.0 * (kern[idx] @ p)
    return out


def band_mask(freqs_hz, lo_hz=None, hi_hz=None):
    """Boolean mask of the bins with ``lo_hz <= f <= hi_hz`` (None: unbounded).

    Parameters
    ----------
    freqs_hz : array_like, shape (nbins,)
        Bin frequencies, Hz.
    lo_hz, hi_hz : float or None
        Band edges, Hz.
    """
    f = np.asarray(freqs_hz, dtype=float)
    m = np.ones(f.shape, dtype=bool)
    if lo_hz is not None:
        m &= f >= lo_hz
    if hi_hz is not None:
        m &= f <= hi_hz
    return m


def bandpass_fd(x, fs, lo_hz, hi_hz, *, taper_hz=None):
    """Zero-phase band-pass in the frequency domain (one real FFT pair).

    The gain is 1 inside ``[lo_hz, hi_hz]``, 0 outside ``[lo_hz - taper_hz,
    hi_hz + taper_hz]``, raised-cosine between; DC is always removed.

    Parameters
    ----------
    x : array_like, shape (..., n)
        Samples, V.
    fs : float
        Sample rate, Hz.
    lo_hz, hi_hz : float
        Pass band, Hz.
    taper_hz : float, optional
        Transition width, Hz (default ``0.02 * (hi_hz - lo_hz)``).

    Returns
    -------
    ndarray, shape (..., n)
        Filtered samples (float32 for float32 input, else float64), V.
    """
    x = np.asarray(x)
    if not 0 <= lo_hz < hi_hz:
        raise InputError("band must satisfy 0 <= lo < hi", field="band", value=(lo_hz, hi_hz))
    n = x.shape[-1]
    f = np.fft.rfftfreq(n, 1.0 / fs)
    taper = 0.02 * (hi_hz - lo_hz) if taper_hz is None else float(taper_hz)
    g = np.zeros_like(f)
    g[(f >= lo_hz) & (f <= hi_hz)] = 1.0
    if taper > 0:
        lo_t = (f < lo_hz) & (f > lo_hz - taper)
        g[lo_t] = 0.5 * (1 + np.cos(np.pi * (lo_hz - f[lo_t]) / taper))
        hi_t = (f > hi_hz) & (f < hi_hz + taper)
        g[hi_t] = 0.5 * (1 + np.cos(np.pi * (f[hi_t] - hi_hz) / taper))
    g[0] = 0.0
    import scipy.fft

    out = scipy.fft.irfft(scipy.fft.rfft(x, axis=-1) * g, n=n, axis=-1)
    return out.astype(np.float32) if x.dtype == np.float32 else out


def median_bias(n_averages):
    """Median / mean of a K-average periodogram bin: ``gammaincinv(K, 1/2) / K``.

    A bin of a K-average periodogram is ``S chi2(2K) / 2K`` = gamma(shape K,
    scale S/K); its median is ``S gammaincinv(K, 0.5) / K`` -- ``ln 2 = 0.693``
    for K = 1 and about ``1 - 1/(3K)`` for large K (Choi, Proc. AMS 121, 1994;
    cf. Allen et al., "FINDCHIRP", Phys. Rev. D 85, 122006, 2012, for the
    same correction of median PSD estimates).  Non-integer K (the equivalent
    K = dof / 2 of overlapped segments) is allowed.  ``None`` or inf -> 1.
    """
    if n_averages is None:
        return 1.0
    k = np.asarray(n_averages, dtype=float)
    finite = np.isfinite(k)
    kk = np.where(finite, k, 1.0)
    with np.errstate(invalid="ignore"):
        inv = np.vectorize(_special.gammaincinv, otypes=[float])(kk, 0.5)
        out = np.where(finite, inv / kk, 1.0)
    return float(out) if out.ndim == 0 else out


@functools.lru_cache(maxsize=64)
def _trim_constants(k, clip, no_k):
    """Clip level, truncated-gamma mean ratio and median bias of :func:`_trimmed_floor`
    (cached: the special functions cost more than the floor of one small block)."""
    if clip is None:
        clip = _special.gammaincinv(k, 0.999) / k
    frac = _special.gammainc(k + 1, clip * k) / _special.gammainc(k, clip * k)
    return float(clip), float(frac), median_bias(None if no_k else k)


def _trimmed_floor(sel, *, n_averages=None, clip=None):
    """The ``"trimmed"`` floor of :func:`noise_floor` over the last axis of ``sel``.

    Median start (gamma median bias removed), then twice: the mean of the bins at
    most ``clip`` times the level, divided by ``P(K+1, c K) / P(K, c K)`` (the
    mean of a gamma(K, 1/K) variable truncated at c, P the regularised lower
    incomplete gamma function).
    """
    k = 1e6 if n_averages is None or not np.isfinite(n_averages) else float(n_averages)
    clip, frac, bias = _trim_constants(k, None if clip is None else float(clip),
                                       n_averages is None or not np.isfinite(n_averages))
    med = np.median(sel, axis=-1) / bias
    est = med
    for _ in range(2):  # re-clip about the improved level
        keep = sel <= clip * est[..., None]
        cnt = keep.sum(axis=-1)
        mean_kept = np.where(keep, sel, 0.0).sum(axis=-1) / np.maximum(cnt, 1)
        est = np.where(cnt > 0, mean_kept / frac, med)
    return est


def _band_select(psd, band, freqs_hz):
    nb = psd.shape[-1]
    if band is None:
        m = np.ones(nb, dtype=bool)
        m[0] = False  # DC (removed per segment)
        m[-1] = False  # Nyquist (half the dof)
        return m
    if isinstance(band, slice):
        m = np.zeros(nb, dtype=bool)
        m[band] = True
        return m
    b = np.asarray(band)
    if b.dtype == bool:
        if b.shape != (nb,):
            raise InputError(f"band mask must have {nb} bins", field="band", value=b.shape)
        return b
    if b.shape == (2,):
        if freqs_hz is None:
            raise InputError("a (lo, hi) band in Hz needs freqs_hz", field="band",
                             value=tuple(b))
        return band_mask(freqs_hz, b[0], b[1])
    raise InputError("band must be None, a slice, a bool mask or (lo_hz, hi_hz)",
                     field="band", value=band)


def noise_floor(psd, *, band=None, method="median", n_averages=None, freqs_hz=None,
                clip=None):
    """Robust noise-floor level of each PSD frame (same units as ``psd``).

    Parameters
    ----------
    psd : array_like, shape (..., nbins)
        Averaged periodograms (e.g. from :class:`Welch`).
    band : None, slice, bool mask (nbins,) or (lo_hz, hi_hz), optional
        Bins to use (default: all but DC and Nyquist); a (lo, hi) pair needs
        ``freqs_hz``.
    method : {"median", "trimmed", "mean"}
        ``"median"``: median over the band divided by the gamma median bias
        :func:`median_bias` (robust to a line covering a few % of the band).
        ``"trimmed"``: mean of the bins below ``clip`` times the median floor
        (default clip: the gamma(K) 99.9 % quantile), corrected by the ratio
        of the truncated to the full gamma mean,
        ``P(K+1, c K) / P(K, c K)`` with P the regularised lower incomplete
        gamma function -- excludes the line, lower variance than the median.
        ``"mean"``: plain mean (unbiased on pure noise only).
    n_averages : float, optional
        Equivalent number of averages K (``Welch.dof(n) / 2``); None means K
        large (no bias correction, wrong by ~1/(3K)).
    freqs_hz : array_like, optional
        Bin frequencies, Hz (needed for a band in Hz).
    clip : float, optional
        Threshold of ``"trimmed"`` as a multiple of the floor.

    Returns
    -------
    floor : ndarray, shape (...)
        Mean noise level per bin in the band (V^2/Hz for a density PSD).
    """
    p = np.asarray(psd)
    if p.ndim == 0:
        raise InputError("psd must have a bins axis", field="psd", value=p)
    m = _band_select(p, band, freqs_hz)
    if not m.any():
        raise InputError("noise-floor band holds no bins", field="band", value=band)
    sel = p[..., m].astype(np.float64)
    if method == "mean":
        return sel.mean(axis=-1)
    if method == "median":
        return np.median(sel, axis=-1) / median_bias(n_averages)
    if method == "trimmed":
        return _trimmed_floor(sel, n_averages=n_averages, clip=clip)
    raise InputError("method must be 'median', 'trimmed' or 'mean'", field="method",
                     value=method)


def trimmed_floor_blocks(psd, blocks, *, n_averages=None):
    """The ``"trimmed"`` noise floor (:func:`noise_floor`) of many bin blocks at once.

    Same estimator as ``noise_floor(psd[:, idx], method="trimmed")`` for every
    block's bin indices ``idx`` (gamma-median start, then twice the clipped mean
    over the truncated-gamma mean ratio), for all blocks and frames in one pass of
    the kernel :func:`ldvsig._kernels.trimmed_block_floors`: each block is sorted
    and padded with +inf to the widest block's length (so a block's median is read
    at its own middle positions and the padding never passes the clip), as the
    vectorised NumPy formulation of the estimator (:func:`_trimmed_floor_padded`)
    would, and equals it bit for bit; blocks of similar length are sorted together,
    padded to their own longest.  Equal to the per-block estimator to rounding (its
    sums run over the padded length).

    Parameters
    ----------
    psd : ndarray, shape (nframes, nbins)
        Averaged periodograms, V^2/Hz (float32 or float64; computed in this
        precision, as the per-block estimator would).
    blocks : sequence of int arrays
        Bin indices of each block (at least one each).
    n_averages : float, optional
        Equivalent number of averages K.

    Returns
    -------
    ndarray, shape (nframes, nblocks)
        Floor level of each block per frame, V^2/Hz.
    """
    p = np.asarray(psd)
    nfr, nb = p.shape
    counts = np.array([len(b) for b in blocks], dtype=np.int64)
    if counts.size == 0 or counts.min() < 1:
        raise InputError("every block needs at least one bin", field="blocks",
                         value=counts.tolist())
    no_k = n_averages is None or not np.isfinite(n_averages)
    k = 1e6 if no_k else float(n_averages)
    clip, frac, bias = _trim_constants(k, None, no_k)   # (cached per K)
    if nfr == 1 or p.dtype not in (np.float32, np.float64):
        return _trimmed_floor_padded(p, blocks, counts, clip, frac, bias)
    from . import _kernels

    # blocks of similar length sorted together (padding to each group's longest,
    # not the band's); the sums run over a sorted prefix, so the padding never
    # enters them
    order = np.argsort(counts, kind="stable")
    consts = np.array([2.0, bias, clip, 0.0], dtype=p.dtype)
    out = np.empty((nfr, counts.size))
    p_inf = np.concatenate([p, np.full((nfr, 1), np.inf, dtype=p.dtype)], axis=1)
    g0 = 0
    while g0 < order.size:
        g1 = g0 + 1
        while g1 < order.size and counts[order[g1]] <= 1.25 * counts[order[g0]] + 4:
            g1 += 1
        grp = order[g0:g1]
        width = int(counts[grp].max())
        idx = np.full((grp.size, width), nb, dtype=np.int64)  # nb: the inf pad
        for i, j in enumerate(grp):
            idx[i, :counts[j]] = blocks[j]
        g = np.sort(p_inf[:, idx], axis=-1)             # (nframes, ngroup, width)
        res = np.empty((nfr, grp.size))
        _kernels.trimmed_sorted_floors(g, counts[grp], consts, clip, frac, res)
        out[:, grp] = res
        g0 = g1
    return out


def _trimmed_floor_padded(p, blocks, counts, clip, frac, bias):
    """:func:`trimmed_floor_blocks` in NumPy: all blocks padded to the longest, sorted."""
    nfr, nb = p.shape
    idx = np.full((counts.size, int(counts.max())), nb, dtype=np.int64)  # nb: the inf pad
    for i, b in enumerate(blocks):
        idx[i, :counts[i]] = b
    padded = np.concatenate([p, np.full((nfr, 1), np.inf, dtype=p.dtype)], axis=1)
    g = np.sort(padded[:, idx], axis=-1)                   # (nframes, nblocks, width)
    rows = np.arange(counts.size)
    # np.median's middle: the mean of the two middle values (one, for an odd count)
    med = (g[:, rows, (counts - 1) // 2] + g[:, rows, counts // 2]) / 2
    med = med / bias
    est = med
    for _ in range(2):  # re-clip about the improved level
        keep = g <= clip * est[..., None]
        cnt = keep.sum(axis=-1)
        mean_kept = np.where(keep, g, 0.0).sum(axis=-1) / np.maximum(cnt, 1)
        est = np.where(cnt > 0, mean_kept / frac, med)
    return est
