"""Exact IMU increments (cross-checked independently) and the IMU error models."""

import dataclasses
import math

import numpy as np
import pytest

from nav import earth
from nav.sim.imu import (
    DPH,
    DPSH,
    MG,
    MPSPSH,
    PRESETS,
    ImuSpec,
    apply_imu_errors,
    body_rates,
    exact_increments,
    imu_preset,
    mount_matrix,
)
from nav.sim.trajectory import ScenarioBuilder, scenario


@pytest.fixture(scope="module")
def short():
    return scenario("short")


def test_stationary_increments_are_earth_rate_and_gravity(short):
    t, dth, dv = exact_increments(short, 200.0, duration_s=10.0)
    assert len(t) == 2000 and t[0] == pytest.approx(0.005) and t[-1] == pytest.approx(10.0)
    lat, h = short.lat0, short.h0
    psi = math.radians(30.0)
    w = earth.OMEGA_IE
    want = np.array([-math.sin(psi) * w * math.cos(lat), math.cos(psi) * w * math.cos(lat),
                     w * math.sin(lat)]) * 0.005
    np.testing.assert_allclose(dth, np.broadcast_to(want, dth.shape), rtol=1e-12, atol=1e-20)
    g = float(earth.gravity(lat, h))
    np.testing.assert_allclose(dv, np.broadcast_to([0, 0, g * 0.005], dv.shape), atol=1e-15)


def test_constant_rate_spin_in_place_closed_form():
    """A turn at constant rate r while standing: omega_b = [-sin(psi) W cos L, cos(psi) W cos L,
    W sin L - r], integrated in closed form over each interval."""
    b = ScenarioBuilder(heading_deg=10.0)
    b.turn(720.0, rate_dps=20.0, entry_s=2.0)
    traj = b.build("spin")
    t, dth, dv = exact_increments(traj, 100.0)
    r = math.radians(720.0) / (traj.duration_s - 2.0)
    psi0 = math.radians(10.0) + r * 1.0  # heading at the end of the 2 s entry (mean rate r/2)
    sel = (t > 3.0) & (t < traj.duration_s - 3.0)
    t1 = t[sel]
    t0 = t1 - 0.01
    lat = traj.lat0
    w = earth.OMEGA_IE

    def ang(tt):
        return psi0 + r * (tt - 2.0)

    ix = w * math.cos(lat) * (np.cos(ang(t1)) - np.cos(ang(t0))) / r
    iy = w * math.cos(lat) * (np.sin(ang(t1)) - np.sin(ang(t0))) / r
    iz = (w * math.sin(lat) - r) * 0.01
    np.testing.assert_allclose(dth[sel, 0], ix, atol=1e-17)
    np.testing.assert_allclose(dth[sel, 1], iy, atol=1e-17)
    np.testing.assert_allclose(dth[sel, 2], iz, rtol=1e-12)
    g = float(earth.gravity(lat, traj.h0))
    np.testing.assert_allclose(dv[sel], np.broadcast_to([0, 0, g * 0.01], dv[sel].shape),
                               atol=1e-15)


def _independent_rates(traj, tn, mat_bv):
    """Angular rate from central differences of the DCM C_b^n(t) and specific force from
    central differences of the velocity: independent of the analytic rate formulas."""
    h = 1e-4
    ks = [traj.kinematics(tn + j * h) for j in (-2, -1, 1, 2)]
    k = traj.kinematics(tn)

    def deriv(get):  # fourth-order central difference
        return (get(ks[0]) - 8 * get(ks[1]) + 8 * get(ks[2]) - get(ks[3])) / (12 * h)

    c = k.mat_nv @ mat_bv.T
    dc = deriv(lambda q: q.mat_nv @ mat_bv.T)
    wsk = np.einsum("...ji,...jk->...ik", c, dc)
    w_nb = np.stack([wsk[..., 2, 1], wsk[..., 0, 2], wsk[..., 1, 0]], -1)
    acc = deriv(lambda q: q.vel_n)
    lat, _, hh = traj.position(tn)
    # earth terms written out from the textbook formulas (not nav.earth.omega_*)
    r_m, r_n = earth.radii(lat)
    ve, vn = k.vel_n[..., 0], k.vel_n[..., 1]
    w_ie = earth.OMEGA_IE * np.stack([0 * lat, np.cos(lat), np.sin(lat)], -1)
    w_en = np.stack([-vn / (r_m + hh), ve / (r_n + hh), ve * np.tan(lat) / (r_n + hh)], -1)
    g_n = np.stack([0 * lat, 0 * lat, -earth.gravity(lat, hh)], -1)
    f_n = acc + np.cross(2 * w_ie + w_en, k.vel_n) - g_n
    c_bn = np.swapaxes(c, -1, -2)
    w_ib = w_nb + np.einsum("...ij,...j->...i", c_bn, w_ie + w_en)
    f_b = np.einsum("...ij,...j->...i", c_bn, f_n)
    return w_ib, f_b


