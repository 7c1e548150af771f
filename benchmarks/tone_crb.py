"""Estimator accuracy against bounds, and Welch speed against a bare FFT pass.

Run: ``python benchmarks/tone_crb.py [--quick]``.  Fixed seeds; prints three tables:

1. each tone interpolator's RMS frequency error / Cramer-Rao bound (Rife &
   Boorstyn 1974) over SNR eta for N = 1024 (uniform offsets across the bin,
   random phase);
2. the speckle line estimators ("moment", "whittle") at 50 Hz frames of a
   20 MS/s capture, line at 5 MHz, over SNR (full band) and relative width:
   RMS error / Frehlich-Yadlowsky centroid limit, and / the speckle CRB;
3. Welch PSD throughput (Ms/s of input samples, 4096-sample Hann segments,
   50 % overlap, float32) against a bare pyfftw / numpy rfft pass over the same
   samples (non-overlapping 4096-point transforms) and against 20 MS/s real time.
"""

from __future__ import annotations

import argparse
import threading
import time

import numpy as np
import scipy.fft

from ldvsig.estimators import (
    TONE_ESTIMATORS,
    centroid_limit_hz,
    estimate_line,
    estimate_tone,
    speckle_crb_hz,
    tone_crb_hz,
)
from ldvsig.spectrum import Welch, noise_floor


def tone_table(n=1024, trials=1000, snrs=range(-10, 45, 5)):
    rng = np.random.default_rng(2024)
    t = np.arange(n)
    print(f"\n1. Tone interpolators: RMS error / CRB, N = {n}, {trials} trials per SNR "
          "(parabolic, gaussian: Hann window; others rectangular)")
    print(f"{'eta dB':>7}" + "".join(f"{m:>11}" for m in TONE_ESTIMATORS))
    for snr in snrs:
        eta = 10 ** (snr / 10)
        kap = 0.2 * n + rng.uniform(-0.5, 0.5, trials)
        x = (np.cos(2 * np.pi * kap[:, None] * t / n + rng.uniform(0, 2 * np.pi, (trials, 1)))
             + np.sqrt(1 / (2 * eta)) * rng.standard_normal((trials, n)))
        crb = tone_crb_hz(eta, n, 1.0)
        row = []
        for m in TONE_ESTIMATORS:
            e = estimate_tone(x, 1.0, method=m)
            row.append(np.sqrt(np.mean((e.f_hz - kap / n) ** 2)) / crb)
        print(f"{snr:>7.0f}" + "".join(f"{r:>11.3f}" for r in row))


def speckle_frames(rng, nframes, n, fs, f0, sigma_hz, snr_db):
    """Gaussian-line real random process of unit power + white noise (full-band SNR)."""
    f = np.fft.rfftfreq(n, 1.0 / fs)
    s = np.exp(-0.5 * ((f - f0) / sigma_hz) ** 2)
    live = s > 1e-14
    z = np.zeros((nframes, f.size), np.complex64)
    z[:, live] = (rng.standard_normal((nframes, live.sum()))
                  + 1j * rng.standard_normal((nframes, live.sum()))) * np.sqrt(s[live])
    x = scipy.fft.irfft(z, n=n, axis=-1, workers=2) / np.sqrt(4.0 * s.sum() / n ** 2)
    x += rng.standard_normal((nframes, n), dtype=np.float32) * np.float32(10 ** (-snr_db / 20))
    return x.astype(np.float32, copy=False)


