"""Road calibration on synthetic arrays: a drive with known scale error and mount angles."""

import math

import numpy as np
import pytest

from calib.road import (
    analytic_road_calibration,
    combine_estimates,
    dead_reckon,
    mount_axis,
    mount_axis_derivatives,
)
from ldvsig.errors import InputError

ARCSEC = math.pi / 180 / 3600


def mat_nb(pitch, roll, heading):
    """C_b^n for ENU / RFU: heading clockwise from north, pitch nose up, roll right down."""
    ch, sh = np.cos(heading), np.sin(heading)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cr, sr = np.cos(roll), np.sin(roll)
    n = np.size(heading)
    rz = np.zeros((n, 3, 3))
    rz[:, 0, 0], rz[:, 0, 1], rz[:, 1, 0], rz[:, 1, 1], rz[:, 2, 2] = ch, sh, -sh, ch, 1
    rx = np.zeros((n, 3, 3))
    rx[:, 0, 0], rx[:, 1, 1], rx[:, 1, 2], rx[:, 2, 1], rx[:, 2, 2] = 1, cp, -sp, sp, cp
    ry = np.zeros((n, 3, 3))
    ry[:, 0, 0], ry[:, 0, 2], ry[:, 1, 1], ry[:, 2, 0], ry[:, 2, 2] = cr, sr, 1, -sr, cr
    return rz @ rx @ ry


def drive(*, duration_s=1200.0, scale_error=3e-4, dyaw=200 * ARCSEC, dpitch=-150 * ARCSEC,
          yaw0=0.01, pitch0=-0.02, gnss_sigma=2.5, seed=0, rate=50.0, sub=4, heading_err=0.0):
    """Truth integrated at rate*sub; LDV frames at rate; GNSS at 1 Hz."""
    rng = np.random.default_rng(seed)
    dt = 1.0 / (rate * sub)
    tt = np.arange(int(duration_s * rate * sub)) * dt + 0.5 * dt
    speed = 14 + 4 * np.sin(2 * np.pi * tt / 170) + 2 * np.sin(2 * np.pi * tt / 47)
    heading = 0.3 + 1.2 * np.sin(2 * np.pi * tt / 400) + 0.4 * np.sin(2 * np.pi * tt / 90)
    pitch = 0.03 * np.sin(2 * np.pi * tt / 130)
    roll = 0.02 * np.sin(2 * np.pi * tt / 75)
    c = mat_nb(pitch, roll, heading)
    u_true = mount_axis(yaw0 + dyaw, pitch0 + dpitch)
    vel = np.einsum("nij,j->ni", c, u_true) * speed[:, None]
    pos_e = np.vstack([np.zeros((1, 3)), np.cumsum(vel * dt, axis=0)])
    te = np.concatenate([tt - 0.5 * dt, [tt[-1] + 0.5 * dt]])
    # LDV frames: mean speed over each frame, attitude at the frame centre
    n = tt.size // sub
    t = (np.arange(n) + 0.5) / rate
    v_ldv = (1 + scale_error) * speed[: n * sub].reshape(n, sub).mean(axis=1)
    v_ldv *= 1 + 1e-3 * rng.standard_normal(n)
    att = mat_nb(np.interp(t, tt, pitch), np.interp(t, tt, roll),
                 np.interp(t, tt, heading) + heading_err)
    tg = np.arange(1.0, duration_s - 1.0, 1.0)
    pg = np.column_stack([np.interp(tg, te, pos_e[:, k]) for k in range(3)])
    pg += gnss_sigma * rng.standard_normal(pg.shape)
    return t, v_ldv, att, tg, pg


def test_mount_axis_and_derivatives():
    y, p = 0.3, -0.1
    uy, up = mount_axis_derivatives(y, p)
    h = 1e-6
    np.testing.assert_allclose(uy, (mount_axis(y + h, p) - mount_axis(y - h, p)) / (2 * h),
                               atol=1e-9)
    np.testing.assert_allclose(up, (mount_axis(y, p + h) - mount_axis(y, p - h)) / (2 * h),
                               atol=1e-9)
    # yaw turns the axis toward body right (x), pitch up (z)
    assert mount_axis(0.1, 0)[0] > 0 and mount_axis(0, 0.1)[2] > 0