def test_increments_match_an_independent_computation(short):
    """Exact increments (Gauss-Legendre, analytic rates) against finite-difference rates
    integrated by composite Simpson on 16 sub-intervals, on a turning, accelerating,
    climbing stretch of the short scenario with a mounting rotation."""
    mat_bv = mount_matrix(math.radians(0.7), math.radians(-0.4))
    rate = 200.0
    t, dth, dv = exact_increments(short, rate, mat_bv=mat_bv)
    rng = np.random.default_rng(3)
    idx = np.sort(rng.choice(np.flatnonzero(t > 62.0), 60, replace=False))
    m = 16
    u = np.linspace(0.0, 1.0, m + 1)
    wts = np.ones(m + 1)
    wts[1:-1:2], wts[2:-1:2] = 4, 2
    wts *= (1.0 / rate) / (3 * m)
    tn = (t[idx] - 1.0 / rate)[:, None] + u[None, :] / rate
    w_ib, f_b = _independent_rates(short, tn, mat_bv)
    dth_ref = np.einsum("knj,n->kj", w_ib, wts)
    dv_ref = np.einsum("knj,n->kj", f_b, wts)
    np.testing.assert_allclose(dth[idx], dth_ref, rtol=0, atol=1e-13)
    np.testing.assert_allclose(dv[idx], dv_ref, rtol=0, atol=1e-12)
    assert np.abs(dth[idx, 2]).max() > 1e-4  # there is real rotation in the sample
    # analytic rates themselves against the finite differences
    w_a, f_a = body_rates(short, tn, mat_bv=mat_bv)
    np.testing.assert_allclose(w_a, w_ib, atol=1e-10)
    np.testing.assert_allclose(f_a, f_b, atol=1e-9)


def test_quadrature_order_converged(short):
    _, a4, v4 = exact_increments(short, 100.0, nodes=4, duration_s=120.0)
    _, a8, v8 = exact_increments(short, 100.0, nodes=8, duration_s=120.0, chunk=777)
    np.testing.assert_allclose(a4, a8, rtol=0, atol=1e-17)
    np.testing.assert_allclose(v4, v8, rtol=0, atol=1e-14)


def test_constant_bias_scale_and_misalignment_exact():
    rng = np.random.default_rng(0)
    dth = rng.normal(0, 1e-3, (500, 3))
    dv = rng.normal(0, 5e-2, (500, 3))
    spec = ImuSpec(gyro_bias_dph=(1.0, -2.0, 3.0), accel_bias_mg=(0.5, -0.25, 1.0),
                   gyro_scale_ppm=(100, 200, -300), accel_scale_ppm=(50, -50, 10),
                   gyro_misalign_arcsec=10.0, accel_misalign_arcsec=20.0)
    g, a, err = apply_imu_errors(dth, dv, 100.0, spec, seed=5)
    np.testing.assert_allclose(err.gyro_bias_radps, np.array([1.0, -2.0, 3.0]) * DPH)
    np.testing.assert_allclose(err.accel_bias_mps2, np.array([0.5, -0.25, 1.0]) * MG)
    kg = np.eye(3) + np.diag([100e-6, 200e-6, -300e-6]) + err.gyro_misalign
    np.testing.assert_allclose(g, dth @ kg.T + err.gyro_bias_radps * 0.01, rtol=1e-13)
    ka = np.eye(3) + np.diag([50e-6, -50e-6, 10e-6]) + err.accel_misalign
    np.testing.assert_allclose(a, dv @ ka.T + err.accel_bias_mps2 * 0.01, rtol=1e-13)
    assert np.all(np.diag(err.gyro_misalign) == 0)
    off = err.gyro_misalign[~np.eye(3, dtype=bool)]
    assert 0 < np.abs(off).max() < 5 * 10.0 * math.pi / 180 / 3600
    # seeded: same seed same draw, other seed another
    g2, _, _ = apply_imu_errors(dth, dv, 100.0, spec, seed=5)
    g3, _, _ = apply_imu_errors(dth, dv, 100.0, spec, seed=6)
    np.testing.assert_array_equal(g, g2)
    assert not np.array_equal(g, g3)


def _allan_dev(rate_series, fs, m):
    """Overlapping Allan deviation of a rate series at cluster size m (tau = m / fs)."""
    theta = np.concatenate([[0.0], np.cumsum(rate_series)]) / fs
    d = theta[2 * m:] - 2 * theta[m:-m] + theta[:-2 * m]
    tau = m / fs
    return np.sqrt(np.mean(d * d) / (2 * tau * tau))


def test_random_walks_by_allan_variance():
    fs = 100.0
    n = 200_000  # 2000 s
    spec = ImuSpec(gyro_arw_dpsh=0.05, accel_vrw_mpspsh=0.02)
    g, a, _ = apply_imu_errors(np.zeros((n, 3)), np.zeros((n, 3)), fs, spec, seed=11)
    q_g = 0.05 * DPSH  # rad / sqrt(s)
    q_a = 0.02 * MPSPSH
    for m in (1, 10, 100):
        tau = m / fs
        tol = 0.03 if m < 100 else 0.08
        for ax in range(3):
            ad_g = _allan_dev(g[:, ax] * fs, fs, m)
            ad_a = _allan_dev(a[:, ax] * fs, fs, m)
            assert ad_g == pytest.approx(q_g / math.sqrt(tau), rel=tol)
            assert ad_a == pytest.approx(q_a / math.sqrt(tau), rel=tol)


