"""Tests of nav.align: exact recovery, bias-induced errors vs theory, noise sigma."""

import numpy as np
import pytest

from nav import align, earth
from nav import rotations as rot

LAT = np.radians(34.0)


def _static(c_nb, n, fs, *, gyro_bias=0.0, accel_bias=0.0, lat=LAT, h=0.0):
    w_b = c_nb.T @ earth.omega_ie_n(lat) + gyro_bias
    f_b = -c_nb.T @ earth.gravity_n(lat, h) + accel_bias
    return np.tile(w_b / fs, (n, 1)), np.tile(f_b / fs, (n, 1))


@pytest.mark.parametrize("euler_deg", [(0, 0, 0), (3, -2, 90), (-8, 12, 235.0), (1, 1, 359.5)])
def test_recovers_attitude_exactly(euler_deg):
    c = rot.euler_to_mat_nb(*np.radians(euler_deg))
    dth, dv = _static(c, 2000, 100.0)
    res = align.coarse_align(dth, dv, 0.01, lat=LAT)
    np.testing.assert_allclose(res.mat_nb, c, atol=1e-12)
    assert np.max(np.abs(align.misalignment(res.mat_nb, c))) < 1e-12
    assert res.duration_s == pytest.approx(20.0) and res.n_samples == 2000
    assert abs(res.gravity_residual_mps2) < 1e-12 and abs(res.earth_rate_residual_radps) < 1e-15


@pytest.mark.parametrize("lat_deg", [0.0, 34.0, 60.0, -45.0])
def test_bias_errors_match_theory(lat_deg):
    lat = np.radians(lat_deg)
    c = rot.euler_to_mat_nb(*np.radians([2.0, -3.0, 130.0]))
    gyro = np.radians(np.array([0.01, -0.02, 0.015])) / 3600  # deg/h -> rad/s
    acc = np.array([1e-4, -2e-4, 3e-4]) * 9.8  # 0.1 .. 0.3 mg
    dth, dv = _static(c, 500, 100.0, gyro_bias=gyro, accel_bias=acc, lat=lat)
    res = align.coarse_align(dth, dv, 0.01, lat=lat)
    phi = align.misalignment(res.mat_nb, c)
    pred = align.predicted_alignment_errors(gyro, acc, lat, mat_nb=c)
    # first-order theory: residuals are second order (phi_U * phi_level ~ 3e-7 rad)
    np.testing.assert_allclose(phi, pred.phi_n, rtol=0, atol=2e-3 * np.max(np.abs(phi)))
    de = align.misalignment_to_euler_error(pred.phi_n, c)
    np.testing.assert_allclose(np.angle(np.exp(1j * (res.euler - rot.mat_nb_to_euler(c)))), de,
                               rtol=0, atol=3e-3 * np.max(np.abs(phi)))


def test_heading_error_textbook_number():
    # 0.01 deg/h east gyro bias at 34 deg: phi_U = -eps_E / (Omega cos L) = -2.757 arcmin
    eps_e = np.radians(0.01) / 3600
    pred = align.predicted_alignment_errors([eps_e, 0, 0], [0, 0, 0], LAT)
    assert np.degrees(pred.heading) * 60 == pytest.approx(
        -0.01 / (np.degrees(earth.OMEGA_IE) * 3600 * np.cos(LAT)) * 180 / np.pi * 60, rel=1e-9)
    assert np.degrees(pred.heading) * 60 == pytest.approx(-2.757, abs=0.001)
    # 0.1 mg north accelerometer bias -> phi_E = -1e-4 g / g = -20.6 arcsec
    pred = align.predicted_alignment_errors([0, 0, 0], [0, 1e-4 * earth.gravity(LAT), 0], LAT)
    assert np.degrees(pred.phi_n[0]) * 3600 == pytest.approx(-20.63, abs=0.01)


def test_noise_sigma_is_consistent():
    """Monte Carlo: reported sigmas match the scatter of the estimates (within 25 %)."""
    rng = np.random.default_rng(11)
    c = rot.euler_to_mat_nb(*np.radians([1.0, 2.0, 60.0]))
    fs, n = 100.0, 3000
    dth0, dv0 = _static(c, n, fs)
    arw, vrw = np.radians(0.05) / 60, 1e-3  # rad/sqrt(s), m/s/sqrt(s)
    phis, sig = [], []
    for _ in range(60):
        dth = dth0 + rng.normal(0, arw / np.sqrt(fs), (n, 3))
        dv = dv0 + rng.normal(0, vrw / np.sqrt(fs), (n, 3))
        res = align.coarse_align(dth, dv, 1 / fs, lat=LAT)
        phis.append(align.misalignment(res.mat_nb, c))
        sig.append(res.phi_sigma)
    scatter = np.std(phis, axis=0)
    np.testing.assert_allclose(scatter, np.mean(sig, axis=0), rtol=0.25)
    # theory: level sigma = vrw / sqrt(T) / g, heading = arw / sqrt(T) / (Omega cos L)
    t = n / fs
    assert np.mean(sig, axis=0)[0] == pytest.approx(vrw / np.sqrt(t) / 9.797, rel=0.05)
    assert np.mean(sig, axis=0)[2] == pytest.approx(
        np.hypot(arw / np.sqrt(t) / (earth.OMEGA_IE * np.cos(LAT)),
                 vrw / np.sqrt(t) * np.tan(LAT) / 9.797), rel=0.05)
    assert np.all(res.euler_sigma > 0)


def test_bias_sigma_enters_uncertainty():
    c = np.eye(3)
    dth, dv = _static(c, 100, 100.0)
    s = np.radians(0.01) / 3600
    res = align.coarse_align(dth, dv, 0.01, lat=LAT, gyro_bias_sigma_radps=s)
    assert res.phi_sigma[2] == pytest.approx(s / (earth.OMEGA_IE * np.cos(LAT)), rel=1e-9)
    assert res.euler_sigma[2] == pytest.approx(res.phi_sigma[2], rel=1e-6)


def test_bad_input():
    c = np.eye(3)
    dth, dv = _static(c, 100, 100.0)
    with pytest.raises(ValueError, match="not at rest"):
        align.coarse_align(dth, dv * 1.2, 0.01, lat=LAT)
    with pytest.raises(ValueError, match="not at rest"):
        align.coarse_align(dth + 0.001, dv, 0.01, lat=LAT)
    with pytest.raises(ValueError, match="too short"):
        align.coarse_align(dth[:1], dv[:1], 0.01, lat=LAT)
    bad = dv.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        align.coarse_align(dth, bad, 0.01, lat=LAT)
