"""The speckle capture simulator against theory (fixed seeds)."""

import math

import numpy as np
import pytest
from scipy import signal, stats

import ldvsig.simulate as sim
from ldvsig.capture import open_capture
from ldvsig.errors import InputError
from ldvsig.simulate import (
    correlation_length_m,
    doppler_hz,
    frame_truth,
    read_truth,
    simulate_capture,
    write_simulated_capture,
)

FS = 2e6
COS80 = math.cos(math.radians(80.0))


def _fd(v):
    return 2 * v * COS80 / 1.55e-6


def _moments(x, fs, *, band, nperseg=1 << 14, shape=False):
    """Centroid and standard deviation (and skewness, kurtosis) of the PSD inside ``band``."""
    f, p = signal.welch(np.asarray(x, float), fs=fs, nperseg=nperseg)
    m = (f >= band[0]) & (f <= band[1])
    f, p = f[m], p[m]
    c = np.sum(f * p) / np.sum(p)
    w = math.sqrt(np.sum((f - c) ** 2 * p) / np.sum(p))
    if not shape:
        return c, w
    return (c, w, np.sum((f - c) ** 3 * p) / np.sum(p) / w ** 3,
            np.sum((f - c) ** 4 * p) / np.sum(p) / w ** 4)


def _clean(v=2.0, duration=0.5, **kw):
    kw = {"snr_db": math.inf, "quantize": False, "seed": 3, **kw}
    return simulate_capture(duration_s=duration, sample_rate_hz=FS, speed_mps=v, **kw)


def test_kernel_equals_numpy_twin():
    """The numba kernel reproduces the plain NumPy synthesis on a chirp with gain and shift."""
    rng = np.random.default_rng(0)
    n, m = 5000, 16
    nc = n // m + 2
    v_c = 3 + np.cumsum(rng.normal(0, 0.01, nc))
    h = m / FS
    x_c = np.concatenate([[0.0], np.cumsum(0.5 * h * (v_c[1:] + v_c[:-1]))]) + 0.37
    k = 4 * math.pi * COS80 / 1.55e-6
    phi_c = np.mod(k * (x_c - 0.37), 2 * np.pi)
    g_c = rng.uniform(0, 1, nc)
    dx = 1.7e-5
    j0 = math.floor(x_c[0] / dx) - 3
    field = (rng.normal(size=5000) + 1j * rng.normal(size=5000))
    vp_c = v_c - 0.2 * np.sin(np.arange(nc) / 40.0)  # reading with heave
    args = (n, m, FS, k, x_c, v_c, vp_c, phi_c, g_c, field, float(j0), 1 / dx, 0.3, 1.1, 0.7)
    a = sim._synth_block(*args, use_numba=True)
    b = sim._synth_block(*args, use_numba=False)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-5)


def test_quantiser_kernel_equals_numpy_twin():
    from ldvsig._kernels import add_noise_quantize

    rng = np.random.default_rng(3)
    y = rng.normal(0, 0.4, 20_000).astype(np.float32)
    w = rng.standard_normal(20_000, dtype=np.float32)
    out = np.empty(20_000, np.int16)
    n_clip = add_noise_quantize(y, w, 0.3, 0.05, 32768.0, out)
    want, want_clip = sim._add_noise_quantize_numpy(y, w, 0.3, 0.05, 32768.0)
    np.testing.assert_array_equal(out, want)
    assert n_clip == want_clip > 0


def test_speckle_field_statistics():
    """Unit power, circular, Gaussian correlation exp(-dx^2 / 2 L^2)."""
    L = 1e-4
    fld = sim._SpeckleField(L, seed=7)
    a = fld.get(-50_000, 150_000)                 # spans negative x and several blocks
    assert np.mean(np.abs(a) ** 2) == pytest.approx(1.0, abs=0.03)
    assert abs(np.mean(a * a)) < 0.03             # circular: E[a^2] = 0
    for lag_L in (0.5, 1.0, 2.0):
        d = int(round(lag_L * sim.GRID_PER_L))
        r = np.mean(a[d:] * np.conj(a[:-d])).real
        assert r == pytest.approx(math.exp(-lag_L ** 2 / 2), abs=0.03)
    # seamless over field block boundaries: blockwise = one convolution of the whole noise
    nb = sim.FIELD_BLOCK
    noise = np.concatenate([fld._noise(b) for b in (-1, 0, 1, 2)])
    whole = np.convolve(noise, fld.kernel, mode="same")[nb:3 * nb]
    np.testing.assert_allclose(fld.get(0, 2 * nb), whole, atol=1e-12)
    # reproducible and random-access
    np.testing.assert_array_equal(sim._SpeckleField(L, seed=7).get(1000, 2000), a[51_000:52_000])


