"""FFTW wisdom cache: FFTW's own text, no pickle; tampered files are ignored, never run."""

import json
import os
import pickle

import pyfftw

from ldvsig import wisdom


def test_round_trip_and_no_pickle(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    a = pyfftw.empty_aligned(1000, dtype="float64")
    pyfftw.builders.rfft(a, planner_effort="FFTW_ESTIMATE")
    assert wisdom.save_wisdom(None)
    p = wisdom.wisdom_path()
    assert p.suffix == ".json" and oct(p.stat().st_mode & 0o777) == "0o600"
    d = json.loads(p.read_text())
    assert len(d["wisdom"]) == 3 and d["wisdom"][0].startswith("(fftw")
    got = wisdom.load_wisdom()
    assert isinstance(got, tuple) and len(got) == 3 and got[0].startswith(b"(fftw")


def test_tampered_or_foreign_files_are_ignored(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    p = wisdom.wisdom_path()
    p.parent.mkdir(parents=True)
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    p.write_bytes(pickle.dumps(Evil()))              # a pickle payload: not even parsed
    assert wisdom.load_wisdom() is None and not marker.exists()
    p.write_text(json.dumps({"format": wisdom.FORMAT, "wisdom": ["rm -rf /", "", ""]}))
    assert wisdom.load_wisdom() is None
    p.write_text(json.dumps({"format": wisdom.FORMAT, "wisdom": ["(fftw-3 junk", "", ""]}))
    wisdom.load_wisdom()                              # FFTW's parser rejects it; no exception
    os.chmod(p, 0o666)                                # writable by others: not trusted
    p.write_text(json.dumps({"format": wisdom.FORMAT,
                             "wisdom": [w.decode() for w in pyfftw.export_wisdom()]}))
    os.chmod(p, 0o666)
    assert wisdom.load_wisdom() is None


def _spy(calls, a, o):
    def build(flags):
        calls.append(tuple(flags))
        return pyfftw.FFTW(a, o, axes=(-1,), flags=tuple(flags) + ("FFTW_DESTROY_INPUT",))
    return build


def test_cached_plan_is_timed_once_then_rebuilt_from_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    a = pyfftw.empty_aligned((8, 384), dtype="float32")
    o = pyfftw.empty_aligned((8, 193), dtype="complex64")
    pyfftw.forget_wisdom()
    calls = []
    wisdom.cached_plan(_spy(calls, a, o), effort="FFTW_PATIENT")
    # no wisdom anywhere: tried from wisdom, again under the lock, then timed
    assert calls == [("FFTW_WISDOM_ONLY", "FFTW_PATIENT")] * 2 + [("FFTW_PATIENT",)]
    assert wisdom.wisdom_path().exists()
    pyfftw.forget_wisdom()                 # a new process: only the cache file knows
    calls.clear()
    wisdom.cached_plan(_spy(calls, a, o), effort="FFTW_PATIENT")
    assert calls == [("FFTW_WISDOM_ONLY", "FFTW_PATIENT")] * 2   # rebuilt, not timed
    calls.clear()
    wisdom.cached_plan(_spy(calls, a, o), effort="FFTW_PATIENT")
    assert calls == [("FFTW_WISDOM_ONLY", "FFTW_PATIENT")]       # now in this process


_PSD_CHILD = """
import sys, numpy as np
from ldvsig.spectrum import Welch
x = (np.random.default_rng(3).standard_normal((3, 20000)) * 900).astype(np.int16)
tuned = sys.argv[2] == "tuned"
w = Welch(1e6, nperseg=512, planner_effort="FFTW_PATIENT" if tuned else "FFTW_ESTIMATE",
          cached_plan=tuned)
np.save(sys.argv[1], w(x))
"""


def test_tuned_plans_agree_to_the_bit_across_processes(tmp_path):
    import subprocess
    import sys

    import numpy as np

    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache"))
    out = {}
    for name, plan in (("a", "tuned"), ("b", "tuned"), ("e", "estimate")):
        f = tmp_path / f"{name}.npy"
        subprocess.run([sys.executable, "-c", _PSD_CHILD, str(f), plan], env=env,
                       check=True)
        out[name] = np.load(f)
    assert (tmp_path / "cache" / "ldv-workbench" / "fftw_wisdom.json").exists()
    assert np.array_equal(out["a"], out["b"])       # the second process used the first's plan
    np.testing.assert_allclose(out["a"], out["e"], rtol=2e-6)   # same PSD to float32 rounding


def test_fft_plan_setting_is_checked():
    import pytest

    from ldvsig.errors import InputError
    from ldvsig.pipeline import ProcessConfig, fft_plan_options

    with pytest.raises(InputError, match="fft_plan"):
        ProcessConfig(fft_plan="fastest")
    assert fft_plan_options("estimate", 4096) == {"planner_effort": "FFTW_ESTIMATE"}
    assert fft_plan_options("tuned", 4096)["planner_effort"] == "FFTW_PATIENT"
    assert fft_plan_options("tuned", 65536)["planner_effort"] == "FFTW_MEASURE"
