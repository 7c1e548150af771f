"""Line and tone estimators against analytic truth and the Cramer-Rao / speckle bounds."""

import numpy as np
import pytest

from ldvsig import _kernels
from ldvsig.errors import InputError
from ldvsig.estimators import (
    ESTIMATORS,
    SPECKLE_ESTIMATORS,
    TONE_ESTIMATORS,
    LineEstimate,
    centroid_limit_hz,
    estimate_line,
    estimate_tone,
    speckle_crb_hz,
    tone_crb_hz,
)
from ldvsig.spectrum import Welch, noise_floor


def speckle_frames(rng, nframes, n, fs, f0, sigma_hz, snr_db):
    """Real Gaussian-line random process (unit power) plus white noise at a full-band SNR.

    Complex white noise shaped by sqrt(S(f)) in the frequency domain: the
    Gaussian spectrum S of a speckle Doppler line, Rayleigh fading included.
    """
    f = np.fft.rfftfreq(n, 1.0 / fs)
    s = np.exp(-0.5 * ((f - f0) / sigma_hz) ** 2)
    live = s > 1e-14  # only the line's bins need random numbers
    z = np.zeros((nframes, f.size), complex)
    z[:, live] = (rng.standard_normal((nframes, live.sum()))
                  + 1j * rng.standard_normal((nframes, live.sum()))) * np.sqrt(s[live])
    x = np.fft.irfft(z, n=n, axis=-1) / np.sqrt(4.0 * s.sum() / n ** 2)
    noise = rng.standard_normal((nframes, n), dtype=np.float32) * np.float32(
        10 ** (-snr_db / 20))
    return (x + noise).astype(np.float32)


def test_names():
    assert set(ESTIMATORS) == set(SPECKLE_ESTIMATORS) | set(TONE_ESTIMATORS)
    assert TONE_ESTIMATORS == ("parabolic", "gaussian", "jacobsen", "quinn2", "macleod",
                               "candan", "aboutanios")


# ------------------------------------------------------------------ bounds
def test_bounds_formulas():
    # Rife & Boorstyn: var(omega) = 12 / (eta N (N^2 - 1))
    n, fs, eta = 1000, 1e6, 10.0
    assert tone_crb_hz(eta, n, fs) == pytest.approx(
        np.sqrt(12 / (eta * n * (n * n - 1))) * fs / (2 * np.pi))
    # Frehlich & Yadlowsky: sqrt(sigma / (4 sqrt(pi) T)); the brief's example is 0.008 %
    # of a 5 MHz line of 0.5 % width in 20 ms
    lim = centroid_limit_hz(25e3, 0.02)
    assert lim == pytest.approx(np.sqrt(25e3 / (4 * np.sqrt(np.pi) * 0.02)))
    assert lim / 5e6 == pytest.approx(8.4e-5, rel=0.01)
    # finite-SNR, windowed version -> noise-free limit as SNR and window grow
    assert centroid_limit_hz(25e3, 0.02, snr_peak=1e6, halfwidth=8) == pytest.approx(lim,
                                                                                    rel=1e-3)
    assert centroid_limit_hz(25e3, 0.02, snr_peak=1.0) > 1.5 * lim
    # speckle CRB: below the centroid limit at high SNR, r^-1 law at low SNR
    crb = speckle_crb_hz(25e3, 0.02, np.array([1e-3, 10.0, 1e4]))
    assert crb[2] < 0.5 * lim and crb[1] < centroid_limit_hz(25e3, 0.02, snr_peak=10.0)
    low = np.sqrt(2 * 25e3 / (0.02 * 1e-6 * np.sqrt(np.pi)))
    assert crb[0] == pytest.approx(low, rel=2e-3)


# ------------------------------------------------------------------- tones
def test_dtft_kernel_equals_numpy():
    rng = np.random.default_rng(3)
    for dtype in (np.float64, np.float32):
        x = rng.standard_normal((3, 3001)).astype(dtype)
        nu = np.array([[0.0, 10.25, 1500.5], [3.7, -2.2, 700.0], [1234.56, 0.5, 2999.9]])
        out = np.empty((3, 3), complex)
        _kernels.dtft_at(x, nu, out)
        m = np.arange(3001)
        ref = np.einsum("fm,fqm->fq", x.astype(float),
                        np.exp(-2j * np.pi * nu[:, :, None] * m / 3001))
        np.testing.assert_allclose(out, ref, rtol=1e-10, atol=1e-9)
    # integer bins agree with the FFT
    np.testing.assert_allclose(out[1, 2], np.fft.rfft(x[1].astype(float))[700], rtol=1e-9)


