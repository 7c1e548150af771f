"""`ldv simulate bench` and `ldv calibrate bench` end to end, and their bad-input behaviour."""

import json

import h5py
import numpy as np
import pytest

import calib.cli
import ldvsig.cli
import nav.cli
from ldvsig.ldv_params import load_calibration


def ldv(*argv):
    return ldvsig.cli.run(list(map(str, argv)),
                          [ldvsig.cli.register, calib.cli.register, nav.cli.register])


def test_simulate_and_calibrate_track_session(tmp_path, capsys):
    s = tmp_path / "s.h5"
    assert ldv("simulate", "bench", "-o", s, "--profile", "ramp", "--scale-error", "-0.0015",
               "--dropouts", "0.05", "--outliers", "0.01", "--delay", "0.08",
               "--seed", 4) == 0
    with h5py.File(s) as f:
        assert f["truth"].attrs["scale_error"] == -0.0015
        assert set(f["bench"]) == {"t", "reference_mps"}
        assert "velocity_mps" in f["ldv"]
        n_valid = int(f["truth"].attrs["n_valid"])
    out = tmp_path / "cal.json"
    figs = tmp_path / "figs"
    assert ldv("calibrate", "bench", s, "-o", out, "--plot", figs, "--bootstrap", 50) == 0
    text = capsys.readouterr().out
    assert "scale error" in text and "sigma" in text
    d = json.loads(out.read_text())
    for key in ("scale_factor_mps_per_hz", "scale_factor_sigma", "scale_error",
                "scale_error_sigma", "method", "source", "wavelength_m", "beam_angle_deg",
                "warnings"):
        assert key in d
    assert "time_offset_s" in d["details"]
    cal = load_calibration(out)
    lim = 0.001 / np.sqrt(n_valid)
    assert abs(cal.scale_error + 0.0015) < 3 * lim
    assert abs(cal.extra["time_offset_s"] - 0.08) < 1e-3
    assert sorted(p.name for p in figs.iterdir()) == [
        "bench_reference.png", "bench_residuals_speed.png", "bench_residuals_time.png"]


def test_raw_session_through_the_pipeline(tmp_path):
    s = tmp_path / "raw.h5"
    assert ldv("simulate", "bench", "--raw", "-o", s, "--duration", 6, "--seed", 2) == 0
    with h5py.File(s) as f:
        assert "captures" in f["ldv"]
    out = tmp_path / "cal.json"
    assert ldv("calibrate", "bench", s, "-o", out, "--bootstrap", 0) == 0
    cal = load_calibration(out)
    assert abs(cal.scale_error - 0.002) < 4 * cal.sigmas["scale_error"]
    assert cal.sigmas["scale_error"] < 1e-4
    assert abs(cal.extra["time_offset_s"] - 0.05) < 2e-3


def _session(tmp_path, name, *, ref_t=None, ref_v=None, valid=None, drop=None):
    src = tmp_path / "base.h5"
    if not src.exists():
        assert ldv("simulate", "bench", "-o", src, "--duration", 12) == 0
    dst = tmp_path / name
    with h5py.File(src) as f, h5py.File(dst, "w") as g:
        for key in ("bench", "ldv", "truth"):
            f.copy(key, g)
        if ref_t is not None:
            del g["bench/t"]
            g["bench/t"] = ref_t(f["bench/t"][()])
        if ref_v is not None:
            del g["bench/reference_mps"]
            g["bench/reference_mps"] = ref_v(f["bench/reference_mps"][()])
        if valid is not None:
            del g["ldv/valid"]
            g["ldv/valid"] = valid(f["ldv/valid"][()])
        if drop is not None:
            del g[drop]
    return dst


@pytest.mark.parametrize("case,kw,words", [
    ("no_overlap", {"ref_t": lambda t: t + 1000.0}, ["no overlap", "/bench/t"]),
    ("constant", {"ref_v": lambda v: np.full_like(v, 4.0)}, ["constant", "unobservable"]),
    ("no_valid", {"valid": lambda v: np.zeros_like(v)}, ["no valid LDV frames", "/ldv/valid"]),
    ("missing_ref", {"drop": "bench/reference_mps"}, ["missing", "/bench/reference_mps"]),
    ("missing_ldv", {"drop": "ldv"}, ["missing", "/ldv"]),
    ("nan_ref", {"ref_v": lambda v: np.where(np.arange(v.size) == 7, np.nan, v)},
     ["finite", "/bench/reference_mps"]),
])
def test_bad_sessions_exit_2_one_line_nothing_written(tmp_path, capsys, case, kw, words):
    s = _session(tmp_path, case + ".h5", **kw)
    capsys.readouterr()
    out = tmp_path / "cal.json"
    assert ldv("calibrate", "bench", s, "-o", out, "--plot", tmp_path / "figs") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ldv: error: ")
    assert str(s) in err[0]
    for w in words:
        assert w in err[0]
    assert not out.exists()
    assert not (tmp_path / "figs").exists()


def test_constant_speed_offset_inseparable(tmp_path, capsys):
    s = _session(tmp_path, "c.h5", ref_v=lambda v: np.full_like(v, 4.0))
    out = tmp_path / "cal.json"
    assert ldv("calibrate", "bench", s, "-o", out, "--time-offset", 0,
               "--frequency-offset") == 2
    assert "inseparable" in capsys.readouterr().err
    assert not out.exists()


def test_bad_arguments(tmp_path, capsys):
    assert ldv("calibrate", "bench", tmp_path / "none.h5", "-o", tmp_path / "c.json") == 2
    assert "no such file" in capsys.readouterr().err
    assert ldv("simulate", "bench", "-o", tmp_path / "x.h5", "--dropouts", -0.1) == 2
    assert "--dropouts" in capsys.readouterr().err
    assert not (tmp_path / "x.h5").exists()
    s = _session(tmp_path, "ok.h5")
    assert ldv("calibrate", "bench", s, "-o", tmp_path / "c.json", "--time-offset", "soon") == 2
    assert "--time-offset" in capsys.readouterr().err
