"""The calibration JSON is validated; geometry must match the data; one calibrated marker."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from calib.bench import apply_calibration
from ldvsig.errors import InputError
from ldvsig.ldv_params import (
    Calibration,
    applied_calibration,
    assess_calibration,
    check_calibration_geometry,
    load_calibration,
    nominal_scale_factor,
    save_calibration,
)
from ldvsig.track import Track

ENV = dict(os.environ, MPLBACKEND="Agg")


def _track(theta=80.0):
    t = np.arange(100) / 50.0
    return Track(t=t, velocity_mps=np.full(100, 10.0), valid=np.ones(100, bool),
                 f_doppler_hz=np.full(100, 10.0 / nominal_scale_factor(1.55e-6, theta)),
                 snr_db=np.zeros(100), width_hz=np.zeros(100),
                 velocity_sigma_mps=np.full(100, 0.01), rate_hz=50.0, wavelength_m=1.55e-6,
                 beam_angle_deg=theta, estimator="moment", attrs={})


@pytest.mark.parametrize("doc,words", [
    ({"x": 1}, ["unknown key", "'x'"]),
    ({"scale_eror": 0.001}, ["unknown key", "scale_eror"]),
    ({"method": "bench"}, ["missing key", "scale_error"]),
    ({"scale_error": "big"}, ["scale_error", "must be a number", "'big'"]),
    ({"scale_error": True}, ["scale_error", "number"]),
    ({"scale_error": 0.001, "mount_yaw_deg": [1]}, ["mount_yaw_deg", "number"]),
    ({"scale_error": 0.001, "scale_error_sigma": -1}, ["sigma", ">= 0"]),
    ({"scale_error": 0.001, "method": 3}, ["method", "string"]),
    ({"scale_factor_mps_per_hz": -1.0}, ["positive"]),
    ({"scale_error": 0.001, "details": []}, ["details", "object"]),
])
def test_bad_calibration_json(tmp_path, doc, words):
    p = tmp_path / "junk.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(InputError) as e:
        load_calibration(p)
    msg = str(e.value)
    assert msg.startswith(str(p)) and "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_round_trip_keeps_details_geometry_and_flags(tmp_path):
    cal = Calibration(scale_error=2e-3, scale_factor_mps_per_hz=4.46e-6,
                      sigmas={"scale_error": 5e-3, "mount_yaw_deg": 0.001},
                      mount_yaw_deg=0.3, method="road-self", source="d.h5",
                      extra={"wavelength_m": 1.55e-6, "beam_angle_deg": 80.0, "n": 3})
    p = save_calibration(tmp_path / "c.json", cal)
    d = json.loads(p.read_text())
    assert d["beam_angle_deg"] == 80.0 and d["details"] == {"n": 3}
    assert any("scale error weak" in w for w in d["warnings"])
    assert any("mount pitch not estimated" in w for w in d["warnings"])
    back = load_calibration(p)
    assert back.extra == {"n": 3, "wavelength_m": 1.55e-6, "beam_angle_deg": 80.0}
    assert back.sigmas == cal.sigmas and back.mount_pitch_deg is None
    assert assess_calibration(back) == d["warnings"]


def test_not_significant_and_unobservable_flags():
    cal = Calibration(scale_error=1e-5, sigmas={"scale_error": 3e-5}, method="bench",
                      extra={"time_offset_observable": False})
    flags = assess_calibration(cal)
    assert any(f.startswith("scale error not significant") for f in flags)
    assert any("time offset unobservable" in f for f in flags)
    assert assess_calibration(Calibration(scale_error=2e-3, sigmas={"scale_error": 1e-5},
                                          method="bench")) == []


def test_geometry_mismatch():
    k60 = nominal_scale_factor(1.55e-6, 60.0)
    stated = Calibration(scale_error=1e-3, extra={"wavelength_m": 1.55e-6,
                                                  "beam_angle_deg": 60.0})
    implied = Calibration(scale_error=1e-3, scale_factor_mps_per_hz=k60 / 1.001)
    for cal in (stated, implied):
        with pytest.raises(InputError, match="geometry|beam angle 60"):
            check_calibration_geometry(cal, wavelength_m=1.55e-6, beam_angle_deg=80.0)
        check_calibration_geometry(cal, wavelength_m=1.55e-6, beam_angle_deg=60.0)
        with pytest.raises(InputError):
            apply_calibration(_track(80.0), cal)
    with pytest.raises(InputError, match="wavelength"):
        check_calibration_geometry(stated, wavelength_m=1.064e-6, beam_angle_deg=60.0)


def test_one_calibrated_marker():
    cal = Calibration(scale_error=1e-3, method="bench", source="")
    once = apply_calibration(_track(), cal)
    assert applied_calibration(once.attrs) == "bench"
    with pytest.raises(InputError, match="twice"):
        apply_calibration(once, cal)
    # the navigator reads the same marker
    from nav.navigate import track_calibration_source

    assert track_calibration_source(once) == "bench"
    # a track scaled by ldv process --calibration carries it too
    processed = _track()
    processed = type(processed)(**{**processed.__dict__,
                                   "attrs": {"calibration_source": "bench s.h5"}})
    with pytest.raises(InputError, match="already"):
        apply_calibration(processed, cal)
    # an unnamed calibration still leaves a non-empty marker
    assert applied_calibration(apply_calibration(_track(), Calibration(scale_error=1e-3)).attrs)


def _ldv(*argv):
    return subprocess.run([sys.executable, "-m", "nav.cli", *map(str, argv)],
                          capture_output=True, text=True, env=ENV)


def test_cli_rejects_junk_and_foreign_geometry(tmp_path):
    drive = tmp_path / "d.h5"
    assert _ldv("simulate", "drive", "--scenario", "short", "-o", drive, "-q").returncode == 0
    junk = tmp_path / "junk.json"
    junk.write_text('{"x": 1}')
    bench60 = save_calibration(tmp_path / "bench60.json", Calibration(
        scale_error=1e-3, scale_factor_mps_per_hz=nominal_scale_factor(1.55e-6, 60) / 1.001,
        method="bench-irls-tukey", source="s60.h5",
        extra={"wavelength_m": 1.55e-6, "beam_angle_deg": 60.0}))
    for cal, word in ((junk, "unknown key"), (bench60, "beam angle 60")):
        for argv in (("navigate", drive, "-o", tmp_path / "n.h5"),
                     ("calibrate", "road", drive, "-o", tmp_path / "c.json")):
            r = _ldv(*argv, "--calibration", cal)
            assert r.returncode == 2, r.stderr
            line, = r.stderr.strip().splitlines()
            assert word in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bench60.json", "d.h5", "junk.json"]


def test_process_refuses_a_calibration_of_another_geometry(tmp_path):
    import ldvsig

    info, _ = ldvsig.write_simulated_capture(tmp_path / "c.h5", duration_s=0.1,
                                             sample_rate_hz=2e6, speed_mps=3.0,
                                             beam_angle_deg=80.0)
    cal60 = Calibration(scale_error=1e-3, scale_factor_mps_per_hz=nominal_scale_factor(
        1.55e-6, 60.0) / 1.001)
    with pytest.raises(InputError, match="another geometry"):
        ldvsig.process(tmp_path / "c.h5", calibration=cal60)
    junk = tmp_path / "junk.json"
    junk.write_text('{"x": 1}')
    r = _ldv("process", tmp_path / "c.h5", "-o", tmp_path / "t.h5", "--calibration", junk)
    assert r.returncode == 2 and "unknown key" in r.stderr and not (tmp_path / "t.h5").exists()

