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
