"""Signal pipeline on simulated captures with known truth (small: 2 MS/s, about 1 s).

Geometry: 1550 nm, beam at 89 deg, so 20 m/s gives a 450 kHz Doppler line and the
default speed range (up to 40 m/s, 900 kHz) fits below the 1 MHz Nyquist frequency.
"""

import math

import h5py
import numpy as np
import pytest

from ldvsig.capture import open_capture, write_capture
from ldvsig.errors import InputError
from ldvsig.estimators import centroid_limit_hz
from ldvsig.ldv_params import Calibration, nominal_scale_factor
from ldvsig.pipeline import (
    TONE_ESTIMATORS,
    ProcessConfig,
    analyse_frames,
    doppler_band,
    process_capture,
)
from ldvsig.simulate import frame_truth, simulate_capture, write_simulated_capture

FS = 2e6
WL = 1.55e-6
THETA = 89.0
K0 = nominal_scale_factor(WL, THETA)
GEOM = {"wavelength_m": WL, "beam_angle_deg": THETA}


@pytest.fixture(scope="module")
def steady(tmp_path_factory):
    """20 m/s, 0.5 % line, -10 dB, 1 s (50 frames)."""
    path = tmp_path_factory.mktemp("steady") / "steady.h5"
    _, truth = write_simulated_capture(path, duration_s=1.0, sample_rate_hz=FS, speed_mps=20.0,
                                       rel_width=0.005, snr_db=-10.0, seed=11, **GEOM)
    return path, truth


def _normalised(track, ft):
    err = track.f_doppler_hz - ft.f_doppler_hz
    return err, err / (track.velocity_sigma_mps / track.attrs["scale_factor_mps_per_hz"])


def _check_recovers_truth(track, ft, *, tol_sigmas=5.0):
    assert len(track) == len(ft.t)
    np.testing.assert_allclose(track.t, ft.t, rtol=0, atol=1e-9)
    err, z = _normalised(track, ft)
    v = track.valid
    assert np.all(np.abs(z[v]) < tol_sigmas), np.abs(z[v]).max()
    return err, z


@pytest.mark.parametrize("estimator", ["moment", "whittle"])
def test_steady_speed_recovered_with_honest_sigma(steady, estimator):
    path, truth = steady
    track = process_capture(path, ProcessConfig(estimator=estimator))
    ft = frame_truth(truth, rate_hz=50.0)
    err, z = _check_recovers_truth(track, ft)
    assert track.valid.all()
    # the reported sigma is honest: normalised errors have about unit spread
    assert 0.7 < np.std(z) < 1.4, np.std(z)
    assert abs(np.mean(z)) < 0.5
    # and the error is at the centroid estimator's limit with this noise
    # (Frehlich & Yadlowsky 1994; peak density SNR from the full-band SNR of -10 dB)
    f0 = float(np.mean(ft.f_doppler_hz))
    sig_f = 0.005 * f0
    r_peak = 0.1 / (math.sqrt(2 * math.pi) * sig_f) * (FS / 2)
    limit = float(centroid_limit_hz(sig_f, 0.02, snr_peak=r_peak, halfwidth=3.0))
    rms = float(np.sqrt(np.mean(err ** 2)))
    factor = 1.6 if estimator == "moment" else 1.4
    assert 0.5 * limit < rms < factor * limit, (rms, limit)
    # v = k f_D (formats.md), sigma scaled alike; spec attributes
    np.testing.assert_allclose(track.velocity_mps, K0 * track.f_doppler_hz, rtol=1e-12)
    np.testing.assert_allclose(track.velocity_mps, ft.velocity_mps, rtol=2e-3)
    np.testing.assert_allclose(np.mean(track.width_hz) / f0, 0.005, rtol=0.05)
    assert track.rate_hz == 50.0 and track.estimator == estimator
    assert track.wavelength_m == WL and track.beam_angle_deg == THETA


