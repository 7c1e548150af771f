"""The navigation driver on simulated drives: accuracy, LDV calibration, consistency, bad input,
and the CLI."""

import dataclasses

import h5py
import numpy as np
import pytest
from scipy.stats import chi2

from ldvsig.errors import InputError
from ldvsig.track import Track
from nav.align import misalignment
from nav.earth import enu_offset_m
from nav.filter import FilterTuning
from nav.navigate import NavOptions, navigate
from nav.rotations import euler_to_mat_nb
from nav.sim.drive import simulate_drive, write_simulated_drive
from nav.sim.imu import ImuSpec

SPEC = ImuSpec(name="test", gyro_bias_sigma_dph=0.01, gyro_arw_dpsh=0.002,
               accel_bias_sigma_mg=0.1, accel_vrw_mpspsh=0.005)
TUNING = FilterTuning(arw_deg_rt_h=0.002, vrw_mps_rt_h=0.005, gyro_bias_deg_h=0.01,
                      gyro_bias_instability_deg_h=1e-5, accel_bias_mg=0.1,
                      accel_bias_instability_mg=1e-5, ldv_scale_sigma=3e-3,
                      ldv_yaw_sigma_deg=0.5, ldv_pitch_sigma_deg=0.5)


def _truth_at(tr, t):
    lla = np.column_stack([np.interp(t, tr["t"], tr["lla"][:, k]) for k in range(3)])
    vel = np.column_stack([np.interp(t, tr["t"], tr["vel_enu"][:, k]) for k in range(3)])
    return lla, vel


@pytest.fixture(scope="module")
def short_drive():
    return simulate_drive("short", imu=SPEC, seed=11)


@pytest.mark.parametrize("layout", ["paper14", "extended18"])
def test_sins_ldv_short_drive_accuracy_and_calibration(short_drive, layout):
    d = short_drive
    run = navigate(d, options=NavOptions(mode="ins+ldv", layout=layout, tuning=TUNING,
                                         smooth=True))
    res = run.result
    lla, _ = _truth_at(d.truth, res.t)
    e = enu_offset_m(lla, res.lla_deg)
    # the 60 s stand-still leaves a heading uncertainty that velocity aiding cannot remove:
    # the floor is heading sigma x distance travelled (about 1.3 km here)
    step = enu_offset_m(d.truth["lla"][:-1], d.truth["lla"][1:])
    dist = np.hypot(step[:, 0], step[:, 1]).sum()
    floor = np.radians(run.alignment["alignment_heading_sigma_deg"]) * dist
    assert 0.5 < floor < 5.0
    assert np.hypot(e[:, 0], e[:, 1]).max() < 2.5 * floor + 0.3
    ta = d.truth_attrs
    dk = res.ldv_scale_error[-1] - ta["ldv_scale_error"]
    dy = res.ldv_mount_yaw_rad[-1] - ta["ldv_mount_yaw_rad"]
    assert abs(dk) < 4 * res.ldv_scale_error_sigma[-1] and abs(dk) < 2e-4
    assert abs(dy) < 4 * res.ldv_mount_yaw_rad_sigma[-1] and abs(dy) < 2e-4
    if layout == "extended18":
        dp = res.ldv_mount_pitch_rad[-1] - ta["ldv_mount_pitch_rad"]
        assert abs(dp) < 4 * res.ldv_mount_pitch_rad_sigma[-1]
        assert np.abs(e[:, 2]).max() < 0.5          # height is aided
    # the smoothed solution is at least as good and carries the same layout
    es = enu_offset_m(_truth_at(d.truth, run.smoothed.t)[0], run.smoothed.lla_deg)
    assert np.hypot(es[:, 0], es[:, 1]).max() <= np.hypot(e[:, 0], e[:, 1]).max() + 0.05
    g = run.stats["gates"]
    assert g["ldv_velocity"]["accepted"] > 100 and g["zupt"]["accepted"] >= 59


def test_displacement_update_calibrates(short_drive):
    d = short_drive
    run = navigate(d, options=NavOptions(mode="ins+ldv", ldv_update="displacement",
                                         layout="extended18", displacement_interval_s=3.0,
                                         tuning=TUNING))
    res = run.result
    ta = d.truth_attrs
    assert abs(res.ldv_scale_error[-1] - ta["ldv_scale_error"]) < 2e-4
    assert abs(res.ldv_mount_yaw_rad[-1] - ta["ldv_mount_yaw_rad"]) < 2e-4
    assert run.stats["gates"]["ldv_displacement"]["accepted"] >= 30


