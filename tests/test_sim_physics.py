"""The simulator's real-vehicle physics (issue 9): body motion consistent with the IMU, the
LDV beam model computed independently from truth, Janus pair, latency, old drives
unchanged, IMU turn-on biases drawn from the datasheet, the issue's scenarios."""

import math

import h5py
import numpy as np
import pytest

import calib.cli
import ldvsig.cli
import nav.cli
from nav.drive import load_drive, write_drive
from nav.earth import enu_offset_m
from nav.sim._kernels import tone_sums, tone_sums_reference
from nav.sim.drive import simulate_drive, trajectory_of
from nav.sim.imu import DPH, MG, PRESETS, apply_imu_errors, exact_increments, mount_matrix
from nav.sim.ldv import LdvHead, ldv_axes, simulate_ldv_tracks
from nav.sim.trajectory import BodyMotion, Channel, scenario
from nav.strapdown import initial_state, integrate

QUIET = dict(ldv_noise=0.0, ldv_noise_floor_mps=0.0, ldv_gm_noise=0.0, ldv_dropout_rate_hz=0.0)


@pytest.fixture(scope="module")
def real_short():
    """3 min of the short scenario on a real car with a Janus pair, error-free IMU and a
    noise-free LDV (90 s after the 60 s stand-still)."""
    return simulate_drive("short", imu="ideal", vehicle="real", janus=True, seed=5,
                          duration_s=150.0, ldv_mount_yaw_deg=0.3, ldv_mount_pitch_deg=0.2,
                          latency_s=0.007, **QUIET)


def test_kernel_matches_numpy_twin():
    rng = np.random.default_rng(1)
    w, c, d = rng.uniform(5, 16, 4), rng.normal(size=(3, 4)), rng.normal(size=(3, 4))
    t = rng.uniform(0, 5000, (300, 3))
    for a, b in zip(tone_sums(w, c, d, t), tone_sums_reference(w, c, d, t), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)
    # the body-motion kinematics kernel against its NumPy twin
    tr = scenario("short").with_body(BodyMotion(seed=2, heave_m=0.005))
    t = rng.uniform(0, 180, (200, 3))
    k, r = tr._body_kinematics(t), tr._body_kinematics_reference(t)
    for name in ("vel_n", "acc_n", "mat_nv", "omega_nv_v", "vel_v", "slip", "heave",
                 "heave_rate", "pitch", "roll", "pitch_rate", "roll_rate"):
        np.testing.assert_allclose(getattr(k, name), getattr(r, name), rtol=1e-12,
                                   atol=1e-13, err_msg=name)


def test_channel_second_derivative():
    ch = Channel(0.3, value_steps=[(1.0, 2.0, 0.5), (2.5, 3.0, -0.2)],
                 rate_steps=[(0.5, 2.0, 0.1), (4.0, 1.5, -0.3)])
    t = np.linspace(0, 8, 801)
    h = 1e-5
    fd = (ch(t + h)[1] - ch(t - h)[1]) / (2 * h)
    np.testing.assert_allclose(ch.second(t), fd, atol=2e-5)  # O(h) at the step ends


def test_body_kinematics_consistent():
    """Velocity, acceleration and angular rate of the body-motion trajectory agree with
    finite differences of its own position, velocity and attitude."""
    tr = scenario("short").with_body(BodyMotion(seed=2, heave_m=0.005))
    t = np.linspace(70.0, 170.0, 400)
    h = 1e-4
    k = tr.kinematics(t)
    kp, km = tr.kinematics(t + h), tr.kinematics(t - h)
    np.testing.assert_allclose((kp.vel_n - km.vel_n) / (2 * h), k.acc_n, atol=2e-5)
    # omega_nv^v = vee(C_n^v dC_v^n/dt)
    dc = (kp.mat_nv - km.mat_nv) / (2 * h)
    om = np.swapaxes(k.mat_nv, -1, -2) @ dc
    vee = np.stack([om[:, 2, 1], om[:, 0, 2], om[:, 1, 0]], -1)
    np.testing.assert_allclose(vee, k.omega_nv_v, atol=1e-7)
    # the velocity in the body frame, and the slip and heave it carries
    np.testing.assert_allclose(k.vel_v, np.einsum("kji,kj->ki", k.mat_nv, k.vel_n), atol=1e-12)
    assert np.abs(k.heave).max() > 2e-3 and np.abs(k.slip).max() > 3e-3
    # the tones follow the seed, also through dataclasses.replace
    import dataclasses

    b2 = dataclasses.replace(tr.body, seed=3)
    np.testing.assert_array_equal(b2._tones["w"], BodyMotion(seed=3, heave_m=0.005)._tones["w"])
    assert not np.array_equal(b2._tones["w"], tr.body._tones["w"])
    # position derivative is the velocity (ENU metres; between the 0.05 s grid points the
    # cubic Hermite interpolation of the 2.5 Hz heave is good to 10 um and 0.5 mm/s)
    lp, lm = tr.lla_deg(t + 1e-3), tr.lla_deg(t - 1e-3)
    d_enu = enu_offset_m(lm, lp) / 2e-3
    np.testing.assert_allclose(d_enu, k.vel_n, atol=5e-4)


