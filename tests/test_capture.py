"""Capture IO: round trips of the three formats, streaming, drive files, bad input."""

import json
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

from ldvsig.capture import (
    CaptureWriter,
    link_capture,
    list_captures,
    open_capture,
    write_capture,
    write_capture_group,
)
from ldvsig.errors import InputError

ATTRS = dict(sample_rate_hz=2e6, start_time_s=12.5, wavelength_m=1.55e-6, beam_angle_deg=80.0)
FORMATS = {"hdf5": "cap.h5", "sigmf": "cap.sigmf-meta", "npy": "cap.npy"}


def _int16(n=50_000, seed=0):
    return (np.random.default_rng(seed).standard_normal(n) * 3000).astype(np.int16)


def _float32(n=50_000, seed=1):
    return np.random.default_rng(seed).standard_normal(n).astype(np.float32)


@pytest.mark.parametrize("fmt", list(FORMATS))
@pytest.mark.parametrize("kind", ["int16", "float32"])
def test_round_trip_values_and_attrs(tmp_path, fmt, kind):
    adc = _int16() if kind == "int16" else _float32()
    vpc = 1 / 32768 if kind == "int16" else None
    path = tmp_path / FORMATS[fmt]
    info = write_capture(path, adc, volts_per_count=vpc, **ATTRS)
    assert info.format == fmt and info.n_samples == adc.size and info.dtype == kind
    with open_capture(path) as r:
        i = r.info
        assert i == info
        assert (i.sample_rate_hz, i.start_time_s, i.wavelength_m, i.beam_angle_deg) == \
            tuple(ATTRS.values())
        assert i.volts_per_count == vpc
        assert i.duration_s == pytest.approx(adc.size / 2e6)
        assert i.end_time_s == pytest.approx(12.5 + adc.size / 2e6)
        np.testing.assert_array_equal(r.read_raw(0, adc.size), adc)
        want = adc.astype(np.float32) * np.float32(vpc) if vpc else adc
        got = r.read(1234, 5000)
        assert got.dtype == np.float32
        np.testing.assert_array_equal(got, want[1234:6234])
        buf = np.empty(5000, np.float32)
        assert r.read(1234, 5000, out=buf) is buf
        np.testing.assert_array_equal(buf, got)
    # nothing but the capture's own files in the folder (atomic writes leave no temp files)
    names = sorted(p.name for p in tmp_path.iterdir())
    expect = {"hdf5": ["cap.h5"], "sigmf": ["cap.sigmf-data", "cap.sigmf-meta"],
              "npy": ["cap.json", "cap.npy"]}[fmt]
    assert names == expect


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_frequency_shift_attribute(tmp_path, fmt):
    """The optional acousto-optic shift round-trips; captures without it read 0.0."""
    path = tmp_path / FORMATS[fmt]
    info = write_capture(path, _int16(1000), frequency_shift_hz=150e3, **ATTRS)
    assert info.frequency_shift_hz == 150e3
    with open_capture(path) as r:
        assert r.info.frequency_shift_hz == 150e3
    plain = tmp_path / ("plain_" + FORMATS[fmt])
    write_capture(plain, _int16(1000), **ATTRS)
    with open_capture(plain) as r:
        assert r.info.frequency_shift_hz == 0.0
    with pytest.raises(InputError, match=r"frequency_shift_hz.*fs/2"):
        write_capture(tmp_path / ("bad_" + FORMATS[fmt]), _int16(1000),
                      frequency_shift_hz=1.5e6, **ATTRS)
    assert not (tmp_path / ("bad_" + FORMATS[fmt])).exists()


def test_sigmf_truncated_to_whole_samples_is_caught(tmp_path):
    # a data file cut at a sample boundary still disagrees with ldv:n_samples
    path = tmp_path / "cap.sigmf-meta"
    write_capture(path, _int16(1000), **ATTRS)
    data = tmp_path / "cap.sigmf-data"
    os.truncate(data, 1200)
    with pytest.raises(InputError, match=r"cap.sigmf-data: ldv:n_samples: data file holds 600 "
                                         r"samples, the metadata states 1000"):
        open_capture(path)


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_streaming_equals_full_read(tmp_path, fmt):
    adc = _int16(40_001)
    path = tmp_path / FORMATS[fmt]
    with CaptureWriter(path, volts_per_count=2.0 ** -15, **ATTRS) as w:
        for a in range(0, adc.size, 7777):          # odd block sizes
            w.append(adc[a:a + 7777])
    with open_capture(path) as r:
        full = r.read(0, adc.size)
        chunks = list(r.iter_chunks(4096))
        np.testing.assert_array_equal(np.concatenate([c for _, c in chunks]), full)
        assert [s for s, _ in chunks] == list(range(0, adc.size, 4096))
        over = list(r.iter_chunks(1000, overlap=250, start=100, stop=5000))
        for s, c in over:
            np.testing.assert_array_equal(c, full[s:s + 1000][: 5000 - s])
        assert over[0][0] == 100 and over[1][0] == 850 and over[-1][0] + over[-1][1].size == 5000