def test_dropouts_never_valid_and_line_reacquired(tmp_path):
    # the vehicle accelerates by 10 % during the first dropout: tracking must be lost
    # and the line re-acquired in the full band afterwards
    t = np.array([0.0, 0.3, 0.5, 1.5])
    v = np.array([20.0, 20.0, 22.0, 22.0])
    path = tmp_path / "drop.h5"
    _, truth = write_simulated_capture(path, duration_s=1.5, sample_rate_hz=FS, speed_mps=(t, v),
                                       rel_width=0.005, snr_db=-10.0, seed=5,
                                       dropouts=[(0.3, 0.5), (1.0, 1.25)], **GEOM)
    track = process_capture(path, ProcessConfig())
    ft = frame_truth(truth, rate_hz=50.0)
    _check_recovers_truth(track, ft)
    inside = ft.dropout_fraction == 1.0
    clear = ft.dropout_fraction == 0.0
    assert inside.sum() >= 15
    assert not track.valid[inside].any()
    assert np.isnan(track.velocity_mps[~track.valid]).all()  # never guessed
    assert track.valid[clear].mean() >= 0.95
    # re-acquisition: the first clear frame after each dropout is valid
    for stop in (0.5, 1.25):
        k = int(np.flatnonzero(clear & (ft.t > stop))[0])
        assert track.valid[k], k
    np.testing.assert_allclose(track.velocity_mps[clear & (ft.t > 0.5) & track.valid], 22.0,
                               rtol=2e-3)


def test_acceleration_chirp_tracked(tmp_path):
    # 10 -> 20 m/s in 1 s (about 1 g): the line chirps by 2 % of f within a frame
    x, truth = simulate_capture(duration_s=1.0, sample_rate_hz=FS, speed_mps=("ramp", 10.0, 20.0),
                                rel_width=0.005, snr_db=-10.0, seed=8, **GEOM)
    path = tmp_path / "chirp.npy"
    write_capture(path, x, sample_rate_hz=FS, start_time_s=0.0,
                  volts_per_count=truth.attrs["volts_per_count"], **GEOM)
    track = process_capture(path, ProcessConfig())
    ft = frame_truth(truth, rate_hz=50.0)
    _, z = _check_recovers_truth(track, ft)
    assert track.valid.all()
    # honest sigma under acceleration: the chirp x speckle-fading term is included
    assert 0.7 < np.std(z) < 1.4, np.std(z)
    assert np.all(np.diff(track.velocity_mps) > 0)


def test_tone_estimators_selectable(tmp_path):
    # a bench tone (calibration signal) at 300.1234 kHz, -15 dB in the full band
    rng = np.random.default_rng(3)
    n = int(FS * 0.2)
    f_tone = 300.1234e3
    tt = np.arange(n) / FS
    x = (np.cos(2 * np.pi * f_tone * tt + 0.3) + rng.normal(0, 0.5 / math.sqrt(10 ** -1.5), n))
    x = x.astype(np.float32)
    k = nominal_scale_factor(WL, THETA)
    band = doppler_band(scale_mps_per_hz=k, min_speed_mps=0.5, max_speed_mps=40.0)
    eta = 0.5 / (0.25 / 10 ** -1.5)
    crb = 12.0 / (eta * 40000 * (40000 ** 2 - 1))  # (rad/sample)^2, Rife & Boorstyn 1974
    crb_hz = math.sqrt(crb) * FS / (2 * math.pi)
    for name in TONE_ESTIMATORS:
        res = analyse_frames(x, FS, ProcessConfig(estimator=name), band_hz=band)
        err = res.f_hz - f_tone
        assert res.ok.all(), name
        # every interpolator is within a few times the Cramer-Rao bound here
        assert np.sqrt(np.mean(err ** 2)) < 10 * crb_hz, (name, np.sqrt(np.mean(err ** 2)))
    path = tmp_path / "tone.h5"
    write_capture(path, x, sample_rate_hz=FS, start_time_s=5.0, **GEOM)
    track = process_capture(path, ProcessConfig(estimator="aboutanios"))
    assert track.valid.all() and track.estimator == "aboutanios"
    np.testing.assert_allclose(track.f_doppler_hz, f_tone, atol=5 * crb_hz)
    np.testing.assert_allclose(track.t, 5.0 + (np.arange(10) + 0.5) / 50.0, atol=1e-12)


