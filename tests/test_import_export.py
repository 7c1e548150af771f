"""Drives in (ldv import drive: PSINS, KF-GINS, CSV IMU logs, LDV CSV, GNSS, reference),
results out (ldv export), and the Allan deviation read-off (ldv allan)."""

import json
import math

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ldvsig.errors import InputError
from nav import imu_formats as fm
from nav import rotations as rot
from nav.cli import main
from nav.drive import load_drive
from nav.export import kfgins_rows

RNG = np.random.default_rng(7)


def _run(argv):
    with pytest.raises(SystemExit) as e:
        main(argv)
    return e.value.code


def _imu(n=400, rate=100.0):
    t = np.arange(1, n + 1) / rate
    dth = RNG.normal(0, 1e-5, (n, 3))
    dv = np.tile([0.01, -0.02, 9.8], (n, 1)) / rate + RNG.normal(0, 1e-5, (n, 3))
    return t, dth, dv


# --- readers: round trips and frame conversions ------------------------------------------
def test_kfgins_imu_round_trip(tmp_path):
    t, dth, dv = _imu()
    p = fm.write_kfgins_imu(tmp_path / "imu.txt", t, dth, dv)
    # the file is FRD: column 1 (x forward) is our y, column 3 (z down) is our -z
    raw = np.loadtxt(p)
    np.testing.assert_allclose(raw[:, 4:7], np.column_stack([dv[:, 1], dv[:, 0], -dv[:, 2]]),
                               rtol=1e-11)
    log = fm.read_kfgins_imu(p)
    np.testing.assert_allclose(log.t, t, atol=1e-6)
    np.testing.assert_allclose(log.dtheta, dth, rtol=1e-11, atol=1e-20)
    np.testing.assert_allclose(log.dvel, dv, rtol=1e-11)


def test_psins_round_trip_counts_exact(tmp_path):
    t, dth, dv = _imu()
    p = fm.write_psins_imu(tmp_path / "x.imu", t, dth, dv, lat_deg=30.0, lon_deg=114.0,
                           height_m=20.0, att_deg=(1.0, -2.0, 250.0))
    log = fm.read_psins_imu(p)
    np.testing.assert_allclose(log.t, t, atol=1e-9)
    assert log.init["att_deg"] == pytest.approx([1.0, -2.0, 250.0])
    # counts carry their residue: cumulative sums agree to one count
    gq = 0.1 * math.pi / 180 / 3600
    aq = 125e-6 * 9.780327
    assert np.max(np.abs(np.cumsum(log.dtheta - dth, 0))) <= 0.51 * gq
    assert np.max(np.abs(np.cumsum(log.dvel - dv, 0))) <= 0.51 * aq


@pytest.mark.parametrize("frame", ["RFU", "FRD", "FLU"])
def test_csv_imu_rates_units_and_frames(tmp_path, frame):
    t, dth, dv = _imu()
    rate = 100.0
    m = fm.axes_matrix(frame)                       # sensor -> RFU
    w_deg_s = np.degrees(dth * rate) @ m            # RFU -> sensor axes
    f_g = dv * rate / 9.80665 @ m
    p = tmp_path / "imu.csv"
    with open(p, "w") as f:
        f.write("# logger export\ntime,wx,wy,wz,fx,fy,fz,temp\n")
        for k in range(len(t)):
            f.write(",".join(f"{v:.15g}" for v in (t[k], *w_deg_s[k], *f_g[k], 25.0)) + "\n")
    log = fm.read_csv_imu(p, gyro_unit="deg/s", accel_unit="g", frame=frame)
    np.testing.assert_allclose(log.dtheta, dth, rtol=1e-9, atol=1e-18)
    np.testing.assert_allclose(log.dvel, dv, rtol=1e-9)
    # the same with an explicit column map by name and by position
    log2 = fm.read_csv_imu(p, columns="t=time,gx=wx,gy=wy,gz=wz,ax=fx,ay=fy,az=fz",
                           gyro_unit="deg/s", accel_unit="g", frame=frame)
    np.testing.assert_allclose(log2.dvel, dv, rtol=1e-9)
    log3 = fm.read_csv_imu(p, columns="t,gx,gy,gz,ax,ay,az,_", gyro_unit="deg/s",
                           accel_unit="g", frame=frame)
    np.testing.assert_allclose(log3.dtheta, dth, rtol=1e-9, atol=1e-18)


