"""``ldv process`` and ``ldv plot track``: round trip, figures, bad input (exit 2, one line)."""

import json
import subprocess
import sys

import h5py
import numpy as np
import pytest

from ldvsig.capture import write_capture
from ldvsig.cli import register, run
from ldvsig.pipeline import ProcessConfig, process_capture
from ldvsig.simulate import frame_truth, write_simulated_capture
from ldvsig.track import load_track

FS = 2e6
GEOM = {"wavelength_m": 1.55e-6, "beam_angle_deg": 89.0}
SPEC_DATASETS = ("t", "f_doppler_hz", "velocity_mps", "valid", "snr_db", "width_hz",
                 "velocity_sigma_mps")


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "cap.h5"
    _, truth = write_simulated_capture(path, duration_s=0.6, sample_rate_hz=FS, speed_mps=15.0,
                                       snr_db=-10.0, seed=4, dropouts=[(0.3, 0.42)], **GEOM)
    return path, truth


def _ldv(argv):
    return run([str(a) for a in argv], [register])


def test_process_round_trip_writes_the_spec_track(capture, tmp_path, capsys):
    path, truth = capture
    out = tmp_path / "sub" / "track.h5"
    assert _ldv(["process", path, "-o", out, "--estimator", "whittle", "--rate", "25",
                 "--workers", "2"]) == 0
    err = capsys.readouterr().err
    assert "15 frames" in err
    with h5py.File(out, "r") as f:
        g = f["track"]
        for name in SPEC_DATASETS:
            assert g[name].shape == (15,), name
        assert g["valid"].dtype == bool and g["t"].dtype == np.float64
        assert g.attrs["rate_hz"] == 25.0
        assert g.attrs["wavelength_m"] == GEOM["wavelength_m"]
        assert g.attrs["beam_angle_deg"] == GEOM["beam_angle_deg"]
        assert g.attrs["estimator"] == "whittle"
    tr = load_track(out)
    ref = process_capture(path, ProcessConfig(estimator="whittle", rate_hz=25.0))
    np.testing.assert_array_equal(tr.velocity_mps, ref.velocity_mps)
    ft = frame_truth(truth, rate_hz=25.0)
    np.testing.assert_allclose(tr.t, ft.t, atol=1e-9)
    inside = ft.dropout_fraction == 1.0
    assert not tr.valid[inside].any() and tr.valid[ft.dropout_fraction == 0].all()
    np.testing.assert_allclose(tr.velocity_mps[tr.valid], 15.0, rtol=2e-3)


def test_shipped_sample_with_plain_command(tmp_path, capsys):
    """``ldv process samples/capture_small.h5 -o T`` works with the defaults: the 2 MS/s
    sample cannot hold 40 m/s, so the speed range is capped at its Nyquist limit."""
    from pathlib import Path

    from ldvsig.simulate import read_truth

    sample = Path(__file__).resolve().parents[1] / "samples" / "capture_small.h5"
    out = tmp_path / "t.h5"
    assert _ldv(["process", sample, "-o", out]) == 0
    assert "max speed 4.3 m/s" in capsys.readouterr().err
    tr = load_track(out)
    assert tr.attrs["max_speed_mps"] == 4.3
    ft = frame_truth(read_truth(sample), rate_hz=50.0)
    inside = ft.dropout_fraction == 1.0
    assert inside.sum() == 2 and not tr.valid[inside].any()
    assert tr.valid[ft.dropout_fraction == 0].all()
    v = tr.valid
    z = (tr.velocity_mps[v] - ft.velocity_mps[v]) / tr.velocity_sigma_mps[v]
    assert np.all(np.abs(z) < 4.0)
    # an explicit speed range above the limit is still refused (aliasing)
    assert _ldv(["process", sample, "-o", tmp_path / "x.h5", "--max-speed", "5"]) == 2
    assert "aliases" in capsys.readouterr().err and not (tmp_path / "x.h5").exists()


def test_process_with_calibration_json(capture, tmp_path):
    path, _ = capture
    cal = tmp_path / "cal.json"
    cal.write_text(json.dumps({"scale_error": 0.01, "method": "bench", "source": "test"}))
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    assert _ldv(["process", path, "-o", a]) == 0
    assert _ldv(["process", path, "-o", b, "--calibration", cal]) == 0
    ta, tb = load_track(a), load_track(b)
    np.testing.assert_allclose(tb.velocity_mps, ta.velocity_mps / 1.01, rtol=1e-6)
    assert tb.attrs["calibration_source"] == "bench test"


