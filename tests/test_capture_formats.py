"""Captures from other instruments: scope CSV/TSV exports, WAV, TDMS, raw binary, npy; I/Q.

Round trips (written by the project, read back: same samples and metadata) for
every format and sample type; the header styles of common scope vendors; the
metadata flags; a capture exported to CSV, WAV, TDMS and raw gives the
identical track to its HDF5 original.
"""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from ldvsig.capture import CaptureOptions, open_capture, write_capture
from ldvsig.errors import InputError

ATTRS = dict(sample_rate_hz=1.0e6, start_time_s=2.5, wavelength_m=1.55e-6, beam_angle_deg=80.0)
EXTS = ["h5", "sigmf-meta", "npy", "csv", "tsv", "wav", "tdms", "bin"]


def _samples(name, n=3000, seed=0):
    rng = np.random.default_rng(seed)
    if name in ("int8", "int16", "int32", "uint8", "uint16"):
        info = np.iinfo(name)
        return rng.integers(info.min, info.max, n, endpoint=True).astype(name)
    if name in ("float32", "float64"):
        return rng.standard_normal(n).astype(name)
    if name in ("complex64", "complex128"):
        return (rng.standard_normal(n) + 1j * rng.standard_normal(n)).astype(name)
    base = {"ci8": "int8", "ci16": "int16", "ci32": "int32"}[name]
    info = np.iinfo(base)
    return rng.integers(info.min, info.max, (n, 2), endpoint=True).astype(base)


def _as_read(x):
    return x[:, 0] + 1j * x[:, 1] if x.ndim == 2 else x


@pytest.mark.parametrize("ext", EXTS)
@pytest.mark.parametrize("name", ["int8", "uint8", "int16", "uint16", "int32", "float32",
                                  "float64", "complex64", "complex128", "ci8", "ci16", "ci32"])
def test_round_trip_every_format_and_type(tmp_path, ext, name):
    x = _samples(name)
    vpc = 2.0 ** -15 if np.asarray(x).dtype.kind in "iu" else None
    p = tmp_path / f"c.{ext}"
    write_capture(p, x, dtype=name, volts_per_count=vpc, frequency_shift_hz=1234.5, **ATTRS)
    with open_capture(p) as r:
        i = r.info
        assert (i.dtype, i.n_samples, i.volts_per_count) == (name, len(x), vpc)
        assert (i.sample_rate_hz, i.start_time_s, i.wavelength_m, i.beam_angle_deg,
                i.frequency_shift_hz) == (1e6, 2.5, 1.55e-6, 80.0, 1234.5)
        assert i.iq == name.startswith("c")
        want = _as_read(x)
        got = r.read_raw(0, len(x))
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(r.read_raw(1234, 77), want[1234:1311])
        v = r.read(100, 10)
        assert v.dtype == (np.complex64 if i.iq else np.float32)
        np.testing.assert_allclose(v, (want[100:110] * (vpc or 1.0)), rtol=1e-6)


# --- scope vendors' CSV styles ---------------------------------------------------------------
def _wave(n=2000, dt=4e-9, t0=-2e-6, seed=3):
    rng = np.random.default_rng(seed)
    t = t0 + dt * np.arange(n)
    v = np.round(0.2 * np.sin(2 * np.pi * 12.5e6 * t) + 0.01 * rng.standard_normal(n), 5)
    return t, v


def _tek_mso(t, v, dt):
    head = ["Model,MSO54", "Firmware Version,1.28.1", "", "Waveform Type,ANALOG",
            "Point Format,Y", "Horizontal Units,s", "Horizontal Scale,4e-07",
            "Horizontal Delay,0.0", f"Sample Interval,{dt:.6e}", f"Record Length,{len(t)}",
            "Gating,0.0% to 100.0%", "Probe Attenuation,1", "Vertical Units,V",
            "Vertical Offset,0.0", "Vertical Scale,0.05", "Vertical Position,0.0", ",", ",",
            ",", "Label,", "TIME,CH1"]
    return "\n".join(head + [f"{a:.6e},{b:.5f}" for a, b in zip(t, v, strict=True)]) + "\n"


