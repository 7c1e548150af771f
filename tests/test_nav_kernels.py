"""The numba kernels of the navigation filter against the plain NumPy code they replace."""

import math

import numpy as np
import pytest
from fakes import FakeFilter

from nav import _kernels
from nav import filter as kf
from nav import rotations as rot
from nav.error_model import BEAM20, EXTENDED18, PAPER14, gravity_gradients, system_matrix
from nav.filter import ErrorStateFilter, FilterTuning, correct_nominal
from nav.measurements import (
    EpochContext,
    LdvBeam,
    Nhc,
    refer_to_epoch_end,
    refer_to_epoch_end_reference,
)
from nav.navigate import _epoch_samples_reference
from nav.strapdown import initial_state

_LAYOUTS = [PAPER14, EXTENDED18, BEAM20]


def _states(rng, k):
    lat = np.radians(30.0) + 0.01 * rng.standard_normal(k)
    h = 400.0 + 50.0 * rng.standard_normal(k)
    vel = rng.standard_normal((k, 3)) * [10.0, 10.0, 0.5]
    c = rot.euler_to_mat_nb(0.1 * rng.standard_normal(k), 0.1 * rng.standard_normal(k),
                            rng.uniform(0, 2 * np.pi, k))
    f_n = rng.standard_normal((k, 3)) + [0.0, 0.0, 9.8]
    return lat, h, vel, c, f_n


def test_system_matrix_kernel_equals_numpy():
    rng = np.random.default_rng(0)
    lat, h, vel, c, f_n = _states(rng, 7)
    ref = system_matrix(lat, h, vel, c, f_n, layout=BEAM20)
    dg_dh, dg_dl = gravity_gradients(float(lat[0]), float(h[0]))
    big = np.empty((20, 20))
    for i in range(7):
        _kernels.system_matrix_full_kernel(lat[i], h[i], *vel[i], c[i], *f_n[i], dg_dh, dg_dl,
                                           big)
        np.testing.assert_allclose(big, ref[i], rtol=1e-13, atol=1e-22)
        # the sparsity pattern is the same (the kernels skip zeros)
        np.testing.assert_array_equal(big != 0.0, ref[i] != 0.0)


def test_gravity_gradients_kernel_equals_numpy():
    for lat, h in ((0.0, 0.0), (0.5236, 412.7), (-1.2, 3100.0), (1.55, -80.0)):
        assert _kernels.gravity_gradients_kernel(lat, h) == gravity_gradients(lat, h)


def _filter(layout, rng):
    nav0 = initial_state(lat=np.radians(30.0), lon=np.radians(110.0), h=400.0, t=0.0,
                         mat_nb=rot.euler_to_mat_nb(0.01, -0.02, 0.7))
    sig = {lab: 1e-3 * (1 + i) for i, lab in enumerate(layout.labels)}
    f = ErrorStateFilter(layout, FilterTuning(), nav0, sig, ldv_params=(1e-3, 0.01, 0.02))
    a = rng.standard_normal((layout.n, layout.n)) * 1e-3
    f.p = f.p + a @ a.T
    f.x = rng.standard_normal(layout.n) * 1e-3
    return f


