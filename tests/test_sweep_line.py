"""Lines smeared by a sweep within the frame (heave at low speed): the frame-mean Doppler.

On the expected Welch PSD of a frame whose line-of-sight speed moves with vertical
motion (heave 0.05 m/s at 1.5 Hz, beam at 80 deg: the Doppler sweeps by several line
widths within a 20 ms frame at 1 m/s), the default estimate must be the frame-mean
Doppler -- the power-weighted centroid of the frame's time-averaged line -- and not the
Gaussian fit's centre, which follows the densest part of the sweep (+425 ppm in the
frame at phase 1/8, 1 m/s, before :mod:`ldvsig.sweep`).  Lines of the expected width
keep their Whittle estimate bit for bit.
"""

import math

import numpy as np
import pytest
from fakes import ExpectedWelch, ensemble_info

from ldvsig import sweep
from ldvsig.pipeline import ProcessConfig, _welch, analyse_frames, plan_capture
from ldvsig.simulate import doppler_hz
from ldvsig.spectrum import expected_psd

FS, WL, THETA = 20e6, 1.55e-6, 80.0
N0 = 1.0 / (FS / 2)  # white floor of unit variance
PS = 0.1  # line power: -10 dB full band


def _dummy(n):
    rng = np.random.default_rng(0)
    return (rng.standard_normal((1, n)) * 1000).astype(np.int16)


def _heave_line(v, phase, delta, *, rel=0.005, amp=0.05, fh=1.5, t_frame=0.02, n_t=64):
    """The frame's time-averaged line (a Gaussian of ``rel`` times the instantaneous
    Doppler, at 64 instants) on a grid of ``delta`` Hz, and its frame-mean Doppler."""
    t = (np.arange(n_t) + 0.5) / n_t * t_frame
    vr = v - math.tan(math.radians(THETA)) * amp * np.sin(2 * np.pi * (fh * t + phase))
    fd = np.asarray(doppler_hz(vr, wavelength_m=WL, beam_angle_deg=THETA), float)
    f = np.arange(math.floor(fd.min() * (1 - 9 * rel) / delta),
                  math.ceil(fd.max() * (1 + 9 * rel) / delta)) * delta
    p = np.zeros(f.size)
    for fi in fd:
        g = np.exp(-0.5 * ((f - fi) / (rel * fi)) ** 2)
        p += g / g.sum() / n_t
    return f, p, float(np.sum(f * p))


def _analyse(f, p, config=None):
    config = config or ProcessConfig()
    pl = plan_capture(ensemble_info(), config)
    welch = _welch(FS, config, pl["frame_len"], pl["band_hz"])
    psd = expected_psd(welch, f, p, line_power=PS, noise_density=N0)

    def fine(n):  # the longer-segment Welch of the narrow-line re-estimate
        w = _welch(FS, config.replace(nperseg=n), pl["frame_len"], pl["band_hz"])
        return ExpectedWelch(w, expected_psd(w, f, p, line_power=PS, noise_density=N0))

    return analyse_frames(_dummy(pl["frame_len"]), FS, config, band_hz=pl["band_hz"],
                          welch=ExpectedWelch(welch, psd), fine_welch=fine)


def _delta():
    cfg = ProcessConfig()
    pl = plan_capture(ensemble_info(), cfg)
    return FS / (_welch(FS, cfg, pl["frame_len"], pl["band_hz"]).nfft * 32)


@pytest.mark.parametrize("v, phases", [(1.0, (0.0, 0.125, 0.375, 0.5, 0.875)),
                                       (2.0, (0.0, 0.0625, 0.125, 0.4375, 0.5))])
def test_heave_frame_estimate_is_the_frame_mean_doppler(v, phases):
    # the Whittle fit alone was off by +110, +425, +368, +49, -119 ppm (1 m/s) and
    # +54, +99, +131, +80, +19 ppm (2 m/s) at these phases (beam line; similar here)
    delta = _delta()
    for ph in phases:
        f, p, f_mean = _heave_line(v, ph, delta)
        res = _analyse(f, p)
        assert res.ok[0]
        assert res.f_hz[0] / f_mean - 1 == pytest.approx(0.0, abs=1e-6), (v, ph)
        # the sigma is the centroid's, larger than the centre's on a resolved line
        assert 1e-4 < res.sigma_f_hz[0] / f_mean < 2e-3