def test_dead_reckoning_straight_level():
    t = (np.arange(500) + 0.5) / 50
    att = mat_nb(np.zeros(500), np.zeros(500), np.full(500, math.pi / 2))  # heading east
    te, pos = dead_reckon(t, np.full(500, 10.0), att)
    np.testing.assert_allclose(pos[-1], [100.0, 0.0, 0.0], atol=1e-9)
    assert te[0] == pytest.approx(0.0) and te[-1] == pytest.approx(10.0)


@pytest.mark.parametrize("gnss_sigma", [0.3, 2.5])
def test_analytic_recovers_scale_and_mount(gnss_sigma):
    e, dy, dp = 3e-4, 200 * ARCSEC, -150 * ARCSEC
    t, v, att, tg, pg = drive(scale_error=e, dyaw=dy, dpitch=dp, gnss_sigma=gnss_sigma)
    res = analytic_road_calibration(t, v, att, tg, pg, mount_yaw_rad=0.01, mount_pitch_rad=-0.02,
                                    sigma_ref_m=gnss_sigma, segment_s=120.0)
    assert res.segments.used.sum() == 10
    for est, truth, sig in ((res.scale_error, e, res.sigma_scale_error),
                            (res.dyaw_rad, dy, res.sigma_dyaw_rad),
                            (res.dpitch_rad, dp, res.sigma_dpitch_rad)):
        assert abs(est - truth) < 4 * sig
    # precision near that of a line fit to all m epochs of each of the S segments of length L:
    # sigma_gnss sqrt(12 / m) / L / sqrt(S)
    seg = res.segments
    pred = gnss_sigma * math.sqrt(12 / seg.n_ref.mean()) / seg.distance_m.mean() / math.sqrt(10)
    assert res.sigma_scale_error < 1.5 * pred + 3e-6
    cal = res.to_calibration(k0=1.55e-6 / (2 * math.cos(math.radians(30))), source="synthetic")
    assert cal.mount_yaw_deg == pytest.approx(math.degrees(0.01 + res.dyaw_rad))
    assert cal.mount_pitch_deg == pytest.approx(math.degrees(-0.02 + res.dpitch_rad))
    assert cal.sigmas["mount_yaw_deg"] == pytest.approx(math.degrees(res.sigma_dyaw_rad))
    assert res.convergence.shape == (10, 3)
    np.testing.assert_allclose(res.convergence[-1], [res.scale_error, res.dyaw_rad,
                                                     res.dpitch_rad])


def test_noise_free_is_exact():
    e, dy, dp = -2e-3, 0.02, 0.01  # large mount errors: the Gauss-Newton iteration matters
    t, v, att, tg, pg = drive(scale_error=e, dyaw=dy, dpitch=dp, gnss_sigma=1e-9,
                              duration_s=400.0, seed=1)
    res = analytic_road_calibration(t, v, att, tg, pg, mount_yaw_rad=0.01, mount_pitch_rad=-0.02,
                                    sigma_ref_m=1e-9 + 0.01, segment_s=100.0)
    # LDV speed noise of 0.1 % per frame, averaged: errors ~ ppm and ~ arcsec
    assert abs(res.scale_error - e) < 2e-5
    assert abs(res.dyaw_rad - dy) < 5 * ARCSEC
    assert abs(res.dpitch_rad - dp) < 5 * ARCSEC


def test_ins_heading_error_adds_to_mount_yaw():
    """Trajectory similarity sees the INS heading error as a mount yaw (why the filter refines)."""
    t, v, att, tg, pg = drive(gnss_sigma=0.3, heading_err=100 * ARCSEC, duration_s=600)
    res = analytic_road_calibration(t, v, att, tg, pg, mount_yaw_rad=0.01, mount_pitch_rad=-0.02,
                                    sigma_ref_m=0.3, segment_s=120.0)
    assert abs(res.dyaw_rad - (200 - 100) * ARCSEC) < 4 * res.sigma_dyaw_rad