def test_line_centre_and_width_match_theory():
    v = 2.0
    x, truth = _clean(v, duration=1.0)
    fd = _fd(v)
    assert truth.f_doppler_hz[0] == pytest.approx(fd)
    assert truth.attrs["correlation_length_m"] == pytest.approx(
        1.55e-6 / (4 * math.pi * COS80 * 0.005))
    sig = 0.005 * fd
    c, w, skew, kurt = _moments(x, FS, band=(fd - 8 * sig, fd + 8 * sig), shape=True)
    assert abs(skew) < 0.1 and kurt == pytest.approx(3.0, abs=0.15)     # a Gaussian line
    # centroid: within 4x its standard error sqrt(sigma_f / (4 sqrt(pi) T))
    # (Frehlich & Yadlowsky 1994) for T = 1 s
    assert abs(c - fd) < 4 * math.sqrt(sig / (4 * math.sqrt(math.pi) * 1.0))
    assert w == pytest.approx(sig, rel=0.04)


def test_width_scales_with_speed():
    x1, _ = _clean(1.5, duration=1.0, seed=11)
    x2, _ = _clean(3.0, duration=1.0, seed=11)
    w = []
    for x, v in ((x1, 1.5), (x2, 3.0)):
        fd = _fd(v)
        w.append(_moments(x, FS, band=(fd * 0.96, fd * 1.04))[1])
    assert w[1] / w[0] == pytest.approx(2.0, rel=0.05)
    assert w[0] == pytest.approx(0.005 * _fd(1.5), rel=0.05)


@pytest.mark.parametrize("rel", [0.002, 0.01])
def test_relative_width_range(rel):
    v = 2.0
    x, _ = _clean(v, duration=0.5, rel_width=rel, seed=5)
    fd = _fd(v)
    w = _moments(x, FS, band=(fd * (1 - 8 * rel), fd * (1 + 8 * rel)), nperseg=1 << 15)[1]
    assert w == pytest.approx(rel * fd, rel=0.06)


def test_fading_is_rayleigh():
    """Envelope Rayleigh, intensity exponential (Goodman 2007, ch. 3)."""
    x, truth = _clean(2.0, duration=1.0, seed=2)
    env = np.abs(signal.hilbert(x.astype(float)))
    inten = env[5000:-5000] ** 2
    assert np.std(inten) / np.mean(inten) == pytest.approx(1.0, abs=0.05)
    assert np.mean(inten) == pytest.approx(2 * truth.attrs["signal_rms_v"] ** 2, rel=0.05)
    # KS test on samples 2 correlation lengths apart (nearly independent)
    step = int(2 * truth.attrs["correlation_length_m"] / 2.0 * FS)
    sub = inten[::step] / np.mean(inten)
    assert sub.size > 3000
    assert stats.kstest(sub, "expon").pvalue > 1e-3
    assert stats.kstest(np.sqrt(sub), "rayleigh", args=(0, math.sqrt(0.5))).pvalue > 1e-3