def test_plot_track_with_and_without_capture(capture, tmp_path):
    path, _ = capture
    trk = tmp_path / "t.h5"
    assert _ldv(["process", path, "-o", trk]) == 0
    for extra, name in (([], "panels.png"), (["--capture", path], "spec.png")):
        fig = tmp_path / name
        assert _ldv(["plot", "track", trk, "-o", fig, *extra]) == 0
        assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from ldvsig.plot import capture_spectrogram, plot_track

    tr = load_track(trk)
    spec = capture_spectrogram(path, track=tr, max_columns=10, max_rows=50)
    assert spec.psd.shape == (10, len(spec.freqs_hz)) and len(spec.freqs_hz) <= 50
    # the line is the brightest row of the spectrogram outside the dropout
    row = np.argmax(spec.psd[0])
    f_line = np.nanmedian(tr.f_doppler_hz)
    assert abs(spec.freqs_hz[row] - f_line) < 2 * (spec.freqs_hz[1] - spec.freqs_hz[0])
    # spectrogram, velocity, sigma (error with truth), SNR, width + colour bar
    assert len(plot_track(tr, spectrogram=spec).axes) == 6
    assert len(plot_track(tr).axes) == 4


def _bad_inputs(tmp, good):
    cases = {}
    cases["missing"] = ([tmp / "nope.h5"], [])
    trunc = tmp / "trunc.h5"
    data = good.read_bytes()
    trunc.write_bytes(data[: len(data) // 2])
    cases["truncated"] = ([trunc], [])
    sig = tmp / "trunc.sigmf-meta"
    write_capture(sig, np.zeros(200000, np.int16), sample_rate_hz=FS, start_time_s=0.0, **GEOM)
    dat = tmp / "trunc.sigmf-data"
    dat.write_bytes(dat.read_bytes()[:300001])
    cases["truncated sigmf"] = ([sig], [])
    corrupt = tmp / "corrupt.h5"
    corrupt.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(np.random.default_rng(1).integers(
        0, 256, 5000, dtype=np.uint8)))
    cases["corrupt"] = ([corrupt], [])

    def h5(name, adc, **attrs):
        p = tmp / name
        with h5py.File(p, "w") as f:
            f.create_dataset("/capture/adc", data=adc)
            f["capture"].attrs.update(attrs)
        return p

    full = dict(sample_rate_hz=FS, start_time_s=0.0, **GEOM)
    cases["missing attr"] = ([h5("noattr.h5", np.zeros(80000, np.int16),
                                 sample_rate_hz=FS, start_time_s=0.0, wavelength_m=1.55e-6)], [])
    cases["wrong dtype"] = ([h5("int64.h5", np.zeros(80000, np.int64), **full)], [])
    cases["empty"] = ([h5("empty.h5", np.zeros(0, np.int16), **full)], [])
    # (NaN samples are no longer bad input: that frame is invalid, reason "nonfinite";
    # tests/test_robustness.py)
    cases["aliasing"] = ([good], ["--max-speed", "60"])
    short = tmp / "short.h5"
    write_capture(short, np.zeros(1000, np.int16), sample_rate_hz=FS, start_time_s=0.0, **GEOM)
    cases["short"] = ([short], [])
    badcal = tmp / "cal.json"
    badcal.write_text("{not json")
    cases["calibration"] = ([good], ["--calibration", badcal])
    cases["bad rate"] = ([good], ["--rate", "-5"])
    cases["bad window"] = ([good], ["--window", "nonsense"])
    cases["bad workers"] = ([good], ["--workers", "0"])
    cases["huge nperseg"] = ([good], ["--nperseg", "65536"])
    return cases


def test_bad_input_exit_2_one_line_nothing_written(capture, tmp_path, capsys):
    good, _ = capture
    outdir = tmp_path / "out"
    outdir.mkdir()
    for name, (caps, extra) in _bad_inputs(tmp_path, good).items():
        out = outdir / f"{name.replace(' ', '_')}.h5"
        status = _ldv(["process", *caps, "-o", out, *extra])
        err = capsys.readouterr().err
        lines = err.strip().split("\n")
        assert status == 2, (name, err)
        assert len(lines) == 1 and lines[0].startswith("ldv: error: "), (name, err)
        assert not out.exists(), name
    assert list(outdir.iterdir()) == []  # no temporary files left behind either
    # specific messages
    _ldv(["process", good, "-o", outdir / "x.h5", "--max-speed", "60"])
    msg = capsys.readouterr().err
    assert "sample_rate_hz" in msg and "need at least" in msg and str(good) in msg


def test_installed_command_exit_status(capture, tmp_path):
    good, _ = capture
    out = tmp_path / "t.h5"
    r = subprocess.run([sys.executable, "-m", "nav.cli", "process", str(good), "-o", str(out),
                        "--max-speed", "80"], capture_output=True, text=True)
    assert r.returncode == 2
    assert len(r.stderr.strip().split("\n")) == 1 and "aliases" in r.stderr
    assert not out.exists()