@pytest.mark.parametrize("layout", _LAYOUTS, ids=lambda lay: lay.name)
def test_propagate_kernel_equals_numpy(layout):
    rng = np.random.default_rng(1)
    lat, h, vel, c, f_n = _states(rng, 10)
    lat = np.radians(30.0) + 1e-6 * np.arange(10)     # one epoch: nearby sub-steps
    dt = np.full(10, 0.1) + 1e-3 * rng.standard_normal(10)
    fa = _filter(layout, rng)
    fb = ErrorStateFilter(layout, fa.tuning, fa.nav, {}, ldv_params=(1e-3, 0.01, 0.02))
    fb.x, fb.p = fa.x.copy(), fa.p.copy()
    tot = fa.propagate(lat, h, vel, c, f_n, dt)
    tot_ref = fb.propagate_reference(lat, h, vel, c, f_n, dt)
    scale = np.sqrt(np.outer(np.diag(fb.p), np.diag(fb.p)))
    np.testing.assert_allclose(fa.p / scale, fb.p / scale, rtol=0, atol=1e-13)
    np.testing.assert_allclose(fa.x, fb.x, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(tot, tot_ref, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(fa.last_f, fb.last_f, rtol=1e-13, atol=1e-22)
    assert np.array_equal(fa.p, fa.p.T)
    assert fa.propagate(lat, h, vel, c, f_n, dt, total=False) is None


@pytest.mark.parametrize("m", [1, 2, 3])
@pytest.mark.parametrize("gate", [None, 1e9, 0.5])
def test_joseph_update_kernel_equals_numpy(m, gate):
    rng = np.random.default_rng(10 + m)
    n = 20
    a = rng.standard_normal((n, n))
    p = a @ a.T + np.eye(n)
    x = rng.standard_normal(n)
    h = rng.standard_normal((m, n)) * (rng.random((m, n)) < 0.4)     # sparse-ish rows
    r = np.diag(rng.uniform(0.1, 1.0, m))
    z = rng.standard_normal(m) * 3
    res = kf.update(x, p, z, h, r, gate=gate)
    ref = kf.update_reference(x, p, z, h, r, gate=gate)
    assert res.accepted == ref.accepted
    assert res.nis == pytest.approx(ref.nis, rel=1e-12)
    np.testing.assert_allclose(res.innovation, ref.innovation, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(res.s, ref.s, rtol=1e-13)
    np.testing.assert_allclose(res.x, ref.x, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(res.p, ref.p, rtol=1e-10, atol=1e-12)
    if not res.accepted:
        assert res.x is x and res.p is p


def test_joseph_update_kernel_rejects_singular_and_nonpositive_innovations():
    p = np.diag([1.0, 0.0])
    h = np.array([[0.0, 1.0]])
    for r in (np.zeros((1, 1)), -np.ones((1, 1))):
        res = kf.update(np.zeros(2), p, [1.0], h, r)
        ref = kf.update_reference(np.zeros(2), p, [1.0], h, r)
        assert not res.accepted and not ref.accepted
        assert res.nis == ref.nis == float("inf")
    # two identical rows: S exactly singular
    h2 = np.array([[1.0, 0.0], [1.0, 0.0]])
    res = kf.update(np.zeros(2), np.eye(2), [1.0, 1.0], h2, np.zeros((2, 2)))
    assert not res.accepted and res.nis == float("inf")


def test_small_inverse_equals_numpy():
    rng = np.random.default_rng(3)
    for m in (1, 2, 3, 5):
        a = rng.standard_normal((m, m))
        s = a @ a.T + 0.1 * np.eye(m)
        inv, ok = _kernels._small_inverse(s)
        assert ok
        np.testing.assert_allclose(inv, np.linalg.inv(s), rtol=1e-10, atol=1e-12)


def test_guard_covariance_kernel_equals_numpy():
    rng = np.random.default_rng(4)
    a = rng.standard_normal((6, 6))
    p = a @ a.T
    p[2, 2] = -1e-9
    p[4, 1] += 1e-3                           # asymmetric
    for floor in (0.0, 1e-12):
        np.testing.assert_array_equal(kf.guard_covariance(p, floor=floor),
                                      kf.guard_covariance_reference(p, floor=floor))
    out = kf.guard_covariance(p)
    assert out[2, 2] == 0.0 and not np.any(out[2, :]) and not np.any(out[:, 2])


# -- measurements ----------------------------------------------------------------------------
def _ctx(layout=BEAM20, vertical_aided=True, seed=0):
    rng = np.random.default_rng(seed)
    th = np.concatenate([[10.0], 10.0 + np.cumsum(np.full(200, 0.005)
                                                   + 1e-6 * rng.standard_normal(200))])
    tt = th - 10.0
    c = rot.euler_to_mat_nb(0.02 + 0.01 * np.sin(3 * tt), -0.01 + 0.02 * tt, 0.3 + 0.05 * tt)
    v_b = np.stack([0.05 * np.sin(2 * tt), 15.0 + 1.5 * tt, 0.03 * np.cos(7 * tt)], -1)
    v_n = np.einsum("kij,kj->ki", c, v_b)
    om = np.stack([0.03 * np.cos(3 * tt), 0.02 + 0 * tt, -0.05 + 0 * tt], -1)
    lat, h, vel, cc, f_n = _states(rng, 1)
    f = FakeFilter(layout=layout, last_f=system_matrix(lat[0], h[0], vel[0], cc[0], f_n[0],
                                               layout=layout))
    return EpochContext(10.0, th[-1], th, v_n, rot.mat_to_quat(c), om, f, 9.79,
                        vertical_aided=vertical_aided)


def _beam_measure_reference(b, ctx):
    """LdvBeam.measure as it was before the kernel (from predict and the NumPy referral)."""
    ja, jb = b.frames_in(ctx)
    te, v, pred, a, h = b.predict(ctx, ja, jb)
    z = np.array([np.mean(pred - b.speed[ja:jb])])
    hm = refer_to_epoch_end_reference(ctx, h.mean(0)[None, :], a.mean(0)[None, :], te.mean(),
                                      v.mean(0))
    return z, hm


@pytest.mark.parametrize("layout", _LAYOUTS, ids=lambda lay: lay.name)
@pytest.mark.parametrize("aided", [True, False])
@pytest.mark.parametrize("beam", ["forward", "aft"])
def test_beam_window_kernel_equals_predict(layout, aided, beam):
    ctx = _ctx(layout, aided)
    t = np.arange(10.0, 11.2, 0.02) + 0.013
    rng = np.random.default_rng(5)
    b = LdvBeam(t, 15.0 + rng.standard_normal(len(t)), np.full(len(t), 0.01),
                beam_angle_deg=60.0, beam=beam, lever_arm_m=[0.4, 1.2, -0.6])
    m = b.measure(ctx)
    z, hm = _beam_measure_reference(b, ctx)
    np.testing.assert_allclose(m.z, z, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(m.h, hm, rtol=1e-11, atol=1e-12 * np.abs(hm).max())
    assert m.h.shape == (1, layout.n)


@pytest.mark.parametrize("layout", _LAYOUTS, ids=lambda lay: lay.name)
@pytest.mark.parametrize("aided", [True, False])
def test_nhc_window_kernel_equals_numpy(layout, aided):
    ctx = _ctx(layout, aided, seed=2)
    n = Nhc()
    got = n.window_rows(ctx)
    ref = n.window_rows_reference(ctx)
    for g, r in zip(got, ref, strict=True):
        np.testing.assert_allclose(g, r, rtol=1e-11, atol=1e-13)


@pytest.mark.parametrize("layout", _LAYOUTS, ids=lambda lay: lay.name)
@pytest.mark.parametrize("aided", [True, False])
def test_nhc_measure_equals_numpy(layout, aided):
    ctx = _ctx(layout, aided, seed=4)
    n = Nhc(sideslip_deg_per_g=2.0)
    m = n.measure(ctx)
    z, h, a, t_mean, v_mean = n.window_rows_reference(ctx)
    hm = refer_to_epoch_end_reference(ctx, h, a, t_mean, v_mean)
    c = rot.quat_to_mat(ctx.qh[-1] / np.linalg.norm(ctx.qh[-1]))
    s_fwd = float(abs((c.T @ v_mean)[1]))
    a_lat = s_fwd * float(abs(np.mean(ctx.omega_b[1:, 2])))
    sig = [math.hypot(n.sig[0], n.beta * a_lat * s_fwd), n.sig[1]]
    np.testing.assert_allclose(m.z, z, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(m.h, hm, rtol=1e-11, atol=1e-12 * np.abs(hm).max())
    np.testing.assert_allclose(m.r, np.diag(np.square(sig)), rtol=1e-12)
    assert m.r[0, 0] > n.sig[0] ** 2           # the turn's sideslip allowance is there


@pytest.mark.parametrize("layout", _LAYOUTS, ids=lambda lay: lay.name)
def test_refer_kernel_equals_numpy(layout):
    ctx = _ctx(layout, seed=3)
    rng = np.random.default_rng(6)
    h = rng.standard_normal((2, layout.n))
    a = rng.standard_normal((2, 3))
    v = ctx.vh.mean(0) + 0.1
    np.testing.assert_allclose(refer_to_epoch_end(ctx, h, a, 10.4, v),
                               refer_to_epoch_end_reference(ctx, h, a, 10.4, v), rtol=1e-12,
                               atol=1e-13)


def test_frames_in_equals_searchsorted_of_effective_times():
    rng = np.random.default_rng(7)
    t = np.round(np.cumsum(np.full(3000, 0.02)), 6)          # exact ties with epoch bounds
    b = LdvBeam(t, np.ones(len(t)), np.ones(len(t)), beam_angle_deg=60.0)
    for tau in (0.0, 0.005, -0.003, 0.02, 1e-17, 0.0400000001):
        ctx = EpochContext(10.0, 11.0, None, None, None, None, FakeFilter(ldv_latency=tau), 9.8)
        for ta in list(np.arange(0.0, 60.0, 1.0)) + list(rng.uniform(0, 60, 50)):
            ctx.t_a, ctx.t_b = ta, ta + 1.0
            np.testing.assert_array_equal(
                b.frames_in(ctx), np.searchsorted(t - tau, [ta, ta + 1.0], side="right"))


@pytest.mark.parametrize("n", [3, 5, 40])
def test_gradient_kernel_equals_numpy(n):
    rng = np.random.default_rng(8)
    f = rng.standard_normal(n)
    x = np.cumsum(rng.uniform(0.5, 1.5, n))
    np.testing.assert_allclose(_kernels.gradient_kernel(f, x), np.gradient(f, x, edge_order=2),
                               rtol=1e-13, atol=1e-13)
    xu = np.arange(n) * 0.25
    np.testing.assert_allclose(_kernels.gradient_kernel(f, xu),
                               np.gradient(f, xu, edge_order=2), rtol=1e-13, atol=1e-13)


def test_motion_frame_kernel_equals_numpy():
    yaw, pitch, hs = 0.013, -0.021, 1e-6
    cbv, d_y, d_p = _kernels.motion_frame_kernel(yaw, pitch, hs)
    mf = lambda y, p: rot.euler_to_mat_nb(p, 0.0, y)  # noqa: E731
    np.testing.assert_allclose(cbv, mf(yaw, pitch), rtol=1e-15, atol=1e-16)
    np.testing.assert_allclose(d_y, (mf(yaw + hs, pitch) - mf(yaw - hs, pitch)) / (2 * hs),
                               rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(d_p, (mf(yaw, pitch + hs) - mf(yaw, pitch - hs)) / (2 * hs),
                               rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("n_sub", [1, 3, 10])
def test_epoch_samples_kernel_equals_numpy(n_sub):
    rng = np.random.default_rng(9)
    k = 200
    t_a = 100.0
    dt = np.full(k, 0.005) + 1e-7 * rng.standard_normal(k)
    hist_t = t_a + np.cumsum(dt)
    t_b = 101.0
    q = rot.quat_normalize(rng.standard_normal((k, 4)))
    dvc = rng.standard_normal((k, 3)) * 0.05
    dth = rng.standard_normal((k, 3)) * 1e-4
    gb = np.array([1e-7, -2e-7, 3e-7])
    w_ie = np.array([0.0, 6e-5, 3.6e-5])
    got = _kernels.epoch_samples_kernel(hist_t, q, dvc, dth, dt, gb, w_ie, t_a, t_a, t_b, n_sub)
    ref = _epoch_samples_reference(hist_t, q, dvc, dth, dt, gb, w_ie, t_a, t_a, t_b, n_sub)
    for g, r in zip(got, ref, strict=True):
        np.testing.assert_allclose(g, r, rtol=1e-12, atol=1e-15)
    # a gap: sub-steps without samples are dropped
    sel = (hist_t < 100.3) | (hist_t > 100.55)
    got = _kernels.epoch_samples_kernel(hist_t[sel], q[sel], dvc[sel], dth[sel], dt[sel], gb,
                                        w_ie, t_a, t_a, t_b, n_sub)
    ref = _epoch_samples_reference(hist_t[sel], q[sel], dvc[sel], dth[sel], dt[sel], gb, w_ie,
                                   t_a, t_a, t_b, n_sub)
    for g, r in zip(got, ref, strict=True):
        np.testing.assert_allclose(g, r, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("layout", _LAYOUTS, ids=lambda lay: lay.name)
def test_feedback_equals_correct_nominal(layout):
    rng = np.random.default_rng(11)
    f = _filter(layout, rng)
    f.x = rng.standard_normal(layout.n) * 1e-4
    f.x[0] = 3e-5                      # one attitude component on either side of 1e-4 rad
    nav = f.nav
    ldv = np.array([f.ldv_params])
    ref = correct_nominal(layout, f.x[None], lat=np.array([nav.lat]), lon=np.array([nav.lon]),
                          h=np.array([nav.h]), vel_n=nav.vel_n[None], quat_nb=nav.quat_nb[None],
                          gyro_bias=f.gyro_bias[None], accel_bias=f.accel_bias[None], ldv=ldv)
    f.feedback()
    np.testing.assert_allclose(f.nav.quat_nb, ref["quat_nb"][0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(f.nav.vel_n, ref["vel_n"][0], rtol=1e-15)
    assert (f.nav.lat, f.nav.lon, f.nav.h) == (ref["lat"][0], ref["lon"][0], ref["h"][0])
    np.testing.assert_array_equal(f.gyro_bias, ref["gyro_bias"][0])
    np.testing.assert_array_equal(f.accel_bias, ref["accel_bias"][0])
    np.testing.assert_array_equal(np.array(f.ldv_params), ref["ldv"][0])
    assert not np.any(f.x)
    big = rng.standard_normal(3) * 0.3                 # a large rotation vector
    q0 = rot.quat_normalize(rng.standard_normal(4))
    np.testing.assert_allclose(_kernels.correct_attitude_kernel(big, q0),
                               rot.quat_normalize(rot.quat_mul(rot.quat_from_rotvec(big), q0)),
                               rtol=0, atol=1e-15)
    assert math.isclose(np.linalg.norm(_kernels.correct_attitude_kernel(big, q0)), 1.0,
                        rel_tol=1e-15)