def test_outlier_segment_rejected_and_gaps():
    t, v, att, tg, pg = drive(gnss_sigma=0.5)
    pg = pg.copy()
    bad = (tg > 500) & (tg < 620)
    pg[bad, 0] += np.linspace(0, 80, bad.sum())  # a GNSS multipath excursion
    valid = np.ones(t.size, bool)
    valid[(t > 900) & (t < 1000)] = False  # a long LDV dropout
    res = analytic_road_calibration(t, v, att, tg, pg, mount_yaw_rad=0.01, mount_pitch_rad=-0.02,
                                    sigma_ref_m=0.5, segment_s=120.0, valid=valid)
    assert "outlier" in res.segments.reason
    assert any("invalid" in r for r in res.segments.reason)
    assert abs(res.scale_error - 3e-4) < 4 * res.sigma_scale_error


def test_combine_estimates_birge():
    rng = np.random.default_rng(3)
    x = 1.0 + 0.1 * rng.standard_normal((50, 1))
    m, si, se, used = combine_estimates(x, np.full((50, 1), 0.01))
    assert used.sum() >= 48
    assert si[0] == pytest.approx(0.01 / math.sqrt(used.sum()))
    assert se[0] == pytest.approx(0.1 / math.sqrt(50), rel=0.3)
    assert m[0] == pytest.approx(np.mean(x[used]))


def test_bad_input():
    t, v, att, tg, pg = drive(duration_s=100)
    with pytest.raises(InputError, match="no overlap"):
        analytic_road_calibration(t, v, att, tg + 1e4, pg)
    with pytest.raises(InputError, match="no usable"):
        analytic_road_calibration(t, v * 0, att, tg, pg, segment_s=50)
    with pytest.raises(InputError, match="no valid LDV"):
        analytic_road_calibration(t, v, att, tg, pg, valid=np.zeros(t.size, bool))
    with pytest.raises(InputError, match="match"):
        analytic_road_calibration(t, v[:-1], att, tg, pg)


# --------------------------------------------------------------------------------------------
# nav.road_calibration on a simulated drive (the `city` scenario: 10 min of driving)
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def city(tmp_path_factory):
    from nav.sim.drive import write_simulated_drive

    path = tmp_path_factory.mktemp("road") / "city.h5"
    return write_simulated_drive(path, scenario="city", gnss_sigma_m=1.0, seed=3)


def _errors(res):
    c, t = res.calibration, res.truth
    pitch = None if c.mount_pitch_deg is None else (c.mount_pitch_deg
                                                    - t["ldv_mount_pitch_true_deg"]) * 3600
    return ((c.scale_error - t["ldv_scale_error"]), (c.mount_yaw_deg
                                                      - t["ldv_mount_yaw_true_deg"]) * 3600,
            pitch)


def test_filter_refinement_recovers_truth(city):
    from nav.road_calibration import calibrate_road

    res = calibrate_road(city, method="filter", segment_s=120.0)
    c = res.calibration
    de, dy, dp = _errors(res)
    s = c.sigmas
    assert abs(de) < 4 * s["scale_error"] and abs(de) < 60e-6
    assert abs(dy) < 4 * s["mount_yaw_deg"] * 3600 and abs(dy) < 30
    assert abs(dp) < 4 * s["mount_pitch_deg"] * 3600 and abs(dp) < 30
    # the analytic first guess is honest about its (larger) uncertainty
    a = res.analytic
    assert abs(a.scale_error - res.truth["ldv_scale_error"]) < 4 * a.sigma_scale_error
    assert c.extra["gnss_updates_accepted"] > 500
    assert res.convergence.shape == (res.convergence_t.size, 3)
    # converges: the final sigma is well below the initial one
    assert res.convergence_sigma[-1, 0] < 0.2 * res.convergence_sigma[0, 0]