def test_compressed_hdf5(tmp_path):
    adc = np.repeat(_int16(5000), 8)
    write_capture(tmp_path / "z.h5", adc, compression="gzip", **ATTRS)
    assert (tmp_path / "z.h5").stat().st_size < adc.nbytes / 2
    with open_capture(tmp_path / "z.h5") as r:
        np.testing.assert_array_equal(r.read_raw(0, adc.size), adc)


def test_sigmf_is_standard(tmp_path):
    import sigmf

    adc = _int16(10_000)
    write_capture(tmp_path / "rec.sigmf-meta", adc, volts_per_count=1e-4, **ATTRS)
    meta = json.loads((tmp_path / "rec.sigmf-meta").read_text())
    g = meta["global"]
    assert g["core:datatype"] == "ri16_le" and g["core:sample_rate"] == 2e6
    assert {"name": "ldv", "version": "1.0.0", "optional": True} in g["core:extensions"]
    assert g["ldv:wavelength_m"] == 1.55e-6 and g["ldv:start_time_s"] == 12.5
    assert g["ldv:beam_angle_deg"] == 80.0 and g["ldv:volts_per_count"] == 1e-4
    sf = sigmf.sigmffile.fromfile(str(tmp_path / "rec.sigmf-meta"), autoscale=False)  # checksum
    sf.validate()
    np.testing.assert_array_equal(sf.read_samples(0, adc.size), adc.astype(np.float32))
    # the .sigmf-data name opens the same recording
    with open_capture(tmp_path / "rec.sigmf-data") as r:
        assert r.info.n_samples == adc.size


def test_npy_readable_by_numpy(tmp_path):
    adc = _float32(3001)
    write_capture(tmp_path / "x.npy", adc, **ATTRS)
    np.testing.assert_array_equal(np.load(tmp_path / "x.npy"), adc)
    meta = json.loads((tmp_path / "x.json").read_text())
    assert meta["sample_rate_hz"] == 2e6 and meta["volts_per_count"] is None


def _drive(tmp_path):
    """A drive file: two inline captures (out of order) and one external link."""
    ext = tmp_path / "ext.h5"
    write_capture(ext, _int16(2000, 3), **{**ATTRS, "start_time_s": 3.0})
    drive = tmp_path / "drive.h5"
    with h5py.File(drive, "w") as f:
        caps = f.create_group("ldv/captures")
        write_capture_group(caps.create_group("late"), _int16(2000, 4),
                            **{**ATTRS, "start_time_s": 5.0})
        write_capture_group(caps.create_group("early"), _int16(2000, 5),
                            **{**ATTRS, "start_time_s": 1.0})
        link_capture(f, "middle", ext, relative_to=tmp_path)
    return drive, ext


def test_list_captures_time_order_and_links(tmp_path):
    drive, ext = _drive(tmp_path)
    infos = list_captures(drive)
    assert [i.start_time_s for i in infos] == [1.0, 3.0, 5.0]
    assert [i.group for i in infos] == ["/ldv/captures/early", "/capture", "/ldv/captures/late"]
    assert infos[1].path == str(ext)
    with open_capture(drive, group="/ldv/captures/middle") as r:
        np.testing.assert_array_equal(r.read_raw(0, 2000), _int16(2000, 3))
    with open_capture(drive, group="/ldv/captures/early") as r:
        np.testing.assert_array_equal(r.read_raw(0, 2000), _int16(2000, 5))
    for i in infos:       # every info can be reopened as listed
        with open_capture(i.path, group=i.group) as r:
            assert r.info == i
    # a plain capture file lists itself
    assert list_captures(ext) == [infos[1]]
    # links survive moving the pair to another folder
    moved = tmp_path / "moved"
    moved.mkdir()
    os.replace(drive, moved / "drive.h5")
    os.replace(ext, moved / "ext.h5")
    assert [i.start_time_s for i in list_captures(moved / "drive.h5")] == [1.0, 3.0, 5.0]