def test_kfgins_nav_attitude_conversion(tmp_path):
    """A KF-GINS row written from spec angles reads back as the same angles (the ZYX
    NED/FRD Euler angles go through the DCM)."""
    att = np.array([[3.0, -5.0, 30.0], [-10.0, 20.0, 300.0], [0.0, 0.0, 90.0]])
    lla = np.array([[30.0, 114.0, 20.0]] * 3)
    vel = np.array([[1.0, 2.0, 0.5]] * 3)
    rows = kfgins_rows(np.arange(3.0) + 1, lla, vel, att, gps_week=2200)
    # level, heading 90 deg: yaw 90, velocity N E D
    assert rows[2, 10] == pytest.approx(90.0) and rows[2, 8:10] == pytest.approx([0, 0])
    np.testing.assert_allclose(rows[0, 5:8], [2.0, 1.0, -0.5])
    p = tmp_path / "ref.nav"
    np.savetxt(p, rows, fmt="%.10f")
    tr = fm.read_kfgins_nav(p)
    np.testing.assert_allclose(tr.att_deg, att, atol=1e-7)
    np.testing.assert_allclose(tr.vel_enu, vel, atol=1e-9)


# --- malformed files: one line naming file, line, column, value; exit 2 -----------------
@pytest.mark.parametrize("fmt_name,text,needle", [
    ("kf-gins", "1.0 0 0 0 0 0 9.8\n2.0 0 0 x 0 0 9.8\n", "line 2, dtheta_z"),
    ("kf-gins", "1.0 0 0 0 0 0 0.098\n1.0 0 0 0 0 0 0.098\n", "time stamps must increase"),
    ("psins", "% h\n0 0 0 0 0 0\n34 108 380 0 10 9.78\n0.1 0.1 0.1 125 125 125\n1 2 3 4 5\n"
              "1 2 3 4 5 6\n", "expected 6 columns"),
    ("psins", "0 0 0 0 0 0\n34 108 380 0 -10 9.78\n0.1 0.1 0.1 125 125 125\n1 2 3 4 5 80\n"
              "1 2 3 4 5 80\n", "interval_ms"),
    ("csv", "t,gx,gy,gz,ax,ay,az\n0.01,0,0,0,0,0,9.8\n0.02,0,0,nan,0,0,9.8\n", "line 3"),
])
def test_malformed_imu_files(tmp_path, capsys, fmt_name, text, needle):
    p = tmp_path / "bad.txt"
    p.write_text(text)
    code = _run(["import", "drive", "--imu", str(p), "--imu-format", fmt_name, "--lat", "30",
                 "--lon", "114", "-o", str(tmp_path / "d.h5")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and str(p) in err and needle in err
    assert not (tmp_path / "d.h5").exists()


_READERS = [fm.read_psins_imu, fm.read_kfgins_imu, fm.read_kfgins_nav, fm.read_gnss_text,
            fm.read_ldv_csv, fm.read_csv_imu]


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=400) | st.text(alphabet="0123456789., -e%#\n\tnaix", max_size=400))
def test_readers_fuzzed(tmp_path, data):
    p = tmp_path / "fuzz.txt"
    if isinstance(data, str):
        p.write_text(data)
    else:
        p.write_bytes(data)
    for reader in _READERS:
        try:
            reader(p)
        except InputError as e:
            assert "\n" not in str(e)


