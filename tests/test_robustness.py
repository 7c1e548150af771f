"""Robustness of the signal pipeline (issue 12): spurs, bad frames, M-of-N, honest sigma.

Fixed seeds.  Captures at 10 MS/s and 10..15 m/s keep the tests to seconds.
"""

import math

import h5py
import numpy as np
import pytest

from ldvsig.cli import register, run
from ldvsig.errors import InputError
from ldvsig.ldv_params import nominal_scale_factor
from ldvsig.pipeline import ProcessConfig, analyse_frames, doppler_band, process_capture
from ldvsig.scatterers import scatterer_capture
from ldvsig.simulate import (
    frame_truth,
    parse_spur,
    simulate_capture,
    spur_tones,
    write_simulated_capture,
)
from ldvsig.spurs import narrow_lines, stationary_lines
from ldvsig.tracking import (
    REASON_CLIPPED,
    REASON_CONSTANT,
    REASON_DROPOUT,
    REASON_INTERFERENCE,
    REASON_NONFINITE,
    REASON_UNCONFIRMED,
    FrameCandidates,
    FrequencyTracker,
)

FS = 10e6
GEOM = {"wavelength_m": 1.55e-6, "beam_angle_deg": 80.0}
K0 = nominal_scale_factor(**GEOM)
CFG = ProcessConfig(max_speed_mps=20.0)


def _z(track, f_true):
    k = track.attrs["scale_factor_mps_per_hz"]
    return (track.f_doppler_hz - f_true) / (track.velocity_sigma_mps / k)


# --------------------------------------------------------------------------- spurs
def test_spur_10db_above_a_sweeping_line_never_becomes_speed(tmp_path):
    # 10 -> 15 m/s in 0.6 s: the line (2.24 -> 3.36 MHz) sweeps through a spur 10 dB above it
    f_spur = 2.8e6
    path = tmp_path / "spur.h5"
    _, truth = write_simulated_capture(path, duration_s=0.6, sample_rate_hz=FS,
                                       speed_mps=("ramp", 10.0, 15.0), snr_db=-10.0, seed=21,
                                       spurs=[(f_spur, 10.0), (1.3e6, 20.0)], **GEOM)
    track = process_capture(path, CFG)
    ft = frame_truth(truth, rate_hz=50.0)
    v = track.valid
    z = _z(track, ft.f_doppler_hz)
    assert np.all(np.abs(z[v]) < 5), np.abs(z[v]).max()  # no frame takes a spur
    near = np.abs(ft.f_line_hz - f_spur) < 3 * 0.005 * ft.f_line_hz
    assert near.sum() >= 2
    assert v[~near].mean() >= 0.95, v[~near].mean()
    assert v[near].mean() >= 0.5  # the line crossing the spur keeps its track
    np.testing.assert_allclose(np.sort(track.attrs["spurs_hz"]), [1.3e6, f_spur], rtol=1e-5)


def test_without_masking_the_spur_is_taken(tmp_path):
    # the same spur with detection off: the track locks on it (what the masking prevents)
    x, truth = simulate_capture(duration_s=0.3, sample_rate_hz=FS, speed_mps=12.0,
                                snr_db=-10.0, seed=22, spurs=[(2.0e6, 10.0)], **GEOM)
    band = doppler_band(scale_mps_per_hz=K0, min_speed_mps=0.5, max_speed_mps=20.0)
    off = analyse_frames(x, FS, CFG.replace(detect_spurs=False), band_hz=band)
    on = analyse_frames(x, FS, CFG, band_hz=band)
    assert np.all(np.abs(off.f_hz - 2.0e6) < 1e3)
    f_d = float(frame_truth(truth, rate_hz=50.0).f_doppler_hz[0])
    assert np.all(np.abs(on.f_hz - f_d) < 5 * on.sigma_f_hz)


def test_shift_and_zero_doppler_lines_never_become_speed(tmp_path):
    # an AO shifter leaking 20 dB above the line, a window reflection at the shift, DC
    path = tmp_path / "ao.h5"
    shift = 1.5e6
    _, truth = write_simulated_capture(path, duration_s=0.4, sample_rate_hz=FS, speed_mps=8.0,
                                       f_shift_hz=shift, snr_db=-10.0, seed=23,
                                       spurs=[(shift, 20.0), (0.0, 10.0), (shift + 3e5, 10.0)],
                                       **GEOM)
    for reverse in (None, False):
        track = process_capture(path, CFG.replace(reverse=reverse, max_speed_mps=12.0))
        ft = frame_truth(truth, rate_hz=50.0)
        v = track.valid
        assert v.mean() >= 0.9
        assert np.all(np.abs(_z(track, ft.f_doppler_hz)[v]) < 5)