def test_heave_bias_averages_out_over_the_phase():
    # 16 heave phases at 1 m/s: mean bias +105 ppm before (whittle), now a few ppm (frames
    # whose width is only 5-25 % over the expected one are moved part of the way)
    delta = _delta()
    rel = []
    for ph in np.arange(16) / 16:
        f, p, f_mean = _heave_line(1.0, ph, delta)
        rel.append(_analyse(f, p).f_hz[0] / f_mean - 1)
    assert abs(np.mean(rel)) < 5e-6, rel
    assert np.max(np.abs(rel)) < 1e-4, rel  # (+425 ppm before, at phase 1/8)


def _heave_line_physical(v, phase, delta, *, rel=0.005, amp=0.05, fh=1.5, t_frame=0.02,
                         n_t=64):
    """As :func:`_heave_line`, but each instant's line has the width of the forward speed
    (the spot's transit, as in ldvsig.simulate) while its carrier follows the reading."""
    t = (np.arange(n_t) + 0.5) / n_t * t_frame
    vr = v - math.tan(math.radians(THETA)) * amp * np.sin(2 * np.pi * (fh * t + phase))
    fd = np.asarray(doppler_hz(vr, wavelength_m=WL, beam_angle_deg=THETA), float)
    s = rel * float(doppler_hz(v, wavelength_m=WL, beam_angle_deg=THETA))
    f = np.arange(math.floor((fd.min() - 9 * s) / delta),
                  math.ceil((fd.max() + 9 * s) / delta)) * delta
    p = np.zeros(f.size)
    for fi in fd:
        g = np.exp(-0.5 * ((f - fi) / s) ** 2)
        p += g / g.sum() / n_t
    return f, p, float(np.sum(f * p))


@pytest.mark.parametrize("v, bound", [(1.0, 20e-6), (2.0, 12e-6)])
def test_heave_bias_with_the_forward_speeds_line_width(v, bound, monkeypatch):
    # the physical line (its width set by the forward speed): over 16 heave phases the
    # Whittle fit alone is +33 ppm at 1 m/s (sd 163) and +2 ppm at 2 m/s (sd 40); with the
    # centroid -12.5 (sd 43) and -7.3 (sd 17).  Frames whose reading exceeds the forward
    # speed expect a wider line than they have and keep (part of) the fit's bias.
    delta = _delta()
    lines = [_heave_line_physical(v, ph, delta) for ph in np.arange(16) / 16]
    rel = np.array([_analyse(f, p).f_hz[0] / m - 1 for f, p, m in lines])
    assert abs(rel.mean()) < bound, rel
    assert rel.std() < 50e-6 if v == 1.0 else rel.std() < 20e-6
    monkeypatch.setattr(sweep, "correct_line_estimate", lambda est, *a, **k: est)
    rel0 = np.array([_analyse(f, p).f_hz[0] / m - 1 for f, p, m in lines])
    assert rel0.std() > 2.5 * rel.std()            # the fit alone scatters over the phase


def _gaussian(v, rel, delta):
    fd = float(doppler_hz(v, wavelength_m=WL, beam_angle_deg=THETA))
    f = np.arange(round(fd * (1 - 9 * rel) / delta), round(fd * (1 + 9 * rel) / delta)) * delta
    return f, np.exp(-0.5 * ((f - fd) / (rel * fd)) ** 2), fd


@pytest.mark.parametrize("v, rel", [(1.0, 0.005), (2.0, 0.005), (3.0, 0.005), (25.0, 0.01)])
def test_ordinary_line_keeps_its_whittle_estimate(v, rel, monkeypatch):
    # a line of the expected width at low speed, and a 1 % line at 25 m/s (not a slow
    # frame): the estimate is the Whittle fit's, bit for bit
    delta = _delta()
    f, p, fd = _gaussian(v, rel, delta)
    res = _analyse(f, p)
    monkeypatch.setattr(sweep, "correct_line_estimate", lambda est, *a, **k: est)
    ref = _analyse(f, p)
    assert res.f_hz[0] == ref.f_hz[0] and res.sigma_f_hz[0] == ref.sigma_f_hz[0]
    assert abs(res.f_hz[0] / fd - 1) < 1e-6


