"""Robustness of the signal pipeline: spurs anywhere in band, a sweep through one, bad frames.

Run: ``python benchmarks/robustness.py [--seconds 1]``.  Fixed seeds; 1550 nm, 80 deg,
20 MS/s, 50 Hz frames, SNR -10 dB (full band), 0.5 % line, through ``process_capture``
(default settings: Whittle fit, spur masking, M-of-N confirmation).

1. A spur 10 dB above the line at positions across the Doppler band, the vehicle at
   25 m/s (f_D 5.60 MHz), on both generators (``ldvsig.simulate`` and the independent
   point-scatterer model ``ldvsig.scatterers``), and the line sweeping through the spur
   (20 -> 30 m/s): coverage outside the crossing (|f_D - f_spur| > 3 line widths),
   coverage inside it, frames taking the spur as speed (valid, > 5 sigma from the truth
   and within 3 line widths of the spur), max |error / sigma| over valid frames.
2. Bad frames injected into a capture: all zero, clipped, NaN, a broadband burst, a tone
   burst, lost samples: the reason codes found and the false-valid frames.
3. Cost of the robustness stages: frame analysis with and without the spur search and
   the sample checks, in one run (load printed beside it).
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

FS = 20e6
WL = 1.55e-6
THETA = 80.0
GEOM = {"wavelength_m": WL, "beam_angle_deg": THETA}


def _write(path, x):
    with h5py.File(path, "w") as f:
        g = f.create_group("capture")
        g.create_dataset("adc", data=x, chunks=(1 << 16,))
        g.attrs.update(sample_rate_hz=FS, start_time_s=0.0, **GEOM)


def _score(track, f_true, f_spur):
    k = track.attrs["scale_factor_mps_per_hz"]
    v = track.valid
    z = (track.f_doppler_hz - f_true) / (track.velocity_sigma_mps / k)
    near = np.abs(f_true - f_spur) < 3 * 0.005 * f_true
    taken = v & (np.abs(z) > 5) & (np.abs(track.f_doppler_hz - f_spur) < 3 * 0.005 * f_true)
    inside = float(v[near].mean()) if near.any() else float("nan")
    outside = float(v[~near].mean()) if (~near).any() else float("nan")
    return (100 * outside, 100 * inside, int(near.sum()), int(taken.sum()),
            float(np.nanmax(np.abs(z[v]))) if v.any() else float("nan"))


def spur_table(seconds, folder):
    from ldvsig.pipeline import ProcessConfig, process_capture
    from ldvsig.scatterers import scatterer_capture
    from ldvsig.simulate import frame_truth, simulate_capture, spur_tones

    f_d = 2 * 25.0 * math.cos(math.radians(THETA)) / WL
    print(f"\n1. spur 10 dB above the line; {seconds:g} s per row ({int(seconds * 50)} frames)")
    print(f"{'generator':>10s} {'case':>24s} | {'cover out %':>11s} {'cover in %':>10s} "
          f"{'frames in':>9s} {'spur taken':>10s} {'max|z|':>6s}")
    cfg = ProcessConfig()
    rows = [("simulate", f"f_spur = {r:g} f_D", 25.0, r * f_d) for r in
            (0.1, 0.5, 0.9, 0.98, 1.0, 1.02, 1.1, 1.5)]
    rows += [("simulate", "sweep 20->30 m/s", ("ramp", 20.0, 30.0), f_d)]
    rows += [("scatterers", f"f_spur = {r:g} f_D", 25.0, r * f_d) for r in (0.5, 1.0, 1.02)]
    seed = 40
    for gen, name, speed, f_spur in rows:
        seed += 1
        path = folder / f"spur_{seed}.h5"
        if gen == "simulate":
            x, truth = simulate_capture(duration_s=seconds, sample_rate_hz=FS, speed_mps=speed,
                                        snr_db=-10.0, seed=seed, quantize=False,
                                        spurs=[(f_spur, 10.0)], **GEOM)
            f_true = frame_truth(truth, rate_hz=50.0).f_doppler_hz
        else:
            x, tr = scatterer_capture(duration_s=seconds, sample_rate_hz=FS, speed_mps=speed,
                                      snr_db=-10.0, seed=seed, defocus_m=0.05, quantize=False,
                                      **GEOM)
            # (float captures of the model carry the speckle at unit mean power)
            x = x + spur_tones(0, x.size, FS, [(f_spur, 10.0)], signal_rms_v=1.0, seed=seed)
            f_true = np.full(x.size // int(FS / 50), float(tr["f_doppler_hz"][0]))
        _write(path, x.astype(np.float32))
        track = process_capture(path, cfg)
        out, inside, n_in, taken, zmax = _score(track, f_true, f_spur)
        print(f"{gen:>10s} {name:>24s} | {out:11.1f} {inside:10.1f} {n_in:9d} {taken:10d} "
              f"{zmax:6.2f}", flush=True)
        path.unlink()


def bad_frame_table(folder):
    from ldvsig.pipeline import ProcessConfig, process_capture
    from ldvsig.simulate import frame_truth, simulate_capture
    from ldvsig.tracking import REASONS

    x, truth = simulate_capture(duration_s=2.0, sample_rate_hz=FS, speed_mps=25.0,
                                snr_db=-10.0, seed=60, quantize=False, **GEOM)
    x = x.copy()
    n = int(FS / 50)
    rms = float(np.std(x))
    rng = np.random.default_rng(61)
    inj = {}

    def frames(a, b, name):
        inj[name] = list(range(a, b))

    x[10 * n:13 * n] = 0.0
    frames(10, 13, "all zero")
    x[20 * n:23 * n] = np.clip(30 * x[20 * n:23 * n], -4 * rms, 4 * rms)
    frames(20, 23, "clipped")
    x[30 * n + 7] = np.nan
    frames(30, 31, "one NaN")
    for k in (40, 41, 42):  # 2 ms broadband bursts
        x[k * n + 5000:k * n + 45000] += 20 * rms * rng.normal(size=40000)
    frames(40, 43, "broadband burst")
    for k in (50, 51):  # a strong tone burst (a radar, a relay) sweeping by
        tt = np.arange(60000) / FS
        x[k * n + 1000:k * n + 61000] += 25 * rms * np.cos(2 * np.pi * (3e6 + 1e9 * tt) * tt)
    frames(50, 52, "tone burst")
    x[60 * n + 100000:60 * n + 160000] = 0.0
    frames(60, 61, "lost samples")
    path = folder / "bad.h5"
    _write(path, x.astype(np.float32))
    track, diag = process_capture(path, ProcessConfig(), diagnostics=True)
    ft = frame_truth(truth, rate_hz=50.0)
    k = track.attrs["scale_factor_mps_per_hz"]
    z = (track.f_doppler_hz - ft.f_doppler_hz) / (track.velocity_sigma_mps / k)
    print("\n2. bad frames injected (2 s at 25 m/s): reason codes and false-valid frames")
    print(f"{'injected':>16s} {'frames':>6s} | {'reasons found':>28s} {'valid':>5s}")
    bad = np.zeros(len(track), bool)
    for name, fr in inj.items():
        bad[fr] = True
        names = ",".join(sorted({REASONS[int(c)] for c in diag["reason"][fr]}))
        print(f"{name:>16s} {len(fr):6d} | {names:>28s} {int(track.valid[fr].sum()):5d}")
    good = ~bad
    v = track.valid
    print(f"other frames: {100 * v[good].mean():.1f} % valid, max |error/sigma| "
          f"{np.nanmax(np.abs(z[v])):.2f}, false-valid (> 5 sigma) {int((np.abs(z[v]) > 5).sum())}")
    path.unlink()


def cost_table():
    from ldvsig.ldv_params import nominal_scale_factor
    from ldvsig.pipeline import ProcessConfig, analyse_frames, doppler_band
    from ldvsig.simulate import simulate_capture

    x, _ = simulate_capture(duration_s=1.0, sample_rate_hz=FS, speed_mps=25.0, snr_db=-10.0,
                            seed=70, **GEOM)
    band = doppler_band(scale_mps_per_hz=nominal_scale_factor(WL, THETA), min_speed_mps=0.5,
                        max_speed_mps=40.0)
    print("\n3. cost of frame analysis, 1 s at 20 MS/s in 25-frame blocks, one thread "
          f"(load {os.getloadavg()[0]:.1f})")
    blocks = x.reshape(2, -1)
    res = {}
    for name, cfg in (("whittle, spur search on", ProcessConfig()),
                      ("whittle, spur search off", ProcessConfig(detect_spurs=False)),
                      ("moment (old default), off", ProcessConfig(estimator="moment",
                                                                  detect_spurs=False))):
        analyse_frames(blocks[0], FS, cfg, band_hz=band)  # warm up (plans, imports)
        best = math.inf
        for _ in range(3):
            t0 = time.perf_counter()
            for b in blocks:
                analyse_frames(b, FS, cfg, band_hz=band)
            best = min(best, time.perf_counter() - t0)
        res[name] = best
        print(f"  {name:28s} {best:6.3f} s  ({1 / best:5.1f} x real time on one core)")
    from ldvsig.pipeline import frame_checks

    fr = x.reshape(50, -1)
    t0 = time.perf_counter()
    frame_checks(fr)
    print(f"  sample checks alone          {time.perf_counter() - t0:6.3f} s")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument("--skip", nargs="*", default=[], choices=("spurs", "bad", "cost"))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        if "spurs" not in args.skip:
            spur_table(args.seconds, folder)
        if "bad" not in args.skip:
            bad_frame_table(folder)
    if "cost" not in args.skip:
        cost_table()


if __name__ == "__main__":
    main()
