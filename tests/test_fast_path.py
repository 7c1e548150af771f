"""The fast signal path (pyfftw plans, numba kernels, threads) against a plain reference."""

import math
import subprocess
import sys

import numpy as np
import pytest

import ldvsig.spectrum as spectrum
from ldvsig.pipeline import ProcessConfig, process_capture
from ldvsig.simulate import write_simulated_capture


def test_import_pyfftw_skips_the_dask_and_fftpack_wrappers_only():
    # in a fresh interpreter: pyfftw without dask.array / scipy.fftpack, both importable
    # after, and its plans transform like numpy
    code = (
        "import sys, numpy as np\n"
        "from ldvsig.spectrum import import_pyfftw\n"
        "p = import_pyfftw()\n"
        "assert 'dask.array' not in sys.modules and 'scipy.fftpack' not in sys.modules\n"
        "a = p.empty_aligned(64, dtype=np.float32); b = p.empty_aligned(33, dtype=np.complex64)\n"
        "f = p.FFTW(a, b, flags=('FFTW_ESTIMATE',))\n"
        "a[:] = np.arange(64) % 7\n"
        "f()\n"
        "np.testing.assert_allclose(b, np.fft.rfft(np.arange(64) % 7), rtol=1e-5, atol=1e-4)\n"
        "import scipy.fftpack\n"
        "assert import_pyfftw() is p\n"
        "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    path = tmp_path_factory.mktemp("fast") / "cap.h5"
    write_simulated_capture(path, duration_s=0.6, sample_rate_hz=10e6,
                            speed_mps=("ramp", 5.0, 8.0), snr_db=-10.0, seed=3,
                            dropouts=[(0.3, 0.36)])
    return path


@pytest.mark.parametrize("estimator", ["moment", "whittle"])
def test_fast_pipeline_equals_plain_reference(capture, monkeypatch, estimator):
    # fast: pyfftw plans (float32, FFTW_MEASURE wisdom), 2 threads, small chunks;
    # plain: scipy.fft, one thread, one chunk.  Same frames valid, estimates equal to
    # float32 FFT rounding (the two libraries round differently: ~1e-7 of the PSD)
    cfg = ProcessConfig(estimator=estimator, max_speed_mps=15.0)
    fast = process_capture(capture, cfg.replace(workers=2, chunk_s=0.1))
    monkeypatch.setattr(spectrum, "HAVE_PYFFTW", False)
    plain = process_capture(capture, cfg.replace(workers=1, chunk_s=10.0))
    assert len(fast.t) == len(plain.t) == 30
    np.testing.assert_array_equal(fast.t, plain.t)
    np.testing.assert_array_equal(fast.valid, plain.valid)
    assert 20 <= fast.valid.sum() < 30  # the dropout's frames are invalid
    v = fast.valid
    np.testing.assert_allclose(fast.f_doppler_hz[v], plain.f_doppler_hz[v], rtol=1e-7)
    np.testing.assert_allclose(fast.velocity_sigma_mps[v], plain.velocity_sigma_mps[v],
                               rtol=1e-4)
    assert math.isclose(float(np.nanmean(fast.snr_db)), float(np.nanmean(plain.snr_db)),
                        rel_tol=1e-5)


def _floor_profile_loop(psd, f, *, keep, n_averages, rel=0.1, min_bins=12):
    """Plain reference: the trimmed floor block by block, np.interp frame by frame."""
    nb = len(f)
    edges = [0]
    while edges[-1] < nb:
        a = edges[-1]
        b = max(int(np.searchsorted(f, max(f[a], f[1] - f[0]) * (1.0 + rel))), a + min_bins)
        edges.append(nb if nb - b < min_bins else min(b, nb))
    centres, levels = [], []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        m = keep[a:b]
        if m.sum() >= 4:
            levels.append(spectrum.noise_floor(psd[:, a:b][:, m], band=slice(None),
                                               method="trimmed", n_averages=n_averages))
            centres.append(float(np.mean(f[a:b][m])))
    ll = np.log(np.asarray(levels).T)
    lc, lf = np.log(centres), np.log(f)
    out = np.empty(psd.shape)
    for k in range(psd.shape[0]):
        v = np.interp(lf, lc, ll[k])
        lo, hi = lf < lc[0], lf > lc[-1]
        v[lo] = ll[k, 0] + (ll[k, 1] - ll[k, 0]) / (lc[1] - lc[0]) * (lf[lo] - lc[0])
        v[hi] = ll[k, -1] + (ll[k, -1] - ll[k, -2]) / (lc[-1] - lc[-2]) * (lf[hi] - lc[-1])
        out[k] = np.exp(v)
    return out


def test_vectorised_floor_profile_equals_the_block_loop():
    from ldvsig.pipeline import floor_profile

    rng = np.random.default_rng(1)
    f = (23 + np.arange(1900)) * 4882.8125
    psd = (rng.gamma(40, 1 / 40, (25, f.size)) * (1 + 3e5 / f)).astype(np.float32)
    psd[3, 800:820] *= 30  # a line
    psd[5] = np.nan        # a bad frame stays NaN
    for keep in (np.ones(f.size, bool), (f < 2e6) | (f > 2.3e6)):  # (a shift's hole)
        fast = floor_profile(psd, f, keep=keep, n_averages=40.0)
        ref = _floor_profile_loop(psd, f, keep=keep, n_averages=40.0)
        np.testing.assert_array_equal(np.isnan(fast), np.isnan(ref))
        ok = ~np.isnan(ref)
        np.testing.assert_allclose(fast[ok], ref[ok], rtol=2e-6)