def _hann_predicted_delta(delta, method):
    """Closed-form interpolator output on a Hann-windowed tone, |W(v)| = |sinc v / (1 - v^2)|."""
    def mag(v):
        den = 1 - v * v
        safe = np.where(np.abs(den) < 1e-9, 1.0, den)
        return np.where(np.abs(den) < 1e-9, 0.5, np.abs(np.sinc(v) / safe))
    a, b, c = mag(delta + 1), mag(delta), mag(delta - 1)
    if method == "gaussian":
        a, b, c = np.log(a), np.log(b), np.log(c)
    return 0.5 * (a - c) / (a - 2 * b + c)


@pytest.mark.parametrize("method", TONE_ESTIMATORS)
def test_tones_noiseless_across_the_bin(method):
    n, fs = 1024, 1.0e6
    delta = np.linspace(-0.5, 0.5, 21)
    kap = 213.0 + delta
    t = np.arange(n)
    x = 0.7 * np.cos(2 * np.pi * kap[:, None] * t / n + 0.3)
    e = estimate_tone(x, fs, method=method)
    got = e.f_hz * n / fs - 213.0
    # each method's known bias: parabolic/gaussian on a Hann window follow the closed form of
    # the window kernel; Quinn's and Macleod's complex-tone formulas feel the real tone's
    # negative-frequency image, O(1/k) bins at peak bin k; Jacobsen is exact up to O(1/N^2)
    # (Candan 2011); Candan and Aboutanios-Mulgrew (image removed) are unbiased
    pred = {"parabolic": _hann_predicted_delta(delta, "parabolic"),
            "gaussian": _hann_predicted_delta(delta, "gaussian")}.get(method, delta)
    tol = {"parabolic": 2e-3, "gaussian": 2e-3, "quinn2": 1.5 / n, "macleod": 1.5 / n,
           "jacobsen": 2e-5, "candan": 1e-5, "aboutanios": 1e-5}[method]
    np.testing.assert_allclose(got, pred, atol=tol)
    if method == "parabolic":
        assert np.max(np.abs(got - delta)) > 0.03  # a real, known bias
    assert np.all(e.ok) and np.all(e.snr_db > 100)
    assert np.allclose(e.power, 0.7 ** 2 / 2, rtol=1e-9)


def test_tone_band_and_shapes():
    n, fs = 512, 1.0e4
    t = np.arange(n) / fs
    x = np.cos(2 * np.pi * 1234.5 * t) + 2 * np.cos(2 * np.pi * 3000.0 * t)
    e = estimate_tone(np.stack([x, x])[None], fs, method="candan", band=(1000, 2000))
    assert e.f_hz.shape == (1, 2)
    assert e.f_hz[0, 0] == pytest.approx(1234.5, abs=0.05)
    assert estimate_tone(x, fs, method="candan").f_hz == pytest.approx(3000.0, abs=0.05)
    assert isinstance(e[0, 1], LineEstimate) and e[0, 1].f_hz.shape == ()


# RMS / CRB ceilings above threshold, rectangular window (Hann for parabolic/gaussian)
_EFFICIENCY = {"aboutanios": 1.1, "quinn2": 1.3, "macleod": 1.3, "jacobsen": 1.7,
               "candan": 1.7, "gaussian": 2.4}


