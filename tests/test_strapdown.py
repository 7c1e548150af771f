"""Tests of nav.strapdown: numba kernel vs reference, exact-increment trajectories,
coning drift against its closed form, block-wise integration, vertical channel."""

import numpy as np
import pytest

from nav import _kernels, earth
from nav import rotations as rot
from nav import strapdown as sd

LAT = np.radians(34.0)


def _stationary(lat, h, mat_nb, n, dt):
    """Exact increments of a vehicle at rest on the earth: constant in b."""
    w_b = mat_nb.T @ earth.omega_ie_n(lat)
    f_b = -mat_nb.T @ earth.gravity_n(lat, h)  # specific force f = a - g = -g
    return np.tile(w_b * dt, (n, 1)), np.tile(f_b * dt, (n, 1))


def test_kernel_constants_match_earth():
    assert _kernels._A == earth.A and _kernels._E2 == earth.E2
    assert _kernels._OMEGA == earth.OMEGA_IE and _kernels._K == earth.K_SOMIGLIANA
    for lat, h in [(0.0, 0.0), (0.7, 1234.0), (-1.2, -50.0)]:
        assert _kernels._gravity(lat, h) == pytest.approx(float(earth.gravity(lat, h)),
                                                          rel=1e-15)


@pytest.mark.parametrize("vertical", ["free", "hold", "damped"])
def test_numba_matches_reference(vertical):
    rng = np.random.default_rng(7)
    n, dt = 1500, 0.005
    c = rot.euler_to_mat_nb(0.05, -0.1, 2.0)
    dth, dv = _stationary(LAT, 100.0, c, n, dt)
    dth = dth + rng.normal(0, 2e-3, (n, 3))  # tumbling and shaking: all terms active
    dv = dv + rng.normal(0, 5e-2, (n, 3))
    s0 = sd.initial_state(lat=LAT, lon=1.0, h=100.0, mat_nb=c, vel_n=[12.0, -7.0, 0.4],
                          dtheta_prev=[1e-3, 0, -2e-3], dvel_prev=[0.0, 0.05, 0.049],
                          h_ref=90.0)
    tt = s0.t + np.cumsum(np.full(n, dt) * (1 + 0.01 * rng.uniform(-1, 1, n)))
    s1, h1 = sd.integrate(s0, dth, dv, t=tt, vertical=vertical, decimate=7)
    s2, h2 = sd.integrate_reference(s0, dth, dv, t=tt, vertical=vertical, decimate=7)
    assert s1.t == pytest.approx(s2.t, abs=1e-12)
    assert abs(s1.lat - s2.lat) < 1e-13 and abs(s1.lon - s2.lon) < 1e-13
    assert abs(s1.h - s2.h) < 1e-9
    np.testing.assert_allclose(s1.vel_n, s2.vel_n, atol=1e-11)
    np.testing.assert_allclose(s1.mat_nb, s2.mat_nb, atol=1e-12)
    assert h1.t.shape == (n // 7,)
    np.testing.assert_allclose(h1.vel_n, h2.vel_n, atol=1e-11)
    np.testing.assert_allclose(rot.quat_to_mat(h1.quat_nb), rot.quat_to_mat(h2.quat_nb),
                               atol=1e-12)
    np.testing.assert_allclose(h1.f_n_mean, h2.f_n_mean, atol=1e-10)
    np.testing.assert_allclose(h1.f_b_mean, dv.sum(0) / (tt[-1] - s0.t), rtol=1e-12)
    np.testing.assert_allclose(h1.omega_ib_b_mean, dth.sum(0) / (tt[-1] - s0.t), rtol=1e-12)


def test_stationary_perfect_ins_stays_put():
    fs, dur = 200.0, 600.0
    c = rot.euler_to_mat_nb(np.radians(2.0), np.radians(-1.0), np.radians(75.0))
    dth, dv = _stationary(LAT, 50.0, c, int(dur * fs), 1 / fs)
    s0 = sd.initial_state(lat=LAT, lon=0.3, h=50.0, mat_nb=c)
    for vertical in ("free", "hold", "damped"):
        s1, hist = sd.integrate(s0, dth, dv, 1 / fs, vertical=vertical, decimate=200)
        d = earth.enu_offset_m(s0.lla_deg, hist.lla_deg)
        assert np.max(np.linalg.norm(d, axis=1)) < 1e-3  # < 1 mm over 10 min
        assert np.max(np.abs(hist.vel_n)) < 1e-6
        assert np.max(np.abs(rot.mat_to_rotvec(s1.mat_nb @ c.T))) < 1e-9
        assert s1.t == pytest.approx(dur)
        np.testing.assert_allclose(hist.f_n_mean, -earth.gravity_n(LAT, 50.0), atol=1e-9)


def test_east_along_parallel_exact():
    """Constant east velocity along a parallel: the n frame turns at omega_ie + omega_en
    (transport rate incl. its tan L term), Coriolis is balanced by the specific force."""
    fs, dur, ve, h = 100.0, 600.0, 30.0, 200.0
    c = rot.euler_to_mat_nb(0.0, 0.0, np.pi / 2)
    vel = np.array([ve, 0.0, 0.0])
    w_in = earth.omega_ie_n(LAT) + earth.omega_en_n(LAT, h, vel)
    f_n = -earth.gravity_n(LAT, h) + np.cross(2 * earth.omega_ie_n(LAT)
                                              + earth.omega_en_n(LAT, h, vel), vel)
    n = int(dur * fs)
    dth = np.tile(c.T @ w_in / fs, (n, 1))
    dv = np.tile(c.T @ f_n / fs, (n, 1))
    s0 = sd.initial_state(lat=LAT, lon=0.0, h=h, mat_nb=c, vel_n=vel)
    s1, _ = sd.integrate(s0, dth, dv, 1 / fs, vertical="free")
    _, r_n = earth.radii(LAT)
    lon_true = ve * dur / ((r_n + h) * np.cos(LAT))
    d = earth.enu_offset_m(np.degrees([LAT, lon_true, 0]) * [1, 1, 0] + [0, 0, h], s1.lla_deg)
    assert np.linalg.norm(d) < 0.01
    np.testing.assert_allclose(s1.vel_n, vel, atol=1e-5)
    assert np.degrees(s1.euler[2]) == pytest.approx(90.0, abs=1e-7)


def test_north_along_meridian_exact():
    """Constant north speed along a meridian: latitude-dependent rates, exact increments
    by Gauss-Legendre quadrature of the analytic rate and specific force."""
    fs, dur, vn, h = 100.0, 600.0, 25.0, 0.0
    from scipy.integrate import solve_ivp

    sol = solve_ivp(lambda t, y: [vn / (earth.radii(y[0])[0] + h)], (0, dur), [LAT],
                    dense_output=True, rtol=1e-13, atol=1e-15)
    n = int(dur * fs)
    xg, wg = np.polynomial.legendre.leggauss(4)
    ta = np.arange(n) / fs
    tq = ta[:, None] + (xg + 1) / 2 / fs
    lat_q = sol.sol(tq.ravel())[0].reshape(tq.shape)
    vel = np.array([0.0, vn, 0.0])
    w_ie = earth.omega_ie_n(lat_q)
    w_en = earth.omega_en_n(lat_q, h, np.broadcast_to(vel, lat_q.shape + (3,)))
    f = -earth.gravity_n(lat_q, h) + np.cross(2 * w_ie + w_en, vel)
    wq = wg / 2 / fs
    dth = np.einsum("nqi,q->ni", w_ie + w_en, wq)  # level, heading 0: C_b^n = I
    dv = np.einsum("nqi,q->ni", f, wq)
    s0 = sd.initial_state(lat=LAT, lon=0.2, h=h, mat_nb=np.eye(3), vel_n=vel)
    s1, _ = sd.integrate(s0, dth, dv, 1 / fs, vertical="free")
    truth = np.degrees([sol.sol(dur)[0], 0.2, 0.0])
    d = earth.enu_offset_m(truth, s1.lla_deg)
    assert np.linalg.norm(d) < 0.01
    np.testing.assert_allclose(s1.vel_n, vel, atol=1e-5)
    assert np.max(np.abs(rot.mat_to_rotvec(s1.mat_nb))) < 1e-8


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1),
                     np.stack([z, z, o], -1)], -2)