def speckle_table(frames=60, snrs=(-20, -10, 0, 10, 20), widths=(0.002, 0.005, 0.01)):
    rng = np.random.default_rng(7)
    fs, f0, rate = 20e6, 5e6, 50.0
    n = int(fs / rate)
    T = n / fs
    w = Welch(fs, nperseg=4096)
    kw = w.line_kwargs(n)
    print(f"\n2. Speckle line, 50 Hz frames at 20 MS/s, f0 = 5 MHz, Welch 4096 Hann 50 %, "
          f"{frames} frames per case")
    print("   rel = RMS error / f0; FY = centroid limit sqrt(sigma/(4 sqrt(pi) T)) "
          "(no noise); CRB = speckle CRB at the measured peak SNR")
    print(f"{'width':>6}{'SNR dB':>7}{'peak dB':>8}{'FY %':>8}"
          f"{'moment %':>9}{'/FY':>6}{'whittle %':>10}{'/FY':>6}{'/CRB':>6}{'ok %':>6}")
    for rel in widths:
        sig = rel * f0
        fy = centroid_limit_hz(sig, T)
        for snr in snrs:
            x = speckle_frames(rng, frames, n, fs, f0, sig, snr)
            p = w(x)
            fl = noise_floor(p, n_averages=kw["n_averages"])
            band = (0.5 * f0, 1.5 * f0)
            em = estimate_line(w.freqs_hz, p, floor=fl, method="moment", band=band, **kw)
            ew = estimate_line(w.freqs_hz, p, floor=fl, method="whittle", band=band, **kw)
            rm = np.sqrt(np.mean((em.f_hz - f0) ** 2))
            rw = np.sqrt(np.mean((ew.f_hz - f0) ** 2))
            pk = float(np.median(ew.snr_db))
            crb = speckle_crb_hz(sig, T, 10 ** (pk / 10))
            print(f"{rel * 100:>5.1f}%{snr:>7.0f}{pk:>8.1f}{fy / f0 * 100:>8.4f}"
                  f"{rm / f0 * 100:>9.4f}{rm / fy:>6.2f}{rw / f0 * 100:>10.4f}{rw / fy:>6.2f}"
                  f"{rw / crb:>6.2f}{100 * np.mean(em.ok & ew.ok):>6.0f}")
    # per-frame estimator cost at this size (PSDs of the last case)
    for method in ("moment", "whittle"):
        t0 = time.perf_counter()
        for _ in range(5):
            estimate_line(w.freqs_hz, p, floor=fl, method=method, band=band, **kw)
        dt = (time.perf_counter() - t0) / 5 / frames
        print(f"   {method}: {dt * 1e3:.3f} ms per frame ({1 / dt / rate:.0f}x the 50 Hz rate)")


def _best(fn, reps):
    best = np.inf
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def welch_speed(seconds=2.0, fs=20e6, rate=50.0, nperseg=4096, reps=3):
    n = int(fs / rate)
    nframes = int(seconds * rate)
    rng = np.random.default_rng(1)
    x = rng.standard_normal((nframes, n), dtype=np.float32)
    total = x.size
    w = Welch(fs, nperseg=nperseg)
    w(x[:1])  # plans and kernels ready
    t_w = _best(lambda: w(x), reps)
    # two threads, each its own half of the frames (plans per thread)
    halves = np.array_split(np.arange(nframes), 2)

    def two():
        ts = [threading.Thread(target=w, args=(x[h],)) for h in halves]
        for t in ts:
            t.start()
        for t in ts:
            t.join()

    two()
    t_w2 = _best(two, reps)
    segs = x.reshape(-1)[: (total // nperseg) * nperseg].reshape(-1, nperseg)
    out = {"Welch (1 thread)": t_w, "Welch (2 threads)": t_w2}
    try:
        import pyfftw

        a = pyfftw.empty_aligned(segs.shape, dtype=np.float32)
        a[...] = segs
        plan = pyfftw.builders.rfft(a, planner_effort="FFTW_MEASURE", threads=1)
        plan()
        out["bare pyfftw rfft"] = _best(plan, reps)
    except ImportError:  # pragma: no cover
        pass
    out["bare numpy rfft"] = _best(lambda: np.fft.rfft(segs, axis=-1), reps)
    out["bare scipy.fft rfft"] = _best(lambda: scipy.fft.rfft(segs, axis=-1), reps)
    print(f"\n3. Welch throughput on {total / 1e6:.0f} M float32 samples "
          f"({nframes} frames of {n}), nperseg {nperseg}, 50 % overlap (2x the FFT work)")
    ref = out.get("bare pyfftw rfft", out["bare numpy rfft"])
    print(f"{'':>22}{'Ms/s':>9}{'x real time':>13}{'time / bare pyfftw':>20}")
    for name, dt in out.items():
        ms = total / dt / 1e6
        print(f"{name:>22}{ms:>9.1f}{ms * 1e6 / fs:>13.1f}{dt / ref:>20.2f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer trials")
    args = ap.parse_args()
    tone_table(trials=300 if args.quick else 1000)
    speckle_table(frames=20 if args.quick else 60)
    welch_speed(seconds=1.0 if args.quick else 2.0)


if __name__ == "__main__":
    main()