def test_missing_linked_file_named(tmp_path):
    drive, ext = _drive(tmp_path)
    ext.unlink()
    with pytest.raises(InputError, match=r"drive\.h5: /ldv/captures/middle: external link to a "
                                         r"missing file \(got 'ext\.h5'\)"):
        list_captures(drive)


def test_overlapping_and_mixed_rate_captures(tmp_path):
    drive = tmp_path / "d.h5"
    with h5py.File(drive, "w") as f:
        caps = f.create_group("ldv/captures")
        write_capture_group(caps.create_group("a"), _int16(2000), **ATTRS)      # 12.5..12.501
        write_capture_group(caps.create_group("b"), _int16(2000),
                            **{**ATTRS, "start_time_s": 12.5005})
    with pytest.raises(InputError, match=r"/ldv/captures/b@start_time_s: captures overlap"):
        list_captures(drive)
    with h5py.File(drive, "a") as f:
        f["ldv/captures/b"].attrs["start_time_s"] = 12.501      # exactly adjacent: fine
    assert len(list_captures(drive)) == 2
    with h5py.File(drive, "a") as f:
        f["ldv/captures/b"].attrs["sample_rate_hz"] = 1e6
    with pytest.raises(InputError, match="mixed sample rates"):
        list_captures(drive)


# --- bad input -------------------------------------------------------------------------------
def _good_h5(path, adc=None, **kw):
    write_capture(path, _int16(1000) if adc is None else adc, **{**ATTRS, **kw})
    return path


def test_missing_file(tmp_path):
    for name in ("none.h5", "none.sigmf-meta", "none.npy"):
        with pytest.raises(InputError, match=f"{name}: no such file"):
            open_capture(tmp_path / name)


def test_not_hdf5_and_truncated(tmp_path):
    bad = tmp_path / "text.h5"
    bad.write_text("hello\n")
    with pytest.raises(InputError, match=r"text\.h5: not a readable HDF5 file"):
        open_capture(bad)
    good = _good_h5(tmp_path / "good.h5", adc=_int16(600_000))
    data = good.read_bytes()
    cut = tmp_path / "cut.h5"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"cut\.h5: .*(truncated|corrupt)"):
        with open_capture(cut) as r:
            r.read(0, r.info.n_samples)


def test_missing_group_dataset_and_attrs(tmp_path):
    p = tmp_path / "g.h5"
    with h5py.File(p, "w") as f:
        f.create_group("other")
    with pytest.raises(InputError, match=r"g\.h5: /capture: missing group"):
        open_capture(p)
    with h5py.File(p, "w") as f:
        f.create_group("capture")
    with pytest.raises(InputError, match=r"/capture/adc: missing dataset"):
        open_capture(p)
    for key in ("sample_rate_hz", "start_time_s", "wavelength_m", "beam_angle_deg"):
        q = _good_h5(tmp_path / f"{key}.h5")
        with h5py.File(q, "a") as f:
            del f["capture"].attrs[key]
        with pytest.raises(InputError, match=rf"{key}\.h5: /capture@{key}: missing attribute"):
            open_capture(q)


@pytest.mark.parametrize("key,value,msg", [
    ("sample_rate_hz", np.nan, "must be finite"),
    ("sample_rate_hz", -2e6, "must be positive"),
    ("sample_rate_hz", 0.0, "must be positive"),
    ("wavelength_m", 1550.0, "wavelength must be in metres"),
    ("beam_angle_deg", 90.0, "beam angle"),
    ("start_time_s", np.inf, "must be finite"),
    ("volts_per_count", 0.0, "must be positive"),
    ("sample_rate_hz", "fast", "must be a number"),
])
def test_bad_attr_values(tmp_path, key, value, msg):
    q = _good_h5(tmp_path / "a.h5")
    with h5py.File(q, "a") as f:
        f["capture"].attrs[key] = value
    with pytest.raises(InputError, match=rf"a\.h5: /capture@{key}: .*{msg}"):
        open_capture(q)


@pytest.mark.parametrize("dtype,shape", [("int64", (100,)), ("float16", (100,)),
                                         ("uint32", (100,)), ("int16", (100, 3)),
                                         ("complex64", (100, 2))])