def _tek_spreadsheet(t, v, dt):
    meta = [("Record Length", f"{len(t):.6e}", "Points"), ("Sample Interval", f"{dt:.6e}", "s"),
            ("Trigger Point", "5.000000e+02", "Samples"), ("", "", ""), ("", "", ""),
            ("", "", ""), ("Source", "CH1", ""), ("Vertical Units", "V", ""),
            ("Vertical Scale", "5.000000e-02", ""), ("Vertical Offset", "0.000000e+00", ""),
            ("Horizontal Units", "s", ""), ("Horizontal Scale", "4.000000e-07", ""),
            ("Pt Fmt", "Y", ""), ("Yzero", "0.000000e+00", ""),
            ("Probe Atten", "1.000000e+00", ""), ("Model Number", "TDS2024B", ""),
            ("Serial Number", "C012345", ""), ("Firmware Version", "FV:v22.11", "")]
    rows = []
    for k, (a, b) in enumerate(zip(t, v, strict=True)):
        m = meta[k] if k < len(meta) else ("", "", "")
        rows.append(f"{m[0]},{m[1]},{m[2]},{a:.12f},{b:.5f},")
    return "\r\n".join(rows) + "\r\n"


def _keysight(t, v, dt):
    return "x-axis,1\nsecond,Volt\n" + "\n".join(f"{a:.9e},{b:.5e}"
                                                   for a, b in zip(t, v, strict=True)) + "\n"


def _keysight4(t, v, dt):  # four channels, explicit plus signs; the signal on channel 2
    return ("x-axis,1,2,3,4\nsecond,Volt,Volt,Volt,Volt\n"
            + "\n".join(f"{a:+.5E},+0.0E+00,{b:+.8E},+4.7E+00,+5.0E+00"
                        for a, b in zip(t, v, strict=True)) + "\n")


def _rigol(t, v, dt):
    return (f"X,CH1,Start,Increment,\nSequence,Volt,{t[0]:.6e},{dt:.6e}\n"
            + "\n".join(f"{k},{b:.5e}," for k, b in enumerate(v)) + "\n")


def _picoscope(t, v, dt):  # us and mV, a blank line before the samples, two channels
    return ("Time,Channel A,Channel B\n(us),(mV),(mV)\n\n"
            + "\n".join(f"{a * 1e6:.8f},{b * 1e3:.5f},0.0" for a, b in zip(t, v, strict=True))
            + "\n")


def _lecroy(t, v, dt):
    return (f"LECROYWR8104,61,Waveform\nSegments,1,SegmentSize,{len(t)}\n"
            "Segment,TrigTime,TimeSinceSegment1\n#1,16-Dec-2026 10:00:00,0\nTime,Ampl\n"
            + "\n".join(f"{a:.6e},{b:.5g}" for a, b in zip(t, v, strict=True)) + "\n")


def _tsv_index(t, v, dt):  # a digitiser's TSV: index, time, two signals
    return ("nr\ttime\tch1\tch2\n"
            + "\n".join(f"{k}\t{a:.9e}\t{b:.5f}\t0.0" for k, (a, b) in
                        enumerate(zip(t, v, strict=True))) + "\n")


def _picoscope_de(t, v, dt):  # German locale: semicolons and decimal commas
    return ("Zeit;Kanal A\n(us);(mV)\n\n"
            + "\n".join(f"{a * 1e6:.8f};{b * 1e3:.5f}".replace(".", ",")
                        for a, b in zip(t, v, strict=True)) + "\n")


VENDORS = {"picoscope_de": (_picoscope_de, {}), "tek_mso": (_tek_mso, {}),
           "tek_spreadsheet": (_tek_spreadsheet, {}),
           "keysight": (_keysight, {}), "keysight4": (_keysight4, {"channel": "2"}),
           "rigol": (_rigol, {}),
           "picoscope": (_picoscope, {"channel": "Channel A"}), "lecroy": (_lecroy, {}),
           "tsv_index": (_tsv_index, {"channel": "1"})}


