"""The live path: ``ldv live`` equals ``ldv process``; bad sources; SIGTERM; JSON lines."""

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import h5py
import numpy as np
import pytest

from ldvsig.live import STATUS, LiveTrack, stream_info
from ldvsig.pipeline import ProcessConfig, fit_max_speed, process_capture
from ldvsig.simulate import simulate_capture, write_simulated_capture
from ldvsig.stream import encode_header, open_source

FS = 2e6
GEOM = {"wavelength_m": 1.55e-6, "beam_angle_deg": 80.0}
SPEC = ("t", "f_doppler_hz", "velocity_mps", "valid", "snr_db", "width_hz",
        "velocity_sigma_mps", "detection", "source")
LDV = [sys.executable, "-c", "import nav.cli; nav.cli.main()"]


def _cli(*args):
    return " ".join([f"'{sys.executable}' -c 'import nav.cli; nav.cli.main()'"]
                    + [f"'{a}'" for a in args])


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    """1 s at 2 MS/s: an accelerating line (1 -> 3.5 m/s) with a dropout."""
    path = tmp_path_factory.mktemp("live") / "cap.h5"
    write_simulated_capture(path, duration_s=1.0, sample_rate_hz=FS,
                            speed_mps=("ramp", 1.0, 3.5), dropouts=[(0.4, 0.5)], seed=5,
                            **GEOM)
    return path


def _swmr(path):
    return h5py.File(path, "r", libver="latest", swmr=True)