@pytest.mark.parametrize("snr_db", [0.0, 20.0])
def test_tone_rms_against_crb(snr_db):
    rng = np.random.default_rng(11)
    n, fs, m = 512, 1.0, 1500
    eta = 10 ** (snr_db / 10)
    kap = 100.0 + rng.uniform(-0.5, 0.5, m)
    t = np.arange(n)
    x = (np.cos(2 * np.pi * kap[:, None] * t / n + rng.uniform(0, 2 * np.pi, (m, 1)))
         + np.sqrt(1 / (2 * eta)) * rng.standard_normal((m, n)))
    crb = tone_crb_hz(eta, n, fs)
    for method, ceiling in _EFFICIENCY.items():
        e = estimate_tone(x, fs, method=method)
        ratio = np.sqrt(np.mean((e.f_hz - kap / n) ** 2)) / crb
        if method == "gaussian" and snr_db > 10:
            continue  # bias-limited at high SNR (see the noiseless test)
        assert 0.95 < ratio < ceiling, (method, ratio)
    # the reported SNR and sigma are the CRB at the estimated eta
    e = estimate_tone(x, fs, method="aboutanios")
    assert np.median(e.snr_db) == pytest.approx(snr_db, abs=0.2)
    assert np.median(e.sigma_f_hz) == pytest.approx(crb, rel=0.05)


# ---------------------------------------------------------------- speckle
@pytest.fixture(scope="module")
def speckle_case():
    """200 frames of 20 ms at 2 MS/s: a 500 kHz line of 0.5 % width (sigma 2.5 kHz)."""
    rng = np.random.default_rng(21)
    fs, n, f0, sig = 2.0e6, 40_000, 500e3, 2500.0
    w = Welch(fs, nperseg=2048)
    out = {}
    for snr_db in (20.0, -10.0):
        x = speckle_frames(rng, 200, n, fs, f0, sig, snr_db)
        p = w(x)
        kw = w.line_kwargs(n)
        fl = noise_floor(p, n_averages=kw["n_averages"])
        out[snr_db] = (p, fl, kw)
    return w, out, dict(fs=fs, n=n, f0=f0, sig=sig, T=n / fs)


@pytest.mark.parametrize("snr_db", [20.0, -10.0])
def test_moment_near_centroid_limit(speckle_case, snr_db):
    w, data, c = speckle_case
    p, fl, kw = data[snr_db]
    e = estimate_line(w.freqs_hz, p, floor=fl, method="moment", **kw)
    assert e.ok.all()
    err = e.f_hz - c["f0"]
    rms = np.sqrt(np.mean(err ** 2))
    peak = 10 ** (np.median(e.snr_db) / 10)
    limit = centroid_limit_hz(c["sig"], c["T"], snr_peak=peak)
    assert abs(err.mean()) < 3 * rms / np.sqrt(len(err))
    assert 0.85 * limit < rms < 1.25 * limit
    assert np.mean(e.sigma_f_hz) == pytest.approx(rms, rel=0.2)
    assert np.mean(e.width_hz) == pytest.approx(c["sig"], rel=0.02)
    assert np.mean(e.power) == pytest.approx(1.0, rel=0.03)
    # snr_db is the peak density over the floor: full-band SNR * (fs/2) / (sqrt(2 pi) sigma)
    expect = 10 ** (snr_db / 10) * (c["fs"] / 2) / (np.sqrt(2 * np.pi) * c["sig"])
    assert np.median(e.snr_db) == pytest.approx(10 * np.log10(expect), abs=0.3)


@pytest.mark.parametrize("snr_db", [20.0, -10.0])
def test_whittle_reaches_speckle_crb(speckle_case, snr_db):
    w, data, c = speckle_case
    p, fl, kw = data[snr_db]
    e = estimate_line(w.freqs_hz, p, floor=fl, method="whittle", band=(3e5, 7e5), **kw)
    assert e.ok.all()
    err = e.f_hz - c["f0"]
    rms = np.sqrt(np.mean(err ** 2))
    crb = speckle_crb_hz(c["sig"], c["T"], 10 ** (np.median(e.snr_db) / 10))
    assert abs(err.mean()) < 3 * rms / np.sqrt(len(err))
    assert 0.9 * crb < rms < 1.25 * crb
    assert np.mean(e.sigma_f_hz) == pytest.approx(rms, rel=0.2)
    assert np.mean(e.width_hz) == pytest.approx(c["sig"], rel=0.02)
    assert np.median(e.floor) == pytest.approx(np.median(fl), rel=0.02)
    if snr_db > 0:  # ML beats the centroid's speckle limit at high SNR
        assert rms < 0.6 * centroid_limit_hz(c["sig"], c["T"])