def test_wrong_dtype(tmp_path, dtype, shape):
    msg = "unsupported samples"
    p = tmp_path / "d.h5"
    with h5py.File(p, "w") as f:
        g = f.create_group("capture")
        g.create_dataset("adc", data=np.zeros(shape, dtype=dtype))
        g.attrs.update(ATTRS)
    with pytest.raises(InputError, match=rf"/capture/adc: {msg} .*\(got '{dtype}"):
        open_capture(p)
    np.save(tmp_path / "d.npy", np.zeros(shape, dtype=dtype))
    (tmp_path / "d.json").write_text(json.dumps(ATTRS))
    with pytest.raises(InputError, match=rf"d\.npy: samples: {msg}"):
        open_capture(tmp_path / "d.npy")


def test_empty_and_2d(tmp_path):
    p = tmp_path / "e.h5"
    with h5py.File(p, "w") as f:
        g = f.create_group("capture")
        g.create_dataset("adc", shape=(0,), dtype="int16")
        g.attrs.update(ATTRS)
    with pytest.raises(InputError, match=r"e\.h5: /capture/adc: empty capture"):
        open_capture(p)
    with h5py.File(p, "w") as f:
        g = f.create_group("capture")
        g.create_dataset("adc", shape=(10, 3), dtype="int16")
        g.attrs.update(ATTRS)
    with pytest.raises(InputError, match=r"\(N, 2\) I/Q pairs"):
        open_capture(p)
    with pytest.raises(InputError, match="empty capture"):
        write_capture(tmp_path / "w.h5", np.zeros(0, np.int16), **ATTRS)
    assert not (tmp_path / "w.h5").exists()


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_nan_sample_found_while_streaming(tmp_path, fmt):
    adc = _float32(20_000)
    path = tmp_path / FORMATS[fmt]
    write_capture(path, adc, **ATTRS)
    # poke a NaN into the stored file behind the writer's back
    if fmt == "hdf5":
        with h5py.File(path, "a") as f:
            f["capture/adc"][15_000] = np.nan
    else:
        data = path.with_suffix(".sigmf-data") if fmt == "sigmf" else path
        mm = np.memmap(data, dtype="<f4", mode="r+",
                       offset=0 if fmt == "sigmf" else data.stat().st_size - 4 * adc.size)
        mm[15_000] = np.inf
        mm.flush()
        del mm
    with open_capture(path) as r:               # opening does not scan the samples ...
        r.read(0, 10_000)
        with pytest.raises(InputError, match=r"non-finite sample at index 15000"):
            for _ in r.iter_chunks(4096):       # ... streaming finds it
                pass


def test_writer_refuses_nan_and_leaves_nothing(tmp_path):
    bad = _float32(1000)
    bad[500] = np.nan
    for name in FORMATS.values():
        with pytest.raises(InputError, match="non-finite sample at index 1500"):
            with CaptureWriter(tmp_path / name, **ATTRS) as w:
                w.append(_float32(1000))
                w.append(bad)
    assert list(tmp_path.iterdir()) == []


def test_sigmf_bad_inputs(tmp_path):
    write_capture(tmp_path / "r.sigmf-meta", _int16(1000), **ATTRS)
    meta = json.loads((tmp_path / "r.sigmf-meta").read_text())

    def put(m):
        (tmp_path / "r.sigmf-meta").write_text(json.dumps(m))

    m = json.loads(json.dumps(meta))
    m["global"]["core:datatype"] = "cu16_le"
    put(m)
    with pytest.raises(InputError, match=r"core:datatype: unsupported SigMF datatype"):
        open_capture(tmp_path / "r.sigmf-meta")
    m = json.loads(json.dumps(meta))
    del m["global"]["ldv:wavelength_m"]
    put(m)
    with pytest.raises(InputError, match=r"r\.sigmf-meta: ldv:wavelength_m: missing attribute"):
        open_capture(tmp_path / "r.sigmf-meta")
    m = json.loads(json.dumps(meta))
    m["global"]["core:sample_rate"] = "fast"
    put(m)
    with pytest.raises(InputError, match=r"invalid SigMF metadata: 'fast' is not of type"):
        open_capture(tmp_path / "r.sigmf-meta")
    m = json.loads(json.dumps(meta))
    m["global"]["core:extensions"] = []          # undeclared ldv: namespace: read leniently
    put(m)
    with open_capture(tmp_path / "r.sigmf-meta") as r:
        assert r.info.wavelength_m == 1.55e-6
    (tmp_path / "r.sigmf-meta").write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        open_capture(tmp_path / "r.sigmf-meta")
    put(meta)
    with open(tmp_path / "r.sigmf-data", "ab") as fp:
        fp.write(b"\x00")                          # half a sample: truncated/corrupt
    with pytest.raises(InputError, match=r"r\.sigmf-data: .*whole number"):
        open_capture(tmp_path / "r.sigmf-meta")