@pytest.mark.parametrize("snr_db", [-20.0, -10.0, 10.0])
def test_full_band_snr(snr_db):
    kw = dict(duration_s=0.5, sample_rate_hz=FS, speed_mps=2.5, quantize=False, seed=4,
              signal_rms_v=0.05)
    clean, truth = simulate_capture(snr_db=math.inf, **kw)
    noisy, _ = simulate_capture(snr_db=snr_db, **kw)
    noise = noisy.astype(float) - clean
    measured = 10 * math.log10(np.mean(clean.astype(float) ** 2) / np.mean(noise ** 2))
    assert measured == pytest.approx(snr_db, abs=0.3)
    # white: flat over the band (quarters of the band within 5 %)
    f, p = signal.welch(noise, fs=FS, nperseg=4096)
    q = [p[(f > a) & (f < a + FS / 8)].mean() for a in (1e3, FS / 8, FS / 4, 3 * FS / 8)]
    assert np.ptp(q) / np.mean(q) < 0.05
    assert np.mean(p[1:-1]) * FS / 2 == pytest.approx(np.var(noise), rel=0.03)


def test_dropouts_have_no_line_power():
    v = 2.0
    fd = _fd(v)
    kw = dict(duration_s=0.4, sample_rate_hz=FS, speed_mps=v, quantize=False, seed=8,
              dropouts=[(0.1, 0.2)], start_time_s=5.0)
    clean, truth = simulate_capture(snr_db=math.inf, **kw)
    noisy, _ = simulate_capture(snr_db=-10.0, **kw)
    inside = slice(int(0.1005 * FS), int(0.1995 * FS))
    outside = slice(int(0.25 * FS), int(0.35 * FS))
    assert np.max(np.abs(clean[inside])) == 0.0
    band = (fd * 0.98, fd * 1.02)

    def band_power(x):
        f, p = signal.welch(x.astype(float), fs=FS, nperseg=4096)
        m = (f > band[0]) & (f < band[1])
        ref = (f > 0.3 * FS) & (f < 0.35 * FS)
        return p[m].mean() / p[ref].mean()

    assert band_power(noisy[inside]) == pytest.approx(1.0, abs=0.1)     # only noise
    assert band_power(noisy[outside]) > 5.0
    # truth: drive time base, frames touching the dropout flagged
    np.testing.assert_allclose(truth.dropout_intervals, [[5.1, 5.2]])
    assert truth.dropout[(truth.t > 5.11) & (truth.t < 5.19)].all()
    assert not truth.dropout[(truth.t < 5.099) | (truth.t > 5.2)].any()
    ft = frame_truth(truth, rate_hz=50)
    np.testing.assert_array_equal(np.flatnonzero(ft.dropout), [5, 6, 7, 8, 9])
    # exactly 1 inside (frame arithmetic, no 0.9999999), exactly 0 outside
    np.testing.assert_array_equal(ft.dropout_fraction[5:10], 1.0)
    assert ft.dropout_fraction[4] == 0.0 and ft.dropout_fraction[10] == 0.0


def test_random_dropouts_reproducible():
    kw = dict(duration_s=1.0, sample_rate_hz=FS, speed_mps=2.0, dropout_rate_hz=10.0,
              dropout_mean_s=0.01, seed=21)
    _, t1 = simulate_capture(**kw)
    _, t2 = simulate_capture(**kw)
    iv = t1.dropout_intervals
    np.testing.assert_array_equal(iv, t2.dropout_intervals)
    assert 3 <= len(iv) <= 20                      # Poisson(10)
    assert np.all(np.diff(iv, axis=1) > 0) and np.all(iv[1:, 0] > iv[:-1, 1])
    assert abs(t1.dropout.mean() - np.sum(np.minimum(iv[:, 1], 1) - iv[:, 0])) < 0.01


def test_quantisation_and_clipping():
    kw = dict(duration_s=0.05, sample_rate_hz=FS, speed_mps=2.0, seed=1, snr_db=0.0)
    volts, _ = simulate_capture(quantize=False, **kw)
    counts, truth = simulate_capture(**kw)
    vpc = truth.attrs["volts_per_count"]
    assert counts.dtype == np.int16 and vpc == 1 / 32768
    assert np.max(np.abs(counts * vpc - volts)) <= vpc * 0.5001
    assert truth.attrs["n_clipped"] == 0
    # total rms at -18 dBFS by default
    assert np.std(volts) == pytest.approx(1 / 8, rel=0.05)
    # an overdriven ADC clips at the int16 rails and says how often
    hot, tr = simulate_capture(signal_rms_v=0.8, **kw)
    n_clip = tr.attrs["n_clipped"]
    rails = np.count_nonzero((hot == 32767) | (hot == -32768))
    assert 0 < n_clip <= rails <= n_clip + 5
    ref, _ = simulate_capture(signal_rms_v=0.8, quantize=False, **kw)
    q = np.rint(ref.astype(float) * 32768)       # float32 volts: off by one at half counts
    assert abs(n_clip - np.count_nonzero((q > 32767) | (q < -32768))) <= 2
    assert np.max(np.abs(hot - np.clip(q, -32768, 32767))) <= 1