def test_formats_several_captures_and_drive_groups(steady, tmp_path):
    path, truth = steady
    ref = process_capture(path, ProcessConfig())
    with open_capture(path) as rd:
        raw = rd.read_raw(0, rd.info.n_samples)
        vpc = rd.info.volts_per_count
    kw = dict(sample_rate_hz=FS, volts_per_count=vpc, **GEOM)
    for name in ("c.sigmf-meta", "c.npy"):
        write_capture(tmp_path / name, raw, start_time_s=0.0, **kw)
        tr = process_capture(tmp_path / name, ProcessConfig())
        np.testing.assert_array_equal(tr.f_doppler_hz, ref.f_doppler_hz)
    # two captures of one drive, given out of order, with a gap between them
    write_capture(tmp_path / "late.h5", raw[: int(0.4 * FS)], start_time_s=3.0, **kw)
    both = process_capture([tmp_path / "late.h5", path], ProcessConfig())
    assert len(both) == 50 + 20
    assert np.all(np.diff(both.t) > 0)
    np.testing.assert_allclose(both.t[50:], 3.0 + (np.arange(20) + 0.5) / 50.0, atol=1e-12)
    np.testing.assert_array_equal(both.f_doppler_hz[:50], ref.f_doppler_hz)
    assert both.valid.all()  # re-acquired at once after the gap
    # a drive file with /ldv/captures groups: all of them by default, one with group=
    drive = tmp_path / "drive.h5"
    with h5py.File(drive, "w") as f:
        for name, t0, n in (("b", 3.0, int(0.4 * FS)), ("a", 0.0, raw.size)):
            g = f.create_group(f"/ldv/captures/{name}")
            g.create_dataset("adc", data=raw[:n], chunks=True)
            g.attrs.update(sample_rate_hz=FS, start_time_s=t0, volts_per_count=vpc, **GEOM)
    allc = process_capture(drive, ProcessConfig())
    np.testing.assert_array_equal(allc.f_doppler_hz, both.f_doppler_hz)
    one = process_capture(drive, ProcessConfig(), group="/ldv/captures/b")
    assert len(one) == 20


def test_parallel_and_chunking_do_not_change_the_track(steady):
    path, _ = steady
    a = process_capture(path, ProcessConfig(workers=1, chunk_s=1.0))
    b = process_capture(path, ProcessConfig(workers=2, chunk_s=0.1))
    for name in ("f_doppler_hz", "velocity_sigma_mps", "snr_db", "width_hz"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12)
    np.testing.assert_array_equal(a.valid, b.valid)


def test_analyse_frames_is_a_pure_function_of_its_block(steady):
    path, _ = steady
    with open_capture(path) as rd:
        x = rd.read(0, 400000)
    band = doppler_band(scale_mps_per_hz=K0, min_speed_mps=0.5, max_speed_mps=40.0)
    cfg = ProcessConfig()
    whole = analyse_frames(x, FS, cfg, band_hz=band)
    first = analyse_frames(x[:200000], FS, cfg, band_hz=band)
    second = analyse_frames(x[200000:].reshape(5, 40000), FS, cfg, band_hz=band,
                            start_index=200000)
    np.testing.assert_array_equal(np.r_[first.f_hz, second.f_hz], whole.f_hz)
    np.testing.assert_array_equal(np.r_[first.start_index, second.start_index],
                                  whole.start_index)


def test_calibration_and_frequency_shift_applied(tmp_path):
    path = tmp_path / "shift.h5"
    _, truth = write_simulated_capture(path, duration_s=0.4, sample_rate_hz=FS, speed_mps=10.0,
                                       f_shift_hz=150e3, snr_db=-5.0, seed=2, **GEOM)
    ft = frame_truth(truth, rate_hz=50.0)
    cfg = ProcessConfig(frequency_shift_hz=150e3, max_speed_mps=30.0)
    base = process_capture(path, cfg)
    assert base.valid.all()
    np.testing.assert_allclose(base.f_doppler_hz, ft.f_doppler_hz, atol=5 * np.max(
        base.velocity_sigma_mps / K0))
    cal = Calibration(scale_error=0.02, frequency_offset_hz=1000.0)
    c = process_capture(path, cfg.replace(calibration=cal))
    # (the Doppler band moves by the offset, so the estimator's bins and the noise floor
    # differ slightly: the same estimate to a small fraction of its sigma)
    tol = 0.25 * base.velocity_sigma_mps
    assert np.all(np.abs(c.velocity_mps - (base.f_doppler_hz - 1000.0) * K0 / 1.02) < tol)
    cal2 = Calibration(scale_factor_mps_per_hz=1.01 * K0)
    c2 = process_capture(path, cfg.replace(calibration=cal2))
    assert np.all(np.abs(c2.velocity_mps - 1.01 * base.velocity_mps) < tol)


