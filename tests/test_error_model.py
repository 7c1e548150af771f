"""Error-state dynamics against finite differences of the nonlinear mechanization."""

import numpy as np
import pytest

from nav import aiding, error_model
from nav.earth import OMEGA_IE, gravity, radii
from nav.rotations import euler_to_mat_nb, rotvec_to_mat

LAT0, H0 = 0.49, 120.0
VEL0 = np.array([11.0, -7.0, 0.4])
C0 = euler_to_mat_nb(0.03, -0.02, 1.1)
W_B = np.array([0.01, -0.004, 0.05])           # body rate, rad/s
F_B = np.array([0.6, 1.1, 9.7])                 # specific force, m/s^2


def _skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _rates(c, v, lat, h, w_b, f_b):
    """Nonlinear ENU mechanization (radii frozen at LAT0, the usual approximation)."""
    r_m, r_n = radii(LAT0)
    rm, rn = r_m + h, r_n + h
    w_ie = np.array([0, OMEGA_IE * np.cos(lat), OMEGA_IE * np.sin(lat)])
    w_en = np.array([-v[1] / rm, v[0] / rn, v[0] * np.tan(lat) / rn])
    cdot = c @ _skew(w_b) - _skew(w_ie + w_en) @ c
    vdot = c @ f_b - np.cross(2 * w_ie + w_en, v) + np.array([0, 0, -gravity(lat, h)])
    pdot = np.array([v[1] / rm, v[0] / (rn * np.cos(lat)), v[2]])
    return cdot, vdot, pdot


def _error_rate(x):
    """d/dt of the 15 INS error states for a computed state perturbed by x (full labels)."""
    phi, dv, dp, eps, nab = x[0:3], x[3:6], x[6:9], x[9:12], x[12:15]
    c_t = C0
    c_c = (np.eye(3) - _skew(phi)) @ C0
    p_t = np.array([LAT0, 0.3, H0])
    cd_t, vd_t, pd_t = _rates(c_t, VEL0, p_t[0], p_t[2], W_B, F_B)
    cd_c, vd_c, pd_c = _rates(c_c, VEL0 + dv, p_t[0] + dp[0], p_t[2] + dp[2], W_B + eps,
                              F_B + nab)
    # C~ = (I - [phi x]) C  =>  [phi' x] = -(C~' + [phi x] C') C^T
    m = -(cd_c + _skew(phi) @ cd_t) @ c_t.T
    phidot = np.array([m[2, 1], m[0, 2], m[1, 0]])
    return np.concatenate([phidot, vd_c - vd_t, pd_c - pd_t])


def test_system_matrix_matches_finite_differences():
    f_n = C0 @ F_B
    f_mat = error_model.system_matrix(LAT0, H0, VEL0, C0, f_n)
    scales = np.array([1e-5] * 3 + [1e-3] * 3 + [1e-7, 1e-7, 1e-1] + [1e-7] * 3 + [1e-4] * 3)
    for j in range(15):
        x = np.zeros(15)
        x[j] = scales[j]
        num = (_error_rate(x) - _error_rate(-x)) / (2 * scales[j])
        col = f_mat[:9, j]
        # the only terms F omits on purpose: none here (radii frozen), so match tightly
        np.testing.assert_allclose(num, col, rtol=1e-4, atol=1e-9 * max(1.0, np.abs(col).max()),
                                   err_msg=f"column {error_model.FULL_LABELS[j]}")
    # LDV states have no dynamics
    assert not np.any(f_mat[:, 15:])


