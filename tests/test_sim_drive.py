"""Simulated drives: CLI, LDV track vs truth, mount consistency, GNSS, strapdown closure."""

import math

import numpy as np
import pytest

import calib.cli
import ldvsig.cli
import nav.cli
from nav.drive import load_drive
from nav.earth import enu_offset_m
from nav.rotations import euler_to_mat_nb
from nav.sim.drive import ldv_reading_of, ldv_speed_profile, simulate_drive, trajectory_of
from nav.strapdown import initial_state, integrate


def _ldv(argv):
    return ldvsig.cli.run(argv, [ldvsig.cli.register, calib.cli.register, nav.cli.register])


@pytest.fixture(scope="module")
def short_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("sim") / "short.h5"
    status = _ldv(["simulate", "drive", "--scenario", "short", "-o", str(p), "--imu", "paper",
                   "--seed", "3", "--ldv-scale-error", "0.003", "--ldv-mount-yaw-deg", "0.5",
                   "--ldv-mount-pitch-deg", "-0.25", "--gnss-sigma", "2.5",
                   "--ldv-dropout-rate", "0.05", "--imu-set", "gyro_arw_dpsh=0.002"])
    assert status == 0
    return p


def test_cli_writes_a_valid_drive(short_file):
    d = load_drive(short_file, parts="all", min_static_s=60)
    assert d.repairs == ()
    assert d.attrs["scenario"] == "short" and d.attrs["seed"] == 3
    assert d.imu_rate_hz == pytest.approx(200.0)
    assert len(d.imu_t) == int(d.attrs["duration_s"] * 200)
    assert d.init["static_s"] == 60.0
    assert d.init["lat_deg"] == pytest.approx(28.2) and d.init["lon_deg"] == pytest.approx(112.9)
    assert d.ldv_nominal == {"wavelength_m": pytest.approx(1.55e-6), "beam_angle_deg": 80.0,
                             "mount_pitch_deg": 0.0, "mount_yaw_deg": 0.0}
    ta = d.truth_attrs
    assert ta["ldv_scale_error"] == 0.003
    assert ta["ldv_mount_yaw_rad"] == pytest.approx(math.radians(0.5))
    assert ta["ldv_mount_pitch_rad"] == pytest.approx(math.radians(-0.25))
    assert ta["imu_gyro_arw_dpsh"] == 0.002 and ta["imu_name"] == "paper"
    np.testing.assert_allclose(ta["gyro_bias_radps"],
                               np.array([0.008, -0.008, 0.008]) * math.pi / 180 / 3600)
    assert d.ldv_track.rate_hz == 50.0 and len(d.ldv_track) == int(d.attrs["duration_s"] * 50)
    assert d.gnss_t[0] == 1.0 and np.all(np.diff(d.gnss_t) == 1.0)
    assert d.truth["t"][1] == pytest.approx(0.1)
    # the truth bias series: constant + Gauss-Markov, close to the constant part
    dev = d.truth["gyro_bias_radps"] - ta["gyro_bias_radps"]
    assert 0 < np.abs(dev).max() < 5 * 0.002 * math.pi / 180 / 3600