def test_pure_ins_fine_alignment_matches_earth_rate_theory():
    """Static fine alignment leaves the heading error -eps_E / (Omega cos L)."""
    from nav.align import predicted_alignment_errors

    spec = ImuSpec(name="bias", gyro_bias_dph=(0.02, -0.03, 0.01), accel_bias_mg=(0.1, 0.1, 0))
    d = simulate_drive("paper", imu=spec, seed=1, duration_s=320.0)
    run = navigate(d, options=NavOptions(mode="ins", tuning=dataclasses.replace(
        TUNING, gyro_bias_deg_h=0.05, accel_bias_mg=0.2)))
    a = run.alignment
    k = np.argmin(np.abs(d.truth["t"] - a["alignment_t"]))
    c_true = euler_to_mat_nb(*np.radians(d.truth["att_deg"][k]))
    c_est = euler_to_mat_nb(*np.radians(a["alignment_euler_deg"]))
    phi = misalignment(c_est, c_true)
    theory = predicted_alignment_errors(np.radians(np.array(spec.gyro_bias_dph)) / 3600,
                                        np.array(spec.accel_bias_mg) * 9.80665e-3,
                                        np.radians(d.init["lat_deg"]), mat_nb=c_true)
    # heading: the gyro term dominates; the filter reaches it within 15 %
    assert phi[2] == pytest.approx(theory.heading, rel=0.15)
    np.testing.assert_allclose(phi[:2], theory.level, atol=2e-5)
    assert run.result.ldv_scale_error is None          # pure INS writes no LDV estimates


def test_nees_monte_carlo_short_drives():
    """NEES of attitude, velocity and the LDV states (9 dof) within chi-square bounds.

    Truth drawn from the filter's priors (IMU biases, LDV scale and mount), 20 seeded runs
    of the 3 min ``short`` drive; 99 % two-sided bounds of the mean NEES (9 dof)."""
    n_runs = 20
    nees = []
    for seed in range(n_runs):
        rng = np.random.default_rng(100 + seed)
        d = simulate_drive("short", imu=SPEC, seed=seed, ldv_dropout_rate_hz=0.0,
                           ldv_scale_error=rng.normal(0, 3e-3),
                           ldv_mount_yaw_deg=rng.normal(0, 0.5),
                           ldv_mount_pitch_deg=rng.normal(0, 0.5))
        run = navigate(d, options=NavOptions(mode="ins+ldv", layout="extended18", tuning=TUNING,
                                             ldv_cross_psd=1e-8))
        r = run.result
        k = np.argmin(np.abs(d.truth["t"] - r.t[-1]))
        phi = misalignment(euler_to_mat_nb(*np.radians(r.att_deg[-1])),
                           euler_to_mat_nb(*np.radians(d.truth["att_deg"][k])))
        err = np.array([*phi, *(r.vel_enu[-1] - d.truth["vel_enu"][k]),
                        r.ldv_scale_error[-1] - d.truth_attrs["ldv_scale_error"],
                        r.ldv_mount_yaw_rad[-1] - d.truth_attrs["ldv_mount_yaw_rad"],
                        r.ldv_mount_pitch_rad[-1] - d.truth_attrs["ldv_mount_pitch_rad"]])
        sig = np.array([*np.radians(r.extra["att_sigma_deg"][-1]),
                        *r.extra["vel_sigma_mps"][-1], r.ldv_scale_error_sigma[-1],
                        r.ldv_mount_yaw_rad_sigma[-1], r.ldv_mount_pitch_rad_sigma[-1]])
        nees.append(np.sum((err / sig) ** 2))
    # (position is left out: its 1 m initial 1-sigma is a deliberate allowance for the
    # accuracy of /init, which the simulator gives exactly, so its NEES is ~0.4)
    dof = 9
    lo, hi = chi2.ppf(0.005, n_runs * dof) / n_runs, chi2.ppf(0.995, n_runs * dof) / n_runs
    assert lo < np.mean(nees) < hi