def test_narrow_line_detector_ignores_speckle():
    # a slow (narrow) and a fast speckle line at high SNR: no spur; a weak tone: found
    for speed in (0.8, 15.0):
        x, _ = simulate_capture(duration_s=0.06, sample_rate_hz=FS, speed_mps=speed,
                                snr_db=20.0, rel_width=0.002, seed=24, **GEOM)
        per = narrow_lines(x.reshape(3, -1), FS, band_hz=(5e4, 4.9e6))
        assert stationary_lines(per) == []
    x, _ = simulate_capture(duration_s=0.06, sample_rate_hz=FS, speed_mps=15.0, snr_db=-10.0,
                            seed=24, spurs=[(4e6, -10.0)], **GEOM)
    found = stationary_lines(narrow_lines(x.reshape(3, -1), FS, band_hz=(5e4, 4.9e6)))
    assert len(found) == 1 and abs(found[0].f_hz - 4e6) < 10


def test_burst_option():
    from ldvsig.simulate import burst_noise, parse_burst

    whole = burst_noise(0, 3000, FS, [(1e-4, 1e-4, 20.0)], signal_rms_v=0.1, seed=4)
    part = burst_noise(1500, 1500, FS, [(1e-4, 1e-4, 20.0)], signal_rms_v=0.1, seed=4)
    np.testing.assert_array_equal(whole[1500:], part)  # seamless across blocks
    assert not whole[:1000].any() and not whole[2000:].any()
    np.testing.assert_allclose(np.std(whole[1000:2000]), 1.0, rtol=0.1)
    assert parse_burst("0.5:0.002:20") == (0.5, 0.002, 20.0)
    with pytest.raises(InputError):
        parse_burst("0.5:20")
    # a strong burst through the simulator: that frame is invalid with a reason, not others
    x, _ = simulate_capture(duration_s=0.2, sample_rate_hz=FS, speed_mps=12.0, seed=29,
                            quantize=False, bursts=[(0.105, 0.002, 40.0)], **GEOM)
    from ldvsig.pipeline import frame_checks

    r = frame_checks(x.reshape(10, -1))
    assert r[5] == REASON_INTERFERENCE and not np.delete(r, 5).any()


def test_spur_tones_option():
    a = spur_tones(0, 1000, FS, [(1e6, 10.0)], signal_rms_v=0.1, seed=3)
    b = spur_tones(400, 600, FS, [(1e6, 10.0)], signal_rms_v=0.1, seed=3)
    np.testing.assert_allclose(a[400:], b, atol=1e-6)  # seamless across blocks
    np.testing.assert_allclose(np.mean(a.astype(float) ** 2), 0.1 ** 2 * 10, rtol=1e-3)
    assert parse_spur("3e6:10") == (3e6, 10.0)
    with pytest.raises(InputError):
        parse_spur("3e6")
    with pytest.raises(InputError):
        simulate_capture(duration_s=0.01, sample_rate_hz=FS, speed_mps=10.0,
                         spurs=[(6e6, 0.0)], **GEOM)


# ----------------------------------------------------------------------- bad frames
def test_bad_frames_get_reason_codes_never_an_error(tmp_path):
    x, truth = simulate_capture(duration_s=1.0, sample_rate_hz=FS, speed_mps=12.0,
                                snr_db=-10.0, seed=25, quantize=False, **GEOM)
    n = int(FS / 50)
    x = x.copy()
    rms = float(np.std(x))
    x[5 * n:8 * n] = 0.0                                         # all zero
    x[12 * n:14 * n] = np.clip(20 * x[12 * n:14 * n], -3 * rms, 3 * rms)  # saturated
    x[20 * n + 100] = np.nan                                      # one NaN
    x[21 * n + 5:21 * n + 9] = np.inf
    rng = np.random.default_rng(1)
    x[30 * n + 1000:30 * n + 21000] += 30 * rms * rng.normal(size=20000)  # EMI burst (1 ms)
    x[31 * n + 3000:31 * n + 9000] += (30 * rms * np.sin(0.9 * np.arange(6000)))  # tone burst
    x[40 * n + 50000:40 * n + 70000] = 0.0                        # lost samples
    path = tmp_path / "bad.h5"
    with h5py.File(path, "w") as f:  # (write_capture refuses NaN: a recorder does not)
        g = f.create_group("capture")
        g.create_dataset("adc", data=x, chunks=(1 << 16,))
        g.attrs.update(sample_rate_hz=FS, start_time_s=0.0, **GEOM)
    track, diag = process_capture(path, CFG, diagnostics=True)
    r = diag["reason"]
    expect = {REASON_CONSTANT: [5, 6, 7], REASON_CLIPPED: [12, 13],
              REASON_NONFINITE: [20, 21], REASON_INTERFERENCE: [30, 31],
              REASON_DROPOUT: [40]}
    bad = np.zeros(len(track), dtype=bool)
    for code, frames in expect.items():
        assert np.all(r[frames] == code), (code, r[frames])
        bad[frames] = True
    assert not track.valid[bad].any()  # zero false-valid frames
    ft = frame_truth(truth, rate_hz=50.0)
    v = track.valid
    assert v[~bad].mean() >= 0.95
    assert np.all(np.abs(_z(track, ft.f_doppler_hz)[v]) < 5)
    assert "7=clipped" in track.attrs["reason_codes"]