def test_bad_input(tmp_path, steady):
    path, _ = steady
    # aliasing: 60 m/s needs a Doppler of 1.35 MHz > Nyquist
    with pytest.raises(InputError, match=r"sample_rate_hz.*need at least 2\.7") as e:
        process_capture(path, ProcessConfig(max_speed_mps=60.0))
    assert str(path) in str(e.value) and "2000000.0" in str(e.value)
    # shorter than one frame
    short = tmp_path / "short.h5"
    write_capture(short, np.zeros(30000, np.int16), sample_rate_hz=FS, start_time_s=0.0, **GEOM)
    with pytest.raises(InputError, match="shorter than one frame"):
        process_capture(short)
    # NaN samples in a float32 capture
    x = np.random.default_rng(0).normal(size=80000).astype(np.float32)
    x[50000] = np.nan
    nan = tmp_path / "nan.h5"
    with h5py.File(nan, "w") as f:  # the capture writer refuses NaN: write it by hand
        f.create_dataset("/capture/adc", data=x)
        f["capture"].attrs.update(sample_rate_hz=FS, start_time_s=0.0, **GEOM)
    # ... are no capture error (issue 12): their frame is invalid with its reason code
    tr, diag = process_capture(nan, diagnostics=True)
    assert not tr.valid[1] and diag["reason"][1] == 8  # frame 1 holds sample 50000
    # captures overlapping in time, and of another geometry
    write_capture(tmp_path / "o.h5", np.zeros(80000, np.int16), sample_rate_hz=FS,
                  start_time_s=0.5, **GEOM)
    with pytest.raises(InputError, match="overlap"):
        process_capture([path, tmp_path / "o.h5"])
    write_capture(tmp_path / "g.h5", np.zeros(80000, np.int16), sample_rate_hz=FS,
                  start_time_s=5.0, wavelength_m=WL, beam_angle_deg=88.0)
    with pytest.raises(InputError, match="beam_angle_deg"):
        process_capture([path, tmp_path / "g.h5"])
    with pytest.raises(InputError, match="estimator"):
        ProcessConfig(estimator="nope")


def test_alias_speed_is_the_limit_of_the_aliasing_check():
    from ldvsig.capture import CaptureInfo
    from ldvsig.pipeline import alias_speed_mps, fit_max_speed, plan_capture

    for shift in (0.0, 300e3):
        info = CaptureInfo(path="x.h5", group="/capture", format="hdf5", n_samples=10 ** 6,
                           sample_rate_hz=2e6, start_time_s=0.0, wavelength_m=1.55e-6,
                           beam_angle_deg=80.0, volts_per_count=None, dtype="int16",
                           frequency_shift_hz=shift)
        v = alias_speed_mps(info, ProcessConfig())
        # f_hi = fs / (2 (1 + 3 * 0.005)) = 985.2 kHz, minus the shift, times k
        assert v == pytest.approx((1e6 / 1.015 - shift) * nominal_scale_factor(1.55e-6, 80.0))
        plan_capture(info, ProcessConfig(max_speed_mps=v * (1 - 1e-9)))
        with pytest.raises(InputError, match="aliases"):
            plan_capture(info, ProcessConfig(max_speed_mps=v * (1 + 1e-9)))
        cfg = fit_max_speed(ProcessConfig(), [info])
        assert cfg.max_speed_mps == math.floor(10 * v) / 10
        assert fit_max_speed(ProcessConfig(max_speed_mps=2.0), [info]).max_speed_mps == 2.0


def test_captures_of_one_track_must_share_the_ldv(tmp_path):
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    kw = dict(sample_rate_hz=FS, **GEOM)
    write_capture(a, np.zeros(40000, np.int16), start_time_s=0.0, frequency_shift_hz=1e5, **kw)
    write_capture(b, np.zeros(40000, np.int16), start_time_s=1.0, frequency_shift_hz=2e5, **kw)
    with pytest.raises(InputError, match=r"b\.h5: frequency_shift_hz: captures of one track "
                                         r"must share frequency_shift_hz"):
        process_capture([b, a])