def _with_track(drive, **changes):
    tr = drive.ldv_track
    kw = {f.name: getattr(tr, f.name) for f in dataclasses.fields(tr)}
    kw.update(changes)
    return dataclasses.replace(drive, ldv_track=Track(**kw))


def test_bad_ldv_tracks(short_drive):
    d = short_drive
    o = NavOptions(mode="ins+ldv", tuning=TUNING)
    with pytest.raises(InputError, match="no valid frames"):
        navigate(_with_track(d, valid=np.zeros(len(d.ldv_track.t), bool)), options=o)
    with pytest.raises(InputError, match="do not overlap"):
        navigate(_with_track(d, t=d.ldv_track.t + 1e4), options=o)
    with pytest.raises(InputError, match="must come from a file"):       # raw captures
        navigate(dataclasses.replace(d, ldv_track=None, ldv_captures=["x"]), options=o)
    with pytest.raises(InputError, match="in-motion alignment needs the LDV"):
        navigate(d, options=NavOptions(mode="ins", in_motion=True, tuning=TUNING))


def test_long_ldv_gap_coasts_and_is_reported(short_drive):
    d = short_drive
    t = d.ldv_track.t
    valid = d.ldv_track.valid & ~((t > 100) & (t < 115))
    run = navigate(_with_track(d, valid=valid), options=NavOptions(mode="ins+ldv",
                                                                   tuning=TUNING))
    a = run.result.attrs
    assert a["ldv_long_gaps"] >= 1 and a["ldv_longest_gap_s"] > 14.0
    assert a["ldv_coast_s"] >= 14.0
    lla, _ = _truth_at(d.truth, run.result.t)
    e = enu_offset_m(lla, run.result.lla_deg)
    assert np.hypot(e[:, 0], e[:, 1]).max() < 2.0


def test_cli_navigate_writes_the_spec_nav(tmp_path):
    from nav.cli import main

    drive = tmp_path / "d.h5"
    write_simulated_drive(drive, scenario="short", imu="paper-residual", seed=3)
    out = tmp_path / "nav.h5"
    with pytest.raises(SystemExit) as ex:
        main(["navigate", str(drive), "-o", str(out), "--mode", "ins+ldv", "--smooth"])
    assert ex.value.code == 0
    with h5py.File(out, "r") as f:
        g = f["nav"]
        n = len(g["t"])
        for name in ("lla", "vel_enu", "att_deg", "gyro_bias_radps", "accel_bias_mps2",
                     "ldv_scale_error", "ldv_scale_error_sigma", "ldv_mount_yaw_rad",
                     "ldv_mount_yaw_rad_sigma"):
            assert g[name].shape[0] == n
        assert g.attrs["mode"] == "ins+ldv" and "Kalman" in g.attrs["description"]
        assert "nav_filtered" in f
        assert np.all(np.diff(g["t"][()]) > 0) and np.median(np.diff(g["t"][()])) <= 1.0
    # bad input: exit status 2, nothing written
    bad = tmp_path / "bad.h5"
    with h5py.File(bad, "w") as f:
        f.create_dataset("x", data=1)
    out2 = tmp_path / "nav2.h5"
    with pytest.raises(SystemExit) as ex:
        main(["navigate", str(bad), "-o", str(out2)])
    assert ex.value.code == 2 and not out2.exists()


def _cut(drive, t_cut):
    """The drive from t_cut on, started on the move (static_s = 0, /init at the truth)."""
    i = np.searchsorted(drive.imu_t, t_cut)
    tr = drive.ldv_track
    keep = tr.t > t_cut
    kw = {f.name: getattr(tr, f.name) for f in dataclasses.fields(tr)}
    for k in ("t", "velocity_mps", "valid", "f_doppler_hz", "snr_db", "width_hz",
              "velocity_sigma_mps"):
        kw[k] = kw[k][keep]
    k = np.argmin(np.abs(drive.truth["t"] - drive.imu_t[i - 1]))
    lla = drive.truth["lla"][k]
    init = dict(drive.init, lat_deg=lla[0], lon_deg=lla[1], height_m=lla[2], static_s=0.0)
    return dataclasses.replace(drive, imu_t=drive.imu_t[i:], dtheta=drive.dtheta[i:],
                               dvel=drive.dvel[i:], ldv_track=Track(**kw), init=init)


