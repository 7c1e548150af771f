"""End to end from raw ADC captures: ``ldv simulate drive --raw`` -> ``ldv navigate``.

One short raw drive (nav.demo.quick_trajectory: 30 s stand-still, 28 s of driving up
to 8 m/s with a turn and a stop; 0.5 MS/s at theta = 89 deg, 20 s capture files) is
simulated once per module; the tests check its layout, that navigating it equals
``ldv process`` followed by navigation on the track (identical numbers), the errors
against the truth, and the bad-input cases.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from ldvsig.capture import write_capture
from ldvsig.errors import InputError
from ldvsig.pipeline import ProcessConfig
from ldvsig.track import load_track
from nav.demo import quick_trajectory
from nav.drive import load_drive
from nav.navigate import NavOptions, navigate
from nav.raw_ldv import process_config_for, track_from_captures, with_track
from nav.sim.drive import ldv_speed_profile
from nav.sim.raw import (
    alias_speed_mps,
    auto_sample_rate,
    capture_folder,
    dropout_intervals,
    simulate_raw_drive,
)

FS = 5e5
THETA = 89.0
SCALE_ERROR = 0.002


def _run(argv):
    from nav.cli import main

    with pytest.raises(SystemExit) as e:
        main(argv)
    return e.value.code


@pytest.fixture(scope="module")
def raw(tmp_path_factory):
    folder = tmp_path_factory.mktemp("raw")
    path = folder / "drive.h5"
    drive = simulate_raw_drive(path, scenario=quick_trajectory(), sample_rate_hz=FS,
                               beam_angle_deg=THETA, capture_s=20.0, seed=7,
                               ldv_scale_error=SCALE_ERROR, ldv_dropout_rate_hz=0.12,
                               ldv_dropout_mean_s=0.6)
    return drive


@pytest.fixture(scope="module")
def raw_track(raw):
    return track_from_captures(raw)


def _frame_truth(track, drive):
    traj = quick_trajectory(start=(drive.init["lat_deg"], drive.init["lon_deg"],
                                   drive.init["height_m"]))
    x, w = np.polynomial.legendre.leggauss(8)
    dt = 1.0 / track.rate_hz
    nodes = (track.t - 0.5 * dt)[:, None] + 0.5 * dt * (1.0 + x[None, :])
    return ldv_speed_profile(traj, nodes, scale_error=SCALE_ERROR) @ (0.5 * w)


# --- sample rate choice ----------------------------------------------------------------------
def test_alias_speed_and_auto_rate():
    # f_D = 2 v cos(theta) / lambda: the line edge (1 + 3 * 0.005) f_D reaches fs / 2 at v
    v = alias_speed_mps(10e6, wavelength_m=1.55e-6, beam_angle_deg=80.0)
    f_edge = 2 * v * math.cos(math.radians(80.0)) / 1.55e-6 * 1.015
    assert f_edge == pytest.approx(5e6, rel=1e-12)
    assert v == pytest.approx(21.98, abs=0.01)
    # short/city (15 m/s): 10 MS/s; paper (27 m/s): 15 MS/s; 40 m/s: 20 MS/s
    assert auto_sample_rate(15.03, wavelength_m=1.55e-6, beam_angle_deg=80.0) == 10e6
    assert auto_sample_rate(27.05, wavelength_m=1.55e-6, beam_angle_deg=80.0) == 15e6
    assert auto_sample_rate(39.0, wavelength_m=1.55e-6, beam_angle_deg=80.0) == 20e6
    with pytest.raises(InputError, match="beam"):
        auto_sample_rate(60.0, wavelength_m=1.55e-6, beam_angle_deg=80.0)


# --- the raw drive ---------------------------------------------------------------------------
def test_raw_drive_layout(raw):
    path = raw.path
    caps = raw.ldv_captures
    assert raw.ldv_track is None
    assert [round(c.start_time_s, 9) for c in caps] == [0.0, 20.0, 40.0]
    assert sum(c.n_samples for c in caps) == round(FS * raw.attrs["duration_s"])
    assert all(c.sample_rate_hz == FS and c.dtype == "int16" and c.beam_angle_deg == THETA
               for c in caps)
    with h5py.File(path, "r") as f:
        g = f["/ldv/captures"]
        links = [g.get(n, getlink=True) for n in sorted(g)]
        assert all(isinstance(ln, h5py.ExternalLink) for ln in links)
        # relative links into the capture folder: the pair can be moved together
        assert [ln.filename for ln in links] == [f"drive.ldv/capture_{i:03d}.h5"
                                                 for i in range(3)]
        assert f["/ldv"].attrs["beam_angle_deg"] == THETA
        assert f["/truth"].attrs["ldv_scale_error"] == SCALE_ERROR
        assert "/truth" in f and "/gnss" in f and "/imu" in f
    assert capture_folder(path).is_dir()
    # the capture's own truth: the LDV saw (1 + e) times the vehicle speed along its axis
    with h5py.File(caps[1].path, "r") as f:
        t, v = f["/truth/t"][()], f["/truth/speed_mps"][()]
    traj = quick_trajectory()
    np.testing.assert_allclose(v, ldv_speed_profile(traj, t, scale_error=SCALE_ERROR),
                               atol=1e-6)


def test_moved_drive_keeps_its_captures(raw, tmp_path):
    dst = tmp_path / "moved"
    shutil.copytree(Path(raw.path).parent, dst)
    d = load_drive(dst / "drive.h5")
    assert [c.path for c in d.ldv_captures] == [str(dst / "drive.ldv" / f"capture_{i:03d}.h5")
                                                for i in range(3)]


# --- the processed track against the truth ---------------------------------------------------
def test_raw_track_against_truth(raw, raw_track):
    tr = raw_track
    v_true = _frame_truth(tr, raw)
    moving = v_true > 1.0
    assert tr.rate_hz == 50.0 and len(tr) == round(50 * raw.attrs["duration_s"])
    # stand-still: no Doppler line, no valid frame
    assert not np.any(tr.valid[v_true == 0.0])
    # dropouts of the drive's LDV: no valid frame inside one
    truth_attrs = load_drive(raw.path, parts=("truth",)).truth_attrs
    drops = np.asarray(truth_attrs["ldv_dropout_intervals"]).reshape(-1, 2)
    inside = np.zeros(len(tr), bool)
    for a, b in drops:
        inside |= (tr.t - 0.01 >= a) & (tr.t + 0.01 <= b)
    assert np.any(inside & moving), "the seed must put a dropout into the drive"
    assert not np.any(tr.valid & inside)
    # elsewhere while moving almost every frame is valid
    ok = moving & ~inside
    assert tr.valid[ok].mean() > 0.97
    # speckle-limited accuracy (~0.05 % at these settings) and honest sigmas
    sel = tr.valid & moving
    rel = (tr.velocity_mps[sel] - v_true[sel]) / v_true[sel]
    assert np.sqrt(np.mean(rel ** 2)) < 2e-3
    z = (tr.velocity_mps[sel] - v_true[sel]) / tr.velocity_sigma_mps[sel]
    assert 0.6 < np.sqrt(np.mean(z ** 2)) < 1.6
    for name in ("snr_db", "width_hz", "velocity_sigma_mps"):
        assert np.all(np.isfinite(getattr(tr, name)[tr.valid]))


def test_dropout_intervals_from_a_track():
    from ldvsig.track import Track

    t = (np.arange(20) + 0.5) * 0.02
    valid = np.ones(20, bool)
    valid[:3] = False          # stand-still
    valid[8:11] = False        # dropout while moving
    speed = np.where(np.arange(20) < 3, 0.0, 5.0)
    tr = Track(t=t, velocity_mps=np.where(valid, speed, np.nan), valid=valid, rate_hz=50.0,
               wavelength_m=1.55e-6, beam_angle_deg=80.0)
    np.testing.assert_allclose(dropout_intervals(tr, speed), [[0.16, 0.22]])


# --- raw navigate == process then navigate -----------------------------------------------------
def test_process_config_matches_ldv_process_cli(raw, raw_track, tmp_path):
    cfg = process_config_for(raw.ldv_captures)
    v = alias_speed_mps(FS, wavelength_m=1.55e-6, beam_angle_deg=THETA)
    assert cfg.max_speed_mps == math.floor(10 * v) / 10
    assert cfg.min_speed_mps == ProcessConfig().min_speed_mps
    out = tmp_path / "track.h5"
    assert _run(["process", raw.path, "-o", str(out)]) == 0     # the plain command
    tr = load_track(out)
    for name in ("t", "velocity_mps", "valid", "f_doppler_hz", "snr_db", "width_hz",
                 "velocity_sigma_mps"):
        np.testing.assert_array_equal(getattr(tr, name), getattr(raw_track, name), name)


def test_navigate_raw_equals_process_then_navigate(raw, tmp_path):
    out = tmp_path / "track.h5"
    assert _run(["process", raw.path, "-o", str(out)]) == 0
    opts = NavOptions(mode="ins+ldv")
    direct = navigate(load_drive(raw.path), options=opts).result     # processes the captures
    via_track = navigate(with_track(load_drive(raw.path), load_track(out)), options=opts).result
    for name in ("t", "lla_deg", "vel_enu", "att_deg", "gyro_bias_radps", "accel_bias_mps2",
                 "ldv_scale_error", "ldv_scale_error_sigma", "ldv_mount_yaw_rad",
                 "ldv_mount_yaw_rad_sigma"):
        np.testing.assert_array_equal(getattr(direct, name), getattr(via_track, name), name)


def test_navigate_cli_on_raw_drive(raw, tmp_path):
    from nav.report import load_reference, nav_errors
    from nav.result import load_nav

    out_ldv, out_ins = tmp_path / "ldv.h5", tmp_path / "ins.h5"
    assert _run(["navigate", raw.path, "--mode", "ins+ldv", "-o", str(out_ldv)]) == 0
    assert _run(["navigate", raw.path, "--mode", "ins", "-o", str(out_ins)]) == 0
    ref = load_reference(raw.path)
    err_ldv = nav_errors(load_nav(out_ldv), ref).horizontal_m
    err_ins = nav_errors(load_nav(out_ins), ref).horizontal_m
    # 160 m driven after a 30 s alignment: on so short a drive the filter's error is set by
    # the start of motion (0.9 to 2.5 m on track-level twins of this drive); 2 % of distance
    assert err_ldv.max() < 3.2
    assert np.all(np.isfinite(err_ins))


# --- bad input -------------------------------------------------------------------------------
def _drive_with_links(raw, folder, targets):
    """A copy of the raw drive's file whose /ldv/captures link to ``targets``."""
    folder.mkdir(parents=True, exist_ok=True)
    dst = folder / "drive.h5"
    shutil.copyfile(raw.path, dst)
    with h5py.File(dst, "a") as f:
        del f["/ldv/captures"]
        g = f.create_group("/ldv/captures")
        for i, t in enumerate(targets):
            g[f"c{i}"] = h5py.ExternalLink(str(t), "/capture")
    return dst


