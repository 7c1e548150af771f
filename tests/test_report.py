"""Tests of nav.result (the /nav file) and nav.report (ldv report)."""

import h5py
import numpy as np
import pytest

from ldvsig.errors import InputError
from nav import earth, report
from nav.result import NavResult, load_nav, save_nav

LAT0, LON0, H0 = 34.0, 108.0, 400.0


def _truth(n=201, rate=2.0, speed=10.0):
    """Straight drive east at ``speed`` m/s along the parallel, heading 90 deg."""
    t = 100.0 + np.arange(n) / rate
    r_m, r_n = earth.radii(np.radians(LAT0))
    lon = LON0 + np.degrees(speed * (t - t[0]) / ((r_n + H0) * np.cos(np.radians(LAT0))))
    lla = np.column_stack([np.full(n, LAT0), lon, np.full(n, H0)])
    vel = np.tile([speed, 0.0, 0.0], (n, 1))
    att = np.tile([0.5, -0.2, 90.0], (n, 1))
    return t, lla, vel, att


def _write_drive(path, *, with_truth=True):
    t, lla, vel, att = _truth()
    with h5py.File(path, "w") as f:
        imu = f.create_group("imu")
        imu["t"] = np.arange(1, 11) * 0.01
        imu["dtheta"] = np.zeros((10, 3))
        imu["dvel"] = np.tile([0, 0, 0.098], (10, 1))
        g = f.create_group("init")
        g.attrs.update(lat_deg=LAT0, lon_deg=LON0, height_m=H0, static_s=0.05)
        gn = f.create_group("gnss")
        gn["t"] = t[::2]
        gn["lla"] = lla[::2]
        if with_truth:
            tr = f.create_group("truth")
            tr["t"], tr["lla"], tr["vel_enu"], tr["att_deg"] = t, lla, vel, att
            tr.attrs["ldv_scale_error"] = 2e-3
            tr.attrs["ldv_mount_yaw_rad"] = np.radians(0.1)


def _nav(offset_north_m=10.0, mode="ins", ldv=False, dt_shift=0.0):
    t, lla, vel, att = _truth(n=101, rate=1.0)
    lla = lla.copy()
    r_m, _ = earth.radii(np.radians(LAT0))
    lla[:, 0] += np.degrees(offset_north_m / (r_m + H0))
    att = att.copy()
    att[:, 2] = 359.9 + 0 * att[:, 2] if mode == "wrap" else att[:, 2] + 0.01
    kw = {}
    if ldv:
        n = t.size
        kw = dict(ldv_scale_error=np.linspace(0, 2e-3, n), ldv_scale_error_sigma=np.full(n, 1e-4),
                  ldv_mount_yaw_rad=np.linspace(0, 1.7e-3, n),
                  ldv_mount_yaw_rad_sigma=np.full(n, 1e-5))
    return NavResult(t=t + dt_shift, lla_deg=lla, vel_enu=vel, att_deg=att, mode=mode,
                     description="test", attrs={"opts": {"a": 1}, "rate": 1.0},
                     extra={"att_sigma_deg": np.ones((t.size, 3))}, **kw)


def test_nav_file_round_trip(tmp_path):
    nav = _nav(ldv=True, mode="ins+ldv")
    p = tmp_path / "nav.h5"
    save_nav(p, nav)
    with h5py.File(p) as f:  # the spec's layout
        g = f["nav"]
        assert set(g) >= {"t", "lla", "vel_enu", "att_deg", "gyro_bias_radps",
                          "accel_bias_mps2", "ldv_scale_error", "ldv_mount_yaw_rad_sigma"}
        assert all(g[k].shape[0] == g["t"].shape[0] for k in g)
        assert g.attrs["mode"] == "ins+ldv" and g.attrs["description"] == "test"
    back = load_nav(p)
    np.testing.assert_array_equal(back.lla_deg, nav.lla_deg)
    np.testing.assert_array_equal(back.ldv_scale_error_sigma, nav.ldv_scale_error_sigma)
    np.testing.assert_array_equal(back.gyro_bias_radps, np.zeros((101, 3)))
    assert back.ldv_mount_pitch_rad is None and back.has_ldv_calibration
    np.testing.assert_array_equal(back.extra["att_sigma_deg"], np.ones((101, 3)))
    assert back.mode == "ins+ldv" and back.attrs["rate"] == 1.0
    assert back.duration_s == pytest.approx(100.0)