def test_in_motion_alignment_finds_heading_on_the_move():
    """No stand-still: the hypothesis bank picks the heading, gyrocompassing refines it."""
    from nav.navigate import tuning_from_imu_spec
    from nav.sim.imu import imu_preset

    d = _cut(simulate_drive("city", imu="paper", seed=1), 300.0)
    run = navigate(d, options=NavOptions(mode="ins+ldv", smooth=True,
                                         tuning=tuning_from_imu_spec(imu_preset("paper"))))
    a = run.alignment
    assert a["alignment"] == "in-motion"
    r = run.result
    k = np.argmin(np.abs(d.truth["t"] - r.t[-1]))
    phi = misalignment(euler_to_mat_nb(*np.radians(r.att_deg[-1])),
                       euler_to_mat_nb(*np.radians(d.truth["att_deg"][k])))
    assert abs(phi[2]) < 3 * np.radians(r.extra["att_sigma_deg"][-1, 2]) + 2e-4
    assert abs(phi[2]) < np.radians(0.1)
    lla, _ = _truth_at(d.truth, r.t)
    e = enu_offset_m(lla, r.lla_deg)
    # while the heading is still degrees off, the filtered position drifts (metres); the
    # smoother removes that once the heading is known
    assert np.hypot(e[-1, 0], e[-1, 1]) < 2.0
    sm = run.smoothed
    es = enu_offset_m(_truth_at(d.truth, sm.t)[0], sm.lla_deg)
    assert np.hypot(es[:, 0], es[:, 1]).max() < 2.0


def test_calibration_file_replaces_the_nominal_ldv_parameters(short_drive, tmp_path):
    from ldvsig.ldv_params import Calibration, load_calibration, save_calibration

    ta = short_drive.truth_attrs
    cal = Calibration(scale_error=ta["ldv_scale_error"],
                      mount_yaw_deg=np.degrees(ta["ldv_mount_yaw_rad"]),
                      mount_pitch_deg=np.degrees(ta["ldv_mount_pitch_rad"]), method="test")
    save_calibration(tmp_path / "cal.json", cal)
    run = navigate(short_drive, options=NavOptions(mode="ins+ldv", tuning=TUNING),
                   calibration=load_calibration(tmp_path / "cal.json"))
    r = run.result
    assert r.attrs["ldv_initial_scale_error"] == pytest.approx(ta["ldv_scale_error"])
    # the estimates start at the calibrated values (true minus nominal) and stay there
    assert r.ldv_mount_yaw_rad[0] == pytest.approx(ta["ldv_mount_yaw_rad"])
    assert abs(r.ldv_scale_error[-1] - ta["ldv_scale_error"]) < 1e-4


def test_calibration_sigmas_become_the_initial_ldv_sigmas(short_drive):
    from ldvsig.ldv_params import Calibration

    ta = short_drive.truth_attrs
    cal = Calibration(scale_error=ta["ldv_scale_error"],
                      mount_yaw_deg=np.degrees(ta["ldv_mount_yaw_rad"]),
                      mount_pitch_deg=np.degrees(ta["ldv_mount_pitch_rad"]), method="test",
                      sigmas={"scale_error": 2e-5, "mount_yaw_deg": 10 / 3600,
                              "mount_pitch_deg": 1e-9})
    r = navigate(short_drive, options=NavOptions(mode="ins+ldv", tuning=TUNING),
                 calibration=cal).result
    arcsec = np.pi / 180 / 3600
    assert r.ldv_scale_error_sigma[0] == pytest.approx(2e-5)
    assert r.ldv_mount_yaw_rad_sigma[0] == pytest.approx(10 * arcsec)
    assert r.ldv_mount_pitch_rad_sigma[0] == pytest.approx(3 * arcsec)     # the floor
    # and the filter never becomes less certain than the calibration made it
    assert np.all(r.ldv_scale_error_sigma <= 2e-5 * (1 + 1e-6))
    # a calibration without sigmas leaves the tuning's defaults
    r0 = navigate(short_drive, options=NavOptions(mode="ins+ldv", tuning=TUNING),
                  calibration=dataclasses.replace(cal, sigmas={})).result
    assert r0.ldv_scale_error_sigma[0] == pytest.approx(TUNING.ldv_scale_sigma)


