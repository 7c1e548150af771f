"""Welch PSD (against scipy.signal.welch), its kernels, statistics and noise floors."""

import pickle
import threading

import numpy as np
import pytest
import scipy.signal
import scipy.stats

from ldvsig import _kernels
from ldvsig.errors import InputError
from ldvsig.spectrum import Welch, band_mask, bandpass_fd, median_bias, noise_floor


@pytest.mark.parametrize("use_pyfftw", [True, False])
@pytest.mark.parametrize(("nperseg", "noverlap", "nfft", "window", "n"), [
    (256, None, None, "hann", 5000),
    (200, 50, 256, "hamming", 4321),
    (128, 0, 129, ("tukey", 0.25), 1000),
])
def test_welch_equals_scipy(use_pyfftw, nperseg, noverlap, nfft, window, n):
    rng = np.random.default_rng(0)
    x = (rng.standard_normal((2, 3, n)) + 0.5).astype(np.float32)
    fs = 1.25e6
    w = Welch(fs, nperseg=nperseg, noverlap=noverlap, nfft=nfft, window=window,
              use_pyfftw=use_pyfftw)
    p = w(x)
    f, ps = scipy.signal.welch(x.astype(np.float64), fs, window=window, nperseg=nperseg,
                               noverlap=noverlap, nfft=nfft)
    assert p.shape == ps.shape and p.dtype == np.float32
    np.testing.assert_allclose(w.freqs_hz, f, rtol=1e-12)
    np.testing.assert_allclose(p, ps, rtol=2e-4, atol=1e-6 * ps.max())
    assert w.n_averages(n) == 1 + (n - nperseg) // w.step


@pytest.mark.parametrize("dtype", [np.int16, np.int32, np.float64, np.uint8])
def test_welch_takes_counts_and_other_dtypes_without_a_float_copy(dtype):
    # int16 ADC counts (and int32, float64) go straight to the segment kernel; other
    # real types are converted first: all equal scipy on the same values
    rng = np.random.default_rng(7)
    x = rng.integers(0 if dtype == np.uint8 else -3000, 250 if dtype == np.uint8 else 3000,
                     size=(2, 6000)).astype(dtype)
    w = Welch(2e6, nperseg=512, window=("tukey", 0.25), noverlap=64)
    _, ps = scipy.signal.welch(x.astype(np.float64), 2e6, window=("tukey", 0.25), nperseg=512,
                               noverlap=64)
    p = w(x)
    assert p.dtype == np.float32
    np.testing.assert_allclose(p, ps, rtol=2e-4, atol=1e-6 * ps.max())
    with pytest.raises(InputError, match="real numbers"):
        w(x.astype(np.complex64))


def test_welch_float64_and_spectrum_scaling():
    rng = np.random.default_rng(1)
    x = rng.standard_normal(3000)
    w = Welch(1000.0, nperseg=300, dtype=np.float64, scaling="spectrum", window="blackman")
    _, ps = scipy.signal.welch(x, 1000.0, window="blackman", nperseg=300, scaling="spectrum")
    p = w(x)
    assert p.dtype == np.float64
    np.testing.assert_allclose(p, ps, rtol=1e-10)
    # a sinusoid centred on a bin reads A^2/2 in "spectrum" scaling (Heinzel et al. eq. 23)
    t = np.arange(3000) / 1000.0
    fk = w.freqs_hz[40]
    p = w(2.0 * np.sin(2 * np.pi * fk * t))
    assert p[40] == pytest.approx(2.0, rel=1e-6)


