"""Throughput of ``ldv process`` at 20 MS/s: Ms/s, vs a bare FFT pass, vs real time, memory.

Run: ``python benchmarks/throughput.py [--duration 10] [--workers 2] [--repeat 2]``

Simulates (once, cached in /tmp/ldv-bench/) a realistic capture: 1550 nm, theta = 80 deg,
20 -> 28 m/s ramp (f_D 4.5 - 6.3 MHz), 0.5 % line, -10 dB, a 0.5 s dropout, int16 at
20 MS/s; and a 2 s capture to measure the fixed start-up cost.  Then runs the installed
``ldv process`` command (a child process) on both, timing the wall clock and reading the
child's peak resident memory (``os.wait4`` rusage), and compares with

* a bare FFT pass: the same samples read from the same file (int16), converted to
  float32 and real-FFTed by pyfftw in non-overlapping segments of the pipeline's
  ``nperseg``, one thread; and the same with the pipeline's 50 % overlap (the FFT work
  Welch must do);
* real time (capture duration / wall time).  Target: >= 5x real time, < 1 GiB.

Each timing is the best of ``--repeat`` runs.  Prints the machine's load average too:
other jobs on the 2 cores slow everything.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

BENCH = Path("/tmp/ldv-bench")
FS = 20e6


def _capture(duration):
    from ldvsig.simulate import write_simulated_capture

    BENCH.mkdir(parents=True, exist_ok=True)
    path = BENCH / f"throughput_{duration:g}s.h5"
    if not path.exists():
        t0 = time.perf_counter()
        drop = [(0.4 * duration, 0.4 * duration + 0.5)] if duration > 2 else []
        write_simulated_capture(path, duration_s=duration, sample_rate_hz=FS,
                                speed_mps=("ramp", 20.0, 28.0), rel_width=0.005, snr_db=-10.0,
                                seed=7, dropouts=drop)
        print(f"  simulated {path} ({path.stat().st_size / 1e9:.2f} GB) in "
              f"{time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return path


def _run_ldv(capture, out, workers):
    cmd = [sys.executable, "-m", "nav.cli", "process", str(capture), "-o", str(out),
           "--workers", str(workers)]
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    err = p.stderr.read().decode()
    p.stderr.close()
    if p.returncode != 0:
        raise SystemExit(f"ldv process failed ({p.returncode}): {err}")
    return wall, ru.ru_maxrss / 1024.0, ru.ru_utime + ru.ru_stime


def _bare_fft(capture, nperseg, step):
    import pyfftw

    from ldvsig.capture import open_capture

    rows = 64
    a = pyfftw.empty_aligned((rows, nperseg), dtype=np.float32)
    b = pyfftw.empty_aligned((rows, nperseg // 2 + 1), dtype=np.complex64)
    plan = pyfftw.FFTW(a, b, axes=(-1,), flags=("FFTW_MEASURE",), threads=1)
    chunk = 1 << 23
    t0 = time.perf_counter()
    c0 = time.process_time()
    with open_capture(capture) as rd:
        n = rd.info.n_samples
        for s in range(0, n - nperseg + 1, chunk):
            raw = rd.read_raw(s, min(chunk + nperseg, n - s))
            x = raw.astype(np.float32)
            starts = np.arange(0, len(x) - nperseg + 1, step)
            starts = starts[starts < chunk]
            view = np.lib.stride_tricks.sliding_window_view(x, nperseg)[::step]
            for r0 in range(0, len(starts), rows):
                m = min(rows, len(starts) - r0)
                a[:m] = view[r0:r0 + m]
                plan()
    return time.perf_counter() - t0, time.process_time() - c0


def _accuracy(capture, track_path):
    from ldvsig.simulate import frame_truth, read_truth
    from ldvsig.track import load_track

    tr = load_track(track_path)
    ft = frame_truth(read_truth(capture), rate_hz=tr.rate_hz)
    clear = ft.dropout_fraction == 0
    inside = ft.dropout_fraction == 1.0
    v = tr.valid & clear
    rel = (tr.velocity_mps[v] - ft.velocity_mps[v]) / ft.velocity_mps[v]
    return (100 * float(np.sqrt(np.mean(rel ** 2))), 100 * float(tr.valid[clear].mean()),
            int(tr.valid[inside].sum()), int(inside.sum()))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="capture length, s (>= 10)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=2, help="runs of each timing (best kept)")
    args = ap.parse_args()
    big = _capture(args.duration)
    small = _capture(2.0)
    out = BENCH / "track.h5"
    print(f"load average before: {os.getloadavg()[0]:.2f} (2 cores)")
    w_small, rss_small, _ = min(_run_ldv(small, BENCH / "track_small.h5", args.workers)
                                for _ in range(args.repeat))
    w_big, rss_big, cpu_big = min(_run_ldv(big, out, args.workers) for _ in range(args.repeat))
    from ldvsig.track import load_track

    tr = load_track(out)
    nperseg = int(tr.attrs["nperseg"])
    step = nperseg - int(round(float(tr.attrs["overlap"]) * nperseg))
    f_wall, f_cpu = min(_bare_fft(big, nperseg, nperseg) for _ in range(args.repeat))
    o_wall, o_cpu = min(_bare_fft(big, nperseg, step) for _ in range(args.repeat))
    n = args.duration * FS
    steady = (w_big - w_small) / (args.duration - 2.0)
    rms, valid_pct, valid_in, n_in = _accuracy(big, out)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    print(f"\nldv process, {args.duration:g} s at {FS / 1e6:g} MS/s int16 "
          f"({n / 1e6:.0f} Ms), nperseg {nperseg}, overlap {tr.attrs['overlap']}, "
          f"{args.workers} workers, estimator {tr.estimator}")
    rows = [
        ("ldv process (end to end)", w_big, n / w_big / 1e6, args.duration / w_big),
        ("  per s of capture, start-up removed", steady * args.duration, FS / steady / 1e6,
         1.0 / steady),
        ("bare FFT pass, no overlap, 1 thread", f_wall, n / f_wall / 1e6, args.duration / f_wall),
        ("bare FFT pass, Welch's overlap, 1 thread", o_wall, n / o_wall / 1e6,
         args.duration / o_wall),
    ]
    print(f"{'':44s} {'wall s':>8s} {'Ms/s':>8s} {'x real time':>12s}")
    for name, wall, rate, rt in rows:
        print(f"{name:44s} {wall:8.2f} {rate:8.1f} {rt:12.2f}")
    print(f"ratio ldv process / bare FFT (no overlap):      {w_big / f_wall:6.2f}")
    print(f"ratio ldv process / bare FFT (Welch's overlap): {w_big / o_wall:6.2f}")
    print(f"start-up (2 s capture end to end): {w_small:.2f} s; child CPU time for the big "
          f"one {cpu_big:.1f} s ({cpu_big / args.duration:.3f} CPU-s per s of capture)")
    print(f"peak memory of the child: {rss_big:.0f} MiB ({args.duration:g} s capture), "
          f"{rss_small:.0f} MiB (2 s capture); limit 1024 MiB")
    print(f"quality: RMS velocity error {rms:.4f} % of speed, {valid_pct:.1f} % of clear frames "
          f"valid, {valid_in}/{n_in} frames inside the dropout valid")
    ok = args.duration / w_big >= 5 and rss_big < 1024
    print(f"target >= 5x real time and < 1 GiB: {'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    main()
