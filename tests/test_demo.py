"""``ldv demo``: the README's main job, on its reduced (``--quick``) setting."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from ldvsig.errors import InputError
from nav.demo import QUICK, run_demo

FIGURES = ("map.png", "horizontal_error.png", "attitude.png", "ldv_calibration.png",
           "spectrogram_track.png", "velocity.png")


def _run(argv):
    from nav.cli import main

    with pytest.raises(SystemExit) as e:
        main(argv)
    return e.value.code


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    import contextlib
    import io

    out = tmp_path_factory.mktemp("demo") / "out"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = _run(["demo", "--quick", "-o", str(out)])
    return out, code, buf.getvalue()


def test_demo_writes_the_report_folder(demo):
    out, code, stdout = demo
    assert code == 0
    for name in ("README.md", "drive.h5", "track.h5", "calibration.json", "nav_ins.h5",
                 "nav_ldv.h5", "nav_ldv_cal.h5", "report/summary.md"):
        assert (out / name).is_file(), name
    for name in FIGURES:
        png = (out / "report" / name).read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000, name
    assert not (out / "raw").exists()          # the raw captures are dropped by default
    # no temporary folders left beside the output
    assert sorted(p.name for p in out.parent.iterdir()) == ["out"]
    readme = (out / "README.md").read_text()
    for name in FIGURES:
        assert f"(report/{name})" in readme
    # every file the README links exists
    for link in re.findall(r"\]\(([^)]+)\)", readme):
        assert (out / link).exists(), link
    assert f"report: {out / 'README.md'}" in stdout


def test_demo_results_against_truth(demo):
    from ldvsig.ldv_params import load_calibration
    from ldvsig.track import load_track
    from nav.report import load_reference, nav_errors
    from nav.result import load_nav

    out, _, stdout = demo
    ref = load_reference(out / "drive.h5")
    err = {k: nav_errors(load_nav(out / f"nav_{k}.h5"), ref).horizontal_m
           for k in ("ins", "ldv", "ldv_cal")}
    # 160 m of driving after a 30 s alignment: SINS/LDV within 1.5 % of the distance
    assert err["ldv"].max() < 2.4 and err["ldv_cal"].max() < 2.4
    assert np.all(np.isfinite(err["ins"]))
    # the road calibration (on a separate drive, GNSS-aided filter) finds the true LDV
    # errors; it names that drive, which exists in the output (not a deleted temporary)
    cal = load_calibration(out / "calibration.json")
    assert cal.method and "road" in stdout
    from pathlib import Path

    assert Path(cal.source) == (out / "calibration_drive.h5").resolve()
    assert Path(cal.source).is_file()
    from nav.drive import load_drive as _ld

    cd = _ld(out / "calibration_drive.h5", parts=("imu", "init", "truth"))
    assert cd.attrs["scenario"] != "quick"            # calibrated elsewhere, scored here
    # the report says why each variant is better or worse
    readme = (out / "README.md").read_text()
    assert "## Why each variant is better or worse" in readme
    assert stdout.count("why:") == 2 and "pure INS" in readme.split("## Why")[1]
    assert abs(cal.scale_error - QUICK.ldv_scale_error) < 3 * cal.sigmas["scale_error"]
    assert abs(cal.mount_yaw_deg - QUICK.ldv_mount_yaw_deg) < 3 * cal.sigmas["mount_yaw_deg"]
    assert abs(cal.mount_pitch_deg - QUICK.ldv_mount_pitch_deg) < \
        3 * cal.sigmas["mount_pitch_deg"]
    assert cal.sigmas["scale_error"] < 5e-4 and cal.sigmas["mount_yaw_deg"] < 0.05
    tr = load_track(out / "track.h5")
    assert len(tr) == 3000 and 0.3 < tr.valid.mean() < 0.6   # half the drive stands still
    assert "SINS/LDV nominal" in stdout and "pure INS" in stdout
    # the output drive carries the processed track: ldv navigate works on it directly
    from nav.drive import load_drive

    d = load_drive(out / "drive.h5")
    np.testing.assert_array_equal(d.ldv_track.velocity_mps, tr.velocity_mps)


def test_demo_failure_leaves_nothing(tmp_path, monkeypatch):
    import nav.navigate

    def boom(*a, **k):
        raise InputError("injected failure", field="navigate")

    monkeypatch.setattr(nav.navigate, "navigate", boom)
    out = tmp_path / "out"
    with pytest.raises(InputError, match="injected"):
        run_demo(out, settings=dataclasses.replace(QUICK, sample_rate_hz=5e5, capture_s=10.0,
                                                   duration_s=34.0))
    assert list(tmp_path.iterdir()) == []


def test_demo_bad_duration(tmp_path):
    out = tmp_path / "out"
    assert _run(["demo", "--quick", "--duration", "10", "-o", str(out)]) == 2
    assert not out.exists()
