"""Inertial-frame (anti-sway) alignment: kernel against its NumPy twin, a synthetic swaying
stand-still with known attitude and biases, and the real PSINS laser-gyro excerpt."""

import math
from pathlib import Path

import numpy as np
import pytest

from nav import rotations as rot
from nav.align import coarse_align, misalignment
from nav.earth import OMEGA_IE, gravity, omega_ie_n
from nav.imu_formats import read_psins_imu
from nav.inertial_align import (
    accelerometer_level,
    accelerometer_level_tracked,
    attitude_chain,
    attitude_chain_reference,
    coarse_align_inertial,
    fine_align_inertial,
)

EXCERPT = Path(__file__).parent / "data" / "lasergyro-psins-excerpt.imu"
DPH = math.pi / 180 / 3600
MG = 9.80665e-3


def test_kernel_matches_reference():
    rng = np.random.default_rng(0)
    dth = rng.normal(0, 1e-3, (200, 3))
    np.testing.assert_allclose(attitude_chain(dth), attitude_chain_reference(dth), atol=1e-12)


def test_whiten_kernel_matches_reference():
    from nav._kernels import cholesky_whiten_kernel
    from nav.inertial_align import whiten_reference

    rng = np.random.default_rng(1)
    a = rng.normal(size=(40, 40))
    r = a @ a.T + 40 * np.eye(40)
    b = rng.normal(size=(40, 5))
    out, ld = cholesky_whiten_kernel(r, b)
    ref, ld_ref = whiten_reference(r, b)
    np.testing.assert_allclose(out, ref, rtol=1e-10, atol=1e-12)
    assert ld == pytest.approx(ld_ref, rel=1e-12)


def _swaying_standstill(seed, *, heading_deg=47.0, duration=300.0, rate=50.0, sway_deg=0.05):
    """Stand-still with a base rocking about all axes (0.05 deg, 0.2-0.5 Hz) and settling
    (a net tilt of 0.1-0.14 deg over the record, as on the excerpt), exact
    increments from the analytic attitude; constant biases; white sensor noise."""
    rng = np.random.default_rng(seed)
    lat = math.radians(34.0)
    g = float(gravity(lat, 0.0))
    n = int(duration * rate)
    t = np.arange(n + 1) / rate
    freq = np.array([0.31, 0.47, 0.23])
    amp = np.radians(sway_deg) * np.array([1.0, 0.7, 0.4])
    ph = rng.uniform(0, 2 * np.pi, 3)
    ang = amp * np.sin(2 * np.pi * freq * t[:, None] + ph)     # pitch, roll, yaw sway
    ang = ang + np.radians([0.1, -0.14, 0.05]) * t[:, None] / duration
    c0 = rot.euler_to_mat_nb(math.radians(0.5), math.radians(-0.3), math.radians(heading_deg))
    # body attitude C_b^n(t) = C0 R(sway); earth frame fixed in n; inertial rotation added
    c_sway = rot.rotvec_to_mat(ang)
    c_nb = c0 @ c_sway
    w_ie = omega_ie_n(lat)
    # body rotation over each step relative to n, plus the earth rate in b
    c_bn = np.swapaxes(c_nb[:-1], 1, 2)
    dth = rot.mat_to_rotvec(c_bn @ c_nb[1:]) + c_bn @ w_ie / rate
    dv = c_bn @ np.array([0.0, 0.0, g]) / rate
    eps = np.array([0.006, -0.004, 0.005]) * DPH
    nab = np.array([0.05, -0.08, 0.03]) * MG
    arw = 0.001 * math.pi / 180 / 60          # rad/sqrt(s)
    dth += eps / rate + rng.normal(0, arw * math.sqrt(rate) / rate, dth.shape)
    dv += nab / rate + rng.normal(0, 0.002 / 60 * math.sqrt(rate) / rate, dv.shape)
    return t[1:], dth, dv, lat, c_nb[-1], c_nb[0], eps, nab


def test_synthetic_sway_heading_and_level():
    t, dth, dv, lat, c_end, c_start, eps, nab = _swaying_standstill(3)
    dv_coarse = coarse_align(dth, dv, t=t, lat=lat)
    ca = coarse_align_inertial(dth, dv, t=t, lat=lat)
    fa = fine_align_inertial(dth, dv, t=t, lat=lat, gyro_bias_sigma_radps=0.01 * DPH,
                             accel_bias_sigma_mps2=0.1 * MG,
                             arw_radps_rthz=0.001 * math.pi / 180 / 60,
                             vrw_mps2_rthz=0.002 / 60)
    err_dv = np.degrees(misalignment(dv_coarse.mat_nb, c_end))
    err_ca = np.degrees(misalignment(ca.mat_nb_end, c_end))
    err_fa = np.degrees(misalignment(fa.mat_nb_end, c_end))
    # the sway ruins the double-vector heading (mean rate is not the earth rate) ...
    assert abs(err_dv[2]) > 2.0
    # ... the inertial-frame alignment reaches the gyrocompass limit:
    # eps_E / (Omega cos L) for 0.006 deg/h is 0.03 deg; the level the nabla / g limit
    limit_h = np.degrees(0.01 * DPH / (OMEGA_IE * math.cos(lat)))
    assert abs(err_ca[2]) < 3 * limit_h
    assert abs(err_fa[2]) < 3 * max(fa.phi_sigma_end[2] * 180 / math.pi, limit_h)
    assert np.all(np.abs(err_fa[:2]) < 0.1 * MG / 9.8 * 180 / math.pi * 3)
    # the estimates stay within 3 sigma of the truth
    assert np.all(np.abs(fa.accel_bias_mps2 - nab) < 3 * fa.accel_bias_sigma_mps2)
    assert np.all(np.abs(fa.gyro_bias_radps - eps) < 3 * fa.gyro_bias_sigma_radps)