def test_classic_coning_drift():
    """Coning of half-angle alpha at Omega, C_b^n(t) = C0 Rz(Wt) Rx(a) Rz(-Wt), at rest on
    the earth.  Body rate Omega [-sin a sin Wt, sin a cos Wt, cos a - 1] (+ earth rate).
    The algorithm's drift about the cone axis has a closed form for small alpha (lambda =
    Omega dt): uncorrected 1/2 a^2 W (1 - sin l / l) (the whole coning rate missed, Savage
    1998 part 1 sec. 4); with the two-sample correction the residual is that minus
    a^2/(3 dt) sin^2(l/2) sin l, ~ a^2 W l^4 / 60."""
    alpha, om, fs, dur = np.radians(1.0), 2 * np.pi * 2.0, 100.0, 60.0
    dt = 1 / fs
    c0 = rot.euler_to_mat_nb(0.1, 0.05, 1.0)
    b = rot.rotvec_to_mat([alpha, 0, 0])

    def cnb(t):
        a = _rz(om * t)
        return c0 @ a @ b @ np.swapaxes(a, -1, -2)

    n = int(dur * fs)
    xg, wg = np.polynomial.legendre.leggauss(6)
    ta = np.arange(-1, n) * dt  # one interval before t = 0 for the previous increments
    tq = ta[:, None] + (xg + 1) / 2 * dt
    w_nb = om * np.stack([-np.sin(alpha) * np.sin(om * tq), np.sin(alpha) * np.cos(om * tq),
                          (np.cos(alpha) - 1) * np.ones_like(tq)], -1)
    cq = cnb(tq)
    w_ib = w_nb + np.einsum("nqji,j->nqi", cq, earth.omega_ie_n(LAT))
    f_b = np.einsum("nqji,j->nqi", cq, -earth.gravity_n(LAT, 0.0))
    dth = np.einsum("nqi,q->ni", w_ib, wg / 2 * dt)
    dv = np.einsum("nqi,q->ni", f_b, wg / 2 * dt)
    s0 = sd.initial_state(lat=LAT, lon=0.0, h=0.0, mat_nb=cnb(np.array(0.0)),
                          dtheta_prev=dth[0], dvel_prev=dv[0])
    lam = om * dt
    drift_none = 0.5 * alpha**2 * om * (1 - np.sin(lam) / lam)
    drift_two = drift_none - alpha**2 / (3 * dt) * np.sin(lam / 2) ** 2 * np.sin(lam)
    axis = c0 @ [0, 0, 1]
    c_true = cnb(np.array(dur))
    rates = {}
    for coning in (False, True):
        s1, _ = sd.integrate(s0, dth[1:], dv[1:], dt, vertical="hold", coning=coning)
        err = rot.mat_to_rotvec(s1.mat_nb @ c_true.T)
        rates[coning] = -(err @ axis) / dur
        # off-axis: only the earth-rate turning of the error vector, ~ Omega_ie T / 2
        assert np.linalg.norm(err - (err @ axis) * axis) / dur < 3e-3 * abs(rates[coning])
    assert rates[False] == pytest.approx(drift_none, rel=1e-3)  # ~1.04 deg/h
    assert rates[True] == pytest.approx(drift_two, rel=0.02)  # ~0.0033 deg/h
    assert rates[True] < rates[False] / 250


