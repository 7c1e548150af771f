"""Quadrature (I/Q) detection: two-sided spectra, signed Doppler, a reversing vehicle.

A complex capture ``I + jQ`` keeps the sign of the Doppler shift, so the
velocity track reads negative speed while reversing, without an
acousto-optic frequency shift.
"""

from __future__ import annotations

import contextlib
import io

import h5py
import numpy as np
import pytest
import scipy.signal

from ldvsig.errors import InputError
from ldvsig.spectrum import Welch


def _ldv(*args):
    from nav import cli

    err = io.StringIO()
    with contextlib.redirect_stderr(err), pytest.raises(SystemExit) as ex:
        cli.main([str(a) for a in args])
    return ex.value.code or 0, err.getvalue()


@pytest.mark.parametrize("window,noverlap", [("hann", 256), (("tukey", 0.25), 64)])
def test_two_sided_welch_equals_scipy(window, noverlap):
    rng = np.random.default_rng(2)
    n, fs = 9000, 2e6
    t = np.arange(n) / fs
    x = (rng.standard_normal((2, n)) + 1j * rng.standard_normal((2, n))
         + 4 * np.exp(-2j * np.pi * 3.1e5 * t)).astype(np.complex64)
    w = Welch(fs, nperseg=512, noverlap=noverlap, window=window, return_onesided=False)
    p = w(x)
    f, ps = scipy.signal.welch(x.astype(np.complex128), fs, window=window, nperseg=512,
                               noverlap=noverlap, return_onesided=False)
    np.testing.assert_allclose(w.freqs_hz, np.fft.fftshift(f), rtol=1e-12)
    np.testing.assert_allclose(p, np.fft.fftshift(ps, axes=-1), rtol=2e-4,
                               atol=1e-6 * ps.max())
    assert w.freqs_hz[np.argmax(p[0])] == pytest.approx(-3.1e5, abs=w.df_hz)
    with pytest.raises(InputError, match="real numbers for a one-sided spectrum"):
        Welch(fs, nperseg=512)(x)


def test_reversing_vehicle_reads_negative_speed(tmp_path):
    """``ldv simulate capture --iq --speed-profile ramp:4:-4`` -> ``ldv process``: signed track.

    4 m/s forward decelerating through standstill to 4 m/s reverse in 1 s
    (8 m/s^2), 2.5 MS/s int16 I/Q pairs, seed 11.  Valid frames away from
    standstill (|v| > 0.6 m/s) have the sign of the truth, the reverse half
    reads negative, and the error of valid frames matches that of a real
    capture under the same acceleration (rms ~2.5 cm/s, median ~1 cm/s).
    """
    from ldvsig.simulate import frame_truth, read_truth
    from ldvsig.track import load_track

    cap, out = tmp_path / "rev.h5", tmp_path / "track.h5"
    status, err = _ldv("simulate", "capture", "-o", cap, "--iq", "--duration", 1.0,
                       "--sample-rate", 2.5e6, "--speed-profile", "ramp:4:-4", "--seed", 11)
    assert status == 0, err
    with h5py.File(cap) as f:
        assert f["capture/adc"].shape == (2_500_000, 2)
    status, err = _ldv("process", cap, "-o", out, "--max-speed", 5)
    assert status == 0, err
    tk = load_track(out)
    ft = frame_truth(read_truth(cap), rate_hz=tk.rate_hz)
    v, ok, vt = tk.velocity_mps, tk.valid, ft.velocity_mps[:len(tk)]
    away = np.abs(vt) > 0.6
    assert np.all(np.sign(v[ok & away]) == np.sign(vt[ok & away]))
    rev = vt < -0.6
    assert np.count_nonzero(ok & rev) >= 0.6 * np.count_nonzero(rev)
    assert np.all(v[ok & rev] < 0)
    assert ok[np.abs(vt) > 1.0].mean() >= 0.75
    err_v = (v - vt)[ok]
    assert np.sqrt(np.mean(err_v ** 2)) < 0.05
    assert np.median(np.abs(err_v)) < 0.02
    # sigma is honest on both sides: normalised errors of the same size forward and reverse
    z = (v - vt) / tk.velocity_sigma_mps
    fwd = ok & (vt > 0.6)
    assert 0.3 < np.std(z[ok & rev]) / np.std(z[fwd]) < 3