def test_line_shapes_bands_and_noise_only():
    rng = np.random.default_rng(31)
    fs, n = 1.0e6, 16_384
    w = Welch(fs, nperseg=1024)
    x = speckle_frames(rng, 6, n, fs, 2.0e5, 3000.0, 10.0)
    x[3:] = rng.standard_normal((3, n))  # noise only
    p = w(x).reshape(2, 3, -1)
    kw = w.line_kwargs(n)
    fl = noise_floor(p, n_averages=kw["n_averages"])
    for method in SPECKLE_ESTIMATORS:
        e = estimate_line(w.freqs_hz, p, floor=fl, method=method, **kw)
        assert e.f_hz.shape == (2, 3)
        assert e.ok[0].all() and not e.ok[1].any()
        np.testing.assert_allclose(e.f_hz[0], 2.0e5, atol=5 * e.sigma_f_hz[0].max())
    # per-frame bands: a band without the line finds nothing
    bands = np.array([[1.5e5, 2.5e5], [3e5, 4e5], [1.0e5, 3.0e5]])
    e = estimate_line(w.freqs_hz, p[0], floor=fl[0], band=bands, **kw)
    assert e.ok.tolist() == [True, False, True]
    # a per-frame band too narrow (data-dependent) flags its frame instead of raising
    bands[0] = [2.0e5, 2.0e5 + 2 * w.df_hz]
    e = estimate_line(w.freqs_hz, p[0], floor=fl[0], band=bands, **kw)
    assert e.ok.tolist() == [False, False, True]
    # without n_averages there is no sigma
    assert np.isnan(estimate_line(w.freqs_hz, p[0], floor=fl[0]).sigma_f_hz).all()


def test_bad_input():
    f = np.arange(64) * 10.0
    with pytest.raises(InputError, match="line estimator"):
        estimate_line(f, np.ones(64), floor=1.0, method="jacobsen")
    with pytest.raises(InputError, match="bins"):
        estimate_line(f, np.ones(63), floor=1.0)
    with pytest.raises(InputError, match="5 bins"):
        estimate_line(f, np.ones(64), floor=1.0, band=(100, 120))
    with pytest.raises(InputError, match="tone estimator"):
        estimate_tone(np.ones(64), 1.0, method="moment")


def test_on_the_speckle_simulator():
    """SIM's faithful simulator (speckle field of surface position): both estimators at
    their bounds, widths at the simulated 0.5 %, sigma_f_hz calibrated."""
    from ldvsig.simulate import frame_truth, simulate_capture

    fs, n = 2.0e6, 40_000
    x, truth = simulate_capture(duration_s=1.6, sample_rate_hz=fs, speed_mps=2.2, snr_db=10.0,
                                seed=5, quantize=False)
    ft = frame_truth(truth, rate_hz=fs / n)
    frames = x[: len(ft.t) * n].reshape(-1, n)
    w = Welch(fs, nperseg=2048)
    p = w(frames)
    kw = w.line_kwargs(n)
    fl = noise_floor(p, n_averages=kw["n_averages"])
    sig = float(np.mean(ft.width_hz))
    assert sig == pytest.approx(0.005 * np.mean(ft.f_line_hz))
    for method in SPECKLE_ESTIMATORS:
        e = estimate_line(w.freqs_hz, p, floor=fl, method=method, band=(2e5, 8e5), **kw)
        assert e.ok.all()
        err = e.f_hz - ft.f_line_hz
        rms = np.sqrt(np.mean(err ** 2))
        peak = 10 ** (np.median(e.snr_db) / 10)
        bound = (centroid_limit_hz(sig, n / fs, snr_peak=peak) if method == "moment"
                 else speckle_crb_hz(sig, n / fs, peak))
        assert 0.75 * bound < rms < 1.35 * bound, (method, rms, bound)
        assert np.mean(e.sigma_f_hz) == pytest.approx(rms, rel=0.3)
        assert np.mean(e.width_hz) == pytest.approx(sig, rel=0.02)