def test_a_track_calibrated_by_ldv_process_is_not_scaled_twice(short_drive):
    from ldvsig.ldv_params import Calibration

    d = short_drive
    cal = Calibration(scale_error=0.01, mount_yaw_deg=0.25, method="road-filter",
                      source="cal.json")
    attrs = dict(d.ldv_track.attrs, calibration_source="road-filter cal.json")
    run = navigate(_with_track(d, attrs=attrs), options=NavOptions(mode="ins+ldv",
                                                                   tuning=TUNING),
                   calibration=cal)
    a = run.result.attrs
    assert a["ldv_initial_scale_error"] == 0.0                 # scale not applied again
    assert a["ldv_initial_mount_yaw_rad"] == pytest.approx(np.radians(0.25))   # mount is
    assert "not applied again" in a["calibration_notes"]
    assert run.stats["calibration_notes"]
    # an uncalibrated track takes the calibration's scale
    run = navigate(d, options=NavOptions(mode="ins+ldv", tuning=TUNING), calibration=cal)
    assert run.result.attrs["ldv_initial_scale_error"] == pytest.approx(0.01)
    assert not run.stats["calibration_notes"]


def test_extra_updates_hook_applies_gated_measurements(short_drive):
    """A position hook pulls the solution onto a fixed offset; a wild one is gated out."""
    from nav.aiding import gnss_position_update

    d = short_drive
    o = NavOptions(mode="ins+ldv", tuning=TUNING)
    base = navigate(d, options=o).result
    tr = d.truth

    class Truth:
        name = "truth_position"

        def __init__(self, offset_m):
            self.off = offset_m

        def __call__(self, nav, layout):
            lla, _ = _truth_at(tr, np.array([nav.t]))
            lat, lon = np.radians(lla[0, :2])
            return gnss_position_update(layout, nav.lat, nav.lon, nav.h, lat,
                                        lon + self.off / 6.38e6 / np.cos(lat), lla[0, 2],
                                        sigma_m=0.05)

    run = navigate(d, options=o, extra_updates=[Truth(0.0)])
    lla, _ = _truth_at(tr, run.result.t)
    e = enu_offset_m(lla, run.result.lla_deg)
    e0 = enu_offset_m(lla, base.lla_deg)
    assert np.abs(e[10:, :2]).max() < 0.1 < np.abs(e0[:, :2]).max()
    g = run.stats["gates"]["truth_position"]
    assert g["accepted"] == len(run.result.t) - 1 and g["rejected"] == 0
    assert np.all(run.result.extra["update_kind"][1:] == 5)
    run = navigate(d, options=o, extra_updates=[Truth(1e4)])      # 10 km off: all gated
    assert run.stats["gates"]["truth_position"]["accepted"] == 0
    np.testing.assert_allclose(run.result.lla_deg, base.lla_deg, rtol=0, atol=1e-12)


def test_start_position_sigma_in_metres(short_drive):
    """``position_sigma_m`` is the /init prior in metres on east, north and up (analytic), and
    it stays in the position sigma: the LDV measures velocity only."""
    import math

    from nav.earth import radii
    from nav.navigate import position_sigmas

    lat, h = math.radians(60.0), 100.0
    r_m, r_n = radii(lat)
    s = position_sigmas(2.0, lat, h)
    assert s["dL"] * (r_m + h) == pytest.approx(2.0)
    assert s["dlambda"] * (r_n + h) * math.cos(lat) == pytest.approx(2.0)
    assert s["dh"] == 2.0
    with pytest.raises(InputError, match="start position sigma"):
        NavOptions(position_sigma_m=0.0)
    with pytest.raises(InputError, match="relative LDV noise density"):
        NavOptions(ldv_model_psd_rel=-1e-7)
    r = navigate(short_drive, options=NavOptions(tuning=TUNING, position_sigma_m=3.0)).result
    ps = r.extra["pos_sigma_m"]
    assert ps[0, :2] == pytest.approx([3.0, 3.0], rel=1e-3)
    assert np.all(ps[-1, :2] >= 3.0) and np.all(ps[-1, :2] < 3.5)
    assert r.attrs["initial_position_sigma_m"] == 3.0