def test_live_track_through_a_pipe_equals_ldv_process(capture, tmp_path):
    """The same samples through stdin and a named pipe give the ldv process track, frame
    for frame; the JSON lines carry the same rows, one per frame, flushed as they come."""
    ref = process_capture(capture, fit_max_speed(ProcessConfig(),
                                                 [stream_info(_meta_of(capture))]))
    assert 0.8 < ref.valid.mean() < 0.98  # the dropout's frames are invalid
    out = tmp_path / "live.h5"
    cmd = (_cli("simulate", "capture", "--stream", "--replay", capture, "-o", "-",
                "--realtime", "0") + " | " + _cli("live", "--input", "-", "-o", out, "--jsonl"))
    p = subprocess.run(cmd, shell=True, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    with _swmr(out) as f:
        g = f["track"]
        assert g["t"].shape == (len(ref),)
        # the decisions are the same, frame for frame; the numbers to rounding (vectorised
        # maths over blocks of 1 and of 25 frames may round differently in the last bits)
        np.testing.assert_array_equal(g["t"][()], ref.t)
        np.testing.assert_array_equal(g["valid"][()], ref.valid)
        for key in ("f_doppler_hz", "velocity_mps", "snr_db", "width_hz",
                    "velocity_sigma_mps"):  # (sigma: the chirp term revised in the file)
            np.testing.assert_allclose(g[key][()], getattr(ref, key), rtol=1e-9, atol=0,
                                       err_msg=key)
        assert g.attrs["frame_len"] == ref.attrs["frame_len"]
        assert g.attrs["nperseg"] == ref.attrs["nperseg"]
        status = f["live/status"][()]
    np.testing.assert_array_equal(status == 0, ref.valid)
    rows = [json.loads(s) for s in p.stdout.splitlines()]
    first = [r for r in rows if not r.get("revised")]
    assert len(first) == len(ref)                # one line per frame as it is decided ...
    assert {"t", "velocity_mps", "valid", "status", "reason"} <= set(first[0])
    np.testing.assert_array_equal([r["frame"] for r in first], np.arange(len(ref)))
    np.testing.assert_array_equal([r["t"] for r in first], ref.t)
    final = {r["frame"]: r for r in rows}       # ... and again when a new track's
    assert any(r.get("revised") for r in rows)  # confirmation validates its first frames
    np.testing.assert_array_equal([final[k]["valid"] for k in range(len(ref))], ref.valid)
    v = np.array([np.nan if final[k]["velocity_mps"] is None else final[k]["velocity_mps"]
                  for k in range(len(ref))])
    np.testing.assert_allclose(v, ref.velocity_mps, rtol=1e-12, atol=0)
    assert all(r["status"] in STATUS.values() for r in rows)

    # a named pipe, raw samples without a header (attributes from the flags), frames
    # analysed in pairs
    fifo = tmp_path / "adc.fifo"
    os.mkfifo(fifo)
    out2 = tmp_path / "live2.h5"
    live = subprocess.Popen(LDV + ["live", "-i", str(fifo), "-o", str(out2), "--dtype",
                                   "int16", "--sample-rate", str(FS), "--wavelength", "1.55e-6",
                                   "--beam-angle", "80", "--batch", "2"],
                            stderr=subprocess.PIPE, text=True)
    with h5py.File(capture) as f, open(fifo, "wb") as w:
        w.write(f["capture/adc"][()].astype("<i2").tobytes())
    assert live.wait(timeout=60) == 0, live.stderr.read()
    with _swmr(out2) as f:
        np.testing.assert_array_equal(f["track/valid"][()], ref.valid)
        np.testing.assert_allclose(f["track/velocity_mps"][()], ref.velocity_mps, rtol=1e-12,
                                   atol=0)


def test_quiet_silences_messages_not_the_data_on_stdout(capture, tmp_path):
    """``--quiet`` means no chatter: the samples of ``-o -`` and the ``--jsonl`` rows are
    the commands' output and still flow (they were swallowed once)."""
    ref = process_capture(capture, fit_max_speed(ProcessConfig(),
                                                 [stream_info(_meta_of(capture))]))
    out = tmp_path / "quiet.h5"
    cmd = (_cli("simulate", "capture", "--stream", "--replay", capture, "-o", "-",
                "--realtime", "0", "--quiet") + " | "
           + _cli("live", "--input", "-", "-o", out, "--jsonl", "--quiet"))
    p = subprocess.run(cmd, shell=True, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    rows = [json.loads(s) for s in p.stdout.splitlines()]   # nothing but JSON rows
    assert len([r for r in rows if not r.get("revised")]) == len(ref)
    with _swmr(out) as f:
        np.testing.assert_array_equal(f["track/valid"][()], ref.valid)


def _meta_of(path):
    with h5py.File(path) as f:
        a = f["capture"].attrs
        return {"dtype": "int16", "sample_rate_hz": float(a["sample_rate_hz"]),
                "wavelength_m": float(a["wavelength_m"]),
                "beam_angle_deg": float(a["beam_angle_deg"]), "start_time_s": 0.0}


def test_jsonl_into_a_pipe_closed_early(capture, tmp_path):
    """``ldv live ... --jsonl | head -1``: without a track file the lines are the only
    product, so the reader going away ends the run, quietly, status 141; with ``-o`` the
    track is still recorded to the end (status 0)."""
    src = _cli("simulate", "capture", "--stream", "--replay", capture, "-o", "-",
               "--realtime", "0")
    for extra, want in (((), 141), (("-o", str(tmp_path / "t.h5")), 0)):
        cmd = (src + " | " + _cli("live", "--input", "-", "--jsonl", *extra)
               + " | head -1; echo status ${PIPESTATUS[1]} >&2")
        p = subprocess.run(cmd, shell=True, executable="/bin/bash", capture_output=True,
                           text=True, timeout=120)
        assert json.loads(p.stdout.splitlines()[0])["frame"] == 0
        assert f"status {want}" in p.stderr, p.stderr
        assert "Traceback" not in p.stderr and "Exception ignored" not in p.stderr, p.stderr
    with _swmr(tmp_path / "t.h5") as f:
        assert f["track"]["t"].shape[0] == 50           # 1 s of 20 ms frames


def test_gaps_partial_frames_and_bad_samples_are_invalid_rows_not_errors():
    """Lost samples (a reconnect stating a later first_sample), a partial frame and
    non-finite samples: rows marked invalid with their reason, the rest tracked."""
    x, _ = simulate_capture(duration_s=0.6, sample_rate_hz=FS, speed_mps=3.0, seed=2,
                            quantize=False, **GEOM)
    meta = dict(_meta_of_array(), dtype="float32")
    cfg = fit_max_speed(ProcessConfig(workers=1), [stream_info(meta)])
    notes, rows = [], []
    lt = LiveTrack(meta, cfg, note=notes.append, hooks=[lambda r, live: rows.extend(r)])
    L = lt.L
    x = x.copy()
    x[12 * L + 100] = np.nan                      # garbage in frame 12
    lt.feed(0, x[:5 * L + 300], 0.0)              # frames 0-4, 300 samples of frame 5
    lt.feed(7 * L + 50, x[7 * L + 50:], 0.0)      # samples lost: 5 partial, 6 gap, 7 partial
    lt.finish()
    status = [STATUS[r.status] for r in rows]
    assert len(rows) == len(x) // L
    assert status[5] == "partial" and status[6] == "gap" and status[7] == "partial"
    assert status[12] == "bad_samples"
    ok = [s == "ok" for s in status]
    assert sum(ok) == len(rows) - 4            # every other frame tracked
    assert [r.index for r in rows] == list(range(len(rows)))
    assert np.allclose([r.t for r in rows], (np.arange(len(rows)) + 0.5) * L / FS)
    v = np.array([r.velocity_mps for r in rows])[ok]
    assert np.all(np.abs(v - 3.0) < 0.01)
    assert any("lost" in n for n in notes)


def _meta_of_array():
    return {"dtype": "int16", "sample_rate_hz": FS, "start_time_s": 0.0, **GEOM}


def test_tcp_source_survives_garbage_stall_and_reconnect():
    """A TCP source sends a garbage header, then good data, stalls, drops the connection
    and comes back with a header stating where it resumes: notes, no crash, nothing lost
    of what arrived, sample indices as stated."""
    srv = socket.socket()
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", 0))
    srv.listen(2)
    port = srv.getsockname()[1]
    data = (np.arange(30000) % 1000).astype("<i2")
    meta = {"kind": "ldv", "dtype": "int16", "sample_rate_hz": FS, **GEOM}

    def serve():
        c, _ = srv.accept()
        c.sendall(b"LDVSTREAM1 {not json\n")
        c.close()
        c, _ = srv.accept()
        c.sendall(encode_header(dict(meta, first_sample=0)) + data[:10001].tobytes()[:-1])
        time.sleep(0.5)                           # stall
        c.close()                                 # a partial sample (1 byte) is dropped
        c, _ = srv.accept()
        c.sendall(encode_header(dict(meta, first_sample=20000)) + data[20000:].tobytes())
        c.close()
        srv.close()

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    rd = open_source(f"tcp://127.0.0.1:{port}", stall_s=0.2, idle_exit_s=None)
    got, notes = {}, []
    t_end = time.monotonic() + 20
    while time.monotonic() < t_end:
        try:
            ev = rd.events.get(timeout=0.2)
        except Exception:  # noqa: BLE001
            if not th.is_alive() and sum(len(v) for v in got.values()) >= 20000:
                break
            continue
        if ev[0] == "data":
            got[ev[1]] = ev[2]
        elif ev[0] == "note":
            notes.append(ev[1])
    rd.stop()
    idx = np.concatenate([np.arange(k, k + len(v)) for k, v in sorted(got.items())])
    vals = np.concatenate([v for _, v in sorted(got.items())])
    np.testing.assert_array_equal(idx, np.r_[0:10000, 20000:30000])
    np.testing.assert_array_equal(vals, data[idx])
    text = " | ".join(notes)
    assert "not JSON" in text and "stalled" in text and "resumes at sample 20000" in text
    assert "partial sample" in text


def test_sigterm_closes_a_readable_track(tmp_path):
    """SIGTERM (a real signal to the process) while frames stream in: exit 143, the track
    file closed and readable, every dataset the same length."""
    out = tmp_path / "t.h5"
    src = subprocess.Popen(LDV + ["simulate", "capture", "--stream", "-o", "-", "--sample-rate",
                                  str(FS), "--speed", "3", "--loop", "0.5", "--endless",
                                  "--realtime", "1"], stdout=subprocess.PIPE,
                           stderr=subprocess.DEVNULL)
    live = subprocess.Popen(LDV + ["live", "-i", "-", "-o", str(out)], stdin=src.stdout,
                            stderr=subprocess.PIPE, text=True)
    src.stdout.close()
    try:
        t_end = time.monotonic() + 60
        n = 0
        while time.monotonic() < t_end and n < 20:
            time.sleep(0.3)
            if out.exists():
                try:
                    with _swmr(out) as f:     # readable while it grows
                        n = f["track/t"].shape[0]
                except OSError:
                    pass
        assert n >= 20
        live.send_signal(signal.SIGTERM)
        assert live.wait(timeout=30) == 128 + signal.SIGTERM
    finally:
        src.kill()
        src.wait()
        live.kill()
    err = live.stderr.read()
    assert "Traceback" not in err
    with h5py.File(out, "r") as f:           # a plain (non-SWMR) open: the file is closed
        lens = {k: f["track"][k].shape[0] for k in SPEC}
        lens.update({k: f["live"][k].shape[0] for k in f["live"]})
        assert len(set(lens.values())) == 1 and lens["t"] >= n
        assert np.all(np.diff(f["track/t"][()]) > 0)
        assert f["track/valid"][()].mean() > 0.9


def test_live_navigator_matches_the_batch_forward_filter(tmp_path):
    """The live SINS/LDV filter (alignment on the stand-still, then one LDV update and one
    solution row per frame, fed IMU and frames in time order) stays as close to the truth
    as ldv navigate's forward filter on the same drive."""
    from nav.drive import load_drive
    from nav.earth import radii
    from nav.live import LiveNavigator
    from nav.navigate import navigate

    drive = tmp_path / "d.h5"
    subprocess.run(LDV + ["simulate", "drive", "--scenario", "short", "--duration", "100",
                          "-o", str(drive), "--seed", "2"], check=True, capture_output=True)
    with h5py.File(drive) as f:
        imu_t, dth, dv = f["imu/t"][()], f["imu/dtheta"][()], f["imu/dvel"][()]
        lt, lv, lval = f["ldv/t"][()], f["ldv/velocity_mps"][()], f["ldv/valid"][()]
        init = {k: float(v) for k, v in f["init"].attrs.items()}
        tt, tl = f["truth/t"][()], f["truth/lla"][()]
    nav = LiveNavigator(lat_deg=init["lat_deg"], lon_deg=init["lon_deg"],
                        height_m=init["height_m"], static_s=init["static_s"])
    rows, j = [], 0
    for k in range(len(lt)):
        b = int(np.searchsorted(imu_t, lt[k] + 1e-9, side="right"))
        rows += nav.add_imu(imu_t[j:b], dth[j:b], dv[j:b])
        j = b
        rows += nav.add_frame(lt[k], lv[k], np.nan, lval[k])
    after = lt > imu_t[0] + init["static_s"]
    assert len(rows) == int(after.sum())                  # a row per frame after alignment
    assert nav.stats["ldv_accepted"] >= 0.9 * int((after & lval).sum())

    def horizontal_error(t, lat, lon):
        la, lo = np.interp(t, tt, tl[:, 0]), np.interp(t, tt, tl[:, 1])
        rm, rn = radii(np.radians(la))
        return np.hypot(np.radians(lat - la) * rm, np.radians(lon - lo) * rn
                        * np.cos(np.radians(la)))

    r = np.array([x[:3] for x in rows])
    e_live = horizontal_error(r[:, 0], r[:, 1], r[:, 2])
    res = navigate(load_drive(drive)).result
    e_batch = horizontal_error(res.t, res.lla_deg[:, 0], res.lla_deg[:, 1])
    assert e_live.max() < 1.3 * e_batch.max() + 0.05, (e_live.max(), e_batch.max())
    assert e_live[-1] < 1.3 * e_batch[-1] + 0.05
    # pure INS from the same alignment drifts far more over the same 40 s
    assert e_batch.max() < 1.0


def test_growing_swmr_capture_is_read_while_it_grows(tmp_path):
    """A capture written by another process in SWMR mode is read as it grows, to its end.

    (The writer is a separate process, as in use: within one process HDF5 shares the
    file's metadata between the two handles, so a reader thread could see a resize before
    the samples written into it.)"""
    path = tmp_path / "grow.h5"
    data = (np.arange(50000) % 3000 - 1500).astype(np.int16)
    meta = {"dtype": "int16", "sample_rate_hz": FS, "start_time_s": 1.5, **GEOM}
    writer = (
        "import json, sys, time\n"
        "import numpy as np\n"
        "from ldvsig.stream import SwmrCaptureWriter\n"
        "data = (np.arange(50000) % 3000 - 1500).astype(np.int16)\n"
        "w = SwmrCaptureWriter(sys.argv[1], json.loads(sys.argv[2]))\n"
        "print('open', flush=True)\n"
        "for a in range(0, len(data), 10000):\n"
        "    w.write(data[a:a + 10000])\n"
        "    time.sleep(0.1)\n"
        "w.close()\n")
    proc = subprocess.Popen([sys.executable, "-c", writer, str(path), json.dumps(meta)],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "open"
    rd = open_source(str(path), stall_s=5.0)

    got, metas, end = [], [], None
    t_end = time.monotonic() + 30
    while end is None and time.monotonic() < t_end:
        try:
            ev = rd.events.get(timeout=0.5)
        except Exception:  # noqa: BLE001 - queue.Empty
            continue
        if ev[0] == "data":
            got.append((ev[1], ev[2]))
        elif ev[0] == "meta":
            metas.append(ev[1])
        elif ev[0] == "end":
            end = ev[1]
    assert proc.wait(timeout=30) == 0
    assert end == "end of capture" and len(got) >= 3      # read in pieces, as it grew
    assert metas[0]["start_time_s"] == 1.5 and metas[0]["sample_rate_hz"] == FS
    np.testing.assert_array_equal(np.concatenate([g[1] for g in got]), data)
    assert [g[0] for g in got] == list(np.cumsum([0] + [len(g[1]) for g in got])[:-1])