def test_chirp_sigma_on_simulated_ramps():
    """A 6 m/s^2 ramp at 89 deg: the line sweeps 2.7 kHz per 20 ms frame, 10 x its speckle
    width; the centroid's error is the chirp term of chirp_sigma_hz, not the stationary
    sigma."""
    from ldvsig.estimators import chirp_sigma_hz
    from ldvsig.simulate import frame_truth, simulate_capture

    fs, n = 2.0e6, 40_000
    w = Welch(fs, nperseg=2048)
    kw = w.line_kwargs(n)
    errs, pred, stat = [], [], []
    for seed in range(3):
        x, truth = simulate_capture(duration_s=0.5, sample_rate_hz=fs, speed_mps=("ramp", 4.0, 1.0),
                                    f_shift_hz=300e3, snr_db=10.0, seed=seed, quantize=False,
                                    beam_angle_deg=89.0)
        ft = frame_truth(truth, rate_hz=fs / n)
        p = w(x[: len(ft.t) * n].reshape(-1, n))
        fl = noise_floor(p, n_averages=kw["n_averages"])
        e = estimate_line(w.freqs_hz, p, floor=fl, band=(2e5, 5e5), **kw)
        errs.append(e.f_hz - ft.f_line_hz)
        pred.append(chirp_sigma_hz(ft.chirp_hz, ft.width_hz, n / fs))
        stat.append(e.sigma_f_hz)
    rms = np.sqrt(np.mean(np.concatenate(errs) ** 2))
    total = np.sqrt(np.mean(np.concatenate(pred) ** 2 + np.concatenate(stat) ** 2))
    assert rms > 1.5 * np.sqrt(np.mean(np.concatenate(stat) ** 2))  # stationary sigma: too small
    assert 0.7 * total < rms < 1.3 * total
    assert chirp_sigma_hz(1200.0, 1.0, 0.02) == pytest.approx(1200.0 / np.sqrt(12))


# ------------------------------------------------------ narrow lines (window kernel)
def test_spectral_kernel_is_the_windows_dtft():
    from ldvsig.estimators import spectral_kernel
    from ldvsig.spectrum import get_window

    m = 512
    for name in ("hann", ("tukey", 0.25)):
        w = get_window(name, m)
        k = spectral_kernel(w)
        nu = np.random.default_rng(3).uniform(-6, 6, 200)
        t = np.arange(m)

        def exact(v, w=w, t=t):
            dtft = np.exp(-2j * np.pi * np.outer(v, t) / m) @ w
            return np.abs(dtft) ** 2 / (m * (w * w).sum())

        val, slope = k(nu)
        np.testing.assert_allclose(val, exact(nu), atol=1e-7 * exact(np.zeros(1))[0])
        h = 1e-5
        np.testing.assert_allclose(slope, (exact(nu + h) - exact(nu - h)) / (2 * h),
                                   atol=5e-5)  # the interpolant's slope: O(h^3)
        assert k.values.sum() * k.step_bins == pytest.approx(1.0, abs=1e-6)  # unit area
        assert k(np.array([70.0, -70.0]))[0].tolist() == [0.0, 0.0]  # outside the table
    assert spectral_kernel(get_window("hann", m))(np.zeros(1))[0][0] == pytest.approx(2 / 3)


def _expected_line_psd(w, f0, sig, power=1.0, floor=1e-6):
    from ldvsig.spectrum import expected_psd

    delta = w.fs / (w.nfft * 32)
    f = np.arange(np.floor((f0 - 9 * sig) / delta), np.ceil((f0 + 9 * sig) / delta)) * delta
    return expected_psd(w, f, np.exp(-0.5 * ((f - f0) / sig) ** 2), line_power=power,
                        noise_density=floor)


