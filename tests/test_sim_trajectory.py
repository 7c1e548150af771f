"""Analytic trajectories: shapes, channel derivatives, kinematics, exact position, scenarios."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from nav import earth
from nav.rotations import euler_to_mat_nb
from nav.sim.trajectory import Channel, ScenarioBuilder, scenario, shape_ds, shape_i, shape_s


@pytest.fixture(scope="module")
def short():
    return scenario("short")


def test_shapes_are_smooth_steps():
    u = np.linspace(-0.5, 1.5, 2001)
    s = shape_s(u)
    assert s[0] == 0 and s[-1] == 1
    assert np.all(np.diff(s) >= -1e-15)
    # derivative and integral relations, numerically
    h = 1e-6
    uc = np.linspace(0.01, 0.99, 99)
    np.testing.assert_allclose((shape_s(uc + h) - shape_s(uc - h)) / (2 * h), shape_ds(uc),
                               atol=1e-8)
    np.testing.assert_allclose((shape_i(uc + h) - shape_i(uc - h)) / (2 * h), shape_s(uc),
                               atol=1e-8)
    assert shape_i(np.array(2.0)) == pytest.approx(1.5)
    # C2 at the ends: S' and S'' vanish
    assert shape_ds(np.array([0.0, 1.0])) == pytest.approx([0.0, 0.0], abs=1e-15)
    d2 = (shape_ds(np.array([1e-6, 1 - 1e-6])) - 0.0) / 1e-6
    assert np.all(np.abs(d2) < 1e-4)


def test_channel_value_and_rate_consistent():
    ch = Channel(0.3, value_steps=[(1.0, 2.0, 0.5), (2.5, 3.0, -0.2), (7.0, 1.0, 1.0)],
                 rate_steps=[(0.5, 2.0, 0.1), (4.0, 1.5, -0.3), (4.5, 2.0, 0.2)])
    t = np.linspace(0, 10, 1001)
    x, xd = ch(t)
    h = 1e-6
    xp, _ = ch(t + h)
    xm, _ = ch(t - h)
    np.testing.assert_allclose((xp - xm) / (2 * h), xd, atol=1e-8)
    # final value and rate: x0 + sum(D) + sum(r (t - t0 - T/2)); rate sum(r)
    xe, xde = ch(np.array([20.0]))
    assert xde[0] == pytest.approx(0.1 - 0.3 + 0.2)
    want = 0.3 + 1.3 + 0.1 * (20 - 1.5) - 0.3 * (20 - 4.75) + 0.2 * (20 - 5.5)
    assert xe[0] == pytest.approx(want, rel=1e-13)
    # unsorted and multidimensional input give the same values
    perm = np.random.default_rng(0).permutation(len(t))
    xs, xds = ch(t[perm].reshape(7, -1)[:, ::1].reshape(-1))
    np.testing.assert_array_equal(xs, x[perm])
    np.testing.assert_array_equal(xds, xd[perm])
    assert ch(t.reshape(11, 91))[0].shape == (11, 91)


def test_channel_is_c2_across_boundaries():
    ch = Channel(0.0, value_steps=[(1.0, 2.0, 1.0)], rate_steps=[(3.0, 1.0, 0.5)])
    for tb in (1.0, 3.0, 4.0):
        h = 1e-4
        _, dl = ch(np.array([tb - 2 * h, tb - h]))
        _, dr = ch(np.array([tb + h, tb + 2 * h]))
        acc_l = (dl[1] - dl[0]) / h
        acc_r = (dr[1] - dr[0]) / h
        assert abs(acc_l - acc_r) < 1e-2  # second derivative continuous (O(h) jump only)
        x_l, _ = ch(np.array([tb - 1e-9]))
        x_r, _ = ch(np.array([tb + 1e-9]))
        assert abs(x_l[0] - x_r[0]) < 1e-8


def test_channel_rejects_nonpositive_duration():
    with pytest.raises(ValueError, match="positive"):
        Channel(0.0, value_steps=[(0.0, 0.0, 1.0)])


def test_kinematics_against_finite_differences(short):
    t = np.linspace(61.0, 180.0, 300)
    k = short.kinematics(t)
    # velocity is the vehicle forward axis times speed
    fwd = k.mat_nv[..., :, 1]
    np.testing.assert_allclose(k.vel_n, k.speed[:, None] * fwd, atol=1e-12)
    h = 1e-5
    kp, km = short.kinematics(t + h), short.kinematics(t - h)
    np.testing.assert_allclose((kp.vel_n - km.vel_n) / (2 * h), k.acc_n, atol=2e-7)
    # omega_nv^v from the DCM derivative: C^T dC/dt = [omega x]
    dc = (kp.mat_nv - km.mat_nv) / (2 * h)
    w = np.einsum("nji,njk->nik", k.mat_nv, dc)
    omega_fd = np.stack([w[:, 2, 1], w[:, 0, 2], w[:, 1, 0]], -1)
    np.testing.assert_allclose(omega_fd, k.omega_nv_v, atol=1e-9)
    assert np.abs(k.omega_nv_v).max() > 0.05  # the drive really turns
    np.testing.assert_allclose(k.mat_nv, euler_to_mat_nb(k.pitch, k.roll, k.heading), atol=1e-14)


def test_position_matches_high_accuracy_ode(short):
    def rhs(t, y):
        v = short.vel_n(np.array([t]))[0]
        r_m, r_n = earth.radii(y[0])
        return [v[1] / (r_m + y[2]), v[0] / ((r_n + y[2]) * math.cos(y[0])), v[2]]

    bps = np.concatenate([[0.0], short.breakpoints(), [short.duration_s]])
    bps = np.unique(bps[(bps >= 0) & (bps <= short.duration_s)])
    y = [short.lat0, short.lon0, short.h0]
    t_check = np.linspace(0, short.duration_s, 97)
    out = np.empty((len(t_check), 3))
    for a, b in zip(bps[:-1], bps[1:], strict=True):  # piecewise: the ODE solver never steps
        sel = (t_check >= a) & (t_check <= b)     # over a segment boundary
        sol = solve_ivp(rhs, (a, b), y, method="DOP853", rtol=1e-13, atol=1e-14,
                        dense_output=True)
        if sel.any():
            out[sel] = sol.sol(t_check[sel]).T
        y = sol.y[:, -1]
    lat, lon, h = short.position(t_check)
    r_m, r_n = earth.radii(lat)
    err_n = (lat - out[:, 0]) * r_m
    err_e = (lon - out[:, 1]) * r_n * np.cos(lat)
    err_u = h - out[:, 2]
    assert np.abs(err_n).max() < 1e-5 and np.abs(err_e).max() < 1e-5  # metres
    assert np.abs(err_u).max() < 1e-6
    # the position moved: about 1.2 km of driving
    assert np.hypot((out[-1, 0] - short.lat0) * r_m[0],
                    (out[-1, 1] - short.lon0) * r_n[0] * math.cos(short.lat0)) > 500


def test_position_derivative_is_velocity(short):
    t = np.linspace(70, 170, 50)
    h = 1e-3
    lat_p, lon_p, h_p = short.position(t + h)
    lat_m, lon_m, h_m = short.position(t - h)
    lat, _, hh = short.position(t)
    r_m, r_n = earth.radii(lat)
    v = short.vel_n(t)
    # the cubic Hermite interpolant's slope is exact at grid points, O(dt^3) between them
    np.testing.assert_allclose((lat_p - lat_m) / (2 * h) * (r_m + hh), v[:, 1], atol=5e-5)
    np.testing.assert_allclose((lon_p - lon_m) / (2 * h) * (r_n + hh) * np.cos(lat), v[:, 0],
                               atol=5e-5)
    np.testing.assert_allclose((h_p - h_m) / (2 * h), v[:, 2], atol=5e-5)


def test_paper_scenario_matches_the_seed_experiment():
    tr = scenario("paper", seed=1)
    assert tr.duration_s == 4600 and tr.static_s == 300
    t = np.arange(0, 4600, 0.5)
    k = tr.kinematics(t)
    assert np.all(k.speed[t < 300] == 0)
    drive = (t >= 300) & (t <= 4600)
    assert 14.0 < k.speed[drive].mean() < 17.0
    assert k.speed.max() == pytest.approx(27.0, abs=1e-9)
    assert np.all(k.speed[(t > 330) & (t < 4490)] > 3.0)  # non-stop until the final stop
    psi, _ = tr.heading(t)
    assert np.abs(np.degrees(psi) - 30.0).max() < 80  # one general direction, no U-turn
    assert len(tr.speed.value_steps) > 40  # frequent speed changes
    assert np.abs(k.accel).max() < 3.0
    lla = tr.lla_deg(t)
    assert np.abs(lla[:, 2] - 50).max() < 150
    np.testing.assert_array_equal(tr.breakpoints(), np.round(tr.breakpoints()))  # whole s


def test_scenarios_are_deterministic_and_seeded():
    a = scenario("paper", seed=1)
    b = scenario("paper", seed=1)
    c = scenario("paper", seed=2)
    t = np.linspace(0, 4600, 999)
    np.testing.assert_array_equal(a.speed(t)[0], b.speed(t)[0])
    assert np.abs(a.speed(t)[0] - c.speed(t)[0]).max() > 1


def test_loop_and_city():
    loop = scenario("loop")
    assert loop.duration_s == 960
    t = np.linspace(100, 900, 200)
    k = loop.kinematics(t)
    radius = k.speed / np.abs(k.heading_rate)
    np.testing.assert_allclose(radius, 300.0, rtol=1e-9)
    city = scenario("city")
    tc = np.arange(city.static_s + 5, city.duration_s - 20, 0.5)
    s, _ = city.speed(tc)
    assert (s == 0).sum() > 10  # stops at lights
    psi, _ = city.heading(tc)
    assert np.ptp(psi) > math.radians(89)


def test_truncation_and_builder():
    tr = scenario("paper", duration_s=400.0)
    assert tr.duration_s == 400 and tr.static_s == 300
    b = ScenarioBuilder(heading_deg=90.0)
    b.stand(10).speed_to(10.0, accel_mps2=2.0).turn(90.0, rate_dps=10.0, entry_s=2)
    traj = b.build("x")
    assert traj.static_s == 10
    psi, psid = traj.heading(np.array([traj.duration_s]))
    assert math.degrees(psi[0]) == pytest.approx(180.0)
    assert psid[0] == 0.0
    with pytest.raises(ValueError, match="unknown scenario"):
        scenario("nope")