def test_strapdown_reproduces_a_real_vehicle(real_short):
    """Exact increments with slip, heave and vibration: the strapdown from the true initial
    state follows the truth within a millimetre (measured about 0.3 mm over 150 s)."""
    d = real_short
    lla = d.truth["lla"][0]
    s0 = initial_state(lat=math.radians(lla[0]), lon=math.radians(lla[1]), h=lla[2],
                       euler=np.radians(d.truth["att_deg"][0]))
    _, hist = integrate(s0, d.dtheta, d.dvel, t=d.imu_t, vertical="free", decimate=20)
    idx = np.searchsorted(d.truth["t"], hist.t)
    sel = idx < len(d.truth["t"])
    np.testing.assert_allclose(d.truth["t"][idx[sel]], hist.t[sel])
    err = enu_offset_m(d.truth["lla"][idx[sel]], hist.lla_deg[sel])
    assert np.abs(err).max() < 1e-3
    assert np.abs(hist.vel_n[sel] - d.truth["vel_enu"][idx[sel]]).max() < 2e-5
    assert np.abs(d.truth["slip_mps"]).max() > 5e-3 and np.abs(d.truth["heave_m"]).max() > 2e-3


def _independent_reading(d, beam_sign, *, m=16):
    """The spec's reading from /truth alone: body velocity and attitude from the rebuilt
    trajectory, angular rate by finite differences of the attitude, u and w from the true
    mount, the frame mean over the latency-shifted interval by Simpson's rule."""
    traj = trajectory_of(d)
    ta = d.truth_attrs
    yaw, pitch = (math.radians(ta["ldv_mount_yaw_true_deg"]),
                  math.radians(ta["ldv_mount_pitch_true_deg"]))
    sy, cy, sp, cp = math.sin(yaw), math.cos(yaw), math.sin(pitch), math.cos(pitch)
    u = np.array([sy * cp, cy * cp, sp])
    w = np.array([-sy * sp, -cy * sp, cp])
    r = np.asarray(ta["ldv_lever_arm_true_m"])
    tan = math.tan(math.radians(d.ldv_nominal["beam_angle_deg"]))
    tags = d.truth["ldv_t"]
    sel = np.flatnonzero((tags > 61.0) & (tags < 149.0))[::25]
    off = np.linspace(-0.5, 0.5, m + 1) * 0.02 - ta["ldv_latency_true_s"]
    wts = np.ones(m + 1)
    wts[1:-1:2], wts[2:-1:2] = 4, 2
    wts /= 3 * m
    tt = tags[sel, None] + off[None, :]
    h = 1e-4
    k = traj.kinematics(tt)
    mat = k.mat_nv  # body = vehicle (real vehicle: IMU aligned with the car)
    v_b = np.einsum("...ji,...j->...i", mat, k.vel_n)
    dm = (traj.kinematics(tt + h).mat_nv - traj.kinematics(tt - h).mat_nv) / (2 * h)
    om = np.swapaxes(mat, -1, -2) @ dm
    w_nb = np.stack([om[..., 2, 1], om[..., 0, 2], om[..., 1, 0]], -1)
    v_l = v_b + np.cross(w_nb, r)  # omega_en x r (micrometres per second) left out
    reading = (1 + ta["ldv_scale_error"]) * (v_l @ u + beam_sign * tan * (v_l @ w))
    return sel, reading @ wts