def _capture(path, *, fs, t0, seconds=0.1):
    rng = np.random.default_rng(0)
    adc = (rng.standard_normal(int(fs * seconds)) * 1000).astype(np.int16)
    write_capture(path, adc, sample_rate_hz=fs, start_time_s=t0, wavelength_m=1.55e-6,
                  beam_angle_deg=THETA, volts_per_count=1 / 32768)
    return path


def test_capture_outside_imu_span(raw, tmp_path):
    cap = _capture(tmp_path / "late.h5", fs=FS, t0=1000.0)
    dst = _drive_with_links(raw, tmp_path / "d", [raw.ldv_captures[0].path, cap])
    with pytest.raises(InputError, match="outside the IMU record") as e:
        track_from_captures(load_drive(dst))
    assert "/ldv/captures/c1" in str(e.value)
    out = tmp_path / "nav.h5"
    assert _run(["navigate", str(dst), "-o", str(out)]) == 2
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d", "late.h5"]


def test_missing_linked_file(raw, tmp_path):
    dst = _drive_with_links(raw, tmp_path / "d", [tmp_path / "gone.h5"])
    with pytest.raises(InputError, match="missing file"):
        load_drive(dst)
    out = tmp_path / "nav.h5"
    assert _run(["navigate", str(dst), "-o", str(out)]) == 2
    assert not out.exists()


