"""Speed of the capture simulator: 10 s at 20 MS/s (200 M int16 samples, 400 MB) to HDF5.

Prints throughput (MS/s), the ratio to real time, the CPU time (all threads;
wall/CPU shows how busy the machine was), and side by side the cost of the bare
steps it cannot avoid (drawing one Gaussian per sample, writing the int16 file),
plus the peak resident memory (bounded: the capture is streamed).

    python benchmarks/simulate_speed.py [--duration 10] [--sample-rate 20e6] [--format hdf5]
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ldvsig.simulate import write_simulated_capture  # noqa: E402


def _peak_rss_mib():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--sample-rate", type=float, default=20e6)
    ap.add_argument("--format", default="hdf5", choices=("hdf5", "sigmf", "npy"))
    ap.add_argument("--dir", default=None, help="folder for the temporary capture")
    args = ap.parse_args(argv)
    fs, dur = args.sample_rate, args.duration
    n = int(round(fs * dur))
    ext = {"hdf5": "h5", "sigmf": "sigmf-meta", "npy": "npy"}[args.format]
    load0 = f"{os.getloadavg()[0]:.1f}"
    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        # warm-up: numba compilation (cached) and imports
        write_simulated_capture(Path(tmp) / f"warm.{ext}", duration_s=0.01, sample_rate_hz=fs,
                                speed_mps=20.0)
        rss0 = _peak_rss_mib()
        cases = [("speckle + white noise (default)", {}),
                 ("+ ramp 5->35 m/s, RIN, 1/f, DC, dropouts",
                  dict(speed_mps=("ramp", 5.0, 35.0), dc_v=0.2, rin_db_hz=-140.0,
                       flicker_corner_hz=10e3, dropout_rate_hz=2.0))]
        rows = []
        for name, extra in cases:
            kw = dict(duration_s=dur, sample_rate_hz=fs, speed_mps=20.0, snr_db=-10.0, seed=1)
            kw.update(extra)
            path = Path(tmp) / f"sim.{ext}"
            t, c = time.perf_counter(), time.process_time()
            info, _ = write_simulated_capture(path, **kw)
            el, cpu = time.perf_counter() - t, time.process_time() - c
            size = sum(p.stat().st_size for p in Path(tmp).glob("sim*"))
            rows.append((name, el, cpu, size))
            for p in Path(tmp).glob("sim*"):
                p.unlink()
        rss1 = _peak_rss_mib()
        # bare steps over the same number of samples
        rng = np.random.default_rng(0)
        t = time.perf_counter()
        for i in range(0, n, 1 << 20):
            rng.standard_normal(min(1 << 20, n - i), dtype=np.float32)
        t_noise = time.perf_counter() - t
        block = np.zeros(1 << 20, np.int16)
        t = time.perf_counter()
        with open(Path(tmp) / "raw.bin", "wb") as fp:
            for i in range(0, n, 1 << 20):
                fp.write(block[: min(1 << 20, n - i)])
            fp.flush()
            os.fsync(fp.fileno())
        t_write = time.perf_counter() - t
    print(f"simulate {dur:g} s at {fs / 1e6:g} MS/s = {n / 1e6:.0f} M samples "
          f"({args.format}, int16), {os.cpu_count()} cores")
    print(f"load average before the run: {load0}; after: {os.getloadavg()[0]:.1f}")
    print(f"{'case':46s} {'wall s':>8s} {'MS/s':>8s} {'x real time':>12s} {'CPU s':>8s} "
          f"{'file MB':>8s}")
    for name, el, cpu, size in rows:
        print(f"{name:46s} {el:8.2f} {n / el / 1e6:8.1f} {dur / el:12.2f} {cpu:8.2f} "
              f"{size / 1e6:8.0f}")
    print(f"{'bare: one float32 Gaussian per sample':46s} {t_noise:8.2f} {n / t_noise / 1e6:8.1f}"
          f" {dur / t_noise:12.2f}")
    print(f"{'bare: write the int16 file (fsync)':46s} {t_write:8.2f} {n / t_write / 1e6:8.1f}"
          f" {dur / t_write:12.2f}")
    print(f"simulator / (noise + write) time ratio: {rows[0][1] / (t_noise + t_write):.2f}")
    print(f"peak RSS: {rss1:.0f} MiB (after warm-up {rss0:.0f} MiB; capture is "
          f"{n * 2 / 2 ** 20:.0f} MiB)")


if __name__ == "__main__":
    main()