def test_self_method_needs_no_gnss_and_cli(city, tmp_path, capsys):
    import dataclasses

    import calib.cli
    import ldvsig.cli
    import nav.cli
    from ldvsig.ldv_params import load_calibration
    from nav.drive import load_drive, write_drive
    from nav.road_calibration import calibrate_road

    d = load_drive(city.path, parts=("imu", "ldv", "init", "truth"))
    res = calibrate_road(d, method="self", self_window_s=60.0, self_segment_s=30.0)
    assert res.calibration.mount_pitch_deg is None
    assert np.isfinite(res.calibration.sigmas["scale_error"])
    # a short self-contained window is weak, and says so (file, stderr, figures)
    from ldvsig.ldv_params import assess_calibration

    flags = assess_calibration(res.calibration)
    assert any(w.startswith("mount pitch not estimated") for w in flags)
    assert any(w.startswith(("scale error weak", "scale error not significant",
                             "mount yaw weak", "mount yaw not significant")) for w in flags)
    with pytest.raises(InputError, match="--method self"):
        calibrate_road(d, method="analytic")

    def ldv(*argv):
        return ldvsig.cli.run(list(map(str, argv)),
                              [ldvsig.cli.register, calib.cli.register, nav.cli.register])

    out = tmp_path / "cal.json"
    assert ldv("calibrate", "road", city.path, "-o", out, "--method", "analytic",
               "--segment", 120, "--plot", tmp_path / "figs") == 0
    cal = load_calibration(out)
    assert cal.method == "road-analytic"
    assert cal.mount_yaw_deg == pytest.approx(0.3, abs=0.05)  # absolute (nominal 0)
    assert (tmp_path / "figs" / "road_convergence.png").exists()
    # a drive without GNSS: exit 2, one line, nothing written
    bare = tmp_path / "bare.h5"
    write_drive(bare, dataclasses.replace(d, gnss_t=None, gnss_lla=None, gnss_sigma_m=None))
    capsys.readouterr()
    out2 = tmp_path / "cal2.json"
    assert ldv("calibrate", "road", bare, "-o", out2) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "/gnss" in err[0]
    assert not out2.exists()


def test_attitude_between_epochs_follows_the_imu(city):
    """attitude_at: IMU-rate propagation between 1 s epochs, exact at the epochs."""
    from nav.drive import load_drive
    from nav.navigate import NavOptions, navigate
    from nav.road_calibration import attitude_at
    from nav.rotations import euler_to_mat_nb, mat_to_rotvec

    d = load_drive(city.path, parts=("imu", "ldv", "init", "truth"))
    r = navigate(d, options=NavOptions()).result
    att = np.radians(r.att_deg)
    c_ep = euler_to_mat_nb(att[:, 0], att[:, 1], att[:, 2])
    np.testing.assert_allclose(attitude_at(d, r, r.t[1:-1]), c_ep[1:-1], atol=1e-9)
    tt = d.truth["t"]
    sel = (tt > r.t[1]) & (tt < r.t[-2])
    ta = np.radians(d.truth["att_deg"][sel])
    c_true = euler_to_mat_nb(ta[:, 0], ta[:, 1], ta[:, 2])

    def angle(a, b):
        return np.linalg.norm(mat_to_rotvec(a @ np.transpose(b, (0, 2, 1))), axis=1)

    err_between = angle(attitude_at(d, r, tt[sel]), c_true)
    # between epochs as good as at the epochs (interpolating the epochs would not be)
    err_at_epochs = angle(c_ep[1:-1], euler_to_mat_nb(
        *np.radians([np.interp(r.t[1:-1], tt, d.truth["att_deg"][:, j]) for j in range(2)]),
        np.radians(np.interp(r.t[1:-1], tt, np.unwrap(d.truth["att_deg"][:, 2], period=360)))))
    assert np.max(err_between) < 2 * np.max(err_at_epochs) + np.radians(0.005)
    k = np.clip(np.searchsorted(r.t, tt[sel]) - 1, 0, len(r.t) - 2)
    assert np.max(err_between) < 0.1 * np.max(angle(c_ep[k], c_true))  # nearest epoch: deg