# --- import drive: time bases, LDV CSV, GNSS, truth --------------------------------------
def _write_kfgins_set(tmp_path, n=3000, rate=100.0, t0=456000.0, static=10.0):
    """Stand-still then 1 m/s^2 forward acceleration, heading 60 deg (KF-GINS files)."""
    t = t0 + np.arange(1, n + 1) / rate
    lat = math.radians(30.0)
    c = rot.euler_to_mat_nb(0.0, 0.0, math.radians(60.0))
    g = 9.7936
    a_b = np.where((t - t0) > static, 1.0, 0.0)
    f_b = np.column_stack([np.zeros(n), a_b, np.full(n, g)])
    w_b = np.tile(c.T @ np.array([0, 7.292115e-5 * math.cos(lat), 7.292115e-5 * math.sin(lat)]),
                  (n, 1))
    imu = fm.write_kfgins_imu(tmp_path / "imu.txt", t, w_b / rate, f_b / rate)
    gt = t0 + np.arange(0, n // 100 + 1, 1.0)
    gnss = tmp_path / "gnss.txt"
    np.savetxt(gnss, np.column_stack([gt, np.full(len(gt), 30.0), np.full(len(gt), 114.0),
                                      np.full(len(gt), 20.0), np.full((len(gt), 3), 0.02)]),
               fmt="%.9f")
    return imu, gnss, t


def test_import_kfgins_with_gnss_and_ldv_csv(tmp_path, capsys):
    imu, gnss, t = _write_kfgins_set(tmp_path)
    ldv = tmp_path / "ldv.csv"
    tl = np.arange(0.01, 30.0, 0.02)
    speed = np.where(tl > 10.0, tl - 10.0, 0.0)
    with open(ldv, "w") as f:
        f.write("t,velocity,valid,sigma\n")
        for a, b in zip(tl, speed, strict=True):
            f.write(f"{a:.3f},{b:.5f},{int(b > 0.3)},0.002\n")
    out = tmp_path / "drive.h5"
    # the LDV clock starts at 0: without the offset, no overlap and a clear error
    code = _run(["import", "drive", "--imu", str(imu), "--imu-format", "kf-gins", "--ldv",
                 str(ldv), "--gnss", str(gnss), "--wavelength", "1.55e-6", "--beam-angle",
                 "30", "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "no overlap" in err and "--ldv-time-offset" in err
    assert not out.exists()
    code = _run(["import", "drive", "--imu", str(imu), "--imu-format", "kf-gins", "--ldv",
                 str(ldv), "--gnss", str(gnss), "--wavelength", "1.55e-6", "--beam-angle",
                 "30", "--ldv-time-offset", "456000", "--lever-arm", "0.1,1.2,-0.4",
                 "-o", str(out)])
    assert code == 0
    d = load_drive(out, parts="all")
    assert d.init["lat_deg"] == pytest.approx(30.0)          # first GNSS fix
    assert 8.0 <= d.init["static_s"] <= 10.0                  # detected
    assert d.ldv_track.t[0] == pytest.approx(456000.01)
    assert d.ldv_nominal["beam_angle_deg"] == 30.0
    np.testing.assert_allclose(d.gnss_sigma_m, 0.02)
    with h5py.File(out) as f:
        np.testing.assert_allclose(f["ldv"].attrs["lever_arm_m"], [0.1, 1.2, -0.4])
    # forward acceleration along body y: KF-GINS x (forward) became our y
    assert np.mean(d.dvel[-100:, 1]) * 100 == pytest.approx(1.0, rel=1e-9)


def test_import_psins_navigate_and_export(tmp_path, capsys):
    """The real excerpt: import (stand-still detected as the whole record), navigate (pure
    INS, inertial-frame alignment), export to every format."""
    from pathlib import Path

    src = Path(__file__).parent / "data" / "lasergyro-psins-excerpt.imu"
    drive = tmp_path / "ex.h5"
    assert _run(["import", "drive", "--imu", str(src), "--imu-format", "psins", "-o",
                 str(drive)]) == 0
    out = capsys.readouterr().out
    assert "stand-still 300.0 s (detected)" in out
    nav = tmp_path / "nav.h5"
    assert _run(["navigate", str(drive), "--mode", "ins", "-o", str(nav)]) == 0
    with h5py.File(nav) as f:
        a = f["nav"].attrs
        eul = json.loads(a["alignment_euler_deg"])
        assert eul[2] == pytest.approx(90.6, abs=0.15)
        n = len(f["nav/t"])
    for fmt_name, name in (("csv", "n.csv"), ("kml", "n.kml"), ("geojson", "n.geojson"),
                           ("kf-gins", "n.nav")):
        assert _run(["export", str(nav), "--format", fmt_name, "-o",
                     str(tmp_path / name)]) == 0
    csv = np.loadtxt(tmp_path / "n.csv", delimiter=",", skiprows=1)
    assert csv.shape == (n, 10)
    with h5py.File(nav) as f:
        np.testing.assert_allclose(csv[:, 9], f["nav/att_deg"][:, 2], atol=1e-6)
    gj = json.loads((tmp_path / "n.geojson").read_text())
    assert gj["features"][0]["geometry"]["coordinates"][0][:2] == pytest.approx(
        [108.909664, 34.246048], abs=1e-6)
    kml = (tmp_path / "n.kml").read_text()
    assert "<LineString" in kml and "108.909664" in kml
    kf = np.loadtxt(tmp_path / "n.nav")
    assert kf.shape == (n, 11)
    tr = fm.read_kfgins_nav(tmp_path / "n.nav")
    np.testing.assert_allclose(tr.att_deg[:, 2], csv[:, 9], atol=1e-5)
    assert _run(["export", str(nav), "--format", "csv", "--output-rate", "10", "-o",
                 str(tmp_path / "n10.csv")]) == 0
    assert len(np.loadtxt(tmp_path / "n10.csv", delimiter=",", skiprows=1)) == 10 * (n - 1)


# --- Allan deviation -----------------------------------------------------------------------
def _flicker(n, fs, b, rng):
    """Rate noise with the bias-instability PSD S(f) = B^2 / (2 pi f) (two-sided, IEEE Std
    952 convention), shaped in the frequency domain."""
    f = np.fft.rfftfreq(n, 1 / fs)
    spec = np.zeros(len(f))
    spec[1:] = np.sqrt(b**2 / (2 * np.pi * f[1:]))
    x = (rng.normal(size=len(f)) + 1j * rng.normal(size=len(f))) * spec
    # two-sided PSD S: variance per bin = S * fs * n / 2 for each of re, im
    return np.fft.irfft(x * np.sqrt(fs * n / 2), n)


def test_allan_recovers_white_noise_and_bias_instability():
    from nav.allan import allan_imu

    rng = np.random.default_rng(3)
    fs, n = 100.0, 2**19                       # 87 min
    arw = 0.02 * math.pi / 180 / 60            # 0.02 deg/sqrt(h) in rad/sqrt(s)
    bi = 0.5 * math.pi / 180 / 3600            # 0.5 deg/h in rad/s
    vrw = 0.02 / 60                            # 0.02 m/s/sqrt(h)
    w = rng.normal(0, arw * math.sqrt(fs), (n, 3)) + np.column_stack(
        [_flicker(n, fs, bi, rng) for _ in range(3)])
    f = rng.normal(0, vrw * math.sqrt(fs), (n, 3)) + [0, 0, 9.8]
    t = np.arange(1, n + 1) / fs
    r = allan_imu(t, w / fs, f / fs)
    for ax in "xyz":
        g = r["terms"][f"gyro_{ax}"]
        assert g["arw_deg_rt_h"] == pytest.approx(0.02, rel=0.1)
        assert g["bias_instability_deg_h"] == pytest.approx(0.5, rel=0.25)
        assert g["floor_seen"]
        assert r["terms"][f"accel_{ax}"]["vrw_mps_rt_h"] == pytest.approx(0.02, rel=0.1)


def test_allan_ldv_track(tmp_path):
    """White velocity noise of a track: sigma(tau) sqrt(tau) = sigma_frame / sqrt(rate)."""
    from ldvsig.track import Track, save_track
    from nav.allan import allan_file

    rng = np.random.default_rng(5)
    rate, n, sig = 50.0, 50 * 1200, 0.004
    t = np.arange(n) / rate
    v = 12.0 + rng.normal(0, sig, n)
    valid = rng.random(n) > 0.02
    save_track(tmp_path / "trk.h5", Track(t=t, velocity_mps=v, valid=valid, rate_hz=rate,
                                           wavelength_m=1.55e-6, beam_angle_deg=80.0))
    rep = allan_file(tmp_path / "trk.h5", tmp_path / "out")
    w = rep["terms"]["ldv_velocity"]["white_mps_rt_s"]
    assert w == pytest.approx(sig / math.sqrt(rate), rel=0.1)
    assert (tmp_path / "out" / "allan.png").stat().st_size > 10000
    doc = json.loads((tmp_path / "out" / "allan.json").read_text())
    assert doc["terms"]["ldv_velocity"]["valid_fraction"] == pytest.approx(0.98, abs=0.01)


def test_csv_logger_round_trip_navigates_like_the_original(tmp_path):
    """A simulated drive written as a logger's CSV (ms, deg/s, g, FRD) and an LDV CSV,
    imported, navigates like the original drive (the README example)."""
    from nav.drive import write_drive
    from nav.navigate import NavOptions, navigate
    from nav.sim.drive import simulate_drive

    d = simulate_drive("short", seed=2, duration_s=100.0)
    write_drive(tmp_path / "sim.h5", d)
    m = fm.axes_matrix("FRD")
    dt = d.imu_dt
    w = np.degrees(d.dtheta / dt[:, None]) @ m
    f = d.dvel / dt[:, None] / 9.80665 @ m
    with open(tmp_path / "imu.csv", "w") as fh:
        fh.write("time_ms,gyro_x,gyro_y,gyro_z,acc_x,acc_y,acc_z\n")
        np.savetxt(fh, np.column_stack([d.imu_t * 1e3, w, f]), fmt="%.17g", delimiter=",")
    tr = d.ldv_track
    with open(tmp_path / "ldv.csv", "w") as fh:
        fh.write("t,velocity,valid,sigma\n")
        for a, b, c, s in zip(tr.t, tr.velocity_mps, tr.valid, tr.velocity_sigma_mps,
                              strict=True):
            fh.write(f"{a:.6f},{b:.17g},{int(c)},{s:.17g}\n")
    out = tmp_path / "mine.h5"
    init = d.init
    assert _run(["import", "drive", "--imu", str(tmp_path / "imu.csv"), "--imu-format", "csv",
                 "--imu-columns", "t,gx,gy,gz,ax,ay,az", "--time-scale", "0.001",
                 "--gyro-unit", "deg/s", "--accel-unit", "g", "--imu-frame", "FRD",
                 "--ldv", str(tmp_path / "ldv.csv"),
                 "--wavelength", repr(d.ldv_nominal["wavelength_m"]),
                 "--beam-angle", repr(d.ldv_nominal["beam_angle_deg"]),
                 "--lat", repr(init["lat_deg"]), "--lon", repr(init["lon_deg"]),
                 "--height", repr(init["height_m"]), "-o", str(out)]) == 0
    mine = load_drive(out)
    assert mine.static_s == pytest.approx(init["static_s"], abs=1.0)
    np.testing.assert_allclose(mine.dvel, d.dvel, rtol=1e-10, atol=1e-12)   # ms time stamps
    o = NavOptions(mode="ins+ldv")
    a = navigate(load_drive(tmp_path / "sim.h5"), options=o).result
    b = navigate(mine, options=o).result
    from nav.earth import enu_offset_m

    err = np.linalg.norm(enu_offset_m(a.lla_deg[-1], b.lla_deg[-1])[:2])
    assert err < 1e-3


@pytest.mark.parametrize("ncol", [4, 5, 7, 13])
def test_gnss_layouts(tmp_path, ncol):
    rows = []
    for k in range(3):
        base = [456000.0 + k, 30.0 + 1e-6 * k, 114.0, 20.0]
        if ncol == 5:
            base += [0.5]
        elif ncol == 7:
            base += [0.3, 0.4, 0.9]
        elif ncol == 13:
            base += [0.1, 0.2, 0.0, 0.3, 0.4, 0.9, 0.01, 0.01, 0.02]
        rows.append(base)
    p = tmp_path / "g.txt"
    np.savetxt(p, rows, fmt="%.9f")
    g = fm.read_gnss_text(p)
    np.testing.assert_allclose(g.lla[:, 0], [30.0, 30.000001, 30.000002])
    want = {4: None, 5: 0.5, 7: math.sqrt((0.3**2 + 0.4**2) / 2),
            13: math.sqrt((0.3**2 + 0.4**2) / 2)}[ncol]
    if want is None:
        assert g.sigma_m is None
    else:
        np.testing.assert_allclose(g.sigma_m, want)


# --- full-rate output ------------------------------------------------------------------------
def _errors(t, lla, vel, att, truth):
    """Horizontal position (m), speed (m/s) and |attitude| (deg) errors at the truth epochs."""
    from nav import earth

    tt, tl, tv, ta = truth
    k = np.searchsorted(tt, t - 1e-7)
    assert np.all(np.abs(tt[k] - t) < 1e-6)            # truth at every output epoch
    rm, rn = earth.radii(np.radians(tl[k, 0]))
    dn = np.radians(lla[:, 0] - tl[k, 0]) * rm
    de = np.radians(lla[:, 1] - tl[k, 1]) * rn * np.cos(np.radians(tl[k, 0]))
    da = att - ta[k]
    da[:, 2] = (da[:, 2] + 180.0) % 360.0 - 180.0
    return np.hypot(dn, de), np.linalg.norm(vel - tv[k], axis=1), np.abs(da)


def test_full_rate_export_agrees_with_truth_at_every_imu_epoch(tmp_path):
    """``--output-rate imu`` on a simulated drive with body motion (truth at the IMU rate):
    one row per IMU epoch, the stored rows unchanged at theirs, and between them errors no
    larger than those of the neighbouring stored rows (the strapdown from each corrected
    row); linear interpolation of the 1 Hz rows is several times worse."""
    from nav.export import resample_nav
    from nav.result import load_nav

    drive = tmp_path / "sim.h5"
    nav = tmp_path / "nav.h5"
    assert _run(["simulate", "drive", "--scenario", "short", "--duration", "90", "--seed",
                 "2", "--truth-rate", "200", "--vehicle", "real", "-o", str(drive),
                 "-q"]) == 0
    assert _run(["navigate", str(drive), "-o", str(nav), "-q"]) == 0
    assert _run(["export", str(nav), "--format", "csv", "--output-rate", "imu", "-o",
                 str(tmp_path / "full.csv"), "-q"]) == 0
    d = np.loadtxt(tmp_path / "full.csv", delimiter=",", skiprows=1)
    res = load_nav(nav)
    with h5py.File(drive) as f:
        imu_t = f["imu/t"][()]
        truth = tuple(f[f"truth/{k}"][()] for k in ("t", "lla", "vel_enu", "att_deg"))
    in_span = imu_t[(imu_t >= res.t[0] - 1e-9) & (imu_t <= res.t[-1] + 1e-9)]
    np.testing.assert_allclose(d[:, 0], in_span, atol=1e-6)      # every IMU epoch
    at = np.searchsorted(d[:, 0], res.t - 1e-7)
    np.testing.assert_allclose(d[at, 1:3], res.lla_deg[:, :2], atol=1e-9)
    np.testing.assert_allclose(d[at, 4:7], res.vel_enu, atol=1e-5)
    full = _errors(d[:, 0], d[:, 1:4], d[:, 4:7], d[:, 7:10], truth)
    rows = _errors(res.t, res.lla_deg, res.vel_enu, res.att_deg, truth)
    k = np.clip(np.searchsorted(res.t, d[:, 0], side="right") - 1, 0, len(res.t) - 2)
    for e_full, e_rows, tol in zip(full, rows, (0.03, 0.004, 0.01), strict=True):
        bound = np.maximum(e_rows[k], e_rows[k + 1])
        assert np.all(e_full <= bound + tol)
    assert full[1].max() < 1.1 * rows[1].max() and full[0].max() < 1.1 * rows[0].max()
    ri = resample_nav(res.t, res.lla_deg, res.vel_enu, res.att_deg, 200.0)
    interp = _errors(*ri, truth)
    assert interp[1].max() > 3 * full[1].max()          # speed between the rows
    assert interp[2][:, 2].max() > 3 * full[2][:, 2].max()   # heading between the rows
    # a rate in Hz samples that full-rate solution on its grid
    assert _run(["export", str(nav), "--format", "csv", "--output-rate", "40", "-o",
                 str(tmp_path / "r40.csv"), "-q"]) == 0
    r40 = np.loadtxt(tmp_path / "r40.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(r40[:, 4:7], d[::5, 4:7][:len(r40)], atol=2e-5)


def test_full_rate_export_needs_the_drive(tmp_path, capsys):
    """Without the drive, ``--output-rate imu`` is one line and exit 2."""
    from nav.result import NavResult, save_nav

    t = np.arange(5.0)
    save_nav(tmp_path / "n.h5", NavResult(t=t, lla_deg=np.tile([30.0, 110.0, 5.0], (5, 1)),
                                          vel_enu=np.zeros((5, 3)),
                                          att_deg=np.tile([0.0, 0.0, 10.0], (5, 1))))
    assert _run(["export", str(tmp_path / "n.h5"), "--format", "csv", "--output-rate", "imu",
                 "-o", str(tmp_path / "x.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs the drive" in err[0]
    assert not (tmp_path / "x.csv").exists()


def test_export_to_a_pipe_closed_early(tmp_path):
    """``ldv export NAV -o - | head``: the CSV on stdout (same bytes as the file), and a
    reader that goes away ends the command quietly with 141, no traceback."""
    import subprocess
    import sys

    from nav.result import NavResult, save_nav

    n = 20000
    t = np.arange(n) * 0.01
    save_nav(tmp_path / "n.h5", NavResult(t=t, lla_deg=np.tile([30.0, 110.0, 5.0], (n, 1)),
                                          vel_enu=np.zeros((n, 3)),
                                          att_deg=np.tile([0.0, 0.0, 10.0], (n, 1))))
    ldv = [sys.executable, "-c", "import nav.cli; nav.cli.main()", "export",
           str(tmp_path / "n.h5"), "--format", "csv", "-o"]
    whole = subprocess.run(ldv + ["-"], capture_output=True, timeout=120)
    assert whole.returncode == 0, whole.stderr
    assert _run(["export", str(tmp_path / "n.h5"), "--format", "csv", "-o",
                 str(tmp_path / "n.csv"), "-q"]) == 0
    assert whole.stdout == (tmp_path / "n.csv").read_bytes()
    assert whole.stderr.decode().strip() == f"{n} rows -> standard output"
    p = subprocess.Popen(ldv + ["-"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert p.stdout.readline().startswith(b"t_s,lat_deg")
    p.stdout.close()                                      # as head does
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 141
    assert "Traceback" not in err and "Exception ignored" not in err and \
        "Broken pipe" not in err, err


def test_full_rate_from_true_rows_of_an_ideal_imu_is_the_truth(tmp_path):
    """:func:`nav.export.full_rate_nav` alone: rows that are the truth at 1 Hz (some off the
    IMU epochs, zero biases) and an ideal IMU give the truth at every IMU epoch (the
    strapdown's own error over 1 s: 4 um, 11 um/s, 5e-5 deg), on a drive with body
    motion."""
    from nav.export import full_rate_nav
    from nav.result import NavResult

    drive = tmp_path / "ideal.h5"
    assert _run(["simulate", "drive", "--scenario", "short", "--duration", "80", "--imu",
                 "ideal", "--truth-rate", "400", "--vehicle", "real", "--seed", "4", "-o",
                 str(drive), "-q"]) == 0
    with h5py.File(drive) as f:
        imu_t, dth, dv = f["imu/t"][()], f["imu/dtheta"][()], f["imu/dvel"][()]
        truth = tuple(f[f"truth/{k}"][()] for k in ("t", "lla", "vel_enu", "att_deg"))
    tt = truth[0]
    pick = np.searchsorted(tt, np.arange(1.0, 79.0, 1.0) - 1e-9)
    pick[1::2] += 1                  # every other row half a sample late (truth at 400 Hz)
    rows = NavResult(t=tt[pick], lla_deg=truth[1][pick], vel_enu=truth[2][pick],
                     att_deg=truth[3][pick])
    dts = np.diff(imu_t, prepend=2 * imu_t[0] - imu_t[1])
    t, lla, vel, att = full_rate_nav(rows, imu_t, dth, dv, dts)
    span = imu_t[(imu_t >= rows.t[0] - 1e-9) & (imu_t <= rows.t[-1] + 1e-9)]
    np.testing.assert_allclose(t, np.union1d(np.round(span, 9), np.round(rows.t, 9)),
                               atol=1e-9)           # every IMU epoch, and the rows' own
    dp, dvv, da = _errors(t, lla, vel, att, truth)
    assert dp.max() < 1e-4 and dvv.max() < 1e-4 and da.max() < 2e-4     # m, m/s, deg


def test_allan_reads_a_psins_file_by_its_suffix_and_refuses_unknown_text(tmp_path):
    from pathlib import Path

    """``ldv allan rec.imu`` reads PSINS without --imu-format (it said "not a readable HDF5
    file"); another text log gets one line asking for --imu-format."""
    from nav.allan import allan_file

    src = Path(__file__).parent / "data" / "lasergyro-psins-excerpt.imu"
    lines = src.read_text().splitlines()
    short = tmp_path / "rec.imu"
    short.write_text("\n".join(lines[:3000]) + "\n")        # ~30 s of the record
    rep = allan_file(short, tmp_path / "out")
    assert rep["terms"]["gyro_z"]["arw_deg_rt_h"] > 0
    assert json.loads((tmp_path / "out" / "allan.json").read_text())["imu_rate_hz"] == \
        pytest.approx(100.0)
    txt = tmp_path / "rec.txt"
    txt.write_text(short.read_text())
    with pytest.raises(InputError, match=r"rec\.txt.*--imu-format"):
        allan_file(txt, tmp_path / "out2")
    assert not (tmp_path / "out2").exists()