def test_paper14_is_the_paper_structure():
    f_n = C0 @ F_B
    f14 = error_model.system_matrix(LAT0, H0, VEL0, C0, f_n, layout=error_model.PAPER14)
    assert f14.shape == (14, 14)
    lay = error_model.PAPER14
    assert lay.labels[:7] == ("phi_E", "phi_N", "phi_U", "dv_E", "dv_N", "dL", "dlambda")
    r_m, r_n = radii(LAT0)
    rm, rn = r_m + H0, r_n + H0
    ve, vn = VEL0[:2]
    a = OMEGA_IE * np.sin(LAT0) + ve * np.tan(LAT0) / rn
    b = OMEGA_IE * np.cos(LAT0) + ve / rn
    # paper eq. 5 blocks F11, F12, F13 (these are typeset correctly)
    np.testing.assert_allclose(f14[0:3, 0:3], [[0, a, -b], [-a, 0, -vn / rm], [b, vn / rm, 0]],
                               rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(f14[0:3, 3:5], [[0, -1 / rm], [1 / rn, 0], [np.tan(LAT0) / rn, 0]],
                               rtol=1e-12)
    cc = OMEGA_IE * np.cos(LAT0) + ve / np.cos(LAT0) ** 2 / rn
    np.testing.assert_allclose(f14[0:3, 5:7], [[0, 0], [-OMEGA_IE * np.sin(LAT0), 0], [cc, 0]],
                               rtol=1e-12)
    np.testing.assert_allclose(f14[0:3, 7:10], -C0, rtol=1e-12)
    np.testing.assert_allclose(f14[3:5, 10:12], C0[:2, :2], rtol=1e-12)   # F24
    np.testing.assert_allclose(f14[5:7, 3:5], [[0, 1 / rm], [1 / (rn * np.cos(LAT0)), 0]])


def test_discretize_matches_matrix_exponential():
    import scipy.linalg

    f_n = C0 @ F_B
    f_mat = error_model.system_matrix(LAT0, H0, VEL0, C0, f_n)
    qc = error_model.process_noise_density(layout=error_model.EXTENDED18, arw_radps_rthz=1e-6,
                                           vrw_mps_rthz=1e-4, gyro_bias_rw=1e-10,
                                           accel_bias_rw=1e-7)
    dt = 0.1
    phi, q = error_model.discretize(f_mat, qc, dt)
    # second-order Taylor series: the error against expm is third order in dt
    errs = [np.abs(error_model.discretize(f_mat, qc, d)[0] - scipy.linalg.expm(f_mat * d)).max()
            for d in (dt, dt / 2)]
    assert 7.0 < errs[0] / errs[1] < 9.0
    assert errs[0] < 1e-3
    # Van Loan's exact discrete Q
    n = 18
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n] = -f_mat
    m[:n, n:] = np.diag(qc)
    m[n:, n:] = f_mat.T
    e = scipy.linalg.expm(m * dt)
    q_exact = e[n:, n:].T @ e[:n, n:]
    np.testing.assert_allclose(np.diag(q), np.diag(q_exact), rtol=1e-3)
    # off-diagonal: equal to second order; compare as correlations
    keep = np.diag(q_exact) > 0
    sd = np.sqrt(np.diag(q_exact)[keep])
    dq = (q - q_exact)[np.ix_(keep, keep)]
    assert np.abs(dq / np.outer(sd, sd)).max() < 1e-2


@pytest.mark.parametrize("layout", [error_model.PAPER14, error_model.EXTENDED18])
def test_ldv_jacobian_matches_nonlinear_residual(layout):
    """z(x) = v~ - C~ u(y~, p~) s_m / (1 + K~) differentiated numerically."""
    rng = np.random.default_rng(3)
    s_true, k_true, y_true, p_true = 14.0, 2e-3, 0.01, -0.004
    c_true = C0
    u, _, _ = aiding.mount_axis(y_true, p_true)
    v_true = c_true @ (u * s_true)
    s_meas = (1 + k_true) * s_true
    full = error_model.FULL_LABELS

    def residual(x_full):
        phi, dv = x_full[0:3], x_full[3:6]
        dk, dy, dp = x_full[15], x_full[16], x_full[17]
        c_c = rotvec_to_mat(-phi) @ c_true
        w, _, _, _ = aiding.ldv_velocity_frames(c_c[None], np.array([s_meas]),
                                                scale_error=k_true + dk, mount_yaw=y_true + dy,
                                                mount_pitch=p_true + dp)
        return v_true + dv - w[0]

    x0 = np.zeros(18)
    w0, wy0, wp0, _ = aiding.ldv_velocity_frames(c_true[None], np.array([s_meas]),
                                                 scale_error=k_true, mount_yaw=y_true,
                                                 mount_pitch=p_true)
    h = aiding.ldv_jacobian(layout, w0[0], wy0[0], wp0[0], scale_error=k_true)
    for col, lab in enumerate(layout.labels):
        j = full.index(lab)
        eps = 1e-6
        x = x0.copy()
        x[j] = eps
        if j in (6, 7, 8) or 9 <= j < 15:
            assert np.allclose(h[:, col], 0)
            continue
        num = (residual(x) - residual(-x)) / (2 * eps)
        np.testing.assert_allclose(h[:, col], num, atol=1e-6 * (1 + np.abs(num).max()))
    assert rng is not None


@pytest.mark.parametrize("layout", [error_model.PAPER14, error_model.EXTENDED18])
def test_gnss_and_zupt_jacobians(layout):
    lat, lon, h = 0.49, 1.97, 80.0
    z0, hm, r = aiding.gnss_position_update(layout, lat, lon, h, lat, lon, h, sigma_m=5.0)
    assert np.allclose(z0, 0) and np.allclose(np.diag(r), 25.0)
    for lab, d in (("dL", 1e-7), ("dlambda", 1e-7), ("dh", 0.5)):
        i = layout.index(lab)
        if i is None:
            continue
        x = np.zeros(layout.n)
        x[i] = d
        dl = (x[layout.index("dL")], x[layout.index("dlambda")], x[i] if lab == "dh" else 0.0)
        z, _, _ = aiding.gnss_position_update(layout, lat + dl[0], lon + dl[1], h + dl[2],
                                              lat, lon, h, sigma_m=5.0)
        np.testing.assert_allclose(z, hm @ x, rtol=1e-6, atol=1e-9)
    z, hz, rz = aiding.zupt_update(layout, [0.1, -0.2, 0.3], sigma_mps=0.01)
    assert len(z) == (3 if layout.vertical else 2)
    np.testing.assert_allclose(hz @ np.eye(layout.n)[:, layout.indices("dv_E", "dv_N",
                                                                        "dv_U")], np.eye(len(z)))
