"""Reading captures of every format: throughput against HDF5 and a bare np.fromfile, and memory.

One simulated int16 capture (default 4 s at 5 MS/s: 20 M samples, 40 MB) is
written in each format by ``ldv convert capture``; then, each in a fresh
process, the whole capture is streamed through
``CaptureReader.read`` in 1 M-sample chunks (what ``ldv process`` does) and
the wall time and peak resident memory are printed, with the ratios to the
HDF5 original and to ``np.fromfile`` of the raw file read in the same chunks.
Peak memory that does not grow with the capture (run with ``--duration`` 1
and 4) shows the readers stream.

    python benchmarks/capture_formats.py [--duration 4] [--sample-rate 5e6] [--csv]

(CSV is text, about 30 bytes a sample: off by default; ``--csv`` adds it.)
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import json, resource, sys, time
import numpy as np
from ldvsig.capture import open_capture
path, kind = sys.argv[1], sys.argv[2]
t0 = time.perf_counter()
n = 0
if kind == "fromfile":
    with open(path, "rb") as fp:
        while True:
            a = np.fromfile(fp, dtype="<i2", count=1 << 20)
            if a.size == 0:
                break
            a.astype(np.float32)
            n += a.size
    t_open = 0.0
else:
    with open_capture(path) as r:
        t_open = time.perf_counter() - t0  # imports, header parsing, validation, CSV scan
        t0 = time.perf_counter()
        for _a, x in r.iter_chunks(1 << 20):
            n += x.size
dt = time.perf_counter() - t0
print(json.dumps({"s": dt, "open_s": t_open, "n": n,
                  "rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def _run(path, kind):
    out = subprocess.run([sys.executable, "-c", CHILD, str(path), kind], capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--sample-rate", type=float, default=5e6)
    ap.add_argument("--csv", action="store_true")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cap = tmp / "c.h5"
        ldv = [sys.executable, "-m", "nav.cli"]
        subprocess.run(ldv + ["simulate", "capture", "-o", str(cap), "--duration",
                              str(a.duration), "--sample-rate", str(a.sample_rate), "--speed",
                              "5"], check=True, capture_output=True)
        exts = ["bin", "wav", "tdms", "npy", "sigmf-meta"] + (["csv"] if a.csv else [])
        for e in exts:
            subprocess.run(ldv + ["convert", "capture", str(cap), "-o", str(tmp / f"c.{e}")],
                           check=True, capture_output=True)
        print(f"load {os.getloadavg()[0]:.2f} (2 cores); {a.duration:g} s at "
              f"{a.sample_rate:g} S/s = {a.duration * a.sample_rate / 1e6:g} M int16 samples")
        base = _run(tmp / "c.bin", "fromfile")
        h5 = _run(cap, "reader")
        print(f"{'format':12s} {'open s':>7s} {'read s':>8s} {'MS/s':>8s} {'vs HDF5':>8s} "
              f"{'vs fromfile':>12s} {'peak MiB':>9s}")
        print(f"{'fromfile':12s} {0.0:7.2f} {base['s']:8.2f} {base['n'] / base['s'] / 1e6:8.1f} "
              f"{base['s'] / h5['s']:8.2f} {1.0:12.2f} {base['rss_mib']:9.0f}")
        for name, path in [("hdf5", cap)] + [(e, tmp / f"c.{e}") for e in exts]:
            r = h5 if name == "hdf5" else _run(path, "reader")
            print(f"{name:12s} {r['open_s']:7.2f} {r['s']:8.2f} {r['n'] / r['s'] / 1e6:8.1f} "
                  f"{r['s'] / h5['s']:8.2f} {r['s'] / base['s']:12.2f} {r['rss_mib']:9.0f}")
        print(f"load {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
