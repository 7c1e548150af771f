"""Linearity of the estimated Doppler frequency in speed (bias only: expected Welch PSDs).

The pipeline's per-frame analysis run on the *expected* PSD of a line (its mean
spectrum through the window's kernel, :func:`ldvsig.spectrum.expected_psd`) has
no speckle scatter, so a bias of a few ppm shows; ``benchmarks/linearity.py``
prints the full tables and the Monte Carlo through ``ldv process``.
"""

import math

import numpy as np
import pytest
from fakes import ExpectedWelch, ensemble_info

from ldvsig.pipeline import ProcessConfig, _welch, analyse_frames, plan_capture
from ldvsig.simulate import beam_line_spectrum, doppler_hz
from ldvsig.spectrum import Welch, expected_psd

FS, WL, THETA = 20e6, 1.55e-6, 80.0


def test_expected_psd_is_the_mean_welch_psd_of_a_line():
    # a tone of random phase on the kernel grid: its mean Welch PSD is (A^2/2) |W|^2 scaled
    fs, nper = 1e6, 256
    w = Welch(fs, nperseg=nper, window=("tukey", 0.25), noverlap=32)
    f0 = 1001 * fs / (nper * 32)
    rng = np.random.default_rng(0)
    t = np.arange(nper * 12) / fs
    mean = np.mean([w(np.cos(2 * np.pi * f0 * t + rng.uniform(0, 2 * np.pi)))
                    for _ in range(64)], axis=0)
    e = expected_psd(w, [f0], [1.0], line_power=0.5, noise_density=0.0)
    k = int(np.argmax(e))
    np.testing.assert_allclose(mean[k - 4:k + 5], e[k - 4:k + 5], rtol=2e-3)
    assert e.sum() * w.df_hz == pytest.approx(0.5, rel=1e-6)  # the line's power
    white = expected_psd(w, [f0], [1.0], line_power=0.0, noise_density=3e-9)
    np.testing.assert_allclose(white, 3e-9)


def _dummy(n):
    """Stand-in samples for the analysis (its Welch returns the expected PSD): white noise,
    so that sample-level checks (constant, clipped, bursts) see an ordinary frame."""
    rng = np.random.default_rng(0)
    return (rng.standard_normal((1, n)) * 1000).astype(np.int16)


def _bias(config, speeds, line=None, rel=0.005, refined=None):
    """f_est / f_D - 1 of analyse_frames on the expected PSD of each speed's line
    (``refined``: a list to which the segment lengths of narrow-line re-estimates go)."""
    pl = plan_capture(ensemble_info(), config)
    welch = _welch(FS, config, pl["frame_len"], pl["band_hz"])
    delta = FS / (welch.nfft * 32)
    k0 = 4 * math.pi * math.cos(math.radians(THETA)) / WL
    out = []
    for v in speeds:
        fd = float(doppler_hz(v, wavelength_m=WL, beam_angle_deg=THETA))
        if line is None:
            f = np.arange(round(fd * (1 - 9 * rel) / delta), round(fd * (1 + 9 * rel) / delta))
            f = f * delta
            p = np.exp(-0.5 * ((f - fd) / (rel * fd)) ** 2)
        else:
            f = np.arange(math.ceil(v * (k0 + line.kappa_rad_m[0]) / (2 * math.pi) / delta),
                          math.floor(v * (k0 + line.kappa_rad_m[-1]) / (2 * math.pi) / delta))
            f = f * delta
            p = np.interp(2 * math.pi * f / v - k0, line.kappa_rad_m, line.density)
        psd = expected_psd(welch, f, p, line_power=0.1, noise_density=1.0 / (FS / 2))

        def fine(n, f=f, p=p, v=v):  # the longer-segment Welch of a narrow line's re-estimate
            if refined is not None:
                refined.append((v, n))
            w = _welch(FS, config.replace(nperseg=n), pl["frame_len"], pl["band_hz"])
            return ExpectedWelch(w, expected_psd(w, f, p, line_power=0.1,
                                             noise_density=1.0 / (FS / 2)))

        res = analyse_frames(_dummy(pl["frame_len"]), FS, config, band_hz=pl["band_hz"],
                             welch=ExpectedWelch(welch, psd), fine_welch=fine)
        out.append(float(res.f_hz[0]) / fd - 1)
    return np.array(out)


def test_default_estimate_is_linear_in_speed_to_20_ppm_from_1_to_30_mps():
    # 1..30 m/s, Gaussian 0.5 % line and the diffraction-limited beam's asymmetric line,
    # whose mean sits divergence^2/4 lower (1.6 ppm at 80 deg): after the scale fit of a
    # bench calibration the nonlinearity is far under 20 ppm.  Below ~3.5 m/s the line
    # (1.1 kHz rms at 1 m/s) is narrower than 0.8 of a 4.9 kHz bin of the auto-sized
    # 4096-point Welch: such frames are re-estimated on 4x (8x capped) longer segments,
    # and the Whittle fit models lines under a bin as the Gaussian convolved with the
    # window's kernel -- the estimate no longer scallops with the line's place between bins
    # (it did by -390..+270 ppm within 1.00-1.01 m/s)
    speeds = [1.0, 1.0025, 1.005, 1.0075, 2.0, 3.0, 5.0, 7.5, 12.0, 20.0, 30.0]
    cfg = ProcessConfig()
    beam = beam_line_spectrum(wavelength_m=WL, beam_angle_deg=THETA, rel_width=0.005)
    for line in (None, beam):
        b = _bias(cfg, speeds, line=line)
        assert np.max(np.abs(b - b.mean())) < 2e-6, b
        if line is None:
            assert np.max(np.abs(b)) < 1e-6, b
    # with the segment length given (no re-estimate) the kernel model alone keeps it linear
    b = _bias(cfg.replace(nperseg=4096), [1.0, 1.0025, 1.005, 2.0, 3.0, 30.0])
    assert np.max(np.abs(b)) < 1e-6, b
    # the earlier workaround stays bias-free
    fine = _bias(cfg.replace(estimator="whittle", nperseg=16384), [1.0, 1.005, 3.0, 30.0])
    assert np.max(np.abs(fine)) < 3e-6, fine


def test_only_narrow_lines_are_reestimated_on_longer_segments():
    # 0.5 % lines: 0.23 bins at 1 m/s -> 16384 (32768 would leave fewer than 16 segments
    # in a 400 000-sample frame), 0.69 bins at 3 m/s -> 8192, 1.15 bins at 5 m/s and up:
    # the frame's own 4096-point PSD, no extra cost
    refined = []
    _bias(ProcessConfig(), [1.0, 3.0, 5.0, 25.0], refined=refined)
    assert refined == [(1.0, 16384), (3.0, 8192)]
    refined = []
    _bias(ProcessConfig(nperseg=4096), [1.0], refined=refined)  # a given segment length
    assert refined == []