def test_clean_frames_are_not_flagged():
    # a clean high-SNR, slow speckle capture and a 12-bit ADC in int16: no reason codes
    x, _ = simulate_capture(duration_s=0.2, sample_rate_hz=FS, speed_mps=1.0, snr_db=20.0,
                            seed=26, **GEOM)
    from ldvsig.pipeline import frame_checks

    assert not frame_checks(x.reshape(10, -1)).any()
    assert not frame_checks(x.reshape(10, -1) // 16).any()


def test_process_cli_writes_reason_dataset(tmp_path, capsys):
    path = tmp_path / "c.h5"
    assert run(["simulate", "capture", "-o", str(path), "--duration", "0.4", "--sample-rate",
                "10e6", "--speed", "12", "--spur", "2.5e6:10", "--seed", "3"], [register]) == 0
    out = tmp_path / "t.h5"
    assert run(["process", str(path), "-o", str(out)], [register]) == 0
    err = capsys.readouterr().err
    assert "spurs masked at 2.5e+06 Hz" in err
    with h5py.File(out) as f:
        assert f["track/reason"].dtype == np.uint8
        assert "0=valid" in f["track/reason"].attrs["codes"]
        assert f["track"].attrs["estimator"] == "whittle"


# --------------------------------------------------------------------------- tracker
def _cands(f, *, det=50.0, t0=0.0, reason=None):
    f = np.asarray(f, dtype=float)
    n = len(f)
    det = np.broadcast_to(np.asarray(det, float), (n,)).copy()
    return FrameCandidates(t=t0 + (np.arange(n) + 0.5) / 50.0, f_hz=f,
                           sigma_f_hz=np.full(n, 20.0), width_hz=0.005 * np.abs(f),
                           snr_db=np.full(n, 10.0), detection=det, ok=np.ones(n, bool),
                           reason=reason)


def test_m_of_n_confirmation():
    tr = FrequencyTracker(confirm_m=3, confirm_n=4)
    # a one-frame artefact, then noise, then the line
    f = np.array([3e6, np.nan, np.nan, 1e6, 1e6, 1e6, 1e6])
    ok_det = np.where(np.isfinite(f), 50.0, 0.0)
    d = tr.update(_cands(np.nan_to_num(f, nan=2e6), det=ok_det))
    assert not d.valid[:3].any()  # the artefact never confirmed
    assert d.valid[3:].all()      # the line: valid, its tentative frames included
    # a track confirmed in the next chunk validates frames of the earlier one
    tr = FrequencyTracker(confirm_m=3, confirm_n=4)
    a = tr.update(_cands([1e6, 1e6]))
    assert not a.valid.any() and np.all(a.reason == REASON_UNCONFIRMED)
    b = tr.update(_cands([1e6, 1e6], t0=0.04))
    assert b.valid.all() and len(b.confirmed_earlier) == 2


def test_false_lock_on_a_weak_line_is_left_for_the_strong_one():
    tr = FrequencyTracker(confirm_m=2, confirm_n=3, reacquire_after=3)
    weak = tr.update(_cands(np.full(5, 1.0e6), det=12.0))
    assert weak.valid[1:].all()
    calls = []

    def reest(k, lo, hi):  # the weak line is still there in the predicted band
        calls.append(k)
        return (1.0e6, 20.0, 5e3, 5.0, 12.0, True)

    d = tr.update(_cands(np.full(12, 2.0e6), det=200.0, t0=0.1), reestimate=reest)
    assert d.valid[-3:].all() and np.allclose(d.f_hz[-3:], 2.0e6)


# -------------------------------------------------------------- independent model
def test_scatterer_model_line_width_follows_the_spot():
    x, tr = scatterer_capture(duration_s=0.2, sample_rate_hz=FS, speed_mps=12.0,
                              rel_width=0.005, snr_db=10.0, seed=27, **GEOM)
    band = doppler_band(scale_mps_per_hz=K0, min_speed_mps=0.5, max_speed_mps=20.0)
    res = analyse_frames(x, FS, CFG, band_hz=band)
    f_d = float(tr["f_doppler_hz"][0])
    np.testing.assert_allclose(np.mean(res.width_hz) / f_d, 0.005, rtol=0.04)
    assert np.all(np.abs(res.f_hz - f_d) < 5 * res.sigma_f_hz)


@pytest.fixture(scope="module")
def scat():
    x, tr = scatterer_capture(duration_s=0.8, sample_rate_hz=FS, speed_mps=12.0,
                              rel_width=0.005, snr_db=-5.0, seed=28, defocus_m=0.05, **GEOM)
    return x, float(tr["f_doppler_hz"][0])


@pytest.mark.parametrize("estimator", ["whittle", "moment", "aboutanios", "quinn2", "macleod",
                                       "jacobsen", "candan", "parabolic", "gaussian"])
def test_honest_sigma_of_every_estimator_on_speckle(scat, estimator):
    x, f_d = scat
    band = doppler_band(scale_mps_per_hz=K0, min_speed_mps=0.5, max_speed_mps=20.0)
    res = analyse_frames(x, FS, CFG.replace(estimator=estimator), band_hz=band)
    assert res.ok.mean() > 0.9
    z = ((res.f_hz - f_d) / res.sigma_f_hz)[res.ok]
    # 40 frames: the sample std of unit normals scatters by ~0.11
    assert 0.7 < np.std(z) < 1.35, np.std(z)


def test_default_estimator_is_the_ml_fit_and_beats_moment(scat):
    x, f_d = scat
    assert ProcessConfig().estimator == "whittle"
    band = doppler_band(scale_mps_per_hz=K0, min_speed_mps=0.5, max_speed_mps=20.0)
    rms = {}
    for est in ("whittle", "moment"):
        res = analyse_frames(x, FS, CFG.replace(estimator=est), band_hz=band)
        rms[est] = math.sqrt(np.mean((res.f_hz - f_d)[res.ok] ** 2))
    assert rms["whittle"] <= 1.05 * rms["moment"], rms
    # and the ML fit is near the speckle Cramer-Rao bound (Whittle information of the line)
    from ldvsig.estimators import speckle_crb_hz

    sig = 0.005 * f_d
    r = 10 ** (-5.0 / 10) * (FS / 2) / (math.sqrt(2 * math.pi) * sig)
    crb = speckle_crb_hz(sig, 0.02, r)
    assert 0.7 * crb < rms["whittle"] < 1.35 * crb, (rms, crb)


def test_frame_checks_of_iq_frames():
    from ldvsig.pipeline import frame_checks

    rng = np.random.default_rng(0)
    z = (rng.normal(size=(4, 40000)) + 1j * rng.normal(size=(4, 40000))).astype(np.complex64)
    z[1] = 0             # both channels dead
    z[2].real = 0        # I dead, Q alive
    z[3, :5000] = 0      # lost samples
    np.testing.assert_array_equal(frame_checks(z), [0, REASON_CONSTANT, REASON_DROPOUT,
                                                    REASON_DROPOUT])


def test_mask_fill_and_memory():
    from ldvsig.spurs import Spur, SpurMemory, fill_masked, mask_bins

    f = np.arange(1000) * 1e3
    w = np.hanning(1024)
    weak = mask_bins(f, [Spur(500.4e3, 10.0, 1e3)], window=w)
    strong = mask_bins(f, [Spur(500.4e3, 1e7, 1e3)], window=w)
    assert (~weak).sum() >= 3 and not weak[500] and weak[495] and weak[506]
    assert (~strong).sum() > (~weak).sum()  # a stronger spur leaks farther
    p = np.tile(np.linspace(1.0, 2.0, 1000), (2, 1))
    p[:, ~weak] = 1e6
    np.testing.assert_allclose(fill_masked(p, weak), np.tile(np.linspace(1.0, 2.0, 1000), (2, 1)))
    mem = SpurMemory(hold_s=1.0)
    mem.update(0.0, [Spur(2e6, 100.0, 50.0)])
    mem.update(0.5, [])
    assert len(mem.missing_from([])) == 1 and mem.missing_from([Spur(2e6 + 20, 5.0, 50.0)]) == []
    mem.update(1.6, [])
    assert mem.known() == []


def test_whittle_with_masked_bins_stays_unbiased():
    # a Gaussian line on a Welch-like PSD with its peak bins masked (a spur on top of it)
    from ldvsig.estimators import estimate_line

    rng = np.random.default_rng(5)
    f = np.arange(2048) * 1e3
    k_avg = 100
    truth = 1.0 + 20 * np.exp(-0.5 * ((f - 1.0e6) / 5e3) ** 2)
    psd = truth * rng.gamma(k_avg, 1.0 / k_avg, size=(200, f.size))
    keep = np.ones(f.size, bool)
    keep[1004:1008] = False  # a spur one line width above the centre
    psd[:, ~keep] *= 50
    masked = estimate_line(f, psd, floor=1.0, method="whittle", band=(0.9e6, 1.1e6),
                           n_averages=k_avg, mask=keep)
    z = (masked.f_hz - 1.0e6) / masked.sigma_f_hz
    assert abs(np.mean(z)) < 0.3 and 0.7 < np.std(z) < 1.4, (np.mean(z), np.std(z))
    plain = estimate_line(f, psd, floor=1.0, method="whittle", band=(0.9e6, 1.1e6),
                          n_averages=k_avg)
    assert np.mean(plain.f_hz) - 1.0e6 > 10 * np.mean(masked.sigma_f_hz)  # pulled by it


def test_tone_estimators_ignore_dc_and_report_efficiency_scaled_sigma():
    from ldvsig.estimators import TONE_EFFICIENCY, TONE_ESTIMATORS, estimate_tone, tone_crb_hz

    rng = np.random.default_rng(8)
    n, fs = 1024, 1e6
    t = np.arange(n) / fs
    f0 = rng.uniform(40e3, 60e3, 400)
    x = (np.cos(2 * np.pi * f0[:, None] * t + rng.uniform(0, 6.3, (400, 1)))
         + rng.normal(0, 0.3, (400, n)) + 5.0)  # a DC offset 5x the tone's amplitude
    eta = 0.5 / 0.09
    for name in TONE_ESTIMATORS:
        est = estimate_tone(x, fs, method=name, band=(20e3, 100e3))
        z = (est.f_hz - f0) / est.sigma_f_hz
        assert 0.75 < np.std(z) < 1.3, (name, np.std(z))
        # not the bare bound: scaled by the interpolator's efficiency
        crb = tone_crb_hz(eta, n, fs)
        assert np.median(est.sigma_f_hz) > 0.9 * TONE_EFFICIENCY[name][0] * crb, name


@pytest.mark.parametrize("nb", [1000, 177_000, 177_003, 200])
def test_block_floor_is_block_median_over_ln2(nb):
    from ldvsig.spurs import _block_floor

    rng = np.random.default_rng(16)
    p = (rng.exponential(1.0, nb) * np.geomspace(1.0, 0.1, nb)).astype(np.float32)
    p[::97] = 0.0
    nblk = max(1, nb // 256)
    L = nb // nblk
    med = np.median(p[: nblk * L].reshape(nblk, L)[:, ::4], axis=1) / math.log(2.0)
    ref = np.repeat(med, L)
    ref = np.maximum(np.concatenate([ref, np.full(nb - ref.size, med[-1])]), 1e-30)
    out = _block_floor(p)
    assert out.dtype == np.float32
    np.testing.assert_array_equal(out, ref)  # np.median's value, bit for bit
    p[8] = np.nan  # (a bin of the median's every 4th)
    assert np.isnan(_block_floor(p)[0])  # as np.median


def test_frame_checks_kernel_path_equals_numpy_path():
    """The numba sub-block pass (C-contiguous frames) and the NumPy one decide alike."""
    from ldvsig.pipeline import frame_checks

    rng = np.random.default_rng(17)
    x = np.rint(rng.normal(0, 800, (12, 8192))).astype(np.int16)
    x[1] = np.clip(x[1], -1200, 1200)  # clipped both ways
    x[2] = np.clip(x[2], None, 900)  # clipped at the top only
    x[3, 10:15] = x[3].max()  # a few samples (< 8) at the top: not clipped
    x[4] = 5  # constant
    x[5, 4000:4200] = 0  # lost samples
    x[6, 100:200] *= 40  # a burst
    x[7] = np.clip(x[7], -2500, 2500)  # a rail the tail barely reaches: not clipped
    x[8, ::2] = 1200  # half the samples on one value
    fast = frame_checks(x)
    slow = frame_checks(np.asfortranarray(x))  # (not C-contiguous: the NumPy path)
    np.testing.assert_array_equal(fast, slow)
    assert fast[1] == fast[2] == REASON_CLIPPED and fast[3] != REASON_CLIPPED
    assert fast[4] == REASON_CONSTANT and fast[0] == 0