def test_whittle_kernel_model_unbiased_on_sub_bin_lines():
    """A line of 0.1-0.9 bins rms at any place between bins: the fit with the window's kernel
    finds its centre to 1e-4 bins (the Gaussian of the broadened width misses by up to
    1e-2 bins, scalloping with the place), its width to 1 %."""
    fs, nper, n = 1.0e6, 1024, 100_000
    w = Welch(fs, nperseg=nper)
    kw = w.line_kwargs(n)
    df = w.df_hz
    for s_bins in (0.1, 0.25, 0.5, 0.9):
        offs = np.arange(8) / 8
        f0 = (200 + offs) * df
        p = np.stack([_expected_line_psd(w, f, s_bins * df) for f in f0])
        e = estimate_line(w.freqs_hz, p, floor=1e-6, method="whittle", **kw)
        assert e.ok.all()
        err = (e.f_hz - f0) / df
        assert np.max(np.abs(err)) < 1e-4, (s_bins, err)
        np.testing.assert_allclose(e.width_hz, s_bins * df, rtol=0.01)
        np.testing.assert_allclose(e.power, 1.0, rtol=1e-3)
        old = estimate_line(w.freqs_hz, p, floor=1e-6, method="whittle", **dict(kw, kernel=None))
        if s_bins <= 0.5:
            assert np.max(np.abs((old.f_hz - f0) / df)) > 1e-3  # what the kernel removes


def test_whittle_kernel_model_on_speckle_sigma_honest():
    """Speckle lines of 0.35 bins rms: unbiased, reported sigma within 25 % of the scatter."""
    rng = np.random.default_rng(41)
    fs, n, nper = 1.0e6, 100_000, 1024
    w = Welch(fs, nperseg=nper)
    kw = w.line_kwargs(n)
    df = w.df_hz
    f0 = 200.3 * df
    x = speckle_frames(rng, 300, n, fs, f0, 0.35 * df, 0.0)
    p = w(x)
    fl = noise_floor(p, n_averages=kw["n_averages"])
    e = estimate_line(w.freqs_hz, p, floor=fl, method="whittle", band=(150 * df, 250 * df), **kw)
    assert e.ok.all()
    err = e.f_hz - f0
    assert abs(err.mean()) < 3 * err.std() / np.sqrt(err.size)
    assert 0.75 < np.std(err / e.sigma_f_hz) < 1.25
    assert np.median(e.width_hz) == pytest.approx(0.35 * df, rel=0.1)


def test_moment_sums_kernel_equals_numpy():
    rng = np.random.default_rng(14)
    nf, nb, L = 7, 300, 5
    p = rng.gamma(30, 1 / 30, size=(nf, nb)) * 1e-9
    p[:, 120:130] += 5e-9  # a line
    p[3, 200:] = 0.0
    p[5, 42] = np.nan  # a NaN in the band: NumPy's argmax picks it
    p[6, :] = 1e-9  # a flat row: ties (the first maximum)
    fl = np.full(nf, 1e-9)
    lo = np.array([1, 1, 100, 150, 1, 10, 20])
    hi = np.array([298, 110, 140, 298, 2, 290, 280])
    q = np.empty((nf, nb))
    c0, c1, c2 = np.empty((3, nf, nb + 1))
    kpk = np.empty(nf, dtype=np.int64)
    _kernels.moment_sums(p, fl, lo, hi, L, q, c0, c1, c2, kpk)
    # the NumPy twin
    qr = p - fl[:, None]
    k = np.arange(nb, dtype=float)
    cs = np.concatenate([np.zeros((nf, 1)), np.cumsum(qr, axis=1)], axis=1)
    half = L // 2
    a = np.clip(np.arange(nb) - half, 0, nb)
    b = np.clip(np.arange(nb) - half + L, 0, nb)
    sm = (cs[:, b] - cs[:, a]) / (b - a)
    inband = (k[None, :] >= lo[:, None]) & (k[None, :] <= hi[:, None])
    sm = np.where(inband, sm, -np.inf)
    np.testing.assert_array_equal(q, qr)
    np.testing.assert_array_equal(c0, cs)
    np.testing.assert_array_equal(
        c1, np.concatenate([np.zeros((nf, 1)), np.cumsum(qr * k, axis=1)], axis=1))
    np.testing.assert_array_equal(
        c2, np.concatenate([np.zeros((nf, 1)), np.cumsum(qr * k * k, axis=1)], axis=1))
    np.testing.assert_array_equal(kpk, np.argmax(sm, axis=1))
    # the first window reaching the NaN bin 42 (i - L // 2 + L > 42); the line's centre
    assert kpk[5] == 42 + half - L + 1 and 120 <= kpk[0] <= 130