def test_gauss_markov_bias_instability_statistics():
    fs = 1.0
    n = 400_000
    tau = 40.0
    spec = ImuSpec(gyro_instability_dph=0.5, gyro_corr_s=tau, accel_instability_mg=0.2,
                   accel_corr_s=tau)
    g, a, err = apply_imu_errors(np.zeros((n, 3)), np.zeros((n, 3)), fs, spec, seed=2)
    np.testing.assert_allclose(g, err.gyro_gm_radps / fs, rtol=1e-12)
    b = err.gyro_gm_radps
    assert b.std(axis=0) == pytest.approx(np.full(3, 0.5 * DPH), rel=0.05)
    assert err.accel_gm_mps2.std(axis=0) == pytest.approx(np.full(3, 0.2 * MG), rel=0.05)
    lag = int(tau)
    for ax in range(3):
        rho = np.corrcoef(b[:-lag, ax], b[lag:, ax])[0, 1]
        assert rho == pytest.approx(math.exp(-1.0), abs=0.03)
    # total_bias is constant plus the Gauss-Markov part
    tg, _ = err.total_bias()
    np.testing.assert_array_equal(tg, b)


def test_presets():
    assert PRESETS["ideal"].is_ideal
    pc = PRESETS["paper-constant"]
    assert pc.gyro_bias_dph == (0.008, -0.008, 0.008)
    assert pc.accel_bias_mg == (0.5, -0.5, 0.5)
    assert pc.gyro_arw_dpsh == 0 and pc.gyro_instability_dph == 0
    assert PRESETS["paper"].gyro_arw_dpsh == 0.001
    assert PRESETS["paper-residual"].gyro_bias_dph == (0.001, -0.001, 0.001)
    assert PRESETS["paper-residual"].accel_bias_mg == (0.05, -0.05, 0.05)
    for name, spec in PRESETS.items():
        assert spec.name == name
        assert all(k.startswith("imu_") for k in spec.as_attrs())
    s = imu_preset("paper", gyro_arw_dpsh=0.002)
    assert s.gyro_arw_dpsh == 0.002 and s.gyro_bias_dph == (0.008, -0.008, 0.008)
    with pytest.raises(ValueError, match="unknown IMU preset"):
        imu_preset("nope")
    with pytest.raises(ValueError, match="unknown ImuSpec field"):
        imu_preset("paper", gyro_nonsense=1.0)
    with pytest.raises(ValueError, match="positive"):
        dataclasses.replace(PRESETS["paper"], gyro_corr_s=0.0)


def test_ideal_spec_changes_nothing():
    dth = np.ones((10, 3))
    g, a, err = apply_imu_errors(dth, 2 * dth, 200.0, PRESETS["ideal"], seed=0)
    np.testing.assert_array_equal(g, dth)
    np.testing.assert_array_equal(a, 2 * dth)
    assert np.all(err.gyro_bias_radps == 0)


def test_mount_matrix_column_is_spec_axis():
    yaw, pitch = 0.01, -0.02
    u = mount_matrix(yaw, pitch)[:, 1]
    np.testing.assert_allclose(u, [math.sin(yaw) * math.cos(pitch),
                                   math.cos(yaw) * math.cos(pitch), math.sin(pitch)])


def test_non_integer_rate_intervals_split_at_segment_boundaries(short):
    """At 333.3 Hz the whole-second segment boundaries fall inside intervals, where the
    profiles are only C2: those intervals are integrated piece by piece (reference: 8-node
    Gauss-Legendre on each smooth piece, computed here from body_rates)."""
    rate = 333.3
    t, dth, dv = exact_increments(short, rate)
    bp = short.breakpoints()
    bp = bp[(bp > 0) & (bp < t[-1])]
    bp = bp[np.abs(bp * rate - np.round(bp * rate)) > 1e-6]  # not on a sample time
    k = np.floor(bp * rate).astype(int)
    assert len(k) > 10
    x, w = np.polynomial.legendre.leggauss(8)

    def gl(a, b):
        om, f = body_rates(short, 0.5 * (a + b) + 0.5 * (b - a) * x)
        return om.T @ w * 0.5 * (b - a), f.T @ w * 0.5 * (b - a)

    for kk, b in zip(k, bp, strict=True):
        lo, hi = t[kk - 1], t[kk]
        assert lo < b < hi
        (a1, v1), (a2, v2) = gl(lo, b), gl(b, hi)
        np.testing.assert_allclose(dth[kk], a1 + a2, rtol=0, atol=1e-17)
        np.testing.assert_allclose(dv[kk], v1 + v2, rtol=0, atol=1e-15)