@pytest.mark.parametrize("argv, match", [
    (["--scenario", "nope"], "--scenario"),
    (["--imu", "nope"], "--imu"),
    (["--imu-rate", "0"], "--imu-rate"),
    (["--imu-set", "gyro_bias_dph=1,2"], "--imu-set"),
    (["--imu-set", "gyro_arw_dpsh=abc"], "--imu-set"),
    (["--beam-angle-deg", "95"], "--beam-angle-deg"),
    (["--duration", "-3"], "--duration"),
    (["--init-position-sigma", "-1"], "--init-position-sigma"),
    (["--init-position-sigma", "nan"], "--init-position-sigma"),
])
def test_cli_bad_options_exit_2_and_write_nothing(tmp_path, capsys, argv, match):
    out = tmp_path / "x.h5"
    assert _ldv(["simulate", "drive", "-o", str(out), *argv]) == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_ldv_track_relation_to_truth(short_file):
    d = load_drive(short_file, parts="all")
    traj = trajectory_of(d)
    tr = d.ldv_track
    e = d.truth_attrs["ldv_scale_error"]
    # independent frame means of the true speed: composite Simpson on 64 sub-intervals
    m = 64
    u = np.linspace(-0.5, 0.5, m + 1)
    w = np.ones(m + 1)
    w[1:-1:2], w[2:-1:2] = 4, 2
    w /= 3 * m
    s_mean = traj.speed(tr.t[:, None] + u[None, :] / tr.rate_hz)[0] @ w
    ok = tr.valid
    assert not ok[tr.t < 60].any()  # stand-still: no Doppler, invalid
    assert np.isnan(tr.velocity_mps[~ok]).all()
    assert np.all(s_mean[ok] >= 0.3)
    moving = (s_mean >= 0.3)
    dropped = moving & ~ok
    assert 0 < dropped.sum() < 0.5 * moving.sum()  # dropouts happen, but not everywhere
    z = (tr.velocity_mps[ok] - (1 + e) * s_mean[ok]) / tr.velocity_sigma_mps[ok]
    assert abs(z.mean()) < 4 / math.sqrt(ok.sum())
    assert z.std() == pytest.approx(1.0, rel=0.05)
    # the scale error by least squares, within 4 sigma of its statistical limit
    v, s = tr.velocity_mps[ok], s_mean[ok]
    sig = tr.velocity_sigma_mps[ok]
    e_hat = np.sum(v * s / sig**2) / np.sum(s * s / sig**2) - 1
    assert abs(e_hat - e) < 4 / math.sqrt(np.sum(s * s / sig**2))
    rel = np.median(sig / np.abs(v))
    assert rel == pytest.approx(0.001, rel=0.2)
    # the documented hook gives the same noise-free reading at the frame centres
    np.testing.assert_allclose(ldv_speed_profile(traj, tr.t, scale_error=e)[ok],
                               (1 + e) * s_mean[ok], rtol=2e-3, atol=1e-3)
    fn, truth = ldv_reading_of(d)
    assert truth["scale_error"] == e and truth["beam_angle_deg"] == 80.0
    # (the beam model of nav.sim.ldv: (1 + e) s to rounding for the ideal vehicle)
    np.testing.assert_allclose(fn(tr.t), ldv_speed_profile(traj, tr.t, scale_error=e),
                               rtol=1e-13, atol=1e-13)
    k = 2 * math.cos(math.radians(tr.beam_angle_deg)) / tr.wavelength_m
    np.testing.assert_allclose(tr.f_doppler_hz[ok], tr.velocity_mps[ok] * k)


def test_body_velocity_follows_the_true_mount_axis(short_file):
    d = load_drive(short_file, parts="all")
    ta = d.truth_attrs
    yaw, pitch = ta["ldv_mount_yaw_rad"], ta["ldv_mount_pitch_rad"]
    u_true = [math.sin(yaw) * math.cos(pitch), math.cos(yaw) * math.cos(pitch), math.sin(pitch)]
    a = np.radians(d.truth["att_deg"])
    c_nb = euler_to_mat_nb(a[:, 0], a[:, 1], a[:, 2])
    vel_b = np.einsum("nji,nj->ni", c_nb, d.truth["vel_enu"])
    s = d.truth["speed_mps"]
    mov = s > 1
    np.testing.assert_allclose(vel_b[mov] / s[mov, None], np.broadcast_to(u_true, (mov.sum(), 3)),
                               atol=1e-9)


def test_gnss_errors(short_file):
    d = load_drive(short_file, parts="all")
    traj = trajectory_of(d)
    err = enu_offset_m(traj.lla_deg(d.gnss_t), d.gnss_lla)
    assert err.std(axis=0) == pytest.approx(np.full(3, 2.5), rel=0.25)
    assert np.all(d.gnss_sigma_m == 2.5)


def test_trajectory_rebuilt_from_file_matches_truth(short_file):
    d = load_drive(short_file, parts="all")
    traj = trajectory_of(d)
    err = enu_offset_m(traj.lla_deg(d.truth["t"]), d.truth["lla"])
    assert np.abs(err).max() < 1e-6


def _drive_arrays(d):
    """The datasets of a simulated drive (IMU, LDV track, GNSS, /truth) by name."""
    out = {"imu_t": d.imu_t, "dtheta": d.dtheta, "dvel": d.dvel, "gnss_t": d.gnss_t,
           "gnss_lla": d.gnss_lla, "gnss_sigma_m": d.gnss_sigma_m, "ldv_t": d.ldv_track.t,
           "ldv_v": d.ldv_track.velocity_mps, "ldv_valid": d.ldv_track.valid}
    out.update({f"truth/{k}": v for k, v in d.truth.items()})
    return out


