"""A vehicle that reverses: I/Q capture (signed Doppler) against a real capture with a shifter.

Monte Carlo over seeds: 4 m/s forward decelerating through standstill to
4 m/s reverse in 1 s (8 m/s^2), processed with the ``ldv process`` defaults
(max speed 5 m/s).  Side by side:

* I/Q: int16 I/Q pairs at 2.5 MS/s, no frequency shift (the sign of the
  Doppler frequency gives the direction);
* real: int16 at 5 MS/s with a 1.25 MHz acousto-optic shift (the classical
  direction sense), the same speckle and noise settings.

Printed per kind: share of valid frames where |v| > 1 m/s, frames whose sign is
wrong (valid, |v| > 0.6 m/s), rms and median error of valid frames against the
frame-mean truth, and the spread of the normalised error (error / sigma).

    python benchmarks/iq_reversing.py [--seeds 6]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from ldvsig.pipeline import ProcessConfig, process_capture
from ldvsig.simulate import frame_truth, write_simulated_capture


def one(path, seed, iq):
    fs, shift = (2.5e6, 0.0) if iq else (5e6, 1.25e6)
    _, truth = write_simulated_capture(path, duration_s=1.0, sample_rate_hz=fs, iq=iq,
                                       f_shift_hz=shift, seed=seed,
                                       speed_mps=("ramp", 4.0, -4.0))
    tk = process_capture(path, ProcessConfig(max_speed_mps=5.0))
    ft = frame_truth(truth, rate_hz=tk.rate_hz)
    v, ok, vt = tk.velocity_mps, tk.valid, ft.velocity_mps[:len(tk)]
    away = ok & (np.abs(vt) > 0.6)
    e = (v - vt)[ok]
    z = ((v - vt) / tk.velocity_sigma_mps)[ok]
    return (ok[np.abs(vt) > 1.0].mean(), int(np.sum(np.sign(v[away]) != np.sign(vt[away]))),
            float(np.sqrt(np.mean(e ** 2))), float(np.median(np.abs(e))), float(np.std(z)))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=6)
    a = ap.parse_args()
    print(f"load {os.getloadavg()[0]:.2f} (2 cores)")
    with tempfile.TemporaryDirectory() as tmp:
        for iq in (True, False):
            t0 = time.perf_counter()
            rows = np.array([one(Path(tmp) / f"c{s}.h5", 11 + s, iq) for s in range(a.seeds)])
            name = "I/Q 2.5 MS/s, no shift" if iq else "real 5 MS/s, 1.25 MHz shift"
            print(f"{name:28s} valid(|v|>1) {rows[:, 0].mean():.3f} "
                  f"[{rows[:, 0].min():.2f}..{rows[:, 0].max():.2f}]  wrong-sign frames "
                  f"{int(rows[:, 1].sum())}  rms {100 * rows[:, 2].mean():.2f} cm/s  "
                  f"median |e| {100 * rows[:, 3].mean():.2f} cm/s  std(e/sigma) "
                  f"{rows[:, 4].mean():.1f}  ({time.perf_counter() - t0:.0f} s)")
    print(f"load {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