def test_ldv_reading_equals_the_spec_formula(real_short):
    d = real_short
    assert d.attrs["vehicle"] == "real" and d.truth_attrs["ldv_latency_true_s"] == 0.007
    np.testing.assert_array_equal(d.ldv_lever_arm_m, [0.0, 1.0, -0.4])
    for beam, sign, key in (("forward", -1.0, "ldv_clean_mps"), ("aft", 1.0,
                                                                 "ldv_aft_clean_mps")):
        sel, want = _independent_reading(d, sign)
        got = d.truth[key][sel]
        np.testing.assert_allclose(got, want, atol=2e-5, err_msg=beam)
    # noise-free tracks are the clean readings where valid
    tr = d.ldv_track
    np.testing.assert_allclose(tr.velocity_mps[tr.valid], d.truth["ldv_clean_mps"][tr.valid])
    # the reading really is not the speed: heave and vibration at theta = 80 deg
    sp = np.interp(tr.t, d.truth["t"], d.truth["speed_mps"])
    assert np.std((tr.velocity_mps - sp)[tr.valid & (tr.t > 70)]) > 0.05


def test_janus_mean_cancels_heave():
    """Heave alone (no slip, no vibration): the forward beam sees it with gain tan(theta),
    the mean of the Janus pair does not (only through the mount pitch, sin(0.2 deg))."""
    kw = dict(imu="ideal", vehicle="real", janus=True, seed=3, duration_s=150.0,
              lever_arm_m=(0, 0, 0), latency_s=0.0, **QUIET)
    still = simulate_drive("short", body=BodyMotion(sideslip_deg_per_g=0, slip_mps=0,
                                                    heave_m=0, pitch_vib_deg=0, roll_vib_deg=0),
                           **kw)
    heave = simulate_drive("short", body=BodyMotion(sideslip_deg_per_g=0, slip_mps=0,
                                                    heave_m=0.005, pitch_vib_deg=0,
                                                    roll_vib_deg=0, seed=3), **kw)
    ok = still.ldv_track.valid & (still.ldv_track.t > 65)
    f0, a0 = still.truth["ldv_clean_mps"][ok], still.truth["ldv_aft_clean_mps"][ok]
    f1, a1 = heave.truth["ldv_clean_mps"][ok], heave.truth["ldv_aft_clean_mps"][ok]
    fwd = np.std(f1 - f0)
    janus = np.std(0.5 * (f1 + a1) - 0.5 * (f0 + a0))
    # the heave rate times tan(80 deg): the forward beam's extra reading
    hr = trajectory_of(heave).kinematics(still.ldv_track.t[ok]).heave_rate
    np.testing.assert_allclose(f1 - f0, -1.002 * math.tan(math.radians(80)) * hr, atol=2e-3)
    assert fwd > 0.1
    assert janus < 2e-3 * fwd


def test_latency_shifts_the_reading():
    """A true latency of exactly one frame shifts the clean readings by one frame; 5 ms
    shifts them by 5 ms of the reading's own rate of change."""
    kw = dict(imu="ideal", seed=2, duration_s=120.0, **QUIET)
    d0 = simulate_drive("short", latency_s=0.0, **kw)
    d1 = simulate_drive("short", latency_s=0.02, **kw)
    d5 = simulate_drive("short", latency_s=0.005, latency_nominal_s=0.001, **kw)
    c0, c1, c5 = (d.truth["ldv_clean_mps"] for d in (d0, d1, d5))
    np.testing.assert_allclose(c1[1:], c0[:-1], atol=1e-12)
    rate = np.gradient(c0, d0.truth["ldv_t"])
    moving = d0.ldv_track.valid
    slope = np.sum((c5 - c0)[moving] * rate[moving]) / np.sum(rate[moving] ** 2)
    assert slope == pytest.approx(-0.005, rel=0.01)
    assert d5.ldv_latency_s == 0.001 and d5.truth_attrs["ldv_latency_true_s"] == 0.005
    assert d5.truth_attrs["ldv_latency_error_s"] == pytest.approx(0.004)


