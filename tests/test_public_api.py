"""One public API per package; the CLI is a thin layer over it, with the same defaults."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest

ENV = dict(os.environ, MPLBACKEND="Agg")


def _ldv(*argv):
    r = subprocess.run([sys.executable, "-m", "nav.cli", *map(str, argv)], capture_output=True,
                       text=True, env=ENV)
    assert r.returncode == 0, r.stderr
    return r


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    import ldvsig

    d = tmp_path_factory.mktemp("api")
    # 2 MS/s cannot hold the 40 m/s default: the defaults must still work (capped range)
    info, truth = ldvsig.write_simulated_capture(d / "cap.h5", duration_s=0.4,
                                                 sample_rate_hz=2e6, speed_mps=3.0,
                                                 beam_angle_deg=80.0, seed=4)
    return d, info, truth


def _same(a, b):
    for f in ("t", "velocity_mps", "valid", "f_doppler_hz", "velocity_sigma_mps", "snr_db"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


def test_ldvsig_exports_process_on_arrays_and_files_like_the_cli(capture):
    import ldvsig
    from ldvsig.capture import open_capture

    d, info, truth = capture
    assert "process" in ldvsig.__all__ and callable(ldvsig.process)
    cfg = ldvsig.ProcessConfig()             # no "sample rate too low": the range adapts
    assert cfg.max_speed_mps is None
    from_file = ldvsig.process(d / "cap.h5")
    with open_capture(d / "cap.h5") as rd:
        x = rd.read_raw(0, rd.info.n_samples)
    from_array = ldvsig.process(x, fs=2e6, wavelength_m=info.wavelength_m,
                                beam_angle_deg=info.beam_angle_deg,
                                volts_per_count=info.volts_per_count)
    _ldv("process", d / "cap.h5", "-o", d / "track.h5")
    from_cli = ldvsig.load_track(d / "track.h5")
    _same(from_file, from_cli)
    _same(from_file, from_array)
    assert from_file.valid.mean() > 0.9
    v = np.interp(from_file.t, truth.t, truth.speed_mps)
    assert np.nanmax(np.abs(from_file.velocity_mps - v)[from_file.valid]) < 0.01
    with pytest.raises(ldvsig.InputError, match="fs"):
        ldvsig.process(x, wavelength_m=1.55e-6, beam_angle_deg=80.0)
    with pytest.raises(ldvsig.InputError, match="sample rate"):
        ldvsig.process(d / "cap.h5", fs=1e6)


def test_process_cli_defaults_are_the_api_defaults():
    import ldvsig.cli
    from ldvsig.pipeline import ProcessConfig

    seen = {}

    def grab(sub, groups):
        seen["p"] = sub.choices["process"]
    ldvsig.cli.build_parser([ldvsig.cli.register, grab])
    a = seen["p"].parse_args(["c.h5", "-o", "t.h5"])
    cfg = ProcessConfig()
    assert (a.rate, a.estimator, a.min_speed, a.min_snr, a.min_detection, a.workers,
            a.max_speed) == (cfg.rate_hz, cfg.estimator, cfg.min_speed_mps, cfg.min_snr_db,
                             cfg.min_detection, cfg.workers, cfg.max_speed_mps)


def test_navigate_cli_defaults_are_the_api_defaults():
    import calib.cli
    import ldvsig.cli
    import nav.cli
    from nav.navigate import NavOptions, default_tuning

    seen = {}

    def grab(sub, groups):
        seen["n"] = sub.choices["navigate"]
    ldvsig.cli.build_parser([ldvsig.cli.register, calib.cli.register, nav.cli.register, grab])
    a = seen["n"].parse_args(["d.h5", "-o", "n.h5"])
    opts = nav.cli.nav_options_from_args(a)
    assert opts == NavOptions()
    assert NavOptions().tuning == default_tuning()
    t = default_tuning()
    assert (t.accel_bias_mg, t.vrw_mps_rt_h) == (nav.cli._tuning_for("paper").accel_bias_mg,
                                                 nav.cli._tuning_for("paper").vrw_mps_rt_h)


def test_navigate_api_equals_cli(tmp_path):
    import nav
    from nav.drive import load_drive
    from nav.result import load_nav

    d = tmp_path / "d.h5"
    _ldv("simulate", "drive", "--scenario", "short", "--duration", "100", "-o", d)
    _ldv("navigate", d, "-o", tmp_path / "n.h5")
    cli = load_nav(tmp_path / "n.h5")
    run = nav.navigate(load_drive(d))              # the module is callable: nav.navigate(...)
    api = run.result
    np.testing.assert_array_equal(cli.t, api.t)
    np.testing.assert_allclose(cli.lla, api.lla, rtol=0, atol=1e-12)
    np.testing.assert_allclose(cli.att_deg, api.att_deg, rtol=0, atol=1e-9)
    assert cli.lla is cli.lla_deg


def test_calib_exports_calibrate_bench_and_road():
    import calib
    import nav
    from calib.bench import calibrate_bench
    from calib.road import analytic_road_calibration

    assert calib.calibrate_bench is calibrate_bench
    assert calib.calibrate_road is analytic_road_calibration
    from nav.road_calibration import calibrate_road

    assert nav.calibrate_road is calibrate_road
    assert dataclasses.is_dataclass(nav.NavOptions)
