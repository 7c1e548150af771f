"""``ldv batch`` on a Dask cluster: the same tracks and results as the single-machine
commands, failures per item, resume, and a worker killed mid-batch."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from ldvsig.simulate import write_simulated_capture  # noqa: E402
from nav.batch import check_batch, run_batch, summary_markdown, write_summary  # noqa: E402

SAMPLE = Path(__file__).resolve().parents[1] / "samples" / "capture_small.h5"
TRACK_KEYS = ("t", "f_doppler_hz", "velocity_mps", "valid", "snr_db", "width_hz",
              "velocity_sigma_mps", "detection", "source")


def _ldv(*args, cwd=None):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "nav.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, env=env, timeout=300)


def _same_track(a, b):
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        for k in TRACK_KEYS:
            x, y = fa["track"][k][()], fb["track"][k][()]
            assert x.shape == y.shape, k
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), k
        for k, v in fa["track"].attrs.items():
            assert str(fb["track"].attrs[k]) == str(v), k


@pytest.fixture(scope="module")
def captures(tmp_path_factory):
    """Three 1.2 s captures at 2 MS/s (60 frames each) with different speeds and seeds."""
    d = tmp_path_factory.mktemp("caps")
    paths = []
    for i, v in enumerate((3.0, 3.5, ("ramp", 2.0, 4.0))):
        p = d / f"cap{i}.h5"
        write_simulated_capture(p, duration_s=1.2, sample_rate_hz=2e6, speed_mps=v, seed=10 + i,
                                snr_db=-5.0, wavelength_m=1.55e-6, beam_angle_deg=80.0)
        paths.append(p)
    return paths


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=50)
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


def test_batch_process_equals_ldv_process_and_isolates_failures(tmp_path, captures, client):
    bad = tmp_path / "broken.h5"
    bad.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 40)  # HDF5 signature, truncated
    (tmp_path / "out").mkdir()
    notes = tmp_path / "out" / "notes.txt"
    notes.write_text("mine")
    res = run_batch("process", [*captures, bad], tmp_path / "out", client=client)
    assert [r.status for r in res] == ["done", "done", "done", "failed"]
    assert "broken.h5" in res[3].message and "\n" not in res[3].message
    for cap in captures:  # identical, frame for frame, to the plain command
        ref = tmp_path / f"ref_{cap.stem}.h5"
        r = _ldv("process", cap, "-o", ref)
        assert r.returncode == 0, r.stderr
        _same_track(ref, tmp_path / "out" / f"{cap.stem}.h5")
    assert res[0].figures["frames"] == 60
    csv_path, md_path = write_summary(res, tmp_path / "out")
    rows = csv_path.read_text().splitlines()
    assert len(rows) == 5 and rows[4].split(",")[3] == "failed"
    assert "| cap0 | done | 60 |" in md_path.read_text()
    assert notes.read_text() == "mine"  # never touches what the user put there
    assert not list((tmp_path / "out").glob(".*.h5.*"))  # no temporary left behind


def test_batch_resume_skips_done_and_redoes_changed(tmp_path, captures, client):
    out = tmp_path / "out"
    run_batch("process", captures[:2], out, client=client)
    with pytest.raises(Exception, match="already exists"):
        check_batch("process", captures[:2], out)
    before = (out / "cap1.h5").stat().st_mtime_ns
    res = run_batch("process", captures[:2], out, client=client, resume=True)
    assert [r.status for r in res] == ["skipped", "skipped"]
    assert (out / "cap1.h5").stat().st_mtime_ns == before
    # other options: not the same result, so it is redone
    res = run_batch("process", captures[:1], out, options=["--min-speed", "1.0"],
                    client=client, resume=True)
    assert res[0].status == "done"
    state = json.loads((out / ".ldv-batch.json").read_text())
    assert state["cap0"]["options"] == ["--min-speed", "1.0"]
    # a truncated output is not "done"
    (out / "cap1.h5").write_bytes(b"junk")
    res = run_batch("process", captures[1:2], out, client=client, resume=True)
    assert res[0].status == "done"
    assert "| cap1 | done |" in summary_markdown(res)


def test_worker_killed_mid_batch_same_result(tmp_path, captures):
    """A worker process killed while tasks run: its tasks are redone, the result is the same."""
    from distributed import Client, LocalCluster

    ref = tmp_path / "ref"
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=50)
    client = Client(cluster)
    try:
        run_batch("process", captures, ref, client=client)
        pids = list(client.run(os.getpid).values())
        killed = []

        def killer():
            # wait for the batch to be under way (first state record), then kill a worker
            state = tmp_path / "out" / ".ldv-batch.json"
            t0 = time.time()
            while not state.exists() and time.time() - t0 < 60:
                time.sleep(0.01)
            os.kill(pids[0], signal.SIGKILL)
            killed.append(pids[0])

        th = threading.Thread(target=killer)
        th.start()
        inputs = [*captures, *captures]  # six items: the batch is still running when killed
        copies = []
        for i, c in enumerate(inputs):
            p = tmp_path / "in" / f"k{i}_{c.name}"
            p.parent.mkdir(exist_ok=True)
            p.write_bytes(c.read_bytes())
            copies.append(p)
        res = run_batch("process", copies, tmp_path / "out", client=client)
        th.join()
    finally:
        client.close()
        cluster.close()
    assert killed
    assert [r.status for r in res] == ["done"] * 6
    for i, c in enumerate(inputs):
        with h5py.File(ref / f"{c.stem}.h5") as fa, \
                h5py.File(tmp_path / "out" / f"k{i}_{c.stem}.h5") as fb:
            for k in TRACK_KEYS:
                x, y = fa["track"][k][()], fb["track"][k][()]
                assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), k
    assert not list((tmp_path / "out").glob(".*.h5.*"))


def test_batch_cli_one_line_errors(tmp_path, captures):
    r = _ldv("batch", "process", captures[0], "-o", tmp_path / "o",
             "--options=--min-speed nope")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "min-speed" in r.stderr
    assert not (tmp_path / "o").exists()  # checked before anything was made
    a = tmp_path / "a" / "x.h5"
    b = tmp_path / "b" / "x.h5"
    for p in (a, b):
        p.parent.mkdir()
        p.write_bytes(SAMPLE.read_bytes())
    r = _ldv("batch", "process", a, b, "-o", tmp_path / "o")
    assert r.returncode == 2 and "collide" in r.stderr and "Traceback" not in r.stderr


def test_batch_navigate_cli_summary(tmp_path):
    from nav.sim.drive import write_simulated_drive

    drives = []
    for s in (1, 2):
        p = tmp_path / f"drive{s}.h5"
        write_simulated_drive(p, scenario="short", imu="paper", seed=s, duration_s=90.0)
        drives.append(p)
    r = _ldv("batch", "navigate", *drives, "-o", tmp_path / "nav", "--workers", "2",
             "--options=--mode ins+ldv")
    assert r.returncode == 0, r.stderr
    for s, d in zip((1, 2), drives, strict=True):  # the same result as ldv navigate
        ref = tmp_path / f"ref{s}.nav.h5"
        q = _ldv("navigate", d, "-o", ref, "--mode", "ins+ldv")
        assert q.returncode == 0, q.stderr
        with h5py.File(ref) as fa, h5py.File(tmp_path / "nav" / f"drive{s}.nav.h5") as fb:
            for k in ("t", "lla", "vel_enu", "att_deg", "ldv_scale_error"):
                assert np.array_equal(fa["nav"][k][()], fb["nav"][k][()]), k
    md = (tmp_path / "nav" / "summary.md").read_text()
    assert "| drive1 | done | ins+ldv |" in md and "truth" in md
    rows = (tmp_path / "nav" / "summary.csv").read_text().splitlines()
    head = rows[0].split(",")
    row = dict(zip(head, rows[1].split(","), strict=True))
    assert 0.0 < float(row["max_error_m"]) < 20.0 and float(row["distance_m"]) > 100.0


def test_blocks_anywhere_same_track(captures, client):
    """Blocks of any size, analysed in other processes, give the track of the local run."""
    from ldvsig.pipeline import ProcessConfig, process_capture

    cfg = ProcessConfig(max_speed_mps=4.3)
    ref = process_capture(captures[2], cfg)
    ex = client.get_executor()
    for task_s in (0.1, 1.0, 10.0):  # one block, two blocks, the whole capture per task
        got = process_capture(captures[2], cfg, executor=ex, task_s=task_s, in_flight=3)
        for k in ("t", "velocity_mps", "valid", "snr_db", "width_hz", "velocity_sigma_mps"):
            assert np.array_equal(getattr(ref, k), getattr(got, k), equal_nan=True), k
    assert ref.valid.mean() > 0.9