def test_blockwise_equals_one_shot():
    rng = np.random.default_rng(3)
    n, dt = 400, 0.005
    c = rot.euler_to_mat_nb(0.0, 0.0, 1.0)
    dth, dv = _stationary(LAT, 0.0, c, n, dt)
    dth += rng.normal(0, 1e-3, (n, 3))
    dv += rng.normal(0, 1e-2, (n, 3))
    s0 = sd.initial_state(lat=LAT, lon=0.0, h=0.0, mat_nb=c, vel_n=[5, 5, 0])
    s_all, _ = sd.integrate(s0, dth, dv, dt, vertical="damped")
    s = s0
    for i in range(0, n, 20):
        s, hist = sd.integrate(s, dth[i:i + 20], dv[i:i + 20], dt, vertical="damped",
                               decimate=0)
        assert hist.t.size == 0 and hist.duration_s == pytest.approx(20 * dt)
    np.testing.assert_allclose(s.packed(), s_all.packed(), rtol=0, atol=1e-12)


def test_vertical_channel_modes():
    """A 0.1 mg vertical accelerometer bias over 1 h: free diverges (Schuler-unstable
    vertical channel), hold stays at h_ref, damped stays within the loop's static error."""
    fs, dur = 20.0, 3600.0
    c = np.eye(3)
    dth, dv = _stationary(LAT, 0.0, c, int(dur * fs), 1 / fs)
    bias = 1e-4 * 9.8
    dv[:, 2] += bias / fs
    s0 = sd.initial_state(lat=LAT, lon=0.0, h=0.0, mat_nb=c)
    h_end = {}
    for vertical in ("free", "hold", "damped"):
        s1, _ = sd.integrate(s0, dth, dv, 1 / fs, vertical=vertical)
        h_end[vertical] = s1.h
    # free: h'' = b + w_s^2 h -> h = b/ws^2 (cosh(ws t) - 1)
    ws2 = 2 * earth.gravity(LAT) / np.sqrt(np.prod(earth.radii(LAT)))
    pred = bias / ws2 * (np.cosh(np.sqrt(ws2) * dur) - 1)
    assert h_end["free"] == pytest.approx(pred, rel=0.02)  # ~ 22 m
    assert h_end["hold"] == 0.0
    assert abs(h_end["damped"]) < 1.1 * bias * 100.0**2  # static error b tau^2
    with pytest.raises(ValueError, match="vertical"):
        sd.integrate(s0, dth[:2], dv[:2], 0.05, vertical="baro")