def test_nav_validation(tmp_path):
    t, lla, vel, att = _truth(n=5)
    with pytest.raises(InputError, match="shape"):
        NavResult(t=t, lla_deg=lla[:4], vel_enu=vel, att_deg=att)
    with pytest.raises(InputError, match="increase"):
        NavResult(t=t[::-1], lla_deg=lla, vel_enu=vel, att_deg=att)
    with pytest.raises(InputError, match="rows"):
        NavResult(t=t, lla_deg=lla, vel_enu=vel, att_deg=att, extra={"x": np.ones(3)})
    with pytest.raises(InputError, match="cannot open"):
        load_nav(tmp_path / "missing.h5")
    p = tmp_path / "empty.h5"
    with h5py.File(p, "w") as f:
        f.create_group("nav")["t"] = t
    with pytest.raises(InputError, match="/nav/lla"):
        load_nav(p)


def test_errors_and_summary(tmp_path):
    d = tmp_path / "drive.h5"
    _write_drive(d)
    ref = report.load_reference(d)
    assert ref.kind == "truth" and ref.calib["ldv_scale_error"] == 2e-3
    s = report.summarize(_nav(10.0), ref)
    assert s.max_error_m == pytest.approx(10.0, abs=1e-3)
    assert s.rms_error_m == pytest.approx(10.0, abs=1e-3)
    assert s.distance_m == pytest.approx(1000.0, rel=1e-6)  # 100 s at 10 m/s
    assert s.final_error_pct == pytest.approx(1.0, rel=1e-3)
    err = report.nav_errors(_nav(10.0), ref)
    np.testing.assert_allclose(err.enu_m[:, 1], 10.0, atol=1e-3)
    np.testing.assert_allclose(err.enu_m[:, 0], 0.0, atol=1e-3)
    np.testing.assert_allclose(err.att_deg[:, 2], 0.01, atol=1e-9)
    wrap = report.nav_errors(_nav(0.0, mode="wrap"), ref)  # 359.9 vs 90: -90.1 deg, wrapped
    np.testing.assert_allclose(wrap.att_deg[:, 2], -90.1, atol=1e-9)
    # GNSS reference when no truth
    d2 = tmp_path / "drive2.h5"
    _write_drive(d2, with_truth=False)
    ref2 = report.load_reference(d2)
    assert ref2.kind == "gnss" and ref2.att_deg is None
    assert report.summarize(_nav(5.0), ref2).max_error_m == pytest.approx(5.0, abs=1e-3)
    assert report.nav_errors(_nav(dt_shift=1e4), ref) is None


def test_make_report_files(tmp_path):
    d = tmp_path / "drive.h5"
    _write_drive(d)
    p1, p2 = tmp_path / "ins.h5", tmp_path / "ldv.h5"
    save_nav(p1, _nav(50.0))
    save_nav(p2, _nav(2.0, mode="ins+ldv", ldv=True))
    out = tmp_path / "rep"
    sums = report.make_report([p1, p2], out, drive_path=d)
    names = {x.name for x in out.iterdir()}
    assert names == {"map.png", "attitude.png", "horizontal_error.png", "attitude_error.png",
                     "ldv_calibration.png", "summary.md"}
    assert all((out / n).stat().st_size > 5000 for n in names if n.endswith(".png"))
    md = (out / "summary.md").read_text()
    assert "| ins |" in md and "| ins+ldv |" in md and "50.00" in md and "2000.0" in md
    assert [s.label for s in sums] == ["ins", "ins+ldv"]
    # without a drive: no error figures
    out2 = tmp_path / "rep2"
    report.make_report(p1, out2)
    assert {x.name for x in out2.iterdir()} == {"map.png", "attitude.png", "summary.md"}


def test_plot_functions_take_axes():
    from matplotlib.figure import Figure

    fig = Figure()
    ax = fig.add_subplot()
    assert report.plot_map([_nav()], None, ax=ax) is fig
    fig2 = Figure()
    assert report.plot_attitude([_nav()], fig=fig2) is fig2


def test_cli_report(tmp_path, capsys):
    import calib.cli
    import ldvsig.cli
    import nav.cli

    regs = [ldvsig.cli.register, calib.cli.register, nav.cli.register]
    d = tmp_path / "drive.h5"
    _write_drive(d)
    p1 = tmp_path / "ins.h5"
    save_nav(p1, _nav(7.0))
    out = tmp_path / "rep"
    assert ldvsig.cli.run(["report", str(p1), "--drive", str(d), "-o", str(out)], regs) == 0
    assert (out / "summary.md").exists()
    assert "max 7.00 m" in capsys.readouterr().out
    # times that do not overlap the reference: one line, status 2, nothing written
    p2 = tmp_path / "late.h5"
    save_nav(p2, _nav(dt_shift=1e5))
    out2 = tmp_path / "rep_bad"
    assert ldvsig.cli.run(["report", str(p2), "--drive", str(d), "-o", str(out2)], regs) == 2
    assert not out2.exists()
    assert "overlap" in capsys.readouterr().err
    assert ldvsig.cli.run(["report", str(tmp_path / "nope.h5"), "-o", str(out2)], regs) == 2
    assert not out2.exists()