def test_chirp_follows_truth():
    """Constant acceleration: the line chirps; frame centroids follow the frame-mean truth."""
    acc = 5.0                                       # m/s^2
    dur = 0.4
    x, truth = _clean(lambda t: 1.0 + acc * t, duration=dur, seed=9)
    ft = frame_truth(truth, rate_hz=100)
    v_mid = 1.0 + acc * (ft.t - truth.attrs["start_time_s"])
    np.testing.assert_allclose(ft.velocity_mps, v_mid, rtol=1e-9)   # mean of a linear v
    np.testing.assert_allclose(ft.chirp_hz, _fd(acc) / 100, rtol=1e-6)
    err = []
    n = int(FS / 100)
    for i in range(len(ft.t)):
        seg = x[i * n:(i + 1) * n]
        fd = ft.f_doppler_hz[i]
        # segments tile the frame exactly (symmetric weighting about its centre)
        err.append(_moments(seg, FS, band=(fd - 20e3, fd + 20e3), nperseg=4000)[0] - fd)
    err = np.array(err)
    sig = 0.005 * np.mean(ft.f_doppler_hz)
    limit = math.sqrt(sig / (4 * math.sqrt(math.pi) * 0.01))      # centroid std, Hz
    assert abs(err.mean()) < 4 * limit / math.sqrt(err.size)
    assert np.sqrt(np.mean(err ** 2)) < 2.5 * limit
    assert np.ptp(ft.f_doppler_hz) > 20 * limit                     # the chirp is large


def test_instantaneous_frequency_of_a_narrow_line():
    """With a very long correlation length the signal is a pure chirp: its phase rate is
    2 v(t) cos(theta) / lambda exactly."""
    v = (np.array([0.0, 0.1, 0.2]), np.array([0.1, 0.3, 0.2]))
    x, truth = _clean(v, duration=0.2, rel_width=1e-5, seed=1)
    z = signal.hilbert(x.astype(float))
    f_inst = np.diff(np.unwrap(np.angle(z))) * FS / (2 * np.pi)
    t = (np.arange(f_inst.size) + 1.0) / FS
    want = doppler_hz(np.interp(t, *v), wavelength_m=1.55e-6, beam_angle_deg=80.0)
    err = (f_inst - want)[2000:-2000]
    smooth = np.convolve(err, np.ones(200) / 200, mode="valid")
    assert np.sqrt(np.mean(smooth ** 2)) < 5.0                # Hz, of 22..67 kHz
    np.testing.assert_allclose(truth.f_doppler_hz, doppler_hz(
        np.interp(truth.t, *v), wavelength_m=1.55e-6, beam_angle_deg=80.0), rtol=1e-9)


def test_frequency_shift_gives_direction():
    v = -2.0
    x, truth = _clean(v, duration=0.3, f_shift_hz=700e3)
    line = 700e3 + _fd(v)
    assert truth.f_line_hz[0] == pytest.approx(line)
    c, _ = _moments(x, FS, band=(line - 30e3, line + 30e3))
    assert c == pytest.approx(line, abs=100)
    with pytest.raises(InputError, match="f_shift_hz: frequency shift"):
        _clean(-4.0, f_shift_hz=700e3)


def test_aliasing_refused():
    with pytest.raises(InputError, match=r"sample_rate_hz: sample rate too low"):
        simulate_capture(duration_s=0.01, sample_rate_hz=FS, speed_mps=5.0)
    with pytest.raises(InputError, match="rel_width"):
        simulate_capture(duration_s=0.01, sample_rate_hz=FS, speed_mps=1.0, rel_width=-1)
    with pytest.raises(InputError, match="speed_mps"):
        simulate_capture(duration_s=0.01, sample_rate_hz=FS, speed_mps="fast")