def test_estimator_names_agree_with_the_estimators_module():
    # pipeline keeps its own copy so that importing it stays light
    from ldvsig import estimators, pipeline

    assert pipeline.SPECKLE_ESTIMATORS == estimators.SPECKLE_ESTIMATORS
    assert pipeline.TONE_ESTIMATORS == estimators.TONE_ESTIMATORS


def test_window_samples_match_scipy():
    import scipy.signal

    from ldvsig.pipeline import window_samples

    for w in ("hann", ("tukey", 0.25), ("tukey", 0.5), ("tukey", 1.0), ("tukey", 0.0), "boxcar",
              "hamming"):
        for n in (16, 17, 1000, 4096):
            np.testing.assert_allclose(window_samples(w, n),
                                       scipy.signal.get_window(w, n, fftbins=True), atol=1e-14)


def test_reverse_motion_with_frequency_shift(tmp_path):
    # forward 6 m/s -> reverse -6 m/s through standstill; the 300 kHz shift gives the sign
    path = tmp_path / "rev.h5"
    _, truth = write_simulated_capture(path, duration_s=1.0, sample_rate_hz=FS,
                                       speed_mps=("ramp", 6.0, -6.0), f_shift_hz=300e3,
                                       snr_db=-10.0, seed=9, **GEOM)
    # the shift is not given: the pipeline takes the capture's frequency_shift_hz
    with open_capture(path) as rd:
        assert rd.info.frequency_shift_hz == 300e3
    track = process_capture(path, ProcessConfig(max_speed_mps=25.0))
    assert track.attrs["frequency_shift_hz"] == 300e3
    ft = frame_truth(truth, rate_hz=50.0)
    _, z = _check_recovers_truth(track, ft)
    moving = np.abs(ft.velocity_mps) > 1.0
    assert track.valid[moving].mean() >= 0.95
    assert not track.valid[np.abs(ft.velocity_mps) < 0.4].any()  # below min speed
    v = track.valid
    np.testing.assert_array_equal(np.sign(track.velocity_mps[v]), np.sign(ft.velocity_mps[v]))
    # without reverse search the reverse half is never valid (and never wrongly signed)
    fwd = process_capture(path, ProcessConfig(frequency_shift_hz=300e3, max_speed_mps=25.0,
                                              reverse=False))
    assert not fwd.valid[ft.velocity_mps < 0].any()


def test_coloured_noise_is_not_taken_for_a_line_in_dropouts(tmp_path):
    # strong 1/f noise (corner 100 kHz: 7x the white floor at the band's low edge), RIN
    # and DC: a single band median would let the 1/f slope pass as a line in dropouts
    path = tmp_path / "flicker.h5"
    _, truth = write_simulated_capture(path, duration_s=1.0, sample_rate_hz=FS, speed_mps=20.0,
                                       snr_db=-10.0, seed=3, dropouts=[(0.3, 0.6)],
                                       flicker_corner_hz=100e3, rin_db_hz=-150, dc_v=0.05,
                                       **GEOM)
    track = process_capture(path)
    ft = frame_truth(truth, rate_hz=50.0)
    _check_recovers_truth(track, ft)
    assert not track.valid[ft.dropout_fraction == 1.0].any()
    assert track.valid[ft.dropout_fraction == 0.0].mean() >= 0.95


def test_int16_welch_equals_welch_of_float32():
    # the pipeline feeds int16 counts straight to Welch (no float copy)
    from ldvsig.pipeline import _welch

    rng = np.random.default_rng(5)
    x = rng.integers(-3000, 3000, size=(3, 40000)).astype(np.int16)
    band = doppler_band(scale_mps_per_hz=K0, min_speed_mps=0.5, max_speed_mps=40.0)
    for est in ("moment", "whittle"):
        w = _welch(FS, ProcessConfig(estimator=est), 40000, band)
        np.testing.assert_allclose(w(x), w(x.astype(np.float32)), rtol=2e-6)


