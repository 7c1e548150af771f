"""Batch scaling on this machine, and what a 2-hour 20 MS/s drive needs on a cluster.

Measured side by side in one run, on the same archive of simulated captures:

1. direct: ``process_capture`` in this process, one analysis thread, capture after capture
   (the single-machine work, no Dask), and the ``ldv process`` command itself (its
   function, in this process, ``--workers 1``: checks, processing and the written track);
2. ``ldv batch process`` machinery (:func:`nav.batch.run_batch`) on a local Dask cluster
   of 1 and of 2 single-threaded worker processes (wall time, efficiency against 1 worker);
3. the overhead per task: (batch with 1 worker - the direct command) / number of tasks;
4. the per-block cost split into frame analysis (runs on workers) and tracking (runs once
   per capture, sequentially), and the size of the summaries that travel per frame.

From these, on paper: the workers a 2-hour drive at 20 MS/s (int16) needs to finish in
10 minutes, and the storage and network bandwidth that takes.

Usage::

    python benchmarks/batch_scaling.py [--captures 4] [--seconds 3] [--fs 10e6]
"""

from __future__ import annotations

import argparse
import math
import os
import pickle
import tempfile
import time
from pathlib import Path


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--captures", type=int, default=4)
    ap.add_argument("--seconds", type=float, default=3.0, help="length of each capture, s")
    ap.add_argument("--fs", type=float, default=10e6, help="sample rate, Hz")
    ap.add_argument("--keep", default=None, help="folder to keep the archive in")
    a = ap.parse_args()

    from distributed import Client, LocalCluster

    from ldvsig.capture import open_capture
    from ldvsig.pipeline import (
        ProcessConfig,
        _capture_infos,
        analyse_block,
        fit_max_speed,
        plan_capture,
        process_capture,
    )
    from ldvsig.simulate import write_simulated_capture
    from nav.batch import run_batch

    tmp = Path(a.keep or tempfile.mkdtemp(prefix="ldv-batch-bench-"))
    tmp.mkdir(parents=True, exist_ok=True)
    caps = []
    for i in range(a.captures):
        p = tmp / f"cap{i}.h5"
        if not p.exists():
            write_simulated_capture(p, duration_s=a.seconds, sample_rate_hz=a.fs,
                                    speed_mps=("ramp", 6.0 + i, 15.0 + i), seed=100 + i,
                                    snr_db=-10.0, wavelength_m=1.55e-6, beam_angle_deg=80.0)
        caps.append(p)
    n_samples = a.captures * int(a.seconds * a.fs)
    print(f"archive: {a.captures} captures x {a.seconds:g} s at {a.fs / 1e6:g} MS/s int16 "
          f"({n_samples * 2 / 1e6:.0f} MB) in {tmp}")
    print(f"load average before: {os.getloadavg()[0]:.2f} (2 cores)")

    cfg = fit_max_speed(ProcessConfig(workers=1), _capture_infos([str(caps[0])], None))

    # 1. direct, one thread (warm: the first capture once untimed for JIT and plans)
    process_capture(caps[0], cfg)
    t0 = time.perf_counter()
    c0 = time.process_time()
    for p in caps:
        process_capture(p, cfg)
    direct = time.perf_counter() - t0
    direct_cpu = time.process_time() - c0
    from nav.batch import run_command

    (tmp / "direct").mkdir(exist_ok=True)
    t0 = time.perf_counter()
    for p in caps:
        st, msg = run_command(["process", str(p), "-o", str(tmp / "direct" / p.name),
                               "--workers", "1", "--force", "--quiet"])
        assert st == 0, msg
    direct_cmd = time.perf_counter() - t0

    # 4. per-block cost: analysis alone on one block, tracking share, summary size
    info = _capture_infos([str(caps[0])], None)[0]
    plan = plan_capture(info, cfg)
    fpc = max(1, int(round(cfg.chunk_s * cfg.rate_hz)))
    with open_capture(caps[0]) as rd:
        blk = dict(fs=float(info.sample_rate_hz), config=cfg, band_hz=plan["band_hz"],
                   hole_hz=plan["hole_hz"], zero_hz=plan["shift_hz"] + plan["offset_hz"],
                   frame_len=plan["frame_len"])
        analyse_block(rd, 0, fpc, **blk)
        nblocks = int(info.n_samples) // plan["frame_len"] // fpc
        t0 = time.perf_counter()
        sizes = []
        for b in range(nblocks):
            res = analyse_block(rd, b * fpc, fpc, **blk)
            sizes.append(len(pickle.dumps(res, protocol=5)) / fpc)
        analysis = time.perf_counter() - t0
    per_capture = direct / a.captures
    frames_per_capture = int(info.n_samples) // plan["frame_len"]
    analysis_share = min(analysis / per_capture, 1.0)
    per_frame_s = per_capture / frames_per_capture
    tracking_per_frame_s = max(per_capture - analysis, 0.0) / frames_per_capture
    summary_bytes = sum(sizes) / len(sizes)
    frame_bytes = plan["frame_len"] * 2

    # 2. batch on 1 and 2 workers
    walls = {}
    for n in (1, 2):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=50)
        client = Client(cluster)
        try:
            run_batch("process", caps[:1], tmp / f"warm{n}", client=client, force=True)
            t0 = time.perf_counter()
            res = run_batch("process", caps, tmp / f"out{n}", client=client, force=True)
            walls[n] = time.perf_counter() - t0
            assert all(r.status == "done" for r in res), [r.message for r in res]
        finally:
            client.close()
            cluster.close()
    fpt = fpc * max(1, int(round(4.0 / cfg.chunk_s)))  # process_capture's default task_s
    tasks = a.captures * -(-frames_per_capture // fpt)
    overhead = (walls[1] - direct_cmd) / tasks

    rt = a.captures * a.seconds
    print()
    print("| run | wall (s) | x real time | Ms/s | efficiency |")
    print("|---|---|---|---|---|")
    print(f"| direct, 1 thread, no Dask | {direct:.2f} | {rt / direct:.2f} | "
          f"{n_samples / direct / 1e6:.1f} | – |")
    print(f"| ldv process --workers 1, one after the other | {direct_cmd:.2f} | "
          f"{rt / direct_cmd:.2f} | {n_samples / direct_cmd / 1e6:.1f} | – |")
    for n in (1, 2):
        eff = walls[1] / (n * walls[n])
        print(f"| ldv batch process, {n} worker(s) | {walls[n]:.2f} | {rt / walls[n]:.2f} | "
              f"{n_samples / walls[n] / 1e6:.1f} | {eff:.2f} |")
    print()
    print(f"direct CPU time {direct_cpu:.2f} s for {direct:.2f} s wall")
    print(f"tasks: {tasks} of up to {fpt} frames ({fpt // fpc} blocks of {fpc}); overhead per "
          f"task against the direct command: {overhead * 1e3:.1f} ms "
          f"({100 * overhead * tasks / direct_cmd:.1f} % of the work)")
    print(f"per frame ({plan['frame_len']} samples): {per_frame_s * 1e3:.2f} ms in all, "
          f"analysis {analysis_share * 100:.0f} %, tracking and assembly "
          f"{tracking_per_frame_s * 1e3:.3f} ms")
    print(f"summary travelling per frame: {summary_bytes / 1e3:.1f} kB against "
          f"{frame_bytes / 1e3:.0f} kB of samples ({frame_bytes / summary_bytes:.0f}x less)")

    # on paper: a 2-hour drive at 20 MS/s, 50 Hz frames, to be done in 10 minutes
    fs2, dur, target = 20e6, 7200.0, 600.0
    frames2 = dur * cfg.rate_hz
    core_s_per_sample = analysis / (nblocks * fpc * plan["frame_len"])
    core_s = core_s_per_sample * fs2 * dur
    workers = core_s / target
    track_s = tracking_per_frame_s * frames2
    data = fs2 * dur * 2
    summ = summary_bytes * (fs2 / a.fs) * frames2  # the PSD grows with the frame length
    print()
    print(f"On paper, 2 h at 20 MS/s int16 ({data / 1e9:.0f} GB, {frames2:.0f} frames), "
          "finished in 10 min:")
    print(f"- analysis: {core_s / 3600:.1f} core-hours at the measured "
          f"{1 / core_s_per_sample / 1e6:.1f} MS/s per core -> {math.ceil(workers)} single-core "
          f"workers ({math.ceil(workers / 2)} machines like this one) with no idle time "
          f"({workers:.2f} exactly); {math.ceil(1.25 * workers)} with 80 % efficiency")
    print(f"- tracking, sequential on the client: {track_s:.0f} s "
          f"({'fits' if track_s < target else 'does NOT fit'} in the 600 s; it overlaps the "
          "analysis as results arrive)")
    print(f"- storage read: {data / target / 1e6:.0f} MB/s aggregate "
          f"({data / target / 1e6 / max(workers, 1):.1f} MB/s per worker) when workers read "
          "their blocks where the data is; over a network file system the same through the "
          "network")
    print(f"- network to the client: {summ / target / 1e6:.1f} MB/s of frame summaries "
          f"({summ / 1e9:.1f} GB in all)")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