def test_tracked_accelerometer_level_is_that_of_the_end_epoch():
    """The accelerometers' level at the last epoch of a swaying stand-still (their bias
    included): the gyro-tracked one recovers it, a mean over the last 10 s does not."""
    t, dth, dv, lat, c_end, _, _, nab = _swaying_standstill(3)
    f = c_end.T @ np.array([0.0, 0.0, float(gravity(lat, 0.0))]) + nab
    truth = np.degrees([math.asin(f[1] / np.linalg.norm(f)), -math.atan2(f[0], f[2])])
    tracked = np.degrees(accelerometer_level_tracked(dth, dv, t=t, lat=lat))
    window = np.degrees(accelerometer_level(dv, 1 / 50, window=500))
    assert np.all(np.abs(tracked - truth) < 1e-3)
    assert np.all(np.abs(window - truth) > 0.02)        # the sway of the last 10 s


@pytest.fixture(scope="module")
def excerpt():
    return read_psins_imu(EXCERPT)


def test_psins_reader(excerpt):
    log = excerpt
    assert log.t.shape == (30000,) and log.t[0] == pytest.approx(0.01)
    assert log.init["att_deg"][2] == pytest.approx(90.6)       # -(-90.6) PSINS yaw
    assert log.init["lat_deg"] == pytest.approx(34.246048)
    # first sample: 0 0 2 | 0 0 80 counts, 0.1 arcsec and 125 ug*s per count
    np.testing.assert_allclose(log.dtheta[0], [0, 0, 0.2 * math.pi / 180 / 3600])
    np.testing.assert_allclose(log.dvel[0], [0, 0, 80 * 125e-6 * 9.780327])


def test_excerpt_alignment_figures(excerpt):
    """Issue 10 targets on the real swaying-base record (paper tuning priors:
    gyro 0.012 deg/h, accelerometer 0.75 mg)."""
    log = excerpt
    lat = math.radians(log.init["lat_deg"])
    h = log.init["height_m"]
    dvc = coarse_align(log.dtheta, log.dvel, t=log.t, lat=lat, h=h)
    assert abs(dvc.euler_deg[2] - 90.6) > 5.0          # the double-vector failure it fixes
    ca = coarse_align_inertial(log.dtheta, log.dvel, t=log.t, lat=lat, h=h)
    assert ca.euler_end_deg[2] == pytest.approx(90.6, abs=0.15)
    fa = fine_align_inertial(log.dtheta, log.dvel, t=log.t, lat=lat, h=h,
                             gyro_bias_sigma_radps=0.012 * DPH, accel_bias_sigma_mps2=0.75 * MG,
                             arw_radps_rthz=0.001 * math.pi / 180 / 60,
                             vrw_mps2_rthz=0.002 / 60)
    assert fa.euler_end_deg[2] == pytest.approx(90.6, abs=0.15)
    # biases within 2 sigma of their prior
    assert np.all(np.abs(fa.accel_bias_mps2) < 2 * 0.75 * MG)
    assert np.all(np.abs(fa.gyro_bias_radps) < 2 * 0.012 * DPH)
    # level against the accelerometers' own at the end epoch, the sway tracked by the
    # gyros (a mean over the last 10 s is 0.010 deg off in roll: the base tilts in them)
    lv = np.degrees(accelerometer_level_tracked(log.dtheta, log.dvel, t=log.t, lat=lat, h=h))
    lv10 = np.degrees(accelerometer_level(log.dvel, 0.01, window=1000))
    assert abs(lv10[1] - lv[1]) > 0.008
    # the coarse alignment (no biases) is the accelerometers' level
    assert np.all(np.abs(ca.euler_end_deg[:2] - lv) < 0.001)
    # the fine one differs from it by exactly its horizontal bias estimates over g
    # (pitch by -nabla_y / g, roll by nabla_x / g), within 2 of its own sigma ...
    shift = np.degrees(np.array([-fa.accel_bias_mps2[1], fa.accel_bias_mps2[0]]) / 9.7955)
    np.testing.assert_allclose(fa.euler_end_deg[:2] - lv, shift, atol=0.002)
    assert np.all(np.abs(fa.euler_end_deg[:2] - lv) < 2 * fa.euler_sigma_end_deg[:2])
    # ... pitch within the 0.03 deg; roll is 0.040 deg off, since the data (the
    # base's tilt steps turn the body-fixed x bias) put -0.69 +- 0.51 mg into nabla_x
    assert abs(fa.euler_end_deg[0] - lv[0]) < 0.03