def test_noisy_ordinary_frames_at_25_mps_are_unchanged(monkeypatch):
    from ldvsig.simulate import simulate_capture

    cfg = ProcessConfig()
    pl = plan_capture(ensemble_info(), cfg)
    x, _ = simulate_capture(duration_s=0.1, sample_rate_hz=FS, speed_mps=25.0, rel_width=0.01,
                            snr_db=-20.0, seed=5, wavelength_m=WL, beam_angle_deg=THETA)
    x = x.reshape(-1, pl["frame_len"])
    res = analyse_frames(x, FS, cfg, band_hz=pl["band_hz"])
    monkeypatch.setattr(sweep, "correct_line_estimate", lambda est, *a, **k: est)
    ref = analyse_frames(x, FS, cfg, band_hz=pl["band_hz"])
    np.testing.assert_array_equal(res.f_hz, ref.f_hz)
    np.testing.assert_array_equal(res.sigma_f_hz, ref.sigma_f_hz)


def test_smear_weight_ramps_with_the_width_ratio_in_slow_frames_only():
    e = np.full(6, 1000.0)
    w = sweep.smear_weight(e * [0.9, 1.05, 1.15, 1.25, 2.0, np.nan], e, df_hz=2000.0)
    np.testing.assert_allclose(w, [0, 0, 0.5, 1, 1, 0], atol=1e-12)
    # an expected width of a bin or more: not a slow frame
    assert not np.any(sweep.smear_weight(e * 3, e, df_hz=1000.0))


def test_centroid_is_the_mean_of_a_skewed_line_and_its_sigma_is_honest():
    # a one-sided line (a sweep piling up at its slow end) on a white floor: the centroid
    # in a window centred on itself is the line's mean, whatever the floor's error; its
    # sigma matches the scatter over gamma-distributed PSDs (K averages, independent bins)
    k = np.arange(400, dtype=float)
    x = (k - 180.0) / 12.0
    line = np.where(x >= 0, 1.0 / np.sqrt(np.maximum(x, 1e-3) + 0.05), 0.0) * (x < 1)
    line = np.convolve(line, np.exp(-0.5 * (np.arange(-20, 21) / 3.0) ** 2), mode="same")
    line *= 50.0 / line.max()
    mean = float(np.sum(k * line) / line.sum())
    N = 1.0
    for floor_err in (1.0, 1.02):
        c, *_ = sweep.line_centroid(line + N, N * floor_err, 185.0, 6.0, 1, 398)
        assert c == pytest.approx(mean, abs=2e-3 if floor_err == 1.0 else 0.05)
    rng = np.random.default_rng(3)
    K = 40.0
    z = []
    for _ in range(1500):
        p = (line + N) * rng.gamma(K, 1.0 / K, size=k.size)
        c, idx, wts, s0 = sweep.line_centroid(p, N, 185.0, 6.0, 1, 398)
        var = np.sum(wts ** 2 * (idx - c) ** 2 * p[idx] ** 2) / s0 ** 2 / K
        z.append((c - mean) / math.sqrt(var))
    assert abs(np.mean(z)) < 0.1
    assert 0.9 < np.std(z) < 1.1


def test_tracker_reestimate_of_a_heave_frame_is_corrected_too():
    # the tracker re-estimates a frame's line within its gate (pipeline._reestimator): a
    # slow smeared frame must get the same correction there as in the frame pass
    from ldvsig.pipeline import _estimate_band, _reestimator, _smear_setting

    config = ProcessConfig()
    pl = plan_capture(ensemble_info(), config)
    frame_len = pl["frame_len"]
    welch = _welch(FS, config, frame_len, pl["band_hz"])
    f, p, f_mean = _heave_line(1.0, 0.125, _delta())
    psd = expected_psd(welch, f, p, line_power=PS, noise_density=N0)
    res = analyse_frames(_dummy(frame_len), FS, config, band_hz=pl["band_hz"],
                         welch=ExpectedWelch(welch, psd), keep_psd=True)
    lkw = welch.line_kwargs(frame_len)
    band_est = _estimate_band(pl["band_hz"], FS, config)
    smear = _smear_setting(FS, frame_len, pl["band_hz"], 0.0, config)
    lo, hi = f_mean - 20e3, f_mean + 20e3           # (at least 6 bins of 4.9 kHz)
    got = _reestimator(res, FS, config, band_est, lkw, smear=smear)(0, lo, hi)
    plain = _reestimator(res, FS, config, band_est, lkw)(0, lo, hi)
    assert got is not None and got[5]
    assert got[0] / f_mean - 1 == pytest.approx(0.0, abs=2e-6)
    assert abs(plain[0] / f_mean - 1) > 1e-5   # the uncorrected fit on this PSD: +24 ppm
