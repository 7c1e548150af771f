"""Bench calibration: recovery of known truth, honest uncertainty, bad input."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.signal import lfilter

from calib.bench import (
    apply_calibration,
    bench_residuals,
    calibrate_bench,
    detect_plateaus,
    estimate_time_offset,
    fit_scale,
)
from calib.simulate import simulate_bench
from ldvsig.errors import InputError
from ldvsig.ldv_params import load_calibration, nominal_scale_factor, save_calibration
from ldvsig.track import Track


def _limit(sim):
    """Statistical limit of the scale error: relative noise / sqrt(valid frames)."""
    return sim.truth["noise"] / math.sqrt(sim.truth["n_valid"])


@pytest.mark.parametrize("profile", ["plateaus", "ramp"])
@pytest.mark.parametrize("bad", [(0.0, 0.0), (0.08, 0.02)])
def test_scale_error_within_3_sigma_of_statistical_limit(profile, bad):
    sim = simulate_bench(profile=profile, seed=11, scale_error=0.0023, dropouts=bad[0],
                         outliers=bad[1])
    res = calibrate_bench(sim.t_ref, sim.reference_mps, sim.track, n_bootstrap=50)
    cal = res.calibration
    lim = _limit(sim)
    assert abs(cal.scale_error - 0.0023) < 3 * lim
    # the reported sigma is the statistical limit (Tukey's 95 % efficiency allows ~3 %)
    assert 0.95 < cal.sigmas["scale_error"] / lim < 1.12
    assert 0.7 < cal.extra["scale_error_sigma_bootstrap"] / lim < 1.4
    k0 = nominal_scale_factor(sim.truth["wavelength_m"], sim.truth["beam_angle_deg"])
    assert cal.scale_factor_mps_per_hz == pytest.approx(k0 / (1 + cal.scale_error), rel=1e-12)
    # gross outliers are rejected, not merely down-weighted
    if bad[1]:
        assert cal.extra["n_rejected"] >= 0.9 * sim.truth["n_outliers"]


def test_sigma_coverage_over_seeds():
    """Monte-Carlo coverage of the reported 1-sigma (benchmarks/calib_bench_coverage.py: 200)."""
    z = []
    for seed in range(40):
        sim = simulate_bench(seed=100 + seed, duration_s=20.0, dropouts=0.05)
        res = calibrate_bench(sim.t_ref, sim.reference_mps, sim.track, n_bootstrap=0)
        z.append((res.calibration.scale_error - 0.002) / res.calibration.sigmas["scale_error"])
    z = np.abs(np.array(z))
    # binomial(40, 0.683): mean 27.3, sd 2.9; binomial(40, 0.954): mean 38.2, sd 1.3
    assert 20 <= np.sum(z < 1) <= 35
    assert np.sum(z < 2) >= 35
    assert np.max(z) < 4.5


@pytest.mark.parametrize("profile,delay", [("plateaus", 0.05), ("ramp", -0.137),
                                           ("ramp", 0.0123)])
def test_time_offset_recovered_sub_sample(profile, delay):
    sim = simulate_bench(profile=profile, seed=5, delay_s=delay, outliers=0.01)
    ok = sim.track.valid
    to = estimate_time_offset(sim.track.t[ok], sim.track.velocity_mps[ok], sim.t_ref,
                              sim.reference_mps, max_lag_s=1.0)
    # frames are 20 ms and reference samples 10 ms: well under a sample
    assert abs(to.offset_s - delay) < 1e-3
    assert to.peak_corr > 0.999


def test_time_offset_beyond_search_range_is_reported():
    sim = simulate_bench(seed=5, profile="ramp", delay_s=3.0)
    with pytest.raises(InputError, match="max-lag"):
        calibrate_bench(sim.t_ref, sim.reference_mps, sim.track, max_lag_s=1.0)
    res = calibrate_bench(sim.t_ref, sim.reference_mps, sim.track, max_lag_s=5.0,
                          n_bootstrap=0)
    assert res.calibration.extra["time_offset_s"] == pytest.approx(3.0, abs=1e-3)


def test_frequency_offset_recovered():
    k0 = nominal_scale_factor(1.55e-6, 60.0)
    f_off = 0.004 / k0  # a 4 mm/s offset
    sim = simulate_bench(seed=2, frequency_offset_hz=f_off, scale_error=-0.001)
    res = calibrate_bench(sim.t_ref, sim.reference_mps, sim.track, fit_offset=True,
                          n_bootstrap=0)
    cal = res.calibration
    assert abs(cal.frequency_offset_hz - f_off) < 3 * cal.sigmas["frequency_offset_hz"]
    assert abs(cal.scale_error + 0.001) < 3 * cal.sigmas["scale_error"]
    # without the offset in the model the scale is biased (by ~20 statistical limits), and
    # the fit says so: autocorrelated residuals inflate its sigma, linearity is off by > 0.1 %
    res0 = calibrate_bench(sim.t_ref, sim.reference_mps, sim.track, n_bootstrap=0)
    assert abs(res0.calibration.scale_error + 0.001) > 20 * _limit(sim)
    assert res0.calibration.extra["autocorr_inflation"] > 3
    assert res0.linearity.max_abs_ppm > 1000


def test_weighted_ls_matches_closed_form():
    rng = np.random.default_rng(0)
    v = rng.uniform(1, 10, 500)
    sig = 0.001 * v
    y = 1.003 * v + sig * rng.standard_normal(500)
    fit = fit_scale(v, y, sigma_mps=sig, loss="ls", n_bootstrap=0)
    w = 1 / sig ** 2
    e = np.sum(w * v * (y - v)) / np.sum(w * v * v)
    assert fit.scale_error == pytest.approx(e, abs=1e-13)
    chi2 = np.sum(w * (y - v - e * v) ** 2) / (500 - 1)
    # the fit's iid covariance: residual variance times (X'WX)^-1 (scaled by the MAD scale)
    assert fit.cov_iid[0, 0] == pytest.approx(chi2 / np.sum(w * v * v), rel=0.15)


def test_noise_model_when_track_has_no_sigma():
    sim = simulate_bench(seed=3)
    tr = dataclasses.replace(sim.track, velocity_sigma_mps=np.full(len(sim.track), np.nan))
    res = calibrate_bench(sim.t_ref, sim.reference_mps, tr, n_bootstrap=0)
    lim = _limit(sim)
    assert abs(res.calibration.scale_error - 0.002) < 3 * lim
    assert 0.9 < res.calibration.sigmas["scale_error"] / lim < 1.25


def test_autocorrelated_residuals_inflate_sigma():
    """AR(1) noise (rho = 0.8): iid sigma is too small by sqrt((1+rho)/(1-rho)) = 3."""
    rho, n = 0.8, 4000
    t = (np.arange(n) + 0.5) / 50
    v = 5 + 4 * np.sin(2 * np.pi * t / 20)
    ests, sig_cov, sig_iid, sig_boot = [], [], [], []
    for seed in range(10):
        rng = np.random.default_rng(seed)
        w = rng.standard_normal(n) * math.sqrt(1 - rho ** 2)
        a = lfilter([1.0], [1.0, -rho], w)
        y = 1.001 * v + 0.005 * a
        fit = fit_scale(v, y, sigma_mps=np.full(n, 0.005), n_bootstrap=30, seed=seed)
        ests.append(fit.scale_error)
        sig_cov.append(fit.sigma_scale_error)
        sig_iid.append(math.sqrt(fit.cov_iid[0, 0]))
        sig_boot.append(fit.sigma_bootstrap[0])
    assert 2.2 < np.median(np.array(sig_cov) / np.array(sig_iid)) < 3.4
    # MC scatter of the estimates agrees with the HAC sigma, not with the iid one
    scatter = np.std(ests, ddof=1)
    assert 0.6 < np.median(sig_cov) / scatter < 1.6
    assert 0.5 < np.median(sig_boot) / scatter < 1.6


def test_plateaus_and_linearity():
    sim = simulate_bench(seed=4, n_levels=5)
    plats = detect_plateaus(sim.t_ref, sim.reference_mps)
    assert len(plats) == 9
    res = calibrate_bench(sim.t_ref, sim.reference_mps, sim.track, n_bootstrap=0)
    lin = res.linearity
    assert lin.kind == "plateau" and lin.n.size == 9
    np.testing.assert_allclose(np.sort(lin.speed_mps)[::2], np.linspace(1, 10, 5), atol=1e-9)
    z = lin.mean_residual_mps / lin.sem_mps
    assert np.max(np.abs(z)) < 4
    # a quadratic non-linearity shows up in the per-plateau residuals
    tr = sim.track
    v = tr.velocity_mps
    bent = dataclasses.replace(tr, velocity_mps=v + 2e-4 * (v - 5.5) ** 2)
    lin2 = calibrate_bench(sim.t_ref, sim.reference_mps, bent, n_bootstrap=0).linearity
    assert lin2.max_abs_ppm > 5 * lin.max_abs_ppm


def test_apply_and_residuals_and_save_load(tmp_path):
    sim = simulate_bench(seed=6, scale_error=0.004)
    res = calibrate_bench(sim.t_ref, sim.reference_mps, sim.track, n_bootstrap=20)
    cal = res.calibration
    p = save_calibration(tmp_path / "cal.json", cal)
    back = load_calibration(p)
    assert back.scale_error == cal.scale_error
    assert back.scale_factor_mps_per_hz == cal.scale_factor_mps_per_hz
    assert back.sigmas["scale_error"] == cal.sigmas["scale_error"]
    assert back.extra["time_offset_s"] == pytest.approx(0.05, abs=1e-3)
    t, r = bench_residuals(sim.track, sim.t_ref, sim.reference_mps, back)
    keep = np.abs(r) < 0.05
    assert abs(np.mean(r[keep])) < 3e-4
    # before calibration the residuals carry the 0.4 % scale error
    _, r0 = bench_residuals(sim.track, sim.t_ref, sim.reference_mps,
                            dataclasses.replace(back, scale_error=0.0))
    assert np.mean(r0[np.abs(r0) < 0.1]) > 0.01
    cor = apply_calibration(sim.track, back)
    ok = cor.valid
    np.testing.assert_allclose(cor.velocity_mps[ok], sim.track.velocity_mps[ok] / 1.0040,
                               rtol=1e-4)
    with pytest.raises(InputError, match="already"):
        apply_calibration(cor, back)


def test_constant_speed_says_why():
    sim = simulate_bench(seed=1, v_min_mps=5.0, v_max_mps=5.001)
    with pytest.raises(InputError, match="time offset is unobservable"):
        calibrate_bench(sim.t_ref, sim.reference_mps, sim.track)
    with pytest.raises(InputError, match="inseparable"):
        calibrate_bench(sim.t_ref, sim.reference_mps, sim.track, time_offset=0.0,
                        fit_offset=True)
    res = calibrate_bench(sim.t_ref, sim.reference_mps, sim.track, time_offset=0.0,
                          n_bootstrap=0)
    assert res.calibration.extra["time_offset_observable"] is False
    assert abs(res.calibration.scale_error - 0.002) < 3 * _limit(sim)


def test_no_overlap_and_no_valid_frames():
    sim = simulate_bench(seed=1, duration_s=10.0)
    with pytest.raises(InputError, match="no overlap") as e:
        calibrate_bench(sim.t_ref + 100.0, sim.reference_mps, sim.track)
    assert "\n" not in str(e.value)
    dead = dataclasses.replace(sim.track, valid=np.zeros(len(sim.track), bool))
    with pytest.raises(InputError, match="no valid LDV frames"):
        calibrate_bench(sim.t_ref, sim.reference_mps, dead)
    with pytest.raises(InputError, match="increase"):
        calibrate_bench(sim.t_ref[::-1], sim.reference_mps, sim.track)
    bad = Track(t=sim.track.t, velocity_mps=sim.track.velocity_mps, valid=sim.track.valid)
    with pytest.raises(InputError, match="wavelength"):
        calibrate_bench(sim.t_ref, sim.reference_mps, bad)


def _spin_up_session(seed, e=0.002, tau=0.05, noise=0.002, dur=20.0):
    """One monotonic spin-up (a raised-cosine ramp 2 -> 12 m/s): scale and time offset
    correlate (the speed never comes back down), unlike the triangular ramps."""
    rng = np.random.default_rng(seed)

    def v(t):
        return 2.0 + 10.0 * (0.5 - 0.5 * np.cos(np.pi * np.clip(t, 0, dur) / dur))
    t_ref = np.arange(0, dur, 0.01)
    t = np.arange(0.5, dur - 0.5, 0.02)
    vt = v(t)
    vl = (1 + e) * vt * (1 + noise * rng.standard_normal(t.size))
    k0 = nominal_scale_factor(1.55e-6, 60.0)
    tr = Track(t=t, velocity_mps=vl, valid=np.ones(t.size, bool), f_doppler_hz=vl / k0,
               snr_db=np.zeros(t.size), width_hz=np.zeros(t.size),
               velocity_sigma_mps=noise * vt, rate_hz=50.0, wavelength_m=1.55e-6,
               beam_angle_deg=60.0, estimator="sim", attrs={})
    return t_ref, v(t_ref - tau), tr


def test_sigma_propagates_the_estimated_time_offset():
    """On a spin-up, holding the estimated tau fixed gives a sigma ~2x too small; the
    reported sigma (tau free) covers: std of the normalised error ~1 over 40 seeds."""
    z, z_fixed, z_tau = [], [], []
    for seed in range(40):
        c = calibrate_bench(*_spin_up_session(seed), n_bootstrap=0).calibration
        z.append((c.scale_error - 0.002) / c.sigmas["scale_error"])
        z_fixed.append((c.scale_error - 0.002) / c.extra["scale_error_sigma_tau_fixed"])
        z_tau.append((c.extra["time_offset_s"] - 0.05) / c.extra["time_offset_sigma_s"])
        assert c.extra["time_offset_sigma_inflation"] > 1.5
    # chi-square(40): std of z within [0.78, 1.22] at ~3 sigma
    assert 0.75 < np.std(z) < 1.25
    assert 0.75 < np.std(z_tau) < 1.3
    assert np.std(z_fixed) > 1.6          # the old, tau-fixed sigma was too small