def test_bad_input():
    s0 = sd.initial_state(lat=LAT, lon=0.0, h=0.0, euler=[0, 0, 0])
    with pytest.raises(ValueError, match="shape"):
        sd.integrate(s0, np.zeros((5, 2)), np.zeros((5, 2)), 0.01)
    with pytest.raises(ValueError, match="positive"):
        sd.integrate(s0, np.zeros((3, 3)), np.zeros((3, 3)), t=[0.1, 0.1, 0.2])
    with pytest.raises(ValueError, match="exactly one"):
        sd.initial_state(lat=0, lon=0, h=0)


@pytest.mark.parametrize("case", ["gyro_e", "gyro_n", "gyro_u", "accel_e", "accel_n"])
def test_ins_error_response_matches_error_equations(case):
    """Each bias in an otherwise perfect stationary INS (3 h): position, velocity and
    attitude errors follow the linear error equations (Schuler 84.4 min, Foucault,
    earth-rate terms; nav.align.stationary_error_response) within 1 %."""
    from nav import align

    lat, fs, dur = np.radians(34.0), 5.0, 3 * 3600.0
    c = rot.euler_to_mat_nb(*np.radians([1.0, -2.0, 40.0]))
    deg_h, mg = np.radians(1.0) / 3600, 1e-3 * 9.80665
    eps, nab = np.zeros(3), np.zeros(3)
    {"gyro_e": lambda: eps.__setitem__(0, 0.01 * deg_h),
     "gyro_n": lambda: eps.__setitem__(1, 0.01 * deg_h),
     "gyro_u": lambda: eps.__setitem__(2, 0.01 * deg_h),
     "accel_e": lambda: nab.__setitem__(0, 0.1 * mg),
     "accel_n": lambda: nab.__setitem__(1, 0.1 * mg)}[case]()
    n = int(dur * fs)
    dth, dv = _stationary(lat, 0.0, c, n, 1 / fs)
    dth += c.T @ eps / fs  # biases given in n, applied in b
    dv += c.T @ nab / fs
    s0 = sd.initial_state(lat=lat, lon=0.0, h=0.0, mat_nb=c)
    _, hist = sd.integrate(s0, dth, dv, 1 / fs, vertical="hold", decimate=300)
    d = earth.enu_offset_m(s0.lla_deg, hist.lla_deg)[:, :2]
    phi = align.misalignment(rot.quat_to_mat(hist.quat_nb), c)
    th = align.stationary_error_response(hist.t, lat=lat, gyro_bias_n=eps, accel_bias_n=nab)
    for sim, pred in [(d, th["dpos_en"]), (hist.vel_n[:, :2], th["dvel_en"]),
                      (phi, th["phi_n"])]:
        assert np.max(np.abs(sim - pred)) < 0.01 * np.max(np.abs(pred))
    if case == "accel_n":
        # single-channel Schuler closed form: dp_N = nabla/ws^2 (1 - cos ws t), peak 1.27 km
        ws = np.sqrt(earth.gravity(lat) / np.sqrt(np.prod(earth.radii(lat))))
        assert 2 * np.pi / ws / 60 == pytest.approx(84.4, abs=0.2)
        first = hist.t < 2 * np.pi / ws
        pred = nab[1] / ws**2 * (1 - np.cos(ws * hist.t[first]))
        assert np.max(np.abs(d[first, 1] - pred)) < 0.05 * np.max(pred)


