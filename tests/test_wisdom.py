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
from ldvsig import wisdom
from ldvsig.spectrum import Welch
x = (np.random.default_rng(3).standard_normal((3, 20000)) * 900).astype(np.int16)
tuned = sys.argv[2] == "tuned"
w = Welch(1e6, nperseg=512, planner_effort="FFTW_PATIENT" if tuned else "FFTW_ESTIMATE",
          cached_plan=tuned)
timed = []
if tuned:  # record whether this process timed a plan or rebuilt it from the cache
    real = wisdom.cached_plan
    def spy(build, **kw):
        return real(lambda flags: (timed.append("FFTW_WISDOM_ONLY" not in flags),
                                   build(flags))[1], **kw)
    import ldvsig.wisdom as m
    m.cached_plan = spy
np.save(sys.argv[1], w(x))
print("timed" if any(timed) else "from-cache")
"""


def test_tuned_plans_agree_to_the_bit_across_processes(tmp_path):
    import subprocess
    import sys

    import numpy as np

    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache"))
    out, how = {}, {}
    for name, plan in (("a", "tuned"), ("b", "tuned"), ("e", "estimate")):
        f = tmp_path / f"{name}.npy"
        how[name] = subprocess.run([sys.executable, "-c", _PSD_CHILD, str(f), plan], env=env,
                                   check=True, capture_output=True, text=True).stdout.strip()
        out[name] = np.load(f)
    assert (tmp_path / "cache" / "ldv-workbench" / "fftw_wisdom.json").exists()
    assert how["a"] == "timed" and how["b"] == "from-cache"   # timed once, by the first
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


_SAVER_CHILD = """
import sys, pyfftw
from ldvsig import wisdom
prev = wisdom.load_wisdom()
a = pyfftw.empty_aligned((4, 300), dtype="float32")
pyfftw.builders.rfft(a, planner_effort="FFTW_ESTIMATE")     # this run's own wisdom grows
print("ready", flush=True)
sys.stdin.readline()                                        # meanwhile another run records
print(wisdom.save_wisdom(prev), flush=True)                 # the end-of-run save
"""

_PLAN_CHILD = """
import sys, pyfftw
from ldvsig import wisdom
n, mode = int(sys.argv[1]), sys.argv[2]
a = pyfftw.empty_aligned((8, n), dtype="float32")
o = pyfftw.empty_aligned((8, n // 2 + 1), dtype="complex64")
build = lambda flags: pyfftw.FFTW(a, o, axes=(-1,), flags=tuple(flags) + ("FFTW_DESTROY_INPUT",))
if mode == "plan":
    wisdom.cached_plan(build, effort="FFTW_PATIENT")
else:  # check: the cache alone must hold the timed plan
    wisdom.load_wisdom()
    build(("FFTW_WISDOM_ONLY", "FFTW_PATIENT"))
"""


def test_an_end_of_run_save_keeps_what_other_runs_recorded(tmp_path):
    import subprocess
    import sys

    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache"))
    subprocess.run([sys.executable, "-c", _PLAN_CHILD, "320", "plan"], env=env, check=True)
    saver = subprocess.Popen([sys.executable, "-c", _SAVER_CHILD], env=env, text=True,
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    assert saver.stdout.readline().strip() == "ready"
    subprocess.run([sys.executable, "-c", _PLAN_CHILD, "448", "plan"], env=env, check=True)
    out, _ = saver.communicate("go\n", timeout=60)
    assert out.strip() == "True"
    for n in ("320", "448"):   # both timed plans survive the saver's write
        subprocess.run([sys.executable, "-c", _PLAN_CHILD, n, "check"], env=env, check=True)


def test_a_lock_held_elsewhere_is_waited_for_then_given_up(tmp_path, monkeypatch):
    import fcntl
    import time

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    path = wisdom.wisdom_path()
    path.parent.mkdir(parents=True)
    with open(str(path) + ".lock", "w") as f:
        os.chmod(f.name, 0o600)
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)      # a stopped process holding the lock
        t0 = time.monotonic()
        with wisdom._lock(path, wait_s=0.3):
            waited = time.monotonic() - t0
    assert waited >= 0.3                              # waited, then ran without the lock
    os.chmod(str(path) + ".lock", 0o666)             # a lock anybody may write: not used
    tried = []
    monkeypatch.setattr(fcntl, "flock", lambda *a: tried.append(a))
    with wisdom._lock(path):
        pass
    assert tried == []
    os.chmod(str(path) + ".lock", 0o600)             # the user's own again: locked
    with wisdom._lock(path):
        pass
    assert len(tried) == 1