def test_init_position_error_is_drawn_per_seed_with_the_stated_sigma():
    """/init displaced by N(0, S^2) per ENU axis: recorded exactly, zero mean, sigma S,
    independent axes, over seeds; the truth and every other stream unchanged."""
    sig, n = 2.5, 300
    errs, recovered = [], []
    for seed in range(1, n + 1):
        d = simulate_drive("short", seed=seed, duration_s=1.0, init_position_sigma_m=sig)
        ta = d.truth_attrs
        assert ta["init_position_sigma_m"] == sig
        e = np.asarray(ta["init_position_error_enu_m"])
        init = [d.init["lat_deg"], d.init["lon_deg"], d.init["height_m"]]
        # the recorded error is /init minus the true start (the truth's first row), in ENU
        recovered.append(enu_offset_m(d.truth["lla"][0], init) - e)
        np.testing.assert_array_equal(ta["init_true_lla_deg"], d.truth["lla"][0])
        errs.append(e)
    errs = np.array(errs)
    assert np.abs(np.array(recovered)).max() < 1e-6
    assert np.all(np.abs(errs.mean(axis=0)) < 3.5 * sig / math.sqrt(n))
    # sample sigma per axis: standard error sig / sqrt(2 n) = 4 %; 3.5 of them
    np.testing.assert_allclose(errs.std(axis=0, ddof=1), sig, rtol=3.5 / math.sqrt(2 * n))
    r = np.corrcoef(errs.T)[np.triu_indices(3, 1)]
    assert np.all(np.abs(r) < 3.5 / math.sqrt(n))
    # a different seed draws a different error; the same seed the same one
    d1 = simulate_drive("short", seed=7, duration_s=1.0, init_position_sigma_m=sig)
    np.testing.assert_array_equal(d1.truth_attrs["init_position_error_enu_m"], errs[6])


def test_init_position_sigma_leaves_truth_and_sensors_and_default_unchanged():
    kw = dict(seed=4, duration_s=80.0, vehicle="real", imu="seed-spec")
    d0 = simulate_drive("short", **kw)
    dz = simulate_drive("short", init_position_sigma_m=0.0, **kw)
    d1 = simulate_drive("short", init_position_sigma_m=1.0, **kw)
    traj = trajectory_of(d0)
    lat0, lon0, h0 = traj.position(0.0)
    # default (and 0): /init is the true start exactly, no new /truth attrs
    assert d0.init == dz.init == {"lat_deg": math.degrees(lat0), "lon_deg": math.degrees(lon0),
                                  "height_m": h0, "static_s": d0.init["static_s"]}
    assert not any(k.startswith("init_") for k in d0.truth_attrs)
    assert d0.truth_attrs.keys() == dz.truth_attrs.keys()
    # with a start error: every dataset bit-identical, only /init and its /truth attrs differ
    a0, a1 = _drive_arrays(d0), _drive_arrays(d1)
    assert a0.keys() == a1.keys()
    for k in a0:
        np.testing.assert_array_equal(a0[k], a1[k], err_msg=k)
    extra = set(d1.truth_attrs) - set(d0.truth_attrs)
    assert extra == {"init_position_sigma_m", "init_position_error_enu_m", "init_true_lla_deg"}
    for k, v in d0.truth_attrs.items():
        np.testing.assert_array_equal(v, d1.truth_attrs[k], err_msg=k)
    assert d1.init["static_s"] == d0.init["static_s"]
    assert d1.init["lat_deg"] != d0.init["lat_deg"]
    # the rebuilt trajectory starts at the true start, not at /init
    err = enu_offset_m(trajectory_of(d1).lla_deg(d1.truth["t"]), d1.truth["lla"])
    assert np.abs(err).max() < 1e-6
    with pytest.raises(ValueError, match="init_position_sigma_m"):
        simulate_drive("short", init_position_sigma_m=-1.0, duration_s=1.0)