def test_dc_rin_and_flicker_noise():
    kw = dict(duration_s=1.0, sample_rate_hz=FS, speed_mps=2.0, quantize=False, seed=6)
    clean, _ = simulate_capture(snr_db=math.inf, dc_v=0.3, **kw)
    assert np.mean(clean) == pytest.approx(0.3, abs=1e-3)
    # RIN adds white noise of PSD 10^(RIN/10) dc^2
    base, tr = simulate_capture(snr_db=math.inf, dc_v=0.3, rin_db_hz=-110.0, **kw)
    rin = base.astype(float) - clean
    assert np.var(rin) == pytest.approx(1e-11 * 0.09 * FS / 2, rel=0.02)


def test_flicker_noise_spectrum():
    """1/f noise: PSD N_w f_c / f (Keshner 1982), from the model and from a realisation."""
    fc = 5e3
    kw = dict(duration_s=2.0, sample_rate_hz=FS, speed_mps=2.0, quantize=False, seed=6,
              snr_db=-40.0)
    plan = sim._plan(kw["duration_s"], FS, 2.0, {**{k: v for k, v in kw.items()
                                                  if k not in ("duration_s", "sample_rate_hz",
                                                               "speed_mps")},
                                                 "flicker_corner_hz": fc})
    fl = sim._Flicker(plan)
    assert len(fl.tiers) >= 2                                       # multirate
    n_w = plan.noise_rms ** 2 / (FS / 2)
    f = np.logspace(math.log10(30.0), math.log10(6 * fc), 200)     # 30 f_min .. 6 f_c
    np.testing.assert_allclose(fl.model_psd(f), n_w * fc / f, rtol=0.03)
    # the numba AR(1) bank equals its NumPy twin
    w = np.random.default_rng(1).standard_normal((3000, 4), dtype=np.float32)
    al, be = np.array([0.9, 0.99, 0.999, 0.5]), np.array([1.0, 0.1, 0.01, 2.0])
    s1, s2 = np.array([0.1, -0.2, 0.3, 0.0]), np.array([0.1, -0.2, 0.3, 0.0])
    np.testing.assert_allclose(sim._ar1_bank(w, al, be, s1),
                               sim._ar1_bank(w, al, be, s2, use_numba=False), rtol=1e-10)
    np.testing.assert_allclose(s1, s2, rtol=1e-10)
    from ldvsig._kernels import interp_add

    grid = np.random.default_rng(2).standard_normal(65)
    o1, o2 = np.ones(64 * 16), np.ones(64 * 16)
    interp_add(grid, 16, o1)
    sim._interp_add_numpy(grid, 16, o2)
    np.testing.assert_allclose(o1, o2, rtol=1e-12)
    # the whole 1/f stage, numba against NumPy
    f1 = sim._Flicker(plan).block(0, 5000)
    f2 = sim._Flicker(plan).block(0, 5000, use_numba=False)
    np.testing.assert_allclose(f1, f2, rtol=1e-5, atol=1e-7 * np.std(f2))
    white, _ = simulate_capture(**kw)
    pink, _ = simulate_capture(flicker_corner_hz=fc, **kw)
    f, p = signal.welch(pink.astype(float) - white, fs=FS, nperseg=1 << 16)
    for lo in (30, 100, 300, 1e3, 3e3, 1e4, 3e4):
        m = (f >= lo) & (f < 3 * lo)
        assert np.mean(p[m]) == pytest.approx(np.mean(n_w * fc / f[m]), rel=0.2), lo