def test_mixed_sample_rates(raw, tmp_path):
    cap = _capture(tmp_path / "fast.h5", fs=2 * FS, t0=60.0)
    dst = _drive_with_links(raw, tmp_path / "d", [raw.ldv_captures[0].path, cap])
    with pytest.raises(InputError, match="mixed sample rates"):
        load_drive(dst)
    out = tmp_path / "nav.h5"
    assert _run(["navigate", str(dst), "-o", str(out)]) == 2
    assert not out.exists()


def test_raw_synthesis_failure_leaves_nothing(tmp_path):
    # 1 MS/s at 80 deg cannot sample the 8 m/s Doppler line (1.8 MHz): aliasing
    path = tmp_path / "drive.h5"
    with pytest.raises(InputError, match="sample rate too low"):
        simulate_raw_drive(path, scenario=quick_trajectory(), sample_rate_hz=1e6,
                           beam_angle_deg=80.0, capture_s=20.0)
    assert list(tmp_path.iterdir()) == []


def test_parallel_capture_writing_is_identical(tmp_path):
    from nav.sim.raw import LdvSpeed, _Shifted, write_raw_captures

    kw = dict(duration_s=2.0, sample_rate_hz=FS, wavelength_m=1.55e-6, beam_angle_deg=THETA,
              capture_s=1.0, dropouts=[(0.5, 0.7), (0.9, 1.2)], seed=3)
    # 32 s into the trajectory: accelerating (it stands still for the first 30 s)
    speed = _Shifted(LdvSpeed(quick_trajectory(), SCALE_ERROR), 32.0)
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    one = write_raw_captures(tmp_path / "a", speed, workers=1, **kw)
    two = write_raw_captures(tmp_path / "b", speed, workers=2, **kw)
    assert [n for n, _ in one] == [n for n, _ in two] == ["capture_000", "capture_001"]
    for (_, a), (_, b) in zip(one, two, strict=True):
        with h5py.File(a.path) as fa, h5py.File(b.path) as fb:
            np.testing.assert_array_equal(fa["/capture/adc"][()], fb["/capture/adc"][()])
            assert fa["/truth/dropout"][()].any()
            assert fa["/truth/speed_mps"][()].min() > 0.5


def test_simulate_drive_raw_cli(tmp_path, capsys):
    out = tmp_path / "d.h5"
    assert _run(["simulate", "drive", "--scenario", "short", "--duration", "62", "--raw", "5e5",
                 "--beam-angle-deg", "89", "-o", str(out)]) == 0
    d = load_drive(out)
    assert d.ldv_track is None and len(d.ldv_captures) == 3
    assert [c.start_time_s for c in d.ldv_captures] == [0.0, 30.0, 60.0]
    assert d.ldv_captures[-1].n_samples == 2 * 500_000
    assert d.ldv_nominal["beam_angle_deg"] == 89.0
    capsys.readouterr()
    # bad input: one line, nothing written
    for bad, msg in ((["--raw", "fast"], "sample rate in Hz"),
                     (["--raw", "1e6"], "sample rate too low")):   # 80 deg: aliases
        target = tmp_path / "bad" / "d.h5"
        assert _run(["simulate", "drive", "--scenario", "short", "-o", str(target), *bad]) == 2
        err = capsys.readouterr().err
        assert msg in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
        assert not (tmp_path / "bad").exists() or list((tmp_path / "bad").iterdir()) == []