# ------------------------------------------------------------------------------------------
# issue 9: the end covariance on a still base with a residual-class IMU
RES_ARW = 0.001 * math.pi / 180 / 60        # rad/sqrt(s), 0.001 deg/sqrt(h)
RES_VRW = 0.0005 / 60                       # m/s/sqrt(s), the residual tuning's VRW
RES_SG = 0.0015 * DPH                       # prior 1-sigma (the tuning: 1.5 x the class)
RES_SA = 0.075 * MG


def _still_residual(seed, *, duration=300.0, rate=10.0, lat_deg=28.0):
    """A still base (attitude constant in n, random heading), gyro and accelerometer
    biases drawn at the residual class (0.001 deg/h, 0.05 mg), ARW 0.001 deg/sqrt(h) and
    VRW 0.0005 m/s/sqrt(h) white noise."""
    rng = np.random.default_rng(seed)
    lat = math.radians(lat_deg)
    g = float(gravity(lat, 0.0))
    n = int(duration * rate)
    dt = 1.0 / rate
    c_nb = rot.euler_to_mat_nb(math.radians(0.4), math.radians(-0.3),
                               rng.uniform(0, 2 * math.pi))
    eps = rng.normal(0, 0.001 * DPH, 3)
    nab = rng.normal(0, 0.05 * MG, 3)
    dth = np.tile(c_nb.T @ omega_ie_n(lat) * dt, (n, 1)) + eps * dt \
        + rng.normal(0, RES_ARW * math.sqrt(dt), (n, 3))
    dv = np.tile(c_nb.T @ np.array([0.0, 0.0, g]) * dt, (n, 1)) + nab * dt \
        + rng.normal(0, RES_VRW * math.sqrt(dt), (n, 3))
    t = np.arange(1, n + 1) * dt
    fa = fine_align_inertial(dth, dv, t=t, lat=lat, gyro_bias_sigma_radps=RES_SG,
                             accel_bias_sigma_mps2=RES_SA, arw_radps_rthz=RES_ARW,
                             vrw_mps2_rthz=RES_VRW)
    err = np.concatenate([misalignment(fa.mat_nb_end, c_nb), eps - fa.gyro_bias_radps,
                          nab - fa.accel_bias_mps2])       # [phi, eps, nabla] as cov_end
    return fa, err, lat, duration


def _heading_given_level(p, err):
    """Heading error and its variance given phi_E, phi_N, nabla_x, nabla_y (what the first
    accelerations of a drive separate)."""
    k = [0, 1, 6, 7]
    gain = np.linalg.solve(p[np.ix_(k, k)], p[k, 2])
    return err[2] - gain @ err[k], p[2, 2] - p[2, k] @ gain


def test_end_heading_sigma_given_level_is_the_gyrocompass_limit():
    """Knowing the end tilts and horizontal accelerometer biases buys a stand-still
    alignment almost nothing in heading: the earth rate's heading signature is a tilt of
    the size of the gyro noise's own attitude walk.  The end covariance must say
    ``sqrt((ARW / (Omega cos L sqrt(T)))^2 + (sigma_eps / (Omega cos L))^2)`` (53.9" and
    23.3" here), not the 25" it said without the walk."""
    fa, _, lat, dur = _still_residual(11)
    ocl = OMEGA_IE * math.cos(lat)
    limit = math.hypot(RES_ARW / (ocl * math.sqrt(dur)), RES_SG / ocl)
    _, var = _heading_given_level(fa.cov_end, np.zeros(9))
    assert math.sqrt(var) == pytest.approx(limit, rel=0.1)
    assert fa.phi_sigma_end[2] == pytest.approx(limit, rel=0.1)


def test_end_heading_nees_given_level_monte_carlo():
    """12 stand-stills: the heading NEES given the end level (tilts and horizontal biases)
    and the unconditional one stay within the 99 % chi-square(12) bounds of their mean
    (0.26-2.36); without the attitude walk in ``cov_end`` the conditional one is ~3-6."""
    n_c, n_u = [], []
    for seed in range(100, 112):
        fa, err, _, _ = _still_residual(seed)
        e, var = _heading_given_level(fa.cov_end, err)
        n_c.append(e**2 / var)
        n_u.append(err[2] ** 2 / fa.cov_end[2, 2])
    assert 0.26 < np.mean(n_c) < 2.36
    assert 0.26 < np.mean(n_u) < 2.36