def test_calibration_keeps_the_sign(tmp_path):
    from ldvsig.ldv_params import Calibration
    from ldvsig.pipeline import ProcessConfig, process_capture
    from ldvsig.simulate import write_simulated_capture

    cap = tmp_path / "rev.sigmf-meta"
    write_simulated_capture(cap, duration_s=0.4, sample_rate_hz=2.5e6, iq=True, seed=3,
                            speed_mps=("ramp", -3.0, -1.5))
    cfg = ProcessConfig(max_speed_mps=5.0)
    nominal = process_capture(cap, cfg)
    cal = process_capture(cap, cfg.replace(calibration=Calibration(scale_error=0.02)))
    assert nominal.valid.mean() > 0.9 and np.all(nominal.velocity_mps[nominal.valid] < -1.0)
    np.testing.assert_array_equal(cal.valid, nominal.valid)
    np.testing.assert_allclose(cal.velocity_mps, nominal.velocity_mps / 1.02, rtol=1e-12)


def test_tone_estimators_refuse_iq(tmp_path):
    from ldvsig.capture import write_capture

    rng = np.random.default_rng(0)
    cap = tmp_path / "iq.npy"
    write_capture(cap, rng.integers(-100, 100, (200_000, 2)).astype(np.int16),
                  sample_rate_hz=2e6, start_time_s=0.0, wavelength_m=1.55e-6,
                  beam_angle_deg=80.0)
    status, err = _ldv("process", cap, "-o", tmp_path / "t.h5", "--estimator", "parabolic")
    assert status == 2 and "tone estimators need real samples" in err, err


def test_iq_imbalance_does_not_flip_the_sign(tmp_path):
    """A real quadrature receiver: gain and phase imbalance and DC offsets on I and Q.

    ``Q' = g (Q cos(phi) + I sin(phi)) + dc_q``, ``I' = I + dc_i``: the line gets a
    mirror image at ``-f_D`` weaker by the image rejection ratio
    ``(1 + 2 g cos(phi) + g^2) / (1 - 2 g cos(phi) + g^2)`` (14 dB for g = 1.3,
    phi = 15 deg; e.g. Razavi, *RF Microelectronics*, 2nd ed., 2012, sec. 4.2.4).
    Speckle fades the line and its image together, so the image never wins: the
    track keeps the sign and the accuracy of the balanced receiver.
    """
    from ldvsig.capture import write_capture
    from ldvsig.pipeline import ProcessConfig, process_capture
    from ldvsig.simulate import frame_truth, simulate_capture

    x, truth = simulate_capture(duration_s=1.0, sample_rate_hz=2.5e6, iq=True, seed=11,
                                speed_mps=("ramp", 4.0, -4.0))
    g, phi = 1.3, np.radians(15.0)
    i, q = x[:, 0].astype(float), x[:, 1].astype(float)
    y = np.stack([i + 100.0, g * (q * np.cos(phi) + i * np.sin(phi)) + 200.0], axis=-1)
    cap = tmp_path / "imbalanced.h5"
    write_capture(cap, np.rint(y).clip(-32768, 32767).astype(np.int16), sample_rate_hz=2.5e6,
                  start_time_s=0.0, wavelength_m=1.55e-6, beam_angle_deg=80.0,
                  volts_per_count=2.0 ** -15)
    tk = process_capture(cap, ProcessConfig(max_speed_mps=5.0))
    ft = frame_truth(truth, rate_hz=tk.rate_hz)
    v, ok, vt = tk.velocity_mps, tk.valid, ft.velocity_mps[:len(tk)]
    away = np.abs(vt) > 0.6
    assert np.all(np.sign(v[ok & away]) == np.sign(vt[ok & away]))
    assert ok[np.abs(vt) > 1.0].mean() >= 0.75
    assert np.sqrt(np.mean((v - vt)[ok] ** 2)) < 0.05