def test_reproducible_and_streams_equal_memory(tmp_path):
    kw = dict(duration_s=0.6, sample_rate_hz=FS, speed_mps=(np.array([0, 0.6]),
                                                           np.array([1.0, 3.0])),
              seed=12, dropouts=[(0.2, 0.25)], snr_db=-10)
    a, ta = simulate_capture(**kw)
    b, _ = simulate_capture(**kw)
    np.testing.assert_array_equal(a, b)
    c, _ = simulate_capture(**{**kw, "seed": 13})
    assert not np.array_equal(a, c)
    for name in ("s.h5", "s.sigmf-meta", "s.npy"):
        info, tr = write_simulated_capture(tmp_path / name, **kw)
        with open_capture(tmp_path / name) as r:
            np.testing.assert_array_equal(r.read_raw(0, r.info.n_samples), a)
            assert r.info.volts_per_count == ta.attrs["volts_per_count"]
        back = read_truth(tmp_path / name)
        np.testing.assert_array_equal(back.t, ta.t)
        np.testing.assert_array_equal(back.speed_mps, ta.speed_mps)
        np.testing.assert_array_equal(back.dropout, ta.dropout)
        assert back.attrs["rel_width"] == 0.005 and back.attrs["seed"] == 12
        assert back.attrs["snr_db"] == -10
    assert (tmp_path / "s.truth.h5").exists()


def test_block_size_does_not_change_the_signal(monkeypatch):
    """The speckle field and carrier are seamless across generation blocks."""
    v = (np.array([0.0, 0.3]), np.array([2.0, 3.0]))
    a, _ = _clean(v, duration=0.3, seed=4)
    monkeypatch.setattr(sim, "BLOCK", 1 << 14)
    b, _ = _clean(v, duration=0.3, seed=4)
    np.testing.assert_allclose(a, b, atol=1e-4 * np.std(a))


def test_frame_truth_constant_speed():
    _, truth = simulate_capture(duration_s=0.1, sample_rate_hz=FS, speed_mps=3.0,
                                start_time_s=100.0)
    ft = frame_truth(truth, rate_hz=50)
    np.testing.assert_allclose(ft.t, 100.01 + 0.02 * np.arange(5))
    np.testing.assert_allclose(ft.velocity_mps, 3.0, rtol=1e-12)
    np.testing.assert_allclose(ft.f_doppler_hz, _fd(3.0), rtol=1e-12)
    np.testing.assert_allclose(ft.width_hz, 0.005 * _fd(3.0), rtol=1e-12)
    sub = frame_truth(truth, rate_hz=200, start_time_s=100.05, duration_s=0.02)
    assert sub.t.size == 4 and sub.t[0] == pytest.approx(100.0525)
    assert correlation_length_m(wavelength_m=1.55e-6, beam_angle_deg=80,
                                rel_width=0.005) == pytest.approx(142.06e-6, rel=1e-4)


def test_numba_pipeline_equals_numpy_pipeline():
    """The whole generator with every option, numba kernels against their NumPy twins."""
    kw = dict(duration_s=0.03, sample_rate_hz=FS, speed_mps=(np.array([0, 0.03]),
                                                            np.array([-1.0, 2.0])),
              f_shift_hz=500e3, dropouts=[(0.01, 0.012)], dc_v=0.05, rin_db_hz=-130.0,
              flicker_corner_hz=2e3, snr_db=-5.0, seed=17)
    a, ta = simulate_capture(**kw)
    b, tb = simulate_capture(_use_numba=False, **kw)
    assert np.max(np.abs(a.astype(int) - b)) <= 1 and np.mean(a != b) < 1e-3
    np.testing.assert_array_equal(ta.speed_mps, tb.speed_mps)


def test_cli_simulate_capture(tmp_path, capsys):
    from ldvsig.cli import register, run

    csv = tmp_path / "v.csv"
    csv.write_text("t_s,speed_mps\n0,1.0\n0.05,2.0\n")
    out = tmp_path / "c.sigmf-meta"
    rc = run(["simulate", "capture", "-o", str(out), "--duration", "0.05", "--sample-rate",
              "2e6", "--speed-profile", str(csv), "--dropout", "0.01:0.02", "--seed", "3",
              "--start-time", "7"], [register])
    assert rc == 0 and "wrote" in capsys.readouterr().out
    with open_capture(out) as r:
        assert r.info.n_samples == 100_000 and r.info.start_time_s == 7.0
    tr = read_truth(out)
    np.testing.assert_allclose(tr.speed_mps, 1.0 + 20.0 * (tr.t - 7.0), rtol=1e-9)
    np.testing.assert_allclose(tr.dropout_intervals, [[7.01, 7.02]])
    assert tr.attrs["seed"] == 3
    rc = run(["simulate", "capture", "-o", str(tmp_path / "x.h5"), "--dropout", "5"],
             [register])
    assert rc == 2 and "--dropout: expected START:STOP" in capsys.readouterr().err


