"""Kalman filter algebra and RTS smoother on synthetic linear systems; error propagation
against the nonlinear strapdown."""

import numpy as np
import pytest

from nav import filter as kf
from nav import smoother
from nav.error_model import EXTENDED18, PAPER14, discretize, system_matrix


def _linear_system(rng, n_steps=60):
    """Constant-velocity model, position measured: x = [p, v]."""
    dt = 1.0
    phi = np.array([[1.0, dt], [0.0, 1.0]])
    q = 0.01 * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    h = np.array([[1.0, 0.0]])
    r = np.array([[0.5**2]])
    x = np.array([0.0, 1.0])
    xs, zs = [], []
    lq = np.linalg.cholesky(q)
    for _ in range(n_steps):
        x = phi @ x + lq @ rng.standard_normal(2)
        xs.append(x)
        zs.append(h @ x + 0.5 * rng.standard_normal(1))
    return phi, q, h, r, np.array(xs), np.array(zs)


def test_joseph_update_equals_textbook_update():
    rng = np.random.default_rng(0)
    a = rng.standard_normal((4, 4))
    p = a @ a.T + np.eye(4)
    x = rng.standard_normal(4)
    h = rng.standard_normal((2, 4))
    r = np.diag([0.3, 0.7])
    z = rng.standard_normal(2)
    res = kf.update(x, p, z, h, r)
    s = h @ p @ h.T + r
    k = p @ h.T @ np.linalg.inv(s)
    np.testing.assert_allclose(res.x, x + k @ (z - h @ x), rtol=1e-12)
    np.testing.assert_allclose(res.p, (np.eye(4) - k @ h) @ p, rtol=1e-10, atol=1e-12)
    nu = z - h @ x
    assert res.nis == pytest.approx(nu @ np.linalg.solve(s, nu), rel=1e-12)


def test_gate_rejects_outliers_at_the_chi2_quantile():
    p = np.eye(2)
    x = np.zeros(2)
    h = np.eye(2)
    r = np.eye(2)
    gate = kf.chi2_threshold(0.99, 2)
    assert gate == pytest.approx(-2 * np.log(0.01), rel=1e-9)      # chi2(2) closed form
    ok = kf.update(x, p, [1.0, 1.0], h, r, gate=gate)
    bad = kf.update(x, p, [5.0, 5.0], h, r, gate=gate)
    assert ok.accepted and not bad.accepted
    np.testing.assert_array_equal(bad.x, x)
    # about 1 % of consistent innovations are rejected
    rng = np.random.default_rng(1)
    z = rng.standard_normal((4000, 2)) * np.sqrt(2.0)
    rej = np.mean([not kf.update(x, p, zi, h, r, gate=gate).accepted for zi in z[:1500]])
    assert 0.003 < rej < 0.02


def test_guard_covariance_symmetrises_and_fixes_negative_variance():
    p = np.array([[1.0, 0.2, 0.0], [0.1, -1e-9, 0.0], [0.0, 0.0, 2.0]])
    g = kf.guard_covariance(p)
    np.testing.assert_allclose(g, g.T)
    assert g[1, 1] == 0.0 and g[0, 1] == 0.0
    assert np.all(np.linalg.eigvalsh(g) >= -1e-15)


