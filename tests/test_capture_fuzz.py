"""Fuzzed capture readers: every malformed file is one clear InputError, never a traceback.

Valid files of every format are written by the project, then corrupted
(truncated, bytes overwritten, bytes inserted) by ``hypothesis``; scope-style
text files are also generated from scratch.  Opening and reading the whole
capture must either work or raise :class:`ldvsig.errors.InputError` whose
one-line message names the file; through the CLI (``ldv process``, in
process) the same files give exit status 2 and exactly one ``ldv: error:``
line on stderr.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from ldvsig.capture import CaptureOptions, open_capture, write_capture  # noqa: E402
from ldvsig.errors import InputError  # noqa: E402

ATTRS = dict(sample_rate_hz=1.0e5, start_time_s=0.0, wavelength_m=1.55e-6, beam_angle_deg=80.0)
OPTS = CaptureOptions(wavelength_m=1.55e-6, beam_angle_deg=80.0)
SETTINGS = settings(max_examples=30, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])


def _read_all(path, options=OPTS):
    """Open and read every sample; return the message of the InputError, or None."""
    try:
        with open_capture(path, options=options) as r:
            n = r.info.n_samples
            for a in range(0, n, 4096):
                r.read(a, min(4096, n - a))
    except InputError as e:
        msg = str(e)
        assert "\n" not in msg, msg
        # the file (or its companion: NAME.sigmf-data, NAME.bin.json) is named
        assert e.path is not None and e.path in msg, msg
        assert Path(e.path).name.split(".")[0] == path.name.split(".")[0], msg
        return msg
    return None


def _cli(argv):
    """Run ``ldv`` in this process; (status, stderr)."""
    from nav import cli

    err = io.StringIO()
    with contextlib.redirect_stderr(err), pytest.raises(SystemExit) as ex:
        cli.main([str(a) for a in argv])
    return ex.value.code, err.getvalue()


def _valid_file(tmp_path, ext, name):
    rng = np.random.default_rng(1)
    x = rng.integers(-2000, 2000, 600).astype(np.int16)
    if name == "ci16":
        x = x.reshape(300, 2)
    elif name == "float32":
        x = x.astype(np.float32) / 1000
    p = tmp_path / f"c.{ext}"
    write_capture(p, x, dtype=name, volts_per_count=1e-4 if name != "float32" else None,
                  **ATTRS)
    data = p.with_suffix(".sigmf-data") if ext == "sigmf-meta" else p
    return p, data


# (SigMF's schema validation costs ~0.2 s a file: one sample type there)
CASES = [(e, n) for e in ("csv", "wav", "tdms", "bin", "npy", "h5")
         for n in ("int16", "ci16", "float32")] + [("sigmf-meta", "ci16")]


@pytest.mark.parametrize("ext,name", CASES)
@SETTINGS
@given(data=st.data())
def test_corrupted_files_give_one_input_error(tmp_path_factory, ext, name, data):
    tmp = tmp_path_factory.mktemp("fz")
    path, target = _valid_file(tmp, ext, name)
    if ext == "bin" and data.draw(st.booleans()):
        target = target.with_name(target.name + ".json")  # corrupt the sidecar instead
    blob = bytearray(target.read_bytes())
    kind = data.draw(st.sampled_from(["truncate", "overwrite", "insert", "empty"]))
    if kind == "truncate":
        blob = blob[:data.draw(st.integers(0, max(len(blob) - 1, 0)))]
    elif kind == "overwrite":
        for _ in range(data.draw(st.integers(1, 8))):
            i = data.draw(st.integers(0, len(blob) - 1))
            blob[i] = data.draw(st.integers(0, 255))
    elif kind == "insert":
        i = data.draw(st.integers(0, len(blob)))
        blob[i:i] = data.draw(st.binary(min_size=1, max_size=16))
    else:
        blob = bytearray()
    target.write_bytes(bytes(blob))
    _read_all(path)


_FIELD = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                   st.integers(-10 ** 6, 10 ** 6).map(str),
                   st.sampled_from(["Time", "CH1", "(us)", "(mV)", "Sample Interval", "", "X",
                                    "Increment", "Start", "Sequence", "Volt", "ldv:dtype",
                                    "ci16", "ldv:sample_rate_hz", "nan", "1e999", '"']),
                   st.text(max_size=6))


@SETTINGS
@given(rows=st.lists(st.lists(_FIELD, min_size=1, max_size=5), min_size=0, max_size=30),
       delim=st.sampled_from([",", "\t", ";"]))
def test_generated_text_files(tmp_path_factory, rows, delim):
    p = tmp_path_factory.mktemp("tx") / "scope.csv"
    p.write_text("\n".join(delim.join(r) for r in rows), encoding="utf-8")
    _read_all(p, CaptureOptions(wavelength_m=1.55e-6, beam_angle_deg=80.0,
                                sample_rate_hz=1e5, start_time_s=0.0))
    _read_all(p)


@pytest.mark.parametrize("ext", ["csv", "wav", "tdms", "bin", "npy", "sigmf-meta", "h5"])
def test_malformed_files_through_cli(tmp_path, ext):
    """Truncated or garbled: ``ldv process`` exits 2 with one ``ldv: error:`` line."""
    path, target = _valid_file(tmp_path, ext, "int16")
    blob = target.read_bytes()
    for k, bad in enumerate([blob[: len(blob) // 3], b"\x00garbage" * 7 + blob[40:], b""]):
        target.write_bytes(bad)
        out = tmp_path / f"t{k}.h5"
        status, err = _cli(["process", path, "-o", out, "--wavelength", "1.55e-6",
                            "--beam-angle", "80"])
        lines = [ln for ln in err.splitlines() if ln.startswith("ldv: error:")]
        assert status == 2 and len(lines) == 1 and "Traceback" not in err, err
        assert not out.exists()