def test_welch_threads_and_pickle_give_same_result():
    rng = np.random.default_rng(2)
    x = rng.standard_normal((4, 20000)).astype(np.float32)
    w = Welch(1e6, nperseg=512)
    ref = w(x)
    out = {}

    def run(i):
        out[i] = w(x[i])

    ts = [threading.Thread(target=run, args=(i,)) for i in range(4)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    for i in range(4):
        np.testing.assert_array_equal(out[i], ref[i])
    w2 = pickle.loads(pickle.dumps(w))
    np.testing.assert_array_equal(w2(x), ref)


def test_welch_int16_strided_and_nan_input():
    rng = np.random.default_rng(8)
    counts = rng.integers(-2000, 2000, size=(3, 6000)).astype(np.int16)
    w = Welch(1e6, nperseg=256)
    ref = w(counts.astype(np.float32))
    np.testing.assert_array_equal(w(counts), ref)
    np.testing.assert_array_equal(w(np.asfortranarray(counts)[::-1][::-1]), ref)
    bad = counts.astype(np.float32)
    bad[1, 100] = np.nan
    p = w(bad)
    assert np.isnan(p[1]).all() and np.isfinite(p[[0, 2]]).all()


def test_white_noise_level_enbw_and_dof():
    rng = np.random.default_rng(3)
    fs, s = 2.0e6, 0.3
    x = (s * rng.standard_normal((40, 8192))).astype(np.float32)
    w = Welch(fs, nperseg=256)
    p = w(x)
    # one-sided density of white noise: 2 s^2 / fs
    assert p[:, 1:-1].mean() == pytest.approx(2 * s * s / fs, rel=0.01)
    assert w.enbw_hz == pytest.approx(1.5 * fs / 256)  # Hann: 1.5 bins (Harris 1978)
    assert w.bin_correlation == pytest.approx(35 / 18)
    assert w.kernel_var_hz2 == pytest.approx((fs / 256) ** 2 / 3, rel=1e-6)
    # dof: the variance of a bin is 2 S^2 / nu (Percival & Walden eq. 292b)
    nu = w.dof(8192)
    k = w.n_averages(8192)
    assert k < nu < 2 * k
    rel_var = np.var(p[:, 5:-5] / (2 * s * s / fs))
    assert rel_var == pytest.approx(2 / nu, rel=0.08)
    # no overlap: nu = 2 K exactly
    assert Welch(fs, nperseg=256, noverlap=0).dof(8192) == pytest.approx(64.0)


def test_kernels_equal_numpy():
    rng = np.random.default_rng(4)
    x = rng.standard_normal((3, 1000)).astype(np.float32)
    nperseg, step, nfft = 128, 100, 160
    nseg = 1 + (1000 - nperseg) // step
    win = scipy.signal.get_window("hann", nperseg).astype(np.float32)
    buf = np.full((7, nfft), 9.0, np.float32)
    _kernels.segment_fill(x, 5, 7, nseg, step, win, buf)
    for i in range(7):
        r = 5 + i
        f, s = divmod(r, nseg)
        seg = x[f, s * step:s * step + nperseg].astype(np.float64)
        np.testing.assert_allclose(buf[i, :nperseg], (seg - seg.mean()) * win, atol=2e-6)
        assert np.all(buf[i, nperseg:] == 9.0)
    spec = (rng.standard_normal((7, 81)) + 1j * rng.standard_normal((7, 81))).astype(
        np.complex64)
    out = np.zeros((3, 81))
    _kernels.accumulate_power(spec, 5, 7, nseg, out)
    ref = np.zeros((3, 81))
    for i in range(7):
        ref[(5 + i) // nseg] += np.abs(spec[i].astype(np.complex128)) ** 2
    np.testing.assert_allclose(out, ref, rtol=1e-6)


@pytest.mark.parametrize("k", [1, 3, 50, 200.5])
def test_median_bias_is_gamma_median(k):
    rng = np.random.default_rng(5)
    g = rng.gamma(k, 1.0 / k, size=200_000)
    assert median_bias(k) == pytest.approx(np.median(g), rel=0.01)
    assert median_bias(1) == pytest.approx(np.log(2))


@pytest.mark.parametrize("method", ["median", "trimmed", "mean"])
def test_noise_floor_unbiased_on_white_noise(method):
    rng = np.random.default_rng(6)
    fs, s = 1.0e6, 1.0
    x = (s * rng.standard_normal((60, 4096))).astype(np.float32)
    w = Welch(fs, nperseg=128, noverlap=0)  # K = 32 independent averages
    fl = noise_floor(w(x), method=method, n_averages=w.dof(4096) / 2)
    assert fl.shape == (60,)
    assert fl.mean() == pytest.approx(2 * s * s / fs, rel=0.01)
    # without the median correction, the median is low by median_bias(32)
    if method == "median":
        raw = noise_floor(w(x), method="median")
        assert raw.mean() / fl.mean() == pytest.approx(median_bias(32), rel=1e-9)


def test_noise_floor_robust_to_a_line():
    rng = np.random.default_rng(7)
    fs = 1.0e6
    t = np.arange(8192) / fs
    x = rng.standard_normal((20, 8192)) + 3 * np.sin(2 * np.pi * 1.2e5 * t)
    w = Welch(fs, nperseg=256)
    p = w(x)
    k = w.dof(8192) / 2
    for method in ("median", "trimmed"):
        fl = noise_floor(p, method=method, n_averages=k)
        assert fl.mean() == pytest.approx(2 / fs, rel=0.03)
    assert noise_floor(p, method="mean").mean() > 1.5 * 2 / fs
    fl = noise_floor(p, band=(2e5, 4e5), freqs_hz=w.freqs_hz, n_averages=k)
    assert fl.mean() == pytest.approx(2 / fs, rel=0.03)


def test_band_helpers():
    f = np.arange(11) * 10.0
    assert band_mask(f, 20, 50).sum() == 4
    fs = 1000.0
    t = np.arange(2000) / fs
    x = np.sin(2 * np.pi * 50 * t) + np.sin(2 * np.pi * 200 * t) + 1.0
    y = bandpass_fd(x, fs, 150, 250)
    np.testing.assert_allclose(y, np.sin(2 * np.pi * 200 * t), atol=1e-9)


def test_bad_input():
    with pytest.raises(InputError, match="nperseg"):
        Welch(1e6, nperseg=1)
    with pytest.raises(InputError, match="noverlap"):
        Welch(1e6, nperseg=64, noverlap=64)
    with pytest.raises(InputError, match="sample rate"):
        Welch(-1, nperseg=64)
    with pytest.raises(InputError, match="nperseg=64"):
        Welch(1e6, nperseg=64)(np.zeros(10))
    with pytest.raises(InputError, match="method"):
        noise_floor(np.ones(10), method="mode")
    with pytest.raises(InputError, match="freqs_hz"):
        noise_floor(np.ones(10), band=(1, 2))


# --- ldvsig._special: the gamma and error functions that replace scipy.special -----------
@pytest.mark.parametrize("a", [0.5, 1.0, 2.5, 9.99, 10.0, 37.3, 97.1, 183.8393487109905,
                               367.2, 1e3, 1e4, 1e6])
def test_special_gamma_equals_scipy(a):
    import scipy.special

    from ldvsig import _special

    # (scipy's own error reaches 2e-10 in P and 1.4e-9 in x at a = 1e6, p = 1e-6:
    # mpmath gives our values there)
    tol = 2e-9 if a >= 1e6 else 2e-14
    for p in (1e-6, 0.01, 0.3, 0.5, 0.9, 0.999):
        x = _special.gammaincinv(a, p)
        assert x == pytest.approx(scipy.special.gammaincinv(a, p), rel=tol, abs=0)
        assert _special.gammainc(a, x) == pytest.approx(p, rel=1e-13)
    for r in (0.05, 0.5, 0.9, 0.99, 1.0, 1.01, 1.1, 1.5, 3.0):
        want = scipy.special.gammainc(a, r * a)
        if want > 1e-250:
            rel = tol if a >= 1e6 else 2e-13
            assert _special.gammainc(a, r * a) == pytest.approx(want, rel=rel)
    assert _special.gammaincinv(a, 0.0) == 0.0
    assert _special.gammaincinv(a, 1.0) == np.inf
    assert _special.gammainc(a, 0.0) == 0.0


def test_special_gamma_known_values():
    from ldvsig import _special

    assert _special.gammaincinv(1.0, 0.5) == pytest.approx(np.log(2.0), rel=1e-15)
    for x in (0.1, 1.0, 7.5, 40.0):  # P(1, x) = 1 - exp(-x)
        assert _special.gammainc(1.0, x) == pytest.approx(-np.expm1(-x), rel=1e-14)
    assert np.isnan(_special.gammainc(-1.0, 1.0))
    assert np.isnan(_special.gammaincinv(2.0, 1.5))


def test_special_erf_equals_scipy():
    import scipy.special

    from ldvsig import _special

    x = np.linspace(-6, 6, 1203)
    assert np.allclose(_special.erf(x), scipy.special.erf(x), rtol=0, atol=5e-16)
    assert _special.erf(x.reshape(3, -1)).shape == (3, 401)
    assert isinstance(_special.erf(0.5), float)


def test_pipeline_imports_without_scipy_special_or_linalg():
    """The start-up of ``ldv process``: no scipy.special, no scipy.linalg (numba's BLAS
    probe, ldvsig._kernels._start_numba), kernels still loaded and working."""
    import subprocess
    import sys

    code = ("import sys, numpy as np\n"
            "import ldvsig.pipeline, ldvsig.spectrum, ldvsig.estimators, ldvsig.spurs\n"
            "from ldvsig import _kernels\n"
            "from ldvsig.spectrum import Welch\n"
            "p = Welch(1e6, nperseg=256)(np.ones((2, 4096), np.int16))\n"
            "assert p.shape == (2, 129)\n"
            "bad = [m for m in ('scipy.special', 'scipy.linalg', 'scipy.stats') "
            "if m in sys.modules]\n"
            "print(bad)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


def _trimmed_floor_blocks_numpy(p, blocks, k):
    """The vectorised NumPy twin of ``trimmed_floor_blocks`` (all blocks padded, sorted)."""
    from ldvsig.spectrum import _trim_constants

    nfr, nb = p.shape
    counts = np.array([len(b) for b in blocks])
    idx = np.full((counts.size, int(counts.max())), nb)
    for i, b in enumerate(blocks):
        idx[i, :counts[i]] = b
    padded = np.concatenate([p, np.full((nfr, 1), np.inf, dtype=p.dtype)], axis=1)
    g = np.sort(padded[:, idx], axis=-1)
    clip, frac, bias = _trim_constants(float(k), None, False)
    rows = np.arange(counts.size)
    med = (g[:, rows, (counts - 1) // 2] + g[:, rows, counts // 2]) / 2
    med = med / bias
    est = med
    for _ in range(2):
        keep = g <= clip * est[..., None]
        cnt = keep.sum(axis=-1)
        mean_kept = np.where(keep, g, 0.0).sum(axis=-1) / np.maximum(cnt, 1)
        est = np.where(cnt > 0, mean_kept / frac, med)
    return est


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_trimmed_floor_blocks_equal_numpy_bit_for_bit(dtype):
    from ldvsig.spectrum import trimmed_floor_blocks

    rng = np.random.default_rng(11)
    k, nb = 47.5, 3000
    p = (rng.gamma(k, 1.0 / k, size=(9, nb)) * np.geomspace(1.0, 1e-3, nb)).astype(dtype)
    p[:, 1500:1504] *= 300.0  # a line: clipped out of its block
    p[3, 40:60] = 0.0  # a dead stretch (median 0 -> the fallback)
    p[4, 700] = np.nan
    # widths around NumPy's pairwise-sum blocks (8, 128) and a block of one bin
    widths = [1, 3, 7, 8, 9, 12, 17, 64, 127, 128, 129, 130, 200, 255, 256, 257, 700]
    edges = np.cumsum([0] + widths)
    blocks = [np.arange(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    blocks.append(np.arange(2500, 2900)[rng.random(400) < 0.7])  # gaps (masked bins)
    got = trimmed_floor_blocks(p, blocks, n_averages=k)
    ref = _trimmed_floor_blocks_numpy(p, blocks, k)
    assert got.dtype == np.float64 and got.shape == (9, len(blocks))
    # equal to the last bit with this NumPy (the kernel adds in NumPy's order); to 1e-12
    # here, so that another NumPy's summation order does not fail the test
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=0)
    for f in (0, 3, 4):  # one frame (NumPy's sums are pairwise there: the NumPy path)
        np.testing.assert_allclose(trimmed_floor_blocks(p[f:f + 1], blocks, n_averages=k),
                                   _trimmed_floor_blocks_numpy(p[f:f + 1], blocks, k),
                                   rtol=1e-12, atol=0)
    # and the per-block estimator to rounding; white gamma(K) noise of level 1
    one = trimmed_floor_blocks(p[:1], blocks[-2:-1], n_averages=k)[0, 0]
    assert one == pytest.approx(float(noise_floor(p[:1, blocks[-2]], method="trimmed",
                                                  band=slice(None), n_averages=k)[0]),
                                rel=1e-6)
    flat = rng.gamma(k, 1.0 / k, size=(200, 400)).astype(dtype)
    lev = trimmed_floor_blocks(flat, [np.arange(400)], n_averages=k)
    assert lev.mean() == pytest.approx(1.0, abs=3 * 0.0025)


@pytest.mark.parametrize("dtype", [np.int16, np.int32, np.float32, np.float64])
def test_block_extrema_kernel_equals_numpy(dtype):
    rng = np.random.default_rng(12)
    x = (rng.standard_normal((5, 1000)) * 3000).astype(dtype)
    x[1, 100:200] = 7  # a constant sub-block
    x[2, 999] = 32000  # past the last whole sub-block: not seen
    x[3, ::50] = x[3].max()  # a rail in many sub-blocks
    x[4, :] = -5  # a constant row
    n_sub, L = 9, 111  # 999 samples in whole sub-blocks
    mn = np.empty((5, n_sub), dtype)
    mx = np.empty((5, n_sub), dtype)
    nrail = np.empty((5, 2), dtype=np.int64)
    _kernels.block_extrema(x, n_sub, L, mn, mx, nrail)
    r = x[:, : n_sub * L].reshape(5, n_sub, L)
    np.testing.assert_array_equal(mn, r.min(axis=2))
    np.testing.assert_array_equal(mx, r.max(axis=2))
    seen = x[:, : n_sub * L]
    np.testing.assert_array_equal(
        nrail, np.stack([(seen == seen.max(1, keepdims=True)).sum(1),
                         (seen == seen.min(1, keepdims=True)).sum(1)], axis=1))
    assert nrail[3, 0] >= 20 and nrail[4, 0] == nrail[4, 1] == n_sub * L
    mn = np.empty((5, 1000), dtype)
    mx = np.empty((5, 1000), dtype)
    _kernels.block_extrema(x, 1000, 1, mn, mx, nrail)  # blocks of one sample
    np.testing.assert_array_equal(mn, x)
    np.testing.assert_array_equal(mx, x)


def test_loglog_segments_kernel_equals_numpy():
    rng = np.random.default_rng(13)
    lc = np.log(np.geomspace(1e5, 9e6, 23))
    lf = np.log(np.linspace(0.9e5, 9.5e6, 3001))
    lf[1500] = lc[7]  # on a knot
    lf[-1] = lc[-1]  # on the last knot: its value exactly
    ll = np.log(rng.random((6, 23)) + 0.1)
    ll[2, 5] = -np.inf  # a zero level (log -inf): NaN/inf as NumPy gives them
    j = np.clip(np.searchsorted(lc, lf, side="right") - 1, 0, len(lc) - 2)
    v = np.empty((6, lf.size))
    with np.errstate(invalid="ignore"):
        _kernels.loglog_segments(ll, lc, lf, j, v)
        slope = (ll[:, j + 1] - ll[:, j]) / (lc[j + 1] - lc[j])
        ref = slope * (lf - lc[j]) + ll[:, j]
        hi_x = lf > lc[-1]
        ref[:, hi_x] = ll[:, -1:] + slope[:, hi_x] * (lf[hi_x] - lc[-1])
        ref[:, lf == lc[-1]] = ll[:, -1:]
    np.testing.assert_array_equal(v, ref)
    inner = (lf >= lc[0]) & (lf <= lc[-1])
    for f in (0, 3):  # and np.interp inside the knots, to rounding
        np.testing.assert_allclose(v[f, inner], np.interp(lf[inner], lc, ll[f]), rtol=1e-13)