@pytest.mark.parametrize("vendor", list(VENDORS))
def test_scope_csv_styles(tmp_path, vendor):
    dt = 4e-9
    t, v = _wave(dt=dt)
    make, opts = VENDORS[vendor]
    p = tmp_path / ("scope.tsv" if vendor == "tsv_index" else "scope.csv")
    p.write_bytes(make(t, v, dt).encode())
    with open_capture(p, options=CaptureOptions(wavelength_m=1.55e-6, beam_angle_deg=80.0,
                                                **opts)) as r:
        i = r.info
        assert i.n_samples == len(t)
        assert i.sample_rate_hz == pytest.approx(1 / dt, rel=1e-6)
        assert i.start_time_s == pytest.approx(t[0], abs=dt * 1e-3)
        np.testing.assert_allclose(r.read(0, len(t)), v, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(r.read(1500, 20), v[1500:1520], rtol=1e-6, atol=1e-7)


def test_csv_time_column_only_and_flags(tmp_path):
    """A bare single column needs --sample-rate and --start-time; the message names them."""
    p = tmp_path / "v.csv"
    p.write_text("\n".join(f"{x:.4f}" for x in np.sin(np.arange(500) * 0.1)) + "\n")
    o = CaptureOptions(wavelength_m=1.55e-6, beam_angle_deg=80.0)
    with pytest.raises(InputError, match=r"v\.csv: sample interval: missing attribute; give it "
                       r"with --sample-rate \(Hz\)"):
        open_capture(p, options=o)
    o = CaptureOptions(wavelength_m=1.55e-6, beam_angle_deg=80.0, sample_rate_hz=1e5)
    with pytest.raises(InputError, match=r"start_time_s: missing attribute; give it with "
                       r"--start-time \(s\)"):
        open_capture(p, options=o)
    with open_capture(p, options=CaptureOptions(wavelength_m=1.55e-6, beam_angle_deg=80.0,
                                                sample_rate_hz=1e5, start_time_s=0.0)) as r:
        assert r.info.n_samples == 500 and r.info.sample_rate_hz == 1e5


def test_csv_irregular_time_is_an_error_naming_the_row(tmp_path):
    t, v = _wave(n=300)
    t[200:] += 4e-8  # ten samples missing
    p = tmp_path / "s.csv"
    p.write_text(_keysight(t, v, 4e-9))
    o = CaptureOptions(wavelength_m=1.55e-6, beam_angle_deg=80.0)
    with open_capture(p, options=o) as r, pytest.raises(InputError, match=r"s\.csv: x-axis: "
                                                         r"time column .* row 200"):
        r.read(0, 300)


def test_flags_override_and_missing_names_flag(tmp_path):
    x = _samples("int16")
    p = tmp_path / "c.sigmf-meta"
    write_capture(p, x, **ATTRS)
    meta = json.loads(p.read_text())
    del meta["global"]["ldv:start_time_s"]
    p.write_text(json.dumps(meta))
    with pytest.raises(InputError, match=r"c\.sigmf-meta: ldv:start_time_s: missing attribute; "
                       r"give it with --start-time \(s\)"):
        open_capture(p)
    with open_capture(p, options=CaptureOptions(start_time_s=7.0, wavelength_m=1.064e-6,
                                                sample_rate_hz=2e6)) as r:
        assert (r.info.start_time_s, r.info.wavelength_m, r.info.sample_rate_hz) == \
            (7.0, 1.064e-6, 2e6)
    with pytest.raises(InputError, match=r"--beam-angle: beam angle must be in \[0, 90\)"):
        open_capture(p, options=CaptureOptions(start_time_s=0.0, beam_angle_deg=95.0))


def test_raw_binary_layout_flags(tmp_path):
    x = _samples("int16", 1000)
    p = tmp_path / "adc.dat"
    p.write_bytes(b"HEADER!!" + x.astype(">i2").tobytes())
    base = dict(sample_rate_hz=1e6, start_time_s=0.0, wavelength_m=1.55e-6,
                beam_angle_deg=80.0)
    with pytest.raises(InputError, match=r"adc\.dat: dtype: missing sample type .* --dtype"):
        open_capture(p, options=CaptureOptions(**base))
    with pytest.raises(InputError, match=r"not a whole number of int32 samples"):
        open_capture(p, options=CaptureOptions(**base, dtype="int32", offset_bytes=6))
    with open_capture(p, options=CaptureOptions(**base, dtype="int16", byte_order="big",
                                                offset_bytes=8)) as r:
        np.testing.assert_array_equal(r.read_raw(0, 1000), x)
    with open_capture(p, options=CaptureOptions(**base, dtype=">i2", offset_bytes=8)) as r:
        np.testing.assert_array_equal(r.read_raw(0, 1000), x)


def test_npy_without_sidecar_and_pairs(tmp_path):
    x = _samples("ci16", 1000)
    np.save(tmp_path / "iq.npy", x)
    o = CaptureOptions(sample_rate_hz=1e6, start_time_s=0.0, wavelength_m=1.55e-6,
                       beam_angle_deg=80.0)
    with open_capture(tmp_path / "iq.npy", options=o) as r:
        assert r.info.dtype == "ci16" and r.info.iq
        np.testing.assert_array_equal(r.read_raw(0, 1000), x[:, 0] + 1j * x[:, 1])


def test_wav_from_another_tool_needs_channel_choice(tmp_path):
    from scipy.io import wavfile

    x = _samples("int16", 4000).reshape(2000, 2)
    p = tmp_path / "stereo.wav"
    wavfile.write(p, 96000, x)
    o = dict(start_time_s=0.0, wavelength_m=1.55e-6, beam_angle_deg=80.0)
    with pytest.raises(InputError, match=r"stereo\.wav: channels: the file has 2 channels: "
                       r"give --channel N"):
        open_capture(p, options=CaptureOptions(**o))
    with open_capture(p, options=CaptureOptions(**o, channel="2")) as r:
        assert r.info.sample_rate_hz == 96000 and r.info.dtype == "int16"
        np.testing.assert_array_equal(r.read_raw(0, 2000), x[:, 1])
    with open_capture(p, options=CaptureOptions(**o, iq=True)) as r:
        assert r.info.dtype == "ci16"
        np.testing.assert_array_equal(r.read_raw(0, 2000), x[:, 0] + 1j * x[:, 1])


def test_tdms_from_another_tool(tmp_path):
    nptdms = pytest.importorskip("nptdms")
    x = np.sin(np.arange(3000) * 0.3)
    p = tmp_path / "daq.tdms"
    with nptdms.TdmsWriter(p) as w:
        w.write_segment([nptdms.GroupObject("Measured", {}),
                         nptdms.ChannelObject("Measured", "Trigger", np.zeros(3000)),
                         nptdms.ChannelObject("Measured", "PD", x, properties={
                             "wf_increment": 2e-7, "wf_start_offset": 0.25})])
    o = dict(wavelength_m=1.55e-6, beam_angle_deg=80.0)
    with pytest.raises(InputError, match=r"daq\.tdms: channels: 2 channels: give --channel"):
        open_capture(p, options=CaptureOptions(**o))
    with open_capture(p, options=CaptureOptions(**o, channel="Measured/PD")) as r:
        assert r.info.sample_rate_hz == pytest.approx(5e6) and r.info.start_time_s == 0.25
        np.testing.assert_array_equal(r.read_raw(0, 3000), x)


def test_unknown_suffix_not_hdf5_names_format_flag(tmp_path):
    p = tmp_path / "scope.export"
    p.write_text("Time,CH1\n0,1\n1,2\n")
    with pytest.raises(InputError, match=r"scope\.export: --format: not an HDF5 file.*give "
                       r"--format"):
        open_capture(p)
    o = CaptureOptions(format="csv", wavelength_m=1.55e-6, beam_angle_deg=80.0)
    with open_capture(p, options=o) as r:
        assert r.info.n_samples == 2


# --- the same track from every format ---------------------------------------------------------
def _ldv(*args):
    """Run ``ldv`` in this process: (status, stderr)."""
    import contextlib
    import io

    from nav import cli

    err = io.StringIO()
    with contextlib.redirect_stderr(err), pytest.raises(SystemExit) as ex:
        cli.main([str(a) for a in args])
    return ex.value.code or 0, err.getvalue()


def test_exported_capture_gives_identical_track(tmp_path):
    """HDF5 original -> CSV, WAV, TDMS, raw: ``ldv process`` gives the same track, bit for bit."""
    from ldvsig.simulate import write_simulated_capture

    h5 = tmp_path / "c.h5"
    write_simulated_capture(h5, duration_s=0.2, sample_rate_hz=2e6, speed_mps=3.0, seed=5,
                            rel_width=0.005, snr_db=-12.0)
    status, err = _ldv("process", h5, "-o", tmp_path / "t_h5.h5")
    assert status == 0, err
    with h5py.File(tmp_path / "t_h5.h5") as f:
        ref = {k: f["track"][k][()] for k in f["track"] if isinstance(f["track"][k],
                                                                        h5py.Dataset)}
    assert ref["valid"].mean() > 0.9
    for ext in ("csv", "wav", "tdms", "bin"):
        out = tmp_path / f"c.{ext}"
        status, err = _ldv("convert", "capture", h5, "-o", out)
        assert status == 0, err
        status, err = _ldv("process", out, "-o", tmp_path / f"t_{ext}.h5")
        assert status == 0, err
        with h5py.File(tmp_path / f"t_{ext}.h5") as f:
            for k, want in ref.items():
                np.testing.assert_array_equal(f["track"][k][()], want, err_msg=f"{ext}: {k}")