def test_rts_smoother_equals_batch_least_squares():
    """For a linear Gaussian system the RTS smoother is the batch MAP solution."""
    rng = np.random.default_rng(2)
    phi, q, h, r, xs, zs = _linear_system(rng, 40)
    n = len(zs)
    x0, p0 = np.array([0.0, 1.0]), np.diag([4.0, 1.0])
    # forward filter storing what the smoother needs
    x, p = x0.copy(), p0.copy()
    xf, pf, xp, pp = [], [], [], []
    for k in range(n):
        if k:
            x, p = kf.predict(x, p, phi, q)
        xp.append(x.copy())
        pp.append(p.copy())
        res = kf.update(x, p, zs[k], h, r)
        x, p = res.x, res.p
        xf.append(x.copy())
        pf.append(p.copy())
    phis = np.broadcast_to(phi, (n, 2, 2))
    sm = smoother.rts_smooth(np.array(xf), np.array(pf), np.array(xp), np.array(pp), phis)
    # batch: minimise prior + dynamics + measurement terms (all linear): normal equations
    m = 2 * n
    rows, rhs, w = [], [], []
    e = np.zeros((2, m))
    e[:, 0:2] = np.eye(2)
    rows.append(e)
    rhs.append(x0)
    w.append(np.linalg.inv(p0))
    qi = np.linalg.inv(q)
    for k in range(1, n):
        e = np.zeros((2, m))
        e[:, 2 * k:2 * k + 2] = np.eye(2)
        e[:, 2 * k - 2:2 * k] = -phi
        rows.append(e)
        rhs.append(np.zeros(2))
        w.append(qi)
    for k in range(n):
        e = np.zeros((1, m))
        e[:, 2 * k:2 * k + 2] = h
        rows.append(e)
        rhs.append(zs[k])
        w.append(np.linalg.inv(r))
    a = sum(ei.T @ wi @ ei for ei, wi in zip(rows, w, strict=True))
    b = sum(ei.T @ wi @ ri for ei, wi, ri in zip(rows, w, rhs, strict=True))
    batch = np.linalg.solve(a, b).reshape(n, 2)
    np.testing.assert_allclose(sm.x, batch, rtol=1e-8, atol=1e-8)
    cov = np.linalg.inv(a)
    for k in (0, n // 2, n - 1):
        np.testing.assert_allclose(sm.p[k], cov[2 * k:2 * k + 2, 2 * k:2 * k + 2], rtol=1e-7,
                                   atol=1e-10)


def test_closed_loop_smoothing_equals_open_loop_smoothing():
    """Feedback filter + smoother about the corrected nominal == plain RTS (linear case)."""
    rng = np.random.default_rng(3)
    phi, q, h, r, xs, zs = _linear_system(rng, 30)
    n = len(zs)
    x0, p0 = np.array([0.0, 1.0]), np.diag([4.0, 1.0])
    # open loop
    x, p = x0.copy(), p0.copy()
    ol = dict(xf=[], pf=[], xp=[], pp=[])
    for k in range(n):
        if k:
            x, p = kf.predict(x, p, phi, q)
        ol["xp"].append(x.copy())
        ol["pp"].append(p.copy())
        res = kf.update(x, p, zs[k], h, r)
        x, p = res.x, res.p
        ol["xf"].append(x.copy())
        ol["pf"].append(p.copy())
    phis = np.broadcast_to(phi, (n, 2, 2))
    sm_ol = smoother.rts_smooth(*(np.array(ol[k]) for k in ("xf", "pf", "xp", "pp")), phis)
    # closed loop: nominal propagated by phi, error state reset after each update
    nom = x0.copy()
    p = p0.copy()
    noms, corr, pf, pp = [], [], [], []
    for k in range(n):
        if k:
            nom = phi @ nom
            _, p = kf.predict(np.zeros(2), p, phi, q)
        pp.append(p.copy())
        # error state = nominal - truth; the measurement residual is H nom - z
        res = kf.update(np.zeros(2), p, h @ nom - zs[k], h, r)
        nom = nom - res.x
        p = res.p
        noms.append(nom.copy())
        corr.append(res.x.copy())
        pf.append(p.copy())
    xpost, xprior = smoother.feedback_priors(np.array(corr))
    sm = smoother.rts_smooth(xpost, np.array(pf), xprior, np.array(pp), phis)
    np.testing.assert_allclose(np.array(noms), np.array(ol["xf"]), atol=1e-10)
    np.testing.assert_allclose(np.array(noms) - sm.x, sm_ol.x, atol=1e-9)


@pytest.mark.parametrize("layout", [PAPER14, EXTENDED18])
def test_correct_nominal_applies_paper_equations(layout):
    rng = np.random.default_rng(4)
    dx = rng.standard_normal((2, layout.n)) * 1e-4
    from nav.rotations import quat_to_mat, rotvec_to_mat

    q0 = np.array([[1.0, 0, 0, 0], [0.9, 0.1, -0.2, 0.3]])
    q0 /= np.linalg.norm(q0, axis=1, keepdims=True)
    out = kf.correct_nominal(layout, dx, lat=np.array([0.5, 0.6]), lon=np.array([2.0, 2.1]),
                             h=np.array([10.0, 20.0]), vel_n=np.ones((2, 3)), quat_nb=q0,
                             gyro_bias=np.zeros((2, 3)), accel_bias=np.zeros((2, 3)),
                             ldv=np.zeros((2, 3)))
    i = layout.index
    np.testing.assert_allclose(out["lat"], [0.5, 0.6] - dx[:, i("dL")])
    np.testing.assert_allclose(out["vel_n"][:, 0], 1.0 - dx[:, i("dv_E")])
    np.testing.assert_allclose(out["ldv"][:, 0], -dx[:, i("ldv_dK")])
    np.testing.assert_allclose(out["gyro_bias"][:, 2], dx[:, i("eps_z")])
    phi = dx[1, [i("phi_E"), i("phi_N"), i("phi_U")]]
    np.testing.assert_allclose(quat_to_mat(out["quat_nb"][1]),
                               rotvec_to_mat(phi) @ quat_to_mat(q0[1]), atol=1e-12)
    if layout is PAPER14:
        np.testing.assert_allclose(out["h"], [10.0, 20.0])


def test_error_propagation_matches_strapdown_along_a_drive():
    """Phi from F predicts how a small initial error evolves in the real mechanization."""
    from nav import rotations as rot
    from nav.align import misalignment
    from nav.sim.drive import simulate_drive
    from nav.strapdown import initial_state, integrate

    d = simulate_drive("short", imu="ideal", seed=2, duration_s=150.0)
    tr = d.truth
    t0, t1 = 70.0, 130.0                      # driving, with speed changes
    i0, i1 = np.searchsorted(d.imu_t, [t0, t1])
    k = int(round(t0 * 10))
    lat, lon, h = np.radians(tr["lla"][k][0]), np.radians(tr["lla"][k][1]), tr["lla"][k][2]
    s_true = initial_state(lat=lat, lon=lon, h=h, t=d.imu_t[i0 - 1],
                           euler=np.radians(tr["att_deg"][k]), vel_n=tr["vel_enu"][k])
    lay = EXTENDED18
    x0 = np.zeros(18)
    x0[[0, 1, 2, 3, 5, 9, 13]] = [5e-5, -5e-5, 2e-4, 0.01, -0.005, 5e-8, 5e-4]
    out = kf.correct_nominal(lay, -x0[None], lat=np.array([lat]), lon=np.array([lon]),
                             h=np.array([h]), vel_n=s_true.vel_n[None],
                             quat_nb=s_true.quat_nb[None], gyro_bias=np.zeros((1, 3)),
                             accel_bias=np.zeros((1, 3)), ldv=np.zeros((1, 3)))
    s_pert = s_true.replace(vel_n=out["vel_n"][0], quat_nb=out["quat_nb"][0])
    st, sp = s_true, s_pert
    phi_tot = np.eye(18)
    for j in range(i0, i1, 20):
        sl = slice(j, min(j + 20, i1))
        dt = np.diff(d.imu_t[sl], prepend=st.t)
        st, ht = integrate(st, d.dtheta[sl], d.dvel[sl], t=d.imu_t[sl], vertical="free")
        sp, _ = integrate(sp, d.dtheta[sl] + np.outer(dt, x0[9:12]),
                          d.dvel[sl] + np.outer(dt, x0[12:15]), t=d.imu_t[sl], vertical="free")
        f = system_matrix(st.lat, st.h, st.vel_n, rot.quat_to_mat(st.quat_nb), ht.f_n_mean,
                          layout=lay)
        phi_tot = discretize(f, np.zeros(18), ht.duration_s)[0] @ phi_tot
    pred = phi_tot @ x0
    act = np.concatenate([misalignment(rot.quat_to_mat(sp.quat_nb), rot.quat_to_mat(st.quat_nb)),
                          sp.vel_n - st.vel_n, [sp.lat - st.lat, sp.lon - st.lon, sp.h - st.h]])
    # attitude to 0.5 %, velocity to 1 %, position to 1 % of their size
    for sl, tol in ((slice(0, 3), 5e-3), (slice(3, 6), 1e-2), (slice(6, 9), 1e-2)):
        scale = np.abs(act[sl]).max()
        np.testing.assert_allclose(pred[sl], act[sl], atol=tol * scale)