def test_old_style_drive_unchanged(tmp_path):
    """Default options: the IMU is the exact increments of the trajectory turned by the
    true mount, the LDV reads (1 + k) s averaged over the frame (8-node Gauss-Legendre of
    the speed, as before), and the file holds none of the new attributes."""
    d = simulate_drive("short", imu="ideal", duration_s=100.0, seed=4,
                       ldv_noise=0.0, ldv_noise_floor_mps=0.0)
    traj = scenario("short", duration_s=100.0)
    _, dth, dv = exact_increments(traj, 200.0, mat_bv=mount_matrix(math.radians(0.3),
                                                                   math.radians(0.2)))
    np.testing.assert_array_equal(d.dtheta, dth)
    np.testing.assert_array_equal(d.dvel, dv)
    tr = d.ldv_track
    x, w = np.polynomial.legendre.leggauss(8)
    s = traj.speed(tr.t[:, None] - 0.01 + 0.01 * (1 + x[None, :]))[0] @ (0.5 * w)
    np.testing.assert_allclose(tr.velocity_mps[tr.valid], 1.002 * s[tr.valid], rtol=1e-13,
                               atol=1e-13)
    p = write_drive(tmp_path / "old.h5", d)
    with h5py.File(p, "r") as f:
        assert not {"lever_arm_m", "latency_s", "beam"} & set(f["ldv"].attrs)
        assert "ldv_aft" not in f
    e = load_drive(p)
    assert e.ldv_latency_s == 0.0 and not e.janus and e.ldv_beam == "forward"


def test_turn_on_biases_drawn_from_the_datasheet():
    z = np.zeros((2, 3))
    spec = PRESETS["residual"]
    bg = np.array([apply_imu_errors(z, z, 200.0, spec, seed=s)[2].gyro_bias_radps
                   for s in range(400)])
    ba = np.array([apply_imu_errors(z, z, 200.0, spec, seed=s)[2].accel_bias_mps2
                   for s in range(400)])
    assert len(np.unique(bg[:, 0])) == 400  # a new unit per seed
    n = bg.size
    assert np.std(bg) / DPH == pytest.approx(0.001, rel=0.08)
    assert np.std(ba) / MG == pytest.approx(0.05, rel=0.08)
    assert abs(np.mean(bg)) / DPH < 4 * 0.001 / math.sqrt(n)
    assert spec.gyro_bias_dph == (0.0, 0.0, 0.0) and spec.gyro_arw_dpsh == 0.001
    seed_spec = PRESETS["seed-spec"]
    errs = [apply_imu_errors(z, z, 200.0, seed_spec, seed=s)[2] for s in range(200)]
    assert np.std([e.gyro_bias_radps for e in errs]) / DPH == pytest.approx(0.008, rel=0.1)
    assert np.std([e.accel_bias_mps2 for e in errs]) / MG == pytest.approx(0.4, rel=0.1)
    assert np.std([e.accel_scale for e in errs]) == pytest.approx(20e-6, rel=0.1)
    # a drive records the realised biases, which differ per seed
    a = simulate_drive("short", imu="residual", duration_s=70.0, seed=1)
    b = simulate_drive("short", imu="residual", duration_s=70.0, seed=2)
    assert not np.allclose(a.truth_attrs["gyro_bias_radps"], b.truth_attrs["gyro_bias_radps"])


def test_issue_scenarios():
    climb = scenario("paper-climb", seed=1)
    flat = scenario("paper-flat", seed=1)
    other = scenario("paper-climb", seed=2)
    t = np.arange(0.0, 4600.0, 1.0)
    k, kf = climb.kinematics(t), flat.kinematics(t)
    assert climb.duration_s == 4600.0 and climb.static_s == 300.0
    assert np.all(k.speed[t < 300] == 0)
    cruise = (t > 420) & (t < 4500)
    assert k.speed[cruise].min() >= 6.0 - 1e-9 and k.speed.max() <= 26.5 + 1e-9
    dist = k.speed.sum()
    assert 62e3 < dist < 76e3
    h = climb.lla_deg(t)[:, 2]
    assert 350 < h[-1] - h[0] < 650
    off = np.degrees(np.angle(np.exp(1j * (k.heading - k.heading[0]))))
    assert np.abs(off).max() <= 25.0 + 1e-6
    np.testing.assert_array_equal(kf.speed, k.speed)
    np.testing.assert_array_equal(kf.heading, k.heading)
    assert np.ptp(flat.lla_deg(t)[:, 2]) < 1e-6
    assert [b for _, b in climb.ldv_dropouts] == [2.5, 1.0, 4.0]
    assert not np.array_equal(other.kinematics(t).speed, k.speed)
    assert climb.ldv_dropouts != other.ldv_dropouts
    hilly = scenario("hilly", seed=1)
    th = np.arange(0.0, 960.0, 1.0)
    kh = hilly.kinematics(th)
    hh = hilly.lla_deg(th)[:, 2]
    assert hilly.duration_s == 960.0 and 40 < hh[-1] - hh[0] < 120
    assert abs(np.degrees(np.unwrap(kh.heading)[-1] - kh.heading[0])) == pytest.approx(360)
    # the scheduled dropouts blank the LDV frames there
    head = LdvHead(beam_angle_deg=80.0)
    rngs = [np.random.default_rng(i) for i in range(4)]
    tr, _, _ = simulate_ldv_tracks(climb, head, rngs, dropouts=climb.ldv_dropouts)
    for a, b in climb.ldv_dropouts:
        inside = (tr.t >= a) & (tr.t < a + b)
        assert not tr.valid[inside].any() and inside.sum() == pytest.approx(50 * b, abs=1)
    assert tr.valid.sum() == pytest.approx(np.sum(k.speed >= 0.3) * 50 - 7.5 * 50, rel=1e-3)