def test_npy_missing_sidecar(tmp_path):
    np.save(tmp_path / "a.npy", _int16(100))
    with pytest.raises(InputError, match=r"a\.npy: sample_rate_hz: missing attribute; give it "
                       r"with --sample-rate \(Hz\)"):
        open_capture(tmp_path / "a.npy")
    (tmp_path / "a.json").write_text(json.dumps({**ATTRS, "sample_rate_hz": -1}))
    with pytest.raises(InputError, match=r"a\.json: sample_rate_hz: .*positive"):
        open_capture(tmp_path / "a.npy")


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_large_capture_streams_in_bounded_memory(tmp_path, fmt):
    """A 64 MiB capture read chunk by chunk: peak traced memory stays ~ one chunk."""
    import tracemalloc

    path = tmp_path / FORMATS[fmt]
    block = np.arange(1 << 20, dtype=np.int16)
    with CaptureWriter(path, volts_per_count=1e-3, **ATTRS) as w:
        for _ in range(32):
            w.append(block)
    tracemalloc.start()
    with open_capture(path) as r:
        total = 0.0
        for _, c in r.iter_chunks(1 << 18):
            total += float(c[-1])
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert total == pytest.approx(32 * 4 * float(np.float32(block[(1 << 18) - 1]) *
                                                 np.float32(1e-3)), rel=1e-6)
    assert peak < 8 * (1 << 20)                    # < 8 MiB for 64 MiB of samples


def test_cli_bad_input_exit_2_one_line(tmp_path):
    out = tmp_path / "o.h5"
    r = subprocess.run([sys.executable, "-m", "nav.cli", "simulate", "capture", "-o", str(out),
                        "--duration", "0.01", "--sample-rate", "1e6", "--speed", "20"],
                       capture_output=True, text=True)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "sample rate too low" in lines[0] and "1000000.0" in lines[0]
    assert not out.exists() and list(tmp_path.iterdir()) == []
    r = subprocess.run([sys.executable, "-m", "nav.cli", "simulate", "capture", "-o", str(out),
                        "--speed-profile", str(tmp_path / "nope.csv")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "nope.csv: --speed-profile: no such file" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not out.exists()


def test_nan_samples_make_an_invalid_frame_not_an_error(tmp_path):
    """A NaN in one frame: ``ldv process`` succeeds, that frame invalid (reason 8)."""
    p = tmp_path / "cap.h5"
    adc = _float32(400_000)
    write_capture(p, adc, **{**ATTRS, "sample_rate_hz": 20e6})
    with h5py.File(p, "a") as f:
        f["capture/adc"][300_000] = np.nan
    out = tmp_path / "track.h5"
    r = subprocess.run([sys.executable, "-m", "nav.cli", "process", str(p), "-o", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    with h5py.File(out) as f:
        reason = f["track/reason"][()]
        assert reason[0] == 8 and not f["track/valid"][0]


@pytest.mark.parametrize("case", ["text", "int64", "no_rate", "empty"])
def test_bad_capture_through_ldv_process(tmp_path, case):
    """A bad capture stops ``ldv process`` with exit 2, one line naming file and field."""
    p = tmp_path / "cap.h5"
    if case == "text":
        p.write_text("not hdf5\n")
        want = "cap.h5: not a readable HDF5 file"
    else:
        with h5py.File(p, "w") as f:
            g = f.create_group("capture")
            g.create_dataset("adc", data=np.zeros(0 if case == "empty" else 1000,
                                                  "int64" if case == "int64" else "int16"))
            g.attrs.update({k: v for k, v in ATTRS.items()
                            if not (case == "no_rate" and k == "sample_rate_hz")})
        want = {"int64": "cap.h5: /capture/adc: unsupported samples",
                "no_rate": "cap.h5: /capture@sample_rate_hz: missing attribute",
                "empty": "cap.h5: /capture/adc: empty capture"}[case]
    out = tmp_path / "track.h5"
    r = subprocess.run([sys.executable, "-m", "nav.cli", "process", str(p), "-o", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("ldv: error:")]
    assert len(lines) == 1 and want in lines[0], r.stderr
    assert not out.exists()
