"""Outputs never destroy a user's files; every output-path problem is one line, exit 2;
SIGTERM and SIGINT leave nothing half-written.  All through the ``ldv`` command."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ldvsig.atomic import TEMP_PREFIX
from nav.result import save_nav

ENV = dict(os.environ, MPLBACKEND="Agg")


def ldv(*argv, cwd=None):
    return subprocess.run([sys.executable, "-m", "nav.cli", *map(str, argv)],
                          capture_output=True, text=True, cwd=cwd, env=ENV)


def one_line_error(r, *words):
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ldv"), r.stderr
    assert "Traceback" not in r.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def no_temporaries(folder):
    left = [p for p in Path(folder).rglob("*") if p.name.startswith((TEMP_PREFIX, "."))]
    assert left == [], left


@pytest.fixture(scope="module")
def navfile(tmp_path_factory):
    from test_report import _nav, _write_drive

    d = tmp_path_factory.mktemp("nav")
    _write_drive(d / "drive.h5")
    save_nav(d / "ins.h5", _nav(7.0))
    return d / "ins.h5", d / "drive.h5"


def test_report_never_deletes_user_files(tmp_path, navfile):
    nav, drive = navfile
    out = tmp_path / "mydir"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    one_line_error(ldv("report", nav, "--drive", drive, "-o", out), "not empty", "--force")
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    r = ldv("report", nav, "--drive", drive, "-o", out, "--force")
    assert r.returncode == 0, r.stderr
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "summary.md").exists() and (out / "map.png").exists()
    # a second forced run replaces its own files, still nothing else
    (out / "map.png").write_bytes(b"old")
    assert ldv("report", nav, "--drive", drive, "-o", out, "--force").returncode == 0
    assert (out / "map.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "notes.txt").read_text() == "mine"
    no_temporaries(tmp_path)


def test_demo_refuses_a_folder_with_user_files(tmp_path):
    out = tmp_path / "mydemo"
    out.mkdir()
    (out / "thesis.tex").write_text("keep")
    one_line_error(ldv("demo", "--quick", "-o", out), "not empty", "--force")
    assert [p.name for p in out.iterdir()] == ["thesis.tex"]


def test_folder_output_never_replaces_a_file(tmp_path, navfile):
    nav, drive = navfile
    tr = tmp_path / "tr.h5"
    tr.write_bytes(nav.read_bytes())
    for extra in ((), ("--force",)):
        one_line_error(ldv("report", nav, "-o", tr, *extra), "not a folder")
        assert tr.read_bytes() == nav.read_bytes()


def test_output_dot(tmp_path, navfile):
    nav, drive = navfile
    here = tmp_path / "here"
    here.mkdir()
    (here / "thesis.tex").write_text("x")
    one_line_error(ldv("report", nav, "-o", ".", cwd=here), "not empty")
    r = ldv("report", nav, "-o", ".", "--force", cwd=here)
    assert r.returncode == 0, r.stderr
    assert (here / "thesis.tex").read_text() == "x" and (here / "summary.md").exists()
    no_temporaries(tmp_path)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert ldv("report", nav, "-o", ".", cwd=empty).returncode == 0   # empty: no --force needed
    assert (empty / "summary.md").exists()
    no_temporaries(tmp_path)


def test_output_path_problems_are_one_line(tmp_path, navfile):
    nav, drive = navfile
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    cases = [
        (("navigate", drive, "-o", "/sys/nav.h5"), "cannot write"),            # system folder
        (("navigate", drive, "-o", "/proc/nope/nav.h5"), "cannot write"),
        (("navigate", drive, "-o", tmp_path / "afile" / "nav.h5"), "parent"),  # parent a file
        (("navigate", drive, "-o", tmp_path / "adir"), "is a folder"),        # folder for a file
        (("navigate", drive, "-o", tmp_path / "x.txt"), ".h5"),               # wrong suffix
        (("simulate", "capture", "-o", tmp_path / "x.txt"), ".sigmf-meta"),
        (("report", nav, "-o", "/sys/rep"), "cannot write"),
        (("report", nav, "-o", tmp_path / "afile" / "rep"), "parent"),
        (("plot", "track", nav, "-o", tmp_path / "fig.h5"), ".png"),
        (("calibrate", "road", drive, "-o", tmp_path / "cal.txt"), ".json"),
        (("navigate", drive, "-o", drive), "input"),                          # its own input
        (("process", drive, "-o", nav), "not a track file"),                  # another kind
    ]
    for argv, word in cases:
        one_line_error(ldv(*argv), word)
    assert (tmp_path / "afile").read_text() == "x"
    assert list((tmp_path / "adir").iterdir()) == []
    assert not (tmp_path / "x.txt").exists()


def _wait_for(pred, proc, timeout=60.0):
    t0 = time.monotonic()
    while not pred():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout, "the run never got going"
        time.sleep(0.05)


def _foreground_signals():
    """In the child: SIGINT as in a foreground terminal.  A test run started in the
    background by a non-interactive shell (``cmd &``) inherits SIGINT ignored, and a
    command that starts with SIGINT ignored rightly keeps ignoring it."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_mid_file_leaves_nothing(tmp_path, sig):
    proc = subprocess.Popen([sys.executable, "-m", "nav.cli", "simulate", "capture", "-o",
                             str(tmp_path / "big.h5"), "--duration", "20", "--sample-rate",
                             "1e6", "--speed", "2"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=ENV,
                            preexec_fn=_foreground_signals)

    def temp_growing():
        tmps = list(tmp_path.glob(TEMP_PREFIX + "*"))
        return bool(tmps) and tmps[0].stat().st_size > 1_000_000
    _wait_for(temp_growing, proc, 120)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == (143 if sig == signal.SIGTERM else 130), err
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_sigterm_mid_demo_leaves_nothing(tmp_path):
    out = tmp_path / "mydemo"
    out.mkdir()
    (out / "thesis.tex").write_text("keep")
    proc = subprocess.Popen([sys.executable, "-m", "nav.cli", "demo", "--quick", "--force",
                             "-o", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=ENV)
    # wait until the raw captures are being written into the hidden work folder
    _wait_for(lambda: any(p.suffix == ".h5" for p in out.rglob("*.ldv/*")), proc, 120)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert "terminated" in err and "Traceback" not in err
    assert [p.name for p in out.iterdir()] == ["thesis.tex"]
    assert list(tmp_path.iterdir()) == [out]