def _ldv(argv):
    return ldvsig.cli.run(argv, [ldvsig.cli.register, calib.cli.register, nav.cli.register])


def test_cli_real_vehicle_options(tmp_path, capsys):
    p = tmp_path / "real.h5"
    assert _ldv(["simulate", "drive", "--scenario", "short", "--duration", "70", "--vehicle",
                 "real", "--janus", "--lever-arm", "0.1", "1.2", "-0.5", "--latency", "0.004",
                 "--latency-nominal", "0.001", "--beam-angle", "60", "--ldv-gm-noise", "0.001",
                 "--body-set", "heave_m=0.004", "--imu", "seed-spec", "--seed", "9",
                 "--ldv-dropout", "65:1.5", "-o", str(p)]) == 0
    d = load_drive(p, parts="all")
    np.testing.assert_array_equal(d.ldv_lever_arm_m, [0.1, 1.2, -0.5])
    assert d.ldv_latency_s == 0.001 and d.janus and d.ldv_aft_latency_s == 0.001
    assert d.ldv_nominal["beam_angle_deg"] == 60.0
    ta = d.truth_attrs
    assert ta["ldv_latency_true_s"] == 0.004 and ta["body_heave_m"] == 0.004
    assert ta["vehicle"] == "real" and ta["ldv_gm_noise"] == 0.001
    assert not d.ldv_track.valid[(d.ldv_track.t > 65.1) & (d.ldv_track.t < 66.4)].any()
    with h5py.File(p, "r") as f:
        assert f["ldv_aft"].attrs["beam"] == "aft"
    # the drive rebuilds its real-vehicle trajectory (body motion included) from the file
    traj = trajectory_of(d)
    np.testing.assert_allclose(traj.lla_deg(d.truth["t"]), d.truth["lla"], atol=1e-9)
    capsys.readouterr()
    for bad, field in ((["--latency", "2"], "--latency"), (["--ldv-dropout", "x"],
                                                           "--ldv-dropout"),
                       (["--body-set", "heave_m=-1"], "--body-set"),
                       (["--ldv-gm-noise", "5"], "--ldv-gm-noise")):
        out = tmp_path / "bad.h5"
        assert _ldv(["simulate", "drive", "-o", str(out), *bad]) == 2
        err = capsys.readouterr().err
        assert field in err and "Traceback" not in err and not out.exists()


def test_ldv_axes_are_the_spec_frame():
    u, w = ldv_axes(math.radians(0.4), math.radians(-0.3))
    m = mount_matrix(math.radians(0.4), math.radians(-0.3))
    np.testing.assert_allclose(u, m[:, 1], atol=1e-15)
    np.testing.assert_allclose(w, m[:, 2], atol=1e-15)