def test_floor_profile_follows_coloured_noise_and_ignores_the_line():
    from ldvsig.pipeline import floor_profile
    from ldvsig.spectrum import noise_floor

    rng = np.random.default_rng(2)
    k_avg = 50.0
    f = np.arange(20, 2000) * 500.0
    true = 1.0 + 2e4 / f  # white + 1/f
    line = 30.0 * np.exp(-0.5 * ((f - 4e5) / 2e3) ** 2)
    psd = (true + line) * rng.gamma(k_avg, 1 / k_avg, size=(20, f.size))
    prof = floor_profile(psd, f, n_averages=k_avg)
    np.testing.assert_allclose(prof.mean(axis=0), true, rtol=0.06)
    at_line = np.abs(f - 4e5) < 4e3
    np.testing.assert_allclose(prof[:, at_line].mean(), true[at_line].mean(), rtol=0.03)
    # the inlined trimmed mean equals ldvsig.spectrum.noise_floor on each block
    hole = (f > 3e5) & (f < 3.2e5)
    prof_hole = floor_profile(psd, f, keep=~hole, n_averages=k_avg)
    white = floor_profile(psd[:, 1500:1524] / true[1500:1524], f[1500:1524], n_averages=k_avg)
    ref = noise_floor(psd[:, 1500:1524] / true[1500:1524], band=slice(None), method="trimmed",
                      n_averages=k_avg)
    np.testing.assert_allclose(white[:, 0], ref, rtol=1e-12)
    assert np.all(np.isfinite(prof_hole))


def test_interfering_tone_burst_tracked_through_predicted_band(tmp_path):
    # a strong interference tone (not a speckle line) appears for 0.1 s at 600 kHz: it wins
    # the full-band search, the tracker then takes the line from its predicted band
    x, truth = simulate_capture(duration_s=1.0, sample_rate_hz=FS, speed_mps=20.0,
                                snr_db=-10.0, seed=12, quantize=False, **GEOM)
    tt = np.arange(x.size) / FS
    burst = (tt >= 0.4) & (tt < 0.5)
    x = x + burst * 2.0 * float(np.std(x)) * np.cos(2 * np.pi * 600e3 * tt)
    path = tmp_path / "tone_burst.h5"
    write_capture(path, x.astype(np.float32), sample_rate_hz=FS, start_time_s=0.0, **GEOM)
    track, diag = process_capture(path, ProcessConfig(), diagnostics=True)
    ft = frame_truth(truth, rate_hz=50.0)
    _check_recovers_truth(track, ft)
    in_burst = (ft.t > 0.4) & (ft.t < 0.5)
    assert track.valid.all()
    assert (diag["source"][in_burst] == 2).all()  # SOURCE_PREDICTED_BAND
    np.testing.assert_allclose(diag["f_line_hz"][in_burst], ft.f_line_hz[in_burst], rtol=1e-3)


@pytest.mark.parametrize(("fmt", "suffix", "dtype"), [
    ("hdf5", ".h5", np.int16), ("hdf5", ".h5", np.float32), ("npy", ".npy", np.int16),
    ("hdf5", ".h5", "ci16")])
def test_read_raw_into_a_buffer_equals_a_fresh_read(tmp_path, fmt, suffix, dtype):
    """read_raw(out=buf): the same samples, read into ``buf`` where the source can."""
    rng = np.random.default_rng(3)
    if dtype == "ci16":
        adc = rng.integers(-3000, 3000, (5000, 2)).astype(np.int16)
    else:
        adc = (rng.standard_normal(5000) * 1000).astype(dtype)
    path = tmp_path / f"cap{suffix}"
    write_capture(path, adc, sample_rate_hz=1e6, start_time_s=0.0, wavelength_m=1.55e-6,
                  beam_angle_deg=80.0, format=fmt)
    with open_capture(path) as rd:
        want = rd.read_raw(1234, 2000)
        buf = np.full(2000, 7, dtype=rd.raw_dtype())
        got = rd.read_raw(1234, 2000, out=buf)
        assert got.dtype == want.dtype and np.array_equal(got, want)
        if dtype != "ci16":  # pairs are converted: a new array
            assert got is buf
        # a buffer of the wrong size or type is not used
        other = rd.read_raw(1234, 2000, out=np.zeros(1999, rd.raw_dtype()))
        assert np.array_equal(other, want)
        with pytest.raises(ValueError):
            rd.read_raw(4000, 2000, out=buf)