def test_error_free_turning_drive():
    """Error-free sensors on the 16 min 'loop' scenario (steady 300 m radius turn at 10 m/s,
    grades): horizontal error < 0.1 m (measured ~3 mm at 100 Hz) with the free vertical
    channel (exact for perfect sensors over minutes).  Increments from DRIVESIM's analytic
    trajectory (nav.sim.imu.exact_increments, Gauss-Legendre over each interval)."""
    from nav.sim import imu as imu_model
    from nav.sim import trajectory

    traj = trajectory.scenario("loop")
    fs = 100.0
    t, dth, dv = imu_model.exact_increments(traj, fs)
    k0 = traj.kinematics(np.array([0.0]))
    lat, lon, h = (float(np.ravel(x)[0]) for x in traj.position(np.array([0.0])))
    s0 = sd.initial_state(lat=lat, lon=lon, h=h, mat_nb=k0.mat_nv[0], vel_n=k0.vel_n[0])
    _, hist = sd.integrate(s0, dth, dv, t=t, vertical="free", decimate=int(fs))
    e = earth.enu_offset_m(traj.lla_deg(hist.t), hist.lla_deg)
    assert np.max(np.hypot(e[:, 0], e[:, 1])) < 0.1
    assert np.max(np.abs(e[:, 2])) < 0.1
    k = traj.kinematics(hist.t)
    np.testing.assert_allclose(hist.vel_n, k.vel_n, atol=1e-4)
    att = rot.quat_to_mat(hist.quat_nb)
    from nav.align import misalignment

    assert np.max(np.abs(misalignment(att, k.mat_nv))) < np.radians(0.1 / 3600)  # 0.1 arcsec


def test_sculling_removes_first_order_velocity_error():
    """Rocking about body x, theta = A sin(W t), under gravity: a sculling motion (angle and
    specific force along y in phase).  Exact per-interval increment in the start-of-interval
    body frame: C(t_{k-1})^T [0, 0, g] dt.  Rotation compensation alone leaves the
    first-order residual (theta'' dt^3 / 12) e_x x G, RMS A W^2 dt^2 g / (12 sqrt 2) per unit
    time; the two-sample sculling term removes it (to O(dt^3))."""
    amp, om, fs, g = np.radians(2.0), 2 * np.pi * 3.0, 100.0, 9.8
    dt = 1 / fs
    n = 1000

    def cb(t):  # C_b^n of the rocking body (earth rate left out: pure kinematics)
        return rot.rotvec_to_mat(np.stack([amp * np.sin(om * t), 0 * t, 0 * t], -1))

    xg, wg = np.polynomial.legendre.leggauss(10)
    ta = np.arange(-1, n) * dt
    tq = ta[:, None] + (xg + 1) / 2 * dt
    w_b = np.stack([amp * om * np.cos(om * tq), 0 * tq, 0 * tq], -1)
    f_b = np.einsum("nqji,j->nqi", cb(tq), [0, 0, g])
    dth = np.einsum("nqi,q->ni", w_b, wg / 2 * dt)
    dv = np.einsum("nqi,q->ni", f_b, wg / 2 * dt)
    c0 = cb(ta[1:])
    exact = np.einsum("nji,j->ni", c0, [0, 0, g]) * dt
    errs = {}
    for scu in (False, True):
        dvb = sd.velocity_increment_b(dth[:-1], dth[1:], dv[:-1], dv[1:], sculling=scu)
        errs[scu] = np.sqrt(np.mean((dvb - exact)[:, 1] ** 2)) / dt  # body y, m/s^2
    pred = amp * om**2 * dt**2 * g / (12 * np.sqrt(2))
    assert errs[False] == pytest.approx(pred, rel=0.03)
    assert errs[True] < errs[False] / 8
