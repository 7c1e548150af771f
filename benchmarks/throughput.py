"""Throughput of ``ldv process``: Ms/s, x real time, CPU, peak memory, against bare FFT passes.

Run: ``python benchmarks/throughput.py [--duration 10] [--long 60] [--duration-100 4]
[--workers 2] [--repeat 2] [--profile] [--estimator NAME]``

Simulates (once, cached in /tmp/ldv-bench/) realistic int16 captures:

* 20 MS/s: 1550 nm, theta = 80 deg, 20 -> 28 m/s ramp (f_D 4.5 - 6.3 MHz), 0.5 % line,
  -10 dB, a 0.5 s dropout; ``--duration`` s and ``--long`` s (memory flat in length);
* 100 MS/s: theta = 60 deg (a steeper beam), 20 -> 28 m/s (f_D 12.9 - 18.1 MHz), same
  line and noise, ``--duration-100`` s;
* a 0.2 s capture at each rate, for the fixed start-up cost.

Each is processed by the installed ``ldv process`` command (a child process, its
defaults), timing the wall clock and reading the child's CPU time and peak resident
memory (``os.wait4`` rusage).  In the same run, over the same samples read from the
same file (int16, in chunks as the pipeline reads them), bare FFT passes with pyfftw
(float32 rfft, the pipeline's own tuned plan and block of rows): no overlap on one
thread; the pipeline's window and overlap (the FFT work Welch must do) on one thread;
and that on two threads (two workers, one plan each: what two cores of float32 FFTs
allow).

Timings are the best of ``--repeat`` runs; the machine is shared, so the load average
is printed beside them, and CPU time as well as wall time: x real time on two free
cores is at best ``2 / (CPU s per s of capture)``.

``--profile`` also runs the pipeline in-process on one thread and prints the share
of its CPU time in reading, conversion + window, FFT, |X|^2, noise floor,
estimation and tracking.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

BENCH = Path("/tmp/ldv-bench")


def _capture(duration, fs):
    from ldvsig.simulate import write_simulated_capture

    BENCH.mkdir(parents=True, exist_ok=True)
    tag = "" if fs == 20e6 else f"_{fs / 1e6:g}MSps"
    path = BENCH / f"throughput_{duration:g}s{tag}.h5"
    if not path.exists():
        t0 = time.perf_counter()
        drop = [(0.4 * duration, 0.4 * duration + 0.5)] if duration > 2 else []
        write_simulated_capture(path, duration_s=duration, sample_rate_hz=fs,
                                speed_mps=("ramp", 20.0, 28.0), rel_width=0.005, snr_db=-10.0,
                                seed=7, dropouts=drop,
                                beam_angle_deg=80.0 if fs == 20e6 else 60.0)
        print(f"  simulated {path} ({path.stat().st_size / 1e9:.2f} GB) in "
              f"{time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return path


def _run_ldv(capture, out, workers, estimator=None):
    """Run ``ldv process``; (wall s, CPU s, peak RSS MiB) of the child.

    Launched through ``/usr/bin/time``: Linux keeps a process's peak RSS across
    exec, so a child forked straight from this (large) benchmark would report at
    least the benchmark's own size.
    """
    cmd = [sys.executable, "-m", "nav.cli", "process", str(capture), "-o", str(out),
           "--workers", str(workers)] + ([] if estimator is None else ["--estimator", estimator])
    timer = Path("/usr/bin/time")
    if timer.exists():
        cmd = [str(timer), "-f", "@@ %M %U %S"] + cmd
    t0 = time.perf_counter()
    p = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"ldv process failed ({p.returncode}): {p.stderr}")
    line = [x for x in p.stderr.splitlines() if x.startswith("@@ ")]
    if line:
        rss_kb, user, sys_s = line[-1].split()[1:]
        return wall, float(user) + float(sys_s), float(rss_kb) / 1024.0
    return wall, float("nan"), float("nan")


def _bare_fft(capture, nperseg, step, window, frame_len, threads=1):
    """Bare FFT pass: int16 chunks read, windowed (or copied), float32 rfft of every
    segment; the capture split in ``threads`` contiguous parts, one plan per thread.

    Returns (wall s, CPU s).
    """
    from ldvsig.capture import open_capture

    with open_capture(capture) as rd:
        n = rd.info.n_samples
    nfr = n // frame_len
    edges = [nfr * i // threads * frame_len for i in range(threads + 1)]
    t0 = time.perf_counter()
    c0 = time.process_time()
    if threads == 1:
        _bare_fft_range(capture, nperseg, step, window, frame_len, 0, edges[1])
    else:
        with concurrent.futures.ThreadPoolExecutor(threads) as pool:
            futs = [pool.submit(_bare_fft_range, capture, nperseg, step, window, frame_len,
                                edges[i], edges[i + 1]) for i in range(threads)]
            for f in futs:
                f.result()
    return time.perf_counter() - t0, time.process_time() - c0


def _bare_fft_range(capture, nperseg, step, window, frame_len, start, stop):
    from ldvsig.capture import open_capture
    from ldvsig.pipeline import fft_plan_options
    from ldvsig.spectrum import _BLOCK_BYTES, import_pyfftw
    from ldvsig.wisdom import cached_plan

    pyfftw = import_pyfftw()
    rows = max(1, _BLOCK_BYTES // (4 * nperseg))   # the pipeline's block of rows
    a = pyfftw.empty_aligned((rows, nperseg), dtype=np.float32)
    b = pyfftw.empty_aligned((rows, nperseg // 2 + 1), dtype=np.complex64)
    # the pipeline's own (tuned, cached) plan for this shape
    effort = fft_plan_options("tuned", nperseg)["planner_effort"]
    plan = cached_plan(lambda flags: pyfftw.FFTW(a, b, axes=(-1,), threads=1,
                                                 flags=tuple(flags) + ("FFTW_DESTROY_INPUT",)),
                       effort=effort)
    win = None if window is None else window.astype(np.float32)
    chunk = 25 * frame_len  # the pipeline's 0.5 s chunks of whole frames
    with open_capture(capture) as rd:
        for s in range(start, stop - frame_len + 1, chunk):
            raw = rd.read_raw(s, min(chunk, stop - s))
            for f in range(raw.size // frame_len):
                x = raw[f * frame_len:(f + 1) * frame_len]
                view = np.lib.stride_tricks.sliding_window_view(x, nperseg)[::step]
                for r0 in range(0, len(view), rows):
                    nr = min(rows, len(view) - r0)
                    if win is None:
                        a[:nr] = view[r0:r0 + nr]
                    else:
                        np.multiply(view[r0:r0 + nr], win, out=a[:nr])
                    plan()


def _accuracy(capture, track_path):
    from ldvsig.simulate import frame_truth, read_truth
    from ldvsig.track import load_track

    tr = load_track(track_path)
    ft = frame_truth(read_truth(capture), rate_hz=tr.rate_hz)
    clear = ft.dropout_fraction == 0
    v = tr.valid & clear
    rel = (tr.velocity_mps[v] - ft.velocity_mps[v]) / ft.velocity_mps[v]
    return 100 * float(np.sqrt(np.mean(rel ** 2))), 100 * float(tr.valid[clear].mean())


def _profile(capture, estimator=None):
    """CPU time of one-thread ``process_capture`` by stage.

    The stage functions are wrapped (module attributes replaced for the run) to
    add up their own CPU time; nested stages are subtracted from their callers.
    cProfile is avoided: its per-call overhead inflates the many small NumPy
    calls of the per-frame analysis several times over.
    """
    import ldvsig.capture as capture_mod
    import ldvsig.pipeline as pl
    import ldvsig.spectrum as sp
    import ldvsig.tracking as tk
    from ldvsig import _kernels

    cfg = pl.ProcessConfig(workers=1)
    if estimator is not None:
        cfg = cfg.replace(estimator=estimator)
    pl.process_capture(capture, cfg)  # warm: plans, numba caches, page cache
    spent = {}
    saved = []

    def wrap(owner, name, key):
        fn = getattr(owner, name, None)
        if fn is None:  # (a stage renamed in a later version: left out of the table)
            return
        saved.append((owner, name, fn))

        def timed(*a, **k):
            c0 = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                spent[key] = spent.get(key, 0.0) + time.process_time() - c0
        setattr(owner, name, timed)

    wrap(capture_mod.CaptureReader, "read_raw", "read")
    wrap(_kernels, "segment_fill", "conv")
    wrap(_kernels, "accumulate_power", "power")
    wrap(sp.Welch, "__call__", "welch")
    wrap(pl, "floor_profile", "floor")
    wrap(pl, "_line", "line")
    wrap(pl, "_detections", "detect")
    wrap(pl, "analyse_frames", "analyse")
    wrap(tk.FrequencyTracker, "update", "track")
    c0 = time.process_time()
    try:
        pl.process_capture(capture, cfg)
    finally:
        total = time.process_time() - c0
        for owner, name, fn in saved:
            setattr(owner, name, fn)
    g = spent.get
    welch = g("welch", 0.0)
    analyse = g("analyse", 0.0)
    track = g("track", 0.0)
    rows = [
        ("reading (h5py, int16)", g("read", 0.0)),
        ("int16 -> float32, mean, window (numba)", g("conv", 0.0)),
        ("FFT (pyfftw float32 rfft) + Welch loop", welch - g("conv", 0.0) - g("power", 0.0)),
        ("|X|^2 accumulation (numba)", g("power", 0.0)),
        ("noise-floor profile", g("floor", 0.0)),
        ("line estimation (in analysis)", g("line", 0.0) - 0.0),
        ("detection significance", g("detect", 0.0)),
        ("peak search, bad-frame checks, rest of analysis",
         analyse - welch - g("floor", 0.0) - g("line", 0.0) - g("detect", 0.0)),
        ("tracking (incl. band re-estimation)", track),
        ("other (set-up, chunking, track output)", total - g("read", 0.0) - analyse - track),
    ]
    print(f"\nCPU time by stage, one thread, {capture.name} ({total:.3f} CPU s, "
          f"{capture.stat().st_size / 2 / total / 1e6:.0f} Ms/CPU-s, estimator "
          f"{cfg.estimator}; load {os.getloadavg()[0]:.2f}):")
    for name, t in rows:
        print(f"  {name:48s} {t:7.3f} s  {100 * t / total:5.1f} %")


def _section(label, big, small, fs, duration, args):
    out = BENCH / "track.h5"
    w_small, c_small, rss_small = min(_run_ldv(small, BENCH / "track_small.h5", args.workers,
                                               args.estimator) for _ in range(args.repeat))
    w_big, c_big, rss_big = min(_run_ldv(big, out, args.workers, args.estimator)
                                for _ in range(args.repeat))
    from ldvsig.spectrum import get_window
    from ldvsig.track import load_track

    tr = load_track(out)
    nperseg = int(tr.attrs["nperseg"])
    step = nperseg - int(round(float(tr.attrs["overlap"]) * nperseg))
    frame_len = int(tr.attrs["frame_len"])
    win_name = tr.attrs["window"]
    if win_name.startswith("("):  # "('tukey', 0.25)"
        name, par = win_name.strip("()").split(",")
        window = get_window((name.strip(" '\""), float(par)), nperseg)
    else:
        window = get_window(win_name, nperseg)
    f1 = min(_bare_fft(big, nperseg, nperseg, None, frame_len) for _ in range(args.repeat))
    o1 = min(_bare_fft(big, nperseg, step, window, frame_len) for _ in range(args.repeat))
    o2 = min(_bare_fft(big, nperseg, step, window, frame_len, threads=2)
             for _ in range(args.repeat))
    n = duration * fs
    steady = (w_big - w_small) / (duration - 0.2)
    steady_cpu = (c_big - c_small) / (duration - 0.2)
    rms, valid_pct = _accuracy(big, out)
    print(f"\n{label}: ldv process, {duration:g} s at {fs / 1e6:g} MS/s int16 "
          f"({n / 1e6:.0f} Ms), nperseg {nperseg}, window {win_name}, overlap "
          f"{tr.attrs['overlap']}, {args.workers} workers, estimator {tr.estimator}; "
          f"load {os.getloadavg()[0]:.2f}")
    rows = [
        ("ldv process (end to end)", w_big, c_big, rss_big),
        ("  per capture s, start-up removed", steady * duration, steady_cpu * duration, None),
        ("bare FFT, no overlap, 1 thread", f1[0], f1[1], None),
        ("bare FFT, Welch's window+overlap, 1 thread", o1[0], o1[1], None),
        ("bare FFT, Welch's window+overlap, 2 threads", o2[0], o2[1], None),
    ]
    print(f"{'':46s} {'wall s':>7s} {'CPU s':>7s} {'Ms/s':>7s} {'x real':>7s} "
          f"{'Ms/CPU-s':>9s} {'x real@2':>9s} {'peak MiB':>9s}")
    for name, wall, cpu, rss in rows:
        print(f"{name:46s} {wall:7.2f} {cpu:7.2f} {n / wall / 1e6:7.1f} "
              f"{duration / wall:7.2f} {n / cpu / 1e6:9.1f} "
              f"{2 * duration / cpu:9.2f} "
              f"{'' if rss is None else f'{rss:.0f}':>9s}")
    print("(x real@2: 2 * duration / CPU s, the real-time factor if both cores were free and "
          "fully used -- an upper bound, for a loaded machine)")
    print(f"ratio ldv process / bare 2-thread Welch-work FFT: wall {w_big / o2[0]:.2f}, "
          f"CPU {c_big / o2[1]:.2f}")
    print(f"start-up (0.2 s capture end to end): {w_small:.2f} s wall, {c_small:.2f} CPU s; "
          f"peak memory {rss_big:.0f} MiB ({duration:g} s), {rss_small:.0f} MiB (0.2 s)")
    print(f"quality: RMS velocity error {rms:.4f} % of speed, {valid_pct:.1f} % of clear "
          f"frames valid")
    return duration / w_big, rss_big, 1.0 / steady, w_small - 0.2 * steady


def _crossing(sustained, startup_s, target=10.0):
    """Capture length from which end to end reaches ``target`` x real time, s (inf if never):
    ``T / (startup + T / sustained) >= target``."""
    if sustained <= target:
        return float("inf")
    return startup_s / (1.0 / target - 1.0 / sustained)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="20 MS/s capture, s")
    ap.add_argument("--long", type=float, default=60.0,
                    help="long 20 MS/s capture, s (0: skip)")
    ap.add_argument("--duration-100", type=float, default=4.0,
                    help="100 MS/s capture, s (0: skip)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=2, help="runs of each timing (best kept)")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--estimator", default=None, help="ldv process --estimator (default: its "
                    "default)")
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()} (2 cores)")
    small = _capture(0.2, 20e6)
    results = []
    for d in (args.duration, args.long):
        if d > 0:
            results.append((f"20 MS/s, {d:g} s",
                            _section("20 MS/s", _capture(d, 20e6), small, 20e6, d, args)))
    if args.duration_100 > 0:
        small100 = _capture(0.2, 100e6)
        big100 = _capture(args.duration_100, 100e6)
        results.append((f"100 MS/s, {args.duration_100:g} s",
                        _section("100 MS/s", big100, small100, 100e6, args.duration_100,
                                 args)))
    if args.profile:
        _profile(_capture(args.duration, 20e6), args.estimator)
        if args.duration_100 > 0:
            _profile(_capture(args.duration_100, 100e6), args.estimator)
    print(f"\nload average after: {os.getloadavg()}")
    print("targets: >= 10x real time at 20 MS/s, >= 2x at 100 MS/s, memory flat:")
    for label, (rt, rss, sustained, startup) in results:
        target = 10.0 if label.startswith("20 MS/s") else 2.0
        print(f"  {label:18s} {rt:6.2f}x real time end to end, {sustained:.2f}x with the "
              f"start-up ({startup:.2f} s) removed; end to end >= {target:g}x from "
              f"{_crossing(sustained, startup, target):.0f} s of capture; peak {rss:.0f} MiB")


if __name__ == "__main__":
    main()