def test_beam_line_model_shifts_and_skews_the_line_as_its_geometry_predicts():
    # an exaggerated beam (45 deg, 0.1 rad divergence): the ray-angle spread lowers the mean
    # Doppler by divergence^2 / 4 = 2500 ppm and gives a 3.5 % line with a low-frequency
    # tail; the Gaussian model of the same width keeps its mean at f_D.  Centroids of the
    # capture's averaged PSD: speckle scatter ~170 ppm per model, 2500 ppm apart.
    from ldvsig.simulate import beam_line_spectrum
    from ldvsig.spectrum import Welch

    line = beam_line_spectrum(wavelength_m=1.55e-6, beam_angle_deg=45.0, divergence_rad=0.1)
    assert line.mean_ratio - 1 == pytest.approx(-0.1 ** 2 / 4, rel=0.01)
    assert line.rel_width == pytest.approx(0.1 / (2 * math.sqrt(2)), rel=0.01)
    assert line.skewness < -0.05
    kw = dict(duration_s=0.25, sample_rate_hz=8e6, speed_mps=1.5, beam_angle_deg=45.0,
              snr_db=math.inf, seed=4, quantize=False)
    beam, tb = simulate_capture(line_model="beam", divergence_rad=0.1, **kw)
    gauss, tg = simulate_capture(rel_width=line.rel_width, **kw)
    assert tb.attrs["line_mean_ratio"] == pytest.approx(line.mean_ratio)
    assert tb.attrs["rel_width"] == pytest.approx(line.rel_width)
    f0 = float(tb.f_doppler_hz[0])
    w = Welch(8e6, nperseg=2048)
    cents, skews = [], []
    for x in (beam, gauss):
        p = w(x).astype(float)
        m = (w.freqs_hz > 0.7 * f0) & (w.freqs_hz < 1.3 * f0)
        f, pm = w.freqs_hz[m], p[m]
        c = np.sum(f * pm) / np.sum(pm)
        cents.append(c / f0 - 1)
        sd = math.sqrt(np.sum((f - c) ** 2 * pm) / np.sum(pm))
        skews.append(np.sum((f - c) ** 3 * pm) / np.sum(pm) / sd ** 3)
    assert abs(cents[1]) < 6e-4                               # Gaussian: mean at f_D
    assert cents[0] - cents[1] == pytest.approx(line.mean_ratio - 1, abs=7e-4)
    assert skews[0] < skews[1] - 0.03


def test_heave_moves_the_carrier_by_tan_theta_and_the_truth_records_the_reading():
    kw = dict(duration_s=0.2, sample_rate_hz=FS, speed_mps=3.0, seed=2, snr_db=math.inf)
    x, tr = simulate_capture(heave_mps=0.05, heave_hz=5.0, **kw)
    tan = math.tan(math.radians(80.0))
    expect = 3.0 - tan * 0.05 * np.sin(2 * np.pi * 5.0 * (tr.t - tr.t[0]))
    np.testing.assert_allclose(tr.speed_mps, expect, atol=1e-9)
    # the carrier: the spectral centroid of the 10 ms frame at the heave's peak (t = 50 ms)
    ft = frame_truth(tr, rate_hz=100.0)
    k = int(np.argmin(ft.velocity_mps))
    assert ft.velocity_mps[k] == pytest.approx(3.0 - tan * 0.05, abs=0.02)
    seg = x[k * 20000:(k + 1) * 20000].astype(float)
    spec = np.abs(np.fft.rfft(seg * np.hanning(seg.size), 1 << 16)) ** 2
    f = np.fft.rfftfreq(1 << 16, 1 / FS)
    cen = np.sum(f * spec) / np.sum(spec)
    assert cen == pytest.approx(ft.f_doppler_hz[k], rel=0.01)