@pytest.mark.parametrize("layout", ["contiguous", "chunked", "gzip", "sparse"])
def test_hdf5_samples_read_from_the_file_bytes_equal_h5py(tmp_path, layout):
    """read_raw(out=) of HDF5 captures: straight from the file's bytes (contiguous or
    unfiltered chunks, any start and length) or through h5py (compressed, unwritten
    chunks) -- always the samples h5py reads."""
    rng = np.random.default_rng(11)
    n = 10_000
    adc = rng.integers(-2000, 2000, n).astype(np.int16)
    path = tmp_path / "cap.h5"
    write_capture(path, adc, sample_rate_hz=1e6, start_time_s=0.0, wavelength_m=1.55e-6,
                  beam_angle_deg=80.0)
    with h5py.File(path, "a") as f:  # the layout under test, written here
        del f["capture/adc"]
        kw = {"contiguous": {}, "chunked": {"chunks": (768,)},
              "gzip": {"chunks": (768,), "compression": "gzip"},
              "sparse": {"chunks": (768,)}}[layout]
        d = f["capture"].create_dataset("adc", shape=(n,), dtype=np.int16, **kw)
        if layout == "sparse":  # chunks 2.. never written: h5py gives the fill value
            d[:1536] = adc[:1536]
            adc = np.concatenate([adc[:1536], np.zeros(n - 1536, np.int16)])
        else:
            d[:] = adc
    with open_capture(path) as rd:
        for start, count in ((0, n), (5, 700), (767, 2), (1000, 3333), (n - 100, 100)):
            buf = np.empty(count, np.int16)
            assert np.array_equal(rd.read_raw(start, count, out=buf), adc[start:start + count])
        direct = rd._h5_direct
        assert bool(direct) == (layout in ("contiguous", "chunked", "sparse"))
        if layout == "sparse":  # the written chunks straight, the rest through h5py
            assert direct.read_into(0, np.empty(1536, np.int16))
            assert not direct.read_into(0, np.empty(2000, np.int16))
    assert rd._h5_direct is None  # closed with the reader


def test_matched_peak_kernel_equals_numpy():
    from ldvsig import _kernels

    rng = np.random.default_rng(15)
    nfr, nb, k_eff, bin_corr = 6, 500, 40.0, 35 / 18
    prof = np.geomspace(2.0, 1.0, nb)[None, :] * np.ones((nfr, 1))
    psd = (prof * rng.gamma(k_eff, 1 / k_eff, (nfr, nb))).astype(np.float32)
    psd[:, 300:306] *= 4  # a line
    psd[2, 10] = np.nan  # a NaN bin: -inf around it
    prof[3] = 0.0  # no floor: all -inf, peak at bin 0
    h = np.maximum(1, np.rint(0.01 * np.arange(nb))).astype(np.int64)
    idx = np.arange(nb)
    a, b = np.clip(idx - h, 0, nb), np.clip(idx + h + 1, 0, nb)
    keep = np.ones(nb, dtype=bool)
    keep[302] = False
    m = (b - a).astype(np.float64)
    sq = np.sqrt(m * k_eff / bin_corr)
    ipk, peak = np.empty(nfr, dtype=np.int64), np.empty(nfr)
    with np.errstate(invalid="ignore", divide="ignore"):
        _kernels.matched_peak(psd, prof, a, b, m, sq, keep, ipk, peak)
        # the NumPy twin (analyse_frames before the kernel)
        cs = np.zeros((nfr, nb + 1))
        np.cumsum(psd / prof - 1.0, axis=1, out=cs[:, 1:])
        z = (cs[:, b] - cs[:, a]) / m * sq
    z[~np.isfinite(z)] = -np.inf
    z[:, ~keep] = -np.inf
    ref = np.argmax(z, axis=1)
    np.testing.assert_array_equal(ipk, ref)
    np.testing.assert_array_equal(peak, z[np.arange(nfr), ref])
    assert ipk[3] == 0 and peak[3] == -np.inf
    assert all(297 <= k <= 308 for k in ipk[[0, 1, 4, 5]]) and np.all(peak[[0, 1, 4, 5]] > 5)