def test_raw_synthesis_hook_follows_the_beam_model(real_short, tmp_path):
    """The callable that raw-capture synthesis feeds to the capture simulator is the beam
    model's point reading delayed by the true latency (picklable for worker processes), and
    a Janus pair cannot be synthesised raw."""
    import pickle

    from ldvsig.errors import InputError
    from nav.sim.drive import ldv_reading_of
    from nav.sim.raw import simulate_raw_drive

    d = real_short
    fn, truth = ldv_reading_of(d)
    fn = pickle.loads(pickle.dumps(fn))
    fn.delay_s = d.truth_attrs["ldv_latency_true_s"]
    tags = d.truth["ldv_t"]
    sel = np.flatnonzero(tags > 62.0)[::50]
    x, w = np.polynomial.legendre.leggauss(4)
    mean = fn(tags[sel, None] + 0.01 * x[None, :]) @ (0.5 * w)
    np.testing.assert_allclose(mean, d.truth["ldv_clean_mps"][sel], atol=1e-9)
    assert truth["scale_error"] == d.truth_attrs["ldv_scale_error"]
    with pytest.raises(InputError, match="Janus"):
        simulate_raw_drive(tmp_path / "r.h5", scenario="short", janus=True, sample_rate_hz=5e5,
                           beam_angle_deg=89.0, duration_s=62.0)
    assert list(tmp_path.iterdir()) == []


def test_spec_special_case_of_a_car_moving_along_its_own_axis():
    """Spec: a vehicle moving along its own forward axis with the LDV at mount yaw y and
    pitch p reads (1 + k) s cos(y) cos(theta - p) / cos(theta)."""
    d = simulate_drive("short", imu="ideal", vehicle="rigid", seed=1, duration_s=120.0,
                       ldv_mount_yaw_deg=0.5, ldv_mount_pitch_deg=0.3, beam_angle_deg=60.0,
                       ldv_scale_error=0.001, **QUIET)
    tr = d.ldv_track
    x, w = np.polynomial.legendre.leggauss(8)
    s = trajectory_of(d).speed(tr.t[:, None] + 0.01 * x[None, :])[0] @ (0.5 * w)
    y, p, th = math.radians(0.5), math.radians(0.3), math.radians(60.0)
    want = 1.001 * s * math.cos(y) * math.cos(th - p) / math.cos(th)
    np.testing.assert_allclose(tr.velocity_mps[tr.valid], want[tr.valid], rtol=1e-12)
    # about (1 + k)(1 + tan(theta) p): 0.3 deg at 60 deg is a 0.9 % apparent scale change
    assert np.nanmedian(tr.velocity_mps / s) == pytest.approx(1.001 * (1 + math.tan(th) * p),
                                                               rel=1e-4)
    # the same with a real car whose body motion is switched off
    still = BodyMotion(sideslip_deg_per_g=0, slip_mps=0, heave_m=0, pitch_vib_deg=0,
                       roll_vib_deg=0)
    r = simulate_drive("short", imu="ideal", vehicle="real", body=still, seed=1,
                       duration_s=120.0, lever_arm_m=(0, 0, 0), latency_s=0.0,
                       ldv_mount_yaw_deg=0.5, ldv_mount_pitch_deg=0.3, beam_angle_deg=60.0,
                       ldv_scale_error=0.001, **QUIET)
    np.testing.assert_allclose(r.ldv_track.velocity_mps, tr.velocity_mps, rtol=1e-13)
    np.testing.assert_array_equal(r.dtheta, d.dtheta)


def test_coloured_ldv_noise_is_gauss_markov():
    from nav.sim.ldv import _gauss_markov_1d

    e = _gauss_markov_1d(np.random.default_rng(4), 200_000, 0.02, 1e-3, 2.0)
    assert np.std(e) == pytest.approx(1e-3, rel=0.05)
    lag = 100  # 2 s = one correlation time
    assert np.corrcoef(e[:-lag], e[lag:])[0, 1] == pytest.approx(math.exp(-1.0), abs=0.05)
    # in a track: relative to the clean reading, with no white part
    d = simulate_drive("short", imu="ideal", duration_s=150.0, seed=2, ldv_noise=0.0,
                       ldv_noise_floor_mps=0.0, ldv_gm_noise=1e-3, ldv_gm_tau_s=0.5,
                       ldv_dropout_rate_hz=0.0)
    ok = d.ldv_track.valid
    rel = (d.ldv_track.velocity_mps - d.truth["ldv_clean_mps"])[ok] / d.truth["ldv_clean_mps"][ok]
    assert np.std(rel) == pytest.approx(1e-3, rel=0.25)
    assert np.corrcoef(rel[:-1], rel[1:])[0, 1] > 0.9  # coloured: 20 ms << 0.5 s