def test_cli_init_position_sigma_round_trips_through_the_file(tmp_path):
    p = tmp_path / "d.h5"
    assert _ldv(["simulate", "drive", "-o", str(p), "--seed", "2", "--duration", "61",
                 "--init-position-sigma", "3"]) == 0
    d = load_drive(p, parts="all")
    ta = d.truth_attrs
    assert ta["init_position_sigma_m"] == 3.0
    ref = simulate_drive("short", seed=2, duration_s=61.0, init_position_sigma_m=3.0)
    np.testing.assert_array_equal(ta["init_position_error_enu_m"],
                                  ref.truth_attrs["init_position_error_enu_m"])
    assert d.init == ref.init
    err = enu_offset_m(ta["init_true_lla_deg"], [d.init["lat_deg"], d.init["lon_deg"],
                                                 d.init["height_m"]])
    np.testing.assert_allclose(err, ta["init_position_error_enu_m"], atol=1e-6)
    err = enu_offset_m(trajectory_of(d).lla_deg(d.truth["t"]), d.truth["lla"])
    assert np.abs(err).max() < 1e-6


def test_ideal_loop_strapdown_closes_within_a_centimetre(tmp_path):
    """The 15 min turning drive (300 m circle, 10 m/s) with error-free sensors through the
    strapdown of nav.strapdown: horizontal error under 0.1 m (the acceptance figure);
    measured about 1.3 mm."""
    from nav.sim.drive import write_simulated_drive

    p = tmp_path / "loop.h5"
    write_simulated_drive(p, scenario="loop", imu="ideal", ldv_dropout_rate_hz=0.0)
    d = load_drive(p, parts="all")
    lla = d.truth["lla"][0]
    s0 = initial_state(lat=math.radians(lla[0]), lon=math.radians(lla[1]), h=lla[2],
                       euler=np.radians(d.truth["att_deg"][0]))
    _, hist = integrate(s0, d.dtheta, d.dvel, t=d.imu_t, vertical="free", decimate=20)
    idx = np.searchsorted(d.truth["t"], hist.t)
    sel = idx < len(d.truth["t"])
    assert np.allclose(d.truth["t"][idx[sel]], hist.t[sel])
    err = enu_offset_m(d.truth["lla"][idx[sel]], hist.lla_deg[sel])
    hor = np.hypot(err[:, 0], err[:, 1])
    assert hist.t[-1] == pytest.approx(960.0)
    assert hor.max() < 0.01
    assert np.abs(err[:, 2]).max() < 0.01


def test_ideal_imu_equals_exact_increments_and_seeds():
    from nav.sim.imu import exact_increments, mount_matrix
    from nav.sim.trajectory import scenario

    d = simulate_drive("short", imu="ideal", duration_s=90.0, ldv_mount_yaw_deg=0.4,
                       ldv_mount_pitch_deg=0.0)
    traj = scenario("short", duration_s=90.0)
    _, dth, dv = exact_increments(traj, 200.0, mat_bv=mount_matrix(math.radians(0.4), 0.0))
    np.testing.assert_array_equal(d.dtheta, dth)
    np.testing.assert_array_equal(d.dvel, dv)
    a = simulate_drive("short", imu="paper", duration_s=90.0, seed=7)
    b = simulate_drive("short", imu="paper", duration_s=90.0, seed=7)
    c = simulate_drive("short", imu="paper", duration_s=90.0, seed=8)
    np.testing.assert_array_equal(a.dtheta, b.dtheta)
    np.testing.assert_array_equal(a.ldv_track.velocity_mps, b.ldv_track.velocity_mps)
    assert not np.array_equal(a.dtheta, c.dtheta)


@pytest.mark.parametrize("name, tol_m", [("short", 2e-3), ("city", 1e-2)])
def test_ideal_short_and_city_strapdown(name, tol_m):
    """Error-free sensors, with a mount rotation, integrated by nav.strapdown from the true
    initial state: within millimetres (short, 3 min) and a centimetre (city, 12 min)."""
    d = simulate_drive(name, imu="ideal", ldv_mount_yaw_deg=0.8, ldv_mount_pitch_deg=-0.5)
    lla = d.truth["lla"][0]
    s0 = initial_state(lat=math.radians(lla[0]), lon=math.radians(lla[1]), h=lla[2],
                       euler=np.radians(d.truth["att_deg"][0]))
    _, hist = integrate(s0, d.dtheta, d.dvel, t=d.imu_t, vertical="free", decimate=200)
    idx = np.searchsorted(d.truth["t"], hist.t)
    sel = idx < len(d.truth["t"])
    err = enu_offset_m(d.truth["lla"][idx[sel]], hist.lla_deg[sel])
    assert np.hypot(err[:, 0], err[:, 1]).max() < tol_m
    vel_err = hist.vel_n[sel] - d.truth["vel_enu"][idx[sel]]
    assert np.abs(vel_err).max() < 1e-4
